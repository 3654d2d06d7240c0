//! Mission scenario files (TOML): the simulated world's sections
//! ([`crate::sim::spec`]: object, UAV, gripper, camera, vision, faults)
//! with the arms and the mission limits. Owns parsing (from text; the
//! binary reads the file), validation with one-line errors (unknown keys
//! are errors), and what each room is given from it: the mission's
//! [`MissionParams`], the world's [`SimSpec`]. Does not own what the values
//! do (see `sim::world` and `mission`).
//!
//! Every key has a documented default (`Scenario::default()`), so an empty
//! file is the default scenario. Units: metres, seconds, degrees where the
//! key says `_deg`, kilograms, newtons.

use nalgebra::{Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::mission::MissionParams;
use crate::sim::spec::three;
pub use crate::sim::spec::{
    CameraSpec, FaultSpec, GripperSpec, ObjectSpec, SimSpec, UavSpec, VisionMode, VisionSpec,
};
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
    /// Faults injected into the simulated world (all off by default).
    pub faults: FaultSpec,
    /// The geofence and set-point speed a hardware backend enforces.
    pub fence: FenceSpec,
}

/// What a hardware backend enforces on the vehicle (issue 24;
/// `hardware::mavlink::Fence`): set points are kept inside the box and
/// move at most `max_speed_m_s`; a vehicle found outside the box by more
/// than `breach_margin_m` stops the mission.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FenceSpec {
    /// Lowest corner of the box (m, world frame).
    #[serde(deserialize_with = "three")]
    pub min_m: [f64; 3],
    /// Highest corner.
    #[serde(deserialize_with = "three")]
    pub max_m: [f64; 3],
    /// Largest speed of the set points (m/s).
    pub max_speed_m_s: f64,
    /// How far outside the box the vehicle may be found (m).
    pub breach_margin_m: f64,
}

impl Default for FenceSpec {
    fn default() -> Self {
        FenceSpec {
            min_m: [-20.0, -20.0, -0.5],
            max_m: [20.0, 20.0, 10.0],
            max_speed_m_s: 2.0,
            breach_margin_m: 0.5,
        }
    }
}

/// The error of `key` in `file` holding `value`, which `why` says is wrong.
fn range_error(file: &str, key: &str, value: String, why: &str) -> ScenarioError {
    ScenarioError::Range {
        file: file.into(),
        key: key.into(),
        value,
        why: why.into(),
    }
}

impl FenceSpec {
    /// The fence the MAVLink backend enforces.
    pub fn fence(&self) -> crate::hardware::mavlink::Fence {
        crate::hardware::mavlink::Fence {
            min: Point3::from(self.min_m),
            max: Point3::from(self.max_m),
            max_speed: self.max_speed_m_s,
            breach_margin: self.breach_margin_m,
        }
    }

    /// Whether the fence holds the scenario's home and object, as a flight
    /// on a hardware backend needs (a simulated flight may send the UAV
    /// anywhere, to test what an unreachable object does).
    pub fn holds(&self, s: &Scenario, file: &str) -> Result<(), ScenarioError> {
        let bad = |key: &str, value: String, why: &str| range_error(file, key, value, why);
        let show = |v: [f64; 3]| format!("{v:?}");
        let (home, object) = (s.uav.home, s.object.position);
        let inside = |p: [f64; 3]| (0..3).all(|k| p[k] >= self.min_m[k] && p[k] <= self.max_m[k]);
        if !inside(home) {
            return Err(bad(
                "fence.min_m",
                show(self.min_m),
                "the fence must hold uav.home",
            ));
        }
        if !inside(object) {
            return Err(bad(
                "fence.max_m",
                show(self.max_m),
                "the fence must hold object.position",
            ));
        }
        Ok(())
    }

    fn check(&self, file: &str) -> Result<(), ScenarioError> {
        let bad = |key: &str, value: String, why: &str| range_error(file, key, value, why);
        let show = |v: [f64; 3]| format!("{v:?}");
        if (0..3).any(|k| {
            !(self.min_m[k].is_finite()
                && self.max_m[k].is_finite()
                && self.min_m[k] < self.max_m[k])
        }) {
            return Err(bad(
                "fence.min_m",
                show(self.min_m),
                "must be below fence.max_m on every axis",
            ));
        }
        if !(self.max_speed_m_s.is_finite()
            && self.max_speed_m_s > 0.0
            && self.max_speed_m_s <= 20.0)
        {
            return Err(bad(
                "fence.max_speed_m_s",
                self.max_speed_m_s.to_string(),
                "must be in (0, 20]",
            ));
        }
        if !(self.breach_margin_m.is_finite() && (0.0..=10.0).contains(&self.breach_margin_m)) {
            return Err(bad(
                "fence.breach_margin_m",
                self.breach_margin_m.to_string(),
                "must be in [0, 10]",
            ));
        }
        Ok(())
    }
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
    /// Both arm mounts pitched forward by this much (deg;
    /// `DualArm::with_mount_pitch`).
    pub mount_pitch_deg: f64,
    /// Either heading that puts the object's x axis along grasp_yaw_deg
    /// will do (true), or only grasp_yaw_deg itself (false: arms whose
    /// grasps cover one side of the object only).
    pub grasp_yaw_either_way: bool,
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
    /// A database with fewer grasp candidates than this is made again on a
    /// finer lattice (0.6 times the spacing each time, down to
    /// `MIN_RESOLUTION_M`): a thin tool gets enough pairs to choose a
    /// tolerant grasp from. 0: the spacing as given.
    pub min_candidates: usize,
}

