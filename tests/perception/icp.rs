//! ICP on closed forms: planes, boxes and a cylinder with known
//! transforms, each gate changing the result where it should, the held
//! (degeneracy-aware) registration, line-of-sight correspondences, the
//! closest-point grid, typed input errors.

#[allow(unused_imports)]
use super::*;

#[test]
fn icp_recovers_a_known_transform_of_a_box_exactly() {
    // Target: the three visible faces of a box, in the target frame.
    let target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    let truth = pose([0.012, -0.008, 0.005], [0.3, -0.5, 1.0], 6.0); // target_from_source
                                                                     // Source: the same surface sampled on another grid, expressed in the source frame.
    let src_in_target = box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]);
    let source = src_in_target.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    for grid in [false, true] {
        let tt = if grid {
            IcpTarget::with_grid(t.cloud().clone(), 0.001, 0.05).unwrap()
        } else {
            IcpTarget::new(t.cloud().clone()).unwrap()
        };
        let r = register(&source, &tt, &Isometry3::identity(), &exact_params()).unwrap();
        let (dt, dr) = pose_error(&r.target_from_source, &truth);
        // Exact up to the sampling of planes: points lie on the same planes,
        // so point-to-plane residuals vanish at the truth (edges aside).
        assert!(dt < 1e-6 && dr < 1e-5, "grid {grid}: {dt} m {dr} rad");
        assert!(r.converged);
        assert!(r.fitness > 0.97, "{}", r.fitness);
    }
}

#[test]
fn icp_on_one_plane_fixes_only_what_a_plane_observes() {
    // Target: the plane z = 0 with normal +z. Source: the same plane lifted
    // by 7 mm and tilted 2 degrees about x, starting from identity. The
    // normal offset and the tilt are observable and must vanish; the
    // in-plane translation and the rotation about z are not, so they stay
    // where the initial pose put them, and the covariance says so.
    let mut target = PointCloud::default();
    face_grid(
        [0.0, 0.0, 0.0],
        2,
        1.0,
        [0.05, 0.05],
        0.002,
        [0.5; 3],
        &mut target,
    );
    let truth = pose([0.0, 0.0, -0.007], [1.0, 0.0, 0.0], 2.0); // target_from_source
    let mut src_t = PointCloud::default();
    face_grid(
        [0.0, 0.0, 0.0],
        2,
        1.0,
        [0.04, 0.04],
        0.0025,
        [0.5; 3],
        &mut src_t,
    );
    let source = src_t.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    let r = register(&source, &t, &Isometry3::identity(), &exact_params()).unwrap();
    // Every source point must land on z = 0.
    let worst = source
        .points
        .iter()
        .map(|p| {
            (r.target_from_source * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
                .z
                .abs()
        })
        .fold(0.0, f64::max);
    assert!(worst < 1e-6, "{worst}");
    let c = r.covariance;
    // tz, rx, ry well determined; tx, ty, rz not (damped: orders of magnitude larger).
    for (free, fixed) in [(0, 2), (1, 2), (5, 3), (5, 4)] {
        assert!(c[(free, free)] > 1e3 * c[(fixed, fixed)], "cov {c}");
    }
}

#[test]
fn distance_gate_rejects_a_far_cluster_and_the_schedule_shrinks() {
    let target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    let truth = pose([0.004, 0.003, -0.002], [0.0, 0.0, 1.0], 3.0);
    let mut src_t = box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]);
    // A cluster 12 mm above the top face, 40 % as many points as that face.
    let mut rng = SplitMix64(9);
    for _ in 0..250 {
        let p = Vector3::new(
            (rng.uniform() - 0.5) * 0.08,
            (rng.uniform() - 0.5) * 0.05,
            0.032,
        );
        src_t.points.push(f32v(p));
        src_t.normals.as_mut().unwrap().push([0.0, 0.0, 1.0]);
        src_t.colors.as_mut().unwrap().push([1.0, 0.0, 0.0]);
    }
    let source = src_t.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    let wide = IcpParams {
        max_distance: 0.03,
        min_distance: 0.03,
        ..exact_params()
    };
    let shrinking = IcpParams {
        max_distance: 0.03,
        min_distance: 0.006,
        distance_shrink: 0.7,
        ..exact_params()
    };
    let (dt_wide, _) = pose_error(
        &register(&source, &t, &Isometry3::identity(), &wide)
            .unwrap()
            .target_from_source,
        &truth,
    );
    let r = register(&source, &t, &Isometry3::identity(), &shrinking).unwrap();
    let (dt, dr) = pose_error(&r.target_from_source, &truth);
    assert!(
        dt_wide > 1e-3,
        "the cluster must pull a 30 mm gate off: {dt_wide}"
    );
    assert!(dt < 1e-6 && dr < 1e-5, "{dt} {dr}");
    assert!((r.final_max_distance - 0.006).abs() < 1e-12);
    assert!(r.rejected.distance >= 250);
}

