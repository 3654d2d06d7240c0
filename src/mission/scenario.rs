//! Mission scenario files (TOML): the object and its motion, the UAV's
//! disturbances, the arms, gripper, camera and vision model, and the mission
//! limits. Owns parsing (from text; the binary reads the file) and
//! validation with one-line errors; unknown keys are errors. Does not own
//! what the values do (see `sim::world` and `mission`).
//!
//! Every key has a documented default (`Scenario::default()`), so an empty
//! file is the default scenario. Units: metres, seconds, degrees where the
//! key says `_deg`, kilograms, newtons.

use serde::{Deserialize, Serialize};

/// Why a scenario was refused.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ScenarioError {
    /// Not TOML, an unknown key or a wrong type.
    #[error("{file}: {message}")]
    Parse {
        /// The file named in the message.
        file: String,
        /// What the TOML reader said (one line).
        message: String,
    },
    /// A value out of its range.
    #[error("{file}: {key} = {value}: {why}")]
    Range {
        /// The file.
        file: String,
        /// The key, dotted.
        key: String,
        /// The value as given.
        value: String,
        /// What is wrong.
        why: String,
    },
}

/// A 3-vector that must be given as exactly 3 numbers (serde's array
/// reader alone would take the first 3 of a longer list).
fn three<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; 3]>::try_from(v.as_slice())
        .map_err(|_| serde::de::Error::custom(format!("expected 3 numbers, got {}", v.len())))
}

/// The whole scenario.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Scenario {
    /// A name for reports.
    pub name: String,
    /// The object and its motion.
    pub object: ObjectSpec,
    /// The UAV and its disturbances.
    pub uav: UavSpec,
    /// The arms.
    pub arms: ArmsSpec,
    /// The gripper.
    pub gripper: GripperSpec,
    /// The camera.
    pub camera: CameraSpec,
    /// The vision model.
    pub vision: VisionSpec,
    /// Mission limits and grasp switching.
    pub mission: MissionSpec,
    /// Faults injected into the simulated world (all off by default).
    pub faults: FaultSpec,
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

/// The arms.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmsSpec {
    /// "4dof", "6dof", or a .urdf / .dh.json file (relative to the scenario).
    pub model: String,
    /// Joint speed limit (rad/s) the arm controller enforces.
    pub max_joint_speed: f64,
    /// Joint acceleration limit (rad/s^2) the arm controller enforces
    /// (the emergency stop is exempt: it freezes the joints at once).
    pub max_joint_accel: f64,
    /// Where the UAV holds the object in its body frame while grasping (m).
    #[serde(deserialize_with = "three")]
    pub grasp_position: [f64; 3],
    /// The object's heading in the body frame while grasping (deg): the UAV
    /// turns to it before the approach.
    pub grasp_yaw_deg: f64,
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
    /// "pipeline" (the default): render every frame and perceive it with
    /// `perception::pipeline` (detector or prior box, cold start, tracker)
    /// from the images and the autopilot's estimate alone, as pose-replay
    /// does on a bag; "model": the calibrated error model below (fast;
    /// Monte Carlo).
    pub mode: String,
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

/// Mission limits and the grasp-switching policy.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MissionSpec {
    /// Control rate (Hz).
    pub control_hz: f64,
    /// Mission time limit (s of sim time).
    pub timeout_s: f64,
    /// Ranked dual grasps kept from a plan.
    pub top: usize,
    /// Re-checks of the current grasp per second (the paper's second thread).
    pub check_hz: f64,
    /// Consecutive failed re-checks before switching (hysteresis).
    pub switch_after: usize,
    /// Least time between two switches (s).
    pub switch_dwell_s: f64,
    /// Grasp attempts before the planner gives up.
    pub grasp_attempts: usize,
    /// Emergency stop at this time (s), for tests and drills.
    pub estop_at_s: Option<f64>,
    /// Grid spacing of the contact database (m).
    pub resolution_m: f64,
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