/// The finest lattice that `mission.min_candidates` refines to (m).
pub const MIN_RESOLUTION_M: f64 = 0.002;

impl Default for ArmsSpec {
    fn default() -> Self {
        ArmsSpec {
            model: "6dof".into(),
            max_joint_speed: 5.0,
            max_joint_accel: 50.0,
            grasp_position: [0.35, 0.0, -0.25],
            grasp_yaw_deg: 0.0,
            mount_pitch_deg: 0.0,
            grasp_yaw_either_way: true,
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
            min_candidates: 200,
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
            fence: FenceSpec::default(),
        }
    }
}

impl Scenario {
    /// The mission's settings.
    pub fn mission_params(&self) -> MissionParams {
        let s = self;
        MissionParams {
            dt: 1.0 / s.mission.control_hz,
            timeout_s: s.mission.timeout_s,
            home: Point3::from(s.uav.home),
            takeoff_height: s.uav.takeoff_height_m,
            object_prior: Point3::from(s.object.position),
            observe_offset: Vector3::from(s.uav.observe_offset),
            grasp_position: Vector3::from(s.arms.grasp_position),
            grasp_yaw: s.arms.grasp_yaw_deg.to_radians(),
            grasp_yaw_either_way: s.arms.grasp_yaw_either_way,
            top: s.mission.top,
            check_period: 1.0 / s.mission.check_hz,
            switch_after: s.mission.switch_after,
            switch_dwell: s.mission.switch_dwell_s,
            grasp_attempts: s.mission.grasp_attempts,
            max_joint_speed: s.arms.max_joint_speed,
            max_joint_accel: s.arms.max_joint_accel,
            estop_at: s.mission.estop_at_s,
            object_mass_kg: s.object.mass_kg,
            grip_force_n: s.gripper.force_n,
        }
    }

    /// What the simulated world is built from.
    pub fn sim_spec(&self) -> SimSpec {
        SimSpec {
            object: self.object.clone(),
            uav: self.uav.clone(),
            gripper: self.gripper.clone(),
            camera: self.camera.clone(),
            vision: self.vision.clone(),
            faults: self.faults.clone(),
            max_joint_speed: self.arms.max_joint_speed,
            timeout_s: self.mission.timeout_s,
        }
    }

    /// Parse and validate `text`; `file` names the source in errors.
    pub fn from_toml_str(text: &str, file: &str) -> Result<Scenario, ScenarioError> {
        let s: Scenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            file: file.into(),
            message: e.message().replace('\n', " "),
        })?;
        s.validate(file)?;
        Ok(s)
    }

    /// The numbers that must be positive, with their upper bounds (key,
    /// value, high).
    fn positive(&self) -> [(&'static str, f64, f64); 12] {
        [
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
        ]
    }

    /// The numbers with a closed range (key, value, low, high).
    fn ranged(&self) -> [(&'static str, f64, f64, f64); 35] {
        let f = &self.faults;
        [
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
            (
                "arms.mount_pitch_deg",
                self.arms.mount_pitch_deg,
                -90.0,
                90.0,
            ),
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
        ]
    }

    /// Check every range; the first failure is the error.
    pub fn validate(&self, file: &str) -> Result<(), ScenarioError> {
        let bad = |key: &str, value: String, why: &str| range_error(file, key, value, why);
        // Every number has a range that a real flight could have: a value
        // outside it is refused here, with its key, instead of flying a
        // simulation that never ends (1e300 Hz) or never moves (1e-6 m/s).
        let positive = self.positive();
        for (k, v, hi) in positive {
            if !(v.is_finite() && v > 0.0 && v <= hi) {
                return Err(bad(
                    k,
                    v.to_string(),
                    &format!("must be a positive number up to {hi}"),
                ));
            }
        }
        let ranged = self.ranged();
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
        if self.mission.min_candidates > 1_000_000 {
            return Err(bad(
                "mission.min_candidates",
                self.mission.min_candidates.to_string(),
                "must be 0 to 1000000",
            ));
        }
        if !(self.camera.min_range_m > 0.0 && self.camera.max_range_m > self.camera.min_range_m) {
            return Err(bad(
                "camera.max_range_m",
                self.camera.max_range_m.to_string(),
                "must exceed camera.min_range_m > 0",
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
        self.fence.check(file)
    }
}
