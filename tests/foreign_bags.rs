//! Recordings laid out as other drivers write them (issue 19): a
//! `sim-record` bag rewritten the way realsense-ros 4.x and a mocap node
//! publish it: `/camera/camera/...` topics, bgr8 colour, 32FC1 depth in
//! metres, a `base_link -> camera_link -> camera_color_frame ->
//! camera_color_optical_frame` TF chain with one link on `/tf` (time
//! stamped), and motion capture at 10 Hz as nav_msgs/Odometry (the UAV) and
//! geometry_msgs/TransformStamped (the object). `pose-replay` must find
//! the frames, bridge the 10 Hz mocap and track as on the original bag.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use aerograsp::recording::msgs::{
    CameraInfo, CompressedImage, Header, Image, Odometry, PoseStamped, PoseWithCovariance,
    TfMessage, Transform, TransformStamped,
};
use aerograsp::recording::{topics, Bag, BagWriter, WriteOptions};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

use crate::util::{aerograsp, json, stderr, ycb_mesh};

const DRILL: &str = "ycb_035_power_drill.stl";
const COLOR: &str = "/camera/camera/color/image_raw";
const DEPTH: &str = "/camera/camera/aligned_depth_to_color/image_raw";
const INFO: &str = "/camera/camera/color/camera_info";
const OPTICAL: &str = "camera_color_optical_frame";

