//! The live camera (`hardware::live::McapTail`, `flight::live::LiveVision`;
//! issue 24 item 3): a `sim-record` bag copied into a file piece by piece
//! while it is read, as `ros2 bag record` writes one, is perceived frame for
//! frame exactly as a fresh perceiver perceives the finished bag read by the
//! ordinary reader (`recording::Bag`, `replay::image_stream`).

use std::collections::BTreeMap;
use std::io::Write;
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
    // The recorder: the bag's bytes land 32 KiB every 3 ms.
    let bytes = std::fs::read(&bag).unwrap();
    let growing = tmp.path().join("growing.mcap");
    let mut out = std::fs::File::create(&growing).unwrap();
    let topics = LiveTopics {
        depth: t.depth.clone(),
        color: Some(t.color.clone()),
        camera_info: t.camera_info.clone(),
    };
    let tail = McapTail::open(&growing, topics, 2.0).unwrap();
    let writer = std::thread::spawn(move || {
        for piece in bytes.chunks(32 * 1024) {
            out.write_all(piece).unwrap();
            out.flush().unwrap();
            std::thread::sleep(Duration::from_millis(3));
        }
    });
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
