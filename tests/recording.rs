//! `recording`: CDR and MCAP against files no one here wrote (the real
//! ROS 2 bag ../shared/data/bags/nav2_turtlebot.mcap, compared with the dump
//! the Python `mcap` + `mcap-ros2-support` readers made:
//! tests/ref/dump_nav2_bag.py -> tests/ref/nav2_bag_dump.json), CDR bytes
//! written by hand from the specification, truncated and foreign files, and
//! our own files read by the Python readers when `AEROGRASP_PY` names a
//! Python that has them.

use std::collections::BTreeMap;

use aerograsp::recording::cdr::{CdrReader, CdrWriter};
use aerograsp::recording::msgs::*;
use aerograsp::recording::{Bag, BagWriter, RecordingProblem, WriteOptions};
use serde_json::Value;

use crate::util::root;

fn reference() -> Value {
    let text = std::fs::read_to_string(root().join("tests/ref/nav2_bag_dump.json")).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("not a number: {v}"))
}

fn check_header(h: &Header, r: &Value, what: &str) {
    assert_eq!(h.stamp.sec as i64, r["sec"].as_i64().unwrap(), "{what} sec");
    assert_eq!(
        h.stamp.nanosec as u64,
        r["nanosec"].as_u64().unwrap(),
        "{what} nanosec"
    );
    assert_eq!(
        h.frame_id,
        r["frame_id"].as_str().unwrap(),
        "{what} frame_id"
    );
}

fn check_floats(ours: &[f64], r: &Value, what: &str) {
    let r = r.as_array().unwrap();
    assert_eq!(ours.len(), r.len(), "{what} length");
    for (i, (a, b)) in ours.iter().zip(r).enumerate() {
        // Python's repr is round-trip exact: the bits must agree (0.0 == -0.0 aside).
        assert_eq!(*a, f(b), "{what}[{i}]");
    }
}

fn check_pose(p: &Pose, r: &Value, what: &str) {
    let o = p.orientation;
    check_floats(
        &[p.position.x, p.position.y, p.position.z],
        &r["position"],
        what,
    );
    check_floats(&[o.x, o.y, o.z, o.w], &r["orientation"], what);
}

#[test]
fn nav2_bag_topics_and_counts_match_the_python_reader() {
    let Some(nav2) = crate::util::nav2_bag("nav2_bag_topics_and_counts_match_the_python_reader")
    else {
        return;
    };
    let bag = Bag::open(&nav2).unwrap();
    assert_eq!(bag.warning(), None);
    assert_eq!(bag.profile(), "ros2");
    let r = reference();
    let topics = bag.topics();
    let ref_topics = r["topics"].as_object().unwrap();
    assert_eq!(topics.len(), ref_topics.len());
    for t in &topics {
        let rt = &ref_topics[&t.topic];
        assert_eq!(t.type_name, rt["type"].as_str().unwrap(), "{}", t.topic);
        assert_eq!(t.count as u64, rt["count"].as_u64().unwrap(), "{}", t.topic);
        assert_eq!(t.message_encoding, "cdr");
        assert_eq!(t.schema_encoding, "ros2msg");
    }
    // The counts in the data README, independently.
    let count = |n: &str| topics.iter().find(|t| t.topic == n).unwrap().count;
    assert_eq!(
        (
            count("/odom"),
            count("/tf"),
            count("/tf_static"),
            count("/amcl_pose")
        ),
        (2639, 5422, 1, 135)
    );
}

#[test]
fn nav2_bag_amcl_pose_decodes_as_python_decodes_it() {
    let Some(nav2) = crate::util::nav2_bag("nav2_bag_amcl_pose_decodes_as_python_decodes_it")
    else {
        return;
    };
    let bag = Bag::open(&nav2).unwrap();
    let r = reference();
    let ours: Vec<_> = bag
        .read::<PoseWithCovarianceStamped>("/amcl_pose")
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    let refs = r["topics"]["/amcl_pose"]["messages"].as_array().unwrap();
    assert_eq!(ours.len(), refs.len());
    for (m, rm) in ours.iter().zip(refs) {
        let i = rm["index"].as_u64().unwrap();
        assert_eq!(m.log_time, rm["log_time"].as_u64().unwrap(), "amcl {i}");
        check_header(&m.msg.header, &rm["header"], "amcl");
        check_pose(&m.msg.pose.pose, &rm["pose"], "amcl pose");
        check_floats(&m.msg.pose.covariance, &rm["covariance"], "amcl covariance");
    }
    // A covariance that is all zeros would make the comparison weak.
    assert!(ours.iter().any(|m| m.msg.pose.covariance[0] > 0.0));
}

