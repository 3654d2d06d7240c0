//! `aerograsp hold`: where a scenario should hold an object for the arms
//! (`planner::hold`): the hold poses of a grid ranked by the dual grasps
//! that survive the hover's sway, the best written as the scenario keys.

use std::path::PathBuf;

use aerograsp::planner::hold::{HoldGrid, Sway};
use anyhow::{bail, Context};
use serde_json::json;

use crate::output::print_json;
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    /// The object mesh; its database is loaded from (or generated into) --db-dir.
    #[arg(long)]
    mesh: PathBuf,
    #[command(flatten)]
    platform: crate::common::PlatformArgs,
    /// Distances ahead of the mounts to try: FROM:TO:STEP (m).
    #[arg(long, default_value = "0.25:0.5:0.05", allow_hyphen_values = true)]
    x: String,
    /// Heights relative to the body origin to try: FROM:TO:STEP (m).
    #[arg(long, default_value = "-0.3:0.05:0.05", allow_hyphen_values = true)]
    z: String,
    /// Headings of the object's x axis to try: FROM:TO:STEP (deg).
    #[arg(long, default_value = "0:165:15", allow_hyphen_values = true)]
    yaw: String,
    /// The sway about the hold: x,y,z half-amplitudes (m) and the heading's (deg).
    #[arg(long, default_value = "0.025,0.05,0.025,10")]
    sway: String,
    /// Holds scored over the sway (the best at the hold itself).
    #[arg(long, default_value_t = 20)]
    keep: usize,
    /// Holds printed.
    #[arg(long, default_value_t = 5)]
    top: usize,
    /// Grid spacing (m) of the database.
    #[arg(long, default_value_t = 0.005)]
    resolution: f64,
    /// Folder of cached databases.
    #[arg(long, default_value = "grasp-db")]
    db_dir: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

fn range(flag: &str, s: &str) -> anyhow::Result<Vec<f64>> {
    let v: Vec<f64> = s
        .split(':')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--{flag} {s:?}: expected FROM:TO:STEP"))?;
    let [from, to, step] = v[..] else {
        bail!("--{flag} {s:?}: expected FROM:TO:STEP");
    };
    if !(from.is_finite() && to.is_finite() && step.is_finite() && step > 0.0 && to >= from) {
        bail!("--{flag} {s:?}: needs FROM <= TO and a positive STEP");
    }
    let n = ((to - from) / step + 1e-9).floor() as usize;
    if n > 1000 {
        bail!("--{flag} {s:?}: more than 1000 values");
    }
    Ok((0..=n).map(|k| from + k as f64 * step).collect())
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let grid = HoldGrid {
        x: range("x", &a.x)?,
        z: range("z", &a.z)?,
        yaw_deg: range("yaw", &a.yaw)?,
    };
    let sw: Vec<f64> = a
        .sway
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .ok()
        .filter(|v: &Vec<f64>| v.len() == 4 && v.iter().all(|x| x.is_finite() && *x >= 0.0))
        .ok_or_else(|| {
            anyhow::anyhow!(
                "--sway {:?}: expected 4 numbers >= 0: x,y,z (m), yaw (deg)",
                a.sway
            )
        })?;
    let sway = Sway {
        m: [sw[0], sw[1], sw[2]],
        yaw_deg: sw[3],
    };
    if a.keep == 0 || a.top == 0 {
        bail!("--keep and --top: at least 1");
    }
    let planner = a.platform.planner()?;
    let o = crate::common::object_from_mesh(
        &a.mesh,
        aerograsp::mesh::Units::Metres,
        a.resolution,
        &a.db_dir,
    )?;
    let object = planner.object_model(&o.mesh, &o.contacts)?;
    let t0 = std::time::Instant::now();
    let holds = planner.search_hold(&object, &grid, &sway, a.keep);
    let seconds = t0.elapsed().as_secs_f64();
    let n = grid.x.len() * grid.z.len() * grid.yaw_deg.len();
    if a.json {
        print_json(&json!({
            "mesh": a.mesh.display().to_string(),
            "arms": a.platform.arms,
            "mount_pitch_deg": a.platform.mount_pitch,
            "holds_tried": n,
            "sway": {"m": sway.m, "yaw_deg": sway.yaw_deg},
            "holds": holds.iter().take(a.top).collect::<Vec<_>>(),
            "seconds": seconds,
        }))?;
    } else {
        outln!(
            "{n} holds tried, the best {} over the sway, in {seconds:.1} s",
            holds.len()
        );
        outln!("rank  x (m)   z (m)   yaw (deg)  pairs at hold  worst  mean");
        for (k, h) in holds.iter().take(a.top).enumerate() {
            outln!(
                "{:>4}  {:.3}  {:>6.3}  {:>9.1}  {:>13}  {:>5}  {:.1}",
                k + 1,
                h.position[0],
                h.position[2],
                h.yaw_deg,
                h.at_hold,
                h.worst,
                h.mean
            );
        }
        if let Some(b) = holds.first() {
            outln!(
                "[arms] grasp_position = [{:.3}, 0.0, {:.3}]  grasp_yaw_deg = {:.1}  mount_pitch_deg = {}",
                b.position[0],
                b.position[2],
                b.yaw_deg,
                a.platform.mount_pitch
            );
        }
    }
    if holds.first().is_none_or(|b| b.worst == 0) {
        crate::output::check_failed(format!(
            "{}: no hold of the {n} tried keeps a dual grasp over the whole sway",
            a.mesh.display()
        ));
        return Ok(Outcome::CheckFailed);
    }
    Ok(Outcome::Success)
}
