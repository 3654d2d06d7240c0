//! The tracking loop on a moving YCB object, and `perception::tracker`
//! driven live by the simulator.

#[allow(unused_imports)]
use super::*;

#[test]
fn tracking_loop_follows_a_moving_ycb_object() {
    // The paper's loop on a simulated moving drill: each frame, the model's
    // part visible at the filter's prediction is the target, the noisy crop
    // (with outliers) the source, ICP is seeded with the prediction, and
    // its inverted result and covariance update the filter. The position
    // error against the truth must stay well under the paper's 2 cm RMSE
    // (measured: 0.25 mm, 30 of 30 updates accepted; asserted: < 5 mm).
    let (mesh, _) = mesh::load(&ycb_mesh("ycb_035_power_drill.stl"), Units::Metres).unwrap();
    let model = sample_surface(&mesh, 20000, 1, ycb_colour).unwrap();
    let scene0 = make_scene(&mesh, 4000, 0.002, 0.2, 500, false);
    let start = scene0.camera_from_object;
    let v = Vector3::new(0.05, -0.02, 0.03); // m/s in the camera frame
    let w = Vector3::new(0.0, 0.3, 0.1); // rad/s
    let truth_at = |t: f64| {
        let r = UnitQuaternion::from_scaled_axis(w * t);
        let c = start * Point3::from(scene0.centroid_in_object);
        // Rotate about the visible centroid, translate at v.
        Isometry3::from_parts(Translation3::from(c.coords + v * t), r)
            * Isometry3::from_parts(Translation3::from(-c.coords), UnitQuaternion::identity())
            * start
    };
    let mut f = PoseEkf::new(EkfParams::default());
    let params = IcpParams {
        max_distance: 0.02,
        ..ycb_params()
    };
    let dt = 1.0 / 30.0;
    let mut sq = 0.0;
    let mut n = 0;
    let mut accepted = 0;
    let mut rng = SplitMix64(99);
    let mut predicted = start; // the first frame is seeded with the truth
    for k in 0..30 {
        let t = k as f64 * dt;
        let truth = truth_at(t);
        // The crop at this frame (the object moved: regenerate the scene).
        let scene = make_scene_at(&mesh, &truth, 4000, 0.002, 0.2, 600 + k, &mut rng, false).cloud;
        if k > 0 {
            f.predict(t).unwrap();
            predicted = f.pose().unwrap();
        }
        let visible = visible_part(&model, &camera(), &predicted, 2.0 * model.spacing);
        let target = IcpTarget::new(visible).unwrap();
        let r = register(&scene, &target, &predicted.inverse(), &params).unwrap();
        let (camera_from_object, cov) =
            invert_pose_covariance(&r.target_from_source, &r.covariance);
        // ICP's sigma^2 H^-1 ignores correlated errors; floor it at 1 mm / 0.5 deg.
        let mut cov = cov;
        for i in 0..3 {
            cov[(i, i)] = cov[(i, i)].max(1e-6);
            cov[(i + 3, i + 3)] = cov[(i + 3, i + 3)].max(0.0087f64.powi(2));
        }
        let o = f.update(t, &camera_from_object, &cov).unwrap();
        accepted += matches!(
            o,
            UpdateOutcome::Accepted { .. } | UpdateOutcome::Initialised
        ) as usize;
        let (dp, _) = pose_error(&f.pose().unwrap(), &truth);
        sq += dp * dp;
        n += 1;
    }
    let rmse = (sq / n as f64).sqrt();
    println!(
        "tracking: position RMSE {:.2} mm, {accepted}/30 accepted, velocity {:?}",
        rmse * 1e3,
        f.velocities()
    );
    assert!(rmse < 0.005, "RMSE {rmse} m");
    assert!(accepted >= 27, "{accepted}/30");
    let (ve, _) = f.velocities();
    assert!((ve - v).norm() < 0.05, "{ve} vs {v}");
}

/// `perception::tracker` driven live by the simulator (`sim::Scene::frame`,
/// no bag), as a mission calls it; scored against the scene's true
/// `camera_from_object`.
mod tracker {
    use aerograsp::mesh::{self, Units};
    use aerograsp::perception::cloud::{CameraInfo, DepthImage, PixelBox};
    use aerograsp::perception::ekf::TrackState;
    use aerograsp::perception::tracker::{
        Measurement, RegionSource, RgbdFrame, Tracker, TrackerError, TrackerParams,
    };
    use aerograsp::sim::motion::ObjectTrajectory;
    use aerograsp::sim::Scene;
    use nalgebra::{Isometry3, Point3, UnitQuaternion, Vector3};

