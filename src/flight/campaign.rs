//! A Monte Carlo campaign of flights: what each run leaves
//! ([`RunRecord`]), what the whole campaign shares ([`Campaign`]), the
//! first run's extras ([`FirstRun`]), a shard's partial report
//! ([`Partial`]), the runs themselves in parallel ([`fly_seeds`]), and the
//! summary `fly --json` prints and `aerograsp merge` rebuilds
//! ([`summarize`]). Owns the statistics; not the files (the binary writes
//! them).

use rayon::prelude::*;
use serde_json::{json, Value};

use std::path::Path;

use super::log::FlightLog;
use super::{Flight, FlightError};
use crate::mesh::Mesh;
use crate::mission::{ArmBackend, Clock, MissionReport};
use crate::sim::world::VisionErrors;
use crate::sim::SimError;

/// Every control tick of a run: the time, both arms' measured joints and
/// the planner's joint targets (the joint plot's series).
pub type Series = Vec<(f64, [Vec<f64>; 2], [Option<Vec<f64>>; 2])>;

/// The Foxglove log a run writes: the file, the mesh drawn in it, and the
/// rate of the logged camera frames (Hz).
pub struct LogSpec<'a> {
    /// The MCAP file.
    pub path: &'a Path,
    /// The object's mesh.
    pub mesh: &'a Mesh,
    /// Camera frames logged per second.
    pub camera_hz: f64,
}

/// Why the first run could not be flown or logged.
#[derive(Debug, thiserror::Error)]
pub enum FirstRunError {
    /// The flight could not be set up.
    #[error(transparent)]
    Flight(#[from] FlightError),
    /// The log could not be written.
    #[error("flight log: {0}")]
    Log(Box<SimError>),
}

impl From<SimError> for FirstRunError {
    fn from(e: SimError) -> Self {
        FirstRunError::Log(Box::new(e))
    }
}

/// What the first seed's run leaves besides its report.
pub struct FirstFlight {
    /// The run's report.
    pub report: MissionReport,
    /// Every tick's joints and targets (empty unless asked for).
    pub series: Series,
    /// Per-frame render and perceive seconds (pipeline vision).
    pub pipeline_s: Option<Vec<(f64, f64)>>,
    /// Cold-start seconds and frames the detector missed.
    pub cold_starts: Option<(Vec<f64>, usize)>,
    /// The pipeline vision's errors against the truth.
    pub scores: Option<VisionErrors>,
    /// Messages written to the log, if one was asked for.
    pub log_messages: Option<u64>,
    /// The live camera's figures (`fly --camera`).
    pub camera: Option<super::live::LiveStats>,
}

/// Flies the campaign's first seed on its own world, with the Foxglove
/// log of `log` and, with `series`, every tick's joints and targets; `live`
/// gives its stop channels and pace (`mission::run_live`).
pub fn fly_first(
    flight: &Flight<'_>,
    seed: u64,
    log: Option<LogSpec<'_>>,
    series: bool,
    live: crate::mission::Live<'_>,
) -> Result<FirstFlight, FirstRunError> {
    let mut world = flight.world(seed)?;
    let mut log = match log {
        Some(l) => Some(FlightLog::create(l.path, l.mesh, &world, l.camera_hz)?),
        None => None,
    };
    let mut log_err = None;
    let mut ticks: Series = Vec::new();
    let mut mission = flight.mission();
    let report = crate::mission::run_live(&mut mission, &mut world, live, |m, w| {
        if series {
            ticks.push((
                w.now(),
                [w.joints(0).to_vec(), w.joints(1).to_vec()],
                m.targets().clone(),
            ));
        }
        if let Some(l) = log.as_mut() {
            if log_err.is_none() {
                if let Err(e) = l.record(m, w) {
                    log_err = Some(e);
                }
            }
        }
    });
    if let Some(e) = log_err {
        return Err(e.into());
    }
    let log_messages = match log {
        Some(l) => Some(l.finish()?.0),
        None => None,
    };
    Ok(FirstFlight {
        report,
        series: ticks,
        pipeline_s: world.pipeline_times().map(<[(f64, f64)]>::to_vec),
        cold_starts: world
            .pipeline_cold_starts()
            .map(|(c, missed)| (c.to_vec(), missed)),
        scores: world.vision_errors().cloned(),
        log_messages,
        camera: None,
    })
}

/// Flies every seed of `seeds` in parallel (rayon), calling `done` after
/// each; the reports come back in the order of `seeds`.
pub fn fly_seeds(
    flight: &Flight<'_>,
    seeds: &[u64],
    done: &(dyn Fn() + Sync),
) -> Result<Vec<(u64, MissionReport, Option<VisionErrors>)>, FlightError> {
    seeds
        .par_iter()
        .map(|&s| {
            let r = flight.fly_scored(s, |_, _| {});
            done();
            r.map(|(r, e)| (s, r, e))
        })
        .collect()
}

/// Mean and nearest-rank 95th percentile of `v` (sorted in place).
fn mean_p95(v: &mut [f64]) -> (Option<f64>, Option<f64>) {
    if v.is_empty() {
        return (None, None);
    }
    v.sort_by(f64::total_cmp);
    let mean = v.iter().sum::<f64>() / v.len() as f64;
    (Some(mean), Some(crate::report::nearest_rank(v, 95.0)))
}

/// What one run leaves for the Monte Carlo summary: a partial report's
/// row, from which `aerograsp merge` rebuilds the unsharded report.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RunRecord {
    /// The run's seed.
    pub seed: u64,
    /// `success`, `aborted`, ... (MissionOutcome as JSON).
    pub outcome: String,
    /// Why it did not succeed.
    pub reason: Option<String>,
    /// Sim time to the grasp (s).
    pub time_to_grasp_s: Option<f64>,
    /// Grasp switches.
    pub switches: usize,
    /// Safety events.
    pub safety: usize,
    /// Refused commands.
    pub refused: usize,
    /// Closures tried.
    pub closures: usize,
    /// Slips.
    pub slips: usize,
    /// Closures stopped before the jaws met.
    pub aborted: usize,
    /// Sim time (s).
    pub sim_time_s: f64,
    /// The pipeline vision's errors against the truth (pipeline mode).
    pub vision: Option<VisionErrors>,
}

