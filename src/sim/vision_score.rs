//! The pipeline vision's measurements in `fly` scored against the
//! simulator's truth, and the error model fitted to them. Evaluation only:
//! `sim::world` fills [`VisionErrors`] after the vision is done with each
//! frame, and nothing of it goes back into the loop.
//!
//! Owns: the scores and the fit ([`VisionErrors::calibration`]). Does not
//! own: the vision (`perception::pipeline`), the world, the error model's
//! use (`sim::world`, `sim::spec::VisionSpec`).

use nalgebra::Vector3;

/// The pipeline vision's measurements scored against the truth after the
/// vision is done with each frame (evaluation only: nothing of it goes back
/// into the loop). What calibrates the error model of `vision.mode =
/// "model"` ([`VisionErrors::calibration`]).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VisionErrors {
    /// Frames with the object's centre in the image and the depth range
    /// (the error model's visibility rule).
    pub in_view: usize,
    /// Of those, frames with a measurement.
    pub measured: usize,
    /// Per measured frame in view: range of the centre (m), the centre's
    /// error in the camera frame (m), the rotation error (rad).
    pub samples: Vec<(f64, [f64; 3], f64)>,
}

/// The error model's parameters fitted to [`VisionErrors`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct VisionCalibration {
    /// Frames in view.
    pub frames_in_view: usize,
    /// Measurements scored.
    pub measurements: usize,
    /// `vision.position_sigma_m`: per-axis sigma at 0 m (m).
    pub position_sigma_m: f64,
    /// `vision.position_sigma_per_m`: its growth per metre of range.
    pub position_sigma_per_m: f64,
    /// `vision.rotation_sigma_deg`: per-axis rotation sigma (deg).
    pub rotation_sigma_deg: f64,
    /// `vision.drop_rate`: in-view frames without a measurement.
    pub drop_rate: f64,
    /// `vision.outlier_rate`: measurements off by more than
    /// [`OUTLIER_M`] at the centre or [`OUTLIER_DEG`] in rotation (after
    /// a half turn is taken out).
    pub outlier_rate: f64,
    /// Measurements turned by more than 90 degrees from the truth: a
    /// near-symmetric object seen in depth (the clamp) fits as well turned
    /// half about an axis, a pose as good to grasp by. Their rotation error
    /// is taken from the half turn (`pi - angle`); not in the error model.
    pub half_turn_rate: f64,
}

/// A measurement's centre error beyond which it is an outlier (m).
pub const OUTLIER_M: f64 = 0.03;
/// A measurement's rotation error beyond which it is an outlier (deg).
pub const OUTLIER_DEG: f64 = 20.0;

impl VisionErrors {
    /// Add another run's scores.
    pub fn merge(&mut self, o: &VisionErrors) {
        self.in_view += o.in_view;
        self.measured += o.measured;
        self.samples.extend_from_slice(&o.samples);
    }

    /// Fit the error model: outliers counted and left out; the per-axis
    /// centre errors' absolute values regressed on range by least squares
    /// (for a zero-mean Gaussian E|e| = sigma sqrt(2/pi)), the rotation's
    /// per-axis sigma from the RMS angle (angle^2 sums three axes).
    pub fn calibration(&self) -> VisionCalibration {
        let half = std::f64::consts::FRAC_PI_2;
        let turned = self.samples.iter().filter(|s| s.2 > half).count();
        let folded: Vec<(f64, [f64; 3], f64)> = self
            .samples
            .iter()
            .map(|&(d, e, r)| {
                (
                    d,
                    e,
                    if r > half {
                        std::f64::consts::PI - r
                    } else {
                        r
                    },
                )
            })
            .collect();
        let inliers: Vec<&(f64, [f64; 3], f64)> = folded
            .iter()
            .filter(|(_, e, r)| {
                Vector3::from(*e).norm() <= OUTLIER_M && r.to_degrees() <= OUTLIER_DEG
            })
            .collect();
        let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        for (range, e, _) in &inliers {
            for a in e {
                n += 1.0;
                sx += range;
                sy += a.abs();
                sxx += range * range;
                sxy += range * a.abs();
            }
        }
        let k = (std::f64::consts::PI / 2.0).sqrt();
        let den = n * sxx - sx * sx;
        let (a, b) = if n >= 2.0 && den.abs() > 1e-12 {
            let b = (n * sxy - sx * sy) / den;
            ((sy - b * sx) / n, b)
        } else {
            (sy / n.max(1.0), 0.0)
        };
        // A negative intercept or slope is clipped, the other refitted.
        let (a, b) = if a < 0.0 {
            (0.0, sxy / sxx.max(1e-12))
        } else if b < 0.0 {
            (sy / n.max(1.0), 0.0)
        } else {
            (a, b)
        };
        let rot_ms =
            inliers.iter().map(|(_, _, r)| r * r).sum::<f64>() / inliers.len().max(1) as f64;
        let m = self.samples.len();
        VisionCalibration {
            frames_in_view: self.in_view,
            measurements: m,
            position_sigma_m: k * a,
            position_sigma_per_m: k * b,
            rotation_sigma_deg: (rot_ms / 3.0).sqrt().to_degrees(),
            drop_rate: 1.0 - self.measured as f64 / self.in_view.max(1) as f64,
            outlier_rate: (m - inliers.len()) as f64 / m.max(1) as f64,
            half_turn_rate: turned as f64 / m.max(1) as f64,
        }
    }
}
