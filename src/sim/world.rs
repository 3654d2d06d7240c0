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

use super::camera::Intrinsics;
use super::motion::{body_from_camera_default, Hover};
use super::rng::{stream, Rng};
pub use super::vision_score::{VisionCalibration, VisionErrors, OUTLIER_DEG, OUTLIER_M};
use crate::collision::ObjectShape;
use crate::kinematics::chain::Frames;
use crate::kinematics::platform::DualArm;
use crate::mission::backend::{
    ArmBackend, Clock, Observation, UavBackend, UavCommand, UavTelemetry, VisionSource,
};
use crate::mission::scenario::Scenario;
use crate::planner::Gripper;
use crate::quality::ContactModel;

const GUST_STREAM: u64 = 0x6775_7374;
const VISION_STREAM: u64 = 0x7669_7369;
const TELEMETRY_STREAM: u64 = 0x7465_6c65;
const START_STREAM: u64 = 0x7374_6172;
const FAULT_STREAM: u64 = 0x6661_756c;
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
    intrinsics: Intrinsics,
    camera_period: f64,
    next_frame: f64,
    frame_index: u64,
    vision: crate::mission::scenario::VisionSpec,
    pipeline: Option<Box<Pipeline>>,
    min_range: f64,
    max_range: f64,
    rng_vision: Rng,
    // faults (scenario `[faults]`)
    faults: crate::mission::scenario::FaultSpec,
    rng_fault: Rng,
    blackout: (f64, f64),
    last_observation: Option<(Isometry3<f64>, Matrix6<f64>)>,
    stalled_until: [Vec<f64>; 2],
    pending: std::collections::VecDeque<(f64, usize, Vec<f64>)>,
}

/// The rendered vision of `vision.mode = "pipeline"`, in two halves that
/// share nothing but the frame: the camera (`scene`: the sim-record
/// renderer, D435 depth noise, shading, the mesh's texture) renders from the
/// true poses; the vision (`perceiver`) is handed the rendered frame and the
/// autopilot's estimated `world_from_camera`, as pose-replay is handed a
/// bag. A track starts, and restarts after a loss, by a cold start in the
/// detector's box (or the prior's, without a detector).
pub struct Pipeline {
    scene: super::Scene,
    perceiver: crate::perception::pipeline::Perceiver,
    /// Milliseconds spent rendering and perceiving, per frame.
    pub ms: Vec<(f64, f64)>,
    /// Cold starts run and their seconds.
    pub cold_starts: Vec<f64>,
    /// Frames the detector ran on and found nothing.
    pub detector_missed: usize,
    keep_frames: bool,
    frames: Vec<HandedFrame>,
    /// The measurements scored against the truth (evaluation only).
    pub errors: VisionErrors,
}

/// One frame as the vision was handed it (kept for tests, see
/// [`SimWorld::keep_handed_frames`]).
#[derive(Debug, Clone)]
pub struct HandedFrame {
    /// The rendered frame (its `camera_from_object` is the truth, which the
    /// vision is not given: only `rgb`, `depth_mm` and `t`).
    pub frame: super::Frame,
    /// The estimated `world_from_camera` handed with it.
    pub world_from_camera: Isometry3<f64>,
}

/// A detector for the pipeline vision: the model, how to load it, and the
/// class that is the object. Loaded once per flight's world.
#[derive(Debug, Clone)]
pub struct DetectorSpec {
    /// The ONNX file.
    pub model: std::path::PathBuf,
    /// Backend, threads, sidecar.
    pub options: crate::perception::detector::LoadOptions,
    /// The object's class id (`None`: the best box of any class).
    pub class: Option<usize>,
}

