//! `aerograsp arm info|fk|ik|reach`: arm models, forward and inverse
//! kinematics, dual-arm reachability. Parses, calls `aerograsp::kinematics`,
//! prints. A non-converged IK exits 1 (the work ran, the check failed).

use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

use aerograsp::kinematics::{
    self, dh, model_file, platform::DualArm, Chain, IkOptions, IkSolver, Task,
};
use anyhow::{anyhow, bail, Context};
use clap::Subcommand;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde_json::json;

use crate::output::{print_json, progress_bar};
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(clap::Args)]
struct Common {
    /// Arm model: 4dof, 6dof (built-in) or a model file (.dh.json / .urdf).
    #[arg(long, default_value = "4dof")]
    arm: String,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Subcommand)]
enum Cmd {
    /// Joints, limits, links and home pose of an arm model.
    Info {
        #[command(flatten)]
        c: Common,
        /// Print the standard DH table derived from the model, in the
        /// `models/*.dh.json` format, instead of the summary.
        #[arg(long)]
        derive_dh: bool,
    },
    /// Forward kinematics: the tool pose (x,y,z,qx,qy,qz,qw) for given joints.
    Fk {
        #[command(flatten)]
        c: Common,
        /// Joint values q1,q2,... (radians; degrees with --deg).
        #[arg(long, allow_hyphen_values = true)]
        joints: String,
        /// Joint values are in degrees.
        #[arg(long)]
        deg: bool,
        /// Print every link frame too.
        #[arg(long)]
        all: bool,
    },
    /// Inverse kinematics (damped least squares, paper eqs. 7-9).
    Ik {
        #[command(flatten)]
        c: Common,
        /// Target tool pose x,y,z,qx,qy,qz,qw (base frame, quaternion in ROS order).
        #[arg(
            long,
            allow_hyphen_values = true,
            required_unless_present = "targets_csv"
        )]
        target: Option<String>,
        /// Task: pose (6-D), position (3-D), direction (position + approach axis, 5-D).
        #[arg(long, default_value = "pose")]
        task: String,
        /// Start joints q1,q2,... (radians); default: the model's home.
        #[arg(long, allow_hyphen_values = true)]
        seed: Option<String>,
        /// Random restarts after the first start fails.
        #[arg(long, default_value_t = 50)]
        restarts: usize,
        /// Iterations per start.
        #[arg(long, default_value_t = 100)]
        max_iter: usize,
        /// Batch mode: solve every target of a peer-format CSV
        /// (q1..qn witness joints, then r11,r12,r13,tx,...,r33,tz) from home.
        #[arg(long)]
        targets_csv: Option<PathBuf>,
        /// Batch mode: use only the first K targets.
        #[arg(long)]
        limit: Option<usize>,
        /// Batch mode: append one peer-format JSON record to this .jsonl file.
        #[arg(long)]
        record: Option<PathBuf>,
    },
    /// Dual-arm reachability (paper figure 2a): sampled workspace volume.
    Reach {
        #[command(flatten)]
        c: Common,
        /// Draw side (x-z) and top (x-y) views to this PNG.
        #[arg(long)]
        plot: Option<PathBuf>,
        /// Random joint samples per arm.
        #[arg(long, default_value_t = 100_000)]
        samples: usize,
        /// Voxel edge for the volume (m).
        #[arg(long, default_value_t = 0.02)]
        voxel: f64,
        /// Sampling seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Both arm mounts pitched forward by this much (deg; a scenario's
        /// arms.mount_pitch_deg).
        #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
        mount_pitch: f64,
    },
}

fn parse_list(s: &str, what: &str) -> anyhow::Result<Vec<f64>> {
    s.split(',')
        .map(|t| {
            let t = t.trim();
            let v: f64 = t
                .parse()
                .map_err(|_| anyhow!("{what}: {t:?} is not a number"))?;
            if !v.is_finite() {
                bail!("{what}: {t:?} is not finite");
            }
            Ok(v)
        })
        .collect()
}

