//! The library parts real recordings need (issue 19), each against an
//! independent computation: the ROS 1 serialisation laid out by hand, the
//! rational-polynomial lens model written out here, the undistortion remap
//! against a scene drawn through that model, and the clock and rigid-body
//! calibration on trajectories made with known offsets.

use aerograsp::perception::cloud::CameraInfo;
use aerograsp::perception::undistort::Undistorter;
use aerograsp::recording::msgs::{ros2_name_of_ros1, PoseStamped, RosMessage, TfMessage};
use aerograsp::recording::tum::TumPose;
use aerograsp::report::calibrate::{calibrate, CalibrateOptions, Sample};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

/// ROS 1 bytes of a `geometry_msgs/PoseStamped`, laid out by hand: seq,
/// secs, nsecs, frame_id (length, bytes, no NUL), then seven packed f64.
fn ros1_pose_stamped(seq: u32, secs: u32, nsecs: u32, frame: &str, v: [f64; 7]) -> Vec<u8> {
    let mut b = Vec::new();
    b.extend(seq.to_le_bytes());
    b.extend(secs.to_le_bytes());
    b.extend(nsecs.to_le_bytes());
    b.extend((frame.len() as u32).to_le_bytes());
    b.extend(frame.as_bytes());
    for x in v {
        b.extend(x.to_le_bytes());
    }
    b
}

#[test]
fn ros1_messages_decode_from_their_packed_layout() {
    // An odd-length frame name: CDR would pad the f64s to 8, ROS 1 does not.
    let v = [0.5, -1.25, 2.0, 0.0, 0.0, 0.6, 0.8];
    let bytes = ros1_pose_stamped(7, 1_700_000_000, 123_456_789, "/world", v);
    assert_eq!(bytes.len(), 4 + 8 + 4 + 6 + 56);
    let m = PoseStamped::decode_ros1(&bytes).unwrap();
    assert_eq!(m.header.frame_id, "/world");
    assert_eq!(m.header.stamp.sec, 1_700_000_000);
    assert_eq!(m.header.stamp.nanosec, 123_456_789);
    assert_eq!(m.pose.position.x, 0.5);
    assert_eq!(m.pose.position.y, -1.25);
    assert_eq!(m.pose.orientation.w, 0.8);
    // A TFMessage of two transforms: a count, then each TransformStamped.
    let mut tf = 2u32.to_le_bytes().to_vec();
    for (child, x) in [("kinect", 1.0), ("drill", 2.0)] {
        tf.extend(
            ros1_pose_stamped(0, 5, 0, "world", [x, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0])[..4 + 8 + 4 + 5]
                .iter(),
        );
        tf.extend((child.len() as u32).to_le_bytes());
        tf.extend(child.as_bytes());
        for c in [x, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0] {
            tf.extend(f64::to_le_bytes(c));
        }
    }
    let m = TfMessage::decode_ros1(&tf).unwrap();
    assert_eq!(m.transforms.len(), 2);
    assert_eq!(m.transforms[1].child_frame_id, "drill");
    assert_eq!(m.transforms[1].header.frame_id, "world");
    assert_eq!(m.transforms[1].transform.translation.x, 2.0);
    // Cut one byte short: an error, not a panic.
    assert!(PoseStamped::decode_ros1(&bytes[..bytes.len() - 1]).is_err());
    // Type names: ROS 1's to ROS 2's, tf's old name to tf2's.
    assert_eq!(
        ros2_name_of_ros1("sensor_msgs/Image"),
        "sensor_msgs/msg/Image"
    );
    assert_eq!(ros2_name_of_ros1("tf/tfMessage"), "tf2_msgs/msg/TFMessage");
    assert_eq!(
        ros2_name_of_ros1("sensor_msgs/msg/Image"),
        "sensor_msgs/msg/Image"
    );
}

/// Azure Kinect-like colour coefficients `[k1, k2, p1, p2, k3, k4, k5, k6]`.
const AZURE: [f64; 8] = [0.45, -2.5, 0.0006, -0.0004, 1.4, 0.33, -2.3, 1.33];

/// OpenCV's rational model, written out independently of the library.
fn rational(d: &[f64; 8], x: f64, y: f64) -> (f64, f64) {
    let [k1, k2, p1, p2, k3, k4, k5, k6] = *d;
    let r2 = x * x + y * y;
    let (r4, r6) = (r2 * r2, r2 * r2 * r2);
    let f = (1.0 + k1 * r2 + k2 * r4 + k3 * r6) / (1.0 + k4 * r2 + k5 * r4 + k6 * r6);
    (
        x * f + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x),
        y * f + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y,
    )
}