    use crate::util::ycb_mesh;

    fn drill_scene(radius: f64) -> (Scene, Tracker) {
        let (m, rep) = mesh::load(&ycb_mesh("ycb_035_power_drill.stl"), Units::Metres).unwrap();
        let object = ObjectTrajectory::Circle {
            center: Point3::new(1.1, 0.0, 1.45),
            radius,
            period_s: 4.0,
            rotation: UnitQuaternion::identity(),
        };
        let mut scene = Scene::new(m.clone(), object);
        scene.closed_mesh = rep.watertight;
        scene.hover.amplitude_m = 0.05;
        scene.hover.frequency_hz = 1.0;
        scene.seed = 5;
        let i = scene.intrinsics;
        let cam = CameraInfo::pinhole(i.width, i.height, i.fx, i.fy, i.cx, i.cy);
        let tracker = Tracker::from_mesh(&m, cam, TrackerParams::default()).unwrap();
        (scene, tracker)
    }

    fn errors(e: &Isometry3<f64>, g: &Isometry3<f64>) -> (f64, f64) {
        (
            (e.translation.vector - g.translation.vector).norm(),
            (g.rotation.inverse() * e.rotation).angle().to_degrees(),
        )
    }

    #[test]
    fn tracker_follows_a_moving_drill_under_sway_from_live_frames() {
        let (scene, mut tracker) = drill_scene(0.15);
        // Seeded 1 cm and 3 degrees off the truth.
        let g0 = scene.camera_from_object(0.0);
        tracker.init(
            Isometry3::translation(0.01, -0.005, 0.005)
                * g0
                * UnitQuaternion::from_scaled_axis(Vector3::y() * 3f64.to_radians()),
        );
        let (mut sq_p, mut sq_r, mut n, mut ignored) = (0.0, 0.0, 0, 0);
        for k in 0..45u64 {
            let t = k as f64 / 30.0;
            let f = scene.frame(t, k);
            let frame = f.rgbd(None);
            // Every 5th frame a "detector" box in the far corner, on nothing.
            let hint = (k % 5 == 4).then_some(PixelBox {
                u_min: 0.0,
                v_min: 0.0,
                u_max: 40.0,
                v_max: 40.0,
            });
            let out = tracker.step(&frame, hint).unwrap();
            if hint.is_some() {
                assert!(out.hint_ignored, "frame {k}");
                assert_eq!(out.region_source, RegionSource::Projected);
                ignored += 1;
            }
            assert_eq!(
                out.state,
                TrackState::Tracking,
                "frame {k}: {:?} {:?}",
                out.measurement,
                out.region
            );
            if k >= 3 {
                let (p, r) = errors(&out.estimate.unwrap(), &f.camera_from_object);
                sq_p += p * p;
                sq_r += r * r;
                n += 1;
            }
        }
        let (rp, rr) = ((sq_p / n as f64).sqrt(), (sq_r / n as f64).sqrt());
        assert!(rp < 0.005, "position RMSE {rp} m");
        assert!(rr < 2.0, "rotation RMSE {rr} deg");
        assert_eq!(ignored, 9);
    }

    /// Position and rotation RMSE of a static drill under 5 cm / 1 Hz sway
    /// over 60 frames (from the 3rd), with or without the camera's pose.
    fn static_drill_under_sway(with_reference: bool) -> (f64, f64) {
        let (mut scene, mut tracker) = drill_scene(0.15);
        scene.object = ObjectTrajectory::Static(Isometry3::translation(1.1, 0.0, 1.45));
        tracker.init(scene.camera_from_object(0.0));
        let (mut sq_p, mut sq_r, mut n) = (0.0, 0.0, 0);
        for k in 0..60u64 {
            let t = k as f64 / 30.0;
            let f = scene.frame(t, k);
            let frame = f.rgbd(with_reference.then(|| scene.world_from_camera(t)));
            let out = tracker.step(&frame, None).unwrap();
            assert_eq!(out.state, TrackState::Tracking, "frame {k}");
            if k >= 3 {
                let (p, r) = errors(&out.estimate.unwrap(), &f.camera_from_object);
                sq_p += p * p;
                sq_r += r * r;
                n += 1;
            }
        }
        ((sq_p / n as f64).sqrt(), (sq_r / n as f64).sqrt())
    }

