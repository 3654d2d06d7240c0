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
//! the replay itself, its counts and its scores are the library's
//! (`aerograsp::replay::run`); this module turns the flags into
//! `ReplayOptions`, prints the report and writes the files asked for
//! (`args`: the command line, `out`: `--out`, `plot`: `--plot`). Ground truth: `camera_from_object =
//! (world_from_body * body_from_camera)^-1 * world_from_object`, with both
//! mocap streams interpolated to the camera stamp (linear + SLERP,
//! `report::interpolate`); a frame whose neighbouring mocap samples are
//! more than `--max-gap` apart (or outside the mocap span) has no truth and
//! is not scored.

use aerograsp::recording::tum;
use aerograsp::replay::inputs::InputOptions;
use aerograsp::replay::{self, Clock, Replay, ReplayOptions};
use anyhow::Context;

use crate::output::{print_json, progress_bar, warn};
use crate::Outcome;

pub(crate) mod args;
mod out;
mod plot;

use crate::common::parse_topics;
pub use args::Args;
use args::{parse_axis, parse_pose};
use out::EstimateWriter;
use plot::plot;

/// The library's options from the flags.
fn options(a: &Args) -> anyhow::Result<ReplayOptions> {
    let (topics, given) = parse_topics("--topics", a.topics.as_deref())?;
    let body_from_camera = a
        .body_from_camera
        .as_deref()
        .map(parse_pose)
        .transpose()
        .context("--body-from-camera")?;
    let clock = match a.time_offset.as_deref() {
        None => Clock::Given(0.0),
        Some("auto") => Clock::Auto {
            max_s: a.max_time_offset,
        },
        Some(v) => Clock::Given(
            v.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| anyhow::anyhow!("--time-offset {v:?}: seconds, or auto"))?,
        ),
    };
    let o = ReplayOptions {
        units: a.units.into(),
        model: a.model.clone(),
        class: a.class.clone(),
        inputs: InputOptions {
            topics,
            given,
            body_frame: a.body_frame.clone(),
            camera_frame: a.camera_frame.clone(),
            world_frame: a.world_frame.clone(),
            body_from_camera,
            max_gap: a.max_gap,
        },
        init_from_mocap: a.init_from_mocap,
        ego_motion: a.ego_motion,
        hold_degenerate: a.hold_degenerate,
        ray_scale: a.ray_scale,
        refine: a.refine,
        clock,
        calibrate_object: a.calibrate_object,
        symmetry_axis: a.symmetry_axis.as_deref().map(parse_axis).transpose()?,
        ..ReplayOptions::new(&a.bag, &a.mesh)
    };
    o.validate()?;
    Ok(o)
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let o = options(&a)?;
    // Created first, so that a bad --out path fails before the replay.
    let mut writer = a.out.as_deref().map(EstimateWriter::create).transpose()?;
    let pb = progress_bar(0, "replaying");
    let done = replay::run(&o, &mut |done, total| {
        pb.set_length(total.max(done) as u64);
        pb.set_position(done as u64);
    });
    pb.finish_and_clear();
    let r = match done {
        Ok(r) => r,
        Err(e) if e.is_failed_check() => {
            crate::output::check_failed(e.to_string());
            return Ok(Outcome::CheckFailed);
        }
        Err(e) => return Err(e.into()),
    };
    for w in &r.warnings {
        warn(w);
    }
    if let Some(mut w) = writer.take() {
        for (stamp_ns, e) in &r.estimates {
            w.write(*stamp_ns, &e.pose, &r.model_points)?;
        }
        w.finish()?;
    }
    let est_tum: Vec<_> = r.estimates.iter().map(|(_, e)| *e).collect();
    if let Some(dir) = &a.tum {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        if !est_tum.is_empty() {
            tum::write(&dir.join("estimate.tum"), &est_tum)?;
        }
        if !r.truth.is_empty() {
            tum::write(&dir.join("truth.tum"), &r.truth)?;
        }
    }
    if let Some(dir) = &a.plot {
        std::fs::create_dir_all(dir).with_context(|| format!("{}", dir.display()))?;
        plot(dir, &r.truth, &est_tum)?;
    }
    if a.json {
        print_json(&serde_json::to_value(&r.report)?)?;
    } else {
        print_text(&r, o.symmetry_axis.is_some())?;
    }
    let (s, t) = (&r.report.scores, &r.report.tally);
    if s.frames_scored == 0 {
        // Never a silent success with empty metrics.
        crate::output::check_failed(format!(
            "{}: no frame could be scored: {} frames, {} without motion-capture truth within --max-gap {} s, {} tracked",
            a.bag.display(),
            t.frames,
            s.frames_without_truth,
            r.report.max_gap_s,
            t.frames_tracked
        ));
        return Ok(Outcome::CheckFailed);
    }
    Ok(Outcome::Success)
}

/// The report as lines of text.
fn print_text(r: &Replay, symmetric: bool) -> std::io::Result<()> {
    let (s, t, ms) = (&r.report.scores, &r.report.tally, &r.report.ms_per_frame);
    outln!(
        "frames     {} ({} tracked, {} scored, {} lost episodes, {} re-acquired)",
        t.frames,
        t.frames_tracked,
        s.frames_scored,
        t.lost_episodes,
        t.reacquisitions
    );
    if let Some(d) = &r.report.detector {
        let d = &d.counts;
        outln!(
            "detector   {} frames on its box, {} on the projected box ({} boxes off the prediction ignored)",
            d.frames_with_box,
            d.frames_fallback,
            d.boxes_ignored
        );
    }
    let mm = |v: Option<f64>| v.map_or("-".to_string(), |x| format!("{:.2} mm", x * 1e3));
    outln!(
        "rmse       x {}  y {}  z {}  position {}",
        mm(s.rmse_x),
        mm(s.rmse_y),
        mm(s.rmse_z),
        mm(s.rmse_position)
    );
    let deg = |v: Option<f64>| v.map_or("-".into(), |x| format!("{x:.3}"));
    outln!(
        "rotation   {} deg rmse, ADD-S {}",
        deg(s.rmse_rotation_deg),
        mm(s.add_s)
    );
    if symmetric {
        outln!(
            "symmetric  axis direction {} deg rmse, axis point {} rmse",
            deg(s.rmse_rotation_symmetric_deg),
            mm(s.rmse_position_axis_point)
        );
    }
    outln!(
        "ms/frame   decode {:.2} region {:.2} cloud {:.2} model {:.2} icp {:.2} refine {:.2} filter {:.2} total {:.2}",
        ms.decode,
        ms.stages.region,
        ms.stages.cloud,
        ms.stages.model,
        ms.stages.icp,
        ms.stages.refine,
        ms.stages.filter,
        ms.total
    );
    if r.report.detector.is_some() {
        outln!("detector   {:.2} ms/frame (not in the total)", ms.detector);
    }
    Ok(())
}