impl Default for ArmsSpec {
    fn default() -> Self {
        ArmsSpec {
            model: "6dof".into(),
            max_joint_speed: 5.0,
            max_joint_accel: 50.0,
            grasp_position: [0.35, 0.0, -0.25],
            grasp_yaw_deg: 0.0,
        }
    }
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

impl Default for VisionSpec {
    fn default() -> Self {
        VisionSpec {
            mode: "pipeline".into(),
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

impl Default for MissionSpec {
    fn default() -> Self {
        MissionSpec {
            control_hz: 100.0,
            timeout_s: 90.0,
            top: 20,
            check_hz: 10.0,
            switch_after: 8,
            switch_dwell_s: 0.5,
            grasp_attempts: 5,
            estop_at_s: None,
            resolution_m: 0.005,
        }
    }
}

impl Default for Scenario {
    fn default() -> Self {
        Scenario {
            name: "default".into(),
            object: ObjectSpec::default(),
            uav: UavSpec::default(),
            arms: ArmsSpec::default(),
            gripper: GripperSpec::default(),
            camera: CameraSpec::default(),
            vision: VisionSpec::default(),
            mission: MissionSpec::default(),
            faults: FaultSpec::default(),
        }
    }
}

impl Scenario {
    /// Parse and validate `text`; `file` names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.into(),
            message: e.message().replace('\n', " "),
        })?;
        s.validate(file)?;
        Ok(s)
    }

