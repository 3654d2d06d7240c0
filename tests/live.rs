//! The live camera (`hardware::live::McapTail`, `flight::live::LiveVision`;
//! issue 24 item 3): a `sim-record` bag copied into a file piece by piece
//! while it is read, as `ros2 bag record` writes one, is perceived frame for
//! frame exactly as a fresh perceiver perceives the finished bag read by the
//! ordinary reader (`recording::Bag`, `replay::image_stream`).

use std::collections::BTreeMap;
use std::time::{Duration, Instant};

use aerograsp::flight::live::{LiveVision, MakePerceiver};
use aerograsp::hardware::live::{LiveTopics, McapTail};
use aerograsp::mesh::{Mesh, Units};
use aerograsp::mission::VisionSource;
use aerograsp::perception::cloud::DepthImage;
use aerograsp::perception::detector::{backend, LoadOptions, OnnxDetector};
use aerograsp::perception::pipeline::{Perceiver, Seeding};
use aerograsp::perception::tracker::{RgbdFrame, Tracker, TrackerParams};
use aerograsp::recording::discover::Topics;
use aerograsp::recording::Bag;

use crate::util::root;

fn make(mesh: Mesh) -> MakePerceiver {
    let model = root().join("models/ycb_051_large_clamp.onnx");
    Box::new(move |cam| {
        let tracker = Tracker::from_mesh(&mesh, cam, TrackerParams::default())?;
        let opts = LoadOptions {
            backend: backend::auto(None),
            ..Default::default()
        };
        let detector = Box::new(OnnxDetector::load(&model, &opts)?);
        Ok(Perceiver::new(
            tracker,
            Seeding::Detector {
                detector,
                class: Some(0),
            },
        ))
    })
}

#[test]
fn a_recording_still_being_written_is_perceived_frame_for_frame_as_it_lands() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("clamp.mcap");
    let mesh_path = crate::util::record_swaying_clamp(&bag, "2");
    let mesh = aerograsp::mesh::load(&mesh_path, Units::Metres).unwrap().0;
    let t = Topics::default();
    let growing = tmp.path().join("growing.mcap");
    // The recorder: the bag's bytes land 32 KiB every 3 ms.
    let topics = LiveTopics {
        depth: t.depth.clone(),
        color: Some(t.color.clone()),
        camera_info: t.camera_info.clone(),
    };
    let writer = crate::util::grow_recording(&bag, &growing);
    let tail = McapTail::open(&growing, topics, 2.0).unwrap();
    let mut live = LiveVision::new(tail, make(mesh.clone()), nalgebra::Isometry3::identity());
    let t0 = Instant::now();
    let mut observations = 0;
    while live.tail().stats().ended.is_none() {
        observations += usize::from(live.poll_observation().is_some());
        assert!(t0.elapsed().as_secs() < 120, "the tail never ended");
        std::thread::sleep(Duration::from_millis(2));
    }
    observations += usize::from(live.poll_observation().is_some());
    writer.join().unwrap();
    let stats = live.tail().stats();
    assert_eq!(
        stats.ended.as_deref(),
        Some("the recording ended (footer)"),
        "{stats:?}"
    );
    assert_eq!(stats.undecoded, 0);
    assert_eq!(live.skipped, 0, "{:?}", live.last_error);
    assert!(observations > 0);

    // The finished bag through the ordinary reader and a fresh perceiver.
    let b = Bag::open(&bag).unwrap();
    let cam = aerograsp::replay::inputs::camera_of(&b, &t.camera_info)
        .unwrap()
        .0;
    let mut colors: BTreeMap<u64, Vec<u8>> = BTreeMap::new();
    for m in aerograsp::replay::inputs::image_stream(&b, &t.color).unwrap() {
        let (h, im) = m.unwrap();
        let rgb: Vec<u8> = im.unwrap().rgb8().unwrap().into_iter().flatten().collect();
        colors.insert((h.stamp.to_secs() * 1e9).round() as u64, rgb);
    }
    let mut p = (make(mesh))(cam).unwrap();
    let mut reference = Vec::new();
    for m in aerograsp::replay::inputs::image_stream(&b, &t.depth).unwrap() {
        let (h, im) = m.unwrap();
        let depth = im.unwrap().depth_mm().unwrap();
        let s = h.stamp.to_secs();
        let rgb = &colors[&((s * 1e9).round() as u64)];
        let frame = RgbdFrame {
            t: s,
            depth: DepthImage::Millimetres(&depth),
            rgb: Some(rgb),
            world_from_camera: None,
        };
        reference.push((s, p.step(&frame).unwrap().output.measured));
    }
    let got = live.measurements();
    assert_eq!(got.len(), reference.len(), "every frame landed");
    let mut tracked = 0;
    for (g, (s, r)) in got.iter().zip(&reference) {
        assert_eq!(g.stamp_s, *s);
        assert_eq!(g.measured, *r, "frame at {s} s");
        tracked += usize::from(r.is_some());
    }
    assert!(
        tracked >= 10,
        "the track locked on {tracked} of {} frames",
        reference.len()
    );
    eprintln!(
        "live: {} frames, {tracked} measured, {observations} observations polled",
        got.len()
    );
}

