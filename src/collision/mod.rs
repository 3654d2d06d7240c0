//! Collision queries for planning and servoing: arm links and gripper parts
//! as capsules, the object as a triangle mesh, the UAV keep-out volume as a
//! box.
//!
//! Owns: the shapes and the yes/no and distance queries between them, all
//! in the UAV body frame. Does not own: where the links are (see
//! `kinematics`) or which contacts are allowed (see `planner`).
//!
//! Object-vs-capsule queries find the triangles near the capsule in
//! parry3d's BVH over the mesh (`f32`; parry 0.31 uses glam, converted at
//! this boundary), then measure each in `f64` by closed form (`narrow`).
//! Rays are cast by parry. Capsule-capsule and capsule-box queries are
//! closed forms in `f64`. Names follow the
//! `[operation]_[shape1]_[shape2]` rule.

use nalgebra::{Isometry3, Point3, Vector3};
use parry3d::bounding_volume::Aabb;
use parry3d::math::Vector;
use parry3d::shape::TriMesh;

use crate::mesh::Mesh;

/// A segment swept by a ball: links, fingers, the palm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// First end of the core segment.
    pub a: Point3<f64>,
    /// Second end of the core segment.
    pub b: Point3<f64>,
    /// Radius (m).
    pub radius: f64,
}

impl Capsule {
    /// The capsule moved by `to_from_from`.
    pub fn transformed(&self, to_from_from: &Isometry3<f64>) -> Capsule {
        Capsule {
            a: to_from_from * self.a,
            b: to_from_from * self.b,
            radius: self.radius,
        }
    }
}

/// An axis-aligned box (the keep-out volume), body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoxVolume {
    /// Lower corner.
    pub min: Point3<f64>,
    /// Upper corner.
    pub max: Point3<f64>,
}

/// Why a collision shape could not be built.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum CollisionError {
    /// parry rejected the mesh.
    #[error("the object mesh cannot be used for collision checks: {0}")]
    BadMesh(String),
}

mod narrow;
pub use narrow::{distance2_point_triangle, distance2_segment_triangle};

/// The object's triangle mesh with its bounding-volume hierarchy.
pub struct ObjectShape {
    mesh: TriMesh,
    /// The mesh's own vertices (`f64`), for the exact distances; the faces
    /// are the BVH mesh's (same vertex indices).
    vertices: Vec<Point3<f64>>,
}

impl std::fmt::Debug for ObjectShape {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "ObjectShape({} triangles)", self.mesh.indices().len())
    }
}

fn vec_of(p: &Point3<f64>) -> Vector {
    Vector::new(p.x as f32, p.y as f32, p.z as f32)
}

impl ObjectShape {
    /// Build the BVH of `mesh` (object frame).
    pub fn new(mesh: &Mesh) -> Result<ObjectShape, CollisionError> {
        let vertices = mesh.vertices.iter().map(vec_of).collect();
        let tri = TriMesh::new(vertices, mesh.faces.clone())
            .map_err(|e| CollisionError::BadMesh(format!("{e:?}")))?;
        Ok(ObjectShape {
            mesh: tri,
            vertices: mesh.vertices.clone(),
        })
    }

    /// The least squared distance from segment `a b` (object frame) to the
    /// triangles whose boxes come within `reach` of it, stopping early at
    /// below `enough`; infinity when no box is that near. Exact for every
    /// triangle within `reach`: the box query is widened by 1 um for the
    /// BVH's single precision.
    fn nearest2_within(&self, a: &Point3<f64>, b: &Point3<f64>, reach: f64, enough: f64) -> f64 {
        let pad = reach + 1e-6;
        let lo = Vector::new(
            (a.x.min(b.x) - pad) as f32,
            (a.y.min(b.y) - pad) as f32,
            (a.z.min(b.z) - pad) as f32,
        );
        let hi = Vector::new(
            (a.x.max(b.x) + pad) as f32,
            (a.y.max(b.y) + pad) as f32,
            (a.z.max(b.z) + pad) as f32,
        );
        let aabb = Aabb::new(lo, hi);
        let mut best = f64::INFINITY;
        for t in self.mesh.bvh().intersect_aabb(&aabb) {
            let Some(f) = self.mesh.indices().get(t as usize) else {
                continue;
            };
            let [p, q, r] = f.map(|v| &self.vertices[v as usize]);
            best = best.min(distance2_segment_triangle(a, b, p, q, r));
            if best < enough {
                break;
            }
        }
        best
    }

    /// Does the capsule (body frame) touch the object's surface at
    /// `body_from_object`, within `margin` metres?
    pub fn intersects_capsule(
        &self,
        body_from_object: &Isometry3<f64>,
        capsule_in_body: &Capsule,
        margin: f64,
    ) -> bool {
        let object_from_body = body_from_object.inverse();
        let (p, q) = (
            object_from_body * capsule_in_body.a,
            object_from_body * capsule_in_body.b,
        );
        let r = capsule_in_body.radius + margin;
        if r.is_nan() || r < 0.0 {
            return false;
        }
        // Strictly closer than the radius: the capsule-capsule rule.
        self.nearest2_within(&p, &q, r, r * r) < r * r
    }

