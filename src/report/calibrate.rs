//! The two constant errors of a real recording's ground truth, estimated
//! from the recording itself: the clock offset between the camera and the
//! motion capture, and the offset between the motion capture's rigid body
//! (its markers) and the mesh's frame.
//!
//! Model: `E(t) = A(t + dt) X`, with `E` the tracked `camera_from_mesh` at
//! camera time `t`, `A` the motion capture's `camera_from_marker` looked up
//! at mocap time `t + dt` (`dt`: the mocap clock minus the camera's), and
//! `X = marker_from_mesh`. For a given `dt` the best `X` is closed form,
//! the mean of `A_i^-1 E_i` (hand-eye calibration, `AX = XB`, reduced to
//! absolute poses, which the mocap gives): the mean of the rotations (on
//! the tangent space of their chordal mean) and of the translations, over
//! the frames whose residual is not among the worst fifth, three times.
//! Each frame counts only along the motions its geometry fixed: the turns
//! and slides its registration could not fix (the weak turn of a drill or
//! a clamp seen from the front, held at the tracker's prediction, which a
//! seed from the uncalibrated truth biases) are projected out of its
//! terms. A direction fewer than a quarter of the frames fixed is not
//! estimated: it stays at the plain mean and is reported
//! ([`Offsets::undetermined_turns`]). `dt` is the one that
//! minimises the trimmed RMS residual left, searched on a 2 ms grid over
//! the range asked and refined by golden section to 0.05 ms. This is the
//! agreement of the tracked motion with the mocap motion: a wrong `dt`
//! leaves the motion's velocity times `dt` in every residual, which no `X`
//! absorbs.
//!
//! Owns the estimation, on poses in memory. Does not own tracking, reading
//! the recording or choosing the frames (the caller hands the tracked
//! poses it trusts, e.g. the tracker's unfiltered measurements, which lag
//! no filter).

use nalgebra::{Isometry3, Matrix3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// One tracked frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Camera stamp (s).
    pub t: f64,
    /// The tracked `camera_from_mesh`.
    pub camera_from_mesh: Isometry3<f64>,
    /// Unit axes (mesh frame) of the turns this frame's geometry did not fix.
    pub unfixed_turns: Vec<Vector3<f64>>,
    /// Unit directions (mesh frame) of the slides it did not fix.
    pub unfixed_slides: Vec<Vector3<f64>>,
}

impl Sample {
    /// A frame that fixed every motion.
    pub fn new(t: f64, camera_from_mesh: Isometry3<f64>) -> Sample {
        Sample {
            t,
            camera_from_mesh,
            unfixed_turns: Vec::new(),
            unfixed_slides: Vec::new(),
        }
    }
}

/// The projector onto the complement of the span of `dirs`.
fn complement(dirs: &[Vector3<f64>]) -> Matrix3<f64> {
    let mut basis: Vec<Vector3<f64>> = Vec::new();
    for d in dirs {
        let mut v = *d;
        for b in &basis {
            v -= b * b.dot(&v);
        }
        if let Some(v) = v.try_normalize(1e-6) {
            basis.push(v);
        }
    }
    basis
        .iter()
        .fold(Matrix3::identity(), |m, b| m - b * b.transpose())
}

/// What to estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CalibrateOptions {
    /// Search the clock offset over `[lo, hi]` seconds; `None`: hold it at
    /// [`CalibrateOptions::clock_s`].
    pub clock_range_s: Option<(f64, f64)>,
    /// The clock offset when it is not searched (s).
    pub clock_s: f64,
    /// Estimate `marker_from_mesh`; `false`: hold it at the identity.
    pub object: bool,
    /// Metres of residual one radian of rotation residual counts as (the
    /// object's size: 0.1 m weighs 1 degree like 1.7 mm).
    pub lever_m: f64,
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        CalibrateOptions {
            clock_range_s: Some((-0.3, 0.3)),
            clock_s: 0.0,
            object: true,
            lever_m: 0.1,
        }
    }
}

/// The estimated offsets.
#[derive(Debug, Clone, PartialEq)]
pub struct Offsets {
    /// The mocap clock minus the camera clock (s).
    pub clock_s: f64,
    /// The mesh's frame in the mocap rigid body's.
    pub marker_from_mesh: Isometry3<f64>,
    /// Axes (mesh frame) about which fewer than [`DETERMINED_SHARE`] of the
    /// frames fixed a turn: the offset's rotation about them is the plain
    /// mean of the frames, which carries whatever the tracker held there.
    pub undetermined_turns: Vec<Vector3<f64>>,
    /// Directions (mesh frame) along which too few frames fixed a slide.
    pub undetermined_slides: Vec<Vector3<f64>>,
    /// Trimmed RMS residual at the estimate (position and lever-weighted
    /// rotation, metres).
    pub residual_m: f64,
    /// Frames used.
    pub frames: usize,
}