#[test]
fn nav2_bag_odom_decodes_as_python_decodes_it() {
    let Some(nav2) = crate::util::nav2_bag("nav2_bag_odom_decodes_as_python_decodes_it") else {
        return;
    };
    let bag = Bag::open(&nav2).unwrap();
    let r = reference();
    let ours: Vec<_> = bag
        .read::<Odometry>("/odom")
        .unwrap()
        .collect::<Result<_, _>>()
        .unwrap();
    assert_eq!(ours.len(), 2639);
    let refs = r["topics"]["/odom"]["messages"].as_array().unwrap();
    assert!(refs.len() > 200);
    for rm in refs {
        let i = rm["index"].as_u64().unwrap() as usize;
        let m = &ours[i];
        assert_eq!(m.log_time, rm["log_time"].as_u64().unwrap(), "odom {i}");
        check_header(&m.msg.header, &rm["header"], "odom");
        assert_eq!(m.msg.child_frame_id, rm["child_frame_id"].as_str().unwrap());
        check_pose(&m.msg.pose.pose, &rm["pose"], "odom pose");
        check_floats(
            &m.msg.pose.covariance,
            &rm["pose_covariance"],
            "odom pose cov",
        );
        let t = m.msg.twist.twist;
        check_floats(
            &[t.linear.x, t.linear.y, t.linear.z],
            &rm["linear"],
            "odom linear",
        );
        check_floats(
            &[t.angular.x, t.angular.y, t.angular.z],
            &rm["angular"],
            "odom angular",
        );
        check_floats(
            &m.msg.twist.covariance,
            &rm["twist_covariance"],
            "odom twist cov",
        );
    }
    // Log times come out non-decreasing.
    assert!(ours.windows(2).all(|w| w[0].log_time <= w[1].log_time));
}

#[test]
fn nav2_bag_tf_decodes_as_python_decodes_it() {
    let Some(nav2) = crate::util::nav2_bag("nav2_bag_tf_decodes_as_python_decodes_it") else {
        return;
    };
    let bag = Bag::open(&nav2).unwrap();
    let r = reference();
    for topic in ["/tf", "/tf_static"] {
        let ours: Vec<_> = bag
            .read::<TfMessage>(topic)
            .unwrap()
            .collect::<Result<_, _>>()
            .unwrap();
        let refs = r["topics"][topic]["messages"].as_array().unwrap();
        let mut transforms = 0;
        for rm in refs {
            let i = rm["index"].as_u64().unwrap() as usize;
            let m = &ours[i];
            assert_eq!(m.log_time, rm["log_time"].as_u64().unwrap(), "{topic} {i}");
            let rts = rm["transforms"].as_array().unwrap();
            assert_eq!(m.msg.transforms.len(), rts.len(), "{topic} {i}");
            for (t, rt) in m.msg.transforms.iter().zip(rts) {
                check_header(&t.header, &rt["header"], topic);
                assert_eq!(t.child_frame_id, rt["child_frame_id"].as_str().unwrap());
                let (v, q) = (t.transform.translation, t.transform.rotation);
                check_floats(&[v.x, v.y, v.z], &rt["translation"], topic);
                check_floats(&[q.x, q.y, q.z, q.w], &rt["rotation"], topic);
                transforms += 1;
            }
        }
        assert!(transforms >= refs.len(), "{topic}");
    }
}

#[test]
fn nav2_bag_every_message_decodes_and_wrong_types_are_refused() {
    let Some(nav2) =
        crate::util::nav2_bag("nav2_bag_every_message_decodes_and_wrong_types_are_refused")
    else {
        return;
    };
    let bag = Bag::open(&nav2).unwrap();
    for t in bag.topics() {
        assert_eq!(bag.check_topic(&t.topic).unwrap(), t.count, "{}", t.topic);
    }
    let e = bag.read::<Image>("/odom").err().unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains("nav2_turtlebot.mcap") && msg.contains("/odom"),
        "{msg}"
    );
    assert!(matches!(e.problem, RecordingProblem::WrongType { .. }));
    let e = bag.read::<Image>("/camera").err().unwrap();
    assert!(
        e.to_string().contains("/amcl_pose"),
        "lists the topics: {e}"
    );
}