/// What the pipeline vision renders and how it starts a track.
#[derive(Clone, Copy)]
pub struct Visual<'a> {
    /// The object mesh (metres).
    pub mesh: &'a crate::mesh::Mesh,
    /// The mesh is closed and oriented (back faces skipped).
    pub closed: bool,
    /// Its texture, if it has one.
    pub appearance: Option<&'a std::sync::Arc<crate::mesh::appearance::Appearance>>,
    /// The detector whose box seeds a cold start; `None`: the prior's box.
    pub detector: Option<&'a DetectorSpec>,
    /// The prior region's radius beyond the object's own (m).
    pub prior_radius_m: f64,
    /// The prior's centre (world): the mission's waypoint target.
    pub prior: Point3<f64>,
    /// Run the tracker's projective refinement (`vision.refine`).
    pub refine: bool,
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
pub fn object_motion(s: &Scenario, seed: u64) -> ObjectMotion {
    let mut rng = stream(seed, START_STREAM, 0);
    let j = s.object.position_jitter_m;
    let jy = s.object.yaw_jitter_deg.to_radians();
    let mut u = || 2.0 * rng.uniform() - 1.0;
    let dp = Vector3::new(j * u(), j * u(), 0.0);
    let dyaw = jy * u();
    ObjectMotion {
        start: Point3::from(s.object.position) + dp,
        yaw: s.object.yaw_deg.to_radians() + dyaw,
        velocity: Vector3::from(s.object.velocity),
        yaw_rate: s.object.yaw_rate_deg_s.to_radians(),
        start_s: s.object.motion_start_s,
        duration_s: s.object.motion_duration_s,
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

fn visible_center(i: &Intrinsics, c: &Point3<f64>, range: f64, min: f64, max: f64) -> bool {
    c.z >= min && range <= max && i.project(c).is_some_and(|(u, v)| i.contains(u, v))
}

fn sat(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
}

impl<'a> SimWorld<'a> {
    /// A world for `scenario` and `seed`, arms at home, UAV landed at home.
    /// `shape` is the object's collision mesh, `center_in_object` where
    /// vision aims (the mesh's centre of mass), `contact_model` the friction
    /// model of the grasp rule.
    pub fn new(
        scenario: &Scenario,
        seed: u64,
        platform: &'a DualArm,
        gripper: &'a Gripper,
        shape: &'a ObjectShape,
        contact_model: ContactModel,
        center_in_object: Point3<f64>,
    ) -> SimWorld<'a> {
        let home = Point3::from(scenario.uav.home);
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
            mass_kg: scenario.object.mass_kg,
            grip_force_n: scenario.gripper.force_n,
            close_time_s: scenario.gripper.close_time_s,
            max_joint_speed: scenario.arms.max_joint_speed,
            home,
            max_speed: scenario.uav.max_speed,
            max_accel: scenario.uav.max_accel,
            gust_sigma: scenario.uav.gust_accel,
            gust_tau: scenario.uav.gust_tau_s,
            pose_sigma: scenario.uav.pose_sigma_m,
            drift_sigma: scenario.uav.pose_drift_m_per_sqrt_s,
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
            hover: Hover {
                position: Point3::origin(),
                yaw: 0.0,
                amplitude_m: scenario.uav.oscillation_m,
                frequency_hz: scenario.uav.oscillation_hz,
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
            motion: object_motion(scenario, seed),
            center_in_object,
            body_from_camera: body_from_camera(scenario.camera.pitch_deg),
            intrinsics: Intrinsics::d435(),
            camera_period: 1.0 / scenario.camera.rate_hz,
            next_frame: 0.0,
            frame_index: 0,
            vision: scenario.vision.clone(),
            pipeline: None,
            min_range: scenario.camera.min_range_m,
            max_range: scenario.camera.max_range_m,
            rng_vision: stream(seed, VISION_STREAM, 0),
            faults: scenario.faults.clone(),
            rng_fault: stream(seed, FAULT_STREAM, 0),
            blackout: {
                let mut r = stream(seed, FAULT_STREAM, 1);
                let start = r.uniform() * scenario.mission.timeout_s / 2.0;
                (start, start + scenario.faults.camera_blackout_s)
            },
            last_observation: None,
            stalled_until: [
                vec![0.0; platform.arms[0].q_home.len()],
                vec![0.0; platform.arms[1].q_home.len()],
            ],
            pending: std::collections::VecDeque::new(),
        }
    }

    /// Height of the oscillation envelope: none on the ground, full from
    /// 0.5 m above home.
    fn airborne_share(&self) -> f64 {
        if self.landed {
            0.0
        } else {
            ((self.p.z - self.home.z) / 0.5).clamp(0.0, 1.0)
        }
    }

    fn oscillation(&self, t: f64) -> Isometry3<f64> {
        let share = self.airborne_share();
        if share == 0.0 || self.hover.amplitude_m == 0.0 {
            return Isometry3::identity();
        }
        let h = Hover {
            amplitude_m: self.hover.amplitude_m * share,
            ..self.hover
        };
        h.world_from_body(t)
    }

    /// True `world_from_body`.
    pub fn world_from_body(&self) -> Isometry3<f64> {
        self.rigid() * self.oscillation(self.t)
    }

    fn rigid(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.p),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw),
        )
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

    /// Use the rendered pipeline (see [`Pipeline`]) instead of the
    /// calibrated error model.
    pub fn use_pipeline(&mut self, v: &Visual<'_>) -> Result<(), FlightError> {
        let mut scene = super::Scene::new(
            v.mesh.clone(),
            super::motion::ObjectTrajectory::Static(Isometry3::identity()),
        );
        scene.body_from_camera = self.body_from_camera;
        scene.closed_mesh = v.closed;
        scene.seed = self.seed;
        scene.appearance = v.appearance.cloned();
        let perceiver = perceiver(v, &self.center_in_object)?;
        self.pipeline = Some(Box::new(Pipeline {
            scene,
            perceiver,
            ms: Vec::new(),
            cold_starts: Vec::new(),
            detector_missed: 0,
            keep_frames: false,
            frames: Vec::new(),
            errors: VisionErrors::default(),
        }));
        Ok(())
    }

    /// Keep every frame handed to the pipeline vision (for tests: a
    /// replay of them into a fresh perceiver must give the same outputs).
    pub fn keep_handed_frames(&mut self) {
        if let Some(p) = self.pipeline.as_mut() {
            p.keep_frames = true;
        }
    }

    /// The frames handed to the pipeline vision, when kept.
    pub fn handed_frames(&self) -> &[HandedFrame] {
        self.pipeline.as_ref().map_or(&[], |p| p.frames.as_slice())
    }

    /// The pipeline vision's measurements scored against the truth.
    pub fn vision_errors(&self) -> Option<&VisionErrors> {
        self.pipeline.as_ref().map(|p| &p.errors)
    }

    /// The pipeline vision's cold starts (seconds each) and the frames its
    /// detector found nothing on.
    pub fn pipeline_cold_starts(&self) -> Option<(&[f64], usize)> {
        self.pipeline
            .as_ref()
            .map(|p| (p.cold_starts.as_slice(), p.detector_missed))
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

    /// The rendered pipeline's per-frame (render, track) milliseconds.
    pub fn pipeline_times(&self) -> Option<&[(f64, f64)]> {
        self.pipeline.as_ref().map(|p| p.ms.as_slice())
    }

    /// Cast both jaw lines at the object's true pose (the rule in the
    /// module doc).
    pub fn grasp_verdict(&self) -> GraspVerdict {
        use crate::planner::gripper::{grip_needed, JawMiss};
        let world_from_object = self.motion.world_from_object(self.t);
        let object_from_world = world_from_object.inverse();
        let mut contacts = Vec::with_capacity(4);
        for arm in 0..2 {
            let object_from_tool = object_from_world * self.world_from_tool(arm);
            match self.gripper.jaw_contacts(self.shape, &object_from_tool) {
                Ok(c) => contacts.extend(c),
                Err(JawMiss::Nothing) => {
                    return GraspVerdict::Slips(format!(
                        "{} jaws close on nothing",
                        if arm == 0 { "left" } else { "right" }
                    ))
                }
                Err(JawMiss::TooNarrow(width)) => {
                    return GraspVerdict::Slips(format!("arm {arm}: width {width:.4} m too small"))
                }
                Err(JawMiss::OutsideCone) => {
                    return GraspVerdict::Slips(format!(
                        "arm {arm}: a contact normal is outside the friction cone"
                    ))
                }
            }
        }
        let gravity_in_object = object_from_world.rotation * Vector3::new(0.0, 0.0, -1.0);
        let Some(need) = grip_needed(
            &contacts,
            &self.contact_model,
            &gravity_in_object,
            self.mass_kg * G,
        ) else {
            return GraspVerdict::Slips("the four contacts are not in force closure".into());
        };
        if need > self.grip_force_n {
            return GraspVerdict::Slips(format!(
                "needs {need:.1} N of grip, the gripper has {:.1} N",
                self.grip_force_n
            ));
        }
        GraspVerdict::Holds { grip_force_n: need }
    }

    fn step_uav(&mut self, dt: f64) {
        let (target, v_ff, descend) = match self.cmd {
            UavCommand::Idle => {
                if self.landed {
                    return;
                }
                (self.hold_point, Vector3::zeros(), false)
            }
            UavCommand::TakeOff { height } => {
                self.landed = false;
                (
                    Point3::new(self.home.x, self.home.y, self.home.z + height),
                    Vector3::zeros(),
                    false,
                )
            }
            UavCommand::Goto { position, yaw } => {
                self.yaw_ref = yaw;
                (position, Vector3::zeros(), false)
            }
            UavCommand::Track {
                position,
                velocity,
                yaw,
            } => {
                self.yaw_ref = yaw;
                (position, velocity, false)
            }
            UavCommand::Hold => (self.hold_point, Vector3::zeros(), false),
            UavCommand::Land => {
                if self.landed {
                    return;
                }
                (
                    Point3::new(self.p.x, self.p.y, self.home.z),
                    Vector3::zeros(),
                    true,
                )
            }
        };
        let mut v_d = sat(1.2 * (target.coords - self.p), self.max_speed) + v_ff;
        if descend {
            v_d.z = v_d.z.max(-0.5);
        }
        let a = sat(4.0 * (v_d - self.v), self.max_accel);
        // Ornstein-Uhlenbeck gusts.
        if self.gust_sigma > 0.0 {
            let k = (-dt / self.gust_tau).exp();
            let s = self.gust_sigma * (1.0 - k * k).sqrt();
            let n = Vector3::new(
                self.rng_gust.normal(),
                self.rng_gust.normal(),
                self.rng_gust.normal(),
            );
            self.gust = self.gust * k + n * s;
        }
        self.v += (a + self.gust) * dt;
        self.p += self.v * dt;
        let dyaw = (self.yaw_ref - self.yaw).clamp(-dt, dt);
        self.yaw += dyaw;
        if self.p.z <= self.home.z {
            self.p.z = self.home.z;
            self.v.z = self.v.z.max(0.0);
            if descend && self.v.norm() < 0.2 {
                self.landed = true;
                self.v = Vector3::zeros();
                self.gust = Vector3::zeros();
            }
        }
    }

    fn step_arms(&mut self, dt: f64) {
        let cap = self.max_joint_speed * dt * (1.0 + 1e-9);
        // Faults: commands that arrive late, servos that stall.
        while self
            .pending
            .front()
            .is_some_and(|(at, _, _)| *at <= self.t + 1e-12)
        {
            if let Some((_, arm, q)) = self.pending.pop_front() {
                self.q_cmd[arm].copy_from_slice(&q);
            }
        }
        let stall_p = self.faults.servo_stall_rate * dt;
        for arm in 0..2 {
            if stall_p > 0.0 && self.rng_fault.uniform() < stall_p {
                let n = self.q[arm].len();
                let j = ((self.rng_fault.uniform() * n as f64) as usize).min(n - 1);
                self.stalled_until[arm][j] = self.t + self.faults.servo_stall_s;
            }
            for (j, q) in self.q[arm].iter_mut().enumerate() {
                if self.t < self.stalled_until[arm][j] {
                    continue;
                }
                let (lo, hi) = self.limits[arm][j];
                let target = self.q_cmd[arm][j].clamp(lo, hi);
                *q += (target - *q).clamp(-cap, cap);
            }
            self.platform.arms[arm].fk_into(&self.q[arm], &mut self.frames[arm]);
        }
        let both_were_closed = self.progress.iter().all(|&p| p >= 1.0);
        for k in 0..2 {
            let rate = dt / self.close_time_s;
            self.progress[k] = if self.closing[k] {
                (self.progress[k] + rate).min(1.0)
            } else {
                (self.progress[k] - rate).max(0.0)
            };
        }
        let both_closed = self.progress.iter().all(|&p| p >= 1.0);
        if both_closed && !both_were_closed && self.held.is_none() {
            let mut v = self.grasp_verdict();
            if self.faults.slip_rate > 0.0 && self.rng_fault.uniform() < self.faults.slip_rate {
                v = GraspVerdict::Slips("a pad gave way (injected fault)".into());
            }
            if matches!(v, GraspVerdict::Holds { .. }) {
                let world_from_object = self.motion.world_from_object(self.t);
                self.held = Some(self.world_from_tool(0).inverse() * world_from_object);
            }
            self.verdict = Some(v);
        }
        if !self.closing.iter().all(|&c| c) && self.held.is_some() {
            // Opening drops the object where it is (it stays there).
            let w = self.world_from_object();
            self.held = None;
            self.motion = ObjectMotion {
                start: Point3::from(w.translation.vector),
                yaw: w.rotation.euler_angles().2,
                velocity: Vector3::zeros(),
                yaw_rate: 0.0,
                start_s: 0.0,
                duration_s: 0.0,
            };
        }
    }
}

