//! The simulated world of a `fly` mission: the UAV as a rigid body under a
//! position controller (the autopilot), with hover oscillation and wind
//! gusts; the two arms as position-controlled joint servos with speed caps
//! and grippers that take time to close; the object, static or moving (a
//! crawler along a pipe), held by the grippers once grasped; and the
//! camera's pose estimates. Implements every trait of `mission::backend`.
//! Deterministic from the seed; sim time only, never the wall clock.
//!
//! Owns the physics and the documented rules below. Does not own the
//! mission logic (`mission`), the maths of arms (`kinematics`), shapes
//! (`collision`) or wrenches (`quality`).
//!
//! # Rules
//! - UAV: double integrator. The autopilot turns its set point into a
//!   velocity demand `sat(1.2 (r - p), max_speed) + v_ff` and an
//!   acceleration `sat(4 (v_d - v), max_accel)`; gusts add an
//!   Ornstein-Uhlenbeck acceleration per axis. The hover oscillation of
//!   `motion::Hover` (amplitude, frequency, with its roll/pitch/yaw wobble)
//!   rides on top while airborne and is not rejected by the autopilot.
//!   Landed at home height; the ground does not touch arms or object.
//! - Arms: each servo reaches the commanded position at its next cycle,
//!   capped by the joint limits and the servo's top speed
//!   (`max_joint_speed`); the mission's arm controller keeps commands
//!   within those caps.
//! - Grippers close in `close_time_s`. When both have closed, each jaw line
//!   (the tool x axis through the tool origin, jaws starting at half the
//!   maximum opening) is cast on the mesh at the object's true pose: a grasp
//!   holds when both jaws close on the surface (width at least the minimum
//!   opening, normals inside the friction cone about the closing axis),
//!   the four contacts are in force closure, and the grip force the weight
//!   needs, `m g / gravity_margin`, is within the gripper's force. The object
//!   then moves with the left tool until the grippers open.
//! - Vision, `vision.mode = "pipeline"` (the default): every camera frame is
//!   rendered from the true poses (textured where the mesh has a texture)
//!   and handed, with the autopilot's *estimated* `world_from_camera`, to a
//!   `perception::pipeline::Perceiver` (detector or prior box, cold start,
//!   tracker). That is all the vision side is given: it never sees a true
//!   pose, and what it reports (the tracker's own measurement and
//!   covariance, or nothing) is a function of the images and the estimate.
//! - Vision (the calibrated model): one estimate per camera frame when the
//!   object's centre projects into the image at a range inside the camera's
//!   limits; per-axis Gaussian noise of `position_sigma_m + range *
//!   position_sigma_per_m` and `rotation_sigma_deg`, a share of frames
//!   dropped, a share of outliers (5 cm and 20 deg off, reported with the
//!   nominal covariance, so the filter's gate must reject them).

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3};

use super::camera::CameraInfo;
use super::motion::{body_from_camera_default, Hover};
use super::rng::{stream, Rng};
use super::spec::{ObjectSpec, SimSpec};
pub use super::vision_score::{VisionCalibration, VisionErrors, OUTLIER_DEG, OUTLIER_M};
use crate::collision::ObjectShape;
use crate::kinematics::chain::Frames;
use crate::kinematics::platform::DualArm;
use crate::mission::backend::{
    ArmBackend, Clock, Observation, UavBackend, UavCommand, UavTelemetry, VisionSource,
};
use crate::planner::Gripper;
use crate::quality::ContactModel;

mod physics;
mod vision;
pub use vision::*;

const GUST_STREAM: u64 = 0x6775_7374;
const VISION_STREAM: u64 = 0x7669_7369;
const TELEMETRY_STREAM: u64 = 0x7465_6c65;
const START_STREAM: u64 = 0x7374_6172;
/// The random stream of injected faults (the flight's fault E-stop too).
pub(crate) const FAULT_STREAM: u64 = 0x6661_756c;
/// Gravity (m/s^2).
pub const G: f64 = crate::planner::gripper::GRAVITY;

