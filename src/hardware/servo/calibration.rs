//! The servo bus's calibration file (`models/arm_4dof.servos.json`):
//! per joint its servo ID, tick at zero, direction, ticks per radian and tick
//! limits; per gripper its open and closed ticks and the load that means it
//! holds; the series, baud rate, reply timeout, watchdog, and how a held
//! servo stops (braking, dead band). Owns: the file's
//! types, their checks and the tick/angle maps. Does not own the bus
//! (`servo`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::hardware::scs::{self, Series};

/// One joint's servo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct JointServo {
    /// Servo ID on the bus.
    pub id: u8,
    /// Tick at joint angle 0.
    pub zero_tick: f64,
    /// +1 when ticks grow with the joint angle, -1 otherwise.
    pub direction: f64,
    /// Ticks per radian (SCS15: 1023 ticks over 200 deg, 293.07).
    pub ticks_per_rad: f64,
    /// Lowest tick commanded.
    pub min_tick: u16,
    /// Highest tick commanded.
    pub max_tick: u16,
}

impl JointServo {
    /// The tick of joint angle `q`, within the limits.
    pub fn tick(&self, q: f64) -> u16 {
        let t = (self.zero_tick + self.direction * self.ticks_per_rad * q).round();
        t.clamp(self.min_tick as f64, self.max_tick as f64) as u16
    }

    /// The joint angle of tick `t`.
    pub fn angle(&self, t: u16) -> f64 {
        (t as f64 - self.zero_tick) / (self.direction * self.ticks_per_rad)
    }
}

/// One arm's gripper servo.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GripperServo {
    /// Servo ID.
    pub id: u8,
    /// Goal tick to open.
    pub open_tick: u16,
    /// Goal tick to close (on nothing).
    pub closed_tick: u16,
    /// Within this many ticks of the closed tick, or stopped against the
    /// object with the load below, the gripper has closed.
    pub closed_within_ticks: u16,
    /// Load (the servo's 0-1023 scale) above which a closed gripper holds.
    pub hold_load: u16,
}

/// One arm on the bus.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArmServos {
    /// The joints, in the arm model's order.
    pub joints: Vec<JointServo>,
    /// The gripper.
    pub gripper: GripperServo,
}

/// The calibration file (JSON), next to the arm model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ServoCalibration {
    /// `scs` (high byte first) or `sts` (low byte first).
    pub series: Series,
    /// Baud rate.
    pub baud: u32,
    /// How long to wait for a reply (ms).
    pub timeout_ms: u64,
    /// Freeze an arm whose commands stop for this long (s).
    pub watchdog_s: f64,
    /// How hard a joint's servo brakes when it is held where it was read
    /// (rad/s^2): an emergency stop lets a joint at speed `v` run on
    /// `v^2 / 2a` past where it is, and `v` times the read's age past the
    /// reading it is held at. Measure it on your arm (a stop from full
    /// speed); the default is a guess for a small hobby servo.
    #[serde(default = "default_brake")]
    pub brake_rad_s2: f64,
    /// How much older than its read a servo's reading is (ms): its own
    /// sensing and the bus.
    #[serde(default = "default_read_lag")]
    pub read_lag_ms: f64,
    /// Ticks a held servo may sit from its goal (its dead band).
    #[serde(default = "default_deadband")]
    pub deadband_ticks: u16,
    /// Left arm, then right arm.
    pub arms: [ArmServos; 2],
}

fn default_brake() -> f64 {
    100.0
}

fn default_read_lag() -> f64 {
    10.0
}

fn default_deadband() -> u16 {
    2
}

/// Why the bus could not be opened or the calibration read.
#[derive(Debug, thiserror::Error)]
pub enum ServoError {
    /// The calibration file.
    #[error("{path}: {problem}")]
    Calibration {
        /// The file.
        path: String,
        /// What is wrong.
        problem: String,
    },
    /// The serial port.
    #[error("servo bus {port}: {problem}")]
    Port {
        /// The port.
        port: String,
        /// What failed.
        problem: String,
    },
    /// Servos that did not answer a ping.
    #[error("servo bus {port}: no answer from servo(s) {ids:?}")]
    Missing {
        /// The port.
        port: String,
        /// Their IDs.
        ids: Vec<u8>,
    },
}

impl ServoCalibration {
    /// Parse and check a calibration file's text.
    pub fn from_json_str(text: &str, path: &str) -> Result<ServoCalibration, ServoError> {
        let bad = |problem: String| ServoError::Calibration {
            path: path.to_string(),
            problem,
        };
        let c: ServoCalibration = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let mut ids = Vec::new();
        for (a, arm) in c.arms.iter().enumerate() {
            for (j, s) in arm.joints.iter().enumerate() {
                if !(s.ticks_per_rad.is_finite() && s.ticks_per_rad > 0.0) {
                    return Err(bad(format!(
                        "arm {a} joint {j}: ticks_per_rad must be positive"
                    )));
                }
                if s.direction != 1.0 && s.direction != -1.0 {
                    return Err(bad(format!("arm {a} joint {j}: direction must be 1 or -1")));
                }
                if s.min_tick > s.max_tick || !s.zero_tick.is_finite() {
                    return Err(bad(format!("arm {a} joint {j}: min_tick above max_tick")));
                }
                ids.push(s.id);
            }
            ids.push(arm.gripper.id);
        }
        let mut sorted = ids.clone();
        sorted.sort_unstable();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            return Err(bad(format!("servo ID {} is used twice", w[0])));
        }
        if ids.contains(&scs::BROADCAST) {
            return Err(bad("servo ID 254 is the broadcast ID".into()));
        }
        if !(c.watchdog_s.is_finite() && c.watchdog_s > 0.0) || c.timeout_ms == 0 {
            return Err(bad("watchdog_s and timeout_ms must be positive".into()));
        }
        if !(c.brake_rad_s2.is_finite() && c.brake_rad_s2 > 0.0) {
            return Err(bad("brake_rad_s2 must be positive".into()));
        }
        if !(c.read_lag_ms.is_finite() && c.read_lag_ms >= 0.0) {
            return Err(bad("read_lag_ms must be 0 or more".into()));
        }
        Ok(c)
    }

    /// Read a calibration file.
    pub fn load(path: &Path) -> Result<ServoCalibration, ServoError> {
        let text = std::fs::read_to_string(path).map_err(|e| ServoError::Calibration {
            path: path.display().to_string(),
            problem: format!("cannot read: {e}"),
        })?;
        Self::from_json_str(&text, &path.display().to_string())
    }
}
