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
    pub position: [f64; 3],
    /// Heading about world z at t = 0 (deg).
    pub yaw_deg: f64,
    /// Uniform random offset of the start position per seed, each axis in
    /// [-j, j] (m; z is not jittered).
    pub position_jitter_m: f64,
    /// Uniform random offset of the start heading per seed (deg).
    pub yaw_jitter_deg: f64,
    /// World velocity while moving (m/s).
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
    /// Standard deviation of the autopilot's position estimate (m).
    pub pose_sigma_m: f64,
    /// Where the object sits in the body frame when the UAV observes it
    /// from the initial waypoint (m).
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

/// The vision model of the simulated camera (see `sim::world`): the
/// pose-replay pipeline's errors, as measured on sim-record bags.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VisionSpec {
    /// "model": the calibrated error model below (fast; Monte Carlo);
    /// "pipeline": render every frame and track it with
    /// `perception::tracker` (crop, ICP, EKF), as pose-replay does.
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
            mode: "model".into(),
            position_sigma_m: 0.0015,
            position_sigma_per_m: 0.0015,
            rotation_sigma_deg: 0.5,
            drop_rate: 0.05,
            outlier_rate: 0.01,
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
        let finite3 = |v: &[f64; 3]| v.iter().all(|x| x.is_finite());
        let positive: [(&str, f64); 12] = [
            ("object.mass_kg", self.object.mass_kg),
            ("uav.takeoff_height_m", self.uav.takeoff_height_m),
            ("uav.max_speed", self.uav.max_speed),
            ("uav.max_accel", self.uav.max_accel),
            ("uav.gust_tau_s", self.uav.gust_tau_s),
            ("arms.max_joint_speed", self.arms.max_joint_speed),
            ("arms.max_joint_accel", self.arms.max_joint_accel),
            ("gripper.force_n", self.gripper.force_n),
            ("gripper.close_time_s", self.gripper.close_time_s),
            ("camera.rate_hz", self.camera.rate_hz),
            ("mission.control_hz", self.mission.control_hz),
            ("mission.timeout_s", self.mission.timeout_s),
        ];
        for (k, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(k, v.to_string(), "must be a positive number"));
            }
        }
        let non_negative: [(&str, f64); 9] = [
            ("object.position_jitter_m", self.object.position_jitter_m),
            ("object.yaw_jitter_deg", self.object.yaw_jitter_deg),
            ("object.motion_start_s", self.object.motion_start_s),
            ("object.motion_duration_s", self.object.motion_duration_s),
            ("uav.oscillation_m", self.uav.oscillation_m),
            ("uav.oscillation_hz", self.uav.oscillation_hz),
            ("uav.gust_accel", self.uav.gust_accel),
            ("uav.pose_sigma_m", self.uav.pose_sigma_m),
            ("vision.position_sigma_m", self.vision.position_sigma_m),
        ];
        for (k, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(k, v.to_string(), "must be a number >= 0"));
            }
        }
        for (k, v) in [
            ("vision.drop_rate", self.vision.drop_rate),
            ("vision.outlier_rate", self.vision.outlier_rate),
        ] {
            if !(0.0..1.0).contains(&v) {
                return Err(bad(k, v.to_string(), "must be in [0, 1)"));
            }
        }
        for (k, v) in [
            ("object.position", &self.object.position),
            ("object.velocity", &self.object.velocity),
            ("uav.home", &self.uav.home),
            ("uav.observe_offset", &self.uav.observe_offset),
            ("arms.grasp_position", &self.arms.grasp_position),
        ] {
            if !finite3(v) {
                return Err(bad(k, format!("{v:?}"), "must be 3 finite numbers"));
            }
        }
        for (k, v) in [
            ("object.yaw_deg", self.object.yaw_deg),
            ("object.yaw_rate_deg_s", self.object.yaw_rate_deg_s),
            ("arms.grasp_yaw_deg", self.arms.grasp_yaw_deg),
            ("camera.pitch_deg", self.camera.pitch_deg),
            (
                "vision.position_sigma_per_m",
                self.vision.position_sigma_per_m,
            ),
            ("vision.rotation_sigma_deg", self.vision.rotation_sigma_deg),
        ] {
            if !v.is_finite() {
                return Err(bad(k, v.to_string(), "must be a finite number"));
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
        if self.mission.top == 0 || self.mission.switch_after == 0 {
            return Err(bad(
                "mission.top / mission.switch_after",
                format!("{} / {}", self.mission.top, self.mission.switch_after),
                "must be at least 1",
            ));
        }
        if self.mission.grasp_attempts == 0 {
            return Err(bad(
                "mission.grasp_attempts",
                "0".into(),
                "must be at least 1",
            ));
        }
        if !(self.mission.check_hz > 0.0 && self.mission.check_hz <= self.mission.control_hz) {
            return Err(bad(
                "mission.check_hz",
                self.mission.check_hz.to_string(),
                "must be in (0, mission.control_hz]",
            ));
        }
        if !(self.mission.resolution_m > 0.0 && self.mission.resolution_m < 0.1) {
            return Err(bad(
                "mission.resolution_m",
                self.mission.resolution_m.to_string(),
                "must be in (0, 0.1) m",
            ));
        }
        if let Some(t) = self.mission.estop_at_s {
            if !(t.is_finite() && t >= 0.0) {
                return Err(bad("mission.estop_at_s", t.to_string(), "must be >= 0"));
            }
        }
        Ok(())
    }
}