fn pose_json(p: &Isometry3<f64>) -> serde_json::Value {
    let v = kinematics::pose_to_xyz_quat(p);
    json!({"xyz": [v[0], v[1], v[2]], "quat_xyzw": [v[3], v[4], v[5], v[6]]})
}

fn pose_text(p: &Isometry3<f64>) -> String {
    let v = kinematics::pose_to_xyz_quat(p);
    format!(
        "{:.6},{:.6},{:.6},{:.9},{:.9},{:.9},{:.9}",
        v[0], v[1], v[2], v[3], v[4], v[5], v[6]
    )
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    match a.cmd {
        Cmd::Info { c, derive_dh } => info(&c, derive_dh),
        Cmd::Fk {
            c,
            joints,
            deg,
            all,
        } => fk(&c, &joints, deg, all),
        Cmd::Ik {
            c,
            target,
            task,
            seed,
            restarts,
            max_iter,
            targets_csv,
            limit,
            record,
        } => {
            let task = Task::from_name(&task)
                .ok_or_else(|| anyhow!("--task: {task:?} is not pose, position or direction"))?;
            let opts = IkOptions {
                task,
                restarts,
                max_iterations: max_iter,
                ..IkOptions::default()
            };
            match (targets_csv, target) {
                (Some(csv), _) => ik_batch(&c, &csv, limit, record, &opts),
                (None, Some(t)) => ik_one(&c, &t, seed.as_deref(), &opts),
                (None, None) => bail!("--target or --targets-csv is required"),
            }
        }
        Cmd::Reach {
            c,
            plot,
            samples,
            voxel,
            seed,
            mount_pitch,
        } => reach(&c, plot, samples, voxel, seed, mount_pitch),
    }
}

fn load(c: &Common) -> anyhow::Result<Chain> {
    Ok(model_file::load_arm(&c.arm)?)
}

fn info(c: &Common, derive_dh: bool) -> anyhow::Result<Outcome> {
    let chain = load(c)?;
    if derive_dh {
        let m = dh::derive_standard_dh(&chain)?;
        outln!("{}", m.to_json_string());
        return Ok(Outcome::Success);
    }
    let home = chain.fk(&chain.q_home);
    let joints: Vec<serde_json::Value> = chain
        .joints()
        .map(|l| {
            let (lo, hi) = l.limits.unwrap_or((f64::NEG_INFINITY, f64::INFINITY));
            json!({"name": l.joint_name, "link": l.name,
                   "type": match l.joint { kinematics::JointKind::Prismatic { .. } => "prismatic", _ => "revolute" },
                   "lower": if lo.is_finite() { json!(lo) } else { json!(null) },
                   "upper": if hi.is_finite() { json!(hi) } else { json!(null) }})
        })
        .collect();
    if c.json {
        print_json(&json!({
            "arm": c.arm, "name": chain.name, "dof": chain.dof(),
            "links": chain.links.iter().map(|l| l.name.clone()).collect::<Vec<_>>(),
            "joints": joints, "q_home": chain.q_home, "home_tool_pose": pose_json(&home),
        }))?;
    } else {
        outln!(
            "{} ({}): {} joints, {} links",
            chain.name,
            c.arm,
            chain.dof(),
            chain.links.len()
        );
        for l in chain.joints() {
            match l.limits {
                Some((lo, hi)) => outln!(
                    "  {:4} -> {:20} [{:8.2}, {:8.2}] deg",
                    l.joint_name,
                    l.name,
                    lo.to_degrees(),
                    hi.to_degrees()
                ),
                None => outln!("  {:4} -> {:20} unlimited", l.joint_name, l.name),
            }
        }
        outln!("home tool pose: {}", pose_text(&home));
    }
    Ok(Outcome::Success)
}

