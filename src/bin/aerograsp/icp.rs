//! `aerograsp icp`: register two PLY point clouds (source onto target) with
//! the paper's gated point-to-plane ICP and print the pose
//! (`target_from_source`) and the statistics.

use std::path::{Path, PathBuf};
use std::time::Instant;

use aerograsp::perception::cloud::{estimate_normals, PointCloud};
use aerograsp::perception::cloud_io::read_ply;
use aerograsp::perception::icp::{register, IcpParams, IcpTarget};
use anyhow::{bail, Context};
use nalgebra::{Isometry3, Point3, Quaternion, Translation3, UnitQuaternion};
use serde_json::json;

use crate::output::{print_json, warn};
use crate::Outcome;

#[derive(clap::Args)]
pub struct Args {
    /// The cloud to move (PLY: x y z [nx ny nz] [red green blue]).
    source: PathBuf,
    /// The cloud to align to (PLY); normals are computed when it has none.
    target: PathBuf,
    /// Initial target_from_source pose: x,y,z,qx,qy,qz,qw (metres; unit quaternion).
    #[arg(long, allow_hyphen_values = true)]
    init: Option<String>,
    /// Distance gate (eq. 1) at the first iteration, metres.
    #[arg(long, default_value_t = 0.015)]
    max_distance: f64,
    /// Floor of the shrinking distance gate, metres.
    #[arg(long, default_value_t = 0.005)]
    min_distance: f64,
    /// Factor applied to the distance gate after each iteration (1 = fixed).
    #[arg(long, default_value_t = 0.7)]
    shrink: f64,
    /// Normal gate (eq. 2): least cosine of the angle between normals (off if absent).
    #[arg(long, allow_hyphen_values = true)]
    normal_cos: Option<f64>,
    /// Colour gate (eq. 3): largest |dR|+|dG|+|dB|, channels in 0..1 (off if absent).
    #[arg(long)]
    color_l1: Option<f64>,
    /// Iteration cap.
    #[arg(long, default_value_t = 50)]
    max_iterations: usize,
    /// Neighbours for normal estimation when a cloud has no normals.
    #[arg(long, default_value_t = 10)]
    normal_k: usize,
    /// Find correspondences with a closest-point grid of this voxel size (metres)
    /// over the target instead of the exact cell index (prepare once, fast iterations).
    #[arg(long)]
    grid_voxel: Option<f64>,
    /// Run the registration (with its preparation) this many times and report the median time.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Print one JSON object on stdout.
    #[arg(long)]
    json: bool,
}

struct Loaded {
    cloud: PointCloud,
    nan_dropped: usize,
    had_normals: bool,
}

fn load(path: &Path) -> anyhow::Result<Loaded> {
    let mut cloud = read_ply(path)?;
    let nan_dropped = cloud.drop_non_finite();
    if cloud.is_empty() {
        bail!(
            "{}: empty point cloud{}",
            path.display(),
            if nan_dropped > 0 {
                format!(" (all {nan_dropped} points have NaN or infinite values)")
            } else {
                String::new()
            }
        );
    }
    let had_normals = cloud.normals.is_some();
    Ok(Loaded {
        cloud,
        nan_dropped,
        had_normals,
    })
}

fn parse_init(s: &str) -> anyhow::Result<Isometry3<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("--init '{s}': expected 7 numbers x,y,z,qx,qy,qz,qw"))?;
    if v.len() != 7 || v.iter().any(|x| !x.is_finite()) {
        bail!("--init '{s}': expected 7 finite numbers x,y,z,qx,qy,qz,qw");
    }
    let q = Quaternion::new(v[6], v[3], v[4], v[5]);
    let norm = q.norm();
    if (norm - 1.0).abs() > 1e-3 {
        bail!("--init '{s}': quaternion (qx,qy,qz,qw) has norm {norm}, expected 1");
    }
    Ok(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(q),
    ))
}

