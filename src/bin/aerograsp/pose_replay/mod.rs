//! `aerograsp pose-replay`: the paper's perception pipeline on a recording,
//! scored against the bag's motion capture.
//!
//! Per camera frame the bag's depth and colour images go through
//! `perception::tracker::Tracker::step` (the pipeline lives in the
//! library): region = the detector's best box with `--model`, else the
//! projection of the model's bounding box at the filter's predicted
//! `camera_from_object` (first frame, and after Lost: a cold start from
//! the detector's box by default; seeded from the motion-capture truth only
//! with `--init-from-mocap true`, to score the tracker alone). The inputs,
//! the counts and the scores are the library's (`aerograsp::replay`); this
//! module decodes the frames, runs the detector and the tracker, and
//! prints and writes (`args`: the command line, `out`: `--out`, `plot`:
//! `--plot`). Ground truth: `camera_from_object =
//! (world_from_body * body_from_camera)^-1 * world_from_object`, with both
//! mocap streams interpolated to the camera stamp (linear + SLERP,
//! `report::interpolate`); a frame whose neighbouring mocap samples are
//! more than `--max-gap` apart (or outside the mocap span) has no truth and
//! is not scored.

use std::time::Instant;

use aerograsp::mesh::{self, Units};
use aerograsp::perception::detector::{Detector, LoadOptions, OnnxDetector};
use aerograsp::perception::icp::OBSERVABILITY_RATIO;
use aerograsp::perception::tracker::{StageTimes, Tracker, TrackerParams};
use aerograsp::recording::tum::{self, TumPose};
use aerograsp::recording::Bag;
use aerograsp::replay::frames::RecordedFrames;
use aerograsp::replay::inputs::{InputOptions, Inputs};
use aerograsp::replay::tally::Tally;
use aerograsp::replay::{self, FrameRec};
use aerograsp::report::{self, Stats};
use anyhow::{bail, Context};
use nalgebra::{Isometry3, Point3};
use serde_json::json;

use crate::output::{print_json, progress_bar, warn};
use crate::Outcome;

pub(crate) mod args;
mod out;
mod plot;

use aerograsp::perception::detector::backend::auto as auto_backend;
use aerograsp::perception::detector::classes;
pub use args::Args;
use args::{parse_axis, parse_pose, parse_topics};
use out::EstimateWriter;
use plot::plot;

