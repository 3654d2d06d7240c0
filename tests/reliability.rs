//! Reliability (issue 21): each finding of the mutation campaign on its
//! minimal input. Every bad input is exit 2 with one line on stderr (or a
//! library error), never a panic (101), an abort or a hang: CLI runs here
//! are bounded in time and, where the finding was an allocation, in
//! address space (4 GiB, as the campaign ran them).

use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

use aerograsp::grasp_db::{self, DbKey, DbPayload, DbProblem};
use aerograsp::mesh::{self, Units};
use aerograsp::recording::msgs::{CameraInfo, Header, Image, StringMsg};
use aerograsp::recording::{topics, Bag, BagWriter, WriteOptions};

use crate::util::{db_of, root, u_prism, ycb_mesh};

const BIN: &str = env!("CARGO_BIN_EXE_aerograsp");

/// Runs the CLI under a 4 GiB address-space limit and a time limit; a run
/// past the time limit is killed and fails the test as a hang.
fn run_bounded(args: &[&str], limit: Duration) -> Output {
    let mut cmd = Command::new("bash");
    cmd.arg("-c")
        .arg("ulimit -v 4194304; exec \"$0\" \"$@\"")
        .arg(BIN)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = cmd.spawn().expect("spawn aerograsp");
    let t0 = Instant::now();
    loop {
        if child.try_wait().expect("wait").is_some() {
            return child.wait_with_output().expect("output");
        }
        if t0.elapsed() > limit {
            let _ = child.kill();
            let o = child.wait_with_output().expect("output");
            panic!(
                "{args:?} hung for {limit:?}; stderr: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Exit 2 with exactly one line on stderr that contains `needle`.
fn assert_exit2(args: &[&str], needle: &str) {
    let o = run_bounded(args, Duration::from_secs(60));
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
    assert!(e.contains(needle), "{args:?}: {e}");
}

fn write(dir: &Path, name: &str, bytes: impl AsRef<[u8]>) -> String {
    let p = dir.join(name);
    std::fs::write(&p, bytes).unwrap();
    p.to_str().unwrap().to_string()
}

#[test]
fn ape_refuses_a_position_beyond_1e9_m_instead_of_hanging() {
    let dir = tempfile::tempdir().unwrap();
    let gt_text =
        std::fs::read_to_string(root().join("datasets/trajectories/freiburg1_xyz-groundtruth.txt"))
            .unwrap();
    let lines: Vec<&str> = gt_text
        .lines()
        .filter(|l| !l.starts_with('#'))
        .take(50)
        .collect();
    let gt = write(dir.path(), "gt.txt", lines.join("\n"));
    let mut est_lines: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    let f: Vec<&str> = lines[20].split_whitespace().collect();
    est_lines[20] = format!("{} 1e200 {}", f[0], f[2..].join(" "));
    let est = write(dir.path(), "est.txt", est_lines.join("\n"));
    assert_exit2(&["ape", &gt, &est], "beyond");
    // Not aligned: the old build printed "rmse inf" and exited 0.
    assert_exit2(&["ape", &gt, &est, "--align", "none"], "beyond");
    // The untouched estimate still aligns to the identity.
    let ok = run_bounded(&["ape", &gt, &gt, "--json"], Duration::from_secs(60));
    assert!(ok.status.success());
    let j: serde_json::Value = serde_json::from_slice(&ok.stdout).unwrap();
    assert!(j["translation_m"]["rmse"].as_f64().unwrap() < 1e-9);
}

#[test]
fn images_with_no_pixel_are_errors_not_panics() {
    for enc in ["rgb8", "16UC1"] {
        let img = Image {
            header: Header::default(),
            height: 0,
            width: 0,
            encoding: enc.into(),
            is_bigendian: 0,
            step: 0,
            data: Vec::new(),
        };
        assert!(img.rgb8().is_err() || enc != "rgb8");
        assert!(img.depth_m().is_err());
        assert!(img.depth_mm().is_err() || enc != "16UC1");
    }
    // A bag with a 0x0 colour image: detect --bag exits 2.
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("empty_image.mcap");
    let mut w = BagWriter::create(&bag, WriteOptions::default()).unwrap();
    let t = w
        .add_topic::<Image>(topics::COLOR, &BTreeMap::new())
        .unwrap();
    let empty = Image::from_rgb8(Header::new(1, topics::CAMERA), 0, 0, Vec::new());
    w.write(t, 1, &empty).unwrap();
    w.finish().unwrap();
    let fd = root().join("datasets/models/FastestDet.onnx");
    let out = dir.path().join("det.mcap");
    assert_exit2(
        &[
            "detect",
            "--backend",
            "tract",
            "--model",
            fd.to_str().unwrap(),
            "--bag",
            bag.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ],
        "no pixel",
    );
    assert!(!out.exists());
}

fn refused(key: &DbKey, p: &DbPayload) -> bool {
    matches!(
        grasp_db::decode(&grasp_db::encode(key, p)),
        Err(DbProblem::BadContacts(_))
    )
}

#[test]
fn a_db_whose_contacts_were_changed_under_a_recomputed_crc_is_refused() {
    let (key, good) = db_of(&u_prism(0.01), 0.004);
    assert!(grasp_db::decode(&grasp_db::encode(&key, &good)).is_ok());
    let n = good.contacts.hits.len();
    assert!(n > 10);
    // One entry flag flipped: the old build loaded it with one pair less.
    let mut p = good.clone();
    p.contacts.hits[n / 2].enters_forward ^= true;
    assert!(refused(&key, &p), "entry flag");
    // Another face named.
    let mut p = good.clone();
    let f = p.contacts.hits[n / 3].face;
    p.contacts.hits[n / 3].face = (f + 1) % good.faces.len() as u32;
    assert!(refused(&key, &p), "face index");
    // A face beyond the mesh (the old build indexed out of bounds).
    let mut p = good.clone();
    p.contacts.hits[0].face = u32::MAX;
    assert!(refused(&key, &p), "face out of range");
    // A point moved 1 mm along its line: off its face.
    let mut p = good.clone();
    p.contacts.hits[n / 4].point[0] += 1e-3;
    p.contacts.hits[n / 4].point[1] += 1e-3;
    p.contacts.hits[n / 4].point[2] += 1e-3;
    assert!(refused(&key, &p), "point");
    // Offsets past the hits, out of order, or one short.
    let mut p = good.clone();
    let last = p.contacts.lines[2].offsets.len() - 1;
    p.contacts.lines[2].offsets[last] += 1;
    assert!(refused(&key, &p), "offset past the end");
    let mut p = good.clone();
    let o = &mut p.contacts.lines[1].offsets;
    let k = o.windows(2).position(|w| w[0] < w[1]).unwrap();
    o[k] = o[k + 1] + 1;
    assert!(refused(&key, &p), "offsets out of order");
    let mut p = good.clone();
    p.contacts.lines[0].offsets.pop();
    assert!(refused(&key, &p), "offset count");
}

#[test]
fn random_payload_flips_under_a_recomputed_crc_never_load_different_contacts() {
    let (m, _) = mesh::load(&ycb_mesh("ycb_052_extra_large_clamp.stl"), Units::Metres).unwrap();
    let (key, good) = db_of(&m, 0.005);
    let want = good.contacts.stats();
    let bytes = grasp_db::encode(&key, &good);
    let body = grasp_db::HEADER_LEN;
    let mut rng = aerograsp::rng::SplitMix64::new(21);
    let (mut err, mut same) = (0, 0);
    for _ in 0..150 {
        let mut b = bytes.clone();
        let i = body + (rng.next_u64() as usize) % (b.len() - body);
        b[i] ^= 1 << (rng.next_u64() % 8);
        let mut h = crc32fast::Hasher::new();
        h.update(&b[..80]);
        h.update(&b[body..]);
        b[80..84].copy_from_slice(&h.finalize().to_le_bytes());
        match grasp_db::decode(&b) {
            Err(_) => err += 1,
            Ok((_, p)) => {
                // Only a flip no grasp can see may pass (the last bits of
                // a coordinate): the counts are the original's.
                assert_eq!(p.contacts.stats(), want, "byte {i} loaded changed contacts");
                same += 1;
            }
        }
    }
    assert!(err > 100, "{err} refused, {same} benign");
    // The CLI's check says so on one line.
    let dir = tempfile::tempdir().unwrap();
    let mut p = good.clone();
    p.contacts.hits[7].enters_forward ^= true;
    let f = write(dir.path(), "forged.agdb", grasp_db::encode(&key, &p));
    assert_exit2(&["db", "check", &f], "corrupt contacts");
}

#[test]
fn urdf_with_fixed_joints_only_too_deep_duplicate_names_or_another_root_is_refused() {
    use aerograsp::kinematics::urdf::chain_from_urdf_str;
    let dir = tempfile::tempdir().unwrap();
    let fixed = r#"<?xml version="1.0"?>
<robot name="f">
  <link name="a"/><link name="b"/>
  <joint name="j" type="fixed"><parent link="a"/><child link="b"/></joint>
</robot>"#;
    let f = write(dir.path(), "fixed.urdf", fixed);
    assert_exit2(&["arm", "info", "--arm", &f, "--derive-dh"], "fixed");
    let deep = format!(
        "<robot name=\"d\">{}{}</robot>",
        "<link>".repeat(20_000),
        "</link>".repeat(20_000)
    );
    let d = write(dir.path(), "deep.urdf", &deep);
    assert_exit2(&["arm", "info", "--arm", &d], "deeper than");
    let e = |t: &str| chain_from_urdf_str(t, "t.urdf").unwrap_err().to_string();
    let dup_link = r#"<robot name="r"><link name="a"/><link name="a"/></robot>"#;
    assert!(e(dup_link).contains("two links"), "{}", e(dup_link));
    let dup_joint = r#"<robot name="r"><link name="a"/><link name="b"/><link name="c"/>
      <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
      <joint name="j" type="revolute"><parent link="b"/><child link="c"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#;
    assert!(e(dup_joint).contains("two joints"), "{}", e(dup_joint));
    let other_root = r#"<?xml version="1.0"?><!-- c --><sdf name="r"><link name="a"/></sdf>"#;
    assert!(e(other_root).contains("<robot>"), "{}", e(other_root));
    // The built-in arms still load.
    let urdf = std::fs::read_to_string(root().join("models/arm_6dof.urdf")).unwrap();
    assert_eq!(chain_from_urdf_str(&urdf, "6dof").unwrap().dof(), 6);
}

#[test]
fn gripper_lengths_and_roll_samples_have_caps() {
    use aerograsp::planner::gripper::{Gripper, STRONG_GRIPPER_JSON};
    let mut v: serde_json::Value = serde_json::from_str(STRONG_GRIPPER_JSON).unwrap();
    assert!(Gripper::from_json_str(&v.to_string(), "g").is_ok());
    v["finger_length"] = serde_json::json!(1e300);
    let e = Gripper::from_json_str(&v.to_string(), "g")
        .unwrap_err()
        .to_string();
    assert!(e.contains("finger_length"), "{e}");
    let mut v: serde_json::Value = serde_json::from_str(STRONG_GRIPPER_JSON).unwrap();
    v["roll_samples"] = serde_json::json!(u32::MAX);
    let e = Gripper::from_json_str(&v.to_string(), "g")
        .unwrap_err()
        .to_string();
    assert!(e.contains("roll_samples"), "{e}");
    // The CLI, under the address-space cap (the old build asked for 137 GB).
    let dir = tempfile::tempdir().unwrap();
    let g = write(dir.path(), "g.json", v.to_string());
    let mesh = ycb_mesh("ycb_052_extra_large_clamp.stl");
    assert_exit2(
        &[
            "rank",
            "--mesh",
            mesh.to_str().unwrap(),
            "--object-pose=0.25,0,-0.25,0,0,0,1",
            "--gripper",
            &g,
            "--db-dir",
            dir.path().to_str().unwrap(),
        ],
        "roll_samples",
    );
}

#[test]
fn readers_check_counts_against_the_file_before_allocating() {
    // A cloud PLY announcing 4e9 vertices (the old build asked for 48 GB).
    let ply = "ply\nformat binary_little_endian 1.0\nelement vertex 4000000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0";
    let e = aerograsp::perception::cloud_io::parse_ply(ply.as_bytes()).unwrap_err();
    assert!(e.to_string().contains("4000000000"), "{e}");
    let dir = tempfile::tempdir().unwrap();
    let p = write(dir.path(), "huge.ply", ply);
    assert_exit2(&["icp", &p, &p], "truncated");
    // A 136-byte MCAP whose chunk's compression string is u32::MAX long
    // (the old build asked for 4 GB before failing).
    let mut m = b"\x89MCAP0\r\n".to_vec();
    let record = |m: &mut Vec<u8>, op: u8, body: &[u8]| {
        m.push(op);
        m.extend_from_slice(&(body.len() as u64).to_le_bytes());
        m.extend_from_slice(body);
    };
    let mut header = Vec::new();
    for s in ["ros2", "x"] {
        header.extend_from_slice(&(s.len() as u32).to_le_bytes());
        header.extend_from_slice(s.as_bytes());
    }
    record(&mut m, 0x01, &header);
    let mut chunk = vec![0u8; 28];
    chunk.extend_from_slice(&u32::MAX.to_le_bytes());
    chunk.extend_from_slice(&[0u8; 8 + 40]);
    record(&mut m, 0x06, &chunk);
    m.extend_from_slice(b"\x89MCAP0\r\n");
    let bag = write(dir.path(), "clen.mcap", &m);
    let o = run_bounded(&["bag", "info", &bag], Duration::from_secs(60));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        matches!(o.status.code(), Some(0 | 2)),
        "{:?}: {e}",
        o.status
    );
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        Bag::open(Path::new(&bag)).is_err() || e.contains("warning"),
        "{e}"
    );
    // graspgen sizes its job first: the extra-large clamp at 0.05 mm needs
    // about 4 GB (the old build took it, and wrote a 1.2 GB database).
    let clamp = ycb_mesh("ycb_052_extra_large_clamp.stl");
    assert_exit2(
        &[
            "graspgen",
            clamp.to_str().unwrap(),
            "--resolution",
            "0.00005",
            "--db",
            dir.path().to_str().unwrap(),
        ],
        "--max-memory",
    );
}

#[test]
fn an_uncompressed_chunk_with_a_wrong_crc_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("crc.mcap");
    let mut w = BagWriter::create(&path, WriteOptions::default()).unwrap();
    let t = w.add_topic::<StringMsg>("/s", &BTreeMap::new()).unwrap();
    let msg = StringMsg {
        data: "MARKER-0123456789".into(),
    };
    w.write(t, 1, &msg).unwrap();
    w.finish().unwrap();
    assert!(Bag::open(&path).is_ok());
    let mut bytes = std::fs::read(&path).unwrap();
    let at = bytes
        .windows(17)
        .position(|w| w == b"MARKER-0123456789")
        .unwrap();
    bytes[at + 10] ^= 0x01;
    std::fs::write(&path, &bytes).unwrap();
    let Err(e) = Bag::open(&path) else {
        panic!("a changed chunk must not open");
    };
    assert!(e.to_string().contains("CRC"), "{e}");
}

#[test]
fn scenario_numbers_out_of_any_real_range_are_refused_with_their_key() {
    use aerograsp::flight::scenario::Scenario;
    for (text, key) in [
        ("[uav]\nmax_speed = 1e-6\n", "uav.max_speed"),
        ("[uav]\ntakeoff_height_m = 1e6\n", "uav.takeoff_height_m"),
        ("[mission]\ncontrol_hz = 1e300\n", "mission.control_hz"),
        ("[camera]\nrate_hz = 1e300\n", "camera.rate_hz"),
        ("[uav]\nmax_accel = 1e-300\n", "uav.max_accel"),
        ("[uav]\npose_sigma_m = 1e300\n", "uav.pose_sigma_m"),
        ("[uav]\noscillation_m = 1e300\n", "uav.oscillation_m"),
        ("[uav]\ngust_accel = 1e300\n", "uav.gust_accel"),
        (
            "[mission]\nswitch_dwell_s = nan\n",
            "mission.switch_dwell_s",
        ),
        (
            "[mission]\nswitch_dwell_s = -1.0\n",
            "mission.switch_dwell_s",
        ),
        ("[camera]\nmax_range_m = inf\n", "camera.max_range_m"),
        ("[object]\nposition = [3.0, 0.0, 1.2, 4.0]\n", "3 numbers"),
        ("[uav]\nhome = [0.0, 0.0, 0.0, 0.0, 0.0]\n", "3 numbers"),
    ] {
        let e = Scenario::from_toml_str(text, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains(key), "{text}: {e}");
    }
    for f in [
        "clamp_hover.toml",
        "clamp_moving.toml",
        "clamp_turning.toml",
        "clamp051_detector.toml",
        "clamp_hover_4dof.toml",
        "clamp_moving_4dof.toml",
        "clamp_turning_4dof.toml",
        "clamp051_detector_4dof.toml",
    ] {
        let text = std::fs::read_to_string(root().join("datasets/scenarios").join(f)).unwrap();
        Scenario::from_toml_str(&text, f).unwrap();
    }
    Scenario::default().validate("default").unwrap();
}

#[test]
fn detector_thresholds_sidecars_and_truncated_jpegs_are_refused() {
    let fd = root().join("datasets/models/FastestDet.onnx");
    let fd = fd.to_str().unwrap();
    let img = root().join("datasets/models/fastestdet_test_3.jpg");
    let base = ["detect", "--backend", "tract", "--model", fd];
    let with = |extra: &[&str]| -> Vec<String> {
        base.iter().chain(extra).map(|s| s.to_string()).collect()
    };
    fn args(v: &[String]) -> Vec<&str> {
        v.iter().map(String::as_str).collect()
    }
    for (flag, v) in [
        ("--score", "2"),
        ("--score", "-1"),
        ("--iou", "nan"),
        ("--iou", "inf"),
    ] {
        let a = with(&[img.to_str().unwrap(), flag, v]);
        assert_exit2(&args(&a), "[0, 1]");
    }
    let dir = tempfile::tempdir().unwrap();
    let jpeg = std::fs::read(&img).unwrap();
    let cut = write(dir.path(), "cut.jpg", &jpeg[..jpeg.len() / 2]);
    assert_exit2(&args(&with(&[&cut])), "truncated JPEG");
    for (side, needle) in [
        (r#"{"std": [0, 0, 0]}"#, "std"),
        (r#"{"classes": []}"#, "classes"),
        (r#"{"width": 0, "height": 352}"#, "width"),
        (r#"{"score_threshold": 2.0}"#, "score threshold"),
        (r#"{"nms_iou": -0.5}"#, "NMS IoU"),
    ] {
        let s = write(dir.path(), "side.detector.json", side);
        assert_exit2(&args(&with(&[img.to_str().unwrap(), "--spec", &s])), needle);
    }
    // A "library" that is not a shared library: exit 2, not a hang.
    let not_lib = write(dir.path(), "libonnxruntime.so", "not a library\n");
    assert_exit2(
        &[
            "detect",
            "--backend",
            "ort",
            "--ort-lib",
            &not_lib,
            "--model",
            fd,
            img.to_str().unwrap(),
        ],
        "libonnxruntime.so",
    );
}

#[test]
fn pose_replay_refuses_a_camera_with_no_focal_length() {
    let dir = tempfile::tempdir().unwrap();
    let bag = dir.path().join("k0.mcap");
    let mut w = BagWriter::create(&bag, WriteOptions::default()).unwrap();
    let t = w
        .add_topic::<CameraInfo>(topics::CAMERA_INFO, &BTreeMap::new())
        .unwrap();
    let info = CameraInfo {
        width: 640,
        height: 480,
        k: [0.0, 0.0, 320.0, 0.0, 0.0, 240.0, 0.0, 0.0, 1.0],
        ..CameraInfo::default()
    };
    w.write(t, 1, &info).unwrap();
    w.finish().unwrap();
    let mesh = ycb_mesh("ycb_035_power_drill.stl");
    assert_exit2(
        &[
            "pose-replay",
            "--init-from-mocap",
            "true",
            bag.to_str().unwrap(),
            "--mesh",
            mesh.to_str().unwrap(),
        ],
        "bad camera intrinsics",
    );
}

#[test]
fn obj_faces_of_fewer_than_3_vertices_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("two.obj");
    std::fs::write(
        &p,
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 2\nf 1 3 4\nf 2 3 4\nf 1 2 4\n",
    )
    .unwrap();
    let e = mesh::load(&p, Units::Metres).unwrap_err().to_string();
    assert!(e.contains("2 vertices") && e.contains("6"), "{e}");
}

#[test]
fn usage_errors_and_negative_values_are_one_line() {
    let mesh = ycb_mesh("ycb_048_hammer.stl");
    let m = mesh.to_str().unwrap();
    // `-1` is the value of --resolution, refused by its check.
    assert_exit2(&["graspgen", m, "--resolution", "-1"], "resolution");
    assert_exit2(&["graspgen"], "error:");
    assert_exit2(&["graspgen", m, "--no-such-flag"], "--no-such-flag");
    assert_exit2(&["no-such-command"], "no-such-command");
    let help = run_bounded(&["graspgen", "--help"], Duration::from_secs(30));
    assert!(help.status.success());
    assert!(String::from_utf8_lossy(&help.stdout).contains("--resolution"));
}

#[test]
fn human_output_on_a_closed_stdout_exits_0_quietly() {
    let dir = tempfile::tempdir().unwrap();
    let scen = root().join("datasets/scenarios/clamp_hover.toml");
    let mut child = Command::new(BIN)
        .args([
            "fly",
            "--scenario",
            scen.to_str().unwrap(),
            "--db-dir",
            dir.path().to_str().unwrap(),
            // The calibrated vision: the broken pipe is the subject, and
            // the pipeline's rendering would only make the flight longer.
            "--vision",
            "model",
        ])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Close the reading end before the mission prints (it flies for a
    // while first): its first line meets a broken pipe.
    drop(child.stdout.take());
    let o = child.wait_with_output().unwrap();
    let e = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(0), "{e}");
    assert!(!e.contains("panicked") && !e.contains("Broken pipe"), "{e}");
}

#[test]
fn orphan_temporary_files_of_killed_db_writers_are_removed() {
    let dir = tempfile::tempdir().unwrap();
    let mesh = ycb_mesh("ycb_048_hammer.stl");
    let run = || {
        let o = run_bounded(
            &[
                "graspgen",
                mesh.to_str().unwrap(),
                "--db",
                dir.path().to_str().unwrap(),
                "--json",
            ],
            Duration::from_secs(120),
        );
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
        std::path::PathBuf::from(j["db"].as_str().unwrap())
    };
    let db = run();
    let name = db.file_name().unwrap().to_string_lossy().into_owned();
    let killed = dir.path().join(format!(".{name}.killed1.tmp"));
    let live = dir.path().join(format!(".{name}.writing.tmp"));
    for p in [&killed, &live] {
        std::fs::write(p, b"partial").unwrap();
    }
    // A live writer holds its temporary file locked; a killed one's lock
    // died with it.
    let held = std::fs::File::open(&live).unwrap();
    held.lock().unwrap();
    std::thread::sleep(aerograsp::fs::ORPHAN_AGE * 2);
    assert_eq!(run(), db);
    assert!(!killed.exists(), "a killed writer's file is removed");
    assert!(live.exists(), "a live writer's file is left alone");
    drop(held);
}

/// Kills `args` with SIGKILL after `delay` and checks that `out` is absent
/// or whole (`whole`).
fn kill_at(args: &[&str], delay: Duration, out: &Path, whole: &dyn Fn(&Path) -> bool) {
    let mut child = Command::new(BIN)
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    std::thread::sleep(delay);
    let _ = child.kill();
    let _ = child.wait();
    assert!(
        !out.exists() || whole(out),
        "{args:?} killed after {delay:?} left a partial {}",
        out.display()
    );
}

/// No `.*.tmp` file or folder left in `dir`.
fn assert_no_orphan(dir: &Path) {
    let left: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with('.') && n.ends_with(".tmp"))
        .collect();
    assert!(left.is_empty(), "{}: {left:?}", dir.display());
}

/// `trials` kills spread over one run of each writer: graspgen, sim-record,
/// sim-dataset and pose-replay --out. No partial file at any output path,
/// and the next complete run leaves no orphan.
fn kill_campaign(trials: u32) {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let hammer = ycb_mesh("ycb_048_hammer.stl");
    let drill = ycb_mesh("ycb_035_power_drill.stl");
    let (hammer, drill) = (hammer.to_str().unwrap(), drill.to_str().unwrap());
    let db = d.join("db");
    let bag = d.join("rec.mcap");
    let data = d.join("data");
    let est = d.join("est.mcap");
    let (dbs, bags, datas, ests) = (
        db.to_str().unwrap(),
        bag.to_str().unwrap(),
        data.to_str().unwrap(),
        est.to_str().unwrap(),
    );
    // A folder the killed run never got to create holds no partial file.
    let db_whole = |p: &Path| {
        std::fs::read_dir(p).map_or(true, |r| {
            r.flatten().all(|e| {
                let n = e.file_name().to_string_lossy().into_owned();
                !n.ends_with(".agdb") || grasp_db::read(&e.path()).is_ok()
            })
        })
    };
    let bag_whole = |p: &Path| Bag::open(p).is_ok_and(|b| b.warning().is_none());
    let data_whole = |p: &Path| {
        p.join("poses.csv").is_file()
            && p.join("data.yaml").is_file()
            && std::fs::read_dir(p.join("images")).map_or(0, |r| r.count()) == 12
    };
    type Whole<'a> = &'a dyn Fn(&Path) -> bool;
    let jobs: Vec<(Vec<&str>, &Path, Whole, Option<&Path>)> = vec![
        (
            vec!["graspgen", hammer, "--resolution", "0.001", "--db", dbs],
            &db,
            &db_whole,
            Some(&db),
        ),
        (
            vec![
                "sim-record",
                "--mesh",
                drill,
                "--trajectory",
                "front:1.0",
                "--duration",
                "1",
                "--out",
                bags,
            ],
            &bag,
            &bag_whole,
            None,
        ),
        (
            vec![
                "sim-dataset",
                "--mesh",
                drill,
                "--count",
                "12",
                "--out",
                datas,
            ],
            &data,
            &data_whole,
            Some(&data),
        ),
        (
            vec![
                "pose-replay",
                "--init-from-mocap",
                "true",
                bags,
                "--mesh",
                drill,
                "--out",
                ests,
            ],
            &est,
            &bag_whole,
            None,
        ),
    ];
    for (args, out, whole, clear) in &jobs {
        // One whole run, timed, gives the spread of the kills.
        let t0 = Instant::now();
        let o = run_bounded(args, Duration::from_secs(300));
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let span = t0.elapsed();
        for i in 0..trials {
            if let Some(c) = clear {
                let _ = std::fs::remove_dir_all(c);
            }
            let delay = span.mul_f64((i as f64 + 0.5) / trials as f64);
            kill_at(args, delay, out, *whole);
        }
        std::thread::sleep(aerograsp::fs::ORPHAN_AGE * 2);
        if let Some(c) = clear {
            if !whole(c) {
                let _ = std::fs::remove_dir_all(c);
            }
        }
        if args[0] == "sim-dataset" {
            let _ = std::fs::remove_dir_all(&data);
        }
        let o = run_bounded(args, Duration::from_secs(300));
        assert!(
            o.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(whole(out));
        assert_no_orphan(d);
        if out.is_dir() {
            assert_no_orphan(out);
        }
    }
}

#[test]
fn killed_writers_leave_no_partial_output_and_no_orphan_after_the_next_run() {
    kill_campaign(2);
}

#[test]
#[ignore = "long campaign: cargo test --release -- --ignored kill_campaign_100"]
fn kill_campaign_100() {
    kill_campaign(25);
}