    #[test]
    fn tracker_with_the_camera_pose_filters_in_the_world_and_stays_on_the_truth() {
        let (p_cam, r_cam) = static_drill_under_sway(false);
        let (p_world, r_world) = static_drill_under_sway(true);
        assert!(
            p_world < 0.005 && r_world < 2.0,
            "{p_world} m {r_world} deg"
        );
        assert!(p_cam < 0.005 && r_cam < 2.0, "{p_cam} m {r_cam} deg");
        // A still object in a still frame: the filter averages instead of
        // chasing the sway.
        assert!(p_world < p_cam, "world {p_world} m, camera {p_cam} m");
    }

    #[test]
    fn tracker_reacquires_from_a_box_after_the_object_leaves_the_view() {
        // A 0.45 m circle at 1 m leaves the view and comes back. Seeded once
        // at the start; afterwards only a box around the object while it is
        // in view (a perfect detector: the model's box at the true pose).
        let (scene, mut tracker) = drill_scene(0.45);
        tracker.init(scene.camera_from_object(0.0));
        let (mut lost, mut reacq) = (0, 0);
        let mut after: Vec<f64> = vec![];
        let mut since: Option<usize> = None;
        for k in 0..120u64 {
            let t = k as f64 / 30.0;
            let f = scene.frame(t, k);
            let frame = f.rgbd(None);
            let hint = if f.object_pixels > 500 {
                tracker.projected_box(&f.camera_from_object).map(|b| b.0)
            } else {
                None
            };
            let out = tracker.step(&frame, hint).unwrap();
            lost += out.became_lost as usize;
            if out.reacquired {
                reacq += 1;
                since = Some(0);
            }
            // From the 5th frame after a re-acquisition until the track
            // next stops Tracking.
            if out.state != TrackState::Tracking {
                since = None;
            }
            if let (Some(s), Some(e)) = (since.as_mut(), out.estimate) {
                if *s >= 5 {
                    after.push(errors(&e, &f.camera_from_object).0);
                }
                *s += 1;
            }
        }
        assert!(lost >= 1, "never lost");
        // The last episode may still be out of view when the sequence ends.
        assert!(
            reacq >= 1 && reacq + 1 >= lost,
            "re-acquired {reacq} of {lost}"
        );
        assert!(
            after.len() >= 10,
            "{} frames after re-acquisition",
            after.len()
        );
        let rmse = (after.iter().map(|x| x * x).sum::<f64>() / after.len() as f64).sqrt();
        assert!(rmse < 0.01, "RMSE after re-acquisition {rmse} m");
    }

    #[test]
    fn tracker_refuses_images_of_the_wrong_size_and_time_going_back() {
        let (scene, mut tracker) = drill_scene(0.0);
        let f = scene.frame(0.0, 0);
        let short = vec![0u16; 10];
        let e = tracker
            .step(
                &RgbdFrame {
                    t: 0.0,
                    depth: DepthImage::Millimetres(&short),
                    rgb: None,
                    world_from_camera: None,
                },
                None,
            )
            .unwrap_err();
        assert!(
            matches!(e, TrackerError::ImageSize { what: "depth", .. }),
            "{e}"
        );
        assert_eq!(e.to_string().lines().count(), 1);
        let frame = |t| RgbdFrame {
            t,
            depth: DepthImage::Millimetres(&f.depth_mm),
            rgb: Some(&f.rgb[..30]),
            world_from_camera: None,
        };
        assert!(matches!(
            tracker.step(&frame(0.0), None),
            Err(TrackerError::ImageSize { what: "rgb", .. })
        ));
        tracker.init(scene.camera_from_object(0.0));
        let ok = RgbdFrame {
            t: 1.0,
            depth: DepthImage::Millimetres(&f.depth_mm),
            rgb: Some(&f.rgb),
            world_from_camera: None,
        };
        assert_eq!(tracker.step(&ok, None).unwrap().state, TrackState::Tracking);
        let back = RgbdFrame { t: 0.5, ..ok };
        assert!(matches!(
            tracker.step(&back, None),
            Err(TrackerError::Time(_))
        ));
        let with_ref = RgbdFrame {
            t: 1.1,
            world_from_camera: Some(Isometry3::identity()),
            ..ok
        };
        let e = tracker.step(&with_ref, None).unwrap_err();
        assert!(matches!(e, TrackerError::MixedReference), "{e}");
    }

