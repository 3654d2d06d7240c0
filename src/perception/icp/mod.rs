//! Point-to-plane ICP on SE(3) with the paper's three correspondence gates
//! (section 3): point distance (eq. 1, with a shrinking schedule), cosine of
//! the angle between normals (eq. 2), colour L1 distance
//! `|R1-R2|+|G1-G2|+|B1-B2|` (eq. 3).
//!
//! Owns: correspondence search (the exact nearest neighbour within the
//! distance gate, from the target's cell index [`super::nn_cells`], in
//! parallel with rayon), the gates, Gauss-Newton steps, the
//! convergence test, the statistics and the pose covariance. Does not own:
//! where the clouds come from ([`super::cloud`], [`super::model`]) or the
//! filtering over time ([`super::ekf`]).
//!
//! Every iteration, for the current `target_from_source = (R, t)`, each
//! source point `p` is mapped to `p' = R p + t`, its nearest target point `q`
//! (normal `n`) is found, and the pair is rejected when
//! 1. `|p' - q| > d_k`, with `d_k = max(min_distance, max_distance * distance_shrink^k)`
//!    at iteration `k` (eq. 1);
//! 2. `cos(angle(R n_p, n)) < normal_cos` (eq. 2; with `normals_oriented =
//!    false` the absolute value of the cosine is used, for normals whose sign
//!    is unknown);
//! 3. `|r_p - r_q| + |g_p - g_q| + |b_p - b_q| > color_l1`, channels in
//!    `[0, 1]`, so the bound is in `[0, 3]` (eq. 3);
//! 4. (ours, optional) `n . (q - t) > 0`: the target point faces away from
//!    the source's origin (the camera, for a camera-frame crop), so it
//!    cannot be what the camera saw (`cull_back_faces`).
//!
//! Gates 2 and 3 are off when their bound is `None`. The inliers give the
//! point-to-plane residuals `r = n . (p' - q)`; one Gauss-Newton step solves
//! `H x = -g` for `x = (dt, dtheta)` and updates `R <- exp(dtheta) R`,
//! `t <- t + dt` (rotation about the source origin's image, so `dt` is the
//! translation error itself and the covariance reads directly in the
//! filter's coordinates). While `d_k` is above its floor, only every
//! `coarse_stride`-th source point (in Morton order: an even subsample)
//! takes part, which makes the first, coarse iterations cheap; all points
//! take part at the floor (the subsample keeps at least 100 points: on a
//! few dozen, the first steps can throw a small object's pose out of every
//! gate). With `ray_scale < 1` the nearest neighbour is found in a metric
//! that discounts distance along the line of sight (anisotropic
//! correspondences for a stereo camera's along-ray error). It stops once
//! `d_k` has reached its floor and either the step is below both
//! tolerances or the inlier count and RMSE have stopped changing
//! (`relative_change`), or after `max_iterations`.
//!
//! With `degenerate_ratio > 0` (ours, after Zhang, Kaess and Singh, ICRA
//! 2016) the steps are degeneracy-aware: a first pass finds the motions its
//! last linearisation cannot fix (small eigenvalues of the Hessian of the
//! twist about the inliers' centroid), and a second pass from `init` holds
//! them, as a turn about an axis or a slide along a direction, from the
//! first step on; see `solve_held`. The pose then stays at `init` (a
//! filter's prediction) along what the data does not see.
//!
//! The covariance is `sigma^2 H^-1` at the last linearisation, with
//! `sigma^2 = sum r^2 / (inliers - 6)`, in the order
//! `(tx, ty, tz, rx, ry, rz)` of the perturbation
//! `target_from_source_true = (exp(dtheta) R, t + dt)`. Statistics
//! (inliers, fitness, RMSE, gate counts) are those of the last linearisation.

use nalgebra::{Isometry3, Matrix3, Matrix6, Translation3, UnitQuaternion, Vector3, Vector6};

use super::cloud::{to_f64, PointCloud};
use super::nn_cells::CellIndex;
use super::nn_grid::ClosestPointGrid;

mod matcher;
mod params;
use matcher::Matcher;
mod solve;
mod target;
pub use params::*;
pub use solve::*;
pub use target::*;

/// Correspondences rejected by each gate at the last iteration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct GateCounts {
    /// Rejected by the point distance (eq. 1).
    pub distance: usize,
    /// Rejected by the normal angle (eq. 2).
    pub normal: usize,
    /// Rejected by the colour distance (eq. 3).
    pub color: usize,
    /// Rejected because the target point faces away from the source origin.
    pub backface: usize,
}