/// The vision side of the pipeline for `v`: a tracker of the mesh seen by
/// the simulated D435, seeded by the detector or, without one, by the
/// prior region (`v.prior_radius_m` plus the object's own radius about
/// `center_in_object`). What [`SimWorld::use_pipeline`] hands the frames
/// to; a fresh one fed the same frames gives the same outputs.
pub fn perceiver(
    v: &Visual<'_>,
    center_in_object: &Point3<f64>,
) -> Result<crate::perception::pipeline::Perceiver, FlightError> {
    use crate::perception::pipeline::{Perceiver, Prior, Seeding};
    let i = Intrinsics::d435();
    let cam =
        crate::perception::cloud::CameraInfo::pinhole(i.width, i.height, i.fx, i.fy, i.cx, i.cy);
    let mut tp = crate::perception::tracker::TrackerParams::default();
    if !v.refine {
        tp.refine = None;
    }
    let tracker = crate::perception::tracker::Tracker::from_mesh(v.mesh, cam, tp)?;
    let seeding = match v.detector {
        Some(d) => Seeding::Detector {
            detector: Box::new(crate::perception::detector::OnnxDetector::load(
                &d.model, &d.options,
            )?),
            class: d.class,
        },
        None => {
            let own = v
                .mesh
                .vertices
                .iter()
                .map(|p| (p - center_in_object).norm())
                .fold(0.0, f64::max);
            Seeding::Prior(Prior {
                world_point: v.prior,
                radius_m: v.prior_radius_m + own,
            })
        }
    };
    Ok(Perceiver::new(tracker, seeding))
}