    /// A still object (`mesh`, a file in datasets/) `distance` metres in front of
    /// the hover camera, swaying `sway` metres at 1 Hz, noise seed `seed`,
    /// and a tracker of its mesh with `params`.
    fn still_object(
        mesh: &str,
        distance: f64,
        sway: f64,
        seed: u64,
        params: TrackerParams,
    ) -> (Scene, Tracker) {
        let (m, rep) = mesh::load(&ycb_mesh(mesh), Units::Metres).unwrap();
        let probe = Scene::new(m.clone(), ObjectTrajectory::Static(Isometry3::identity()));
        let at = probe.world_from_camera(0.0) * Point3::new(0.0, 0.0, distance);
        let mut scene = Scene::new(
            m.clone(),
            ObjectTrajectory::Static(Isometry3::translation(at.x, at.y, at.z)),
        );
        scene.closed_mesh = rep.watertight;
        scene.hover.amplitude_m = sway;
        scene.hover.frequency_hz = 1.0;
        scene.seed = seed;
        let i = scene.intrinsics;
        let cam = CameraInfo::pinhole(i.width, i.height, i.fx, i.fy, i.cx, i.cy);
        let tracker = Tracker::from_mesh(&m, cam, params).unwrap();
        (scene, tracker)
    }

    /// The mug 2.5 m away under the 5 cm sway.
    fn far_mug(params: TrackerParams) -> (Scene, Tracker) {
        still_object("ycb_025_mug.stl", 2.5, 0.05, 7, params)
    }

    #[test]
    fn refinement_fixes_a_far_mug_across_the_line_of_sight_from_a_shifted_seed() {
        // Seeded 5 mm across the line of sight and 2 mm along it, each
        // frame on its own (no ICP, no filter): the outline (a pixel is
        // 4 mm at 2.5 m; about 75 outline pixels, 330 with depth) and the
        // depths along the rays bring the pose back towards the truth
        // (measured 2.8 mm RMS across, single frames).
        use aerograsp::perception::icp::Held;
        use aerograsp::perception::refine::{refine, RefineMesh, RefineParams};
        let (scene, tracker) = far_mug(TrackerParams::default());
        let m = &RefineMesh::new(scene.mesh.clone());
        let (mut lateral, mut along, mut n) = (0.0, 0.0, 0);
        for k in 0..12u64 {
            let f = scene.frame(k as f64 / 30.0, k);
            let truth = f.camera_from_object;
            let seed = Isometry3::translation(0.004, -0.003, 0.002) * truth;
            let (b, _, _) = tracker
                .projected_box(&seed)
                .unwrap_or_else(|| panic!("{seed}"));
            let r = refine(
                m,
                tracker.camera(),
                DepthImage::Millimetres(&f.depth_mm),
                &b,
                &seed,
                // The turn about the mug's axis (object z), which nothing
                // shows with the handle hidden, held as the tracker would.
                &[Held::Turn(Vector3::z())],
                &RefineParams::default(),
            )
            .unwrap();
            assert!(r.contour_residuals >= 40, "{}", r.contour_residuals);
            let d = r.camera_from_object.translation.vector - truth.translation.vector;
            lateral += d.x * d.x + d.y * d.y;
            along += d.z * d.z;
            n += 1;
        }
        let (lateral, along) = ((lateral / n as f64).sqrt(), (along / n as f64).sqrt());
        assert!(
            lateral < 0.003,
            "across the line of sight {lateral} m (seed 5 mm)"
        );
        assert!(along < 0.004, "along the line of sight {along} m");
    }