impl RunRecord {
    /// The record of run `seed` from its report and vision scores.
    pub fn of(seed: u64, r: &MissionReport, vision: Option<VisionErrors>) -> RunRecord {
        RunRecord {
            seed,
            outcome: serde_json::to_value(r.outcome)
                .ok()
                .and_then(|v| v.as_str().map(str::to_string))
                .unwrap_or_else(|| "?".into()),
            reason: r.reason.clone(),
            time_to_grasp_s: r.time_to_grasp_s,
            switches: r.switches.len(),
            safety: r.safety.len(),
            refused: r.refused_commands,
            closures: r.grasp_attempts,
            slips: r.slips,
            aborted: r.closures_aborted,
            sim_time_s: r.sim_time_s,
            vision,
        }
    }
}

/// What every run of a campaign shares, and every shard repeats.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Campaign {
    /// Scenario name.
    pub scenario: String,
    /// The mesh.
    pub mesh: String,
    /// Its contact database.
    pub db: String,
    /// `pipeline` or `model`.
    pub vision_mode: String,
    /// `detector`, `prior` or none.
    pub seed_box: Option<String>,
    /// The campaign's first seed.
    pub seed: u64,
    /// Runs in the whole campaign.
    pub runs: u64,
}

/// What only the first seed's run gives (its log, plot, per-frame times
/// and the full run), in the shard that ran it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct FirstRun {
    /// `run_json` of the first run.
    pub run: Value,
    /// Per-frame render and perceive seconds (pipeline mode).
    pub pipeline_ms: Option<Vec<(f64, f64)>>,
    /// Cold-start seconds and detector misses.
    pub cold_starts: Option<(Vec<f64>, usize)>,
    /// The --log file.
    pub log: Option<String>,
    /// Messages written to it.
    pub log_messages: Option<u64>,
    /// The --plot file.
    pub plot: Option<String>,
}

/// A shard's partial report (`fly --shard I/N --report FILE`).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Partial {
    /// Always `fly-partial`.
    pub kind: String,
    /// `I/N`.
    pub shard: String,
    /// What every shard of the campaign shares.
    pub context: Campaign,
    /// This shard's runs, by seed.
    pub records: Vec<RunRecord>,
    /// The first seed's extras, in the shard that ran it.
    pub first: Option<FirstRun>,
    /// Wall-clock seconds of the runs.
    pub wall_s: f64,
    /// Set-up seconds.
    pub setup_s: f64,
    /// Rayon threads.
    pub threads: usize,
}