    /// Check every range; the first failure is the error.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let bad = |key: &str, value: String, why: &str| ScenarioError::Range {
            file: file.into(),
            key: key.into(),
            value,
            why: why.into(),
        };
        // Every number has a range that a real flight could have: a value
        // outside it is refused here, with its key, instead of flying a
        // simulation that never ends (1e300 Hz) or never moves (1e-6 m/s).
        // (key, value, low, high); a low of 0 is exclusive for `positive`.
        let positive: [(&str, f64, f64); 12] = [
            ("object.mass_kg", self.object.mass_kg, 100.0),
            ("uav.takeoff_height_m", self.uav.takeoff_height_m, 100.0),
            ("uav.gust_tau_s", self.uav.gust_tau_s, 100.0),
            ("arms.max_joint_speed", self.arms.max_joint_speed, 100.0),
            ("arms.max_joint_accel", self.arms.max_joint_accel, 1e4),
            ("gripper.force_n", self.gripper.force_n, 1000.0),
            ("gripper.close_time_s", self.gripper.close_time_s, 60.0),
            ("mission.timeout_s", self.mission.timeout_s, 3600.0),
            ("camera.min_range_m", self.camera.min_range_m, 100.0),
            ("camera.max_range_m", self.camera.max_range_m, 100.0),
            ("mission.check_hz", self.mission.check_hz, 1000.0),
            ("mission.resolution_m", self.mission.resolution_m, 0.1),
        ];
        for (k, v, hi) in positive {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(bad(
                    k,
                    v.to_string(),
                    &format!("must be a positive number up to {hi}"),
                ));
            }
        }
        let f = &self.faults;
        let ranged: [(&str, f64, f64, f64); 34] = [
            ("faults.frozen_frame_rate", f.frozen_frame_rate, 0.0, 1.0),
            ("faults.camera_blackout_s", f.camera_blackout_s, 0.0, 3600.0),
            (
                "faults.estimate_glitch_rate",
                f.estimate_glitch_rate,
                0.0,
                1.0,
            ),
            ("faults.estimate_glitch_m", f.estimate_glitch_m, 0.0, 10.0),
            ("faults.servo_stall_rate", f.servo_stall_rate, 0.0, 100.0),
            ("faults.servo_stall_s", f.servo_stall_s, 0.0, 60.0),
            ("faults.command_latency_s", f.command_latency_s, 0.0, 1.0),
            ("faults.slip_rate", f.slip_rate, 0.0, 1.0),
            ("faults.estop_rate", f.estop_rate, 0.0, 1.0),
            ("uav.max_speed", self.uav.max_speed, 0.05, 20.0),
            ("uav.max_accel", self.uav.max_accel, 0.1, 50.0),
            ("camera.rate_hz", self.camera.rate_hz, 1.0, 120.0),
            ("mission.control_hz", self.mission.control_hz, 10.0, 1000.0),
            (
                "object.position_jitter_m",
                self.object.position_jitter_m,
                0.0,
                10.0,
            ),
            (
                "object.yaw_jitter_deg",
                self.object.yaw_jitter_deg,
                0.0,
                180.0,
            ),
            (
                "object.motion_start_s",
                self.object.motion_start_s,
                0.0,
                1e9,
            ),
            (
                "object.motion_duration_s",
                self.object.motion_duration_s,
                0.0,
                1e9,
            ),
            ("object.yaw_deg", self.object.yaw_deg, -360.0, 360.0),
            (
                "object.yaw_rate_deg_s",
                self.object.yaw_rate_deg_s,
                -360.0,
                360.0,
            ),
            ("uav.oscillation_m", self.uav.oscillation_m, 0.0, 1.0),
            ("uav.oscillation_hz", self.uav.oscillation_hz, 0.0, 20.0),
            ("uav.gust_accel", self.uav.gust_accel, 0.0, 20.0),
            ("uav.pose_sigma_m", self.uav.pose_sigma_m, 0.0, 1.0),
            (
                "uav.pose_drift_m_per_sqrt_s",
                self.uav.pose_drift_m_per_sqrt_s,
                0.0,
                1.0,
            ),
            (
                "vision.prior_radius_m",
                self.vision.prior_radius_m,
                0.01,
                10.0,
            ),
            ("arms.grasp_yaw_deg", self.arms.grasp_yaw_deg, -360.0, 360.0),
            ("camera.pitch_deg", self.camera.pitch_deg, -90.0, 90.0),
            (
                "vision.position_sigma_m",
                self.vision.position_sigma_m,
                0.0,
                1.0,
            ),
            (
                "vision.position_sigma_per_m",
                self.vision.position_sigma_per_m,
                0.0,
                1.0,
            ),
            (
                "vision.rotation_sigma_deg",
                self.vision.rotation_sigma_deg,
                0.0,
                180.0,
            ),
            ("vision.drop_rate", self.vision.drop_rate, 0.0, 0.999),
            ("vision.outlier_rate", self.vision.outlier_rate, 0.0, 0.999),
            (
                "mission.switch_dwell_s",
                self.mission.switch_dwell_s,
                0.0,
                3600.0,
            ),
            (
                "mission.estop_at_s",
                self.mission.estop_at_s.unwrap_or(0.0),
                0.0,
                3600.0,
            ),
        ];
        for (k, v, lo, hi) in ranged {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(bad(k, v.to_string(), &format!("must be in [{lo}, {hi}]")));
            }
        }
        for (k, v, hi) in [
            ("object.position", &self.object.position, 1000.0),
            ("object.velocity", &self.object.velocity, 20.0),
            ("uav.home", &self.uav.home, 1000.0),
            ("uav.observe_offset", &self.uav.observe_offset, 10.0),
            ("arms.grasp_position", &self.arms.grasp_position, 10.0),
        ] {
            if !v.iter().all(|x| x.is_finite() && x.abs() <= hi) {
                return Err(bad(
                    k,
                    format!("{v:?}"),
                    &format!("must be 3 finite numbers within +-{hi}"),
                ));
            }
        }
        for (k, v, hi) in [
            ("mission.top", self.mission.top, 1000),
            ("mission.switch_after", self.mission.switch_after, 10_000),
            ("mission.grasp_attempts", self.mission.grasp_attempts, 1000),
        ] {
            if v == 0 || v > hi {
                return Err(bad(k, v.to_string(), &format!("must be 1 to {hi}")));
            }
        }
        if !(self.camera.min_range_m > 0.0 && self.camera.max_range_m > self.camera.min_range_m) {
            return Err(bad(
                "camera.max_range_m",
                self.camera.max_range_m.to_string(),
                "must exceed camera.min_range_m > 0",
            ));
        }
        if self.vision.mode != "model" && self.vision.mode != "pipeline" {
            return Err(bad(
                "vision.mode",
                self.vision.mode.clone(),
                "must be \"model\" or \"pipeline\"",
            ));
        }
        if self.object.units != "m" && self.object.units != "mm" {
            return Err(bad(
                "object.units",
                self.object.units.clone(),
                "must be \"m\" or \"mm\"",
            ));
        }
        if self.mission.check_hz > self.mission.control_hz {
            return Err(bad(
                "mission.check_hz",
                self.mission.check_hz.to_string(),
                "must be in (0, mission.control_hz]",
            ));
        }
        Ok(())
    }
}