impl UavBackend for SimWorld<'_> {
    fn command_uav(&mut self, cmd: UavCommand) {
        if matches!(cmd, UavCommand::Hold | UavCommand::Idle)
            && !matches!(self.cmd, UavCommand::Hold | UavCommand::Idle)
        {
            self.hold_point = Point3::from(self.p);
        }
        self.cmd = cmd;
    }

    fn uav_telemetry(&self) -> UavTelemetry {
        let w = self.world_from_body();
        // Velocity of the oscillating body: central difference of the wobble.
        let h = 1e-3;
        let (a, b) = (self.oscillation(self.t - h), self.oscillation(self.t + h));
        let rz = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw);
        let dv = rz * (b.translation.vector - a.translation.vector) / (2.0 * h);
        let dw = rz * ((b.rotation * a.rotation.inverse()).scaled_axis() / (2.0 * h));
        let mut est = w;
        est.translation.vector += self.drift;
        if self.pose_sigma > 0.0 {
            // Deterministic per tick: one noise stream per control tick.
            let mut r = stream(self.seed ^ TELEMETRY_STREAM, self.tick, 1);
            let n = Vector3::new(r.normal(), r.normal(), r.normal()) * self.pose_sigma;
            est.translation.vector += n;
        }
        if self.faults.estimate_glitch_rate > 0.0 {
            let mut r = stream(self.seed ^ FAULT_STREAM, self.tick, 2);
            if r.uniform() < self.faults.estimate_glitch_rate {
                let d = Vector3::new(r.normal(), r.normal(), r.normal());
                est.translation.vector += d.normalize() * self.faults.estimate_glitch_m;
            }
        }
        UavTelemetry {
            world_from_body: est,
            velocity: self.v + dv,
            angular_velocity: dw,
            landed: self.landed,
        }
    }
}

