//! `aerograsp detect`: run one ONNX detector on one image and print the
//! detections (one `score class x1 y1 x2 y2` line each, or JSON).

use std::path::PathBuf;

use aerograsp::detector::{self, BackendKind, Detector, Device, LoadOptions, OnnxDetector};
use serde_json::json;

use crate::output::print_json;
use crate::Outcome;

/// Backend choice on the command line.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendArg {
    /// ort when an ONNX Runtime library is given, else tract.
    Auto,
    /// ONNX Runtime (needs --ort-lib or ORT_DYLIB_PATH).
    Ort,
    /// tract (pure Rust, CPU).
    Tract,
}

/// Device choice on the command line.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DeviceArg {
    /// CPU.
    Cpu,
    /// CUDA (ort with a GPU build of ONNX Runtime).
    Cuda,
}

impl From<DeviceArg> for Device {
    fn from(d: DeviceArg) -> Self {
        match d {
            DeviceArg::Cpu => Device::Cpu,
            DeviceArg::Cuda => Device::Cuda,
        }
    }
}

/// ort if its library is given (flag or `ORT_DYLIB_PATH`), else tract.
pub fn auto_backend(ort_lib: Option<&std::path::Path>) -> BackendKind {
    if detector::backend::ort_library(ort_lib).is_some() {
        BackendKind::Ort
    } else {
        BackendKind::Tract
    }
}

#[derive(clap::Args)]
pub struct Args {
    /// The ONNX model.
    #[arg(long)]
    model: PathBuf,
    /// The image (JPEG or PNG).
    image: PathBuf,
    /// Inference backend.
    #[arg(long, value_enum, default_value = "auto")]
    backend: BackendArg,
    /// Device.
    #[arg(long, value_enum, default_value = "cpu")]
    device: DeviceArg,
    /// Intra-op threads (ort).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// ONNX Runtime library (default: $ORT_DYLIB_PATH).
    #[arg(long)]
    ort_lib: Option<PathBuf>,
    /// Sidecar file describing the model (default: <model stem>.detector.json beside it).
    #[arg(long)]
    spec: Option<PathBuf>,
    /// Score threshold (default: the model's).
    #[arg(long)]
    score: Option<f32>,
    /// NMS IoU threshold (default 0.45).
    #[arg(long)]
    iou: Option<f32>,
    /// Print every candidate above the threshold, before NMS.
    #[arg(long)]
    raw: bool,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let backend = match a.backend {
        BackendArg::Auto => auto_backend(a.ort_lib.as_deref()),
        BackendArg::Ort => BackendKind::Ort,
        BackendArg::Tract => BackendKind::Tract,
    };
    let opts = LoadOptions {
        backend,
        device: a.device.into(),
        threads: a.threads,
        ort_lib: a.ort_lib.clone(),
        sidecar: a.spec.clone(),
        score_threshold: a.score,
        nms_iou: a.iou,
    };
    let img = detector::load_image(&a.image)?;
    let mut det = OnnxDetector::load(&a.model, &opts)?;
    let (dets, t) = if a.raw {
        det.detect_raw(&img)?
    } else {
        det.detect(&img)?
    };
    let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
    if a.json {
        let list: Vec<_> = dets
            .iter()
            .map(|d| {
                json!({
                    "class_id": d.class_id,
                    "class": det.spec.class_name(d.class_id),
                    "score": d.score,
                    "bbox": d.bbox,
                })
            })
            .collect();
        print_json(&json!({
            "model": a.model.display().to_string(),
            "image": a.image.display().to_string(),
            "width": img.width(),
            "height": img.height(),
            "backend": backend.name(),
            "device": Device::from(a.device).name(),
            "layout": det.spec.layout.name(),
            "nms": !a.raw,
            "ms": { "pre": ms(t.pre), "inference": ms(t.inference), "post": ms(t.post) },
            "detections": list,
        }))?;
    } else {
        for d in &dets {
            println!(
                "{:.2} {} {:.0} {:.0} {:.0} {:.0}",
                d.score,
                det.spec.class_name(d.class_id),
                d.bbox[0],
                d.bbox[1],
                d.bbox[2],
                d.bbox[3]
            );
        }
    }
    Ok(Outcome::Success)
}
