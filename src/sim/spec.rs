//! The simulated world's settings, as a scenario file's sections carry
//! them: the object and its motion, the UAV's disturbances, the gripper,
//! the camera, the vision (the calibrated error model or the rendered
//! pipeline) and the injected faults, and [`SimSpec`], what a world is
//! built from. Owns the keys, their defaults and their serde form; the
//! ranges are checked by the scenario that holds them (`flight::scenario`).
//! Units: metres, seconds, degrees where the key says `_deg`, kilograms,
//! newtons.

use serde::{Deserialize, Serialize};

/// A 3-vector that must be given as exactly 3 numbers (serde's array
/// reader alone would take the first 3 of a longer list).
pub(crate) fn three<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; 3]>::try_from(v.as_slice())
        .map_err(|_| serde::de::Error::custom(format!("expected 3 numbers, got {}", v.len())))
}

/// Faults the simulated world injects, for robustness campaigns: each one
/// may fail a mission, none may break an invariant. Rates are per camera
/// frame, per control tick or per run as the key says; all are seeded.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FaultSpec {
    /// Share of camera frames that repeat the previous estimate, restamped
    /// (a frozen driver).
    pub frozen_frame_rate: f64,
    /// One camera blackout of this length (s), starting at a seeded time in
    /// the first half of the mission time limit.
    pub camera_blackout_s: f64,
    /// Share of control ticks whose UAV state estimate jumps by
    /// `estimate_glitch_m` in a random direction.
    pub estimate_glitch_rate: f64,
    /// Size of an estimate glitch (m).
    pub estimate_glitch_m: f64,
    /// Servo stalls per second and arm: one joint holds where it is for
    /// `servo_stall_s`.
    pub servo_stall_rate: f64,
    /// Length of a stall (s).
    pub servo_stall_s: f64,
    /// Joint commands take effect this late (s).
    pub command_latency_s: f64,
    /// Share of grasps that slip whatever the contacts (a pad that gives).
    pub slip_rate: f64,
    /// Share of runs with an emergency stop at a seeded time within the
    /// mission time limit.
    pub estop_rate: f64,
}

impl Default for FaultSpec {
    fn default() -> Self {
        FaultSpec {
            frozen_frame_rate: 0.0,
            camera_blackout_s: 0.0,
            estimate_glitch_rate: 0.0,
            estimate_glitch_m: 0.0,
            servo_stall_rate: 0.0,
            servo_stall_s: 0.0,
            command_latency_s: 0.0,
            slip_rate: 0.0,
            estop_rate: 0.0,
        }
    }
}

/// The object: mesh, mass, pose and motion (a crawler moving along a pipe is
/// a constant velocity and a yaw rate over a time window).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObjectSpec {
    /// Mesh file, relative to the scenario file (the binary resolves it;
    /// `--mesh` overrides it).
    pub mesh: Option<String>,
    /// Units of the mesh file: "m" or "mm".
    pub units: String,
    /// Mass (kg).
    pub mass_kg: f64,
    /// World position at t = 0 (m).
    #[serde(deserialize_with = "three")]
    pub position: [f64; 3],
    /// Heading about world z at t = 0 (deg).
    pub yaw_deg: f64,
    /// Uniform random offset of the start position per seed, each axis in
    /// [-j, j] (m; z is not jittered).
    pub position_jitter_m: f64,
    /// Uniform random offset of the start heading per seed (deg).
    pub yaw_jitter_deg: f64,
    /// World velocity while moving (m/s).
    #[serde(deserialize_with = "three")]
    pub velocity: [f64; 3],
    /// Turn rate about world z while moving (deg/s).
    pub yaw_rate_deg_s: f64,
    /// When the motion starts (s).
    pub motion_start_s: f64,
    /// How long it lasts (s).
    pub motion_duration_s: f64,
}