fn fk(c: &Common, joints: &str, deg: bool, all: bool) -> anyhow::Result<Outcome> {
    let chain = load(c)?;
    let mut q = parse_list(joints, "--joints")?;
    if deg {
        q.iter_mut().for_each(|v| *v = v.to_radians());
    }
    chain.check_joints(&q)?;
    let frames = chain.fk_all(&q);
    let tool = chain.fk(&q);
    if c.json {
        let mut v = json!({"arm": c.arm, "joints": q, "tool": pose_json(&tool)});
        if all {
            v["links"] = chain
                .links
                .iter()
                .zip(&frames)
                .map(|(l, f)| json!({"link": l.name, "pose": pose_json(f)}))
                .collect();
        }
        print_json(&v)?;
    } else {
        if all {
            for (l, f) in chain.links.iter().zip(&frames) {
                outln!("{:20} {}", l.name, pose_text(f));
            }
        }
        outln!("tool {}", pose_text(&tool));
    }
    Ok(Outcome::Success)
}

fn ik_one(
    c: &Common,
    target: &str,
    seed: Option<&str>,
    opts: &IkOptions,
) -> anyhow::Result<Outcome> {
    let chain = load(c)?;
    let v = parse_list(target, "--target")?;
    let v: [f64; 7] = v.try_into().map_err(|v: Vec<f64>| {
        anyhow!(
            "--target: expected 7 values x,y,z,qx,qy,qz,qw, got {}",
            v.len()
        )
    })?;
    let target = kinematics::pose_from_xyz_quat(v).context("--target")?;
    let seed = match seed {
        Some(s) => parse_list(s, "--seed")?,
        None => chain.q_home.clone(),
    };
    chain.check_joints(&seed).context("--seed")?;
    let t0 = Instant::now();
    let sol = IkSolver::new(&chain).solve(&target, &seed, opts)?;
    let us = t0.elapsed().as_secs_f64() * 1e6;
    if c.json {
        print_json(&json!({
            "arm": c.arm, "task": opts.task.name(), "joints": sol.joints,
            "position_error_m": sol.position_error, "rotation_error_rad": sol.rotation_error,
            "iterations": sol.iterations, "starts": sol.starts, "converged": sol.converged,
            "tool": pose_json(&chain.fk(&sol.joints)), "micros": us,
        }))?;
    } else {
        let q: Vec<String> = sol.joints.iter().map(|v| format!("{v:.6}")).collect();
        outln!("joints {}", q.join(","));
        outln!(
            "residual {:.3e} m, {:.3e} rad; {} iterations, {} starts; converged {}",
            sol.position_error,
            sol.rotation_error,
            sol.iterations,
            sol.starts,
            sol.converged
        );
    }
    Ok(if sol.converged {
        Outcome::Success
    } else {
        Outcome::CheckFailed
    })
}

/// Read a peer-format target CSV: witness joints, then a 3x4 pose.
fn read_targets(path: &PathBuf, n: usize) -> anyhow::Result<Vec<(Vec<f64>, Isometry3<f64>)>> {
    let text = std::fs::read_to_string(path).with_context(|| format!("{}", path.display()))?;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        if line.trim().is_empty() {
            continue;
        }
        let v = parse_list(line, &format!("{} line {}", path.display(), i + 1))?;
        if v.len() != n + 12 {
            bail!(
                "{} line {}: expected {} values, got {}",
                path.display(),
                i + 1,
                n + 12,
                v.len()
            );
        }
        let r = Matrix3::new(
            v[n],
            v[n + 1],
            v[n + 2],
            v[n + 4],
            v[n + 5],
            v[n + 6],
            v[n + 8],
            v[n + 9],
            v[n + 10],
        );
        let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix(&r));
        let t = Translation3::new(v[n + 3], v[n + 7], v[n + 11]);
        out.push((v[..n].to_vec(), Isometry3::from_parts(t, rot)));
    }
    Ok(out)
}

/// Independent success test of an answer (FK again, limits, tolerances).
pub fn check_answer(chain: &Chain, q: &[f64], target: &Isometry3<f64>, task: Task) -> bool {
    if chain.check_joints(q).is_err() {
        return false;
    }
    let p = chain.fk(q);
    let dp = (target.translation.vector - p.translation.vector).norm();
    let dr = match task {
        Task::Position => 0.0,
        Task::Pose => (target.rotation * p.rotation.inverse()).angle(),
        Task::Direction => (target.rotation * Vector3::z()).angle(&(p.rotation * Vector3::z())),
    };
    dp < 1e-4 && dr < 1e-3
}