#[test]
fn cdr_layout_matches_the_specification_by_hand() {
    // A TransformStamped {stamp 5 s 7 ns, frame "ab", child "c", t (1,2,3), q (0,0,0,1)}
    // laid out by hand: offsets are relative to the byte after the header.
    let mut expect: Vec<u8> = vec![0, 1, 0, 0];
    expect.extend(5i32.to_le_bytes()); // 0..4 sec
    expect.extend(7u32.to_le_bytes()); // 4..8 nanosec
    expect.extend(3u32.to_le_bytes()); // 8..12 len("ab") + NUL
    expect.extend(b"ab\0"); // 12..15
    expect.push(0); // pad to 16
    expect.extend(2u32.to_le_bytes()); // 16..20 len("c") + NUL
    expect.extend(b"c\0"); // 20..22
    expect.extend([0; 2]); // pad to 24 (8-aligned doubles)
    for v in [1.0f64, 2.0, 3.0, 0.0, 0.0, 0.0, 1.0] {
        expect.extend(v.to_le_bytes());
    }
    let t = TransformStamped {
        header: Header {
            stamp: Time { sec: 5, nanosec: 7 },
            frame_id: "ab".into(),
        },
        child_frame_id: "c".into(),
        transform: Transform {
            translation: Vector3 {
                x: 1.0,
                y: 2.0,
                z: 3.0,
            },
            rotation: Quaternion::default(),
        },
    };
    assert_eq!(t.encode(), expect);
    assert_eq!(TransformStamped::decode(&expect).unwrap(), t);
    // A big-endian encapsulation (00 00) decodes too.
    let mut w = CdrWriter::new();
    w.u32(1);
    let be = [0u8, 0, 0, 0, 0, 0, 0, 1];
    assert_eq!(CdrReader::new(&be).unwrap().u32("x").unwrap(), 1);
    assert_eq!(w.finish(), vec![0, 1, 0, 0, 1, 0, 0, 0]);
    // Short buffers are errors, not panics.
    for n in 0..expect.len() {
        assert!(TransformStamped::decode(&expect[..n]).is_err(), "{n} bytes");
    }
}

#[test]
fn schema_text_is_in_the_rosbag2_layout() {
    let s = schema_text("tf2_msgs/msg/TFMessage").unwrap();
    let sep = format!("\n{}\n", "=".repeat(80));
    let blocks: Vec<&str> = s.split(&sep).collect();
    assert_eq!(blocks[0], "geometry_msgs/TransformStamped[] transforms\n");
    let names: Vec<&str> = blocks[1..]
        .iter()
        .map(|b| b.lines().next().unwrap().strip_prefix("MSG: ").unwrap())
        .collect();
    // Every type the real bag's TFMessage schema lists, each once.
    let Some(nav2) = crate::util::nav2_bag("schema_text_is_in_the_rosbag2_layout") else {
        return;
    };
    let bag = Bag::open(&nav2).unwrap();
    let real = bag.schema_text("/tf").unwrap();
    let mut real_names: Vec<&str> = real
        .lines()
        .filter_map(|l| l.strip_prefix("MSG: "))
        .collect();
    let mut ours = names.clone();
    real_names.sort();
    ours.sort();
    assert_eq!(ours, real_names);
    for t in [
        "sensor_msgs/msg/Image",
        "sensor_msgs/msg/CameraInfo",
        "sensor_msgs/msg/CompressedImage",
        "geometry_msgs/msg/PoseStamped",
        "vision_msgs/msg/Detection2DArray",
        "nav_msgs/msg/Odometry",
    ] {
        assert!(schema_text(t).is_some(), "{t}");
    }
}