impl Default for ObjectSpec {
    fn default() -> Self {
        ObjectSpec {
            mesh: None,
            units: "m".into(),
            mass_kg: 0.2,
            position: [3.0, 0.0, 1.2],
            yaw_deg: 0.0,
            position_jitter_m: 0.0,
            yaw_jitter_deg: 0.0,
            velocity: [0.0, 0.0, 0.0],
            yaw_rate_deg_s: 0.0,
            motion_start_s: 0.0,
            motion_duration_s: 1e9,
        }
    }
}

/// The UAV: home, take-off, position-controller limits, disturbances.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct UavSpec {
    /// Where the body starts and lands (world, m).
    #[serde(deserialize_with = "three")]
    pub home: [f64; 3],
    /// Take-off height above home (m).
    pub takeoff_height_m: f64,
    /// Hover oscillation amplitude (m; with roll, pitch and yaw wobble, see
    /// `sim::motion::Hover`).
    pub oscillation_m: f64,
    /// Hover oscillation frequency (Hz).
    pub oscillation_hz: f64,
    /// Wind gusts: standard deviation of the gust acceleration (m/s^2, an
    /// Ornstein-Uhlenbeck process per axis).
    pub gust_accel: f64,
    /// Correlation time of the gusts (s).
    pub gust_tau_s: f64,
    /// Position controller speed limit (m/s).
    pub max_speed: f64,
    /// Position controller acceleration limit (m/s^2).
    pub max_accel: f64,
    /// Standard deviation of the autopilot's position estimate (m), white
    /// per control tick.
    pub pose_sigma_m: f64,
    /// Drift of the autopilot's position estimate: a random walk per axis
    /// (m per square-root second). The camera's pose comes from this
    /// estimate, never from the truth.
    pub pose_drift_m_per_sqrt_s: f64,
    /// Where the object sits in the body frame when the UAV observes it
    /// from the initial waypoint (m).
    #[serde(deserialize_with = "three")]
    pub observe_offset: [f64; 3],
}

impl Default for UavSpec {
    fn default() -> Self {
        UavSpec {
            home: [0.0, 0.0, 0.0],
            takeoff_height_m: 2.0,
            oscillation_m: 0.0,
            oscillation_hz: 1.0,
            gust_accel: 0.0,
            gust_tau_s: 1.5,
            max_speed: 1.0,
            max_accel: 2.0,
            pose_sigma_m: 0.0,
            pose_drift_m_per_sqrt_s: 0.0,
            observe_offset: [0.8, 0.0, -0.6],
        }
    }
}

/// The gripper on both arms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperSpec {
    /// Gripper description (JSON, models/gripper_strong.json when absent).
    pub file: Option<String>,
    /// Largest normal force of one gripper (N).
    pub force_n: f64,
    /// Time to close from open (s).
    pub close_time_s: f64,
}

impl Default for GripperSpec {
    fn default() -> Self {
        GripperSpec {
            file: None,
            force_n: 20.0,
            close_time_s: 0.2,
        }
    }
}

/// The RGB-D camera.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraSpec {
    /// Frame rate (Hz).
    pub rate_hz: f64,
    /// Mount pitch below the body's forward axis (deg).
    pub pitch_deg: f64,
    /// Nearest depth (m).
    pub min_range_m: f64,
    /// Farthest detection (m).
    pub max_range_m: f64,
}

impl Default for CameraSpec {
    fn default() -> Self {
        CameraSpec {
            rate_hz: 30.0,
            pitch_deg: 40.0,
            min_range_m: 0.2,
            max_range_m: 2.5,
        }
    }
}