fn record(dir: &Path) -> PathBuf {
    let out = dir.join("drill.mcap");
    let o = aerograsp(&[
        "sim-record",
        "--mesh",
        ycb_mesh(DRILL).to_str().unwrap(),
        "--trajectory",
        "front:1.0",
        "--duration",
        "1.5",
        "--seed",
        "3",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    out
}

fn tf(parent: &str, child: &str, ns: u64, pose: &Isometry3<f64>) -> TransformStamped {
    TransformStamped {
        header: Header::new(ns, parent),
        child_frame_id: child.into(),
        transform: Transform::from(pose),
    }
}

/// How [`rewrite`] lays the bag out.
#[derive(Clone, Copy, Default)]
struct Layout {
    /// Leave the `camera_link -> camera_color_frame` link out.
    drop_link: bool,
    /// Colour as CompressedImage PNG and depth as compressedDepth PNG
    /// (16UC1) instead of raw bgr8 and 32FC1.
    compressed: bool,
    /// Add a second depth topic as good as the first (ambiguous).
    second_depth: bool,
}

fn png(img: image::DynamicImage) -> Vec<u8> {
    let mut out = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .unwrap();
    out
}

/// Rewrites `src` realsense-style into `dst`.
fn rewrite(src: &Path, dst: &Path, layout: Layout) {
    let drop_link = layout.drop_link;
    let bag = Bag::open(src).unwrap();
    let body_from_optical = bag
        .read::<TfMessage>(topics::TF_STATIC)
        .unwrap()
        .next()
        .unwrap()
        .unwrap()
        .msg
        .transforms[0]
        .transform
        .to_isometry()
        .unwrap();
    // The realsense chain: camera_link -> color frame 15 mm to the side,
    // color frame -> optical frame the ROS optical rotation.
    let link_from_color = Isometry3::from_parts(
        Translation3::new(0.0, 0.015, 0.0),
        UnitQuaternion::identity(),
    );
    let color_from_optical = Isometry3::from_parts(
        Translation3::identity(),
        UnitQuaternion::from_euler_angles(
            -std::f64::consts::FRAC_PI_2,
            0.0,
            -std::f64::consts::FRAC_PI_2,
        ),
    );
    let base_from_link = body_from_optical * (link_from_color * color_from_optical).inverse();
    let mut w = BagWriter::create(dst, WriteOptions::default()).unwrap();
    let m = BTreeMap::new();
    let tc = w.add_topic::<Image>(COLOR, &m).unwrap();
    let td = w.add_topic::<Image>(DEPTH, &m).unwrap();
    let tcc = w
        .add_topic::<CompressedImage>(&format!("{COLOR}/compressed"), &m)
        .unwrap();
    let tdc = w
        .add_topic::<CompressedImage>(&format!("{DEPTH}/compressedDepth"), &m)
        .unwrap();
    let td2 = w
        .add_topic::<Image>("/camera/camera2/aligned_depth_to_color/image_raw", &m)
        .unwrap();
    let ti = w.add_topic::<CameraInfo>(INFO, &m).unwrap();
    let ts = w.add_topic::<TfMessage>("/tf_static", &m).unwrap();
    let tt = w.add_topic::<TfMessage>("/tf", &m).unwrap();
    let tu = w
        .add_topic::<Odometry>("/mocap/base_link/odom", &m)
        .unwrap();
    let to = w.add_topic::<TransformStamped>("/mocap/drill", &m).unwrap();
    let statics = TfMessage {
        transforms: vec![
            tf("base_link", "camera_link", 0, &base_from_link),
            tf("camera_color_frame", OPTICAL, 0, &color_from_optical),
        ],
    };
    w.write(ts, 0, &statics).unwrap();
    for c in bag.read::<Image>(topics::COLOR).unwrap() {
        let c = c.unwrap();
        let mut img = c.msg.clone();
        for p in img.data.chunks_exact_mut(3) {
            p.swap(0, 2);
        }
        img.encoding = "bgr8".into();
        img.header.frame_id = OPTICAL.into();
        if layout.compressed {
            let rgb = image::RgbImage::from_raw(img.width, img.height, c.msg.data.clone()).unwrap();
            let msg = CompressedImage {
                header: img.header.clone(),
                format: "bgr8; png compressed bgr8".into(),
                data: png(rgb.into()),
            };
            w.write(tcc, c.log_time, &msg).unwrap();
        } else {
            w.write(tc, c.log_time, &img).unwrap();
        }
        if !drop_link {
            let dynamic = TfMessage {
                transforms: vec![tf(
                    "camera_link",
                    "camera_color_frame",
                    img.header.stamp.to_nanos(),
                    &link_from_color,
                )],
            };
            w.write(tt, c.log_time, &dynamic).unwrap();
        }
    }
    for d in bag.read::<Image>(topics::DEPTH).unwrap() {
        let d = d.unwrap();
        let mm = d.msg.depth_mm().unwrap();
        let data: Vec<u8> = mm
            .iter()
            .flat_map(|&v| (v as f32 / 1000.0).to_le_bytes())
            .collect();
        let img = Image {
            header: Header::new(d.msg.header.stamp.to_nanos(), OPTICAL),
            height: d.msg.height,
            width: d.msg.width,
            encoding: "32FC1".into(),
            is_bigendian: 0,
            step: d.msg.width * 4,
            data,
        };
        if layout.compressed {
            let l16 = image::ImageBuffer::<image::Luma<u16>, _>::from_raw(
                img.width,
                img.height,
                mm.clone(),
            )
            .unwrap();
            // compressed_depth_image_transport: a 12-byte header, then PNG.
            let mut data = vec![0u8; 12];
            data.extend(png(l16.into()));
            let msg = CompressedImage {
                header: img.header.clone(),
                format: "16UC1; compressedDepth png".into(),
                data,
            };
            w.write(tdc, d.log_time, &msg).unwrap();
        } else {
            w.write(td, d.log_time, &img).unwrap();
        }
        if layout.second_depth {
            w.write(td2, d.log_time, &img).unwrap();
        }
    }
    for c in bag.read::<CameraInfo>(topics::CAMERA_INFO).unwrap() {
        let c = c.unwrap();
        w.write(ti, c.log_time, &c.msg).unwrap();
    }
    // Motion capture at 10 Hz (every 12th of the 120 Hz samples), stamped
    // 5 ms after the camera's clock, as a separate mocap computer would.
    let uav: Vec<_> = bag
        .read::<PoseStamped>(topics::MOCAP_UAV)
        .unwrap()
        .collect();
    let obj: Vec<_> = bag
        .read::<PoseStamped>(topics::MOCAP_OBJECT)
        .unwrap()
        .collect();
    for (u, o) in uav.iter().zip(&obj).step_by(12) {
        let (u, o) = (u.as_ref().unwrap(), o.as_ref().unwrap());
        let late = |ns: u64| ns + 5_000_000;
        let odom = Odometry {
            header: Header::new(late(u.msg.header.stamp.to_nanos()), "world"),
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: u.msg.pose,
                covariance: [0.0; 36],
            },
            ..Odometry::default()
        };
        w.write(tu, u.log_time, &odom).unwrap();
        let wo = o.msg.pose.to_isometry().unwrap();
        w.write(
            to,
            o.log_time,
            &tf("world", "drill", o.msg.header.stamp.to_nanos(), &wo),
        )
        .unwrap();
    }
    w.finish().unwrap();
}

/// pose-replay naming only the mocap topics: images and camera info are
/// found by type and name.
fn replay(bag: &Path, extra: &[&str]) -> std::process::Output {
    let topics = "mocap_uav=/mocap/base_link/odom,mocap_object=/mocap/drill".to_string();
    let mesh = ycb_mesh(DRILL);
    let mut args = vec![
        "pose-replay",
        "--init-from-mocap",
        "true",
        bag.to_str().unwrap(),
        "--mesh",
        mesh.to_str().unwrap(),
        "--topics",
        &topics,
        "--json",
    ];
    args.extend_from_slice(extra);
    aerograsp(&args)
}

#[test]
fn a_realsense_style_bag_with_a_tf_chain_and_10hz_odometry_mocap_replays_like_our_own() {
    let dir = tempfile::tempdir().unwrap();
    let ours = record(dir.path());
    let theirs = dir.path().join("realsense.mcap");
    rewrite(&ours, &theirs, Layout::default());
    let o = aerograsp(&[
        "pose-replay",
        "--init-from-mocap",
        "true",
        ours.to_str().unwrap(),
        "--mesh",
        ycb_mesh(DRILL).to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let a = json(&o);
    let o = replay(&theirs, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let b = json(&o);
    // The frames found: the camera from the depth header, the body the
    // root of its tree, the chain through /tf time-dependent.
    assert_eq!(b["frames_tf"]["camera"], OPTICAL);
    assert_eq!(b["frames_tf"]["body"], "base_link");
    assert_eq!(b["frames_tf"]["static"], false);
    assert_eq!(b["topics"]["color"], COLOR);
    assert_eq!(b["topics"]["depth"], DEPTH);
    assert_eq!(b["topics"]["camera_info"], INFO);
    // 10 Hz mocap: the gap bridged is 1.5 intervals.
    let gap = b["max_gap_s"].as_f64().unwrap();
    assert!((gap - 0.15).abs() < 0.01, "max_gap {gap}");
    let frames = b["frames"].as_u64().unwrap();
    assert_eq!(frames, a["frames"].as_u64().unwrap());
    assert!(
        b["frames_scored"].as_u64().unwrap() >= frames * 9 / 10,
        "{b}"
    );
    // The same track: bgr8 and 32FC1 carry the same pixels, the chain the
    // same mount, and a still drill's 10 Hz truth the same pose.
    let (pa, pb) = (
        a["rmse_position"].as_f64().unwrap(),
        b["rmse_position"].as_f64().unwrap(),
    );
    assert!(pb < 0.02, "rmse {pb}");
    assert!((pa - pb).abs() < 5e-4, "ours {pa} vs realsense-style {pb}");
    // A gap narrower than the mocap's interval leaves no frame scored:
    // exit 1 with one line, not nulls and exit 0.
    let o = replay(&theirs, &["--max-gap", "0.05"]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(e.contains("no frame could be scored"), "{e}");
    // Compressed colour (PNG) and compressedDepth (16-bit PNG): found by
    // type, decoded losslessly, the same track.
    let packed = dir.path().join("compressed.mcap");
    rewrite(
        &ours,
        &packed,
        Layout {
            compressed: true,
            ..Layout::default()
        },
    );
    let o = replay(&packed, &[]);
    assert!(o.status.success(), "{}", stderr(&o));
    let c = json(&o);
    assert_eq!(c["topics"]["color"], format!("{COLOR}/compressed"));
    assert_eq!(c["topics"]["depth"], format!("{DEPTH}/compressedDepth"));
    assert_eq!(c["frames_undecoded_depth"], 0);
    let pc = c["rmse_position"].as_f64().unwrap();
    eprintln!(
        "rmse ours {pa} raw {pb} compressed {pc}; decode ms/frame ours {} raw {} compressed {}",
        a["ms_per_frame"]["decode"], b["ms_per_frame"]["decode"], c["ms_per_frame"]["decode"]
    );
    assert!((pa - pc).abs() < 5e-4, "ours {pa} vs compressed {pc}");
    // Two depth topics equally good: exit 2 naming both.
    let two = dir.path().join("two.mcap");
    rewrite(
        &ours,
        &two,
        Layout {
            second_depth: true,
            ..Layout::default()
        },
    );
    let o = replay(&two, &[]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert!(
        e.contains("which depth topic") && e.contains("camera2"),
        "{e}"
    );
}

#[test]
fn a_tf_tree_without_a_path_and_a_track_with_nothing_to_start_it_are_one_line_errors() {
    let dir = tempfile::tempdir().unwrap();
    let ours = record(dir.path());
    let broken = dir.path().join("broken.mcap");
    rewrite(
        &ours,
        &broken,
        Layout {
            drop_link: true,
            ..Layout::default()
        },
    );
    let o = replay(&broken, &[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        e.contains("no TF path from") && e.contains("camera_color_frame"),
        "{e}"
    );
    let o = aerograsp(&[
        "pose-replay",
        ours.to_str().unwrap(),
        "--mesh",
        ycb_mesh(DRILL).to_str().unwrap(),
        "--init-from-mocap",
        "false",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("no detector: give --model"),
        "{}",
        stderr(&o)
    );
}

#[test]
fn tf_lookups_compose_static_and_interpolated_links() {
    use aerograsp::recording::tf::TfTree;
    let mut tree = TfTree::default();
    let a_from_b = Isometry3::from_parts(
        Translation3::new(1.0, 0.0, 0.0),
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 0.3),
    );
    tree.add(&tf("a", "b", 0, &a_from_b), true);
    // b -> c moves 0 to 2 m along x between t = 1 s and t = 2 s.
    for (s, x) in [(1u64, 0.0), (2, 2.0)] {
        let p = Isometry3::translation(x, 0.0, 0.0);
        tree.add(&tf("b", "c", s * 1_000_000_000, &p), false);
    }
    tree.add(
        &tf("a", "d", 0, &Isometry3::translation(0.0, 5.0, 0.0)),
        true,
    );
    tree.sort();
    let got = tree.lookup("d", "c", 1.5, 2.0).unwrap();
    // Closed form: d_from_c = (a_from_d)^-1 * a_from_b * b_from_c(1.5).
    let want = Isometry3::translation(0.0, 5.0, 0.0).inverse()
        * a_from_b
        * Isometry3::translation(1.0, 0.0, 0.0);
    assert!((got.translation.vector - want.translation.vector).norm() < 1e-12);
    assert!(got.rotation.angle_to(&want.rotation) < 1e-12);
    assert_eq!(tree.is_static_between("a", "d"), Some(true));
    assert_eq!(tree.is_static_between("d", "c"), Some(false));
    assert_eq!(tree.root_of("c"), "a");
    // Outside the samples, across a too-wide gap, or to a stranger: none.
    assert!(tree.lookup("d", "c", 3.0, 2.0).is_none());
    assert!(tree.lookup("d", "c", 1.5, 0.5).is_none());
    assert!(tree.lookup("d", "nowhere", 1.5, 2.0).is_none());
    // A second parent and a cycle are refused.
    tree.add(&tf("d", "b", 0, &Isometry3::identity()), true);
    tree.add(&tf("c", "a", 0, &Isometry3::identity()), true);
    assert_eq!(tree.parent("b"), Some("a"));
    assert_eq!(tree.parent("a"), None);
}

// ---------------------------------------------------------------------------
// Bags written by other software: tests/ref/foreign/, made by rosbags (PyPI)
// with tests/ref/make_foreign_bags.py from sim-record renderings (320x240;
// the offsets bag 640x480).

const CLAMP: &str = "ycb_051_large_clamp.stl";

fn foreign(name: &str) -> PathBuf {
    crate::util::root().join("tests/ref/foreign").join(name)
}

/// pose-replay on a foreign bag with the truth as seed (no detector knows
/// the drill: the one option these bags need) and `extra`.
fn pose_replay(bag: &Path, mesh: &str, extra: &[&str]) -> std::process::Output {
    let mesh = ycb_mesh(mesh);
    let mut args = vec![
        "pose-replay",
        bag.to_str().unwrap(),
        "--mesh",
        mesh.to_str().unwrap(),
        "--init-from-mocap",
        "true",
    ];
    args.extend_from_slice(extra);
    aerograsp(&args)
}

/// [`pose_replay`] with `--json`, which must succeed.
fn replay_foreign(bag: &Path, mesh: &str, extra: &[&str]) -> serde_json::Value {
    let mut args = vec!["--json"];
    args.extend_from_slice(extra);
    let o = pose_replay(bag, mesh, &args);
    assert!(o.status.success(), "{}: {}", bag.display(), stderr(&o));
    json(&o)
}

/// [`pose_replay`], which must fail with exit 2 and one line holding
/// every one of `needles`.
fn refused(bag: &Path, mesh: &str, extra: &[&str], needles: &[&str]) {
    let o = pose_replay(bag, mesh, extra);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    for n in needles {
        assert!(e.contains(n), "{n:?} not in {e}");
    }
}

/// The bounds our own bags meet (tests/replay.rs: a few mm, a fraction of
/// a degree at 1 m), on every frame.
fn tracked_like_our_own(j: &serde_json::Value) {
    let frames = j["frames"].as_u64().unwrap();
    assert!(frames >= 30, "{j}");
    // Every frame inside the mocap's span (10 Hz odometry ends before the
    // last camera frame).
    assert!(j["frames_scored"].as_u64().unwrap() + 1 >= frames, "{j}");
    assert_eq!(j["lost_episodes"], 0, "{j}");
    let p = j["rmse_position"].as_f64().unwrap();
    let r = j["rmse_rotation_deg"].as_f64().unwrap();
    assert!(p < 0.003 && r < 0.5, "rmse {p} m, {r} deg");
}

#[test]
fn a_rosbags_realsense_bag_with_compressed_images_and_10hz_odometry_replays() {
    // No --topics: images by type and driver naming, the mocap by type,
    // the object's named like the mesh.
    let j = replay_foreign(&foreign("realsense_ros2/realsense_ros2.mcap"), DRILL, &[]);
    assert_eq!(j["topics"]["mocap_uav"], "/mocap/uav/odom");
    assert_eq!(j["topics"]["mocap_object"], "/mocap/drill/odom");
    assert_eq!(j["topics"]["color"], format!("{COLOR}/compressed"));
    assert_eq!(j["topics"]["depth"], format!("{DEPTH}/compressedDepth"));
    // The depth's own camera info (aligned: the colour camera's).
    assert_eq!(
        j["topics"]["camera_info"],
        "/camera/camera/aligned_depth_to_color/camera_info"
    );
    let chain: Vec<&str> = j["frames_tf"]["chain"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(
        chain,
        ["base_link", "camera_link", "camera_color_frame", OPTICAL]
    );
    // 10 Hz odometry at a 15 Hz camera: bridged at 1.5 of its interval.
    assert!(
        (j["max_gap_s"].as_f64().unwrap() - 0.15).abs() < 0.01,
        "{j}"
    );
    tracked_like_our_own(&j);
    // The same mount given by hand (the generator's body -> optical frame)
    // instead of the TF chain: the same track.
    let k = replay_foreign(
        &foreign("realsense_ros2/realsense_ros2.mcap"),
        DRILL,
        &["--body-from-camera", "0.1,0,-0.05,0.5,-0.5,0.5,-0.5"],
    );
    assert_eq!(k["frames_tf"]["from"], "--body-from-camera");
    let (a, b) = (
        j["rmse_position"].as_f64().unwrap(),
        k["rmse_position"].as_f64().unwrap(),
    );
    assert!((a - b).abs() < 1e-4, "tf {a} vs --body-from-camera {b}");
}

#[test]
fn an_azure_kinect_bag_with_rational_polynomial_distortion_and_mocap4r2_bodies_replays() {
    let j = replay_foreign(&foreign("azure_kinect/azure_kinect.mcap"), DRILL, &[]);
    assert_eq!(j["topics"]["mocap_uav"], "/rigid_bodies#uav");
    assert_eq!(j["topics"]["mocap_object"], "/rigid_bodies#drill");
    assert_eq!(j["topics"]["color"], "/rgb/image_raw");
    assert_eq!(j["topics"]["depth"], "/depth_to_rgb/image_raw");
    assert_eq!(j["topics"]["camera_info"], "/depth_to_rgb/camera_info");
    assert_eq!(j["frames_tf"]["body"], "camera_base");
    assert_eq!(j["frames_tf"]["camera"], "rgb_camera_link");
    assert_eq!(j["undistorted"], true);
    tracked_like_our_own(&j);
    // A body the topic does not have: exit 2 naming the ones it has.
    refused(
        &foreign("azure_kinect/azure_kinect.mcap"),
        DRILL,
        &[
            "--topics",
            "mocap_uav=/rigid_bodies#uav,mocap_object=/rigid_bodies#hammer",
        ],
        &["no rigid body \"hammer\"", "drill, uav"],
    );
}

#[test]
fn a_ros1_bag_with_lz4_chunks_and_mocap_on_tf_replays() {
    let bag = foreign("tum_ros1.bag");
    let j = replay_foreign(&bag, DRILL, &[]);
    crate::util::assert_json_shape("pose_replay", &j);
    // The UAV's mocap: the TF frame the camera hangs from.
    assert_eq!(j["topics"]["mocap_uav"], "/tf#kinect");
    assert_eq!(j["topics"]["mocap_object"], "/tf#drill");
    assert_eq!(j["topics"]["color"], "/camera/rgb/image_color");
    assert_eq!(j["topics"]["depth"], "/camera/depth/image");
    assert_eq!(j["frames_tf"]["body"], "kinect");
    assert_eq!(j["frames_tf"]["camera"], "openni_rgb_optical_frame");
    assert_eq!(j["frames_tf"]["static"], false);
    tracked_like_our_own(&j);
    // The reader itself: ROS 1 types under their ROS 2 names, counts as
    // the generator wrote them (30 frames, /tf on two connections).
    let b = Bag::open(&bag).unwrap();
    assert_eq!(b.profile(), "ros1");
    let t = b.topics();
    let get = |n: &str| t.iter().find(|i| i.topic == n).unwrap();
    use aerograsp::recording::msgs::RosMessage;
    assert_eq!(get("/camera/rgb/image_color").type_name, Image::TYPE);
    assert_eq!(get("/camera/rgb/image_color").count, 30);
    assert_eq!(get("/tf").type_name, TfMessage::TYPE);
    assert_eq!(get("/tf").count, 240 + 60);
    // No pose stream named like the mesh: exit 2 listing the candidates.
    refused(
        &bag,
        CLAMP,
        &[],
        &[
            "which motion capture is the object",
            "/tf#drill",
            "/tf#kinect",
        ],
    );
    // A bag cut off before its index was written (the header's index_pos
    // 0, as an interrupted `rosbag record` leaves it): one line, exit 2.
    let dir = tempfile::tempdir().unwrap();
    let cut = dir.path().join("cut.bag");
    let mut bytes = std::fs::read(&bag).unwrap();
    let at = bytes.windows(10).position(|w| w == b"index_pos=").unwrap();
    bytes[at + 10..at + 18].copy_from_slice(&0u64.to_le_bytes());
    bytes.truncate(bytes.len() / 2);
    std::fs::write(&cut, &bytes).unwrap();
    refused(&cut, DRILL, &[], &["cut.bag", "cut off before its index"]);
}

#[test]
fn known_clock_and_marker_offsets_are_recovered_from_a_foreign_bag() {
    let bag = foreign("offsets/offsets.mcap");
    let known: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(foreign("offsets/offsets.json")).unwrap())
            .unwrap();
    // Uncalibrated, the offsets are all the error there is: a centimetre.
    let raw = replay_foreign(&bag, CLAMP, &[]);
    assert_eq!(raw["topics"]["mocap_object"], "/mocap/clamp/pose");
    assert!(raw["rmse_position"].as_f64().unwrap() > 0.008, "{raw}");
    let j = replay_foreign(
        &bag,
        CLAMP,
        &["--time-offset", "auto", "--calibrate-object"],
    );
    let clock = j["time_offset_s"].as_f64().unwrap();
    let ahead = known["mocap_clock_ahead_s"].as_f64().unwrap();
    assert!((clock - ahead).abs() < 0.005, "clock {clock} vs {ahead}");
    let c = &j["calibration"];
    let v = |x: &serde_json::Value| -> Vec<f64> {
        x.as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let pose = |m: &serde_json::Value| {
        let (t, q) = (v(&m["t"]), v(&m["q_xyzw"]));
        Isometry3::from_parts(
            Translation3::new(t[0], t[1], t[2]),
            UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(q[3], q[0], q[1], q[2])),
        )
    };
    let (truth, est) = (
        pose(&known["mesh_from_marker"]),
        pose(&c["mesh_from_marker"]),
    );
    let dt = (truth.translation.vector - est.translation.vector).norm();
    assert!(dt < 0.002, "translation off by {dt} m: {c}");
    // The rotation: within 0.5 degrees. An axis too few frames fixed
    // would be reported as undetermined rather than claimed (at 320x240 the
    // clamp's weakest turn is one); at 640x480 there is none.
    let err = (est.rotation.inverse() * truth.rotation).scaled_axis();
    let mut fixed = err;
    for u in c["undetermined_turns_object"].as_array().unwrap() {
        let u = Vector3::from_vec(v(u)).normalize();
        fixed -= u * u.dot(&fixed);
    }
    assert!(
        fixed.norm().to_degrees() < 0.5,
        "rotation off by {} deg over the determined axes ({} in all): {c}",
        fixed.norm().to_degrees(),
        err.norm().to_degrees()
    );
    assert!(
        c["undetermined_turns_object"]
            .as_array()
            .unwrap()
            .is_empty(),
        "{c}"
    );
    assert!(err.norm().to_degrees() < 0.5, "rotation off by {err}: {c}");
    // Scored against the corrected truth, the track is as good as on our
    // own bags.
    assert!(j["rmse_position"].as_f64().unwrap() < 0.002, "{j}");
    eprintln!(
        "offsets: clock {clock:.4} s, translation off {:.2} mm, rotation off {:.2} deg ({:.2} over determined axes)",
        dt * 1e3,
        err.norm().to_degrees(),
        fixed.norm().to_degrees()
    );
}

/// The replay room's inputs in process, on the ROS 1 bag: what the
/// generator wrote (tests/ref/make_foreign_bags.py's docstring) is what is
/// found, and the truth is the mocap chain composed by hand.
#[test]
fn replay_inputs_of_the_ros1_bag_are_found_in_process() {
    use aerograsp::replay::inputs::{InputOptions, Inputs};
    let bag = Bag::open(&foreign("tum_ros1.bag")).unwrap();
    let i = Inputs::open(&bag, "power_drill", &InputOptions::default()).unwrap();
    assert_eq!(i.topics.color, "/camera/rgb/image_color");
    assert_eq!(i.topics.depth, "/camera/depth/image");
    assert_eq!(i.topics.camera_info, "/camera/rgb/camera_info");
    assert_eq!(i.topics.mocap_uav, "/tf#kinect");
    assert_eq!(i.topics.mocap_object, "/tf#drill");
    assert_eq!(i.body_frame, "kinect");
    assert_eq!(i.camera_frame, "openni_rgb_optical_frame");
    assert_eq!(i.tf_chain, ["kinect", "openni_rgb_optical_frame"]);
    assert!(!i.tf_static_chain, "the mount is on /tf, not /tf_static");
    assert!(i.fixed_mount.is_none());
    // 120 Hz mocap: 1.5 intervals is under the 0.05 s floor.
    assert_eq!(i.max_gap, 0.05);
    assert!(i.object_mocap.len() > 100 && i.uav_mocap.len() > 100);
    // The truth at a mocap sample's own stamp: (world_from_kinect *
    // kinect_from_camera)^-1 * world_from_drill, each looked up directly.
    let s = &i.uav_mocap[i.uav_mocap.len() / 2];
    let o = i
        .object_mocap
        .iter()
        .find(|p| (p.t - s.t).abs() < 1e-9)
        .expect("the two streams share stamps");
    let bc = i
        .tree
        .lookup("kinect", "openni_rgb_optical_frame", s.t, 0.05)
        .unwrap();
    let want = (s.pose * bc).inverse() * o.pose;
    let got = i.truth_shifted(s.t, 0.0).unwrap();
    assert!((got.translation.vector - want.translation.vector).norm() < 1e-9);
    assert!((got.rotation.inverse() * want.rotation).angle() < 1e-9);
}

#[test]
fn recorded_frames_are_the_depth_messages_decoded_by_hand_with_their_colour() {
    use aerograsp::recording::msgs::Image;
    use aerograsp::replay::frames::RecordedFrames;
    // The Azure Kinect bag: 16UC1 depth registered to a distorted colour
    // camera (rational_polynomial), mocap4r2 bodies.
    let path = foreign("azure_kinect/azure_kinect.mcap");
    let bag = aerograsp::recording::Bag::open(&path).unwrap();
    let (depth, color, info) = (
        "/depth_to_rgb/image_raw",
        "/rgb/image_raw",
        "/depth_to_rgb/camera_info",
    );
    let cam = aerograsp::replay::inputs::camera_of(&bag, info).unwrap().0;
    assert!(cam.distortion.iter().any(|d| *d != 0.0));
    let mut frames = RecordedFrames::open(&bag, depth, color, cam).unwrap();
    assert!(frames.undistorted());
    let pinhole = frames.camera();
    assert!(pinhole.distortion.iter().all(|d| *d == 0.0));
    assert_eq!((pinhole.width, pinhole.height), (cam.width, cam.height));
    let got: Vec<_> = frames.by_ref().map(|f| f.unwrap()).collect();
    assert!(frames.take_warnings().is_empty());
    // The messages read by hand: stamps in order, colour where a colour
    // message has the depth's stamp.
    let stamp =
        |m: &Image| m.header.stamp.sec as u64 * 1_000_000_000 + m.header.stamp.nanosec as u64;
    let depths: Vec<Image> = bag
        .read::<Image>(depth)
        .unwrap()
        .map(|m| m.unwrap().msg)
        .collect();
    let colour_stamps: std::collections::BTreeSet<u64> = bag
        .read::<Image>(color)
        .unwrap()
        .map(|m| stamp(&m.unwrap().msg))
        .collect();
    assert_eq!(got.len(), depths.len());
    for (f, m) in got.iter().zip(&depths) {
        assert_eq!(f.stamp_ns, stamp(m));
        assert_eq!(f.rgb.is_some(), colour_stamps.contains(&f.stamp_ns));
        if let Some(rgb) = &f.rgb {
            assert_eq!(rgb.len(), 3 * (cam.width * cam.height) as usize);
        }
        let aerograsp::camera::DepthBuffer::Millimetres(d) = &f.depth else {
            panic!("16UC1 came back as metres");
        };
        assert_eq!(d.len(), (m.width * m.height) as usize);
        // Remapped by nearest pixel: the readings it has are the raw
        // image's (no new depths made up).
        let raw: Vec<u16> = m
            .data
            .chunks_exact(2)
            .map(|b| u16::from_le_bytes([b[0], b[1]]))
            .collect();
        let (lo, hi) = raw
            .iter()
            .filter(|v| **v > 0)
            .fold((u16::MAX, 0), |(l, h), v| (l.min(*v), h.max(*v)));
        assert!(d.iter().all(|v| *v == 0 || (lo..=hi).contains(v)));
    }
    // The RealSense bag: compressed colour and compressedDepth, no
    // distortion: the frames are the images as decoded, unchanged.
    let path = foreign("realsense_ros2/realsense_ros2.mcap");
    let bag = aerograsp::recording::Bag::open(&path).unwrap();
    let cam = aerograsp::replay::inputs::camera_of(
        &bag,
        "/camera/camera/aligned_depth_to_color/camera_info",
    )
    .unwrap()
    .0;
    let frames = RecordedFrames::open(
        &bag,
        &format!("{DEPTH}/compressedDepth"),
        &format!("{COLOR}/compressed"),
        cam,
    )
    .unwrap();
    assert!(!frames.undistorted());
    let n = frames
        .map(|f| {
            let f = f.unwrap();
            assert!(f.rgb.is_some(), "frame at {} ns has no colour", f.stamp_ns);
            f
        })
        .count();
    assert!(n >= 30, "{n}");
}
