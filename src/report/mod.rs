//! Metrics that compare an estimated trajectory with a reference one, the
//! way evo does: timestamp association ([`associate`]), Umeyama alignment
//! without scale ([`umeyama_se3`]), absolute pose error statistics
//! ([`ape`]), plus the pose-tracking figures of `pose-replay` (per-axis
//! RMSE, rotation error, ADD-S: [`add_s`], [`Stats`]) and the clock and
//! rigid-body offsets of a recording's motion capture, estimated from the
//! track ([`calibrate`](calibrate::calibrate)).
//!
//! Owns: pure functions on poses and stamps. Doesn't own: file I/O (TUM
//! files are read and written by `recording::tum`), the perception pipeline
//! (`perception`), plotting (the CLI).

use nalgebra::{Isometry3, Matrix3, Point3, Translation3, UnitQuaternion, Vector3};

use crate::recording::tum::TumPose;

pub mod calibrate;

/// Summary statistics of a list of non-negative errors, as evo prints them
/// (`std` is the population standard deviation, like `numpy.std`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stats {
    /// Root mean square.
    pub rmse: f64,
    /// Mean.
    pub mean: f64,
    /// Median (mean of the two middle values for an even count).
    pub median: f64,
    /// Population standard deviation.
    pub std: f64,
    /// Smallest.
    pub min: f64,
    /// Largest.
    pub max: f64,
    /// Sum of squares.
    pub sse: f64,
    /// Number of values.
    pub n: usize,
}

impl Stats {
    /// Statistics of `v`; `None` when `v` is empty.
    pub fn of(v: &[f64]) -> Option<Stats> {
        if v.is_empty() {
            return None;
        }
        let n = v.len() as f64;
        let sse: f64 = v.iter().map(|x| x * x).sum();
        let mean = v.iter().sum::<f64>() / n;
        let var = v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / n;
        let mut s = v.to_vec();
        s.sort_by(f64::total_cmp);
        let m = s.len() / 2;
        let median = if s.len() % 2 == 1 {
            s[m]
        } else {
            0.5 * (s[m - 1] + s[m])
        };
        Some(Stats {
            rmse: (sse / n).sqrt(),
            mean,
            median,
            std: var.sqrt(),
            min: s[0],
            max: s[s.len() - 1],
            sse,
            n: v.len(),
        })
    }
}

/// The nearest-rank `p`-th percentile (0 < p <= 100) of `sorted`
/// (ascending, not empty): the smallest value with at least `p` % of the
/// values at or below it.
pub fn nearest_rank(sorted: &[f64], p: f64) -> f64 {
    let n = sorted.len();
    sorted[(((p / 100.0) * n as f64).ceil() as usize).clamp(1, n.max(1)) - 1]
}

/// Pairs `(i_reference, i_estimate)` of poses whose stamps match, as evo's
/// `sync.associate_trajectories` does: walk the shorter trajectory (the
/// reference when both are equally long), take for each of its stamps the
/// nearest stamp of the longer one, keep the pair when the difference is at
/// most `max_diff` seconds. Pairs come in increasing order of the shorter
/// trajectory's stamps; a pose of the longer one may be used twice when
/// the shorter one is denser than `max_diff` (as in evo).
pub fn associate(
    reference: &[TumPose],
    estimate: &[TumPose],
    max_diff: f64,
) -> Vec<(usize, usize)> {
    let est_longer = estimate.len() > reference.len();
    let (short, long) = if est_longer {
        (reference, estimate)
    } else {
        (estimate, reference)
    };
    let mut out = Vec::new();
    for (i, p) in short.iter().enumerate() {
        // Stamps are strictly increasing (`tum::parse` checks): binary search.
        let k = long.partition_point(|q| q.t < p.t);
        let mut best: Option<(usize, f64)> = None;
        for j in [k.wrapping_sub(1), k] {
            if let Some(q) = long.get(j) {
                let d = (q.t - p.t).abs();
                // Ties go to the earlier stamp, like numpy's argmin.
                if best.is_none_or(|(_, bd)| d < bd) {
                    best = Some((j, d));
                }
            }
        }
        if let Some((j, d)) = best {
            if d <= max_diff {
                out.push(if est_longer { (i, j) } else { (j, i) });
            }
        }
    }
    out
}

