//! Point-to-plane ICP on SE(3) with the paper's three correspondence gates
//! (section 3): point distance (eq. 1, with a shrinking schedule), cosine of
//! the angle between normals (eq. 2), colour L1 distance
//! `|R1-R2|+|G1-G2|+|B1-B2|` (eq. 3).
//!
//! Owns: correspondence search (nearest neighbour in a kiddo k-d tree over
//! the target, in parallel with rayon), the gates, Gauss-Newton steps, the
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
use rayon::prelude::*;

use super::cloud::{to_f64, PointCloud, Tree};
use super::nn_grid::ClosestPointGrid;

/// Parameters of [`register`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IcpParams {
    /// Distance gate (eq. 1) at the first iteration, metres.
    pub max_distance: f64,
    /// Floor of the shrinking distance gate, metres.
    pub min_distance: f64,
    /// Factor applied to the distance gate after every iteration (1 = fixed gate).
    pub distance_shrink: f64,
    /// Normal gate (eq. 2): least cosine of the angle between the normals (`None`: off).
    pub normal_cos: Option<f64>,
    /// Whether both clouds' normals are oriented consistently (outward, or
    /// toward the camera); when false the normal gate uses `|cos|`.
    pub normals_oriented: bool,
    /// Colour gate (eq. 3): largest L1 distance of RGB in `[0, 1]` (`None`: off).
    pub color_l1: Option<f64>,
    /// Back-face gate (ours, not the paper's): the source is a crop seen
    /// from its frame's origin (a camera-frame cloud), so a target point
    /// whose outward normal faces away from that origin, as currently
    /// placed, cannot have been seen: reject the pair. Needs no source
    /// normals; stops thin walls matching their far side.
    pub cull_back_faces: bool,
    /// Iteration cap.
    pub max_iterations: usize,
    /// Stop when the translation step is below this (metres) ...
    pub translation_tolerance: f64,
    /// ... and the rotation step below this (radians); or when, at the
    /// gate's floor, the inlier count changes by at most `relative_change`
    /// times the source size and the inlier RMSE by at most
    /// `relative_change` of itself between two iterations.
    pub rotation_tolerance: f64,
    /// See `rotation_tolerance` (0 disables the stall test).
    pub relative_change: f64,
    /// While the distance gate is above its floor, use only every n-th
    /// source point (in Morton order, an even subsample); 1 = all points.
    pub coarse_stride: usize,
    /// Degeneracy-aware registration (ours, after Zhang, Kaess and Singh,
    /// "On degeneracy of optimization-based state estimation problems",
    /// ICRA 2016): a direction whose eigenvalue of the normalised Hessian
    /// (the twist about the inliers' centroid, its rotation scaled by their
    /// RMS radius, so all six are metres of surface motion) is below this
    /// fraction of the largest is held at `init`, as no rotation about its
    /// axis or no translation along it, by a second pass from `init` (see
    /// the module doc; 0 = off, the plain steps). A body of revolution
    /// seen without its handle, or a plane, leaves directions the data does
    /// not fix: the seed (a filter's prediction) is a better answer there
    /// than the noise.
    #[serde(default)]
    pub degenerate_ratio: f64,
    /// Anisotropic correspondences (ours, after Maier-Hein et al.,
    /// "Convergent ICP to accommodate anisotropic and inhomogenous
    /// localization error", TPAMI 2012): the nearest target point is found
    /// in a metric that counts distance along the line of sight (the
    /// direction from the source's origin to its centroid, as at `init`)
    /// times this factor, 1 = Euclidean. A stereo camera's error is along
    /// its rays and, at range, larger than the model's detail: a Euclidean
    /// search then pairs a point pushed behind the surface with the nearest
    /// side wall, a pull no noise average undoes. With a factor below 1 the
    /// target's k-d tree is rebuilt in that metric for each call (its
    /// closest-point grid, if any, is not used).
    #[serde(default = "one")]
    pub ray_scale: f64,
    /// With `degenerate_ratio > 0`, whether a degenerate direction that is
    /// mostly a slide (along a plane, along a cylinder's axis) is held as
    /// well as one that is mostly a turn. A tracker whose filter runs in
    /// the camera frame of a swaying UAV must not hold slides: the object's
    /// apparent motion along them is real, and a held slide pins the
    /// estimate while it happens (40 mm behind on a 5 cm sway).
    #[serde(default = "yes")]
    pub hold_slides: bool,
}