/// `fly --dry-run --camera` on the clamp051 scenario (its detector); stdout
/// and stderr.
fn dry_run_camera(
    camera: &std::path::Path,
    db: &std::path::Path,
    extra: &[&str],
) -> std::process::Output {
    let scen = root().join("datasets/scenarios/clamp051_detector.toml");
    let mut args = vec![
        "fly",
        "--scenario",
        scen.to_str().unwrap(),
        "--db-dir",
        db.to_str().unwrap(),
        "--dry-run",
        "--camera",
        camera.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    crate::util::aerograsp(&args)
}

#[test]
fn the_dry_run_checks_the_live_camera_sees_frames_and_tells_whether_the_object_is_in_view() {
    let tmp = tempfile::tempdir().unwrap();
    let bag = tmp.path().join("clamp.mcap");
    crate::util::record_swaying_clamp(&bag, "1");
    // The recorder is writing: a go, the object measured about 1 m ahead
    // (sim-record's "front:1.0").
    let growing = tmp.path().join("growing.mcap");
    let writer = crate::util::grow_recording(&bag, &growing);
    let o = dry_run_camera(&growing, tmp.path(), &["--json"]);
    writer.join().unwrap();
    assert!(o.status.success(), "{}", crate::util::stderr(&o));
    let j = crate::util::json(&o);
    let cam = j["checks"]
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["check"] == "camera")
        .unwrap()
        .clone();
    assert_eq!(cam["go"], true, "{cam}");
    let detail = cam["detail"].as_str().unwrap();
    assert!(detail.contains("640x480"), "{detail}");
    let at: f64 = detail
        .split("the object measured in ")
        .nth(1)
        .and_then(|r| r.split(" at ").nth(1))
        .and_then(|r| r.trim_end_matches(" m").parse().ok())
        .unwrap_or_else(|| panic!("no measured range in {detail:?}"));
    assert!((0.8..1.25).contains(&at), "{detail}");
    // A recorder that has written nothing: no-go, exit 1, one line.
    let empty = tmp.path().join("empty.mcap");
    std::fs::File::create(&empty).unwrap();
    let o = dry_run_camera(&empty, tmp.path(), &["--camera-wait", "1"]);
    assert_eq!(o.status.code(), Some(1));
    let e = crate::util::stderr(&o);
    assert!(e.contains("no-go: camera") && e.lines().count() == 1, "{e}");
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(
        out.lines()
            .any(|l| l.starts_with("no-go  camera") && l.contains("no camera calibration within")),
        "{out}"
    );
    // No such file: exit 2, one line naming it.
    let gone = tmp.path().join("gone.mcap");
    let o = dry_run_camera(&gone, tmp.path(), &[]);
    assert_eq!(o.status.code(), Some(2));
    let e = crate::util::stderr(&o);
    assert!(e.contains("gone.mcap") && e.lines().count() == 1, "{e}");
    // A live camera does not fly the simulated UAV, nor without the arms.
    let scen = root().join("datasets/scenarios/clamp051_detector.toml");
    let o = crate::util::aerograsp(&[
        "fly",
        "--scenario",
        scen.to_str().unwrap(),
        "--db-dir",
        tmp.path().to_str().unwrap(),
        "--camera",
        bag.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let e = crate::util::stderr(&o);
    assert!(
        e.contains("--camera: a live camera flies with --backend mavlink and --arms"),
        "{e}"
    );
}