/// The object's motion: start pose, then constant velocity and yaw rate
/// over a time window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObjectMotion {
    /// World position at t = 0.
    pub start: Point3<f64>,
    /// Heading at t = 0 (rad).
    pub yaw: f64,
    /// Velocity while moving (m/s).
    pub velocity: Vector3<f64>,
    /// Yaw rate while moving (rad/s).
    pub yaw_rate: f64,
    /// Start of the motion (s).
    pub start_s: f64,
    /// Length of the motion (s).
    pub duration_s: f64,
}

impl ObjectMotion {
    /// `world_from_object` at `t` when nothing holds it.
    pub fn world_from_object(&self, t: f64) -> Isometry3<f64> {
        let m = (t - self.start_s).clamp(0.0, self.duration_s);
        Isometry3::from_parts(
            Translation3::from(self.start.coords + self.velocity * m),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw + self.yaw_rate * m),
        )
    }

    /// World velocity at `t`.
    pub fn velocity_at(&self, t: f64) -> Vector3<f64> {
        let m = t - self.start_s;
        if m >= 0.0 && m <= self.duration_s {
            self.velocity
        } else {
            Vector3::zeros()
        }
    }
}

/// Why a closed grasp does or does not hold.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspVerdict {
    /// Holds; the grip force the weight needs (N).
    Holds {
        /// N per gripper.
        grip_force_n: f64,
    },
    /// Does not hold, and why.
    Slips(String),
}

/// The simulated world.
pub struct SimWorld<'a> {
    t: f64,
    platform: &'a DualArm,
    gripper: &'a Gripper,
    shape: &'a ObjectShape,
    contact_model: ContactModel,
    mass_kg: f64,
    grip_force_n: f64,
    close_time_s: f64,
    max_joint_speed: f64,
    // UAV
    home: Point3<f64>,
    max_speed: f64,
    max_accel: f64,
    gust_sigma: f64,
    gust_tau: f64,
    pose_sigma: f64,
    drift_sigma: f64,
    /// The position estimate's drift (a random walk, see `uav_telemetry`).
    drift: Vector3<f64>,
    rng_drift: Rng,
    p: Vector3<f64>,
    v: Vector3<f64>,
    yaw: f64,
    yaw_ref: f64,
    gust: Vector3<f64>,
    cmd: UavCommand,
    hold_point: Point3<f64>,
    landed: bool,
    /// A real autopilot flies the UAV (`follow_uav`): no dynamics of ours.
    external_uav: bool,
    /// Real servos move the arms (`follow_arms`): no joint dynamics of ours.
    external_arms: bool,
    hover: Hover,
    rng_gust: Rng,
    seed: u64,
    tick: u64,
    // arms
    q: [Vec<f64>; 2],
    q_cmd: [Vec<f64>; 2],
    limits: [Vec<(f64, f64)>; 2],
    frames: [Frames; 2],
    closing: [bool; 2],
    progress: [f64; 2],
    held: Option<Isometry3<f64>>,
    verdict: Option<GraspVerdict>,
    // object
    motion: ObjectMotion,
    center_in_object: Point3<f64>,
    // camera
    body_from_camera: Isometry3<f64>,
    intrinsics: CameraInfo,
    camera_period: f64,
    next_frame: f64,
    frame_index: u64,
    vision: super::spec::VisionSpec,
    pipeline: Option<Box<Pipeline>>,
    min_range: f64,
    max_range: f64,
    rng_vision: Rng,
    // faults (scenario `[faults]`)
    faults: super::spec::FaultSpec,
    rng_fault: Rng,
    blackout: (f64, f64),
    last_observation: Option<(Isometry3<f64>, Matrix6<f64>)>,
    stalled_until: [Vec<f64>; 2],
    pending: std::collections::VecDeque<(f64, usize, Vec<f64>)>,
}

/// The camera mount of a scenario: the default mount pitched down by
/// `pitch_deg` about the body's y axis.
pub fn body_from_camera(pitch_deg: f64) -> Isometry3<f64> {
    let d = body_from_camera_default();
    let pitch = UnitQuaternion::from_euler_angles(0.0, pitch_deg.to_radians(), 0.0);
    Isometry3::from_parts(d.translation, pitch * d.rotation)
}

