//! `collision`: segment distances and capsule queries against closed forms,
//! and the object-mesh queries (parry3d) against a sphere's analytic distance.

use aerograsp::collision::{self, BoxVolume, Capsule, ObjectShape};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::util::uv_sphere;

fn cap(a: [f64; 3], b: [f64; 3], r: f64) -> Capsule {
    Capsule {
        a: Point3::from(a),
        b: Point3::from(b),
        radius: r,
    }
}

#[test]
fn segment_distances_match_closed_forms() {
    let p = |x: f64, y: f64, z: f64| Point3::new(x, y, z);
    // skew perpendicular lines 0.3 apart, crossing in projection
    let d2 = collision::distance2_segment_segment(
        &p(-1., 0., 0.),
        &p(1., 0., 0.),
        &p(0., -1., 0.3),
        &p(0., 1., 0.3),
    );
    assert!((d2.sqrt() - 0.3).abs() < 1e-12);
    // parallel, overlapping: distance is the offset
    let d2 = collision::distance2_segment_segment(
        &p(0., 0., 0.),
        &p(1., 0., 0.),
        &p(0.5, 0.2, 0.),
        &p(2., 0.2, 0.),
    );
    assert!((d2.sqrt() - 0.2).abs() < 1e-12);
    // collinear, disjoint: end-to-end gap
    let d2 = collision::distance2_segment_segment(
        &p(0., 0., 0.),
        &p(1., 0., 0.),
        &p(1.5, 0., 0.),
        &p(2., 0., 0.),
    );
    assert!((d2.sqrt() - 0.5).abs() < 1e-12);
    // endpoint to interior: (1,1,0)-(1,2,0) vs x axis segment: 1
    let d2 = collision::distance2_segment_segment(
        &p(0., 0., 0.),
        &p(2., 0., 0.),
        &p(1., 1., 0.),
        &p(1., 2., 0.),
    );
    assert!((d2.sqrt() - 1.0).abs() < 1e-12);
    // degenerate segments (points)
    let d2 = collision::distance2_segment_segment(
        &p(0., 0., 0.),
        &p(0., 0., 0.),
        &p(3., 4., 0.),
        &p(3., 4., 0.),
    );
    assert!((d2.sqrt() - 5.0).abs() < 1e-12);
}

#[test]
fn capsule_capsule_and_capsule_box() {
    let a = cap([0., 0., 0.], [1., 0., 0.], 0.1);
    assert!(collision::intersects_capsule_capsule(
        &a,
        &cap([0.5, 0.19, 0.], [0.5, 1., 0.], 0.1),
        0.0
    ));
    assert!(!collision::intersects_capsule_capsule(
        &a,
        &cap([0.5, 0.21, 0.], [0.5, 1., 0.], 0.1),
        0.0
    ));
    assert!(collision::intersects_capsule_capsule(
        &a,
        &cap([0.5, 0.21, 0.], [0.5, 1., 0.], 0.1),
        0.02
    ));
    let b = BoxVolume {
        min: Point3::new(-0.1, -0.1, 0.0),
        max: Point3::new(0.1, 0.1, 0.2),
    };
    // segment passing right through the box, far endpoints
    assert!(collision::intersects_capsule_box(
        &cap([-1., 0., 0.1], [1., 0., 0.1], 0.0),
        &b,
        0.0
    ));
    // below the box by 0.05 with radius 0.04 / 0.06
    assert!(!collision::intersects_capsule_box(
        &cap([-1., 0., -0.05], [1., 0., -0.05], 0.04),
        &b,
        0.0
    ));
    assert!(collision::intersects_capsule_box(
        &cap([-1., 0., -0.05], [1., 0., -0.05], 0.06),
        &b,
        0.0
    ));
    // diagonal past a corner: closest approach to the corner (0.1, 0.1, 0.1) in the plane z = 0.1
    // line x + y = 0.3 is at distance (0.3 - 0.2) / sqrt(2) = 0.0707 from the corner
    let diag = |r| cap([0.3, 0.0, 0.1], [0.0, 0.3, 0.1], r);
    assert!(!collision::intersects_capsule_box(&diag(0.070), &b, 0.0));
    assert!(collision::intersects_capsule_box(&diag(0.072), &b, 0.0));
}

#[test]
fn object_queries_match_a_sphere() {
    let r = 0.05;
    let sphere = uv_sphere(r, 96, 48);
    let obj = ObjectShape::new(&sphere).unwrap();
    let body_from_object = Isometry3::from_parts(
        Translation3::new(0.3, -0.1, -0.2),
        UnitQuaternion::from_euler_angles(0.3, -0.2, 0.9),
    );
    let c = body_from_object.translation.vector;
    // a vertical capsule passing at distance d from the centre
    for (d, radius) in [(0.08, 0.02), (0.08, 0.035), (0.2, 0.01), (0.06, 0.0)] {
        let off = Vector3::new(d, 0.0, 0.0);
        let capsule = Capsule {
            a: Point3::from(c + off + Vector3::new(0.0, 0.0, -0.3)),
            b: Point3::from(c + off + Vector3::new(0.0, 0.0, 0.3)),
            radius,
        };
        let exact = d - r - radius;
        let got = obj.distance_capsule(&body_from_object, &capsule);
        // the tessellated sphere is inside the true one by at most ~r (1 - cos(pi/48))
        assert!(
            (got - exact.max(0.0)).abs() < 2e-4,
            "d {d}: {got} vs {exact}"
        );
        assert_eq!(
            obj.intersects_capsule(&body_from_object, &capsule, 0.0),
            exact < 0.0,
            "d {d}"
        );
    }
}
