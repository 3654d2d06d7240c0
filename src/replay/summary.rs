//! The report of a replay, as `pose-replay --json` prints it: the
//! scores and counts of the track (`replay::Scores`, `replay::tally`),
//! what was read and how, the offsets calibrated, and the time per stage.
//! Owns the report's shape; not the figures in it (`replay::run`).

use serde::Serialize;

use super::run::ReplayOptions;
use super::tally::{DetectorTally, Tally};
use super::{Observability, Scores};
use crate::perception::tracker::StageTimes;
use crate::recording::discover::Topics;
use crate::report::calibrate::Offsets;

/// The report of a replay, as `pose-replay --json` prints it.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayReport {
    /// The recording.
    pub bag: String,
    /// The mesh.
    pub mesh: String,
    /// Depth frames that did not decode.
    pub frames_undecoded_depth: usize,
    /// Colour frames that did not decode.
    pub frames_undecoded_color: usize,
    /// Seeded from the truth.
    pub init_from_mocap: bool,
    /// `"mocap"` or `"detector_cold_start"`.
    pub seed: &'static str,
    /// Cold starts run.
    pub cold_starts: usize,
    /// Their time (ms).
    pub cold_start_ms: Option<MeanMax>,
    /// First lock minus first in view (s).
    pub lock_delay_s: Option<f64>,
    /// The mocap gap bridged (s).
    pub max_gap_s: f64,
    /// The mocap clock minus the camera clock used for scoring (s).
    pub time_offset_s: f64,
    /// The estimated offsets, when asked for.
    pub calibration: Option<CalibrationReport>,
    /// The topics read.
    pub topics: TopicsReport,
    /// The TF frames of the camera mount.
    pub frames_tf: FramesReport,
    /// Filtered in the world frame.
    pub ego_motion: bool,
    /// The hold ratio.
    pub hold_degenerate: f64,
    /// The correspondence metric's ray scale.
    pub ray_scale: f64,
    /// The frames were remapped onto the camera's pinhole twin.
    pub undistorted: bool,
    /// The projective refinement ran.
    pub refine: bool,
    /// The motions the geometry left unfixed.
    pub observability: Observability,
    /// How the detector's boxes were used (`None` without a detector).
    pub detector: Option<DetectorReport>,
    /// Time per frame (ms).
    pub ms_per_frame: MsPerFrame,
    /// The errors against the truth.
    #[serde(flatten)]
    pub scores: Scores,
    /// What the tracker did.
    #[serde(flatten)]
    pub tally: Tally,
}

/// A mean and a maximum.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MeanMax {
    /// Mean.
    pub mean: f64,
    /// Maximum.
    pub max: f64,
}

/// The offsets estimated by the calibration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CalibrationReport {
    /// The clock offset was searched.
    pub time_offset_estimated: bool,
    /// The object's rigid-body offset was estimated.
    pub object_estimated: bool,
    /// The mocap marker in the mesh's frame.
    pub mesh_from_marker: PoseReport,
    /// Trimmed RMS residual (mm).
    pub residual_mm: f64,
    /// Frames used.
    pub frames: usize,
    /// Axes the frames did not fix a turn about (object frame).
    pub undetermined_turns_object: Vec<[f64; 3]>,
    /// Directions the frames did not fix a slide along.
    pub undetermined_slides_object: Vec<[f64; 3]>,
}

/// A rigid transform, and its size.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PoseReport {
    /// Translation (m).
    pub t: [f64; 3],
    /// Rotation.
    pub q_xyzw: [f64; 4],
    /// |t| (mm).
    pub translation_mm: f64,
    /// The rotation's angle (degrees).
    pub rotation_deg: f64,
}

/// The topics a replay read.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TopicsReport {
    /// Colour images.
    pub color: String,
    /// Depth images.
    pub depth: String,
    /// The depth camera's info.
    pub camera_info: String,
    /// The object's motion capture.
    pub mocap_object: String,
    /// The UAV's motion capture.
    pub mocap_uav: String,
}

/// Where the camera mount came from.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FramesReport {
    /// The UAV's TF frame.
    pub body: String,
    /// The camera's optical frame.
    pub camera: String,
    /// The chain is static.
    #[serde(rename = "static")]
    pub is_static: bool,
    /// The chain's frames.
    pub chain: Vec<String>,
    /// `"tf"` or `"--body-from-camera"`.
    pub from: &'static str,
}

/// The detector's counts, and which detector.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DetectorReport {
    /// The counts.
    #[serde(flatten)]
    pub counts: DetectorTally,
    /// The model file.
    pub model: String,
    /// The class tracked.
    pub class: Option<usize>,
}

/// Milliseconds per frame in each stage.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct MsPerFrame {
    /// Decoding and undistortion.
    pub decode: f64,
    /// The tracker's stages.
    #[serde(flatten)]
    pub stages: StageTimes,
    /// All of the above.
    pub total: f64,
    /// The detector (not in the total).
    pub detector: f64,
}

impl From<&Topics> for TopicsReport {
    fn from(t: &Topics) -> TopicsReport {
        TopicsReport {
            color: t.color.clone(),
            depth: t.depth.clone(),
            camera_info: t.camera_info.clone(),
            mocap_object: t.mocap_object.clone(),
            mocap_uav: t.mocap_uav.clone(),
        }
    }
}

/// The report of the offsets `c` that `o` asked to estimate.
pub(super) fn calibration_report(o: &ReplayOptions, c: &Offsets) -> CalibrationReport {
    let mfm = c.marker_from_mesh.inverse();
    let q = mfm.rotation.quaternion();
    CalibrationReport {
        time_offset_estimated: o.clock.search_range().is_some(),
        object_estimated: o.calibrate_object,
        mesh_from_marker: PoseReport {
            t: [mfm.translation.x, mfm.translation.y, mfm.translation.z],
            q_xyzw: [q.i, q.j, q.k, q.w],
            translation_mm: mfm.translation.vector.norm() * 1e3,
            rotation_deg: mfm.rotation.angle().to_degrees(),
        },
        residual_mm: c.residual_m * 1e3,
        frames: c.frames,
        undetermined_turns_object: c
            .undetermined_turns
            .iter()
            .map(|v| [v.x, v.y, v.z])
            .collect(),
        undetermined_slides_object: c
            .undetermined_slides
            .iter()
            .map(|v| [v.x, v.y, v.z])
            .collect(),
    }
}