/// The object's start pose for a seed: the scenario's pose plus the
/// seeded jitter.
pub fn object_motion(o: &ObjectSpec, seed: u64) -> ObjectMotion {
    let mut rng = stream(seed, START_STREAM, 0);
    let j = o.position_jitter_m;
    let jy = o.yaw_jitter_deg.to_radians();
    let mut u = || 2.0 * rng.uniform() - 1.0;
    let dp = Vector3::new(j * u(), j * u(), 0.0);
    let dyaw = jy * u();
    ObjectMotion {
        start: Point3::from(o.position) + dp,
        yaw: o.yaw_deg.to_radians() + dyaw,
        velocity: Vector3::from(o.velocity),
        yaw_rate: o.yaw_rate_deg_s.to_radians(),
        start_s: o.motion_start_s,
        duration_s: o.motion_duration_s,
    }
}

/// A random displacement (position, rotation vector): Gaussian with
/// standard deviations `p`, `r` per axis, or, with `fixed`, of exactly those
/// sizes in random directions.
fn displacement(rng: &mut Rng, p: f64, r: f64, fixed: bool) -> (Vector3<f64>, Vector3<f64>) {
    let a = Vector3::new(rng.normal(), rng.normal(), rng.normal());
    let b = Vector3::new(rng.normal(), rng.normal(), rng.normal());
    if fixed {
        (a.normalize() * p, b.normalize() * r)
    } else {
        (a * p, b * r)
    }
}

/// `pose` moved by `dp` and turned by the rotation vector `dr` (left).
fn displaced(pose: &Isometry3<f64>, dp: &Vector3<f64>, dr: &Vector3<f64>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(pose.translation.vector + dp),
        UnitQuaternion::from_scaled_axis(*dr) * pose.rotation,
    )
}

