//! `aerograsp rank`: feasible dual-arm grasps at an object pose, ranked.

use std::path::PathBuf;

use crate::common::{object_from_mesh, PlatformArgs};
use aerograsp::contact::ContactSet;
use aerograsp::grasp_db;
use aerograsp::kinematics;
use aerograsp::mesh::{self, Mesh};
use aerograsp::planner::DualGrasp;
use anyhow::{bail, Context};
use nalgebra::{Isometry3, Point3, Vector3};
use serde_json::{json, Value};

use crate::output::print_json;
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    /// A contact database (.agdb); it carries its mesh.
    #[arg(long, required_unless_present = "mesh")]
    db: Option<PathBuf>,
    /// The object mesh; its database is loaded from (or generated into) --db-dir.
    #[arg(long)]
    mesh: Option<PathBuf>,
    /// Object pose in the UAV body frame: x,y,z,qx,qy,qz,qw (m, ROS quaternion order).
    #[arg(long, allow_hyphen_values = true)]
    object_pose: String,
    #[command(flatten)]
    platform: PlatformArgs,
    /// Object mass in kg (for the grip force and arm loads).
    #[arg(long)]
    mass: Option<f64>,
    /// Number of dual grasps to print.
    #[arg(long, default_value_t = 10)]
    top: usize,
    /// Score only this many collision-free pairs, the most promising by the
    /// weaker gripper's own Q1 and balance (the mission's plans use 60);
    /// 0 ranks every pair, exactly (a bound skips those below the top list).
    #[arg(long, default_value_t = 0)]
    quality_pool: usize,
    /// Check every candidate for feasibility, for the counts. By default a
    /// 6-DoF arm's candidates are checked best first and the check stops
    /// once its pool of pairing candidates is full (the same grasps).
    #[arg(long)]
    count_feasible: bool,
    /// Grid spacing (m) of the database (with --mesh; checked with --db).
    #[arg(long)]
    resolution: Option<f64>,
    /// Units of --mesh.
    #[arg(long, value_enum, default_value_t = crate::common::UnitsArg::M)]
    units: crate::common::UnitsArg,
    /// Folder of cached databases (with --mesh).
    #[arg(long, default_value = "grasp-db")]
    db_dir: PathBuf,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

fn pose_json(p: &Isometry3<f64>) -> Value {
    json!(kinematics::pose_to_xyz_quat(p).to_vec())
}

fn vec_json(v: &Vector3<f64>) -> Value {
    json!([v.x, v.y, v.z])
}

/// The object of `--db` (with its mesh, checked against `--mesh` and
/// `--resolution` when given) or of `--mesh` (its database from the cache).
fn load_object(a: &Args) -> anyhow::Result<(Mesh, ContactSet, PathBuf)> {
    Ok(match (&a.db, &a.mesh) {
        (Some(db), mesh_path) => {
            let (key, payload) = grasp_db::read(db)?;
            if let Some(r) = a.resolution {
                if r != key.params.resolution {
                    bail!(
                        "{}: database was generated at resolution {} m, not {r} m",
                        db.display(),
                        key.params.resolution
                    );
                }
            }
            let m = payload.mesh();
            if let Some(mp) = mesh_path {
                let (given, _) = mesh::load(mp, a.units.into())?;
                if given.content_hash() != key.mesh_hash {
                    bail!(
                        "{}: database belongs to another mesh than {} (hash {} vs {})",
                        db.display(),
                        mp.display(),
                        &key.mesh_hash.to_hex()[..16],
                        &given.content_hash().to_hex()[..16]
                    );
                }
            }
            (m, payload.contacts, db.clone())
        }
        (None, Some(mp)) => {
            let o = object_from_mesh(mp, a.units.into(), a.resolution.unwrap_or(0.005), &a.db_dir)?;
            (o.mesh, o.contacts, o.db)
        }
        (None, None) => bail!("give --db FILE or --mesh MESH"),
    })
}