pub fn run(a: Args) -> anyhow::Result<Outcome> {
    let init = match &a.init {
        Some(s) => parse_init(s)?,
        None => Isometry3::identity(),
    };
    if a.repeat == 0 {
        bail!("--repeat must be at least 1");
    }
    let t0 = Instant::now();
    let src = load(&a.source)?;
    let tgt = load(&a.target)?;
    let read_s = t0.elapsed().as_secs_f64();
    let params = IcpParams {
        max_distance: a.max_distance,
        min_distance: a.min_distance,
        distance_shrink: a.shrink,
        normal_cos: a.normal_cos,
        // Computed normals face the origin, file normals may face outward:
        // compare signs only when both files carried normals.
        normals_oriented: src.had_normals && tgt.had_normals,
        color_l1: a.color_l1,
        max_iterations: a.max_iterations,
        ..IcpParams::default()
    };
    let Timed {
        result: r,
        reg_s,
        prep_s,
        register_s,
        voxel: prepared_voxel,
    } = timed(&a, &src, &tgt, &params, &init)?;
    for (what, l) in [("source", &src), ("target", &tgt)] {
        if l.nan_dropped > 0 && !a.json {
            warn(&format!(
                "{what}: dropped {} points with NaN or infinite values",
                l.nan_dropped
            ));
        }
    }
    if !r.converged && !a.json {
        warn(&format!("did not converge in {} iterations", r.iterations));
    }
    let p = r.target_from_source;
    let q = p.rotation.coords; // (x, y, z, w)
    let m = p.to_homogeneous();
    let matrix: Vec<Vec<f64>> = (0..4)
        .map(|i| (0..4).map(|j| m[(i, j)]).collect())
        .collect();
    let cov: Vec<Vec<f64>> = (0..6)
        .map(|i| (0..6).map(|j| r.covariance[(i, j)]).collect())
        .collect();
    if a.json {
        print_json(&json!({
            "source": a.source.display().to_string(),
            "target": a.target.display().to_string(),
            "source_points": src.cloud.len(),
            "target_points": tgt.cloud.len(),
            "source_nan_dropped": src.nan_dropped,
            "target_nan_dropped": tgt.nan_dropped,
            "source_normals_computed": params.normal_cos.is_some() && !src.had_normals,
            "target_normals_computed": !tgt.had_normals,
            "translation": [p.translation.x, p.translation.y, p.translation.z],
            "quaternion_xyzw": [q.x, q.y, q.z, q.w],
            "target_from_source": matrix,
            "iterations": r.iterations,
            "converged": r.converged,
            "inliers": r.inliers,
            "fitness": r.fitness,
            "inlier_rmse_m": r.inlier_rmse,
            "plane_rmse_m": r.plane_rmse,
            "final_max_distance_m": r.final_max_distance,
            "rejected": r.rejected,
            "covariance_txyz_rxyz": cov,
            "params": params,
            "correspondences": if a.grid_voxel.is_some() { "grid" } else { "cell-index" },
            "grid_voxel_m": prepared_voxel,
            "repeat": a.repeat,
            "read_s": read_s,
            "prep_s": prep_s,
            "register_s": register_s,
            "seconds": reg_s,
        }))?;
    } else {
        outln!(
            "target_from_source: t = [{:.6}, {:.6}, {:.6}] m, q (x,y,z,w) = [{:.6}, {:.6}, {:.6}, {:.6}]",
            p.translation.x, p.translation.y, p.translation.z, q.x, q.y, q.z, q.w
        );
        outln!(
            "{} iterations ({}), {} inliers of {} (fitness {:.3}), inlier RMSE {:.3} mm, rejected: distance {}, normal {}, colour {}",
            r.iterations,
            if r.converged { "converged" } else { "not converged" },
            r.inliers,
            src.cloud.len(),
            r.fitness,
            r.inlier_rmse * 1e3,
            r.rejected.distance,
            r.rejected.normal,
            r.rejected.color
        );
        outln!(
            "time: {:.2} ms per registration ({:.2} ms preparation, {:.2} ms registering), {:.1} ms reading",
            reg_s * 1e3,
            prep_s * 1e3,
            register_s * 1e3,
            read_s * 1e3
        );
    }
    Ok(Outcome::Success)
}

/// The last of `--repeat` registrations, with the median times (the whole,
/// its preparation, and the registration against the prepared target) and
/// the grid's voxel.
struct Timed {
    result: aerograsp::perception::icp::IcpResult,
    reg_s: f64,
    prep_s: f64,
    register_s: f64,
    voxel: Option<f64>,
}

/// `--repeat` registrations of `src` onto `tgt`, each preparing its own
/// normals and search structure as a single shot would.
fn timed(
    a: &Args,
    src: &Loaded,
    tgt: &Loaded,
    params: &IcpParams,
    init: &Isometry3<f64>,
) -> anyhow::Result<Timed> {
    let viewpoint = Point3::origin();
    let mut times = Vec::with_capacity(a.repeat);
    let mut prep_times = Vec::with_capacity(a.repeat);
    let mut register_times = Vec::with_capacity(a.repeat);
    let mut result = None;
    let mut prepared_voxel = None;
    for _ in 0..a.repeat {
        let t1 = Instant::now();
        let mut source = src.cloud.clone();
        if params.normal_cos.is_some() && source.normals.is_none() {
            estimate_normals(&mut source, a.normal_k, &viewpoint)
                .with_context(|| format!("{}", a.source.display()))?;
        }
        let mut target = tgt.cloud.clone();
        if target.normals.is_none() {
            estimate_normals(&mut target, a.normal_k, &viewpoint)
                .with_context(|| format!("{}", a.target.display()))?;
        }
        let prepared = match a.grid_voxel {
            Some(v) => IcpTarget::with_grid(target, v, a.max_distance),
            None => IcpTarget::new(target),
        }
        .with_context(|| format!("{}", a.target.display()))?;
        let t2 = Instant::now();
        let r = register(&source, &prepared, init, params).with_context(|| {
            format!(
                "registering {} onto {}",
                a.source.display(),
                a.target.display()
            )
        })?;
        times.push(t1.elapsed().as_secs_f64());
        prep_times.push((t2 - t1).as_secs_f64());
        register_times.push(t2.elapsed().as_secs_f64());
        prepared_voxel = prepared.grid().map(|g| g.voxel());
        result = Some(r);
    }
    let Some(r) = result else {
        bail!("no registration ran");
    };
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    Ok(Timed {
        result: r,
        reg_s: median(&mut times),
        prep_s: median(&mut prep_times),
        register_s: median(&mut register_times),
        voxel: prepared_voxel,
    })
}
