//! The detector room: FastestDet on its test image against the reference
//! detections ONNX Runtime 1.32 gave (../shared/data/models/
//! fastestdet_test_3_expected.txt) on every backend at hand, the YOLO11n
//! export decoding on every backend, closed-form pre-processing and NMS,
//! mAP against pycocotools on a committed fixture (tests/ref/make_map_ref.py),
//! and the CLI's exit 2 with one line for each bad input.
//! The ort tests run when ORT_DYLIB_PATH names the ONNX Runtime library
//! (pip install onnxruntime==1.32.0), else they print a skip note.

use std::path::PathBuf;

use aerograsp::perception::detector::backend::{OutTensor, TensorData};
use aerograsp::perception::detector::{
    self, dataset, decode, map, nms, preprocess, spec, BackendKind, Detection, Detector, Layout,
    LoadOptions, OnnxDetector,
};

use crate::util::{aerograsp, json, root, stderr};

fn model(name: &str) -> PathBuf {
    root().join("datasets/models").join(name)
}

fn bad(name: &str) -> PathBuf {
    root().join("tests/data/bad").join(name)
}

/// The backends to test: tract always, ort when its library is given.
fn backends() -> Vec<BackendKind> {
    let mut v = vec![BackendKind::Tract];
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(_) => v.push(BackendKind::Ort),
        None => crate::util::skip("note: ORT_DYLIB_PATH not set: ort backend tests skipped"),
    }
    v
}

fn opts(b: BackendKind) -> LoadOptions {
    LoadOptions {
        backend: b,
        ..LoadOptions::default()
    }
}

/// `score class x1 y1 x2 y2` rows of the reference file (first line is a
/// comment of the script that made it).
fn expected_fastestdet() -> Vec<(f32, String, [i64; 4])> {
    let text = std::fs::read_to_string(model("fastestdet_test_3_expected.txt")).unwrap();
    text.lines()
        .filter(|l| !l.starts_with("out range") && !l.trim().is_empty())
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let b: Vec<i64> = f[2..6].iter().map(|s| s.parse().unwrap()).collect();
            (
                f[0].parse().unwrap(),
                f[1].to_string(),
                [b[0], b[1], b[2], b[3]],
            )
        })
        .collect()
}

#[test]
fn detector_fastestdet_reproduces_the_onnxruntime_reference_on_every_backend() {
    let expected = expected_fastestdet();
    assert_eq!(expected.len(), 15);
    let img = detector::load_image(&model("fastestdet_test_3.jpg")).unwrap();
    for b in backends() {
        let mut det = OnnxDetector::load(&model("FastestDet.onnx"), &opts(b)).unwrap();
        assert_eq!(det.spec.layout.name(), "fastest_det");
        assert_eq!(det.spec.classes.len(), 80);
        let (raw, _) = det.detect_raw(&img).unwrap();
        // The reference truncated to integer pixels (Python int()).
        let mut ours: Vec<(f32, String, [i64; 4], bool)> = raw
            .iter()
            .map(|d| {
                let bx = d.bbox.map(|v| v as i64);
                (d.score, det.spec.class_name(d.class_id), bx, false)
            })
            .collect();
        for (s, c, bx) in &expected {
            let m = ours.iter_mut().find(|o| {
                !o.3 && &o.1 == c
                    && (o.0 - s).abs() <= 0.01
                    && o.2.iter().zip(bx).all(|(a, e)| (a - e).abs() <= 1)
            });
            match m {
                Some(o) => o.3 = true,
                None => panic!("{}: no match for {s} {c} {bx:?} in {ours:?}", b.name()),
            }
        }
        // Every candidate clearly above the reference's lowest score is listed there.
        let lowest = expected.iter().map(|e| e.0).fold(1.0, f32::min);
        for o in &ours {
            assert!(
                o.3 || o.0 < lowest + 0.01,
                "{}: extra candidate {o:?}",
                b.name()
            );
        }
        // After NMS: one box per person, the best first.
        let (dets, _) = det.detect(&img).unwrap();
        assert!(!dets.is_empty() && dets.len() < raw.len());
        assert!((dets[0].score - 0.90).abs() <= 0.01);
    }
}