/// The rigid transform `reference_from_estimate` minimising
/// `sum |y_i - (R x_i + t)|^2` (Umeyama 1991 without scale, as evo's
/// `align(correct_scale=False)`), for `x` = estimate positions and `y` =
/// reference positions. `None` for fewer than 3 points or a degenerate
/// (collinear) set.
pub fn umeyama_se3(x: &[Vector3<f64>], y: &[Vector3<f64>]) -> Option<Isometry3<f64>> {
    if x.len() != y.len() || x.len() < 3 {
        return None;
    }
    let n = x.len() as f64;
    let mx = x.iter().sum::<Vector3<f64>>() / n;
    let my = y.iter().sum::<Vector3<f64>>() / n;
    let mut cov = Matrix3::zeros();
    for (a, b) in x.iter().zip(y) {
        cov += (b - my) * (a - mx).transpose();
    }
    cov /= n;
    if !cov.iter().all(|c| c.is_finite()) {
        return None;
    }
    // Bounded: a 3x3 SVD converges in a few sweeps; 200 is a stop, not a tune.
    let svd = cov.try_svd(true, true, f64::EPSILON, 200)?;
    let (u, v_t) = (svd.u?, svd.v_t?);
    // Rank below 2: the rotation is not determined.
    let mut sv: Vec<f64> = svd.singular_values.iter().copied().collect();
    sv.sort_by(|a, b| b.total_cmp(a));
    if sv[1] <= 1e-12 * sv[0].max(1e-300) {
        return None;
    }
    let mut s = Matrix3::identity();
    if u.determinant() * v_t.determinant() < 0.0 {
        s[(2, 2)] = -1.0;
    }
    // u and v_t are orthonormal, so r is a rotation: no iterative
    // re-orthonormalisation (whose loop has no bound on bad input).
    let r = nalgebra::Rotation3::from_matrix_unchecked(u * s * v_t);
    let rot = UnitQuaternion::from_rotation_matrix(&r);
    if !rot.coords.iter().all(|c| c.is_finite()) {
        return None;
    }
    let t = my - rot * mx;
    Some(Isometry3::from_parts(Translation3::from(t), rot))
}

/// How to align the estimate before measuring [`ape`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Align {
    /// Use the poses as they are.
    None,
    /// Umeyama rigid alignment of the positions (evo's `--align`).
    Se3,
}

/// What went wrong computing an APE.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ApeError {
    /// No stamps matched.
    #[error("no estimate stamp is within {max_diff} s of a reference stamp (check the epochs)")]
    NoMatches {
        /// The association window (s).
        max_diff: f64,
    },
    /// A position too far out for the error statistics to stay finite.
    #[error("{which} pose {index} (t = {stamp}): a coordinate of {norm:e} m is beyond the {MAX_POSITION_M:e} m an APE accepts")]
    OutOfRange {
        /// "reference" or "estimate".
        which: &'static str,
        /// Index of the pose in its list.
        index: usize,
        /// Its stamp (s).
        stamp: f64,
        /// Its largest coordinate, in absolute value (m).
        norm: f64,
    },
    /// Alignment needs at least 3 non-collinear matched positions.
    #[error("cannot align: {matched} matched poses, need at least 3 not on one line")]
    Degenerate {
        /// Matched poses.
        matched: usize,
    },
}

/// The largest position (m) [`ape`] accepts: 1e9 m is wider than any
/// trajectory (UTM northings are below 1e7 m), and keeps every squared
/// error finite.
pub const MAX_POSITION_M: f64 = 1e9;