/// The Monte Carlo summary of `records` (sorted by seed; the first is the
/// campaign's first seed when `first` is given): the JSON `fly --json`
/// prints, and `aerograsp merge` rebuilds from partial reports. Wall-clock
/// fields (`wall_s`, `setup_s`, `sim_over_wall`, `threads`,
/// `pipeline_ms_per_frame`, `cold_starts.ms_mean`) are the only ones two
/// ways of running one campaign may differ in.
pub fn summarize(
    ctx: &Campaign,
    records: &[RunRecord],
    first: Option<&FirstRun>,
    wall_s: f64,
    setup_s: f64,
    threads: usize,
) -> Value {
    let runs = records.len();
    let successes = records.iter().filter(|r| r.outcome == "success").count();
    let mut ttg: Vec<f64> = records.iter().filter_map(|r| r.time_to_grasp_s).collect();
    let (ttg_mean, ttg_p95) = mean_p95(&mut ttg);
    let switches: usize = records.iter().map(|r| r.switches).sum();
    let runs_with_switch = records.iter().filter(|r| r.switches > 0).count();
    let safety: usize = records.iter().map(|r| r.safety).sum();
    let refused: usize = records.iter().map(|r| r.refused).sum();
    let closures: usize = records.iter().map(|r| r.closures).sum();
    let slips: usize = records.iter().map(|r| r.slips).sum();
    let aborted: usize = records.iter().map(|r| r.aborted).sum();
    let sim_time: f64 = records.iter().map(|r| r.sim_time_s).sum();
    let mut outcomes = std::collections::BTreeMap::<String, usize>::new();
    for r in records {
        *outcomes.entry(r.outcome.clone()).or_insert(0) += 1;
    }
    let failures: Vec<Value> = records
        .iter()
        .filter(|r| r.outcome != "success")
        .take(20)
        .map(|r| json!({"seed": r.seed, "outcome": r.outcome, "reason": r.reason}))
        .collect();
    // The vision errors merged in seed order.
    let mut scores: Option<VisionErrors> = None;
    for r in records {
        if let Some(v) = &r.vision {
            match scores.as_mut() {
                Some(all) => all.merge(v),
                None => scores = Some(v.clone()),
            }
        }
    }
    json!({
        "scenario": ctx.scenario,
        "mesh": ctx.mesh,
        "db": ctx.db,
        "runs": runs,
        "successes": successes,
        "success_rate": successes as f64 / runs.max(1) as f64,
        "outcomes": outcomes,
        "time_to_grasp_s": {"mean": ttg_mean, "p95": ttg_p95},
        "grasp_switches": switches,
        "runs_with_switch": runs_with_switch,
        "safety_events": safety,
        "refused_commands": refused,
        "closures": closures,
        "slips": slips,
        "closures_aborted": aborted,
        "sim_time_s": sim_time,
        "wall_s": wall_s,
        "setup_s": setup_s,
        "sim_over_wall": sim_time / wall_s.max(1e-9),
        "threads": threads,
        "failures": failures,
        "vision_mode": ctx.vision_mode,
        "pipeline_ms_per_frame": first.and_then(|f| f.pipeline_ms.as_ref()).map(|v| {
            let n = v.len().max(1) as f64;
            json!({
                "frames": v.len(),
                "render": v.iter().map(|x| x.0).sum::<f64>() / n,
                "perceive": v.iter().map(|x| x.1).sum::<f64>() / n,
            })
        }),
        "seed_box": ctx.seed_box,
        "vision_calibration": scores.as_ref().map(VisionErrors::calibration),
        "cold_starts": first.and_then(|f| f.cold_starts.as_ref()).map(|(c, missed)| json!({
            "count": c.len(),
            "ms_mean": c.iter().sum::<f64>() * 1e3 / c.len().max(1) as f64,
            "frames_detector_missed": missed,
        })),
        "first_run": first.map(|f| f.run.clone()),
        "log": first.and_then(|f| f.log.clone()),
        "log_messages": first.and_then(|f| f.log_messages),
        "plot": first.and_then(|f| f.plot.clone()),
    })
}