#[test]
fn normal_gate_rejects_a_perpendicular_wall() {
    // Clutter: a wall of points standing on the top face (normals along x),
    // within the distance gate of the face. Its points match the top face
    // with perpendicular normals: the normal gate must drop them.
    let target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    let truth = pose([0.003, -0.002, 0.001], [1.0, 1.0, 0.0], 2.0);
    let mut src_t = box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]);
    for i in 0..40 {
        for j in 0..6 {
            let p = Vector3::new(
                -0.02,
                -0.028 + i as f64 * 0.0014,
                0.0205 + j as f64 * 0.0015,
            );
            src_t.points.push(f32v(p));
            src_t.normals.as_mut().unwrap().push([1.0, 0.0, 0.0]);
            src_t.colors.as_mut().unwrap().push([1.0, 0.0, 0.0]);
        }
    }
    let source = src_t.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    let p = IcpParams {
        max_distance: 0.01,
        min_distance: 0.01,
        normal_cos: None,
        ..exact_params()
    };
    let off = register(&source, &t, &Isometry3::identity(), &p).unwrap();
    let on = register(
        &source,
        &t,
        &Isometry3::identity(),
        &IcpParams {
            normal_cos: Some(0.8),
            ..p
        },
    )
    .unwrap();
    let (dt_off, _) = pose_error(&off.target_from_source, &truth);
    let (dt_on, dr_on) = pose_error(&on.target_from_source, &truth);
    assert!(
        dt_off > 5e-4,
        "the wall must bias the pose without the gate: {dt_off}"
    );
    assert!(dt_on < 1e-6 && dr_on < 1e-5, "{dt_on} {dr_on}");
    assert!(on.rejected.normal >= 200, "{:?}", on.rejected);
}

#[test]
fn colour_gate_rejects_a_differently_coloured_layer() {
    // A green sheet lying 4 mm above the red top face (another object on
    // it): same normals, within the distance gate; only colour tells it
    // apart. Gate off: the pose is pulled up; gate on: exact.
    let target = box_three_faces([0.05, 0.03, 0.02], 0.002, [1.0, 0.0, 0.0]);
    let truth = pose([-0.003, 0.002, 0.002], [0.2, 1.0, 0.3], 3.0);
    let mut src_t = box_three_faces([0.05, 0.03, 0.02], 0.0023, [1.0, 0.0, 0.0]);
    face_grid(
        [0.0, 0.0, 0.024],
        2,
        1.0,
        [0.04, 0.025],
        0.002,
        [0.0, 1.0, 0.0],
        &mut src_t,
    );
    let source = src_t.transformed(&truth.inverse());
    let t = IcpTarget::new(target).unwrap();
    let p = IcpParams {
        max_distance: 0.01,
        min_distance: 0.01,
        ..exact_params()
    };
    let off = register(&source, &t, &Isometry3::identity(), &p).unwrap();
    let on = register(
        &source,
        &t,
        &Isometry3::identity(),
        &IcpParams {
            color_l1: Some(0.5),
            ..p
        },
    )
    .unwrap();
    let (dt_off, _) = pose_error(&off.target_from_source, &truth);
    let (dt_on, dr_on) = pose_error(&on.target_from_source, &truth);
    assert!(
        dt_off > 1e-3,
        "the green sheet must pull the pose without the gate: {dt_off}"
    );
    assert!(dt_on < 1e-6 && dr_on < 1e-5, "{dt_on} {dr_on}");
    assert!(on.rejected.color > 500, "{:?}", on.rejected);
    assert_eq!(off.rejected.color, 0);
}

#[test]
fn icp_input_errors_are_typed() {
    let c = box_three_faces([0.05, 0.03, 0.02], 0.01, [1.0, 0.0, 0.0]);
    assert!(matches!(
        IcpTarget::new(PointCloud::default()),
        Err(IcpError::EmptyTarget)
    ));
    assert!(matches!(
        IcpTarget::new(PointCloud::from_points(c.points.clone())),
        Err(IcpError::TargetWithoutNormals)
    ));
    let t = IcpTarget::new(c.clone()).unwrap();
    let bare = PointCloud::from_points(c.points.clone());
    let e = register(
        &bare,
        &t,
        &Isometry3::identity(),
        &IcpParams {
            color_l1: Some(0.3),
            ..IcpParams::default()
        },
    )
    .unwrap_err();
    assert!(matches!(e, IcpError::GateInput { .. }), "{e}");
    let far = c.transformed(&pose([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], 0.0));
    let e = register(&far, &t, &Isometry3::identity(), &IcpParams::default()).unwrap_err();
    assert!(matches!(e, IcpError::TooFewCorrespondences { .. }), "{e}");
    assert!(matches!(
        register(
            &PointCloud::default(),
            &t,
            &Isometry3::identity(),
            &IcpParams::default()
        ),
        Err(IcpError::EmptySource)
    ));
}