/// The outcome of [`register`].
#[derive(Debug, Clone, PartialEq)]
pub struct IcpResult {
    /// The estimated pose mapping source points into the target frame.
    pub target_from_source: Isometry3<f64>,
    /// Gauss-Newton steps taken.
    pub iterations: usize,
    /// Whether the step tolerances were met before the iteration cap.
    pub converged: bool,
    /// Correspondences that passed all gates.
    pub inliers: usize,
    /// `inliers / source points`.
    pub fitness: f64,
    /// Root mean square point-to-point distance of the inliers, metres (as Open3D).
    pub inlier_rmse: f64,
    /// Root mean square point-to-plane residual of the inliers, metres.
    pub plane_rmse: f64,
    /// `sigma^2 H^-1`, order `(tx, ty, tz, rx, ry, rz)` (see the module doc).
    pub covariance: Matrix6<f64>,
    /// Distance gate at the last iteration, metres.
    pub final_max_distance: f64,
    /// What each gate rejected at the last iteration.
    pub rejected: GateCounts,
    /// The motions held at `init` (see `IcpParams::degenerate_ratio` and
    /// [`register_holding`]; empty when nothing was held).
    pub held: Vec<Held>,
    /// For each held motion, how well the last linearisation would have
    /// fixed it had it been free: `1 / (a^T H_y^-1 a)` over the largest
    /// eigenvalue of `H_y` (0 for a motion the data does not see at all;
    /// near `degenerate_ratio` for one that was just found).
    pub held_information: Vec<f64>,
    /// The motions the last linearisation does not fix, held or not:
    /// turns and slides (target frame) whose eigenvalue of the normalised
    /// Hessian is below `degenerate_ratio` (or [`OBSERVABILITY_RATIO`] when
    /// that is 0) of the largest. A flat target's in-plane slides and turn,
    /// a body of revolution's turn about its axis. What the geometry
    /// leaves to the seed, whether the registration held it or let noise
    /// move it.
    pub unobserved: Vec<Held>,
}

/// Registers `source` onto `target` by point-to-plane ICP, starting from
/// `init` (a `target_from_source` guess: the previous frame's pose or the
/// filter's prediction). See the module doc for the gates and the stop rule.
pub fn register(
    source: &PointCloud,
    target: &IcpTarget,
    init: &Isometry3<f64>,
    params: &IcpParams,
) -> Result<IcpResult, IcpError> {
    register_holding(source, target, init, params, &[])
}

/// [`register`] holding `hold` at `init` from the first step (one pass, no
/// search for other degenerate directions); with `hold` empty, exactly
/// [`register`]. A tracker hands back what the last frame held, so that a
/// direction near the threshold is held on every frame rather than on
/// some: a turn taken on a free frame could not be undone on a held one.
pub fn register_holding(
    source: &PointCloud,
    target: &IcpTarget,
    init: &Isometry3<f64>,
    params: &IcpParams,
    hold: &[Held],
) -> Result<IcpResult, IcpError> {
    // On a thread of rayon's pool (at once when called from one): each
    // step's parallel sums then start without waiting for a worker.
    rayon::scope(|_| register_in_pool(source, target, init, params, hold))
}

fn register_in_pool(
    source: &PointCloud,
    target: &IcpTarget,
    init: &Isometry3<f64>,
    params: &IcpParams,
    hold: &[Held],
) -> Result<IcpResult, IcpError> {
    source.validate()?;
    if source.is_empty() {
        return Err(IcpError::EmptySource);
    }
    check_params(params)?;
    check_finite(source, "source")?;
    // Work on a copy of the source in Morton (Z-curve) order of its points:
    // neighbouring queries then touch neighbouring memory in the tree or
    // grid, which matters more than anything else for speed on shuffled input.
    let sorted = permuted(source, &morton_order(&source.points));
    let source = &sorted;
    let m = Matcher::new(source, target, init, params)?;

    let all: Vec<u32> = (0..source.len() as u32).collect();
    // While the distance gate is still shrinking, iterate on every
    // `coarse_stride`-th point of the Morton-ordered source (a spatially
    // even subsample); at the gate's floor, on all of them.
    let coarse: Vec<u32> = all
        .iter()
        .copied()
        .step_by(coarse_step(params.coarse_stride, all.len()))
        .collect();
    // Degeneracy-aware: a first pass finds what its last linearisation
    // cannot fix; when it finds anything, a second pass from `init` holds
    // it from the first step (the first pass's coarse steps, taken before
    // the degeneracy showed, could have moved along it).
    let mut held: Option<Vec<Held>> = (!hold.is_empty()).then(|| hold.to_vec());
    let mut information = Vec::new();
    loop {
        let (p, found) = pass(
            &m,
            init,
            params,
            (&coarse, &all),
            held.as_deref(),
            &mut information,
        )?;
        if held.is_none() && !found.is_empty() {
            held = Some(found);
            continue;
        }
        return Ok(p.result(params, held, information));
    }
}