fn sample_messages() -> (PoseStamped, Image, CameraInfo, Detection2DArray) {
    let pose = PoseStamped {
        header: Header::new(1_700_000_000_123_456_789, "world"),
        pose: Pose {
            position: Point {
                x: 0.1,
                y: -2.5,
                z: 3.25,
            },
            orientation: Quaternion {
                x: 0.5,
                y: -0.5,
                z: 0.5,
                w: 0.5,
            },
        },
    };
    let depth: Vec<u16> = (0..12).map(|i| 1000 + i * 7).collect();
    let image = Image::from_depth_mm(Header::new(5, "cam"), 4, 3, &depth);
    let info = CameraInfo {
        header: Header::new(5, "cam"),
        height: 480,
        width: 640,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [615.0, 0.0, 320.0, 0.0, 615.0, 240.0, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            615.0, 0.0, 320.0, 0.0, 0.0, 615.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest {
            do_rectify: true,
            ..Default::default()
        },
    };
    let det = Detection2DArray {
        header: Header::new(5, "cam"),
        detections: vec![Detection2D {
            header: Header::new(5, "cam"),
            results: vec![ObjectHypothesisWithPose {
                hypothesis: ObjectHypothesis {
                    class_id: "mug".into(),
                    score: 0.875,
                },
                pose: PoseWithCovariance::default(),
            }],
            bbox: BoundingBox2D {
                center: Pose2D {
                    position: Point2D { x: 100.5, y: 50.25 },
                    theta: 0.0,
                },
                size_x: 20.0,
                size_y: 30.0,
            },
            id: "7".into(),
        }],
    };
    (pose, image, info, det)
}

#[test]
fn written_bags_read_back_in_order_and_atomically() {
    let dir = tempfile::tempdir().unwrap();
    let (pose, image, info, det) = sample_messages();
    for (zstd, name) in [(None, "plain.mcap"), (Some(3), "zstd.mcap")] {
        let path = dir.path().join(name);
        let mut w = BagWriter::create(
            &path,
            WriteOptions {
                zstd_level: zstd,
                chunk_size: 200,
            },
        )
        .unwrap();
        let tp = w.add_topic::<PoseStamped>("/p", &BTreeMap::new()).unwrap();
        let ti = w.add_topic::<Image>("/i", &BTreeMap::new()).unwrap();
        let tc = w.add_topic::<CameraInfo>("/c", &BTreeMap::new()).unwrap();
        let td = w
            .add_topic::<Detection2DArray>("/d", &BTreeMap::new())
            .unwrap();
        let tk = w.add_topic::<PointCloud2>("/k", &BTreeMap::new()).unwrap();
        let cloud = PointCloud2::from_points(Header::new(5, "cam"), &[[0.5, -0.25, 1.0]], None);
        w.write(tk, 5, &cloud).unwrap();
        assert!(w.add_topic::<Image>("/p", &BTreeMap::new()).is_err());
        // Written out of time order: read back in time order.
        for t in [30u64, 10, 20] {
            w.write(tp, t, &pose).unwrap();
        }
        w.write(ti, 5, &image).unwrap();
        w.write(tc, 5, &info).unwrap();
        w.write(td, 5, &det).unwrap();
        assert!(!path.exists(), "nothing at the target before finish");
        let s = w.finish().unwrap();
        assert_eq!(s.messages, 7);
        assert_eq!(s.bytes, std::fs::metadata(&path).unwrap().len());
        let bag = Bag::open(&path).unwrap();
        assert_eq!(
            bag.read::<PointCloud2>("/k")
                .unwrap()
                .next()
                .unwrap()
                .unwrap()
                .msg,
            cloud
        );
        assert_eq!(bag.warning(), None);
        let times: Vec<u64> = bag
            .read::<PoseStamped>("/p")
            .unwrap()
            .map(|m| m.unwrap().log_time)
            .collect();
        assert_eq!(times, [10, 20, 30]);
        assert_eq!(
            bag.read::<PoseStamped>("/p")
                .unwrap()
                .next()
                .unwrap()
                .unwrap()
                .msg,
            pose
        );
        let im = bag
            .read::<Image>("/i")
            .unwrap()
            .next()
            .unwrap()
            .unwrap()
            .msg;
        assert_eq!(im, image);
        assert_eq!(
            im.depth_mm().unwrap(),
            (0..12).map(|i| 1000 + i * 7).collect::<Vec<u16>>()
        );
        assert_eq!(
            bag.read::<CameraInfo>("/c")
                .unwrap()
                .next()
                .unwrap()
                .unwrap()
                .msg,
            info
        );
        assert_eq!(
            bag.read::<Detection2DArray>("/d")
                .unwrap()
                .next()
                .unwrap()
                .unwrap()
                .msg,
            det
        );
    }
    // Only the target is left: no temporary files.
    let mut names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    names.sort();
    assert_eq!(names, ["plain.mcap", "zstd.mcap"]);
}

#[test]
fn a_truncated_bag_yields_every_whole_message_and_one_warning() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    let (pose, ..) = sample_messages();
    // Uncompressed chunks of ~4 messages each, as our recordings are written.
    let mut w = BagWriter::create(
        &path,
        WriteOptions {
            zstd_level: None,
            chunk_size: 400,
        },
    )
    .unwrap();
    let tp = w.add_topic::<PoseStamped>("/p", &BTreeMap::new()).unwrap();
    for t in 0..100u64 {
        w.write(tp, t, &pose).unwrap();
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&path).unwrap();
    // The message records themselves, found independently of the reader:
    // each PoseStamped message record is op 0x05 + len + 22-byte header + CDR.
    let cdr = pose.encode();
    let ends: Vec<usize> = (0..bytes.len() - cdr.len())
        .filter(|&i| bytes[i..i + cdr.len()] == cdr[..])
        .map(|i| i + cdr.len())
        .collect();
    assert_eq!(ends.len(), 100);
    for cut in [
        ends[0] - 1,
        ends[41],
        ends[41] + 5,
        ends[99] + 1,
        bytes.len() - 3,
    ] {
        let cut_path = dir.path().join("cut.mcap");
        std::fs::write(&cut_path, &bytes[..cut]).unwrap();
        let bag = Bag::open(&cut_path).unwrap();
        let whole = ends.iter().filter(|&&e| e <= cut).count();
        assert_eq!(bag.message_count(), whole, "cut at {cut}");
        let n = bag
            .read::<PoseStamped>("/p")
            .unwrap()
            .filter(|m| m.is_ok())
            .count();
        assert_eq!(n, whole);
        let w = bag.warning().expect("a warning");
        assert!(
            w.contains("cut.mcap") && w.contains("truncated") || w.contains("magic"),
            "{w}"
        );
        assert!(!w.contains('\n'));
    }
}