/// Absolute pose error of an estimate against a reference.
#[derive(Debug, Clone, PartialEq)]
pub struct Ape {
    /// Matched pairs `(i_reference, i_estimate)`.
    pub pairs: Vec<(usize, usize)>,
    /// `reference_from_estimate` applied to the estimate (identity for
    /// [`Align::None`]).
    pub alignment: Isometry3<f64>,
    /// Translation error (m) per pair.
    pub translation_errors: Vec<f64>,
    /// Statistics of `translation_errors` (evo's `ape -r trans_part`).
    pub translation: Stats,
    /// Statistics of the rotation error angle (degrees) per pair.
    pub rotation_deg: Stats,
}

/// APE: associate, optionally align, then the translation error
/// `|t_ref - t_est_aligned|` and rotation angle of `ref^-1 * est_aligned`.
pub fn ape(
    reference: &[TumPose],
    estimate: &[TumPose],
    align: Align,
    max_diff: f64,
) -> Result<Ape, ApeError> {
    for (which, list) in [("reference", reference), ("estimate", estimate)] {
        for (index, p) in list.iter().enumerate() {
            // The largest coordinate: a norm would overflow to inf first.
            let norm = p.pose.translation.vector.amax();
            if norm.is_nan() || norm > MAX_POSITION_M {
                return Err(ApeError::OutOfRange {
                    which,
                    index,
                    stamp: p.t,
                    norm,
                });
            }
        }
    }
    let pairs = associate(reference, estimate, max_diff);
    if pairs.is_empty() {
        return Err(ApeError::NoMatches { max_diff });
    }
    let alignment = match align {
        Align::None => Isometry3::identity(),
        Align::Se3 => {
            let x: Vec<_> = pairs
                .iter()
                .map(|&(_, j)| estimate[j].pose.translation.vector)
                .collect();
            let y: Vec<_> = pairs
                .iter()
                .map(|&(i, _)| reference[i].pose.translation.vector)
                .collect();
            umeyama_se3(&x, &y).ok_or(ApeError::Degenerate {
                matched: pairs.len(),
            })?
        }
    };
    let mut te = Vec::with_capacity(pairs.len());
    let mut re = Vec::with_capacity(pairs.len());
    for &(i, j) in &pairs {
        let r = reference[i].pose;
        let e = alignment * estimate[j].pose;
        te.push((r.translation.vector - e.translation.vector).norm());
        re.push((r.rotation.inverse() * e.rotation).angle().to_degrees());
    }
    // ok: pairs is not empty (checked above), so both lists are not empty.
    let translation = Stats::of(&te).ok_or(ApeError::NoMatches { max_diff })?;
    let rotation_deg = Stats::of(&re).ok_or(ApeError::NoMatches { max_diff })?;
    Ok(Ape {
        pairs,
        alignment,
        translation_errors: te,
        translation,
        rotation_deg,
    })
}

/// ADD-S (Hinterstoisser et al. 2012, the symmetric variant): the mean over
/// model points of the distance from the point under the estimated pose to
/// the nearest model point under the true pose. `model` in the object
/// frame; both poses `camera_from_object`. `None` for an empty model.
/// Brute force nearest neighbour: O(n^2); subsample large models first.
pub fn add_s(
    model: &[Point3<f64>],
    camera_from_object_true: &Isometry3<f64>,
    camera_from_object_est: &Isometry3<f64>,
) -> Option<f64> {
    if model.is_empty() {
        return None;
    }
    let truth: Vec<Point3<f64>> = model.iter().map(|p| camera_from_object_true * p).collect();
    let mut sum = 0.0;
    for p in model {
        let q = camera_from_object_est * p;
        let d2 = truth
            .iter()
            .map(|t| (t - q).norm_squared())
            .fold(f64::INFINITY, f64::min);
        sum += d2.sqrt();
    }
    Some(sum / model.len() as f64)
}

/// Pose interpolation lives with the pose stream type (`recording::tum`);
/// re-exported here, where the metrics use it.
pub use crate::recording::tum::interpolate;