/// Where one pass of the iteration ended: the pose, the last step's sums,
/// its distance gate and the points it used.
struct Pass {
    rot: UnitQuaternion<f64>,
    t: Vector3<f64>,
    last: Acc,
    gate: f64,
    iterations: usize,
    converged: bool,
    last_used: usize,
}

/// One pass of the iteration from `init`, holding `held` (the coarse and
/// the full source orders in `orders`); also the motions its last
/// linearisation left unfixed. `information` is left as the last step's
/// held motions' information.
fn pass(
    m: &Matcher<'_>,
    init: &Isometry3<f64>,
    params: &IcpParams,
    orders: (&[u32], &[u32]),
    held: Option<&[Held]>,
    information: &mut Vec<f64>,
) -> Result<(Pass, Vec<Held>), IcpError> {
    let (coarse, all) = orders;
    let floor = params.min_distance.min(params.max_distance);
    let n_src = all.len();
    let mut p = Pass {
        rot: init.rotation,
        t: init.translation.vector,
        last: Acc::zero(),
        gate: params.max_distance,
        iterations: 0,
        converged: false,
        last_used: n_src,
    };
    let mut prev_gate = f64::NAN;
    let mut found: Vec<Held> = Vec::new();
    for k in 0..params.max_iterations.max(1) {
        let gate = (params.max_distance * params.distance_shrink.powi(k as i32))
            .max(params.min_distance.min(params.max_distance));
        p.gate = gate;
        let order = if gate > floor * (1.0 + 1e-12) {
            coarse
        } else {
            all
        };
        let acc = m.accumulate(order, &p.rot, &p.t, gate);
        if acc.n < 6 {
            return Err(IcpError::TooFewCorrespondences {
                iteration: k,
                inliers: acc.n,
            });
        }
        // Stall test (as Open3D's relative fitness / RMSE criteria): the
        // inlier set and its RMSE no longer change at the same gate.
        let last = &p.last;
        let stalled = k > 0
            && last.n > 0
            && (acc.n as f64 - last.n as f64).abs() <= params.relative_change * n_src as f64
            && ((acc.d2 / acc.n as f64).sqrt() - (last.d2 / last.n as f64).sqrt()).abs()
                <= params.relative_change * (last.d2 / last.n as f64).sqrt()
            && (gate - prev_gate).abs() <= 1e-12 * gate;
        prev_gate = gate;
        p.last = acc;
        p.last_used = order.len();
        p.iterations = k + 1;
        let h = unpack(&acc.h);
        let g = Vector6::from_column_slice(&acc.g);
        let x = match (params.degenerate_ratio > 0.0 || held.is_some())
            .then(|| {
                solve_held(
                    &h,
                    &g,
                    &acc,
                    params.degenerate_ratio,
                    params.hold_slides,
                    held,
                )
            })
            .flatten()
        {
            Some((x, f, info)) => {
                found = f;
                *information = info;
                x
            }
            None => {
                information.clear();
                solve(&h, &(-g))
            }
        };
        let dt = Vector3::new(x[0], x[1], x[2]);
        let dth = Vector3::new(x[3], x[4], x[5]);
        p.rot = UnitQuaternion::from_scaled_axis(dth) * p.rot;
        p.t += dt;
        let at_floor = gate <= floor * (1.0 + 1e-12);
        if at_floor
            && (stalled
                || (dt.norm() < params.translation_tolerance
                    && dth.norm() < params.rotation_tolerance))
        {
            p.converged = true;
            break;
        }
    }
    Ok((p, found))
}