impl<'a> SimWorld<'a> {
    /// A world for `scenario` and `seed`, arms at home, UAV landed at home.
    /// `shape` is the object's collision mesh, `center_in_object` where
    /// vision aims (the mesh's centre of mass), `contact_model` the friction
    /// model of the grasp rule.
    pub fn new(
        spec: &SimSpec,
        seed: u64,
        platform: &'a DualArm,
        gripper: &'a Gripper,
        shape: &'a ObjectShape,
        contact_model: ContactModel,
        center_in_object: Point3<f64>,
    ) -> SimWorld<'a> {
        let home = Point3::from(spec.uav.home);
        let q = [
            platform.arms[0].q_home.clone(),
            platform.arms[1].q_home.clone(),
        ];
        let mut frames: [Frames; 2] = Default::default();
        for (k, f) in frames.iter_mut().enumerate() {
            platform.arms[k].fk_into(&q[k], f);
        }
        SimWorld {
            t: 0.0,
            platform,
            gripper,
            shape,
            contact_model,
            mass_kg: spec.object.mass_kg,
            grip_force_n: spec.gripper.force_n,
            close_time_s: spec.gripper.close_time_s,
            max_joint_speed: spec.max_joint_speed,
            home,
            max_speed: spec.uav.max_speed,
            max_accel: spec.uav.max_accel,
            gust_sigma: spec.uav.gust_accel,
            gust_tau: spec.uav.gust_tau_s,
            pose_sigma: spec.uav.pose_sigma_m,
            drift_sigma: spec.uav.pose_drift_m_per_sqrt_s,
            drift: Vector3::zeros(),
            rng_drift: stream(seed, TELEMETRY_STREAM, 7),
            p: home.coords,
            v: Vector3::zeros(),
            yaw: 0.0,
            yaw_ref: 0.0,
            gust: Vector3::zeros(),
            cmd: UavCommand::Idle,
            hold_point: home,
            landed: true,
            external_uav: false,
            external_arms: false,
            hover: Hover {
                position: Point3::origin(),
                yaw: 0.0,
                amplitude_m: spec.uav.oscillation_m,
                frequency_hz: spec.uav.oscillation_hz,
            },
            rng_gust: stream(seed, GUST_STREAM, 0),
            seed,
            tick: 0,
            limits: [
                platform.arms[0].limits(false),
                platform.arms[1].limits(false),
            ],
            q_cmd: q.clone(),
            q,
            frames,
            closing: [false; 2],
            progress: [0.0; 2],
            held: None,
            verdict: None,
            motion: object_motion(&spec.object, seed),
            center_in_object,
            body_from_camera: body_from_camera(spec.camera.pitch_deg),
            intrinsics: CameraInfo::d435(),
            camera_period: 1.0 / spec.camera.rate_hz,
            next_frame: 0.0,
            frame_index: 0,
            vision: spec.vision.clone(),
            pipeline: None,
            min_range: spec.camera.min_range_m,
            max_range: spec.camera.max_range_m,
            rng_vision: stream(seed, VISION_STREAM, 0),
            faults: spec.faults.clone(),
            rng_fault: stream(seed, FAULT_STREAM, 0),
            blackout: {
                let mut r = stream(seed, FAULT_STREAM, 1);
                let start = r.uniform() * spec.timeout_s / 2.0;
                (start, start + spec.faults.camera_blackout_s)
            },
            last_observation: None,
            stalled_until: [
                vec![0.0; platform.arms[0].q_home.len()],
                vec![0.0; platform.arms[1].q_home.len()],
            ],
            pending: std::collections::VecDeque::new(),
        }
    }

    /// Let a real autopilot fly the UAV (hardware in the loop): from now on
    /// the world's UAV is where [`SimWorld::follow_uav`] puts it, without
    /// the world's sway or gusts; object, camera and arms stay simulated.
    pub fn use_external_uav(&mut self) {
        self.external_uav = true;
        self.hover.amplitude_m = 0.0;
    }

    /// Put the world's UAV where the vehicle says it is (position,
    /// velocity, heading, on the ground or not).
    pub fn follow_uav(&mut self, t: &UavTelemetry) {
        self.p = t.world_from_body.translation.vector;
        self.v = t.velocity;
        self.yaw = t.world_from_body.rotation.euler_angles().2;
        self.landed = t.landed;
    }

    /// Let real servos move the arms (hardware in the loop): from now on
    /// the world's joints are where [`SimWorld::follow_arms`] puts them; the
    /// grippers' closing and the grasp verdict on the (simulated) object
    /// stay the world's.
    pub fn use_external_arms(&mut self) {
        self.external_arms = true;
    }

    /// Put `arm`'s joints where its servos measured them (extra or missing
    /// joints are ignored).
    pub fn follow_arms(&mut self, arm: usize, q: &[f64]) {
        for (w, m) in self.q[arm].iter_mut().zip(q) {
            *w = *m;
        }
    }

    /// True `world_from_body`.
    pub fn world_from_body(&self) -> Isometry3<f64> {
        self.rigid() * self.oscillation(self.t)
    }

    /// True `world_from_tool` of `arm`.
    pub fn world_from_tool(&self, arm: usize) -> Isometry3<f64> {
        self.world_from_body()
            * self.platform.body_from_base[arm]
            * self.frames[arm].base_from_tool()
    }

    /// True `world_from_object` (held by the left tool once grasped).
    pub fn world_from_object(&self) -> Isometry3<f64> {
        match &self.held {
            Some(tool_from_object) => self.world_from_tool(0) * tool_from_object,
            None => self.motion.world_from_object(self.t),
        }
    }

    /// The platform (arms and keep-out box).
    pub fn platform(&self) -> &DualArm {
        self.platform
    }

    /// The last UAV command received.
    pub fn uav_command(&self) -> UavCommand {
        self.cmd
    }

    /// Move the unheld object to `world_from_object` now (tests and drills:
    /// the vision must only learn of it through the images).
    pub fn place_object(&mut self, world_from_object: &Isometry3<f64>) {
        if self.held.is_none() {
            let (_, _, yaw) = world_from_object.rotation.euler_angles();
            self.motion = ObjectMotion {
                start: Point3::from(world_from_object.translation.vector),
                yaw,
                velocity: Vector3::zeros(),
                yaw_rate: 0.0,
                start_s: 0.0,
                duration_s: 0.0,
            };
        }
    }
}

/// Why the rendered pipeline vision could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The tracker's model cloud.
    #[error(transparent)]
    Tracker(#[from] crate::perception::tracker::TrackerError),
    /// The pipeline's detector could not be loaded.
    #[error(transparent)]
    Detector(#[from] crate::perception::detector::DetectorError),
}