fn azure_camera() -> CameraInfo {
    let mut cam = CameraInfo::pinhole(320, 240, 245.0, 245.0, 160.3, 119.7);
    cam.distortion = AZURE;
    cam
}

#[test]
fn the_rational_model_matches_its_formula_and_inverts() {
    let cam = azure_camera();
    let mut worst: f64 = 0.0;
    for i in -12..=12 {
        for j in -9..=9 {
            let (x, y) = (i as f64 * 0.05, j as f64 * 0.05);
            let (a, b) = cam.distort(x, y);
            let (ea, eb) = rational(&AZURE, x, y);
            assert!((a - ea).abs() < 1e-14 && (b - eb).abs() < 1e-14, "{x},{y}");
            let (u, v) = cam.undistort(a, b);
            worst = worst.max((u - x).abs().max((v - y).abs()));
        }
    }
    assert!(worst < 1e-10, "undistort(distort(x)) off by {worst}");
}

#[test]
fn undistorting_a_scene_drawn_through_the_lens_gives_the_pinhole_scene() {
    let cam = azure_camera();
    // The scene: a plane tilted about y, depth z(X/Z) = 1 / (1 - 0.4 X/Z)
    // (metres), and a colour that is a function of the ray, so that both
    // are known at any ray.
    let depth_of = |x: f64| 1.0 / (1.0 - 0.4 * x);
    let colour_of = |x: f64, y: f64| [((x + 1.0) * 120.0) as u8, ((y + 1.0) * 120.0) as u8, 77];
    // The distorted camera's image: each of its pixels sees the ray whose
    // distortion lands on it (the inverse by bisection-free Newton here is
    // the library's; the drawing below only needs the forward formula, so
    // the image is drawn forward: supersampled rays splatted to pixels).
    let (w, h) = (cam.width as usize, cam.height as usize);
    let mut dist_depth = vec![f32::NAN; w * h];
    let mut dist_rgb = vec![0u8; w * h * 3];
    let mut best = vec![f64::INFINITY; w * h];
    let n = 4; // rays per pinhole pixel and axis
    for vv in 0..(h * n) {
        for uu in 0..(w * n) {
            let (u, v) = (
                (uu as f64 + 0.5) / n as f64 - 0.5,
                (vv as f64 + 0.5) / n as f64 - 0.5,
            );
            let (x, y) = ((u - cam.cx) / cam.fx, (v - cam.cy) / cam.fy);
            let (xd, yd) = rational(&AZURE, x, y);
            let (pu, pv) = (cam.fx * xd + cam.cx, cam.fy * yd + cam.cy);
            let (iu, iv) = (pu.round(), pv.round());
            if iu < 0.0 || iv < 0.0 || iu >= w as f64 || iv >= h as f64 {
                continue;
            }
            let k = iv as usize * w + iu as usize;
            let off = (pu - iu).powi(2) + (pv - iv).powi(2);
            if off < best[k] {
                best[k] = off;
                dist_depth[k] = depth_of(x) as f32;
                dist_rgb[k * 3..k * 3 + 3].copy_from_slice(&colour_of(x, y));
            }
        }
    }
    let und = Undistorter::new(&cam).expect("distorted");
    assert!(!und.camera().is_distorted());
    let depth = und.depth(&dist_depth, f32::NAN).unwrap();
    let rgb = und.rgb(&dist_rgb).unwrap();
    // Each pinhole pixel now holds the scene at its own ray, to the
    // nearest-pixel sampling of the distorted image (half a pixel); the
    // distorted image itself does not (the lens moves the corners by
    // pixels).
    let off = |depth: &[f32], rgb: &[u8]| {
        let (mut checked, mut bad) = (0, 0);
        for v in 8..h - 8 {
            for u in 8..w - 8 {
                let k = v * w + u;
                if !depth[k].is_finite() {
                    continue;
                }
                let x = (u as f64 - cam.cx) / cam.fx;
                let y = (v as f64 - cam.cy) / cam.fy;
                let dz = (depth[k] as f64 - depth_of(x)).abs();
                let slope = 0.4 * depth_of(x).powi(2) / cam.fx; // dz per pixel
                let c = colour_of(x, y);
                let dc = (rgb[k * 3] as f64 - c[0] as f64)
                    .abs()
                    .max((rgb[k * 3 + 1] as f64 - c[1] as f64).abs());
                checked += 1;
                if dz > 1.5 * slope + 1e-6 || dc > 3.0 {
                    bad += 1;
                }
            }
        }
        (checked, bad)
    };
    let (checked, bad) = off(&depth, &rgb);
    assert!(checked > (w - 16) * (h - 16) * 9 / 10, "{checked}");
    assert!(bad * 200 < checked, "{bad} of {checked} pixels off");
    let (checked_raw, bad_raw) = off(&dist_depth, &dist_rgb);
    assert!(
        bad_raw * 5 > checked_raw,
        "{bad_raw} of {checked_raw}: the lens should move pixels"
    );
    // A wrong-sized image is refused, not a panic.
    assert!(und.depth(&dist_depth[1..], f32::NAN).is_none());
    assert!(und.rgb(&dist_rgb[3..]).is_none());
}