#[test]
fn detector_yolo11n_runs_and_decodes_on_every_backend() {
    let img = detector::load_image(&model("fastestdet_test_3.jpg")).unwrap();
    let mut all = Vec::new();
    for b in backends() {
        let mut det =
            OnnxDetector::load(&model("ir_marker_ball_yolo11n_640.onnx"), &opts(b)).unwrap();
        assert_eq!(det.spec.layout.name(), "ultralytics_v8");
        assert_eq!(det.spec.layout.num_classes(), Some(1));
        assert_eq!((det.spec.pre.width, det.spec.pre.height), (640, 640));
        assert_eq!(det.spec.pre.resize, preprocess::Resize::Letterbox);
        // Score every anchor: decoding must give 8400 finite boxes in the image.
        det.spec.score_threshold = -1.0;
        let (raw, _) = det.detect_raw(&img).unwrap();
        assert_eq!(raw.len(), 8400, "{}", b.name());
        for d in &raw {
            assert!(d.score.is_finite() && (0.0..=1.0).contains(&d.score));
            assert!(d.bbox[0] <= d.bbox[2] && d.bbox[1] <= d.bbox[3]);
            assert!(d.bbox[2] <= 500.0 && d.bbox[3] <= 335.0);
        }
        let best = raw.iter().map(|d| d.score).fold(0.0, f32::max);
        all.push((b, best));
    }
    // Both backends run the same network: same best score to 1e-3.
    if let [(_, a), (_, b)] = all.as_slice() {
        assert!((a - b).abs() < 1e-3, "tract {a} vs ort {b}");
    }
}

#[test]
fn detector_letterbox_maps_back_to_the_image_in_closed_form() {
    // 200 x 100 image into 64 x 64: scale 0.32, 64 x 32 inside, 16 rows of pad on top.
    let img = image::RgbImage::from_pixel(200, 100, image::Rgb([255, 0, 0]));
    let p = preprocess::Preprocess {
        width: 64,
        height: 64,
        resize: preprocess::Resize::Letterbox,
        channels: preprocess::ChannelOrder::Bgr,
        scale: 1.0 / 255.0,
        mean: [0.0; 3],
        std: [1.0; 3],
        pad_value: 114.0,
    };
    let mut out = Vec::new();
    let tf = preprocess::preprocess(&img, &p, &mut out);
    assert_eq!(out.len(), 3 * 64 * 64);
    assert_eq!((tf.pad_x, tf.pad_y), (0.0, 16.0));
    assert!((tf.scale_x - 0.32).abs() < 1e-6 && (tf.scale_y - 0.32).abs() < 1e-6);
    let at = |c: usize, y: usize, x: usize| out[c * 64 * 64 + y * 64 + x];
    // BGR: red is the last plane; padding is 114/255 everywhere.
    assert_eq!(at(2, 30, 10), 1.0);
    assert_eq!(at(0, 30, 10), 0.0);
    assert!((at(1, 5, 5) - 114.0 / 255.0).abs() < 1e-6);
    assert!((at(2, 60, 5) - 114.0 / 255.0).abs() < 1e-6);
    let b = tf.to_image([0.0, 16.0, 64.0, 48.0]);
    for (v, e) in b.iter().zip([0.0, 0.0, 200.0, 100.0]) {
        assert!((v - e).abs() < 1e-3, "{b:?}");
    }
}

#[test]
fn detector_nms_is_class_aware() {
    let d = |c, s, x: f32| Detection {
        class_id: c,
        score: s,
        bbox: [x, 0.0, x + 10.0, 10.0],
    };
    // IoU of boxes shifted by 1 of 10: 90 / 110.
    assert!((nms::iou(&d(0, 1.0, 0.0).bbox, &d(0, 1.0, 1.0).bbox) - 90.0 / 110.0).abs() < 1e-6);
    let kept = nms::nms_class_aware(
        vec![
            d(0, 0.5, 1.0),
            d(0, 0.9, 0.0),
            d(1, 0.8, 0.0),
            d(0, 0.7, 50.0),
        ],
        0.45,
        100,
    );
    let got: Vec<(usize, f32)> = kept.iter().map(|k| (k.class_id, k.score)).collect();
    assert_eq!(got, vec![(0, 0.9), (1, 0.8), (0, 0.7)]);
}