impl Pass {
    /// The result of this, the last pass: its pose and fit, the
    /// covariance, what was held and what the geometry leaves unfixed.
    fn result(
        self,
        params: &IcpParams,
        held: Option<Vec<Held>>,
        information: Vec<f64>,
    ) -> IcpResult {
        let last = &self.last;
        let h = unpack(&last.h);
        let ratio = if params.degenerate_ratio > 0.0 {
            params.degenerate_ratio
        } else {
            OBSERVABILITY_RATIO
        };
        let tn = normaliser(last);
        let unobserved =
            classify(&(tn.transpose() * h * tn).symmetric_eigen(), ratio, true).unwrap_or_default();
        let dof = (last.n as f64 - 6.0).max(1.0);
        let sigma2 = last.r2 / dof;
        let covariance = inverse(&h) * sigma2;
        IcpResult {
            target_from_source: Isometry3::from_parts(Translation3::from(self.t), self.rot),
            iterations: self.iterations,
            converged: self.converged,
            inliers: last.n,
            fitness: last.n as f64 / self.last_used as f64,
            inlier_rmse: (last.d2 / last.n as f64).sqrt(),
            plane_rmse: (last.r2 / last.n as f64).sqrt(),
            covariance,
            final_max_distance: self.gate,
            rejected: GateCounts {
                distance: last.rej[0],
                normal: last.rej[1],
                color: last.rej[2],
                backface: last.rej[3],
            },
            // What the last step held (none when it fell back to the plain step).
            held: held.filter(|_| !information.is_empty()).unwrap_or_default(),
            held_information: information,
            unobserved,
        }
    }
}

/// The subsample's stride for `n` source points: `stride`, but never
/// leaving fewer than [`COARSE_MIN`] points (below that the subsample saves
/// little time and its first steps, on a few dozen points, can throw a
/// small object's pose out of every gate).
fn coarse_step(stride: usize, n: usize) -> usize {
    stride.clamp(1, (n / COARSE_MIN).max(1))
}

/// Fewest points of the coarse subsample (see [`coarse_step`]).
const COARSE_MIN: usize = 100;

fn check_finite(c: &PointCloud, cloud: &'static str) -> Result<(), IcpError> {
    let bad = |v: &[f32; 3]| !v.iter().all(|x| x.is_finite());
    let first = (0..c.len()).find(|&i| {
        bad(&c.points[i])
            || c.normals.as_ref().is_some_and(|n| bad(&n[i]))
            || c.colors.as_ref().is_some_and(|n| bad(&n[i]))
    });
    match first {
        Some(index) => Err(IcpError::NonFinite { cloud, index }),
        None => Ok(()),
    }
}

/// The cloud with its points (and normals, colours) in the order `order`.
fn permuted(c: &PointCloud, order: &[u32]) -> PointCloud {
    let pick = |v: &Vec<[f32; 3]>| order.iter().map(|&i| v[i as usize]).collect::<Vec<_>>();
    PointCloud {
        points: pick(&c.points),
        normals: c.normals.as_ref().map(pick),
        colors: c.colors.as_ref().map(pick),
    }
}

/// Indices of `points` sorted by the Morton code of their coordinates
/// quantised to 2^10 steps over the bounding box.
fn morton_order(points: &[[f32; 3]]) -> Vec<u32> {
    let (lo, hi) = super::cloud::bounds(points);
    let scale = [0, 1, 2].map(|k| 1023.0 / (hi[k] - lo[k]).max(1e-9));
    let spread = |v: u32| -> u64 {
        let mut x = v as u64 & 0x3ff;
        x = (x | (x << 16)) & 0x0300_00ff;
        x = (x | (x << 8)) & 0x0300_f00f;
        x = (x | (x << 4)) & 0x030c_30c3;
        x = (x | (x << 2)) & 0x0924_9249;
        x
    };
    let mut keyed: Vec<(u64, u32)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let q = [0, 1, 2].map(|k| ((p[k] - lo[k]) * scale[k]).clamp(0.0, 1023.0) as u32);
            (
                spread(q[0]) | (spread(q[1]) << 1) | (spread(q[2]) << 2),
                i as u32,
            )
        })
        .collect();
    keyed.sort_unstable();
    keyed.into_iter().map(|(_, i)| i).collect()
}

/// Translation (metres) and rotation (radians) between two poses: the
/// error of `estimate` against `truth`, as the peer harness computes it.
pub fn pose_error(estimate: &Isometry3<f64>, truth: &Isometry3<f64>) -> (f64, f64) {
    let dt = (estimate.translation.vector - truth.translation.vector).norm();
    let dr = (estimate.rotation.inverse() * truth.rotation).angle();
    (dt, dr)
}

/// A source point `p` moved into the target frame by `target_from_source`.
pub fn map_point(target_from_source: &Isometry3<f64>, p: &[f32; 3]) -> Vector3<f64> {
    (target_from_source * nalgebra::Point3::from(to_f64(p))).coords
}
