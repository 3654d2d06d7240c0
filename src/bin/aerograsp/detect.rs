//! `aerograsp detect`: run one ONNX detector on one image and print the
//! detections (one `score class x1 y1 x2 y2` line each, or JSON); or, with
//! `--bag IN.mcap --out OUT.mcap`, on every image message of a recording,
//! writing vision_msgs/Detection2DArray messages (`detector::ros`).

use std::path::PathBuf;
use std::time::Instant;

use aerograsp::perception::detector::{
    self, ros, BackendKind, Detector, Device, LoadOptions, OnnxDetector,
};
use aerograsp::recording::topics;
use anyhow::Context;
use serde_json::json;

use crate::output::{print_json, progress_bar, warn};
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

#[derive(clap::Args)]
pub struct Args {
    /// The ONNX model.
    #[arg(long)]
    model: PathBuf,
    /// The image (JPEG or PNG); or give --bag.
    image: Option<PathBuf>,
    /// A ROS 2 MCAP recording: detect on every image message of --topic
    /// and write the detections to --out.
    #[arg(long, value_name = "IN.mcap")]
    bag: Option<PathBuf>,
    /// The image topic of --bag (sensor_msgs/Image rgb8/bgr8 or CompressedImage).
    #[arg(long, default_value = topics::COLOR)]
    topic: String,
    /// The recording to write (with --bag): vision_msgs/Detection2DArray on --out-topic.
    #[arg(long, value_name = "OUT.mcap")]
    out: Option<PathBuf>,
    /// The topic of the detections in --out.
    #[arg(long, default_value = ros::DETECTIONS_TOPIC)]
    out_topic: String,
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
    /// Score threshold in [0, 1] (default: the model's).
    #[arg(long, value_parser = crate::output::unit_interval)]
    score: Option<f32>,
    /// NMS IoU threshold in [0, 1] (default 0.45).
    #[arg(long, value_parser = crate::output::unit_interval)]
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
        BackendArg::Auto => detector::backend::auto(a.ort_lib.as_deref()),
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
    let image = match (&a.image, &a.bag) {
        (Some(_), Some(_)) => anyhow::bail!("give an IMAGE or --bag IN.mcap, not both"),
        (None, None) => anyhow::bail!("give an IMAGE or --bag IN.mcap"),
        (None, Some(bag)) => return run_bag(&a, bag, opts, backend),
        (Some(i), None) => i.clone(),
    };
    anyhow::ensure!(a.out.is_none(), "--out goes with --bag, not with an IMAGE");
    let img = detector::load_image(&image)?;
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
            "image": image.display().to_string(),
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
            outln!(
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

/// `--bag IN --out OUT`: every image of the recording, detections written.
fn run_bag(
    a: &Args,
    bag: &std::path::Path,
    opts: LoadOptions,
    backend: BackendKind,
) -> anyhow::Result<Outcome> {
    let Some(out) = &a.out else {
        anyhow::bail!("--bag {} needs --out OUT.mcap", bag.display());
    };
    anyhow::ensure!(!a.raw, "--raw is for one IMAGE, not --bag");
    let t0 = Instant::now();
    let mut det = OnnxDetector::load(&a.model, &opts)?;
    let spec = det.spec.clone();
    let pb = progress_bar(1, "detecting");
    let s = ros::detect_bag(
        &mut det,
        &|c| spec.class_name(c),
        bag,
        &a.topic,
        out,
        &a.out_topic,
        &|done, total| {
            pb.set_length(total as u64);
            pb.set_position(done as u64);
        },
    )
    .with_context(|| format!("detect on {}", bag.display()))?;
    pb.finish_and_clear();
    if let Some(w) = &s.warning {
        warn(w);
    }
    let seconds = t0.elapsed().as_secs_f64();
    let n = s.times.len().max(1) as f64;
    let mean = |f: &dyn Fn(&detector::StepTimes) -> std::time::Duration| {
        s.times.iter().map(|t| f(t).as_secs_f64()).sum::<f64>() / n * 1e3
    };
    let (pre, inf, post) = (mean(&|t| t.pre), mean(&|t| t.inference), mean(&|t| t.post));
    if a.json {
        print_json(&json!({
            "model": a.model.display().to_string(),
            "bag": bag.display().to_string(),
            "topic": a.topic,
            "out": out.display().to_string(),
            "out_topic": a.out_topic,
            "backend": backend.name(),
            "device": Device::from(a.device).name(),
            "layout": det.spec.layout.name(),
            "images": s.images,
            "detections": s.detections,
            "bytes": s.bytes,
            "seconds": seconds,
            "ms_mean": { "pre": pre, "inference": inf, "post": post },
        }))?;
    } else {
        outln!("out        {} ({})", out.display(), a.out_topic);
        outln!("images     {} from {}", s.images, a.topic);
        outln!("detections {}", s.detections);
        outln!(
            "time       {seconds:.2} s (mean ms: pre {pre:.1}, inference {inf:.1}, post {post:.1})"
        );
    }
    Ok(Outcome::Success)
}
