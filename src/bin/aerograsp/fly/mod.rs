//! `aerograsp fly`: the full mission of paper section 5 in simulation, one
//! run (with an MCAP log and plots) or a Monte Carlo over seeds; on
//! hardware, `hardware` (the vehicle and the servo bus in the loop, the dry
//! run); `plot` draws joints.png.

use std::path::{Path, PathBuf};
use std::time::Instant;

use aerograsp::flight::campaign::{
    self, summarize, Campaign, FirstFlight, FirstRun, Partial, RunRecord,
};
use aerograsp::flight::{Assembly, Flight, Scenario, VisionMode};
use aerograsp::mission::{MissionReport, Outcome as MissionOutcome};
use aerograsp::sim::world::VisionErrors;
use anyhow::{bail, Context};
use serde_json::{json, Value};

use crate::output::{print_json, progress_bar, warn};

mod hardware;
mod plot;
use crate::Outcome;
use hardware::dry_run;
use plot::plot_joints;

#[derive(clap::Args)]
pub struct Args {
    /// Scenario file (TOML; see datasets/scenarios/). Without it, the
    /// defaults (which need --mesh).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Object mesh (overrides the scenario's).
    #[arg(long)]
    mesh: Option<PathBuf>,
    /// Seed of the first run.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Runs (seeds seed, seed+1, ...).
    #[arg(long, default_value_t = 1)]
    runs: u64,
    /// Write a ROS 2 MCAP of the (first) run.
    #[arg(long)]
    log: Option<PathBuf>,
    /// Camera rate of the log's rendered images (Hz).
    #[arg(long, default_value_t = 5.0)]
    log_camera_hz: f64,
    /// Write joints.png (targets vs measured, switches marked) of the first run here.
    #[arg(long)]
    plot: Option<PathBuf>,
    /// Folder of cached contact databases.
    #[arg(long, default_value = "grasp-db")]
    db_dir: PathBuf,
    /// Vision of the simulated camera: "pipeline" (render every frame and
    /// perceive it: detector or prior box, cold start, tracker; no truth in
    /// the loop; the default) or "model" (the calibrated error model, fast,
    /// for Monte Carlo); overrides the scenario's vision.mode.
    #[arg(long)]
    vision: Option<String>,
    /// Emergency stop at this sim time (s): a drill of the E-stop from
    /// whatever state the mission is in then (overrides mission.estop_at_s).
    #[arg(long)]
    estop_at: Option<f64>,
    /// Emergency stop from outside, on each channel given (repeat the flag):
    /// `signals` (SIGINT or SIGTERM; a second one ends the process, exit
    /// 130 or 143), `stdin` (a line "estop"), `udp:ADDR:PORT` (a datagram
    /// "estop", answered "ok estop"; port 0 picks one, printed on stderr) or
    /// `file:PATH` (once the file exists). The stop is handled in the first
    /// control tick after it arrives, from any state: arms frozen, UAV
    /// holding; the report's `external_stop` says when, from which state,
    /// and the latency. One run only.
    #[arg(long, value_name = "CHANNEL")]
    estop_from: Vec<String>,
    /// Who flies the UAV: `sim` (the simulated world, the default) or
    /// `mavlink` (a real PX4 or ArduPilot vehicle at --uav, hardware in
    /// the loop: the simulated world supplies only the object, the camera
    /// and the arms, placed where the vehicle reports itself; one run, real
    /// time unless --realtime; the link's loss stops the mission).
    #[arg(long, value_enum, default_value = "sim")]
    backend: Backend,
    /// MAVLink address of the vehicle for --backend mavlink: udpout:HOST:PORT,
    /// udpin:HOST:PORT, tcpout:HOST:PORT or serial:PATH:BAUD.
    #[arg(long, value_name = "URL")]
    uav: Option<String>,
    /// The RC switch that is the E-stop with --backend mavlink: channel
    /// (1-18) and the pulse width (us) above which it is on, e.g. 7:1800.
    /// MAV_CMD_DO_PAUSE_CONTINUE (pause) and MAV_CMD_DO_FLIGHTTERMINATION
    /// sent to us over the link stop the mission too.
    #[arg(long, value_name = "CH:US", requires = "uav")]
    estop_rc: Option<String>,
    /// Seconds to wait for the vehicle's first heartbeat.
    #[arg(long, default_value_t = 5.0, requires = "uav")]
    uav_wait: f64,
    /// Connect to everything asked for (--uav, --arms), check it and print a
    /// go/no-go list without arming or moving anything; exit 1 on a no-go.
    #[arg(long)]
    dry_run: bool,
    /// Serial port of the arms' servo bus: with --backend mavlink the real
    /// arms move (the world's object is still simulated, so whether the
    /// grippers hold it is the world's rule at the measured joints; a servo
    /// fault stops the mission); with --dry-run they are checked.
    #[arg(long, value_name = "SERIAL", requires = "servo_calibration")]
    arms: Option<String>,
    /// The servo bus's calibration file for --arms (e.g.
    /// models/arm_6dof.servos.json).
    #[arg(long, value_name = "FILE.json", requires = "arms")]
    servo_calibration: Option<PathBuf>,
    /// The live RGB-D camera: an MCAP file that a recorder is writing
    /// (`ros2 bag record` of the camera driver's depth, colour and
    /// camera_info), read as it grows. With --backend mavlink and --arms
    /// the mission sees through it, the scenario's detector (or prior box),
    /// cold start and tracker on every newest frame; the object is then the
    /// real one, so whether the grippers hold it is the servos' load. With
    /// --dry-run its frames are checked.
    #[arg(long, value_name = "FILE.mcap")]
    camera: Option<PathBuf>,
    /// The camera's topics as KEY=TOPIC,... for depth, color and
    /// camera_info (sim-record's names for the others; color=none: depth
    /// only).
    #[arg(long, value_name = "KEY=TOPIC,...", requires = "camera")]
    camera_topics: Option<String>,
    /// Seconds without a new byte after which the camera counts as gone;
    /// also how long --dry-run watches its frames.
    #[arg(long, default_value_t = 5.0, requires = "camera")]
    camera_wait: f64,
    /// Pace the mission to the wall clock at this multiple of real time (1 =
    /// real time, as on hardware); each transition is printed on stderr as
    /// it happens. One run only.
    #[arg(long, value_name = "FACTOR")]
    realtime: Option<f64>,
    /// Run shard I of N of the seeds (the runs j of 0..--runs with j mod N
    /// = I, seed --seed + j) and write a partial report to --report, for
    /// `aerograsp merge` (which gives the unsharded report).
    #[arg(long, value_name = "I/N", requires = "report")]
    shard: Option<String>,
    /// The partial report of --shard (JSON, written atomically).
    #[arg(long, value_name = "FILE.json")]
    report: Option<PathBuf>,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Backend {
    Sim,
    Mavlink,
}

/// One transition as the text form prints it (and `--realtime` live).
fn transition_line(tr: &aerograsp::mission::Transition) -> String {
    format!(
        "{:>7.2} s  {:<8} {} -> {}  ({})",
        tr.t,
        format!("{:?}", tr.machine).to_lowercase(),
        tr.from,
        tr.to,
        tr.cause
    )
}

/// One run as JSON (transitions included).
fn run_json(seed: u64, r: &MissionReport) -> Value {
    let mut v = json!({
        "seed": seed,
        "outcome": r.outcome,
        "reason": r.reason,
        "sim_time_s": r.sim_time_s,
        "ticks": r.ticks,
        "vision_frames": r.vision_frames,
        "time_to_grasp_s": r.time_to_grasp_s,
        "switches": r.switches,
        "plans": r.plans,
        "grasp_attempts": r.grasp_attempts,
        "closures_aborted": r.closures_aborted,
        "slips": r.slips,
        "refused_commands": r.refused_commands,
        "safety_events": r.safety,
        "transitions": r.transitions,
    });
    if let Some(x) = &r.external_stop {
        v["external_stop"] = json!(x);
    }
    v
}

/// The scenario of `--scenario` (or the default one), with the flags
/// that change it applied.
fn load_scenario(a: &Args) -> anyhow::Result<Scenario> {
    let mut scenario = match &a.scenario {
        Some(p) => {
            let text = std::fs::read_to_string(p)
                .with_context(|| format!("{}: cannot read scenario", p.display()))?;
            Scenario::from_toml_str(&text, &p.display().to_string())?
        }
        None => Scenario::default(),
    };
    if let Some(v) = &a.vision {
        scenario.vision.mode = v
            .parse::<VisionMode>()
            .map_err(|e| anyhow::anyhow!("--vision {e}"))?;
    }
    if let Some(t) = a.estop_at {
        scenario.mission.estop_at_s = Some(t);
        scenario.validate("--estop-at")?;
    }
    Ok(scenario)
}

/// What the flags decide about how the missions fly.
struct Mode {
    /// The stop channels to open.
    channels: aerograsp::hardware::estop::StopChannels,
    /// The RC channel and pulse that stop the vehicle.
    estop_rc: Option<(u8, u16)>,
    /// One mission against the wall clock (stop channels, pace, hardware).
    live: bool,
}

/// The flags checked against each other and the scenario.
fn check_flags(a: &Args, scenario: &Scenario) -> anyhow::Result<Mode> {
    if a.runs == 0 {
        bail!("--runs 0: give at least one run");
    }
    let mut channels = aerograsp::hardware::estop::StopChannels::default();
    for c in &a.estop_from {
        channels.add(c)?;
    }
    if let Some(f) = a.realtime {
        if !(f.is_finite() && f > 0.0) {
            bail!("--realtime {f}: must be a positive multiple of real time");
        }
    }
    let hil = a.backend == Backend::Mavlink;
    match (hil, &a.uav) {
        (true, None) => bail!("--backend mavlink: give the vehicle's address with --uav"),
        (false, Some(_)) => bail!("--uav: only with --backend mavlink"),
        _ => {}
    }
    if a.arms.is_some() && !hil && !a.dry_run {
        bail!("--arms: the servo arms fly with --backend mavlink (or check with --dry-run)");
    }
    if a.camera.is_some() && !a.dry_run && !(hil && a.arms.is_some()) {
        bail!("--camera: a live camera flies with --backend mavlink and --arms (the object it sees is real, and only the servos can tell that the grippers hold it), or is checked with --dry-run");
    }
    if !(a.camera_wait.is_finite() && a.camera_wait > 0.0) {
        bail!("--camera-wait {}: must be positive", a.camera_wait);
    }
    if hil && (a.log.is_some() || a.plot.is_some()) {
        bail!("--backend mavlink: --log and --plot are for the simulated UAV only");
    }
    let estop_rc = hardware::parse_estop_rc(a.estop_rc.as_deref())?;
    if !(a.uav_wait.is_finite() && a.uav_wait > 0.0) {
        bail!("--uav-wait {}: must be positive", a.uav_wait);
    }
    if hil {
        let file = a
            .scenario
            .as_deref()
            .map_or("the default scenario".into(), |p| p.display().to_string());
        scenario.fence.holds(scenario, &file)?;
    }
    let live = channels.any() || a.realtime.is_some() || hil;
    if live && (a.runs != 1 || a.shard.is_some()) {
        bail!("--estop-from, --realtime and --backend mavlink fly one mission: give --runs 1 and no --shard");
    }
    if a.report.is_some() && a.shard.is_none() {
        bail!("--report: writes a shard's partial report; give --shard I/N too");
    }
    if !(a.log_camera_hz.is_finite() && a.log_camera_hz > 0.0) {
        bail!("--log-camera-hz {}: must be positive", a.log_camera_hz);
    }
    Ok(Mode {
        channels,
        estop_rc,
        live,
    })
}

/// The first run, with its log, plot series and vision scores: on the
/// vehicle with `--uav`, else in the simulator.
fn fly_first_run(
    a: &Args,
    asm: &Assembly,
    flight: &Flight<'_>,
    mode: &Mode,
    stops: &mut aerograsp::hardware::estop::ExternalStops,
) -> anyhow::Result<(MissionReport, FirstRun, Option<VisionErrors>)> {
    let log = a.log.as_deref().map(|path| campaign::LogSpec {
        path,
        mesh: &asm.object.mesh,
        camera_hz: a.log_camera_hz,
    });
    let FirstFlight {
        report: first,
        series,
        pipeline_s: pipeline_ms,
        cold_starts,
        scores,
        log_messages,
        camera,
    } = {
        let mut print = |tr: &aerograsp::mission::Transition| eprintln!("{}", transition_line(tr));
        match a.uav.as_deref() {
            Some(url) => hardware::fly(
                a,
                url,
                &asm.scenario,
                &asm.planner,
                flight,
                mode.estop_rc,
                stops,
                &mut print,
            )?,
            // On a thread of rayon's pool, as `replay::run` does: the
            // world's parallel steps (renders, ICP sums) start at once.
            None => rayon::scope(|_| {
                let run = aerograsp::mission::Live {
                    pace: a.realtime,
                    stops,
                    on_transition: if mode.live { Some(&mut print) } else { None },
                };
                campaign::fly_first(flight, a.seed, log, a.plot.is_some(), run)
            })?,
        }
    };
    let plot_path = match &a.plot {
        Some(dir) => {
            let sw: Vec<f64> = first.switches.iter().map(|s| s.t).collect();
            Some(plot_joints(dir, &series, &sw)?)
        }
        None => None,
    };
    let mut run = run_json(a.seed, &first);
    if let Some(c) = camera {
        run["camera"] = json!(c);
    }
    let extras = FirstRun {
        run,
        pipeline_ms,
        cold_starts,
        log: a.log.as_ref().map(|p| p.display().to_string()),
        log_messages,
        plot: plot_path.map(|p| p.display().to_string()),
    };
    Ok((first, extras, scores))
}

/// A shard's partial report, written to `path`; its line or JSON.
fn write_shard(a: &Args, path: &Path, partial: &Partial) -> anyhow::Result<Outcome> {
    let text = serde_json::to_string(partial)? + "\n";
    aerograsp::fs::write_atomic(path, text.as_bytes())
        .with_context(|| format!("{}", path.display()))?;
    let safety: usize = partial.records.iter().map(|r| r.safety).sum();
    if a.json {
        print_json(&json!({
            "shard": partial.shard,
            "runs": partial.records.len(),
            "report": path.display().to_string(),
            "safety_events": safety,
            "wall_s": partial.wall_s,
        }))?;
    } else {
        outln!(
            "shard {}: {} of {} runs in {:.2} s, partial report {}",
            partial.shard,
            partial.records.len(),
            a.runs,
            partial.wall_s,
            path.display()
        );
    }
    Ok(if safety > 0 {
        Outcome::CheckFailed
    } else {
        Outcome::Success
    })
}

/// The campaign's summary `out` as text (the first run's transitions when
/// it is the only one); it reads the summary's own figures.
fn print_summary(
    out: &Value,
    first: &MissionReport,
    runs: usize,
    live: bool,
    wall_s: f64,
) -> std::io::Result<()> {
    let n = |k: &str| out[k].as_u64().unwrap_or(0);
    if runs == 1 && !live {
        for tr in &first.transitions {
            outln!("{}", transition_line(tr));
        }
    }
    let secs = |k: &str| {
        out["time_to_grasp_s"][k]
            .as_f64()
            .map_or("-".into(), |v| format!("{v:.2}"))
    };
    outln!(
        "{runs} run(s): {} succeeded ({:.1} %), time to grasp mean {} s, p95 {} s, {} grasp switch(es) in {} run(s), {} slip(s) in {} closure(s) ({} stopped before the jaws met), {} safety event(s)",
        n("successes"),
        100.0 * out["success_rate"].as_f64().unwrap_or(0.0),
        secs("mean"),
        secs("p95"),
        n("grasp_switches"),
        n("runs_with_switch"),
        n("slips"),
        n("closures"),
        n("closures_aborted"),
        n("safety_events"),
    );
    let sim_time = out["sim_time_s"].as_f64().unwrap_or(0.0);
    outln!(
        "sim time {sim_time:.1} s in {wall_s:.2} s wall = {:.0}x real time",
        sim_time / wall_s.max(1e-9)
    );
    for f in out["failures"].as_array().into_iter().flatten() {
        outln!(
            "failed: seed {} {} ({})",
            f["seed"],
            f["outcome"],
            f["reason"]
        );
    }
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let t_start = Instant::now();
    let scenario = load_scenario(&a)?;
    let mode = check_flags(&a, &scenario)?;
    let asm = Assembly::new(
        scenario,
        a.scenario.as_deref(),
        a.mesh.as_deref(),
        &a.db_dir,
        a.camera.is_some(),
    )?;
    for w in &asm.warnings {
        warn(w);
    }
    let (scenario, flight) = (&asm.scenario, asm.flight());
    let setup_s = t_start.elapsed().as_secs_f64();
    if a.dry_run {
        return dry_run(&a, scenario, &flight, &asm.mesh_path, &asm.object.db);
    }

    // The seeds this process runs: all, or its shard's.
    let shard = a
        .shard
        .as_deref()
        .map(aerograsp::grasp_db::batch::parse_shard)
        .transpose()?;
    let mine: Vec<u64> = (0..a.runs)
        .filter(|j| shard.is_none_or(|(i, n)| (*j as usize) % n == i))
        .map(|j| a.seed + j)
        .collect();
    let has_first = mine.first() == Some(&a.seed);
    let ctx = campaign_context(&a, &asm);

    // The first run, with the log and the plot series.
    let t_runs = Instant::now();
    // The stop channels open before the first tick, or not at all.
    let mut stops = aerograsp::hardware::estop::ExternalStops::open(&mode.channels)?;
    if let Some(addr) = stops.udp_addr() {
        eprintln!("emergency stop: listening on udp {addr}");
    }
    let pb = if mode.live {
        indicatif::ProgressBar::hidden()
    } else {
        progress_bar(mine.len() as u64, "missions")
    };
    let first_run = if has_first {
        let f = fly_first_run(&a, &asm, &flight, &mode, &mut stops)?;
        pb.inc(1);
        Some(f)
    } else {
        None
    };
    let others: Vec<u64> = mine
        .iter()
        .copied()
        .filter(|s| *s != a.seed || !has_first)
        .collect();
    let rest = campaign::fly_seeds(&flight, &others, &|| pb.inc(1))?;
    pb.finish_and_clear();
    let wall_s = t_runs.elapsed().as_secs_f64();
    let mut records = Vec::with_capacity(mine.len());
    let (mut first_report, mut first_extras) = (None, None);
    if let Some((r, x, v)) = first_run {
        records.push(RunRecord::of(a.seed, &r, v));
        first_report = Some(r);
        first_extras = Some(x);
    }
    for (s, r, v) in &rest {
        records.push(RunRecord::of(*s, r, v.clone()));
    }
    let threads = rayon::current_num_threads();
    if let (Some((i, n)), Some(path)) = (shard, &a.report) {
        let partial = Partial {
            kind: "fly-partial".into(),
            shard: format!("{i}/{n}"),
            context: ctx,
            records,
            first: first_extras,
            wall_s,
            setup_s,
            threads,
        };
        return write_shard(&a, path, &partial);
    }
    let out = summarize(
        &ctx,
        &records,
        first_extras.as_ref(),
        wall_s,
        setup_s,
        threads,
    );
    let Some(first) = first_report else {
        bail!("the first run is missing");
    };
    let (runs, safety) = (records.len(), out["safety_events"].as_u64().unwrap_or(0));
    if a.json {
        print_json(&out)?;
    } else {
        print_summary(&out, &first, runs, mode.live, wall_s)?;
    }
    Ok(verdict(&first, scenario, safety, runs))
}

/// What the campaign's records are of.
fn campaign_context(a: &Args, asm: &Assembly) -> Campaign {
    let scenario = &asm.scenario;
    Campaign {
        scenario: scenario.name.clone(),
        mesh: asm.mesh_path.display().to_string(),
        db: asm.object.db.display().to_string(),
        vision_mode: scenario.vision.mode.as_str().to_string(),
        seed_box: match (scenario.vision.mode, &asm.detector) {
            (VisionMode::Pipeline, Some(_)) => Some("detector".into()),
            (VisionMode::Pipeline, None) => Some("prior".into()),
            _ => None,
        },
        seed: a.seed,
        runs: a.runs,
    }
}

/// The exit: a check failed on an emergency stop from outside, on a
/// safety event, or when the one run asked for did not succeed (an
/// E-stop the scenario asked for counts as success).
fn verdict(first: &MissionReport, scenario: &Scenario, safety: u64, runs: usize) -> Outcome {
    if let Some(x) = &first.external_stop {
        crate::output::check_failed(format!(
            "emergency stop from outside ({}: {}) at {:.2} s in {}/{}: arms frozen, UAV holding; handled {:.2} ms after it arrived",
            x.channel, x.detail, x.t_s, x.global, x.planner, x.latency_ms
        ));
        return Outcome::CheckFailed;
    }
    let asked_estop = scenario.mission.estop_at_s.is_some();
    let first_ok = match first.outcome {
        MissionOutcome::Success => true,
        MissionOutcome::EStopped => asked_estop,
        _ => false,
    };
    if safety > 0 || (runs == 1 && !first_ok) {
        return Outcome::CheckFailed;
    }
    Outcome::Success
}