fn yes() -> bool {
    true
}

fn one() -> f64 {
    1.0
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            max_distance: 0.015,
            min_distance: 0.005,
            distance_shrink: 0.7,
            normal_cos: None,
            normals_oriented: true,
            color_l1: None,
            cull_back_faces: false,
            max_iterations: 50,
            translation_tolerance: 1e-5,
            rotation_tolerance: 1e-5,
            relative_change: 1e-4,
            coarse_stride: 4,
            degenerate_ratio: 0.0,
            ray_scale: 1.0,
            hold_slides: true,
        }
    }
}

/// Why a registration could not run.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IcpError {
    /// The source cloud has no points.
    #[error("source cloud is empty")]
    EmptySource,
    /// The target cloud has no points.
    #[error("target cloud is empty")]
    EmptyTarget,
    /// Point-to-plane needs target normals.
    #[error("target cloud has no normals (point-to-plane needs them)")]
    TargetWithoutNormals,
    /// A gate is on but a cloud lacks what it compares.
    #[error("the {gate} gate is on but the {cloud} cloud has no {what}")]
    GateInput {
        /// `normal` or `colour`.
        gate: &'static str,
        /// `source` or `target`.
        cloud: &'static str,
        /// `normals` or `colours`.
        what: &'static str,
    },
    /// Fewer than 6 correspondences survived the gates.
    #[error("only {inliers} correspondences passed the gates at iteration {iteration} (6 needed): the initial pose is too far off or the gates too tight")]
    TooFewCorrespondences {
        /// 0-based iteration.
        iteration: usize,
        /// Correspondences that passed.
        inliers: usize,
    },
    /// A point, normal or colour is NaN or infinite (drop them first, see
    /// `PointCloud::drop_non_finite`).
    #[error(
        "{cloud} cloud: point {index} has a NaN or infinite value (drop non-finite points first)"
    )]
    NonFinite {
        /// `source` or `target`.
        cloud: &'static str,
        /// Index of the first offending point.
        index: usize,
    },
    /// A parameter is out of its range.
    #[error("bad ICP parameter: {0}")]
    BadParameter(String),
    /// A cloud's arrays disagree in length.
    #[error(transparent)]
    Cloud(#[from] super::cloud::CloudError),
}

/// A target cloud prepared for registration: points with normals (and
/// colours) plus the k-d tree over them. Build once, register many times.
#[derive(Debug)]
pub struct IcpTarget {
    cloud: PointCloud,
    tree: Tree,
    grid: Option<ClosestPointGrid>,
}

impl IcpTarget {
    /// Prepares a target; it must have normals. Its points are reordered
    /// along a Morton curve (memory locality for the searches).
    pub fn new(cloud: PointCloud) -> Result<Self, IcpError> {
        cloud.validate()?;
        if cloud.is_empty() {
            return Err(IcpError::EmptyTarget);
        }
        if cloud.normals.is_none() {
            return Err(IcpError::TargetWithoutNormals);
        }
        check_finite(&cloud, "target")?;
        let cloud = permuted(&cloud, &morton_order(&cloud.points));
        let tree = cloud.tree();
        Ok(IcpTarget {
            cloud,
            tree,
            grid: None,
        })
    }