/// One ranked dual grasp as `rank --json` prints it (body frame).
fn grasp_json(d: &DualGrasp, body_from_object: &Isometry3<f64>, mass: Option<f64>) -> Value {
    let g = 9.81;
    let arms: Vec<Value> = d
        .arms
        .iter()
        .map(|ag| {
            let contacts: Vec<Value> = ag
                .contacts
                .iter()
                .map(|ct| {
                    json!({
                        "point_in_body": vec_json(&(body_from_object * Point3::from(ct.point)).coords),
                        "normal_in_body": vec_json(&(body_from_object.rotation * ct.normal_in)),
                    })
                })
                .collect();
            json!({
                "arm": if ag.arm == 0 { "left" } else { "right" },
                "candidate": ag.candidate,
                "width": ag.width,
                "roll": ag.roll,
                "contacts": contacts,
                "body_from_tool": pose_json(&(body_from_object * ag.object_from_tool)),
                "joints": ag.joints,
                "approach_joints": ag.approach_joints,
                "single_epsilon": ag.single_epsilon,
                "jaw_tolerance": ag.jaw_tolerance,
            })
        })
        .collect();
    let (share, balance) = d.load_share;
    let grip = mass.map(|m| {
        if d.quality.gravity_margin > 0.0 {
            m * g / d.quality.gravity_margin
        } else {
            f64::INFINITY
        }
    });
    json!({
        "rank": d.rank,
        "score": d.score,
        "force_closure": d.quality.force_closure,
        "epsilon": d.quality.epsilon,
        "gravity_margin": d.quality.gravity_margin,
        "balance": balance,
        "load_share_right": share,
        "grip_force_n": grip,
        "arm_loads_n": mass.map(|m| [m * g * (1.0 - share), m * g * share]),
        "arms": arms,
    })
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let t0 = std::time::Instant::now();
    let (v7, body_from_object) = parse_object_pose(&a.object_pose)?;
    if let Some(m) = a.mass {
        if !(m.is_finite() && m > 0.0) {
            bail!("--mass {m}: must be a positive number of kilograms");
        }
    }
    let mut planner = a.platform.planner()?;
    planner.options.quality_pool = a.quality_pool;
    planner.options.count_every_feasible = a.count_feasible;

    // The object: database (with its mesh) and mesh.
    let (object_mesh, contacts, db_path) = load_object(&a)?;

    let t_obj = std::time::Instant::now();
    let object = planner.object_model(&object_mesh, &contacts)?;
    let candidates_s = t_obj.elapsed().as_secs_f64();
    let (grasps, mut stats) = planner.plan(&object, &body_from_object, a.top);
    stats.candidates_s = candidates_s;

    let com_object = Point3::from(object.contact_model.center);
    let com_body = body_from_object * com_object;
    let rows: Vec<Value> = grasps
        .iter()
        .map(|d| grasp_json(d, &body_from_object, a.mass))
        .collect();
    let cm = &object.contact_model;
    let mounts: Vec<Value> = (0..2)
        .map(|i| {
            json!({
                "arm": if i == 0 { "left" } else { "right" },
                "body_from_base": pose_json(&planner.platform.body_from_base[i]),
            })
        })
        .collect();
    let out = json!({
        "db": db_path.display().to_string(),
        "arms": a.platform.arms,
        "object_pose": v7.to_vec(),
        "contact_model": {
            "friction": cm.mu,
            "cone_edges": cm.edges,
            "torsion": cm.torsion,
            "torque_scale": cm.torque_scale,
            "center_of_mass_in_object": [com_object.x, com_object.y, com_object.z],
            "center_of_mass_in_body": [com_body.x, com_body.y, com_body.z],
            "wrenches": "[f; ((p - c) x f +- torsion n) / torque_scale], unit normal force, L1 hull",
        },
        "gripper": &planner.gripper,
        "planner": &planner.options,
        "mounts": mounts,
        "counts": {
            "candidates": stats.candidates,
            "checked_candidates": stats.checked_candidates,
            "feasible_left": stats.feasible_left,
            "feasible_right": stats.feasible_right,
            "pairs": stats.pairs,
            "collision_free_pairs": stats.collision_free_pairs,
            "force_closure_pairs": stats.force_closure_pairs,
            "quality_evaluations": stats.quality_evaluations,
            "bounded_out": stats.bounded_out,
            "rejected": &stats.rejected,
        },
        "seconds": {
            "candidates": stats.candidates_s,
            "feasibility": stats.feasibility_s,
            "quality": stats.quality_s,
            "total": t0.elapsed().as_secs_f64(),
            "us_per_feasibility_check": 1e6 * stats.feasibility_s * rayon::current_num_threads() as f64 / stats.feasibility_checks.max(1) as f64,
            "us_per_quality": 1e6 * stats.quality_s * rayon::current_num_threads() as f64 / stats.quality_evaluations.max(1) as f64,
            "us_per_collision_free_pair": 1e6 * stats.quality_s * rayon::current_num_threads() as f64 / stats.collision_free_pairs.max(1) as f64,
        },
        "grasps": rows,
    });
    if a.json {
        print_json(&out)?;
    } else {
        print_table(&stats, &grasps, a.quality_pool)?;
    }
    if grasps.is_empty() {
        let why: Vec<String> = stats
            .rejected
            .iter()
            .map(|(k, v)| format!("{k} {v}"))
            .collect();
        crate::output::check_failed(format!(
            "no feasible dual grasp at this object pose ({} candidates, {} checked; {} left and {} right feasible; refused: {})",
            stats.candidates,
            stats.checked_candidates,
            stats.feasible_left,
            stats.feasible_right,
            why.join(", ")
        ));
        return Ok(Outcome::CheckFailed);
    }
    Ok(Outcome::Success)
}

/// The human-readable summary line and table.
fn print_table(
    stats: &aerograsp::planner::PlanStats,
    grasps: &[DualGrasp],
    quality_pool: usize,
) -> std::io::Result<()> {
    outln!(
        "{} candidates, {} checked; feasible left {}, right {}; {} pairs, {} collision-free; \
         {} scored exactly, {} force closure, {} {}",
        stats.candidates,
        stats.checked_candidates,
        stats.feasible_left,
        stats.feasible_right,
        stats.pairs,
        stats.collision_free_pairs,
        stats.quality_evaluations,
        stats.force_closure_pairs,
        stats.bounded_out,
        if quality_pool == 0 {
            "certainly below the top list"
        } else {
            "outside the pool"
        }
    );
    outln!("rank  score   epsilon  g-margin balance  widths (m)");
    for d in grasps {
        outln!(
            "{:>4}  {:.3}  {:.4}   {:.3}    {:.2}     {:.3} / {:.3}",
            d.rank,
            d.score,
            d.quality.epsilon,
            d.quality.gravity_margin,
            d.load_share.1,
            d.arms[0].width,
            d.arms[1].width
        );
    }
    Ok(())
}

/// `--object-pose X,Y,Z,QX,QY,QZ,QW`: its numbers and the pose.
fn parse_object_pose(s: &str) -> anyhow::Result<([f64; 7], Isometry3<f64>)> {
    let values: Vec<f64> = s
        .split(',')
        .map(|s| s.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--object-pose '{}': not 7 numbers", s))?;
    let Ok(v7) = <[f64; 7]>::try_from(values.as_slice()) else {
        bail!("--object-pose '{}': needs 7 numbers x,y,z,qx,qy,qz,qw", s);
    };
    let body_from_object = kinematics::pose_from_xyz_quat(v7).context("--object-pose")?;
    Ok((v7, body_from_object))
}