#[test]
fn closest_point_grid_answers_within_a_voxel_of_the_true_nearest() {
    use aerograsp::perception::nn_grid::ClosestPointGrid;
    // Samples of a real mesh; random queries in the band; brute force truth.
    let (mesh, _) = mesh::load(&ycb_mesh("ycb_025_mug.stl"), Units::Metres).unwrap();
    let model = sample_surface(&mesh, 5000, 3, |_| [1.0; 3]).unwrap();
    let pts = &model.cloud.points;
    let (voxel, band) = (0.002, 0.01);
    let g = ClosestPointGrid::build(pts, voxel, band, 1 << 24);
    let mut rng = SplitMix64(11);
    let (mut checked, mut exact) = (0, 0);
    let slack = g.voxel() * 3f64.sqrt(); // the query and its voxel centre differ by at most a diagonal
    for _ in 0..3000 {
        let base = pts[(rng.next_u64() % pts.len() as u64) as usize];
        let q = [0, 1, 2].map(|k| base[k] + ((rng.uniform() - 0.5) * 0.016) as f32);
        let d = |p: &[f32; 3]| {
            ((0..3)
                .map(|k| (p[k] as f64 - q[k] as f64).powi(2))
                .sum::<f64>())
            .sqrt()
        };
        let best = pts.iter().map(d).fold(f64::INFINITY, f64::min);
        match g.lookup(&q) {
            Some(j) => {
                let got = d(&pts[j as usize]);
                assert!(
                    got <= best + slack + 1e-6,
                    "query {q:?}: grid {got} vs true {best}"
                );
                checked += 1;
                exact += (got <= best + 1e-9) as usize;
            }
            None => assert!(
                best > band - slack,
                "a point {best} m away was missed (band {band})"
            ),
        }
    }
    assert!(checked > 2500, "{checked}");
    println!("grid: {exact}/{checked} exact nearest neighbours");
    assert!(exact as f64 > 0.5 * checked as f64, "{exact}/{checked}");
}

/// Degeneracy-aware ICP on a closed form: the side of a cylinder (the
/// mug's radius, 40 mm, its axis z through (-20.7, 17.3) mm), seen on its
/// front half over the middle 60 of its 100 mm, with 0.5 mm of noise
/// along the normals. A turn about the axis and a slide along it are
/// unobservable; an offset across it is not. Seeded 15 deg turned, 3 mm
/// slid and (4, 2) mm off, the held registration must undo the offset and
/// nothing else: the result is the truth turned and slid exactly as the
/// seed was, with both motions held.
#[test]
fn held_icp_keeps_a_cylinders_turn_and_slide_at_the_seed_and_fixes_the_offset() {
    let (ax, ay, r) = (-0.0207, 0.0173, 0.040);
    let mut rng = SplitMix64(41);
    let mut target = PointCloud::default();
    let mut source_obj = Vec::new();
    for i in 0..200 {
        for j in 0..100 {
            let phi = i as f64 / 200.0 * 2.0 * PI;
            let z = -0.05 + j as f64 * 0.001;
            let n = Vector3::new(phi.cos(), phi.sin(), 0.0);
            let p = Vector3::new(ax, ay, z) + r * n;
            target.points.push(f32v(p));
            target.normals.get_or_insert_with(Vec::new).push(f32v(n));
            // The camera looks from +x: the front half, middle 60 mm.
            if phi.cos() > 0.0 && z.abs() <= 0.03 && (i + j) % 2 == 0 {
                source_obj.push(p + n * (0.0005 * (2.0 * rng.uniform() - 1.0) * 3f64.sqrt()));
            }
        }
    }
    // object_from_camera: the camera 0.9 m out on +x, turned to face the object.
    let truth = pose([0.9, 0.05, 0.1], [0.2, 1.0, 0.1], 80.0);
    let camera_from_object = truth.inverse();
    let source = PointCloud {
        points: source_obj
            .iter()
            .map(|p| f32v((camera_from_object * Point3::from(*p)).coords))
            .collect(),
        normals: None,
        colors: None,
    };
    let turn = {
        let c = Vector3::new(ax, ay, 0.0);
        let q = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 15f64.to_radians());
        Isometry3::from_parts(Translation3::from(c - q * c), q)
    };
    let slide = pose([0.0, 0.0, 0.003], [0.0, 0.0, 1.0], 0.0);
    let offset = pose([0.004, 0.002, 0.0], [0.0, 0.0, 1.0], 0.0);
    let init = turn * slide * offset * truth;
    let target = IcpTarget::new(target).unwrap();
    let params = IcpParams {
        max_distance: 0.02,
        min_distance: 0.003,
        degenerate_ratio: 0.035,
        ..IcpParams::default()
    };
    let held = register(&source, &target, &init, &params).unwrap();
    assert_eq!(held.held.len(), 2, "{held:?}");
    // Compared as the tracker reports it, the object in the camera frame.
    let expected = (turn * slide * truth).inverse();
    let (dt, dr) = pose_error(&held.target_from_source.inverse(), &expected);
    assert!(
        dt < 2e-4 && dr.to_degrees() < 0.15,
        "{} mm {} deg: {:?}",
        dt * 1e3,
        dr.to_degrees(),
        held.held
    );
    assert!(
        matches!(held.held[0], Held::Turn(u) if u.z.abs() > 0.999),
        "{:?}",
        held.held
    );
    assert!(
        matches!(held.held[1], Held::Slide(s) if s.z.abs() > 0.999),
        "{:?}",
        held.held
    );
    // The seed itself is off by the offset: the held result moved.
    let (dt0, _) = pose_error(&init.inverse(), &expected);
    assert!(dt0 > 4e-3, "{dt0}");
}