    /// Prepares a target whose correspondences come from a
    /// [`ClosestPointGrid`] (voxel side `voxel`, band `band` metres, at most
    /// 16 M voxels) instead of the k-d tree: a slower preparation (tens of
    /// milliseconds for an object) and much faster iterations, for a target
    /// registered against many times (the object model in tracking).
    /// Registrations must use `max_distance <= band`.
    pub fn with_grid(cloud: PointCloud, voxel: f64, band: f64) -> Result<Self, IcpError> {
        if !(voxel > 0.0 && band > 0.0 && voxel.is_finite() && band.is_finite()) {
            return Err(IcpError::BadParameter(format!(
                "grid voxel {voxel} m and band {band} m must be positive"
            )));
        }
        let mut t = IcpTarget::new(cloud)?;
        t.grid = Some(ClosestPointGrid::build(
            &t.cloud.points,
            voxel,
            band,
            16 << 20,
        ));
        Ok(t)
    }

    /// The closest-point grid, when the target was prepared with one.
    pub fn grid(&self) -> Option<&ClosestPointGrid> {
        self.grid.as_ref()
    }

    /// The target cloud.
    pub fn cloud(&self) -> &PointCloud {
        &self.cloud
    }
}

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

/// Per-chunk sums of one iteration.
#[derive(Clone, Copy)]
struct Acc {
    h: [f64; 21],
    g: [f64; 6],
    /// Sum of the inliers' levers `R p` and of their squared norms (the
    /// centroid and radius of the normalised step).
    s1: [f64; 3],
    s2: f64,
    r2: f64,
    d2: f64,
    n: usize,
    rej: [usize; 4],
}

impl Acc {
    fn zero() -> Self {
        Acc {
            h: [0.0; 21],
            g: [0.0; 6],
            s1: [0.0; 3],
            s2: 0.0,
            r2: 0.0,
            d2: 0.0,
            n: 0,
            rej: [0; 4],
        }
    }
    fn add(mut self, o: Acc) -> Acc {
        for k in 0..21 {
            self.h[k] += o.h[k];
        }
        for k in 0..6 {
            self.g[k] += o.g[k];
        }
        for k in 0..3 {
            self.s1[k] += o.s1[k];
        }
        self.s2 += o.s2;
        self.r2 += o.r2;
        self.d2 += o.d2;
        self.n += o.n;
        for k in 0..4 {
            self.rej[k] += o.rej[k];
        }
        self
    }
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
    source.validate()?;
    if source.is_empty() {
        return Err(IcpError::EmptySource);
    }
    check_params(params)?;
    check_finite(source, "source")?;
    let tgt = &target.cloud;
    let t_normals = tgt
        .normals
        .as_deref()
        .ok_or(IcpError::TargetWithoutNormals)?;
    // Work on a copy of the source in Morton (Z-curve) order of its points:
    // neighbouring queries then touch neighbouring memory in the tree or
    // grid, which matters more than anything else for speed on shuffled input.
    let sorted = permuted(source, &morton_order(&source.points));
    let source = &sorted;
    let s_normals = match params.normal_cos {
        Some(_) => Some(source.normals.as_deref().ok_or(IcpError::GateInput {
            gate: "normal",
            cloud: "source",
            what: "normals",
        })?),
        None => None,
    };
    let colours = match params.color_l1 {
        Some(_) => {
            let s = source.colors.as_deref().ok_or(IcpError::GateInput {
                gate: "colour",
                cloud: "source",
                what: "colours",
            })?;
            let t = tgt.colors.as_deref().ok_or(IcpError::GateInput {
                gate: "colour",
                cloud: "target",
                what: "colours",
            })?;
            Some((s, t))
        }
        None => None,
    };
    let normal_cos = params.normal_cos.unwrap_or(-2.0);
    let color_l1 = params.color_l1.unwrap_or(f64::INFINITY) as f32;
    let oriented = params.normals_oriented;
    let cull = params.cull_back_faces;
    // The closest-point grid answers in the Euclidean metric only.
    let grid = target.grid.as_ref().filter(|_| params.ray_scale >= 1.0);
    if let Some(g) = grid {
        if params.max_distance > g.band() {
            return Err(IcpError::BadParameter(format!(
                "max distance {} m exceeds the target grid's band {} m",
                params.max_distance,
                g.band()
            )));
        }
    }
    // The anisotropic metric `M = I - (1 - s) d d^T` along the line of
    // sight `d` (target frame, at `init`), and the tree over `M q`.
    let aniso = (params.ray_scale < 1.0).then(|| {
        let c = source.points.iter().map(to_f64).sum::<Vector3<f64>>();
        let d = init.rotation * c.try_normalize(1e-12).unwrap_or(Vector3::z());
        let m: Matrix3<f32> =
            (Matrix3::identity() - (1.0 - params.ray_scale) * d * d.transpose()).cast::<f32>();
        let squeezed = PointCloud::from_points(
            tgt.points
                .iter()
                .map(|q| {
                    let v = m * nalgebra::Vector3::new(q[0], q[1], q[2]);
                    [v.x, v.y, v.z]
                })
                .collect(),
        );
        (m, squeezed.tree())
    });