impl ArmBackend for SimWorld<'_> {
    fn command_joints(&mut self, arm: usize, q: &[f64]) {
        if self.faults.command_latency_s > 0.0 {
            self.pending
                .push_back((self.t + self.faults.command_latency_s, arm, q.to_vec()));
        } else {
            self.q_cmd[arm].copy_from_slice(q);
        }
    }

    fn joints(&self, arm: usize) -> &[f64] {
        &self.q[arm]
    }

    fn freeze_joints(&mut self, arm: usize, q: &[f64]) {
        // Commands in flight (command latency) are dropped and stalls end:
        // the stop acts at the next servo cycle.
        self.pending.retain(|(_, a, _)| *a != arm);
        self.q_cmd[arm].copy_from_slice(q);
    }

    fn command_gripper(&mut self, arm: usize, close: bool) {
        self.closing[arm] = close;
    }

    fn gripper_closed(&self, arm: usize) -> bool {
        self.progress[arm] >= 1.0
    }

    fn holding_object(&self) -> bool {
        self.held.is_some()
    }

    fn slip_reason(&self) -> Option<String> {
        match &self.verdict {
            Some(GraspVerdict::Slips(why)) => Some(why.clone()),
            _ => None,
        }
    }
}

impl VisionSource for SimWorld<'_> {
    fn poll_observation(&mut self) -> Option<Observation> {
        if self.t + 1e-9 < self.next_frame {
            return None;
        }
        self.next_frame += self.camera_period;
        self.frame_index += 1;
        let t = self.t;
        let world_from_camera = self.world_from_body() * self.body_from_camera;
        let world_from_object = self.world_from_object();
        let camera_from_object = world_from_camera.inverse() * world_from_object;
        let c = camera_from_object * self.center_in_object;
        let range = c.coords.norm();
        let s = &self.vision;
        let sp = s.position_sigma_m + range * s.position_sigma_per_m;
        let sr = s.rotation_sigma_deg.to_radians().max(1e-4);
        let mut cov = Matrix6::zeros();
        for k in 0..3 {
            cov[(k, k)] = sp.max(1e-4).powi(2);
            cov[(3 + k, 3 + k)] = sr * sr;
        }
        let none = |covariance| {
            Some(Observation {
                t,
                camera_from_object: None,
                covariance,
            })
        };
        // Faults: a blackout sends nothing, a frozen frame the last estimate.
        if self.faults.camera_blackout_s > 0.0 && (self.blackout.0..self.blackout.1).contains(&t) {
            return none(cov);
        }
        if self.faults.frozen_frame_rate > 0.0
            && self.rng_fault.uniform() < self.faults.frozen_frame_rate
            && self.last_observation.is_some()
        {
            return Some(Observation {
                t,
                camera_from_object: self.last_observation.map(|o| o.0),
                covariance: self.last_observation.map_or(cov, |o| o.1),
            });
        }
        if self.pipeline.is_some() {
            // The camera's pose as the vision knows it: the autopilot's
            // estimate, never the truth.
            let estimated = self.uav_telemetry().world_from_body * self.body_from_camera;
            let p = self.pipeline.as_mut()?;
            let t0 = std::time::Instant::now();
            // The camera renders from the truth ...
            // (colour only when the vision reads it: the detector's).
            let colour = p.perceiver.wants_colour() || p.keep_frames;
            let f = p.scene.frame_with(
                &world_from_camera,
                &world_from_object,
                t,
                self.frame_index,
                colour,
            );
            let t1 = std::time::Instant::now();
            // ... and the vision sees only the frame and the estimate.
            let percept = p.perceiver.step(&f.rgbd(Some(estimated))).ok();
            p.ms.push((
                (t1 - t0).as_secs_f64() * 1e3,
                t1.elapsed().as_secs_f64() * 1e3,
            ));
            if let Some(cs) = percept.as_ref().and_then(|q| q.output.cold_start) {
                p.cold_starts.push(cs.1);
            }
            p.detector_missed += usize::from(percept.as_ref().is_some_and(|q| q.detector_missed));
            if p.keep_frames {
                p.frames.push(HandedFrame {
                    frame: f,
                    world_from_camera: estimated,
                });
            }
            let measured = percept.and_then(|q| q.output.measured);
            // Scored against the truth after the vision is done with the
            // frame; nothing of it goes back.
            if visible_center(&self.intrinsics, &c, range, self.min_range, self.max_range) {
                p.errors.in_view += 1;
                if let Some((pose, _)) = &measured {
                    p.errors.measured += 1;
                    let e = pose * self.center_in_object - c;
                    let r = (pose.rotation.inverse() * camera_from_object.rotation).angle();
                    p.errors.samples.push((range, [e.x, e.y, e.z], r));
                }
            }
            self.last_observation = measured.or(self.last_observation);
            return match measured {
                Some((pose, covariance)) => Some(Observation {
                    t,
                    camera_from_object: Some(pose),
                    covariance,
                }),
                None => none(cov),
            };
        }
        let r = &mut self.rng_vision;
        let visible = visible_center(&self.intrinsics, &c, range, self.min_range, self.max_range);
        let (drop, outlier) = (r.uniform(), r.uniform());
        let (dp, dr) = if outlier < s.outlier_rate {
            displacement(r, 0.05, 20f64.to_radians(), true)
        } else {
            displacement(r, sp, sr, false)
        };
        if !visible || drop < s.drop_rate {
            return none(cov);
        }
        let est = displaced(&camera_from_object, &dp, &dr);
        self.last_observation = Some((est, cov));
        Some(Observation {
            t,
            camera_from_object: Some(est),
            covariance: cov,
        })
    }

    fn body_from_camera(&self) -> Isometry3<f64> {
        self.body_from_camera
    }
}

