//! `perception::pipeline` and the pipeline vision of `sim::world`: the
//! prior's box against a hand projection, and the separation of the
//! simulated camera from the vision: what the vision reports is a function
//! of the rendered images and the estimated camera pose alone. The true
//! object pose is moved between frames (jumps the vision can only learn of
//! from the images); a fresh perceiver fed the same frames must give the
//! same measurements, bit for bit, and those measurements must follow the
//! jumps.

use aerograsp::flight::{Flight, Scenario, VisionMode};
use aerograsp::mission::{Clock, VisionSource};
use aerograsp::perception::cloud::CameraInfo;
use aerograsp::perception::pipeline::{prior_box, Prior};
use aerograsp::sim::world::{perceiver, Visual};
use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion};

#[test]
fn the_prior_box_is_the_projected_cube() {
    // A camera at the origin looking along its z: the cube of half-size
    // 0.1 about a point 1 m ahead spans fx * 0.1 / 0.9 pixels each side of
    // the centre at its near face.
    let cam = CameraInfo::pinhole(640, 480, 600.0, 600.0, 320.0, 240.0);
    let world_from_camera = Isometry3::identity();
    let prior = Prior {
        world_point: Point3::new(0.0, 0.0, 1.0),
        radius_m: 0.1,
    };
    let b = prior_box(&prior, &world_from_camera, &cam).expect("a box");
    let half = 600.0 * 0.1 / 0.9;
    assert!((b.u_min - (320.0 - half)).abs() < 1e-9, "{b:?}");
    assert!((b.u_max - (320.0 + half)).abs() < 1e-9, "{b:?}");
    assert!((b.v_min - (240.0 - half)).abs() < 1e-9, "{b:?}");
    assert!((b.v_max - (240.0 + half)).abs() < 1e-9, "{b:?}");
    // Behind the camera: no box; far to the side: clipped away.
    for p in [Point3::new(0.0, 0.0, -1.0), Point3::new(5.0, 0.0, 1.0)] {
        let q = Prior {
            world_point: p,
            ..prior
        };
        assert!(prior_box(&q, &world_from_camera, &cam).is_none(), "{p}");
    }
    // Seen from a moved camera: the box of the point in that camera.
    let moved = Isometry3::translation(0.2, 0.0, 0.0);
    let b2 = prior_box(&prior, &moved, &cam).expect("a box");
    let shift = 600.0 * 0.2 / 0.9;
    assert!((b2.u_min - (320.0 - half - shift)).abs() < 1e-9, "{b2:?}");
}