    let all: Vec<u32> = (0..source.len() as u32).collect();
    // While the distance gate is still shrinking, iterate on every
    // `coarse_stride`-th point of the Morton-ordered source (a spatially
    // even subsample); at the gate's floor, on all of them.
    let coarse: Vec<u32> = all
        .iter()
        .copied()
        .step_by(coarse_step(params.coarse_stride, all.len()))
        .collect();
    let floor = params.min_distance.min(params.max_distance);
    let n_src = source.len();
    let mut rot: UnitQuaternion<f64>;
    let mut t: Vector3<f64>;
    let mut last;
    let mut gate;
    let mut iterations;
    let mut converged;
    let mut last_used;
    // Degeneracy-aware: a first pass finds what its last linearisation
    // cannot fix; when it finds anything, a second pass from `init` holds
    // it from the first step (the first pass's coarse steps, taken before
    // the degeneracy showed, could have moved along it).
    let mut held: Option<Vec<Held>> = (!hold.is_empty()).then(|| hold.to_vec());
    let mut information = Vec::new();
    loop {
        rot = init.rotation;
        t = init.translation.vector;
        last = Acc::zero();
        gate = params.max_distance;
        iterations = 0;
        converged = false;
        last_used = n_src;
        let mut prev_gate = f64::NAN;
        let mut found: Vec<Held> = Vec::new();
        for k in 0..params.max_iterations.max(1) {
            gate = (params.max_distance * params.distance_shrink.powi(k as i32))
                .max(params.min_distance.min(params.max_distance));
            let gate2 = (gate * gate) as f32;
            let order = if gate > floor * (1.0 + 1e-12) {
                &coarse
            } else {
                &all
            };
            let r: Matrix3<f32> = rot.to_rotation_matrix().matrix().cast::<f32>();
            let tf: Vector3<f32> = t.cast::<f32>();
            let acc = order
                .par_chunks(1024)
                .map(|chunk| {
                    let mut acc = Acc::zero();
                    for &i in chunk {
                        let i = i as usize;
                        let p = source.points[i];
                        let rp = r * nalgebra::Vector3::new(p[0], p[1], p[2]);
                        let pt = rp + tf;
                        let query = [pt.x, pt.y, pt.z];
                        // The nearest target point: in the squeezed metric,
                        // from the grid (none within its band: a distance
                        // rejection), or from the tree.
                        let j = match (&aniso, grid) {
                            (Some((m, tree)), _) => {
                                let sq = m * pt;
                                let nn = tree
                                    .nearest_one::<kiddo::SquaredEuclidean>(&[sq.x, sq.y, sq.z]);
                                Some(nn.item as usize)
                            }
                            (None, Some(g)) => g.lookup(&query).map(|j| j as usize),
                            (None, None) => Some(
                                target
                                    .tree
                                    .nearest_one::<kiddo::SquaredEuclidean>(&query)
                                    .item as usize,
                            ),
                        };
                        let Some(j) = j else {
                            acc.rej[0] += 1;
                            continue;
                        };
                        let q = tgt.points[j];
                        let dist2 =
                            (pt.x - q[0]).powi(2) + (pt.y - q[1]).powi(2) + (pt.z - q[2]).powi(2);
                        if dist2 > gate2 {
                            acc.rej[0] += 1;
                            continue;
                        }
                        let nq = t_normals[j];
                        if cull {
                            let v = (q[0] - tf.x) * nq[0]
                                + (q[1] - tf.y) * nq[1]
                                + (q[2] - tf.z) * nq[2];
                            if v > 0.0 {
                                acc.rej[3] += 1;
                                continue;
                            }
                        }
                        if let Some(sn) = s_normals {
                            let ns = r * nalgebra::Vector3::new(sn[i][0], sn[i][1], sn[i][2]);
                            let c = (ns.x * nq[0] + ns.y * nq[1] + ns.z * nq[2]) as f64;
                            let c = if oriented { c } else { c.abs() };
                            if c < normal_cos {
                                acc.rej[1] += 1;
                                continue;
                            }
                        }
                        if let Some((sc, tc)) = colours {
                            let (a, b) = (sc[i], tc[j]);
                            let l1 =
                                (a[0] - b[0]).abs() + (a[1] - b[1]).abs() + (a[2] - b[2]).abs();
                            if l1 > color_l1 {
                                acc.rej[2] += 1;
                                continue;
                            }
                        }
                        let n = Vector3::new(nq[0] as f64, nq[1] as f64, nq[2] as f64);
                        let d = Vector3::new(
                            (pt.x - q[0]) as f64,
                            (pt.y - q[1]) as f64,
                            (pt.z - q[2]) as f64,
                        );
                        let res = n.dot(&d);
                        let lever = Vector3::new(rp.x as f64, rp.y as f64, rp.z as f64);
                        let c = lever.cross(&n);
                        let jac = [n.x, n.y, n.z, c.x, c.y, c.z];
                        let mut m = 0;
                        for a in 0..6 {
                            for b in a..6 {
                                acc.h[m] += jac[a] * jac[b];
                                m += 1;
                            }
                            acc.g[a] += jac[a] * res;
                        }
                        acc.s1[0] += lever.x;
                        acc.s1[1] += lever.y;
                        acc.s1[2] += lever.z;
                        acc.s2 += lever.norm_squared();
                        acc.r2 += res * res;
                        acc.d2 += dist2 as f64;
                        acc.n += 1;
                    }
                    acc
                })
                .reduce(Acc::zero, Acc::add);
            if acc.n < 6 {
                return Err(IcpError::TooFewCorrespondences {
                    iteration: k,
                    inliers: acc.n,
                });
            }
            // Stall test (as Open3D's relative fitness / RMSE criteria): the
            // inlier set and its RMSE no longer change at the same gate.
            let stalled = k > 0
                && last.n > 0
                && (acc.n as f64 - last.n as f64).abs() <= params.relative_change * n_src as f64
                && ((acc.d2 / acc.n as f64).sqrt() - (last.d2 / last.n as f64).sqrt()).abs()
                    <= params.relative_change * (last.d2 / last.n as f64).sqrt()
                && (gate - prev_gate).abs() <= 1e-12 * gate;
            prev_gate = gate;
            last = acc;
            last_used = order.len();
            iterations = k + 1;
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
                        held.as_deref(),
                    )
                })
                .flatten()
            {
                Some((x, f, info)) => {
                    found = f;
                    information = info;
                    x
                }
                None => {
                    information.clear();
                    solve(&h, &(-g))
                }
            };
            let dt = Vector3::new(x[0], x[1], x[2]);
            let dth = Vector3::new(x[3], x[4], x[5]);
            rot = UnitQuaternion::from_scaled_axis(dth) * rot;
            t += dt;
            let at_floor = gate <= floor * (1.0 + 1e-12);
            if at_floor
                && (stalled
                    || (dt.norm() < params.translation_tolerance
                        && dth.norm() < params.rotation_tolerance))
            {
                converged = true;
                break;
            }
        }
        if held.is_none() && !found.is_empty() {
            held = Some(found);
            continue;
        }
        break;
    }
    let h = unpack(&last.h);
    let ratio = if params.degenerate_ratio > 0.0 {
        params.degenerate_ratio
    } else {
        OBSERVABILITY_RATIO
    };
    let tn = normaliser(&last);
    let unobserved =
        classify(&(tn.transpose() * h * tn).symmetric_eigen(), ratio, true).unwrap_or_default();
    let dof = (last.n as f64 - 6.0).max(1.0);
    let sigma2 = last.r2 / dof;
    let covariance = inverse(&h) * sigma2;
    Ok(IcpResult {
        target_from_source: Isometry3::from_parts(Translation3::from(t), rot),
        iterations,
        converged,
        inliers: last.n,
        fitness: last.n as f64 / last_used as f64,
        inlier_rmse: (last.d2 / last.n as f64).sqrt(),
        plane_rmse: (last.r2 / last.n as f64).sqrt(),
        covariance,
        final_max_distance: gate,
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
    })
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
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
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