fn ik_batch(
    c: &Common,
    csv: &PathBuf,
    limit: Option<usize>,
    record: Option<PathBuf>,
    opts: &IkOptions,
) -> anyhow::Result<Outcome> {
    let chain = load(c)?;
    let mut targets = read_targets(csv, chain.dof())?;
    if let Some(k) = limit {
        targets.truncate(k);
    }
    let pb = progress_bar(targets.len() as u64, "ik");
    let mut solver = IkSolver::new(&chain);
    let home = chain.q_home.clone();
    let mut ok = 0usize;
    let mut iters = 0usize;
    let mut starts = 0usize;
    let t0 = Instant::now();
    let mut answers = Vec::with_capacity(targets.len());
    for (_, t) in &targets {
        let s = solver.solve(t, &home, opts)?;
        iters += s.iterations;
        starts += s.starts;
        answers.push(s.joints);
        pb.inc(1);
    }
    let secs = t0.elapsed().as_secs_f64();
    pb.finish_and_clear();
    for ((_, t), q) in targets.iter().zip(&answers) {
        ok += check_answer(&chain, q, t, opts.task) as usize;
    }
    let n = targets.len().max(1) as f64;
    let rec = json!({
        "bench": "ik",
        "impl": format!("rust aerograsp DLS ({} task, <= {} restarts)", opts.task.name(), opts.restarts),
        "case": format!("{}, {} targets", chain.name, targets.len()),
        "dof": chain.dof(), "targets": targets.len(), "threads": 1,
        "time_s": secs, "rate": n / secs, "unit": "solves/s",
        "us_per_solve": secs / n * 1e6,
        "success_rate": ok as f64 / n, "mean_iters": iters as f64 / n,
        "mean_searches": starts as f64 / n,
        "versions": {"aerograsp": env!("CARGO_PKG_VERSION")},
    });
    if let Some(path) = record {
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .with_context(|| format!("{}", path.display()))?;
        writeln!(f, "{}", serde_json::to_string(&rec)?)?;
    }
    if c.json {
        print_json(&rec)?;
    } else {
        outln!(
            "{}: {} targets, task {}: success {:.2} %, mean iterations {:.1}, mean starts {:.2}, {:.1} us/solve",
            chain.name,
            targets.len(),
            opts.task.name(),
            100.0 * ok as f64 / n,
            iters as f64 / n,
            starts as f64 / n,
            secs / n * 1e6
        );
    }
    Ok(Outcome::Success)
}

fn reach(
    c: &Common,
    plot: Option<PathBuf>,
    samples: usize,
    voxel: f64,
    seed: u64,
    mount_pitch: f64,
) -> anyhow::Result<Outcome> {
    if !(voxel.is_finite() && voxel > 1e-4) {
        bail!("--voxel must be a positive length in metres (> 1e-4)");
    }
    let chain = load(c)?;
    let platform = DualArm::hecatonquiros(chain).with_mount_pitch(mount_pitch);
    let r = platform.reach(samples, voxel, seed);
    if let Some(p) = &plot {
        draw_reach(p, &platform, &r).with_context(|| format!("{}", p.display()))?;
    }
    if c.json {
        print_json(&json!({
            "arm": c.arm, "samples_per_arm": r.samples, "refused_keep_out": r.refused,
            "voxel_m": r.voxel, "left_volume_m3": r.volume_m3[0], "right_volume_m3": r.volume_m3[1],
            "both_volume_m3": r.both_m3, "both_front_below_volume_m3": r.both_front_below_m3,
            "mount_left_in_body": kinematics::platform::LEFT_MOUNT_IN_BODY,
            "mount_right_in_body": kinematics::platform::RIGHT_MOUNT_IN_BODY,
            "mount_rotation": format!("Ry(-{mount_pitch} deg) Rx(180 deg)"),
            "keep_out_box_in_body": {"min": platform.keep_out_in_body.min.coords.as_slice(),
                                     "max": platform.keep_out_in_body.max.coords.as_slice()},
            "plot": plot.as_ref().map(|p| p.display().to_string()),
        }))?;
    } else {
        outln!(
            "reach ({} samples/arm, {} m voxels): left {:.4} m^3, right {:.4} m^3, both {:.4} m^3 (in front and below: {:.4} m^3); refused by keep-out: {} / {}",
            r.samples, r.voxel, r.volume_m3[0], r.volume_m3[1], r.both_m3, r.both_front_below_m3, r.refused[0], r.refused[1]
        );
    }
    Ok(Outcome::Success)
}