    #[test]
    fn refinement_of_a_near_drill_on_every_third_pixel_lands_where_every_pixel_does() {
        // The drill at 0.5 m, lying across the view, fills a 335 x 122
        // pixel window (the default reads it on every 2nd pixel). Read on
        // every 3rd (at most 10 000 samples) and on every pixel, from a
        // seed 4 mm and 1.5 deg off, both land within 1.5 mm / 1 deg of the
        // scene's truth, and within 1 mm of each other.
        use aerograsp::perception::refine::{refine, RefineMesh, RefineParams};
        let (scene, tracker) = still_object(
            "ycb_035_power_drill.stl",
            0.5,
            0.0,
            3,
            TrackerParams::default(),
        );
        let (m, cam) = (&RefineMesh::new(scene.mesh.clone()), tracker.camera());
        let third = RefineParams {
            max_window_pixels: 10_000,
            ..RefineParams::default()
        };
        let every = RefineParams {
            max_window_pixels: usize::MAX,
            ..RefineParams::default()
        };
        for k in 0..4u64 {
            let f = scene.frame(k as f64 / 30.0, k);
            let truth = f.camera_from_object;
            let seed = Isometry3::translation(0.003, -0.002, 0.002)
                * truth
                * UnitQuaternion::from_scaled_axis(Vector3::x() * 1.5f64.to_radians());
            let (b, _, _) = tracker.projected_box(&seed).unwrap();
            // The window: the box and 8 pixels on each side.
            let window = (b.u_max - b.u_min + 17.0) * (b.v_max - b.v_min + 17.0);
            assert!(window > 4.0 * 10_000.0, "{b:?}");
            let run = |p: &RefineParams| {
                let depth = DepthImage::Millimetres(&f.depth_mm);
                refine(m, cam, depth, &b, &seed, &[], p)
                    .unwrap()
                    .camera_from_object
            };
            let (sampled, full) = (run(&third), run(&every));
            for r in [&sampled, &full] {
                let (p, a) = errors(r, &truth);
                assert!(p < 0.0015 && a < 1.0, "frame {k}: {p} m {a} deg");
            }
            let gap = (sampled.translation.vector - full.translation.vector).norm();
            assert!(gap < 0.001, "frame {k}: {gap} m apart");
        }
    }

    #[test]
    fn the_tracker_meets_5mm_and_2deg_on_a_far_mug_with_refinement_and_misses_without() {
        // The mug at 2.5 m in the camera frame of a swaying UAV: the ICP
        // alone is off across the line of sight (the depth error is 26 mm
        // per pixel, as large as the mug's curvature); refined against the
        // rendered mesh, the bounds hold against the scene's truth
        // (measured 2.5 mm / 1.7 deg, against 10.7 mm / 7.3 deg).
        let run = |params: TrackerParams| {
            let (scene, mut tracker) = far_mug(params);
            tracker.init(scene.camera_from_object(0.0));
            let (mut sq_p, mut sq_r, mut n) = (0.0, 0.0, 0);
            for k in 0..60u64 {
                let f = scene.frame(k as f64 / 30.0, k);
                let out = tracker.step(&f.rgbd(None), None).unwrap();
                if let Some(e) = out.estimate {
                    let (p, r) = errors(&e, &f.camera_from_object);
                    sq_p += p * p;
                    sq_r += r * r;
                    n += 1;
                }
            }
            assert!(n >= 57, "{n} of 60 frames with an estimate");
            ((sq_p / n as f64).sqrt(), (sq_r / n as f64).sqrt())
        };
        // Degeneracy-aware, as pose-replay runs it: the turn about the
        // mug's axis is held.
        let mut held = TrackerParams::default();
        held.icp.degenerate_ratio = 0.035;
        let (p, r) = run(held);
        let (p_icp, r_icp) = run(TrackerParams {
            refine: None,
            ..held
        });
        assert!(p < 0.005 && r < 2.0, "refined {p} m {r} deg");
        assert!(
            p < 0.75 * p_icp,
            "refined {p} m, ICP alone {p_icp} m ({r_icp} deg)"
        );
    }

    #[test]
    fn with_every_icp_fit_refused_the_refinement_from_the_seed_tracks_a_drill_at_2m() {
        // The ICP's fits are all refused (fitness can never reach 1.1): each
        // frame's measurement is then the refinement from the filter's
        // prediction alone. It keeps the drill at 2 m under the 5 cm sway
        // within the bounds against the scene's truth (measured
        // 1.66 mm / 0.61 deg).
        let params = TrackerParams {
            min_fitness: 1.1,
            ..TrackerParams::default()
        };
        let (scene, mut tracker) = still_object("ycb_035_power_drill.stl", 2.0, 0.05, 4, params);
        tracker.init(scene.camera_from_object(0.0));
        let (mut sq_p, mut sq_r, mut n) = (0.0, 0.0, 0);
        for k in 0..60u64 {
            let f = scene.frame(k as f64 / 30.0, k);
            let out = tracker.step(&f.rgbd(None), None).unwrap();
            assert!(
                matches!(out.measurement, Measurement::RefinedFromSeed { .. }),
                "frame {k}: {:?}",
                out.measurement
            );
            let (p, r) = errors(&out.estimate.unwrap(), &f.camera_from_object);
            sq_p += p * p;
            sq_r += r * r;
            n += 1;
        }
        let (p, r) = ((sq_p / n as f64).sqrt(), (sq_r / n as f64).sqrt());
        assert!(p < 0.005 && r < 2.0, "{p} m {r} deg");
    }
}