#[test]
fn foreign_and_wrongly_encoded_files_are_clear_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.mcap");
    std::fs::write(&p, b"not an mcap at all").unwrap();
    let e = Bag::open(&p).unwrap_err().to_string();
    assert!(e.contains("x.mcap") && e.contains("not an MCAP"), "{e}");
    // A JSON-encoded channel: mcap crate writer, not ours.
    let q = dir.path().join("json.mcap");
    {
        let f = std::io::BufWriter::new(std::fs::File::create(&q).unwrap());
        let mut w = mcap::Writer::new(f).unwrap();
        let sid = w.add_schema("Foo", "jsonschema", b"{}").unwrap();
        let cid = w
            .add_channel(sid, "/json", "json", &BTreeMap::new())
            .unwrap();
        let sid2 = w
            .add_schema("pkg/msg/Unknown", "ros2msg", b"int32 a\n")
            .unwrap();
        let cid2 = w
            .add_channel(sid2, "/unknown", "cdr", &BTreeMap::new())
            .unwrap();
        for (c, d) in [(cid, &b"{}"[..]), (cid2, &[0u8, 1, 0, 0, 1, 0, 0, 0][..])] {
            w.write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: c,
                    sequence: 0,
                    log_time: 1,
                    publish_time: 1,
                },
                d,
            )
            .unwrap();
        }
        w.finish().unwrap();
    }
    let bag = Bag::open(&q).unwrap();
    let e = bag.read::<PoseStamped>("/json").err().unwrap().to_string();
    assert!(e.contains("/json") && e.contains("json"), "{e}");
    let e = bag.check_topic("/unknown").unwrap_err().to_string();
    assert!(
        e.contains("/unknown") && e.contains("pkg/msg/Unknown"),
        "{e}"
    );
}