#[test]
fn detector_map_matches_pycocotools_on_the_fixture() {
    let dir = root().join("tests/ref/map_fixture");
    let ds = dataset::load(&dir, &[]).unwrap();
    assert_eq!(ds.labels, dataset::LabelFormat::Coco);
    let refs: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("pycocotools_ref.json")).unwrap())
            .unwrap();
    let raw: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("dets.json")).unwrap()).unwrap();
    // Images are sorted by id 1..=12 in the loader.
    let mut dets = vec![Vec::new(); ds.samples.len()];
    for r in raw.as_array().unwrap() {
        let b: Vec<f32> = r["bbox"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap() as f32)
            .collect();
        dets[r["image_id"].as_u64().unwrap() as usize - 1].push(Detection {
            class_id: r["category_id"].as_u64().unwrap() as usize,
            score: r["score"].as_f64().unwrap() as f32,
            bbox: [b[0], b[1], b[0] + b[2], b[1] + b[3]],
        });
    }
    let gts: Vec<_> = ds.samples.iter().map(|s| s.boxes.clone()).collect();
    let m = map::evaluate(&gts, &dets);
    assert_eq!(
        m.ground_truth as u64,
        refs["ground_truth"].as_u64().unwrap()
    );
    assert_eq!(m.classes, 3);
    let (r50, r) = (
        refs["map50"].as_f64().unwrap(),
        refs["map50_95"].as_f64().unwrap(),
    );
    assert!(
        (m.map50 - r50).abs() < 1e-6,
        "mAP@0.5 {} vs pycocotools {r50}",
        m.map50
    );
    assert!(
        (m.map50_95 - r).abs() < 1e-6,
        "mAP@0.5:0.95 {} vs pycocotools {r}",
        m.map50_95
    );
}

#[test]
fn detector_map_is_one_for_perfect_detections_and_zero_for_none() {
    let g = map::GtBox {
        class_id: 2,
        bbox: [10.0, 10.0, 50.0, 60.0],
    };
    let perfect = Detection {
        class_id: 2,
        score: 0.9,
        bbox: g.bbox,
    };
    let m = map::evaluate(&[vec![g.clone()]], &[vec![perfect]]);
    // pycocotools' precision is tp / (tp + fp + eps): 1 - 2.2e-16 here.
    assert!(
        (m.map50 - 1.0).abs() < 1e-12 && (m.map50_95 - 1.0).abs() < 1e-12,
        "{m:?}"
    );
    let m = map::evaluate(&[vec![g]], &[vec![]]);
    assert_eq!((m.map50, m.map50_95), (0.0, 0.0));
}

fn assert_exit2_one_line(args: &[&str], needle: &str) {
    let o = aerograsp(args);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{args:?}: {e}");
    assert!(e.contains(needle), "{args:?}: {e}");
    assert!(!e.contains("panicked"), "{e}");
}

#[test]
fn detector_cli_bad_inputs_exit_2_with_one_line() {
    let img = model("fastestdet_test_3.jpg");
    let img = img.to_str().unwrap();
    for backend in ["tract", "ort"] {
        if backend == "ort" && std::env::var_os("ORT_DYLIB_PATH").is_none() {
            continue;
        }
        let not_onnx = bad("not_onnx.onnx");
        assert_exit2_one_line(
            &[
                "detect",
                "--backend",
                backend,
                "--model",
                not_onnx.to_str().unwrap(),
                img,
            ],
            "not_onnx.onnx",
        );
        let unknown = bad("unknown_layout.onnx");
        assert_exit2_one_line(
            &[
                "detect",
                "--backend",
                backend,
                "--model",
                unknown.to_str().unwrap(),
                img,
            ],
            "unknown output layout",
        );
    }
    let fd = model("FastestDet.onnx");
    let bad_img = bad("bad_image.jpg");
    assert_exit2_one_line(
        &[
            "detect",
            "--backend",
            "tract",
            "--model",
            fd.to_str().unwrap(),
            bad_img.to_str().unwrap(),
        ],
        "bad_image.jpg",
    );
    // A missing ONNX Runtime library, by flag.
    assert_exit2_one_line(
        &[
            "detect",
            "--backend",
            "ort",
            "--ort-lib",
            "/nonexistent/libonnxruntime.so",
            "--model",
            fd.to_str().unwrap(),
            img,
        ],
        "/nonexistent/libonnxruntime.so",
    );
    // tract on CUDA is refused cleanly.
    assert_exit2_one_line(
        &[
            "detect",
            "--backend",
            "tract",
            "--device",
            "cuda",
            "--model",
            fd.to_str().unwrap(),
            img,
        ],
        "CPU only",
    );
}

#[test]
fn detector_cli_missing_ort_library_without_env_exits_2() {
    let fd = model("FastestDet.onnx");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_aerograsp"))
        .args([
            "detect",
            "--backend",
            "ort",
            "--model",
            fd.to_str().unwrap(),
        ])
        .arg(model("fastestdet_test_3.jpg"))
        .env_remove("ORT_DYLIB_PATH")
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{e}");
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(e.contains("ORT_DYLIB_PATH"), "{e}");
}