/// Side view (x right, z up) on the left half, top view (x right, y up) on
/// the right half; 0.1 m grid, body origin axes darker, keep-out box grey,
/// left arm blue, right arm red. No text (no fonts bundled).
fn draw_reach(
    path: &std::path::Path,
    p: &DualArm,
    r: &kinematics::platform::Reach,
) -> anyhow::Result<()> {
    let (w, h) = (1400u32, 700u32);
    let mut buf = vec![255u8; (w * h * 3) as usize];
    draw_reach_into(&mut buf, (w, h), p, r)?;
    crate::output::save_png(path, w, h, buf)
}

fn draw_reach_into(
    buf: &mut [u8],
    (w, h): (u32, u32),
    p: &DualArm,
    r: &kinematics::platform::Reach,
) -> anyhow::Result<()> {
    use plotters::prelude::*;
    let root = BitMapBackend::with_buffer(buf, (w, h)).into_drawing_area();
    let e = |e: plotters::drawing::DrawingAreaErrorKind<_>| anyhow!("plot: {e}");
    root.fill(&WHITE).map_err(e)?;
    let (lo, hi) = (-0.7f64, 0.7f64);
    let scale = (h as f64 - 20.0) / (hi - lo);
    let panels = root.split_horizontally(w / 2);
    for (k, area) in [panels.0, panels.1].iter().enumerate() {
        // k = 0: (x, z); k = 1: (x, y)
        let px = |a: f64, b: f64| -> (i32, i32) {
            (
                (10.0 + (a - lo) * scale) as i32,
                (10.0 + (hi - b) * scale) as i32,
            )
        };
        let grey = RGBColor(225, 225, 225);
        let mut g = lo;
        while g <= hi + 1e-9 {
            let style = if g.abs() < 1e-9 {
                BLACK.stroke_width(1)
            } else {
                grey.stroke_width(1)
            };
            area.draw(&PathElement::new(vec![px(g, lo), px(g, hi)], style))
                .map_err(e)?;
            area.draw(&PathElement::new(vec![px(lo, g), px(hi, g)], style))
                .map_err(e)?;
            g += 0.1;
        }
        let b = &p.keep_out_in_body;
        let (b1, b2) = if k == 0 {
            ((b.min.x, b.min.z), (b.max.x, b.max.z))
        } else {
            ((b.min.x, b.min.y), (b.max.x, b.max.y))
        };
        area.draw(&Rectangle::new(
            [px(b1.0, b2.1), px(b2.0, b1.1)],
            RGBColor(150, 150, 150).mix(0.4).filled(),
        ))
        .map_err(e)?;
        for (arm, col) in [(0usize, RGBColor(30, 80, 220)), (1, RGBColor(220, 40, 30))] {
            let c = col.mix(0.25);
            for q in &r.tool_in_body[arm] {
                let (a, bb) = if k == 0 { (q.x, q.z) } else { (q.x, q.y) };
                area.draw_pixel(px(a, bb), &c).map_err(e)?;
            }
            let base: Point3<f64> = p.body_from_base[arm] * Point3::origin();
            let (a, bb) = if k == 0 {
                (base.x, base.z)
            } else {
                (base.x, base.y)
            };
            area.draw(&Circle::new(px(a, bb), 5, col.filled()))
                .map_err(e)?;
        }
    }
    root.present().map_err(e)?;
    Ok(())
}