/// Our file read by the Python `mcap` + `mcap-ros2-support` readers: runs when
/// `AEROGRASP_PY` is a Python with both packages, skipped with a note otherwise.
#[test]
fn written_bag_opens_in_the_python_readers() {
    let Some(py) = std::env::var_os("AEROGRASP_PY") else {
        crate::util::skip("note: AEROGRASP_PY not set; skipping the Python round trip");
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("rt.mcap");
    let (pose, image, info, det) = sample_messages();
    let mut w = BagWriter::create(&path, WriteOptions::default()).unwrap();
    let tp = w.add_topic::<PoseStamped>("/p", &BTreeMap::new()).unwrap();
    let ti = w.add_topic::<Image>("/i", &BTreeMap::new()).unwrap();
    let tc = w.add_topic::<CameraInfo>("/c", &BTreeMap::new()).unwrap();
    let td = w
        .add_topic::<Detection2DArray>("/d", &BTreeMap::new())
        .unwrap();
    let tk = w.add_topic::<PointCloud2>("/k", &BTreeMap::new()).unwrap();
    let cloud = PointCloud2::from_points(
        Header::new(5, "cam"),
        &[[0.5, -0.25, 1.0], [1.0, 2.0, 3.0]],
        Some(&[[255, 0, 1], [2, 3, 4]]),
    );
    w.write(tk, 5, &cloud).unwrap();
    w.write(tp, 1, &pose).unwrap();
    w.write(ti, 2, &image).unwrap();
    w.write(tc, 3, &info).unwrap();
    w.write(td, 4, &det).unwrap();
    w.finish().unwrap();
    let out = std::process::Command::new(py)
        .arg(root().join("tests/ref/read_with_python.py"))
        .arg(&path)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let j: Value = serde_json::from_slice(&out.stdout).unwrap();
    let p = &j["topics"]["/p"]["first"];
    assert_eq!(f(&p["pose"]["position"]["y"]), -2.5);
    assert_eq!(f(&p["pose"]["orientation"]["w"]), 0.5);
    assert_eq!(p["header"]["stamp"]["nanosec"], 123_456_789);
    let i = &j["topics"]["/i"]["first"];
    assert_eq!(i["encoding"], "16UC1");
    assert_eq!(i["data_len"], 24);
    assert_eq!(i["data_head"][0], 1000 % 256);
    let c = &j["topics"]["/c"]["first"];
    assert_eq!(f(&c["k"][0]), 615.0);
    assert_eq!(c["roi"]["do_rectify"], true);
    let d = &j["topics"]["/d"]["first"];
    assert_eq!(
        d["detections"][0]["results"][0]["hypothesis"]["class_id"],
        "mug"
    );
    assert_eq!(
        f(&d["detections"][0]["bbox"]["center"]["position"]["y"]),
        50.25
    );
    assert_eq!(d["detections"][0]["id"], "7");
    let k = &j["topics"]["/k"]["first"];
    assert_eq!(k["width"], 2);
    assert_eq!(k["fields"][3]["name"], "rgb");
    assert_eq!(k["fields"][2]["offset"], 8);
    assert_eq!(k["fields"][0]["datatype"], 7);
    assert_eq!(k["data_len"], 32);
    // x of the first point, 0.5f32 little endian: 00 00 00 3f.
    assert_eq!(k["data_head"][3], 0x3f);
    assert_eq!(k["is_dense"], true);
}

#[test]
fn image_pixel_accessors_handle_padding_endianness_and_encodings() {
    // 2x2 16UC1, big endian, rows padded to 6 bytes: 1000, 0 | 2, 65535 mm.
    let be = Image {
        header: Header::default(),
        height: 2,
        width: 2,
        encoding: "16UC1".into(),
        is_bigendian: 1,
        step: 6,
        data: vec![0x03, 0xe8, 0, 0, 9, 9, 0, 2, 0xff, 0xff, 9, 9],
    };
    let d = be.depth_m().unwrap();
    assert_eq!(d[0], 1.0);
    assert!(d[1].is_nan());
    assert_eq!((d[2], d[3]), (0.002, 65.535));
    assert_eq!(be.depth_mm().unwrap(), [1000, 0, 2, 65535]);
    // 32FC1 little endian: 0 and NaN are no depth.
    let mut data = Vec::new();
    for v in [1.5f32, 0.0, f32::NAN, 0.25] {
        data.extend(v.to_le_bytes());
    }
    let f = Image {
        encoding: "32FC1".into(),
        is_bigendian: 0,
        step: 8,
        data,
        ..be.clone()
    };
    let d = f.depth_m().unwrap();
    assert_eq!((d[0], d[3]), (1.5, 0.25));
    assert!(d[1].is_nan() && d[2].is_nan());
    // bgr8 comes out as rgb; a short buffer and a wrong encoding are errors.
    let bgr = Image {
        encoding: "bgr8".into(),
        step: 6,
        data: vec![1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
        ..be.clone()
    };
    assert_eq!(
        bgr.rgb8().unwrap(),
        [[3, 2, 1], [6, 5, 4], [9, 8, 7], [12, 11, 10]]
    );
    assert!(Image {
        data: vec![0; 5],
        ..bgr.clone()
    }
    .rgb8()
    .is_err());
    assert!(bgr.depth_m().is_err());
}