/// The vision of the simulated camera (see `sim::world`). The error
/// model's defaults are the pipeline's own errors in `fly`, fitted by
/// `sim::world::VisionErrors::calibration` over `aerograsp fly --scenario
/// datasets/scenarios/clamp_moving.toml --runs 40 --json`
/// (`vision_calibration`: 32,201 measurements in 33,113 frames in view;
/// 0.45 mm + 0.11 mm/m per axis, 0.134 deg, 2.8 % dropped, 3.4 %
/// outliers, and 36 % half turns of the near-symmetric clamp, which the
/// model leaves out), rounded up. The renderer's depth noise is the D435
/// model's; a real camera's errors are larger (BENCHMARKS.md, pose replay).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionSpec {
    /// How the camera's estimates are made ([`VisionMode`]).
    pub mode: VisionMode,
    /// Position noise per axis at 0 m (m).
    pub position_sigma_m: f64,
    /// Position noise growth per metre of range (m/m).
    pub position_sigma_per_m: f64,
    /// Rotation noise per axis (deg).
    pub rotation_sigma_deg: f64,
    /// Share of frames with no estimate (detector miss, ICP rejected).
    pub drop_rate: f64,
    /// Share of frames with a wrong estimate (5 cm / 20 deg off).
    pub outlier_rate: f64,
    /// "pipeline": the detector (ONNX, relative to the scenario file) whose
    /// best box of `class` seeds a cold start. Without one the box is the
    /// prior region's (`prior_radius_m` about `object.position`, projected
    /// through the estimated camera pose).
    pub detector: Option<String>,
    /// "pipeline": the detector's class that is the object (default: the
    /// class named like the mesh).
    pub class: Option<String>,
    /// "pipeline" without a detector: how far from `object.position` the
    /// object may be (m), besides its own radius.
    pub prior_radius_m: f64,
    /// "pipeline": run the tracker's projective refinement after the ICP
    /// (pose-replay's default, for range). Off by default here: on
    /// `fly --runs 10` of clamp_moving it took 6 of the 8 ms a frame was
    /// perceived in, and without it the measurements were as good to grasp
    /// by (0.37 mm per axis, 0.2 % outliers, against 0.08 mm + 0.11 mm/m
    /// and 3 % with it; 10 of 10 grasped either way; 40 runs without it:
    /// 39 grasped, 3.3x real time per core).
    pub refine: bool,
}

impl Default for VisionSpec {
    fn default() -> Self {
        VisionSpec {
            mode: VisionMode::Pipeline,
            // Calibrated on the pipeline (see VisionSpec's doc).
            position_sigma_m: 0.0005,
            position_sigma_per_m: 0.0002,
            rotation_sigma_deg: 0.15,
            drop_rate: 0.03,
            outlier_rate: 0.035,
            detector: None,
            class: None,
            prior_radius_m: 0.3,
            refine: false,
        }
    }
}

/// How the simulated camera's estimates are made (`vision.mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VisionMode {
    /// Render every frame and perceive it with `perception::pipeline`
    /// (detector or prior box, cold start, tracker) from the images and
    /// the autopilot's estimate alone, as pose-replay does on a bag.
    #[default]
    Pipeline,
    /// The calibrated error model of [`VisionSpec`] (fast; Monte Carlo).
    Model,
}

impl VisionMode {
    /// The name a scenario file and `--vision` use.
    pub fn as_str(self) -> &'static str {
        match self {
            VisionMode::Pipeline => "pipeline",
            VisionMode::Model => "model",
        }
    }
}

impl std::str::FromStr for VisionMode {
    type Err = String;
    /// By the serde form's names (one list of names, not two).
    fn from_str(s: &str) -> Result<Self, String> {
        use serde::de::value::{Error, StrDeserializer};
        VisionMode::deserialize(StrDeserializer::<Error>::new(s)).map_err(|e| e.to_string())
    }
}

/// What a simulated world is built from: the sections of a scenario the
/// world reads, and the two figures it takes from the others.
#[derive(Debug, Clone, PartialEq)]
pub struct SimSpec {
    /// The object and its motion.
    pub object: ObjectSpec,
    /// The UAV and its disturbances.
    pub uav: UavSpec,
    /// The gripper.
    pub gripper: GripperSpec,
    /// The camera.
    pub camera: CameraSpec,
    /// The vision.
    pub vision: VisionSpec,
    /// The injected faults.
    pub faults: FaultSpec,
    /// The servos' top speed (rad/s).
    pub max_joint_speed: f64,
    /// The mission time limit (s): a camera blackout starts in its first half.
    pub timeout_s: f64,
}
