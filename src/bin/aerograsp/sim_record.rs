//! `aerograsp sim-record`: a simulated RGB-D sequence with motion-capture
//! truth, written as a ROS 2 MCAP bag.

use std::path::PathBuf;
use std::time::Instant;

use aerograsp::mesh::Units;
use aerograsp::recording::{topics, tum, WriteOptions};
use aerograsp::sim::motion::{self, ObjectTrajectory, TrajectorySpec};
use aerograsp::sim::record::{self, RecordConfig};
use aerograsp::sim::Scene;
use anyhow::Context;
use nalgebra::Isometry3;
use serde_json::json;

use crate::common::UnitsArg;
use crate::output::{print_json, progress_bar, warn};
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    /// Object mesh (.obj, .stl, .ply).
    #[arg(long)]
    mesh: PathBuf,
    /// Object motion in the world frame: static:X,Y,Z | linear:X,Y,Z,VX,VY,VZ |
    /// circle:CX,CY,CZ,RADIUS,PERIOD | front:DISTANCE | tum:FILE. The camera
    /// sits at world (0.10, 0, 1.45) looking along +x.
    #[arg(long, value_name = "SPEC", default_value = "front:1.0")]
    trajectory: String,
    /// Seconds of simulated time.
    #[arg(long, value_name = "S", default_value_t = 10.0)]
    duration: f64,
    /// Seed of every random draw (noise, mocap).
    #[arg(long, value_name = "N", default_value_t = 0)]
    seed: u64,
    /// UAV hover oscillation: amplitude in metres, frequency in Hz.
    #[arg(long, value_name = "A,F", default_value = "0.01,0.5")]
    uav_oscillation: String,
    /// Camera frame rate (Hz).
    #[arg(long, default_value_t = 30.0)]
    fps: f64,
    /// Motion-capture rate (Hz).
    #[arg(long, default_value_t = 120.0)]
    mocap_hz: f64,
    /// Leave out the depth noise (holes and millimetre quantisation stay).
    #[arg(long)]
    no_depth_noise: bool,
    /// Drop this fraction of the camera frames (0 to <1), drawn from the
    /// seed: a dropped frame is not written; the others keep true stamps.
    #[arg(long, value_name = "FRACTION", default_value_t = 0.0)]
    drop: f64,
    /// zstd-compress the chunks at this level (1-19); default: uncompressed.
    #[arg(long, value_name = "LEVEL")]
    zstd: Option<u32>,
    /// Units of the mesh coordinates.
    #[arg(long, value_enum, default_value_t = UnitsArg::M)]
    units: UnitsArg,
    /// The recording to write.
    #[arg(long, value_name = "BAG.mcap")]
    out: PathBuf,
    /// Print one JSON object on stdout instead of the summary.
    #[arg(long)]
    json: bool,
}

fn oscillation(s: &str) -> anyhow::Result<(f64, f64)> {
    let parts: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 2 && v.iter().all(|x| x.is_finite() && *x >= 0.0))
        .ok_or_else(|| {
            anyhow::anyhow!("--uav-oscillation {s:?}: expected AMPLITUDE_M,FREQUENCY_HZ, two non-negative numbers")
        })?;
    Ok((parts[0], parts[1]))
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let t0 = Instant::now();
    let (amplitude, frequency) = oscillation(&a.uav_oscillation)?;
    if let Some(l) = a.zstd {
        anyhow::ensure!(
            (1..=19).contains(&l),
            "--zstd {l}: the level must be 1 to 19"
        );
    }
    let object = match motion::parse_spec(&a.trajectory)? {
        TrajectorySpec::Ready(t) => t,
        TrajectorySpec::Tum(path) => {
            let poses = tum::read(&path)?;
            let [x, y, z] = motion::DEFAULT_OBJECT_POSITION;
            ObjectTrajectory::from_tum(&poses, &Isometry3::translation(x, y, z))
        }
    };
    let (m, report, look) =
        aerograsp::mesh::appearance::load_with_appearance(&a.mesh, Units::from(a.units))?;
    for w in &report.warnings {
        warn(&format!("{}: {w}", a.mesh.display()));
    }
    let mut scene = Scene::new(m, object);
    // A textured OBJ is rendered in its texture's colours.
    scene.appearance = look.map(std::sync::Arc::new);
    scene.seed = a.seed;
    scene.closed_mesh = report.watertight;
    scene.hover.amplitude_m = amplitude;
    scene.hover.frequency_hz = frequency;
    scene.noise.noisy = !a.no_depth_noise;
    let cfg = RecordConfig {
        duration_s: a.duration,
        camera_hz: a.fps,
        mocap_hz: a.mocap_hz,
        drop_fraction: a.drop,
        write: WriteOptions {
            zstd_level: a.zstd,
            ..WriteOptions::default()
        },
        ..RecordConfig::default()
    };
    let pb = progress_bar(cfg.frames().max(1), "rendering");
    anyhow::ensure!(
        a.drop.is_finite() && (0.0..1.0).contains(&a.drop),
        "--drop {}: the fraction must be in [0, 1)",
        a.drop
    );
    let s = record::record(&scene, &cfg, &a.out, &|done, total| {
        pb.set_length(total);
        pb.set_position(done);
    })
    .with_context(|| format!("{}", a.mesh.display()))?;
    pb.finish_and_clear();
    if s.frames_without_object > 0 {
        warn(&format!(
            "{}: the object is out of view in {} of {} frames",
            a.out.display(),
            s.frames_without_object,
            s.frames
        ));
    }
    let seconds = t0.elapsed().as_secs_f64();
    let realtime = a.duration / seconds;
    if a.json {
        print_json(&json!({
            "out": a.out.display().to_string(),
            "mesh": a.mesh.display().to_string(),
            "trajectory": a.trajectory,
            "duration_s": a.duration,
            "seed": a.seed,
            "width": scene.intrinsics.width,
            "height": scene.intrinsics.height,
            "fps": a.fps,
            "mocap_hz": a.mocap_hz,
            "frames": s.frames,
            "frames_dropped": s.frames_dropped,
            "frames_without_object": s.frames_without_object,
            "mocap_samples": s.mocap_samples,
            "messages": s.messages,
            "bytes": s.bytes,
            "seconds": seconds,
            "realtime_factor": realtime,
            "threads": rayon::current_num_threads(),
            "topics": [topics::COLOR, topics::DEPTH, topics::CAMERA_INFO, topics::MOCAP_OBJECT, topics::MOCAP_UAV, topics::TF_STATIC],
        }))?;
    } else {
        outln!("out        {}", a.out.display());
        outln!(
            "frames     {} at {} Hz ({}x{}, {} dropped), {} mocap samples at {} Hz",
            s.frames,
            a.fps,
            scene.intrinsics.width,
            scene.intrinsics.height,
            s.frames_dropped,
            s.mocap_samples,
            a.mocap_hz
        );
        outln!("messages   {} ({:.1} MB)", s.messages, s.bytes as f64 / 1e6);
        outln!(
            "time       {:.2} s ({:.1}x real time on {} threads)",
            seconds,
            realtime,
            rayon::current_num_threads()
        );
    }
    Ok(Outcome::Success)
}