fn check_params(p: &IcpParams) -> Result<(), IcpError> {
    let bad = |m: String| Err(IcpError::BadParameter(m));
    if !(p.max_distance > 0.0 && p.max_distance.is_finite()) {
        return bad(format!(
            "max distance {} m must be positive",
            p.max_distance
        ));
    }
    if p.min_distance.is_nan() || p.min_distance < 0.0 {
        return bad(format!("min distance {} m must be >= 0", p.min_distance));
    }
    if !(p.ray_scale > 0.0 && p.ray_scale <= 1.0) {
        return bad(format!("ray scale {} must be in (0, 1]", p.ray_scale));
    }
    if !(p.distance_shrink > 0.0 && p.distance_shrink <= 1.0) {
        return bad(format!(
            "distance shrink {} must be in (0, 1]",
            p.distance_shrink
        ));
    }
    if let Some(c) = p.normal_cos {
        if !(-1.0..=1.0).contains(&c) {
            return bad(format!("normal cosine {c} must be in [-1, 1]"));
        }
    }
    if let Some(c) = p.color_l1 {
        if c.is_nan() || c < 0.0 {
            return bad(format!("colour L1 bound {c} must be >= 0"));
        }
    }
    if !(0.0..1.0).contains(&p.degenerate_ratio) {
        return bad(format!(
            "degenerate ratio {} must be in [0, 1)",
            p.degenerate_ratio
        ));
    }
    if !(p.translation_tolerance >= 0.0 && p.rotation_tolerance >= 0.0) {
        return bad("tolerances must be >= 0".into());
    }
    Ok(())
}

