//! `aerograsp`: command-line front end. Parses arguments, calls the library,
//! prints; this file is the only place that chooses exit codes:
//! 0 success, 1 the work ran but a requested check failed, 2 bad input
//! (one line on stderr naming the file and the problem). A closed stdout
//! (broken pipe) exits 0.
// pose-replay's one JSON object has more keys than json!'s default depth.
#![recursion_limit = "256"]

/// `println!` that hands a failed write (a closed stdout) back with `?`
/// instead of panicking; `main` turns a broken pipe into a quiet exit 0.
macro_rules! outln {
    ($($arg:tt)*) => {{
        use std::io::Write as _;
        writeln!(std::io::stdout().lock(), $($arg)*)?
    }};
}

mod ape;
mod arm;
mod bag;
mod common;
mod db;
mod detect;
mod detect_bench;
mod fly;
mod graspgen;
mod hold;
mod icp;
mod merge;
mod output;
mod pose_replay;
mod rank;
mod servo;
mod sim_dataset;
mod sim_record;
mod uav;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Aerial dual-arm grasping toolkit.
#[derive(Parser)]
#[command(name = "aerograsp", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Cast grid rays on a mesh and store its contact database (cached).
    Graspgen(graspgen::Args),
    /// Inspect contact database files.
    Db(db::Args),
    /// Rank feasible dual-arm grasps at an object pose.
    Rank(rank::Args),
    /// Where to hold an object for the arms: hold poses ranked by the dual grasps that survive the sway.
    Hold(hold::Args),
    /// Arm models: forward / inverse kinematics and dual-arm reachability.
    Arm(arm::Args),
    /// Register two PLY point clouds (gated point-to-plane ICP) and print the pose.
    Icp(icp::Args),
    /// Record a simulated RGB-D sequence with motion-capture truth (ROS 2 MCAP).
    SimRecord(sim_record::Args),
    /// Render labelled images of meshes for detectors (YOLO and COCO labels).
    SimDataset(sim_dataset::Args),
    /// Inspect ROS 2 MCAP recordings.
    Bag(bag::Args),
    /// Run an ONNX object detector on one image and print the detections.
    Detect(detect::Args),
    /// Time and score ONNX detectors on a dataset: model x backend x device x threads.
    DetectBench(detect_bench::Args),
    /// Absolute pose error of a TUM estimate against TUM ground truth (as evo).
    Ape(ape::Args),
    /// Track an object through a recording (crop, ICP, EKF) and score it against motion capture.
    PoseReplay(pose_replay::Args),
    /// Fly the whole mission in simulation: take-off, find, servo, grasp (with switching), home.
    Fly(fly::Args),
    /// Merge sharded runs: graspgen manifests, or fly partial reports.
    Merge(merge::Args),
    /// The arms' Feetech servo bus on hardware: a go/no-go check.
    Servo(servo::Args),
    /// The autopilot over MAVLink on hardware: a go/no-go check.
    Uav(uav::Args),
}

/// What a subcommand reports back to `main`.
pub enum Outcome {
    /// Everything asked for was done and passed.
    Success,
    /// The work ran, but a requested check failed.
    CheckFailed,
}

/// Every (sub)command takes negative numbers as values (`--resolution -1`
/// is a bad resolution, not an unknown flag).
fn negatives(c: clap::Command) -> clap::Command {
    c.allow_negative_numbers(true).mut_subcommands(negatives)
}

/// Parse the arguments; a usage error is one line on stderr and exit 2,
/// `--help` and `--version` print in full and exit 0.
fn parse() -> Result<Cli, ExitCode> {
    use clap::error::ErrorKind;
    use clap::{CommandFactory, FromArgMatches};
    let parsed = negatives(Cli::command())
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m));
    match parsed {
        Ok(cli) => Ok(cli),
        Err(e) if matches!(e.kind(), ErrorKind::DisplayHelp | ErrorKind::DisplayVersion) => {
            let _ = e.print();
            Err(ExitCode::SUCCESS)
        }
        Err(e) => {
            let text = e.render().to_string();
            let first = text
                .lines()
                .map(str::trim)
                .find(|l| !l.is_empty())
                .unwrap_or("error: bad arguments");
            let first = if first.starts_with("error:") {
                first.to_string()
            } else {
                format!("error: {first}")
            };
            eprintln!("{first} (see --help)");
            Err(ExitCode::from(2))
        }
    }
}

fn main() -> ExitCode {
    let cli = match parse() {
        Ok(cli) => cli,
        Err(code) => return code,
    };
    let result = match cli.command {
        Command::Graspgen(a) => graspgen::run(a),
        Command::Db(a) => db::run(a),
        Command::Rank(a) => rank::run(a),
        Command::Hold(a) => hold::run(a),
        Command::Arm(a) => arm::run(a),
        Command::Icp(a) => icp::run(a),
        Command::SimRecord(a) => sim_record::run(a),
        Command::SimDataset(a) => sim_dataset::run(a),
        Command::Bag(a) => bag::run(a),
        Command::Detect(a) => detect::run(a),
        Command::DetectBench(a) => detect_bench::run(a),
        Command::Ape(a) => ape::run(a),
        Command::PoseReplay(a) => pose_replay::run(a),
        Command::Fly(a) => fly::run(a),
        Command::Merge(a) => merge::run(a),
        Command::Servo(a) => servo::run(a),
        Command::Uav(a) => uav::run(a),
    };
    match (&result, output::take_check_failed()) {
        (Ok(Outcome::CheckFailed), Some(reason)) => eprintln!("{}", output::with_warnings(&reason)),
        (Ok(_), _) => output::flush_warnings(),
        (Err(_), _) => {}
    }
    match result {
        Ok(Outcome::Success) => ExitCode::SUCCESS,
        Ok(Outcome::CheckFailed) => ExitCode::from(1),
        Err(e) => {
            if e.chain().any(|c| {
                c.downcast_ref::<std::io::Error>()
                    .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
            }) {
                return ExitCode::SUCCESS;
            }
            // The chain, each cause once: an error whose text already
            // holds its source (thiserror's "{0}") does not repeat it.
            let mut msg = String::new();
            for cause in e.chain() {
                let s = cause.to_string();
                if !msg.contains(&s) {
                    if !msg.is_empty() {
                        msg.push_str(": ");
                    }
                    msg.push_str(&s);
                }
            }
            let msg = msg.replace('\n', " ");
            eprintln!("{}", output::with_warnings(&format!("error: {msg}")));
            ExitCode::from(2)
        }
    }
}