/// Fewest frames a calibration is made from.
pub const MIN_FRAMES: usize = 10;

/// Estimates the offsets (see the module doc) from the tracked frames
/// `estimates` and `truth(t)`, the mocap's `camera_from_marker` at mocap
/// time `t` (`None` where it has no sample). Only frames with truth over
/// the whole clock range are used; `None` with fewer than [`MIN_FRAMES`]
/// of them.
pub fn calibrate(
    estimates: &[Sample],
    truth: impl Fn(f64) -> Option<Isometry3<f64>>,
    opts: &CalibrateOptions,
) -> Option<Offsets> {
    let (lo, hi) = opts.clock_range_s.unwrap_or((opts.clock_s, opts.clock_s));
    if !(lo <= hi && lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let frames: Vec<&Sample> = estimates
        .iter()
        .filter(|e| {
            [lo, hi, 0.5 * (lo + hi)]
                .iter()
                .all(|d| truth(e.t + d).is_some())
        })
        .collect();
    if frames.len() < MIN_FRAMES {
        return None;
    }
    // Per frame: the projectors of its fixed turns and slides (mesh frame).
    let weights: Vec<(Matrix3<f64>, Matrix3<f64>)> = frames
        .iter()
        .map(|e| (complement(&e.unfixed_turns), complement(&e.unfixed_slides)))
        .collect();
    let fit = |dt: f64| -> (f64, Isometry3<f64>, [Vec<Vector3<f64>>; 2]) {
        let pairs: Vec<Pair> = frames
            .iter()
            .zip(&weights)
            .filter_map(|(e, w)| {
                Some(Pair {
                    a: truth(e.t + dt)?,
                    e: e.camera_from_mesh,
                    turns: w.0,
                    slides: w.1,
                })
            })
            .collect();
        solve_object(&pairs, opts)
    };
    let clock_s = match opts.clock_range_s {
        None => opts.clock_s,
        Some(_) => {
            let step = 0.002;
            let n = ((hi - lo) / step).ceil().max(1.0) as usize;
            let (mut best, mut best_r) = (lo, f64::INFINITY);
            for k in 0..=n {
                let dt = (lo + k as f64 * step).min(hi);
                let r = fit(dt).0;
                if r < best_r {
                    (best, best_r) = (dt, r);
                }
            }
            golden(
                |dt| fit(dt).0,
                (best - step).max(lo),
                (best + step).min(hi),
                5e-5,
            )
        }
    };
    let (residual_m, marker_from_mesh, [undetermined_turns, undetermined_slides]) = fit(clock_s);
    Some(Offsets {
        clock_s,
        marker_from_mesh,
        undetermined_turns,
        undetermined_slides,
        residual_m,
        frames: frames.len(),
    })
}

/// A tracked frame against its truth: `A` (`camera_from_marker`), `E`
/// (`camera_from_mesh`) and the projectors onto the turns and slides (mesh
/// frame) its geometry fixed.
struct Pair {
    a: Isometry3<f64>,
    e: Isometry3<f64>,
    turns: Matrix3<f64>,
    slides: Matrix3<f64>,
}

/// The squared residual of each pair under `x`, over the motions it
/// fixed: the position `(A X)^-1 E` and its rotation times `lever`, both
/// in the mesh frame.
fn residuals2(pairs: &[Pair], x: &Isometry3<f64>, lever: f64) -> Vec<f64> {
    pairs
        .iter()
        .map(|p| {
            let r = (p.a * x).inverse() * p.e;
            let dp = p.slides * r.translation.vector;
            let dr = p.turns * r.rotation.scaled_axis() * lever;
            dp.norm_squared() + dr.norm_squared()
        })
        .collect()
}

/// The trimmed RMS (the best four fifths) of squared residuals.
fn trimmed_rms(mut r2: Vec<f64>) -> f64 {
    r2.sort_by(f64::total_cmp);
    let keep = (r2.len() * 4).div_ceil(5).max(1).min(r2.len());
    (r2[..keep].iter().sum::<f64>() / keep as f64).sqrt()
}

/// The best `X` for the pairs, its trimmed RMS residual, and the turns and
/// slides it could not determine.
fn solve_object(
    pairs: &[Pair],
    opts: &CalibrateOptions,
) -> (f64, Isometry3<f64>, [Vec<Vector3<f64>>; 2]) {
    let mut x = Isometry3::identity();
    let mut weak = [Vec::new(), Vec::new()];
    if pairs.is_empty() {
        return (f64::INFINITY, x, weak);
    }
    if opts.object {
        let mut keep: Vec<bool> = vec![true; pairs.len()];
        for _ in 0..3 {
            let (xx, wt, ws) = mean_object(pairs, &keep);
            x = xx;
            weak = [wt, ws];
            let r2 = residuals2(pairs, &x, opts.lever_m);
            let mut s = r2.clone();
            s.sort_by(f64::total_cmp);
            let cut = s[(s.len() * 4).div_ceil(5).saturating_sub(1).min(s.len() - 1)];
            keep = r2.iter().map(|r| *r <= cut).collect();
        }
    }
    (trimmed_rms(residuals2(pairs, &x, opts.lever_m)), x, weak)
}

/// The solution of `w x = b` over the directions at least
/// [`DETERMINED_SHARE`] of `n` frames fixed (eigenvectors of `w`), zero
/// along the rest, and those other directions.
fn solve_determined(
    w: &Matrix3<f64>,
    b: &Vector3<f64>,
    n: usize,
) -> (Vector3<f64>, Vec<Vector3<f64>>) {
    let eig = w.symmetric_eigen();
    let (mut x, mut weak) = (Vector3::zeros(), Vec::new());
    for k in 0..3 {
        let v: Vector3<f64> = eig.eigenvectors.column(k).into_owned();
        if eig.eigenvalues[k] >= DETERMINED_SHARE * n as f64 {
            x += v * (v.dot(b) / eig.eigenvalues[k]);
        } else {
            weak.push(v);
        }
    }
    (x, weak)
}

/// The share of the frames that must fix a direction for the offset along
/// it to be estimated (else it stays at the plain mean and is reported).
pub const DETERMINED_SHARE: f64 = 0.25;

/// The `X` that best explains the kept pairs over the motions each fixed,
/// and the turns and slides (mesh frame) too few of them fixed: from the
/// chordal mean of `A^-1 E`, weighted Gauss-Newton steps on the rotation
/// (right perturbation, mesh frame) and the weighted mean of the
/// translations, over the directions enough frames fixed; along the
/// others `X` stays at the chordal mean.
fn mean_object(
    pairs: &[Pair],
    keep: &[bool],
) -> (Isometry3<f64>, Vec<Vector3<f64>>, Vec<Vector3<f64>>) {
    let kept = || pairs.iter().zip(keep).filter(|(_, k)| **k).map(|(p, _)| p);
    let n = kept().count();
    let x0 = mean_pose(kept().map(|p| p.a.inverse() * p.e));
    let mut rot = x0.rotation;
    let mut weak_turns = Vec::new();
    for _ in 0..2 {
        let (mut w, mut b) = (Matrix3::zeros(), Vector3::zeros());
        for p in kept() {
            let xi = (p.a.inverse() * p.e).rotation;
            w += p.turns;
            b += p.turns * (rot.inverse() * xi).scaled_axis();
        }
        let (step, weak) = solve_determined(&w, &b, n);
        weak_turns = weak;
        rot *= UnitQuaternion::from_scaled_axis(step);
    }
    // Translations: X.t_i = (A^-1 E).t in the marker frame; a slide along
    // s (mesh frame) moves it along X.R s. Solved about the plain mean.
    let (mut w, mut b) = (Matrix3::zeros(), Vector3::zeros());
    let r = rot.to_rotation_matrix();
    for p in kept() {
        let ws = r * p.slides * r.transpose();
        w += ws;
        b += ws * ((p.a.inverse() * p.e).translation.vector - x0.translation.vector);
    }
    let (dt, weak) = solve_determined(&w, &b, n);
    let weak_slides = weak.iter().map(|v| r.transpose() * v).collect();
    (
        Isometry3::from_parts(Translation3::from(x0.translation.vector + dt), rot),
        weak_turns,
        weak_slides,
    )
}

/// The chordal mean of the rotations (quaternions sign-aligned to the
/// first, summed, normalised) and the mean translation.
fn mean_pose(poses: impl Iterator<Item = Isometry3<f64>>) -> Isometry3<f64> {
    let (mut q, mut t, mut n) = (
        Quaternion::new(0.0, 0.0, 0.0, 0.0),
        Vector3::zeros(),
        0usize,
    );
    let mut first: Option<Quaternion<f64>> = None;
    for p in poses {
        let pq = *p.rotation.quaternion();
        let f = *first.get_or_insert(pq);
        q += if f.dot(&pq) < 0.0 { -pq } else { pq };
        t += p.translation.vector;
        n += 1;
    }
    if n == 0 {
        return Isometry3::identity();
    }
    Isometry3::from_parts(
        Translation3::from(t / n as f64),
        UnitQuaternion::from_quaternion(q),
    )
}

/// Golden-section minimum of `f` on `[a, b]` to `tol`.
fn golden(f: impl Fn(f64) -> f64, mut a: f64, mut b: f64, tol: f64) -> f64 {
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut c, mut d) = (b - g * (b - a), a + g * (b - a));
    let (mut fc, mut fd) = (f(c), f(d));
    while b - a > tol {
        if fc < fd {
            (b, d, fd) = (d, c, fc);
            c = b - g * (b - a);
            fc = f(c);
        } else {
            (a, c, fc) = (c, d, fd);
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    0.5 * (a + b)
}