#[test]
fn the_vision_sees_only_the_images_and_the_estimated_camera_pose() {
    let (mesh, watertight, planner, object) = crate::util::clamp_6dof();
    let mut sc = Scenario::default();
    sc.vision.mode = VisionMode::Pipeline;
    // The autopilot's estimate is off the truth (noise and drift): the
    // vision is handed the estimate, and its replay must be too.
    sc.uav.pose_sigma_m = 0.002;
    sc.uav.pose_drift_m_per_sqrt_s = 0.01;
    let centre = Point3::from(object.contact_model.center);
    // The UAV stays landed; the object is placed 0.7 m along the camera's
    // optical axis, where the prior says it is.
    let flight0 = Flight {
        scenario: &sc,
        planner: &planner,
        object: &object,
        visual: None,
    };
    let mut sc_mode = sc.clone();
    sc_mode.vision.mode = VisionMode::Model;
    let probe = Flight {
        scenario: &sc_mode,
        ..flight0
    }
    .world(1)
    .unwrap();
    let world_from_camera = probe.world_from_body() * probe.body_from_camera();
    let ahead = world_from_camera * Translation3::new(0.0, 0.0, 0.7);
    let visual = Visual {
        mesh: &mesh,
        closed: watertight,
        appearance: None,
        detector: None,
        prior_radius_m: 0.2,
        prior: Point3::from(ahead.translation.vector),
        refine: false,
    };
    let flight = Flight {
        visual: Some(visual),
        ..flight0
    };
    let mut w = flight.world(1).unwrap();
    w.keep_handed_frames();
    // The true pose: a slow turn, with two jumps (4 cm, 25 degrees) that
    // only the images can show.
    let truth = |k: usize| {
        let jump = match k {
            0..30 => Isometry3::identity(),
            30..60 => Isometry3::from_parts(
                Translation3::new(0.04, 0.0, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 25f64.to_radians()),
            ),
            _ => Isometry3::from_parts(
                Translation3::new(-0.03, 0.02, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, -20f64.to_radians()),
            ),
        };
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.004 * k as f64);
        Isometry3::from_parts(Translation3::from(ahead.translation.vector), turn)
            * jump
            * Translation3::from(-centre.coords)
    };
    let mut observed = Vec::new();
    let mut frame = 0;
    let mut tick = 0;
    while frame < 90 {
        w.place_object(&truth(frame));
        if let Some(o) = w.poll_observation() {
            observed.push((frame, o));
            frame += 1;
        }
        w.advance(0.01);
        tick += 1;
        assert!(tick < 10_000);
    }
    let handed = w.handed_frames();
    assert_eq!(handed.len(), observed.len());
    // Replay: a fresh perceiver fed the frames and estimates alone.
    let mut fresh = perceiver(&visual, &centre).unwrap();
    let model: Vec<Point3<f64>> = mesh.vertices.iter().step_by(4).copied().collect();
    let mut measured = 0;
    let mut back_after_first = false;
    let mut moved_after_second = 0;
    // The true pose before the second jump (world), had it not jumped.
    let w_before = {
        let turn = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.004 * 59.0);
        Isometry3::from_parts(Translation3::from(ahead.translation.vector), turn)
            * Isometry3::from_parts(
                Translation3::new(0.04, 0.0, 0.0),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 25f64.to_radians()),
            )
            * Translation3::from(-centre.coords)
    };
    let true_wc = w.world_from_body() * w.body_from_camera();
    for (h, (k, o)) in handed.iter().zip(&observed) {
        let p = fresh
            .step(&h.frame.rgbd(Some(h.world_from_camera)))
            .unwrap();
        let m = p.output.measured;
        assert_eq!(
            m.map(|m| m.0),
            o.camera_from_object,
            "frame {k}: the replay differs"
        );
        if let Some((pose, cov)) = m {
            assert_eq!(cov, o.covariance, "frame {k}");
            measured += 1;
            // Before the first jump the measurement follows the truth the
            // images were rendered from, by ADD-S (in depth alone the clamp
            // is nearly symmetric); after it, it comes back to the new
            // truth; after the second, it leaves the pose before that jump.
            let t = h.frame.camera_from_object;
            let add_s = |a: &Isometry3<f64>| {
                aerograsp::report::add_s(&model, a, &pose).unwrap_or(f64::INFINITY)
            };
            if *k < 30 {
                assert!(add_s(&t) < 0.005, "frame {k}: ADD-S {} m", add_s(&t));
            } else if *k < 60 {
                back_after_first |= add_s(&t) < 0.005;
            } else if add_s(&(true_wc.inverse() * w_before)) > 0.01 {
                moved_after_second += 1;
            }
        }
    }
    assert!(
        back_after_first,
        "never back on the truth after the first jump"
    );
    assert!(
        moved_after_second > 5,
        "{moved_after_second} measurements left the pose before the second jump"
    );
    assert!(measured > 50, "{measured} of 90 frames measured");
    // The estimated camera pose handed over is not the truth's.
    let off = handed
        .iter()
        .map(|h| (h.world_from_camera.translation.vector - true_wc.translation.vector).norm())
        .fold(0.0, f64::max);
    assert!(off > 1e-4, "the vision was handed the true camera pose");
}