/// Per-frame seconds outside the tracker.
#[derive(Default)]
struct Times {
    decode: f64,
    detect: f64,
    stages: StageTimes,
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    if let Some(g) = a.max_gap {
        if !(g.is_finite() && g > 0.0) {
            bail!("--max-gap {g}: must be a positive number of seconds");
        }
    }
    if !a.init_from_mocap && a.model.is_none() {
        bail!(
            "no detector: give --model (a detector of the object, e.g. models/ycb_tools.onnx) or --init-from-mocap true (seed from the truth, to score the tracker alone)"
        );
    }
    if !(0.0..1.0).contains(&a.hold_degenerate) {
        bail!(
            "--hold-degenerate {}: must be a ratio in [0, 1) (0: off)",
            a.hold_degenerate
        );
    }
    if !(a.ray_scale > 0.0 && a.ray_scale <= 1.0) {
        bail!(
            "--ray-scale {}: must be in (0, 1] (1: Euclidean)",
            a.ray_scale
        );
    }
    if a.class.is_some() && a.model.is_none() {
        bail!("--class: needs --model (the detector whose class it names)");
    }
    let (tp, given) = parse_topics("--topics", a.topics.as_deref())?;
    let mut detector = match &a.model {
        Some(p) => {
            let opts = LoadOptions {
                backend: auto_backend(None),
                ..LoadOptions::default()
            };
            Some(OnnxDetector::load(p, &opts)?)
        }
        None => None,
    };
    let class = match &detector {
        Some(d) => match a.class.as_deref() {
            Some(c) => classes::class_index(d.class_names(), d.path(), Some(c))?,
            None => Some(classes::class_of_mesh(d.class_names(), d.path(), &a.mesh)?),
        },
        None => None,
    };
    let bag = Bag::open(&a.bag)?;
    let fixed_mount = a
        .body_from_camera
        .as_deref()
        .map(parse_pose)
        .transpose()
        .context("--body-from-camera")?;
    let inputs = Inputs::open(
        &bag,
        &aerograsp::mesh::object_name(&a.mesh),
        &InputOptions {
            topics: tp,
            given,
            body_frame: a.body_frame.clone(),
            camera_frame: a.camera_frame.clone(),
            world_frame: a.world_frame.clone(),
            body_from_camera: fixed_mount,
            max_gap: a.max_gap,
        },
    )?;
    for w in &inputs.warnings {
        warn(w);
    }
    let tp = &inputs.topics;
    let cam = inputs.camera;
    let max_gap = inputs.max_gap;
    let uav_mocap = &inputs.uav_mocap;
    let (m, rep) = mesh::load(&a.mesh, Units::from(a.units))?;
    for w in &rep.warnings {
        warn(&format!("{}: {w}", a.mesh.display()));
    }
    let mut params = TrackerParams::default();
    params.icp.degenerate_ratio = a.hold_degenerate;
    params.icp.ray_scale = a.ray_scale;
    if !a.refine {
        params.refine = None;
    }
    // A distorted camera's images are remapped onto its pinhole twin before
    // anything looks at them (replay::frames).
    let mut decoded = RecordedFrames::open(&bag, &tp.depth, &tp.color, cam)?;
    let cam = decoded.camera();
    let mut tracker =
        Tracker::from_mesh(&m, cam, params).with_context(|| format!("{}", a.mesh.display()))?;
    let add_model: Vec<Point3<f64>> = tracker
        .model()
        .cloud
        .points
        .iter()
        .step_by(8) // 500 points: ADD-S and the --out cloud
        .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let given_clock = match a.time_offset.as_deref() {
        None | Some("auto") => 0.0,
        Some(v) => v
            .parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| anyhow::anyhow!("--time-offset {v:?}: seconds, or auto"))?,
    };
    let depth_n = bag
        .topics()
        .iter()
        .find(|t| t.topic == tp.depth)
        .map_or(0, |t| t.count);
    let mut writer = a.out.as_deref().map(EstimateWriter::create).transpose()?;
    let pb = progress_bar(depth_n as u64, "replaying");
    let mut times = Times::default();
    let mut tally = Tally::default();
    let symmetry_axis = a.symmetry_axis.as_deref().map(parse_axis).transpose()?;
    let mut est_tum = vec![];
    let mut recs: Vec<FrameRec> = Vec::new();
    loop {
        let t0 = Instant::now();
        let next = decoded.next();
        for w in decoded.take_warnings() {
            warn(&w);
        }
        let Some(f) = next else { break };
        let f = f?;
        let (t, stamp_ns) = (f.t, f.stamp_ns);
        times.decode += t0.elapsed().as_secs_f64();
        let truth = inputs.truth_shifted(t, given_clock);
        if a.init_from_mocap && tracker.needs_init() {
            if let Some(g) = truth {
                tracker.init(g);
            }
        }
        // The detector's best box of the class, if one is asked for.
        let mut hint = None;
        if let (Some(det), Some(rgb)) = (detector.as_mut(), f.rgb.as_ref()) {
            let t1 = Instant::now();
            let img = image::RgbImage::from_raw(cam.width, cam.height, rgb.clone()).with_context(
                || {
                    format!(
                        "{}: {} at {stamp_ns} ns: image size",
                        a.bag.display(),
                        tp.color
                    )
                },
            )?;
            let (dets, _) = det.detect(&img)?;
            hint = aerograsp::perception::pipeline::best_box(&dets, class);
            times.detect += t1.elapsed().as_secs_f64();
            tally.detector.frames_detector_missed += usize::from(hint.is_none());
        }
        let frame = f.rgbd(
            a.ego_motion
                .then(|| {
                    inputs
                        .body_from_camera_at(t)
                        .map(|bc| held_pose(uav_mocap, t) * bc)
                })
                .flatten(),
        );
        let out = tracker
            .step(&frame, hint)
            .with_context(|| format!("{}: frame at {stamp_ns} ns", a.bag.display()))?;
        times.stages.add(&out.times);
        let in_view = truth.is_some_and(|g| tracker.projected_box(&g).is_some());
        let rec = tally.record(t, &out, in_view, detector.is_some());
        let estimate = out.estimate;
        if let Some(e) = estimate {
            est_tum.push(TumPose { t, pose: e });
            if let Some(w) = writer.as_mut() {
                w.write(stamp_ns, &e, &add_model)?;
            }
        }
        recs.push(rec);
        pb.inc(1);
    }
    pb.finish_and_clear();
    let (frames, tracked) = (tally.frames, tally.frames_tracked);
    let (lost_episodes, reacquired) = (tally.lost_episodes, tally.reacquisitions);
    let d = &tally.detector;
    let (det_box, det_fallback, det_ignored) =
        (d.frames_with_box, d.frames_fallback, d.boxes_ignored);
    if frames == 0 {
        bail!("{}: topic {} has no frames", a.bag.display(), tp.depth);
    }
    if detector.is_some() && det_box == 0 {
        // The object never detected: a failed check, not empty metrics.
        crate::output::check_failed(format!(
            "{}: the detector never found {} in {frames} frames ({})",
            a.bag.display(),
            class
                .and_then(|c| detector
                    .as_ref()
                    .and_then(|d| d.class_names().get(c).cloned()))
                .map_or("the object".to_string(), |n| format!("class {n:?}")),
            a.model
                .as_ref()
                .map_or(String::new(), |p| p.display().to_string())
        ));
        return Ok(Outcome::CheckFailed);
    }
    if let Some(w) = writer {
        w.finish()?;
    }
    // The mocap's clock and rigid-body offsets, from the track's own
    // measurements (unfiltered: no filter lag in them).
    let calibration = if a.time_offset.as_deref() == Some("auto") || a.calibrate_object {
        // Each counts along the motions its geometry fixed only.
        let measured = replay::calibration_samples(&recs);
        let opts = report::calibrate::CalibrateOptions {
            clock_range_s: (a.time_offset.as_deref() == Some("auto"))
                .then_some((-a.max_time_offset, a.max_time_offset)),
            clock_s: given_clock,
            object: a.calibrate_object,
            ..Default::default()
        };
        match report::calibrate::calibrate(&measured, |t| inputs.truth_shifted(t, 0.0), &opts) {
            Some(c) => Some(c),
            None => {
                crate::output::check_failed(format!(
                    "{}: cannot calibrate: {} measured frames have motion-capture truth over the whole clock range (at least {} needed)",
                    a.bag.display(),
                    measured.len(),
                    report::calibrate::MIN_FRAMES
                ));
                return Ok(Outcome::CheckFailed);
            }
        }
    } else {
        None
    };
    let clock = calibration.as_ref().map_or(given_clock, |c| c.clock_s);
    let marker_from_mesh = calibration
        .as_ref()
        .map_or(Isometry3::identity(), |c| c.marker_from_mesh);
    if let Some(c) = calibration.as_ref().filter(|_| a.calibrate_object) {
        for (kind, dirs) in [
            ("turn about", &c.undetermined_turns),
            ("slide along", &c.undetermined_slides),
        ] {
            for d in dirs {
                warn(&format!(
                    "{}: --calibrate-object: too few frames fix a {kind} the object's ({:.2}, {:.2}, {:.2}): that part of the offset is the plain mean of the track, not determined by it",
                    a.bag.display(),
                    d.x,
                    d.y,
                    d.z
                ));
            }
        }
    }
    let (scores, truth_tum) = replay::score(
        &recs,
        |t| inputs.truth_shifted(t, clock).map(|g| g * marker_from_mesh),
        &add_model,
        symmetry_axis.as_ref(),
    );
    if let Some(dir) = &a.tum {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        if !est_tum.is_empty() {
            tum::write(&dir.join("estimate.tum"), &est_tum)?;
        }
        if !truth_tum.is_empty() {
            tum::write(&dir.join("truth.tum"), &truth_tum)?;
        }
    }
    if let Some(dir) = &a.plot {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        plot(dir, &truth_tum, &est_tum)?;
    }
    let observability = replay::observability(
        &recs,
        if a.hold_degenerate > 0.0 {
            a.hold_degenerate
        } else {
            OBSERVABILITY_RATIO
        },
    );
    for m in observability
        .unfixed_motions
        .iter()
        .filter(|m| m.share >= 0.2)
    {
        let turn = m.kind == replay::MotionKind::Turn;
        warn(&format!(
            "{}: the geometry does not fix a {} the object's ({:.2}, {:.2}, {:.2}) in {:.0} % of the registered frames: the estimate can drift {} it (see \"observability\" in --json)",
            a.bag.display(),
            if turn { "turn about" } else { "slide along" },
            m.axis_object[0],
            m.axis_object[1],
            m.axis_object[2],
            100.0 * m.share,
            if turn { "about" } else { "along" },
        ));
    }
    let per = |x: f64| x * 1e3 / frames as f64;
    let st = &times.stages;
    let ms_total = per(times.decode + st.total());
    let scored = scores.frames_scored;
    let no_truth = scores.frames_without_truth;
    let rp = scores.rmse_position;
    if a.json {
        let mut out = json!({
            "bag": a.bag.display().to_string(),
            "mesh": a.mesh.display().to_string(),
            "frames_undecoded_depth": decoded.undecoded_depth,
            "frames_undecoded_color": decoded.undecoded_color,
            "init_from_mocap": a.init_from_mocap,
            "seed": if a.init_from_mocap { "mocap" } else { "detector_cold_start" },
            "cold_starts": tally.cold_start_s.len(),
            "cold_start_ms": Stats::of(&tally.cold_start_s).map(|s| json!({"mean": s.mean * 1e3, "max": s.max * 1e3})),
            "lock_delay_s": tally.lock_delay_s(),
            "max_gap_s": max_gap,
            "time_offset_s": clock,
            "calibration": calibration.as_ref().map(|c| {
                let mfm = c.marker_from_mesh.inverse();
                let q = mfm.rotation.quaternion();
                json!({
                    "time_offset_estimated": a.time_offset.as_deref() == Some("auto"),
                    "object_estimated": a.calibrate_object,
                    "mesh_from_marker": {
                        "t": [mfm.translation.x, mfm.translation.y, mfm.translation.z],
                        "q_xyzw": [q.i, q.j, q.k, q.w],
                        "translation_mm": mfm.translation.vector.norm() * 1e3,
                        "rotation_deg": mfm.rotation.angle().to_degrees(),
                    },
                    "residual_mm": c.residual_m * 1e3,
                    "frames": c.frames,
                    "undetermined_turns_object": c.undetermined_turns.iter().map(|v| [v.x, v.y, v.z]).collect::<Vec<_>>(),
                    "undetermined_slides_object": c.undetermined_slides.iter().map(|v| [v.x, v.y, v.z]).collect::<Vec<_>>(),
                })
            }),
            "topics": {
                "color": tp.color, "depth": tp.depth, "camera_info": tp.camera_info,
                "mocap_object": tp.mocap_object, "mocap_uav": tp.mocap_uav,
            },
            "frames_tf": {
                "body": inputs.body_frame, "camera": inputs.camera_frame, "static": inputs.tf_static_chain,
                "chain": inputs.tf_chain, "from": if inputs.fixed_mount.is_some() { "--body-from-camera" } else { "tf" },
            },
            "ego_motion": a.ego_motion,
            "hold_degenerate": a.hold_degenerate,
            "ray_scale": a.ray_scale,
            "undistorted": decoded.undistorted(),
            "refine": a.refine,
            "observability": serde_json::to_value(&observability)?,
            "detector": match (a.model.as_ref(), serde_json::to_value(&tally.detector)?) {
                (Some(p), serde_json::Value::Object(mut d)) => {
                    d.insert("model".into(), json!(p.display().to_string()));
                    d.insert("class".into(), json!(class));
                    serde_json::Value::Object(d)
                }
                _ => serde_json::Value::Null,
            },
            "ms_per_frame": {
                "decode": per(times.decode),
                "region": per(st.region),
                "cloud": per(st.cloud),
                "model": per(st.model),
                "icp": per(st.icp),
                "refine": per(st.refine),
                "filter": per(st.filter),
                "total": ms_total,
                "detector": per(times.detect),
            },
        });
        for part in [
            serde_json::to_value(&scores)?,
            serde_json::to_value(&tally)?,
        ] {
            if let (Some(o), serde_json::Value::Object(p)) = (out.as_object_mut(), part) {
                o.extend(p);
            }
        }
        print_json(&out)?;
    } else {
        outln!("frames     {frames} ({tracked} tracked, {scored} scored, {lost_episodes} lost episodes, {reacquired} re-acquired)");
        if detector.is_some() {
            outln!("detector   {det_box} frames on its box, {det_fallback} on the projected box ({det_ignored} boxes off the prediction ignored)");
        }
        let mm = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{:.2} mm", x * 1e3));
        outln!(
            "rmse       x {}  y {}  z {}  position {}",
            mm(scores.rmse_x),
            mm(scores.rmse_y),
            mm(scores.rmse_z),
            mm(rp)
        );
        let deg = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.3}"));
        outln!(
            "rotation   {} deg rmse, ADD-S {}",
            deg(scores.rmse_rotation_deg),
            mm(scores.add_s)
        );
        if symmetry_axis.is_some() {
            outln!(
                "symmetric  axis direction {} deg rmse, axis point {} rmse",
                deg(scores.rmse_rotation_symmetric_deg),
                mm(scores.rmse_position_axis_point)
            );
        }
        outln!(
            "ms/frame   decode {:.2} region {:.2} cloud {:.2} model {:.2} icp {:.2} refine {:.2} filter {:.2} total {:.2}",
            per(times.decode),
            per(st.region),
            per(st.cloud),
            per(st.model),
            per(st.icp),
            per(st.refine),
            per(st.filter),
            ms_total
        );
        if detector.is_some() {
            outln!(
                "detector   {:.2} ms/frame (not in the total)",
                per(times.detect)
            );
        }
    }
    if scored == 0 {
        // Never a silent success with empty metrics.
        crate::output::check_failed(format!(
            "{}: no frame could be scored: {frames} frames, {no_truth} without motion-capture truth within --max-gap {max_gap} s, {tracked} tracked",
            a.bag.display()
        ));
        return Ok(Outcome::CheckFailed);
    }
    Ok(Outcome::Success)
}

/// The pose at `t` from sorted samples: interpolated inside their span
/// (across any gap), the first or last one outside it.
fn held_pose(samples: &[TumPose], t: f64) -> Isometry3<f64> {
    tum::interpolate_clamped(samples, t).unwrap_or_else(Isometry3::identity)
}