impl Clock for SimWorld<'_> {
    fn now(&self) -> f64 {
        self.t
    }

    fn advance(&mut self, dt: f64) {
        if self.drift_sigma > 0.0 {
            let r = &mut self.rng_drift;
            let n = Vector3::new(r.normal(), r.normal(), r.normal());
            self.drift += n * (self.drift_sigma * dt.sqrt());
        }
        self.step_uav(dt);
        self.step_arms(dt);
        self.t += dt;
        self.tick += 1;
    }
}

/// Why a flight's world could not be built.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    /// `vision.mode = "pipeline"` without a mesh to render.
    #[error("vision.mode = \"pipeline\" needs the object mesh")]
    NoMesh,
    /// The tracker's model cloud.
    #[error(transparent)]
    Tracker(#[from] crate::perception::tracker::TrackerError),
    /// The pipeline's detector could not be loaded.
    #[error(transparent)]
    Detector(#[from] crate::perception::detector::DetectorError),
}

/// What a simulated flight needs besides the seed.
#[derive(Clone, Copy)]
pub struct Flight<'a> {
    /// The scenario.
    pub scenario: &'a Scenario,
    /// The planner (platform, gripper, options).
    pub planner: &'a crate::planner::Planner,
    /// The object (shape, candidates, contact model).
    pub object: &'a crate::planner::ObjectModel,
    /// What `vision.mode = "pipeline"` renders and how it seeds a track;
    /// unused by the calibrated model.
    pub visual: Option<Visual<'a>>,
}