fn unpack(u: &[f64; 21]) -> Matrix6<f64> {
    let mut h = Matrix6::zeros();
    let mut m = 0;
    for a in 0..6 {
        for b in a..6 {
            h[(a, b)] = u[m];
            h[(b, a)] = u[m];
            m += 1;
        }
    }
    h
}

/// Solves `H x = b` by Cholesky; a rank-deficient `H` (an unobservable
/// direction, e.g. the rotation of a sphere) gets a tiny Levenberg damping
/// so that the step in that direction is zero instead of arbitrary.
fn solve(h: &Matrix6<f64>, b: &Vector6<f64>) -> Vector6<f64> {
    damped(h)
        .cholesky()
        .map(|c| c.solve(b))
        .unwrap_or_else(Vector6::zeros)
}

/// A motion held at the seed by a degeneracy-aware registration, in the
/// target frame (the object's, when the model is the target: constant for
/// a rigid object, so a tracker can hand it to the next frame's
/// [`register_holding`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Held {
    /// No rotation about this unit axis.
    Turn(Vector3<f64>),
    /// No translation along this unit direction.
    Slide(Vector3<f64>),
}

/// The Gauss-Newton step that holds `held` (or, when `held` is `None`,
/// the degenerate directions it finds), and what it held.
///
/// In `y = (dt', l dtheta)`, the twist about the centroid `c` of the
/// inliers' levers with its rotation scaled by their RMS radius `l` (so
/// that the six eigenvalues of `H_y = T^T H T` compare; `x = T y`,
/// `dtheta = y_r / l`, `dt = dt' - dtheta x c`), the eigenvectors with
/// `lambda < ratio lambda_max` span the motions the data does not fix.
/// Projecting them out of the step is not enough: which part of a step
/// "moves along" them depends on the metric, and a turn about a mug's axis
/// leaks in through the other directions frame after frame. So the step is
/// constrained by what the unobserved motion is: for each direction of
/// that space that is mostly a turn (a singular value of its rotation
/// rows of at least 1/2), no rotation about that axis; for the rest (a
/// plane's slide), no translation along it. Then
/// `y = Z (Z^T H_y Z)^-1 (-Z^T g_y)` over a basis `Z` of the constraints'
/// null space.
fn solve_held(
    h: &Matrix6<f64>,
    g: &Vector6<f64>,
    acc: &Acc,
    ratio: f64,
    hold_slides: bool,
    held: Option<&[Held]>,
) -> Option<(Vector6<f64>, Vec<Held>, Vec<f64>)> {
    let t = normaliser(acc);
    let hy = t.transpose() * h * t;
    let gy = t.transpose() * g;
    let eig = hy.symmetric_eigen();
    let lmax = eig.eigenvalues.max();
    if !(lmax > 0.0 && lmax.is_finite()) {
        return None;
    }
    let found;
    let held = match held {
        Some(hd) => hd,
        None => {
            found = classify(&eig, ratio, hold_slides)?;
            &found[..]
        }
    };
    if held.is_empty() {
        return Some((solve(h, &(-g)), Vec::new(), Vec::new()));
    }
    // Rows of A in y: a turn about u is u . y_r, a slide along s is s . dt'.
    let hy_inv = damped(&hy).cholesky()?.inverse();
    let rows: Vec<Vector6<f64>> = held.iter().map(Held::row).collect();
    let information = rows
        .iter()
        .map(|a| 1.0 / (a.dot(&(hy_inv * a)) * lmax))
        .collect();
    let y = solve_constrained(&hy, &(-gy), &rows)?;
    Some((t * y, held.to_vec(), information))
}