#[test]
fn detector_cli_detect_json_lists_the_people() {
    let j = detect_json(&model("fastestdet_test_3.jpg"));
    assert_eq!(j["backend"], "tract");
    assert_eq!(j["layout"], "fastest_det");
    assert_eq!(
        (j["width"].as_u64(), j["height"].as_u64()),
        (Some(500), Some(335))
    );
    let d = j["detections"].as_array().unwrap();
    assert!(!d.is_empty());
    assert!(d.iter().all(|x| x["class"] == "person"));
}

#[test]
fn detector_cli_bench_json_has_every_field_and_scores_a_labelled_image() {
    // One image, labelled in YOLO format with the reference's best box.
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("images")).unwrap();
    std::fs::create_dir_all(dir.path().join("labels")).unwrap();
    std::fs::copy(
        model("fastestdet_test_3.jpg"),
        dir.path().join("images/a.jpg"),
    )
    .unwrap();
    let (x1, y1, x2, y2) = (40.0, 62.0, 177.0, 294.0);
    std::fs::write(
        dir.path().join("labels/a.txt"),
        format!(
            "0 {} {} {} {}\n",
            (x1 + x2) / 2.0 / 500.0,
            (y1 + y2) / 2.0 / 335.0,
            (x2 - x1) / 500.0,
            (y2 - y1) / 335.0
        ),
    )
    .unwrap();
    let fd = model("FastestDet.onnx");
    let o = aerograsp(&[
        "detect-bench",
        "--model",
        fd.to_str().unwrap(),
        "--dataset",
        dir.path().to_str().unwrap(),
        "--backend",
        "tract",
        "--warmup",
        "1",
        "--runs",
        "3",
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    crate::util::assert_json_shape("detect_bench", &j);
    assert_eq!(j["images"], 1);
    assert_eq!(j["labels"], "yolo");
    let r = &j["results"][0];
    assert_eq!(r["backend"], "tract");
    for k in ["pre", "inference", "post", "total"] {
        for s in ["mean", "p50", "p95"] {
            assert!(r["ms"][k][s].as_f64().unwrap() >= 0.0, "{k} {s}: {r}");
        }
    }
    assert!(r["fps"].as_f64().unwrap() > 0.0);
    assert!(r["load_s"].as_f64().unwrap() > 0.0);
    // The one labelled person is found (IoU with the best box is > 0.5).
    assert_eq!(r["map"]["ground_truth"], 1);
    assert!(
        (r["map"]["map50"].as_f64().unwrap() - 1.0).abs() < 1e-12,
        "{r}"
    );
}

fn identity_tf(n: f32) -> preprocess::Transform {
    preprocess::Transform {
        scale_x: 1.0,
        scale_y: 1.0,
        pad_x: 0.0,
        pad_y: 0.0,
        net_w: n,
        net_h: n,
        image_w: n,
        image_h: n,
    }
}

fn f32t(shape: &[usize], v: Vec<f32>) -> OutTensor {
    OutTensor {
        shape: shape.to_vec(),
        data: TensorData::F32(v),
    }
}

fn decoded(outs: &[OutTensor]) -> (Layout, Vec<Detection>) {
    let sig: Vec<_> = outs.iter().map(OutTensor::signature).collect();
    let layout = Layout::infer(&sig).expect("layout recognised");
    let d = decode::decode(
        &layout,
        outs,
        &identity_tf(100.0),
        0.5,
        std::path::Path::new("m.onnx"),
    )
    .unwrap();
    (layout, d)
}

#[test]
fn detector_decodes_yolov5_rows_in_closed_form() {
    // [1, 8, 7]: 8 rows of cx cy w h obj c0 c1; row 0 is the only one above 0.5.
    let mut v = vec![0.0; 56];
    v[..7].copy_from_slice(&[50.0, 40.0, 20.0, 10.0, 0.9, 0.2, 0.8]);
    v[7..14].copy_from_slice(&[10.0, 10.0, 4.0, 4.0, 0.5, 0.9, 0.1]); // 0.45
    let (l, d) = decoded(&[f32t(&[1, 8, 7], v)]);
    assert_eq!(l, Layout::UltralyticsV5 { nc: 2 });
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].class_id, 1);
    assert!((d[0].score - 0.72).abs() < 1e-6);
    assert_eq!(d[0].bbox, [40.0, 35.0, 60.0, 45.0]);
}