impl<'a> Flight<'a> {
    /// The world of this flight for `seed` (vision aims at the centre of
    /// mass). Fails only when the pipeline vision is asked for without a
    /// mesh or its model cloud cannot be built.
    pub fn world(&self, seed: u64) -> Result<SimWorld<'a>, FlightError> {
        let mut w = SimWorld::new(
            self.scenario,
            seed,
            &self.planner.platform,
            &self.planner.gripper,
            &self.object.shape,
            self.object.contact_model,
            Point3::from(self.object.contact_model.center),
        );
        if self.scenario.vision.mode == "pipeline" {
            let Some(v) = self.visual else {
                return Err(FlightError::NoMesh);
            };
            w.use_pipeline(&v)?;
        }
        Ok(w)
    }

    /// The mission of this flight, everything Idle.
    pub fn mission(&self) -> crate::mission::Mission<'a> {
        crate::mission::Mission::new(
            crate::mission::MissionParams::from_scenario(self.scenario),
            self.planner,
            self.object,
        )
    }

    /// Fly once with `seed`; `observe` sees the mission and the world after
    /// every tick.
    pub fn fly(
        &self,
        seed: u64,
        observe: impl FnMut(&crate::mission::Mission<'_>, &SimWorld<'_>),
    ) -> Result<crate::mission::MissionReport, FlightError> {
        Ok(self.fly_scored(seed, observe)?.0)
    }

    /// [`Flight::fly`], with the pipeline vision's scores (`None` with the
    /// calibrated model).
    pub fn fly_scored(
        &self,
        seed: u64,
        observe: impl FnMut(&crate::mission::Mission<'_>, &SimWorld<'_>),
    ) -> Result<(crate::mission::MissionReport, Option<VisionErrors>), FlightError> {
        let mut world = self.world(seed)?;
        let mut params = crate::mission::MissionParams::from_scenario(self.scenario);
        // Fault: an emergency stop at a seeded time in a share of the runs.
        let f = self.scenario.faults.estop_rate;
        if f > 0.0 {
            let mut r = stream(seed, FAULT_STREAM, 3);
            if r.uniform() < f {
                params.estop_at = Some(r.uniform() * self.scenario.mission.timeout_s);
            }
        }
        let mut m = crate::mission::Mission::new(params, self.planner, self.object);
        let report = crate::mission::run(&mut m, &mut world, observe);
        Ok((report, world.vision_errors().cloned()))
    }
}