/// A smooth `camera_from_marker` motion: a sway in all three axes and a
/// slow turn, as a hovering UAV sees a held object.
fn motion(t: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(
            0.04 * (2.0 * t).sin(),
            0.03 * (1.3 * t + 0.4).sin(),
            1.0 + 0.05 * (0.9 * t).cos(),
        ),
        UnitQuaternion::from_scaled_axis(Vector3::new(
            0.1 * (0.7 * t).sin(),
            0.15 * (1.1 * t).cos(),
            0.2 * (0.5 * t).sin(),
        )),
    )
}

#[test]
fn known_clock_and_marker_offsets_are_recovered_from_a_noisy_track() {
    let clock = 0.040; // the mocap clock ahead of the camera's
    let marker_from_mesh = Isometry3::from_parts(
        Translation3::new(-0.006, 0.005, -0.0058),
        UnitQuaternion::from_axis_angle(
            &nalgebra::Unit::new_normalize(Vector3::new(1.0, 2.0, 2.0)),
            -3f64.to_radians(),
        ),
    );
    // Mocap samples at 120 Hz on its own clock; the track at 30 Hz on the
    // camera's, with 1 mm / 0.3 degree noise and a few gross outliers.
    let mocap: Vec<TumPose> = (0..(6 * 120))
        .map(|k| {
            let tm = k as f64 / 120.0;
            TumPose {
                t: tm,
                pose: motion(tm - clock),
            }
        })
        .collect();
    let mut rng = aerograsp::rng::SplitMix64::new(11);
    let track: Vec<Sample> = (3..(5 * 30))
        .map(|k| {
            let t = k as f64 / 30.0;
            let n = |s: f64, rng: &mut aerograsp::rng::SplitMix64| s * rng.normal();
            let noise = Isometry3::from_parts(
                Translation3::new(n(1e-3, &mut rng), n(1e-3, &mut rng), n(1e-3, &mut rng)),
                UnitQuaternion::from_scaled_axis(Vector3::new(
                    n(0.005, &mut rng),
                    n(0.005, &mut rng),
                    n(0.005, &mut rng),
                )),
            );
            let mut pose = motion(t) * marker_from_mesh * noise;
            if k % 37 == 0 {
                pose.translation.vector.x += 0.05; // a bad frame
            }
            let mut s = Sample::new(t, pose);
            if k % 2 == 0 {
                // Every other frame does not fix its turn about the mesh's
                // z axis: that frame's estimate is 5 degrees off about it
                // (held at a biased prediction) and must not count there.
                s.camera_from_mesh *=
                    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 5f64.to_radians());
                s.unfixed_turns.push(Vector3::z());
            }
            s
        })
        .collect();
    let truth = |t: f64| aerograsp::recording::tum::interpolate(&mocap, t, 0.02);
    let c = calibrate(&track, truth, &CalibrateOptions::default()).unwrap();
    assert!((c.clock_s - clock).abs() < 0.002, "clock {}", c.clock_s);
    let e = marker_from_mesh.inverse() * c.marker_from_mesh;
    assert!(e.translation.vector.norm() < 1e-3, "{e}");
    assert!(e.rotation.angle().to_degrees() < 0.2, "{e}");
    // Clock alone (the marker at the mesh): the clock still comes out.
    let track0: Vec<Sample> = track
        .iter()
        .map(|p| Sample {
            camera_from_mesh: p.camera_from_mesh * marker_from_mesh.inverse(),
            ..p.clone()
        })
        .collect();
    let opts = CalibrateOptions {
        object: false,
        ..CalibrateOptions::default()
    };
    let c0 = calibrate(&track0, truth, &opts).unwrap();
    assert!((c0.clock_s - clock).abs() < 0.002, "clock {}", c0.clock_s);
    assert_eq!(c0.marker_from_mesh, Isometry3::identity());
    // Too few frames with truth over the range: None.
    assert!(calibrate(&track[..5], truth, &CalibrateOptions::default()).is_none());
}
