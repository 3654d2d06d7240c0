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
//! absolute poses, which the mocap gives): the chordal mean of the
//! rotations and the mean of the translations, over the frames whose
//! residual is not among the worst fifth, twice. `dt` is the one that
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

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

use crate::recording::tum::TumPose;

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
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Offsets {
    /// The mocap clock minus the camera clock (s).
    pub clock_s: f64,
    /// The mesh's frame in the mocap rigid body's.
    pub marker_from_mesh: Isometry3<f64>,
    /// Trimmed RMS residual at the estimate (position and lever-weighted
    /// rotation, metres).
    pub residual_m: f64,
    /// Frames used.
    pub frames: usize,
}

/// Fewest frames a calibration is made from.
pub const MIN_FRAMES: usize = 10;

/// Estimates the offsets (see the module doc) from the tracked poses
/// `estimates` (camera time, `camera_from_mesh`) and `truth(t)`, the
/// mocap's `camera_from_marker` at mocap time `t` (`None` where it has no
/// sample). Only frames with truth over the whole clock range are used;
/// `None` with fewer than [`MIN_FRAMES`] of them.
pub fn calibrate(
    estimates: &[TumPose],
    truth: impl Fn(f64) -> Option<Isometry3<f64>>,
    opts: &CalibrateOptions,
) -> Option<Offsets> {
    let (lo, hi) = opts.clock_range_s.unwrap_or((opts.clock_s, opts.clock_s));
    if !(lo <= hi && lo.is_finite() && hi.is_finite()) {
        return None;
    }
    let frames: Vec<&TumPose> = estimates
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
    let fit = |dt: f64| -> (f64, Isometry3<f64>) {
        let pairs: Vec<(Isometry3<f64>, Isometry3<f64>)> = frames
            .iter()
            .filter_map(|e| Some((truth(e.t + dt)?, e.pose)))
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
    let (residual_m, marker_from_mesh) = fit(clock_s);
    Some(Offsets {
        clock_s,
        marker_from_mesh,
        residual_m,
        frames: frames.len(),
    })
}

/// The residual of each pair under `x`: `|E.t - (A X).t|^2 + (lever
/// angle)^2`.
fn residuals2(
    pairs: &[(Isometry3<f64>, Isometry3<f64>)],
    x: &Isometry3<f64>,
    lever: f64,
) -> Vec<f64> {
    pairs
        .iter()
        .map(|(a, e)| {
            let p = a * x;
            let dp = (e.translation.vector - p.translation.vector).norm_squared();
            let ang = (p.rotation.inverse() * e.rotation).angle() * lever;
            dp + ang * ang
        })
        .collect()
}

/// The trimmed RMS (the best four fifths) of squared residuals.
fn trimmed_rms(mut r2: Vec<f64>) -> f64 {
    r2.sort_by(f64::total_cmp);
    let keep = (r2.len() * 4).div_ceil(5).max(1).min(r2.len());
    (r2[..keep].iter().sum::<f64>() / keep as f64).sqrt()
}

/// The best `X` for the pairs `(A_i, E_i)` and its trimmed RMS residual.
fn solve_object(
    pairs: &[(Isometry3<f64>, Isometry3<f64>)],
    opts: &CalibrateOptions,
) -> (f64, Isometry3<f64>) {
    let mut x = Isometry3::identity();
    if pairs.is_empty() {
        return (f64::INFINITY, x);
    }
    if opts.object {
        let mut keep: Vec<bool> = vec![true; pairs.len()];
        for _ in 0..3 {
            x = mean_pose(
                pairs
                    .iter()
                    .zip(&keep)
                    .filter(|(_, k)| **k)
                    .map(|((a, e), _)| a.inverse() * e),
            );
            let r2 = residuals2(pairs, &x, opts.lever_m);
            let mut s = r2.clone();
            s.sort_by(f64::total_cmp);
            let cut = s[(s.len() * 4).div_ceil(5).saturating_sub(1).min(s.len() - 1)];
            keep = r2.iter().map(|r| *r <= cut).collect();
        }
    }
    (trimmed_rms(residuals2(pairs, &x, opts.lever_m)), x)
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