#[test]
fn detector_decodes_ssd_boxes_and_scores_in_closed_form() {
    // boxes [1, 2, 4] normalised x1 y1 x2 y2, scores [1, 2, 3]
    let boxes = f32t(&[1, 2, 4], vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.5, 0.6, 0.6]);
    let scores = f32t(&[1, 2, 3], vec![0.1, 0.7, 0.2, 0.3, 0.3, 0.4]);
    let (l, d) = decoded(&[scores, boxes]);
    assert!(matches!(
        l,
        Layout::Ssd {
            boxes: 1,
            scores: 0,
            ..
        }
    ));
    assert_eq!(d.len(), 1);
    assert_eq!(d[0].class_id, 1);
    for (v, e) in d[0].bbox.iter().zip([10.0, 20.0, 30.0, 40.0]) {
        assert!((v - e).abs() < 1e-4, "{:?}", d[0].bbox);
    }
}

#[test]
fn detector_decodes_torchvision_faster_rcnn_in_closed_form() {
    let boxes = f32t(&[2, 4], vec![1.0, 2.0, 30.0, 40.0, 5.0, 5.0, 9.0, 9.0]);
    let labels = OutTensor {
        shape: vec![2],
        data: TensorData::I64(vec![3, 1]),
    };
    let scores = f32t(&[2], vec![0.95, 0.4]);
    let (l, d) = decoded(&[boxes, labels, scores]);
    assert_eq!(
        l,
        Layout::FasterRcnn {
            boxes: 0,
            labels: 1,
            scores: 2
        }
    );
    assert_eq!(d.len(), 1);
    // torchvision label 3 (0 is background) -> class id 2
    assert_eq!(
        (d[0].class_id, d[0].score, d[0].bbox),
        (2, 0.95, [1.0, 2.0, 30.0, 40.0])
    );
}

#[test]
fn detector_rejects_shapes_of_no_known_layout() {
    for sig in [
        vec![(vec![1, 3, 32, 32], true)],
        vec![(vec![1, 1000], true)],
        vec![
            (vec![1, 4], true),
            (vec![1, 4], true),
            (vec![1, 4], true),
            (vec![1, 4], true),
        ],
    ] {
        assert_eq!(Layout::infer(&sig), None, "{sig:?}");
    }
}

#[test]
fn detector_sidecar_overrides_the_inferred_spec() {
    let dir = tempfile::tempdir().unwrap();
    let side = dir.path().join("m.detector.json");
    std::fs::write(
        &side,
        r#"{"layout": {"kind": "ultralytics_v8", "nc": 1}, "resize": "stretch", "channels": "bgr",
            "classes": ["ball"], "score_threshold": 0.5}"#,
    )
    .unwrap();
    let s = spec::Sidecar::read(&side).unwrap();
    let m = spec::ModelSpec::resolve(
        &dir.path().join("m.onnx"),
        Some(&s),
        Some(&side),
        &[(vec![1, 5, 8400], true)],
        (640, 640),
    )
    .unwrap();
    assert_eq!(m.pre.resize, preprocess::Resize::Stretch);
    assert_eq!(m.pre.channels, preprocess::ChannelOrder::Bgr);
    assert_eq!(m.classes, vec!["ball".to_string()]);
    assert_eq!(m.score_threshold, 0.5);
    // A layout that does not fit the outputs names the sidecar.
    let e = spec::ModelSpec::resolve(
        &dir.path().join("m.onnx"),
        Some(&s),
        Some(&side),
        &[(vec![1, 6, 8400], true)],
        (640, 640),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("m.detector.json") && e.contains("ultralytics_v8"),
        "{e}"
    );
    // Unknown fields are refused.
    std::fs::write(&side, r#"{"chanels": "bgr"}"#).unwrap();
    let e = spec::Sidecar::read(&side).unwrap_err().to_string();
    assert!(
        e.contains("m.detector.json") && e.contains("chanels"),
        "{e}"
    );
}