/// `T` of the twist normalisation (see [`solve_held`]): `x = T y`, `y =
/// (dt', l dtheta)` about the centroid `c` of the inliers' levers, `l`
/// their RMS radius.
fn normaliser(acc: &Acc) -> Matrix6<f64> {
    let n = acc.n as f64;
    let c = Vector3::from_column_slice(&acc.s1) / n;
    let l = (acc.s2 / n - c.norm_squared()).max(1e-12).sqrt();
    let mut t = Matrix6::<f64>::identity();
    t.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(c.cross_matrix() / l));
    t.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(Matrix3::identity() / l));
    t
}

/// The motions the normalised Hessian `H_y` (eigen-decomposed) does not
/// fix: its eigenvectors below `ratio` of the largest eigenvalue, each
/// direction of their span that is mostly a turn (a singular value of its
/// rotation rows of at least 1/2) as a turn about that axis, the rest (with
/// `slides`) as a slide along it. `None` when `H_y` is not positive.
fn classify(
    eig: &nalgebra::SymmetricEigen<f64, nalgebra::U6>,
    ratio: f64,
    slides: bool,
) -> Option<Vec<Held>> {
    use nalgebra::DMatrix;
    let lmax = eig.eigenvalues.max();
    if !(lmax > 0.0 && lmax.is_finite()) {
        return None;
    }
    let cols: Vec<usize> = (0..6)
        .filter(|&i| eig.eigenvalues[i] < ratio * lmax)
        .collect();
    let mut out = Vec::new();
    if cols.is_empty() {
        return Some(out);
    }
    let null = DMatrix::from_fn(6, cols.len(), |r, j| eig.eigenvectors[(r, cols[j])]);
    let svd = null.rows(3, 3).into_owned().svd(true, true);
    let (u, v_t) = (svd.u?, svd.v_t?);
    for (j, &sv) in svd.singular_values.iter().enumerate() {
        if sv >= 0.5 {
            out.push(Held::Turn(Vector3::new(u[(0, j)], u[(1, j)], u[(2, j)])));
        } else if slides {
            let tr = null.rows(0, 3) * v_t.row(j).transpose();
            let tr = Vector3::new(tr[0], tr[1], tr[2]);
            out.push(Held::Slide(tr.try_normalize(1e-12)?));
        }
    }
    Some(out)
}

