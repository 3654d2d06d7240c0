//! The settings of a registration ([`IcpParams`], serde: a scenario or a
//! JSON file can carry them), their check, and what can go wrong
//! ([`IcpError`]). Owns no computation.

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
    /// target's cell index is rebuilt in that metric for each call (its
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

pub(super) fn yes() -> bool {
    true
}

pub(super) fn one() -> f64 {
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
    Cloud(#[from] super::super::cloud::CloudError),
}

pub(super) fn check_params(p: &IcpParams) -> Result<(), IcpError> {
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