/// Line-of-sight correspondences against Euclidean ones on the real drill
/// at 2 m, seen with noise along the camera's rays (6 mm: the D435's
/// 16.5 mm at 2 m pooled over 3 x 3 pixels), registered from the truth
/// with the tracker's gates at 2 m, 24 poses. A Euclidean nearest
/// neighbour pairs a point pushed behind the surface with the nearest side
/// wall: the pull turns the estimate away from the truth it started at.
#[test]
fn ray_scaled_correspondences_stay_at_the_truth_where_euclidean_ones_drift() {
    let (mesh, _) = mesh::load(&ycb_mesh("ycb_035_power_drill.stl"), Units::Metres).unwrap();
    let model = sample_surface(&mesh, 4000, 1, |_| [0.5, 0.5, 0.5]).unwrap();
    let dense = sample_surface(&mesh, 40000, 2, |_| [0.5, 0.5, 0.5]).unwrap();
    let cam = camera();
    let params = |ray_scale| IcpParams {
        max_distance: 0.16,
        min_distance: 0.016,
        distance_shrink: 0.7,
        ray_scale,
        ..IcpParams::default()
    };
    let (mut euclid, mut ray) = (Vec::new(), Vec::new());
    for k in 0..24u64 {
        let mut rng = SplitMix64(40 + k);
        let axis = [
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
            rng.uniform() - 0.5,
        ];
        let camera_from_object = pose([0.0, 0.0, 2.0], axis, 180.0 * rng.uniform());
        // About 250 scene points (a pooled crop's count), each moved along
        // its ray by N(0, 6 mm).
        let seen = visible_part(&dense, &cam, &camera_from_object, 2.0 * dense.spacing);
        let step = (seen.len() / 250).max(1);
        let mut scene = PointCloud::default();
        for p in seen.points.iter().step_by(step) {
            let c = camera_from_object * Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            let (a, b) = (rng.uniform().max(1e-12), rng.uniform());
            let e = 0.006 * (-2.0 * a.ln()).sqrt() * (2.0 * PI * b).cos();
            let q = c.coords * (1.0 + e / c.coords.norm());
            scene.points.push([q.x as f32, q.y as f32, q.z as f32]);
        }
        let target = IcpTarget::new(visible_part(
            &model,
            &cam,
            &camera_from_object,
            2.0 * model.spacing,
        ))
        .unwrap();
        let truth = camera_from_object.inverse();
        for (s, out) in [(1.0, &mut euclid), (0.5, &mut ray)] {
            let r = register(&scene, &target, &truth, &params(s)).unwrap();
            let (_, dr) = pose_error(&r.target_from_source.inverse(), &camera_from_object);
            out.push(dr.to_degrees());
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    println!("rotation error (deg), Euclidean {euclid:?}, ray-scaled {ray:?}");
    // Measured: 1.98 deg mean against 2.76, better in 20 of 24 poses. Were
    // the two alike, 16 or more of 24 would happen 3 % of the time.
    let better = ray.iter().zip(&euclid).filter(|(r, e)| r < e).count();
    assert!(better >= 16, "{better}/24: {ray:?} vs {euclid:?}");
    assert!(mean(&ray) < 0.85 * mean(&euclid), "{ray:?} vs {euclid:?}");
}