/// The ratio below which [`IcpResult::unobserved`] reports a motion when
/// the registration holds none (`degenerate_ratio` 0): the tracker's
/// default hold ratio.
pub const OBSERVABILITY_RATIO: f64 = 0.035;

impl Held {
    /// The constraint row of this motion in a step `(dt, dtheta)`: a turn
    /// about `u` is `u . dtheta`, a slide along `s` is `s . dt`.
    pub(crate) fn row(&self) -> Vector6<f64> {
        let mut a = Vector6::zeros();
        match self {
            Held::Turn(u) => a.fixed_rows_mut::<3>(3).copy_from(u),
            Held::Slide(s) => a.fixed_rows_mut::<3>(0).copy_from(s),
        }
        a
    }
}

/// The `x` solving `h x = b` over the motions orthogonal to every row of
/// `rows` (independent ones): `Z (Z^T h Z)^-1 Z^T b`, `Z` the eigenvectors
/// of `A^T A` with eigenvalue 0 (6 - k of them); `None` where `Z^T h Z` is
/// not positive definite.
pub(crate) fn solve_constrained(
    h: &Matrix6<f64>,
    b: &Vector6<f64>,
    rows: &[Vector6<f64>],
) -> Option<Vector6<f64>> {
    use nalgebra::DMatrix;
    let ata: Matrix6<f64> = rows.iter().map(|a| a * a.transpose()).sum();
    let e2 = ata.symmetric_eigen();
    let mut idx: Vec<usize> = (0..6).collect();
    idx.sort_by(|&p, &q| e2.eigenvalues[p].total_cmp(&e2.eigenvalues[q]));
    let free = DMatrix::from_fn(6, 6 - rows.len().min(6), |r, j| {
        e2.eigenvectors[(r, idx[j])]
    });
    let hd = DMatrix::from_fn(6, 6, |r, q| h[(r, q)]);
    let bd = DMatrix::from_fn(6, 1, |r, _| b[r]);
    let hz = free.transpose() * &hd * &free;
    let z = hz.cholesky()?.solve(&(free.transpose() * bd));
    let xv = &free * z;
    Some(Vector6::from_fn(|r, _| xv[(r, 0)]))
}

fn inverse(h: &Matrix6<f64>) -> Matrix6<f64> {
    damped(h)
        .cholesky()
        .map(|c| c.inverse())
        .unwrap_or_else(|| Matrix6::identity() * f64::INFINITY)
}

/// `h` with `1e-9` of its mean diagonal added to the diagonal.
pub(crate) fn damped(h: &Matrix6<f64>) -> Matrix6<f64> {
    let scale = h.trace() / 6.0;
    let mut d = *h;
    for k in 0..6 {
        d[(k, k)] += 1e-9 * scale + 1e-300;
    }
    d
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
