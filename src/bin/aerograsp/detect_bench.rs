//! `aerograsp detect-bench`: every model x backend x device x threads on a
//! dataset folder: load time; mean, p50, p95 latency split into pre-processing,
//! inference and post-processing; FPS; mAP@0.5 and mAP@0.5:0.95 when the
//! dataset has labels. A table like paper Table 2, or one JSON object.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use aerograsp::perception::detector::{
    self, dataset, map, BackendKind, Detection, Detector, Device, LoadOptions, OnnxDetector,
    StepTimes,
};
use anyhow::Context;
use serde_json::{json, Value};

use crate::output::{print_json, progress_bar};
use crate::Outcome;
use aerograsp::perception::detector::backend::auto as auto_backend;

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BackendSel {
    /// ort when an ONNX Runtime library is given, else tract.
    Auto,
    /// ONNX Runtime.
    Ort,
    /// tract.
    Tract,
    /// Both.
    All,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum DeviceSel {
    /// CPU.
    Cpu,
    /// CUDA (ort only).
    Cuda,
    /// Both (combinations that cannot run are reported as skipped).
    All,
}

#[derive(clap::Args)]
pub struct Args {
    /// ONNX models (one or more).
    #[arg(long, num_args = 1.., required = true)]
    model: Vec<PathBuf>,
    /// Dataset folder: images (DIR/images or DIR) with YOLO txt labels or a COCO JSON.
    #[arg(long)]
    dataset: PathBuf,
    /// Backends to run.
    #[arg(long, value_enum, default_value = "auto")]
    backend: BackendSel,
    /// Devices to run on.
    #[arg(long, value_enum, default_value = "cpu")]
    device: DeviceSel,
    /// Thread counts, comma-separated (ort intra-op threads; tract runs on one).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    threads: Vec<usize>,
    /// Untimed runs before timing.
    #[arg(long, default_value_t = 3)]
    warmup: usize,
    /// Timed runs (cycling over the dataset's images); every image is also
    /// scored once for mAP.
    #[arg(long, default_value_t = 20)]
    runs: usize,
    /// ONNX Runtime library (default: $ORT_DYLIB_PATH).
    #[arg(long)]
    ort_lib: Option<PathBuf>,
    /// Score threshold in [0, 1] for mAP and timing (default: the model's).
    #[arg(long, value_parser = crate::output::unit_interval)]
    score: Option<f32>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

struct Stats {
    min: f64,
    mean: f64,
    p50: f64,
    p95: f64,
}

/// Nearest-rank percentiles in milliseconds.
fn stats(v: &[Duration]) -> Stats {
    let mut ms: Vec<f64> = v.iter().map(|d| d.as_secs_f64() * 1e3).collect();
    ms.sort_by(f64::total_cmp);
    if ms.is_empty() {
        return Stats {
            min: f64::NAN,
            mean: f64::NAN,
            p50: f64::NAN,
            p95: f64::NAN,
        };
    }
    let pct = |p: f64| aerograsp::report::nearest_rank(&ms, p);
    Stats {
        min: ms[0],
        mean: ms.iter().sum::<f64>() / ms.len() as f64,
        p50: pct(50.0),
        p95: pct(95.0),
    }
}

fn stats_json(s: &Stats) -> Value {
    json!({ "min": s.min, "mean": s.mean, "p50": s.p50, "p95": s.p95 })
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let backends: Vec<BackendKind> = match a.backend {
        BackendSel::Auto => vec![auto_backend(a.ort_lib.as_deref())],
        BackendSel::Ort => vec![BackendKind::Ort],
        BackendSel::Tract => vec![BackendKind::Tract],
        BackendSel::All => vec![BackendKind::Ort, BackendKind::Tract],
    };
    let devices: Vec<Device> = match a.device {
        DeviceSel::Cpu => vec![Device::Cpu],
        DeviceSel::Cuda => vec![Device::Cuda],
        DeviceSel::All => vec![Device::Cpu, Device::Cuda],
    };
    let explicit = a.backend != BackendSel::All && a.device != DeviceSel::All;
    if a.threads.contains(&0) {
        anyhow::bail!("--threads: thread counts must be at least 1");
    }
    // Combinations, tract once (it runs on one thread).
    let mut combos = Vec::new();
    for m in &a.model {
        for &b in &backends {
            for &d in &devices {
                let mut ts = a.threads.clone();
                if b == BackendKind::Tract {
                    ts = vec![1];
                }
                for t in ts {
                    combos.push((m.clone(), b, d, t));
                }
            }
        }
    }
    let mut rows = Vec::new();
    let mut labels = dataset::LabelFormat::None;
    let mut n_images = 0;
    let pb = progress_bar((combos.len() * (a.warmup + a.runs)) as u64, "detect");
    for (model, b, d, t) in combos {
        let skip = |reason: String| {
            json!({
                "model": model.display().to_string(), "backend": b.name(), "device": d.name(),
                "threads": t, "skipped": reason,
            })
        };
        if b == BackendKind::Tract && d == Device::Cuda && !explicit {
            rows.push(skip("tract runs on the CPU only".into()));
            continue;
        }
        let opts = LoadOptions {
            backend: b,
            device: d,
            threads: t,
            ort_lib: a.ort_lib.clone(),
            sidecar: None,
            score_threshold: a.score,
            nms_iou: None,
        };
        let t0 = Instant::now();
        let mut det = match OnnxDetector::load(&model, &opts) {
            Ok(det) => det,
            Err(e @ detector::DetectorError::Unsupported(_)) if !explicit => {
                rows.push(skip(e.to_string()));
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        let load_s = t0.elapsed().as_secs_f64();
        let ds = dataset::load(&a.dataset, det.class_names())?;
        labels = ds.labels;
        n_images = ds.samples.len();
        rows.push(bench_one(
            &a,
            &mut det,
            &ds,
            (&model, b, d, t),
            load_s,
            &pb,
        )?);
    }
    pb.finish_and_clear();
    if a.json {
        print_json(&json!({
            "dataset": a.dataset.display().to_string(),
            "images": n_images,
            "labels": labels,
            "warmup": a.warmup,
            "runs": a.runs,
            "results": rows,
        }))
        .context("writing JSON")?;
    } else {
        print_table(&rows)?;
    }
    Ok(Outcome::Success)
}

/// `--warmup` then `--runs` detections of one model on one backend,
/// device and thread count (`which`), over the dataset's images in turn;
/// its times per step and, where the dataset has labels, its mAP.
fn bench_one(
    a: &Args,
    det: &mut OnnxDetector,
    ds: &dataset::Dataset,
    which: (&PathBuf, BackendKind, Device, usize),
    load_s: f64,
    pb: &indicatif::ProgressBar,
) -> anyhow::Result<Value> {
    let (model, b, d, t) = which;
    let images: Vec<image::RgbImage> = ds
        .samples
        .iter()
        .map(|s| detector::load_image(&s.image))
        .collect::<Result<_, _>>()?;
    if images.is_empty() {
        anyhow::bail!("{}: the dataset has no images", a.dataset.display());
    }
    let mut dets: Vec<Option<Vec<Detection>>> = vec![None; images.len()];
    for i in 0..a.warmup {
        det.detect(&images[i % images.len()])?;
        pb.inc(1);
    }
    let mut times: Vec<StepTimes> = Vec::with_capacity(a.runs);
    for i in 0..a.runs {
        let k = i % images.len();
        let (d, st) = det.detect(&images[k])?;
        times.push(st);
        dets[k].get_or_insert(d);
        pb.inc(1);
    }
    let mut map_v = Value::Null;
    if ds.labels != dataset::LabelFormat::None {
        let mut all = Vec::with_capacity(images.len());
        for (k, d) in dets.into_iter().enumerate() {
            all.push(match d {
                Some(d) => d,
                None => det.detect(&images[k])?.0,
            });
        }
        let gts: Vec<_> = ds.samples.iter().map(|s| s.boxes.clone()).collect();
        let m = map::evaluate(&gts, &all);
        map_v = json!({
            "map50": m.map50, "map50_95": m.map50_95, "classes": m.classes,
            "ground_truth": m.ground_truth, "detections": m.detections,
        });
    }
    let pick = |f: fn(&StepTimes) -> Duration| times.iter().map(f).collect::<Vec<_>>();
    let pre = stats(&pick(|s| s.pre));
    let inf = stats(&pick(|s| s.inference));
    let post = stats(&pick(|s| s.post));
    let total = stats(&pick(|s| s.pre + s.inference + s.post));
    Ok(json!({
        "model": model.display().to_string(),
        "backend": b.name(),
        "device": d.name(),
        "threads": t,
        "layout": det.spec.layout.name(),
        "input": [det.spec.pre.width, det.spec.pre.height],
        "load_s": load_s,
        "runs": a.runs,
        "ms": {
            "pre": stats_json(&pre), "inference": stats_json(&inf),
            "post": stats_json(&post), "total": stats_json(&total),
        },
        "fps": 1e3 / total.mean,
        "map": map_v,
    }))
}

fn print_table(rows: &[Value]) -> std::io::Result<()> {
    outln!(
        "{:<32} {:<6} {:<5} {:>3} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8} {:>7} {:>6} {:>8}",
        "model",
        "backend",
        "dev",
        "thr",
        "load s",
        "pre ms",
        "inf mean",
        "inf p50",
        "inf p95",
        "post ms",
        "total ms",
        "FPS",
        "mAP50",
        "mAP50:95"
    );
    for r in rows {
        let name = r["model"]
            .as_str()
            .and_then(|s| {
                std::path::Path::new(s)
                    .file_name()
                    .map(|f| f.to_string_lossy().into_owned())
            })
            .unwrap_or_default();
        if let Some(why) = r["skipped"].as_str() {
            outln!(
                "{:<32} {:<6} {:<5} {:>3} skipped: {why}",
                name,
                r["backend"].as_str().unwrap_or(""),
                r["device"].as_str().unwrap_or(""),
                r["threads"]
            );
            continue;
        }
        let f = |v: &Value| v.as_f64().unwrap_or(f64::NAN);
        let m = |k: &str| match r["map"][k].as_f64() {
            Some(v) => format!("{v:.3}"),
            None => "-".into(),
        };
        outln!(
            "{:<32} {:<6} {:<5} {:>3} {:>7.3} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>8.2} {:>7.1} {:>6} {:>8}",
            name,
            r["backend"].as_str().unwrap_or(""),
            r["device"].as_str().unwrap_or(""),
            r["threads"],
            f(&r["load_s"]),
            f(&r["ms"]["pre"]["mean"]),
            f(&r["ms"]["inference"]["mean"]),
            f(&r["ms"]["inference"]["p50"]),
            f(&r["ms"]["inference"]["p95"]),
            f(&r["ms"]["post"]["mean"]),
            f(&r["ms"]["total"]["mean"]),
            f(&r["fps"]),
            m("map50"),
            m("map50_95"),
        );
    }
    Ok(())
}
