//! The exact narrow phase of the object queries: the squared distance from
//! a segment (a capsule's core) to one triangle, in `f64`.
//!
//! Owns: point-triangle and segment-triangle distances. Does not own: which
//! triangles are near (the BVH in `mod.rs`) or the capsule's radius.
//!
//! Why not parry's GJK: on the YCB scans (triangles of a few square
//! millimetres) parry 0.31's capsule-triangle queries, in `f32`, report
//! triangles 13-18 mm from a capsule of radius 6-8 mm as touching (distance
//! 0), and the distance from the same capsule at radius 4 mm as 12.0 mm
//! where it is 7.9 mm (Open3D and a brute-force point sampling agree on
//! 11.9 mm from the core). A closed form has no such failure.

use nalgebra::Point3;

use super::distance2_segment_segment;

/// Squared distance from `p` to the triangle `a b c` (Ericson, Real-Time
/// Collision Detection, 5.1.5: the closest point by Voronoi regions).
pub fn distance2_point_triangle(
    p: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> f64 {
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.norm_squared();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.norm_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).norm_squared();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.norm_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).norm_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).norm_squared();
    }
    let sum = va + vb + vc;
    if sum == 0.0 || sum.is_nan() {
        // A degenerate triangle: its edges hold every point of it.
        return distance2_segment_segment(p, p, a, b)
            .min(distance2_segment_segment(p, p, b, c))
            .min(distance2_segment_segment(p, p, c, a));
    }
    let (v, w) = (vb / sum, vc / sum);
    (p - (a + ab * v + ac * w)).norm_squared()
}

/// Squared distance from the segment `p q` to the triangle `a b c`: zero
/// where the segment crosses the triangle, else the least of its ends'
/// distances to the triangle and its distances to the three edges (where
/// the two do not meet, one closest point is on a segment end or a
/// triangle edge).
pub fn distance2_segment_triangle(
    p: &Point3<f64>,
    q: &Point3<f64>,
    a: &Point3<f64>,
    b: &Point3<f64>,
    c: &Point3<f64>,
) -> f64 {
    let n = (b - a).cross(&(c - a));
    let (sp, sq) = (n.dot(&(p - a)), n.dot(&(q - a)));
    if (sp <= 0.0 && sq >= 0.0 || sp >= 0.0 && sq <= 0.0) && sp != sq {
        // The segment meets the triangle's plane at x: inside?
        let x = p + (q - p) * (sp / (sp - sq));
        let inside = |u: &Point3<f64>, v: &Point3<f64>| n.dot(&(v - u).cross(&(x - u))) >= 0.0;
        if inside(a, b) && inside(b, c) && inside(c, a) {
            return 0.0;
        }
    }
    distance2_point_triangle(p, a, b, c)
        .min(distance2_point_triangle(q, a, b, c))
        .min(distance2_segment_segment(p, q, a, b))
        .min(distance2_segment_segment(p, q, b, c))
        .min(distance2_segment_segment(p, q, c, a))
}
