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

#[test]
fn capsule_queries_on_a_real_scan_match_a_brute_force_distance() {
    // The extra-large clamp's scan (triangles of a few mm^2). parry 0.31's
    // capsule-triangle GJK got this mesh wrong: the first capsule below,
    // 11.86 mm from the surface by brute force and by Open3D, touched it at
    // radius 8 mm and lay 12.04 mm from it at radius 4 mm.
    use aerograsp::rng::SplitMix64;
    let (m, _) = aerograsp::mesh::load(
        &crate::util::ycb_mesh("ycb_052_extra_large_clamp.stl"),
        aerograsp::mesh::Units::Metres,
    )
    .unwrap();
    let obj = ObjectShape::new(&m).unwrap();
    let body_from_object = Isometry3::from_parts(
        Translation3::new(0.25, 0.0, -0.25),
        UnitQuaternion::from_euler_angles(0.2, -0.4, 1.1),
    );
    let mut segments = vec![(
        Point3::new(
            -0.11561668951024198,
            -0.016675310694082755,
            -0.005100903624551973,
        ),
        Point3::new(
            -0.11561668951024198,
            -0.01667531069408275,
            0.04113591211783571,
        ),
    )];
    let mut rng = SplitMix64::new(3);
    while segments.len() < 120 {
        let v = m.vertices[(rng.next_u64() % m.vertices.len() as u64) as usize];
        let mid = v + rng.unit_vector() * (0.05 * rng.uniform());
        let half = rng.unit_vector() * (0.01 + 0.04 * rng.uniform());
        segments.push((mid - half, mid + half));
    }
    let (mut touching, mut clear) = (0, 0);
    for (k, (a, b)) in segments.iter().enumerate() {
        let truth =
            crate::util::segment_mesh_distance(&m, &Isometry3::identity(), a, b, 0.08, 1e-4);
        for radius in [0.004, 0.008, 0.012] {
            let capsule = Capsule {
                a: body_from_object * a,
                b: body_from_object * b,
                radius,
            };
            let got = obj.distance_capsule(&body_from_object, &capsule);
            let want = (truth - radius).max(0.0);
            assert!(
                got <= want + 1e-9 && got >= want - 5.1e-5,
                "segment {k} radius {radius}: {got} vs brute force {want}"
            );
            if (truth - radius).abs() > 1e-4 {
                let hit = obj.intersects_capsule(&body_from_object, &capsule, 0.0);
                assert_eq!(hit, truth < radius, "segment {k} radius {radius}: {truth}");
                if hit {
                    touching += 1;
                } else {
                    clear += 1;
                }
            }
        }
    }
    assert!(
        touching > 50 && clear > 50,
        "{touching} touching, {clear} clear"
    );
}
