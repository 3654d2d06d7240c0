//! The boundary between the mission and the machines it drives: the
//! autopilot, the two arms with their grippers, the camera's pose estimates
//! and the clock. The simulator (`sim::world::SimWorld`) implements every
//! trait here; a hardware backend implements the same traits (see
//! ARCHITECTURE.md, "What a hardware backend implements").
//!
//! Owns: the traits and the plain values crossing them. Does not own any
//! behaviour: the state machines are in `mission`, the physics in `sim`.

use nalgebra::{Isometry3, Matrix6, Point3, Vector3};

/// What the mission asks of the autopilot (position control in the world
/// frame, heading about world z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum UavCommand {
    /// Motors idle on the ground.
    Idle,
    /// Climb to `height` above home and hover there.
    TakeOff {
        /// Metres above home.
        height: f64,
    },
    /// Fly to a point and hover there.
    Goto {
        /// World position (m).
        position: Point3<f64>,
        /// Heading (rad).
        yaw: f64,
    },
    /// Follow a moving set point (position plus feed-forward velocity).
    Track {
        /// World position (m).
        position: Point3<f64>,
        /// World velocity (m/s).
        velocity: Vector3<f64>,
        /// Heading (rad).
        yaw: f64,
    },
    /// Hold the current position (hover).
    Hold,
    /// Descend at the current horizontal position and disarm on touchdown.
    Land,
}

/// The autopilot's state estimate.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UavTelemetry {
    /// Estimated `world_from_body`.
    pub world_from_body: Isometry3<f64>,
    /// Linear velocity of the body origin (world, m/s).
    pub velocity: Vector3<f64>,
    /// Angular velocity (world, rad/s).
    pub angular_velocity: Vector3<f64>,
    /// On the ground and disarmed.
    pub landed: bool,
}

/// The autopilot (PX4/ArduPilot over MAVLink on hardware).
pub trait UavBackend {
    /// Send a command; it replaces the previous one.
    fn command_uav(&mut self, cmd: UavCommand);
    /// The latest state estimate.
    fn uav_telemetry(&self) -> UavTelemetry;
}

/// The two arms (smart serial servos on hardware): position commands, joint
/// read-back, grippers. Arm 0 is the left arm, 1 the right.
pub trait ArmBackend {
    /// Command joint positions for `arm` (already limited by the arm
    /// controller; the backend applies them at its next servo cycle).
    fn command_joints(&mut self, arm: usize, q: &[f64]);
    /// Measured joint positions of `arm`.
    fn joints(&self, arm: usize) -> &[f64];
    /// Open (`false`) or close (`true`) the gripper of `arm`.
    fn command_gripper(&mut self, arm: usize, close: bool);
    /// Whether the gripper of `arm` has finished closing.
    fn gripper_closed(&self, arm: usize) -> bool;
    /// Whether the grippers hold the object against gravity (load cells or
    /// servo current on hardware; the documented contact rules in sim).
    fn holding_object(&self) -> bool;
    /// Why the last closure did not hold, when the backend can tell.
    fn slip_reason(&self) -> Option<String> {
        None
    }
    /// The speed of each of `arm`'s joints as the servos measure it
    /// themselves (rad/s, magnitude), where they do: the safety monitor
    /// checks it instead of differencing positions that a bus reads at
    /// times of its own. `None` (the default): the positions are the
    /// tick's, `dt` apart.
    fn joint_speeds(&self, arm: usize) -> Option<&[f64]> {
        let _ = arm;
        None
    }
    /// Emergency stop: hold `arm` at `q` now, ahead of any command still
    /// in flight (the servos' own stop on hardware; the default is a plain
    /// command).
    fn freeze_joints(&mut self, arm: usize, q: &[f64]) {
        self.command_joints(arm, q);
    }
    /// How far (rad) each of `arm`'s joints may be measured from where the
    /// last [`ArmBackend::freeze_joints`] held it while it stops: a real
    /// servo brakes from its speed and its reading lags. `None` (the
    /// default): not at all, the joints stop in the tick.
    fn stop_tolerance(&self, arm: usize) -> Option<&[f64]> {
        let _ = arm;
        None
    }
}

/// One pose estimate of the object from a camera frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Observation {
    /// Capture time (s, the mission clock).
    pub t: f64,
    /// Estimated `camera_from_object`; `None` when the frame gave no
    /// estimate (no detection, ICP rejected).
    pub camera_from_object: Option<Isometry3<f64>>,
    /// Covariance of the estimate (position m^2, rotation rad^2).
    pub covariance: Matrix6<f64>,
}

/// Camera frames turned into object poses (the pose-replay pipeline on
/// hardware; a calibrated error model or the rendered pipeline in sim).
pub trait VisionSource {
    /// The next estimate captured at or before the current time, if any.
    fn poll_observation(&mut self) -> Option<Observation>;
    /// The camera mount, `body_from_camera`.
    fn body_from_camera(&self) -> Isometry3<f64>;
}

/// Mission time. The simulator advances its world by `dt` per tick; a
/// hardware clock sleeps until the next tick.
pub trait Clock {
    /// Seconds since the mission started.
    fn now(&self) -> f64;
    /// Move to the next tick, `dt` seconds later.
    fn advance(&mut self, dt: f64);
}

/// Everything a mission drives.
pub trait Backend: UavBackend + ArmBackend + VisionSource + Clock {}

impl<T: UavBackend + ArmBackend + VisionSource + Clock> Backend for T {}