/// `detect --backend tract --json IMAGE` with FastestDet.
fn detect_json(image: &std::path::Path) -> serde_json::Value {
    let fd = model("FastestDet.onnx");
    let o = aerograsp(&[
        "detect",
        "--backend",
        "tract",
        "--model",
        fd.to_str().unwrap(),
        image.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    json(&o)
}

/// `detect --json IMAGE` as `(class, score, [x1, y1, x2, y2])` rows.
fn detect_json_rows(image: &std::path::Path) -> Vec<(String, f64, [f64; 4])> {
    detect_json(image)["detections"]
        .as_array()
        .unwrap()
        .iter()
        .map(|d| {
            let b: Vec<f64> = d["bbox"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
                .collect();
            (
                d["class"].as_str().unwrap().to_string(),
                d["score"].as_f64().unwrap(),
                [b[0], b[1], b[2], b[3]],
            )
        })
        .collect()
}

/// One Detection2DArray against the rows `detect` printed for the same
/// image: same count and order, class name, score, corners (from centre and
/// size) within float rounding.
fn assert_array_matches(
    what: &str,
    d: &aerograsp::recording::msgs::Detection2DArray,
    rows: &[(String, f64, [f64; 4])],
) {
    assert_eq!(d.detections.len(), rows.len(), "{what}");
    for (m, (class, score, b)) in d.detections.iter().zip(rows) {
        assert_eq!(m.header, d.header, "{what}");
        assert_eq!(m.results.len(), 1, "{what}");
        assert_eq!(&m.results[0].hypothesis.class_id, class, "{what}");
        assert!(
            (m.results[0].hypothesis.score - score).abs() < 1e-6,
            "{what}"
        );
        let c = &m.bbox.center;
        assert_eq!(c.theta, 0.0);
        let ours = [
            c.position.x - m.bbox.size_x / 2.0,
            c.position.y - m.bbox.size_y / 2.0,
            c.position.x + m.bbox.size_x / 2.0,
            c.position.y + m.bbox.size_y / 2.0,
        ];
        for k in 0..4 {
            assert!((ours[k] - b[k]).abs() < 1e-3, "{what}: {ours:?} vs {b:?}");
        }
    }
}

#[test]
fn detector_cli_bag_writes_detection2d_arrays_equal_to_detect_on_each_image() {
    use aerograsp::recording::msgs::{CompressedImage, Detection2DArray, Header, Image};
    use aerograsp::recording::{Bag, BagWriter, WriteOptions};
    use std::collections::BTreeMap;

    let dir = tempfile::tempdir().unwrap();
    let jpg = model("fastestdet_test_3.jpg");
    let img = detector::load_image(&jpg).unwrap();
    // Two different frames: the image and its mirror (other boxes).
    let frames = [img.clone(), image::imageops::flip_horizontal(&img)];
    let pngs: Vec<PathBuf> = (0..2)
        .map(|i| {
            let p = dir.path().join(format!("f{i}.png"));
            frames[i].save(&p).unwrap();
            p
        })
        .collect();
    let input = dir.path().join("in.mcap");
    let stamps = [1_700_000_000_100_000_000u64, 1_700_000_000_133_333_333];
    let frame_id = "camera_color_optical_frame";
    let mut w = BagWriter::create(&input, WriteOptions::default()).unwrap();
    let ti = w
        .add_topic::<Image>("/camera/color/image_raw", &BTreeMap::new())
        .unwrap();
    let tc = w
        .add_topic::<CompressedImage>("/cam/compressed", &BTreeMap::new())
        .unwrap();
    for (f, &ns) in frames.iter().zip(&stamps) {
        let m = Image::from_rgb8(Header::new(ns, frame_id), f.width(), f.height(), f.to_vec());
        w.write(ti, ns, &m).unwrap();
    }
    let c = CompressedImage {
        header: Header::new(stamps[0], frame_id),
        format: "jpeg".into(),
        data: std::fs::read(&jpg).unwrap(),
    };
    w.write(tc, stamps[0], &c).unwrap();
    w.finish().unwrap();

    let fd = model("FastestDet.onnx");
    let out = dir.path().join("out.mcap");
    let o = aerograsp(&[
        "detect",
        "--backend",
        "tract",
        "--model",
        fd.to_str().unwrap(),
        "--bag",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--json",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let j = json(&o);
    assert_eq!(j["images"], 2);

    let expected: Vec<_> = pngs.iter().map(|p| detect_json_rows(p)).collect();
    assert!(!expected[0].is_empty() && !expected[1].is_empty());
    assert_ne!(expected[0], expected[1]);
    assert_eq!(
        j["detections"].as_u64().unwrap() as usize,
        expected[0].len() + expected[1].len()
    );
    let bag = Bag::open(&out).unwrap();
    assert_eq!(
        bag.ros2_type("/detections").unwrap(),
        "vision_msgs/msg/Detection2DArray"
    );
    let msgs: Vec<_> = bag
        .read::<Detection2DArray>("/detections")
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(msgs.len(), 2);
    for (i, m) in msgs.iter().enumerate() {
        assert_eq!(m.log_time, stamps[i]);
        assert_eq!(m.msg.header, Header::new(stamps[i], frame_id));
        assert_array_matches(&format!("frame {i}"), &m.msg, &expected[i]);
    }
    // The schema is the vision_msgs 4.x text with its dependencies.
    let schema = bag.schema_text("/detections").unwrap();
    for line in [
        "MSG: vision_msgs/BoundingBox2D",
        "vision_msgs/Point2D position",
        "ObjectHypothesis hypothesis",
        "string class_id",
        "string id",
    ] {
        assert!(schema.lines().any(|l| l == line), "{line}: {schema}");
    }

    // A CompressedImage topic: the JPEG bytes decode to the file's pixels.
    let out2 = dir.path().join("out2.mcap");
    let o = aerograsp(&[
        "detect",
        "--backend",
        "tract",
        "--model",
        fd.to_str().unwrap(),
        "--bag",
        input.to_str().unwrap(),
        "--topic",
        "/cam/compressed",
        "--out",
        out2.to_str().unwrap(),
        "--out-topic",
        "/det",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let m = Bag::open(&out2)
        .unwrap()
        .read::<Detection2DArray>("/det")
        .unwrap()
        .next()
        .unwrap()
        .unwrap();
    assert_array_matches("compressed", &m.msg, &detect_json_rows(&jpg));

    // The Python readers decode the same file.
    let Some(py) = std::env::var_os("AEROGRASP_PY") else {
        crate::util::skip("note: AEROGRASP_PY not set; skipping the Python reader check");
        return;
    };
    let o = std::process::Command::new(py)
        .arg(root().join("tests/ref/read_with_python.py"))
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let p: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let t = &p["topics"]["/detections"];
    assert_eq!(t["type"], "vision_msgs/msg/Detection2DArray");
    assert_eq!(t["count"], 2);
    assert_eq!(t["log_times"][1], stamps[1]);
    let first = &t["first"];
    assert_eq!(first["header"]["frame_id"], frame_id);
    assert_eq!(first["header"]["stamp"]["nanosec"], 100_000_000);
    let dets = first["detections"].as_array().unwrap();
    assert_eq!(dets.len(), expected[0].len());
    for (d, (class, score, b)) in dets.iter().zip(&expected[0]) {
        let h = &d["results"][0]["hypothesis"];
        assert_eq!(h["class_id"], class.as_str());
        assert!((h["score"].as_f64().unwrap() - score).abs() < 1e-6);
        let bb = &d["bbox"];
        let cx = bb["center"]["position"]["x"].as_f64().unwrap();
        let sx = bb["size_x"].as_f64().unwrap();
        let cy = bb["center"]["position"]["y"].as_f64().unwrap();
        let sy = bb["size_y"].as_f64().unwrap();
        assert!((cx - sx / 2.0 - b[0]).abs() < 1e-3 && (cx + sx / 2.0 - b[2]).abs() < 1e-3);
        assert!((cy - sy / 2.0 - b[1]).abs() < 1e-3 && (cy + sy / 2.0 - b[3]).abs() < 1e-3);
        assert_eq!(d["id"], "");
    }
}

#[test]
fn detector_cli_bag_runs_on_a_sim_record_bag_and_refuses_bad_inputs() {
    use aerograsp::recording::msgs::{Detection2DArray, Image};
    use aerograsp::recording::{topics, Bag};
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("rec.mcap");
    let mesh = crate::util::ycb_mesh("ycb_019_pitcher_base.stl");
    let o = aerograsp(&[
        "sim-record",
        "--mesh",
        mesh.to_str().unwrap(),
        "--duration",
        "0.1",
        "--fps",
        "20",
        "--out",
        rec.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let fd = model("FastestDet.onnx");
    let out = dir.path().join("det.mcap");
    let o = aerograsp(&[
        "detect",
        "--model",
        fd.to_str().unwrap(),
        "--backend",
        "tract",
        "--bag",
        rec.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let input = Bag::open(&rec).unwrap();
    let images: Vec<_> = input
        .read::<Image>(topics::COLOR)
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(images.len(), 2);
    let dets: Vec<_> = Bag::open(&out)
        .unwrap()
        .read::<Detection2DArray>("/detections")
        .unwrap()
        .map(|m| m.unwrap())
        .collect();
    assert_eq!(dets.len(), images.len());
    for (d, i) in dets.iter().zip(&images) {
        assert_eq!(d.log_time, i.log_time);
        assert_eq!(d.msg.header, i.msg.header);
    }

    // Bad inputs: exit 2, one line naming the file; nothing written.
    let fd = fd.to_str().unwrap();
    let rec = rec.to_str().unwrap();
    let bad_out = dir.path().join("never.mcap");
    let bo = bad_out.to_str().unwrap();
    let base = ["detect", "--backend", "tract", "--model", fd];
    fn with<'a>(base: &[&'a str], extra: &[&'a str]) -> Vec<&'a str> {
        [base, extra].concat()
    }
    assert_exit2_one_line(
        &with(&base, &["--bag", "/nonexistent/in.mcap", "--out", bo]),
        "/nonexistent/in.mcap",
    );
    assert_exit2_one_line(
        &with(
            &base,
            &["--bag", rec, "--topic", "/no/such/image", "--out", bo],
        ),
        "no topic /no/such/image",
    );
    assert_exit2_one_line(
        &with(
            &base,
            &["--bag", rec, "--topic", topics::MOCAP_OBJECT, "--out", bo],
        ),
        "geometry_msgs/msg/PoseStamped",
    );
    assert_exit2_one_line(&with(&base, &["--bag", rec]), "needs --out");
    assert_exit2_one_line(&with(&base, &[]), "give an IMAGE or --bag");
    assert!(!bad_out.exists());
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.ends_with(".tmp"))
        .collect();
    assert!(names.is_empty(), "{names:?}");
}

/// A sidecar whose class list disagrees with the model's output (the
/// committed one-class clamp detector given three names): exit 2, one line
/// naming the sidecar.
#[test]
fn a_sidecar_with_the_wrong_number_of_classes_is_refused() {
    use crate::util::{aerograsp, root, stderr};
    let tmp = tempfile::tempdir().unwrap();
    let model = tmp.path().join("m.onnx");
    std::fs::copy(root().join("models/ycb_051_large_clamp.onnx"), &model).unwrap();
    let side: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("models/ycb_051_large_clamp.detector.json")).unwrap(),
    )
    .unwrap();
    let mut side = side.as_object().unwrap().clone();
    side.insert("classes".into(), serde_json::json!(["a", "b", "c"]));
    std::fs::write(
        tmp.path().join("m.detector.json"),
        serde_json::to_string(&side).unwrap(),
    )
    .unwrap();
    let img = root().join("datasets/models/fastestdet_test_3.jpg");
    let o = aerograsp(&[
        "detect",
        "--backend",
        "tract",
        "--model",
        model.to_str().unwrap(),
        img.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert_eq!(e.trim_end().lines().count(), 1, "{e}");
    assert!(
        e.contains("m.detector.json") && e.contains("3 names") && e.contains("1 classes"),
        "{e}"
    );
}

/// The class lookup `fly` and `pose-replay` share: by the mesh's name
/// (its stem, or the folder of a `textured.obj`), by `--class` name or
/// index, and each refusal naming the model and what it has.
#[test]
fn the_class_of_a_mesh_is_found_by_its_name_or_given_by_name_or_index() {
    use aerograsp::perception::detector::classes::{class_index, class_of_mesh, ClassError};
    use std::path::Path;
    let names: Vec<String> = ["clamp", "MUG", "power_drill"].map(String::from).to_vec();
    let model = Path::new("m.onnx");
    assert_eq!(class_of_mesh(&names, model, Path::new("/d/mug.stl")), Ok(1));
    assert_eq!(
        class_of_mesh(&names, model, Path::new("/d/power_drill/textured.obj")),
        Ok(2)
    );
    let e = class_of_mesh(&names, model, Path::new("/d/hammer.ply")).unwrap_err();
    assert!(matches!(&e, ClassError::NoClassForMesh { name, .. } if name == "hammer"));
    assert!(e.to_string().contains("clamp, MUG, power_drill"), "{e}");
    assert_eq!(class_index(&names, model, None), Ok(None));
    assert_eq!(class_index(&names, model, Some(" mug ")), Ok(Some(1)));
    assert_eq!(class_index(&names, model, Some("2")), Ok(Some(2)));
    assert_eq!(
        class_index(&names, model, Some("3")),
        Err(ClassError::IndexOutOfRange {
            model: model.into(),
            index: 3,
            count: 3
        })
    );
    assert!(matches!(
        class_index(&names, model, Some("fork")),
        Err(ClassError::UnknownName { .. })
    ));
    // A detector with no class names takes any index.
    assert_eq!(class_index(&[], model, Some("7")), Ok(Some(7)));
}