    /// First surface hit of the ray `origin + t dir` (object frame, `dir`
    /// unit) with `t <= max_t`: the distance and the face's outward normal.
    pub fn first_hit(
        &self,
        origin: &Point3<f64>,
        dir: &Vector3<f64>,
        max_t: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        use parry3d::query::{Ray, RayCast};
        let ray = Ray::new(
            vec_of(origin),
            Vector::new(dir.x as f32, dir.y as f32, dir.z as f32),
        );
        let hit = self
            .mesh
            .cast_local_ray_and_get_normal(&ray, max_t as f32, false)?;
        let n = Vector3::new(
            hit.normal.x as f64,
            hit.normal.y as f64,
            hit.normal.z as f64,
        );
        Some((hit.time_of_impact as f64, n.try_normalize(0.0)?))
    }

    /// Distance (m) from the capsule (body frame) to the object's surface,
    /// zero when they touch.
    pub fn distance_capsule(
        &self,
        body_from_object: &Isometry3<f64>,
        capsule_in_body: &Capsule,
    ) -> f64 {
        let object_from_body = body_from_object.inverse();
        let (p, q) = (
            object_from_body * capsule_in_body.a,
            object_from_body * capsule_in_body.b,
        );
        if self.mesh.indices().is_empty() {
            return f64::INFINITY;
        }
        // Widen the search until the nearest triangle found lies within it
        // (then no triangle outside it can be nearer).
        let mut reach = capsule_in_body.radius.max(0.0) + 0.01;
        loop {
            let d2 = self.nearest2_within(&p, &q, reach, 0.0);
            if d2.sqrt() <= reach || reach > 1e6 {
                return (d2.sqrt() - capsule_in_body.radius).max(0.0);
            }
            reach *= 4.0;
        }
    }
}

/// Closest points between segments `p1 q1` and `p2 q2` (Ericson, Real-Time
/// Collision Detection, 5.1.9): the squared distance.
pub fn distance2_segment_segment(
    p1: &Point3<f64>,
    q1: &Point3<f64>,
    p2: &Point3<f64>,
    q2: &Point3<f64>,
) -> f64 {
    let d1 = q1 - p1;
    let d2 = q2 - p2;
    let r = p1 - p2;
    let a = d1.norm_squared();
    let e = d2.norm_squared();
    let f = d2.dot(&r);
    let (s, t);
    if a <= 1e-300 && e <= 1e-300 {
        return r.norm_squared();
    }
    if a <= 1e-300 {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= 1e-300 {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            let mut s0 = if denom > 0.0 {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t0 = 0.0;
                s0 = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t0 = 1.0;
                s0 = ((b - c) / a).clamp(0.0, 1.0);
            }
            s = s0;
            t = t0;
        }
    }
    let c1 = p1 + d1 * s;
    let c2 = p2 + d2 * t;
    (c1 - c2).norm_squared()
}

/// Do two capsules overlap (closer than the sum of radii plus `margin`)?
pub fn intersects_capsule_capsule(a: &Capsule, b: &Capsule, margin: f64) -> bool {
    let r = a.radius + b.radius + margin;
    distance2_segment_segment(&a.a, &a.b, &b.a, &b.b) < r * r
}

/// Squared distance from a point to a box (zero inside).
fn distance2_point_box(p: &Point3<f64>, b: &BoxVolume) -> f64 {
    let mut d2 = 0.0;
    for k in 0..3 {
        let v = if p[k] < b.min[k] {
            b.min[k] - p[k]
        } else if p[k] > b.max[k] {
            p[k] - b.max[k]
        } else {
            0.0
        };
        d2 += v * v;
    }
    d2
}

/// Does the capsule enter the box (within `margin`)? The distance from a
/// segment to a box is convex along the segment, so a golden-section search
/// on it is exact to the tolerance; the segment is first clipped against the
/// box (slab test), which answers every crossing exactly.
pub fn intersects_capsule_box(c: &Capsule, b: &BoxVolume, margin: f64) -> bool {
    let r = c.radius + margin;
    // Exact: does the core segment cross the box?
    let d: Vector3<f64> = c.b - c.a;
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    let mut crosses = true;
    for k in 0..3 {
        if d[k].abs() < 1e-300 {
            if c.a[k] < b.min[k] || c.a[k] > b.max[k] {
                crosses = false;
                break;
            }
        } else {
            let (mut lo, mut hi) = ((b.min[k] - c.a[k]) / d[k], (b.max[k] - c.a[k]) / d[k]);
            if lo > hi {
                std::mem::swap(&mut lo, &mut hi);
            }
            t0 = t0.max(lo);
            t1 = t1.min(hi);
            if t0 > t1 {
                crosses = false;
                break;
            }
        }
    }
    if crosses {
        return true;
    }
    let f = |t: f64| distance2_point_box(&(c.a + d * t), b);
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    let g = 0.618_033_988_749_894_9;
    let mut x1 = hi - g * (hi - lo);
    let mut x2 = lo + g * (hi - lo);
    let (mut f1, mut f2) = (f(x1), f(x2));
    for _ in 0..60 {
        if f1 < f2 {
            hi = x2;
            x2 = x1;
            f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = f(x1);
        } else {
            lo = x1;
            x1 = x2;
            f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = f(x2);
        }
    }
    let best = f(0.0).min(f(1.0)).min(f1).min(f2);
    best < r * r
}
