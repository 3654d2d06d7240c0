//! The mission of paper section 5: five state machines (global, UAV
//! controller, vision, grasp planner, arm controller) driven by a clock they
//! are given, talking to the machines through the traits of [`backend`].
//!
//! Owns: the states, their transitions (each logged with its cause), the
//! position-based visual servoing (DLS IK toward the approach pose, then the
//! grasp, with the target updated every control tick from the latest
//! filtered estimate), grasp switching with hysteresis, the arm
//! controller's speed/acceleration limits, keep-out refusal and emergency
//! stop, and the safety monitor. Does not own: physics (`sim::world`), arm
//! maths (`kinematics`), grasp feasibility (`planner`), the pose filter
//! (`perception::ekf`), files.
//!
//! # One control tick (`Mission::tick`)
//! 1. Emergency stop: if requested (from outside through
//!    [`Mission::request_estop`], or the scenario's `estop_at_s`), the arm
//!    controller enters `EStop` and commands the measured joints (frozen),
//!    the UAV is told to `Hold`, and every machine stops. This happens in the
//!    tick that sees the request, from any state.
//! 2. Vision: every new camera estimate goes, in the world frame (through
//!    the autopilot's body pose and the camera mount), into the
//!    constant-velocity EKF; `Found` after 3 accepted updates, `Lost` when
//!    the filter is lost.
//! 3. Global: Idle -> Approach (take-off, initial waypoint at the object's
//!    prior position, hold until Found) -> Grasp -> Homing -> Done; Aborted
//!    on timeout or when the planner fails (the UAV then goes home and
//!    lands).
//! 4. UAV: Idle, TakeOff, Hover, Waypoint, Tracking (follows the estimate so
//!    that the object sits at `grasp_position` in the body frame; sends
//!    Approach once it has stayed within 8 cm of it for 0.5 s; ends when the
//!    object is lost or grasped), Landing, Landed.
//! 5. Planner: Planning (ranked list at the estimated pose) -> Servo (toward
//!    the approach pose) -> Grasp (final move) -> Closing -> Holding; on a
//!    slip it releases and retries up to `grasp_attempts`. The re-check of
//!    the current grasp runs at `check_hz` on the sim clock (deterministic;
//!    a thread on hardware): after `switch_after` failed checks in a row,
//!    and no sooner than `switch_dwell_s` after the last switch, it switches
//!    to the best-ranked grasp feasible at the latest pose, or re-plans.
//! 6. Arm controller: rate-limits each joint command (speed and
//!    acceleration, stopping in time), clamps to the joint limits, and
//!    refuses any command whose links enter the keep-out box.

pub mod backend;
pub mod scenario;

use nalgebra::{Isometry3, Matrix3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::kinematics::chain::Frames;
use crate::kinematics::ik::{IkOptions, IkSolver, Task};
use crate::perception::ekf::{EkfParams, PoseEkf, TrackState};
use crate::planner::{ArmGrasp, DualGrasp, ObjectModel, Planner};
pub use backend::{
    ArmBackend, Backend, Clock, Observation, UavBackend, UavCommand, UavTelemetry, VisionSource,
};
pub use scenario::{Scenario, ScenarioError};

/// Final-approach tolerance of the tools before closing (m, rad).
const CLOSE_TOLERANCE: (f64, f64) = (0.008, 0.0873);
/// Share of the gripper's force the weight may need at the estimated
/// contacts when a closure starts.
const GRIP_SHARE: f64 = 0.9;

/// Which state machine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Machine {
    /// The global mission.
    Global,
    /// The UAV controller.
    Uav,
    /// Vision.
    Vision,
    /// The grasp planner.
    Planner,
    /// The arm controller.
    Arm,
}

/// Global mission states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum GlobalState {
    /// Waiting for Start.
    Idle,
    /// Take-off, initial waypoint, hold until Found.
    Approach,
    /// Visual servoing and grasping.
    Grasp,
    /// Flying home and landing.
    Homing,
    /// Landed (with the object when the grasp held).
    Done,
    /// Gave up (timeout, no grasp); the UAV lands at home.
    Aborted,
    /// Emergency stop: arms frozen, UAV hovering.
    EStopped,
}

/// UAV controller states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum UavState {
    /// On the ground.
    Idle,
    /// Climbing.
    TakeOff,
    /// Holding position.
    Hover,
    /// Flying to a waypoint.
    Waypoint,
    /// Following the object.
    Tracking,
    /// Descending.
    Landing,
    /// On the ground after a flight.
    Landed,
}

/// Vision states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum VisionState {
    /// Not started.
    Idle,
    /// No track yet.
    Searching,
    /// Tracking the object.
    Found,
    /// The track was lost.
    Lost,
}

/// Grasp planner states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum PlannerState {
    /// Waiting for Approach.
    Idle,
    /// Building the ranked list.
    Planning,
    /// Servoing toward the approach pose.
    Servo,
    /// The final move onto the grasp.
    Grasp,
    /// Closing the grippers.
    Closing,
    /// Holding the object.
    Holding,
    /// Opening after a slip.
    Release,
    /// No feasible grasp.
    Failed,
    /// Stopped by the emergency stop.
    Stopped,
}

/// Arm controller states.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub enum ArmState {
    /// Holding home.
    Idle,
    /// Following targets.
    Active,
    /// Emergency stop: joints frozen.
    EStop,
}

/// One logged transition.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Transition {
    /// Sim time (s).
    pub t: f64,
    /// Which machine.
    pub machine: Machine,
    /// From state.
    pub from: String,
    /// To state.
    pub to: String,
    /// Why.
    pub cause: String,
}

/// A grasp switch.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SwitchEvent {
    /// Sim time (s).
    pub t: f64,
    /// Rank of the grasp given up (in the list it came from).
    pub from_rank: usize,
    /// Rank of the new grasp (in its list).
    pub to_rank: usize,
    /// Whether a new plan was made for it.
    pub replanned: bool,
}

/// A broken safety invariant.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct SafetyEvent {
    /// Sim time (s).
    pub t: f64,
    /// `keep_out`, `arm_collision`, `joint_limit`, `joint_speed` or `estop`.
    pub kind: String,
    /// What exactly.
    pub detail: String,
}

/// How a mission ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Outcome {
    /// Landed holding the object.
    Success,
    /// Landed without the object.
    Failed,
    /// Aborted (timeout or no feasible grasp), landed.
    Aborted,
    /// Emergency stop.
    EStopped,
    /// The hard time limit passed before the UAV landed.
    TimedOut,
}

/// Settings of a mission (from a scenario).
#[derive(Debug, Clone, PartialEq)]
pub struct MissionParams {
    /// Control period (s).
    pub dt: f64,
    /// Time limit (s).
    pub timeout_s: f64,
    /// Home position (world).
    pub home: Point3<f64>,
    /// Take-off height above home (m).
    pub takeoff_height: f64,
    /// Prior object position (world): where the initial waypoint looks.
    pub object_prior: Point3<f64>,
    /// Object in the body frame at the initial waypoint.
    pub observe_offset: Vector3<f64>,
    /// Object in the body frame while grasping.
    pub grasp_position: Vector3<f64>,
    /// Object heading in the body frame while grasping (rad).
    pub grasp_yaw: f64,
    /// Ranked grasps kept.
    pub top: usize,
    /// Re-check period (s).
    pub check_period: f64,
    /// Failed re-checks in a row before switching.
    pub switch_after: usize,
    /// Least time between switches (s).
    pub switch_dwell: f64,
    /// Grasp attempts.
    pub grasp_attempts: usize,
    /// Joint speed limit (rad/s).
    pub max_joint_speed: f64,
    /// Joint acceleration limit (rad/s^2).
    pub max_joint_accel: f64,
    /// Emergency stop at this time (s).
    pub estop_at: Option<f64>,
    /// The object's mass (kg), for the grip a closure needs.
    pub object_mass_kg: f64,
    /// The largest normal force of one gripper (N).
    pub grip_force_n: f64,
}

impl MissionParams {
    /// The mission settings of a scenario.
    pub fn from_scenario(s: &Scenario) -> MissionParams {
        MissionParams {
            dt: 1.0 / s.mission.control_hz,
            timeout_s: s.mission.timeout_s,
            home: Point3::from(s.uav.home),
            takeoff_height: s.uav.takeoff_height_m,
            object_prior: Point3::from(s.object.position),
            observe_offset: Vector3::from(s.uav.observe_offset),
            grasp_position: Vector3::from(s.arms.grasp_position),
            grasp_yaw: s.arms.grasp_yaw_deg.to_radians(),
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
}

/// What one mission did.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct MissionReport {
    /// How it ended.
    pub outcome: Outcome,
    /// Sim time at the end (s).
    pub sim_time_s: f64,
    /// Sim time when the grippers first held the object (s).
    pub time_to_grasp_s: Option<f64>,
    /// Grasp switches.
    pub switches: Vec<SwitchEvent>,
    /// Plans made (the first one and re-plans).
    pub plans: usize,
    /// Grasp closures tried (closed to the end).
    pub grasp_attempts: usize,
    /// Closures stopped and reopened before the jaws met, because a tool
    /// left the final-approach tolerance while closing (measured joints
    /// against the estimate's grasp; no truth).
    pub closures_aborted: usize,
    /// Closures that closed and did not hold (the slips).
    pub slips: usize,
    /// Arm commands refused by the keep-out check.
    pub refused_commands: usize,
    /// Broken invariants (must be empty).
    pub safety: Vec<SafetyEvent>,
    /// Every transition.
    pub transitions: Vec<Transition>,
    /// Control ticks run.
    pub ticks: u64,
    /// Why it aborted or failed, if it did.
    pub reason: Option<String>,
    /// Camera frames, pose estimates in them, estimates the filter's gate rejected.
    pub vision_frames: [usize; 3],
}

/// The five machines and what they remember.
pub struct Mission<'a> {
    p: MissionParams,
    planner: &'a Planner,
    object: &'a ObjectModel,
    /// Global state.
    pub global: GlobalState,
    /// UAV controller state.
    pub uav: UavState,
    /// Vision state.
    pub vision: VisionState,
    /// Planner state.
    pub planner_state: PlannerState,
    /// Arm controller state.
    pub arm: ArmState,
    log: Vec<Transition>,
    yaw: f64,
    // vision
    ekf: PoseEkf,
    accepted: usize,
    /// Camera frames, estimates in them, estimates rejected by the gate.
    vision_counts: [usize; 3],
    world_from_object: Option<Isometry3<f64>>,
    /// Where the object was last seen (world), while Found.
    last_seen: Option<Point3<f64>>,
    object_velocity: Vector3<f64>,
    body_from_object: Option<Isometry3<f64>>,
    body_from_object_next: Option<Isometry3<f64>>,
    /// Recent `body_from_object` positions (2 s): the oscillation envelope.
    recent: std::collections::VecDeque<(f64, Vector3<f64>)>,
    // UAV
    waypoint: Point3<f64>,
    in_place_since: Option<f64>,
    approach_sent: bool,
    // planner
    ranked: Vec<DualGrasp>,
    current: usize,
    current_arms: Option<[ArmGrasp; 2]>,
    bad_checks: usize,
    last_switch: f64,
    next_check: f64,
    next_plan: f64,
    last_plan: f64,
    plan_tries: usize,
    settled_since: Option<f64>,
    /// Closures stopped before the jaws met (the tools left the tolerance).
    closures_aborted: usize,
    /// Of those, in a row on the current grasp.
    aborted_here: usize,
    /// Closures that closed and did not hold.
    slips: usize,
    /// The current grasp failed (it slipped, or its closures kept being
    /// stopped): the next re-check switches away from it.
    force_switch: bool,
    switches: Vec<SwitchEvent>,
    plans: usize,
    attempts: usize,
    reason: Option<String>,
    time_to_grasp: Option<f64>,
    // arm controller
    targets: [Option<Vec<f64>>; 2],
    target_ok: [bool; 2],
    desired_tool: [Option<Isometry3<f64>>; 2],
    tracking: [bool; 2],
    q_cmd: [Vec<f64>; 2],
    v_cmd: [Vec<f64>; 2],
    limits: [Vec<(f64, f64)>; 2],
    frames: Frames,
    refused: usize,
    refusing: [bool; 2],
    gripper_cmd: [bool; 2],
    // emergency stop
    estop_requested: Option<String>,
    estop_t: Option<f64>,
    frozen: [Vec<f64>; 2],
    last_uav_cmd: Option<UavCommand>,
    started: bool,
    ticks: u64,
}

fn set_state<S: std::fmt::Debug + PartialEq + Copy>(
    log: &mut Vec<Transition>,
    t: f64,
    machine: Machine,
    state: &mut S,
    to: S,
    cause: &str,
) {
    if *state != to {
        log.push(Transition {
            t,
            machine,
            from: format!("{:?}", *state),
            to: format!("{to:?}"),
            cause: cause.to_string(),
        });
        *state = to;
    }
}

/// Rotate a 6x6 pose covariance (position, rotation blocks) by `r`.
fn rotate_covariance(c: &Matrix6<f64>, r: &Matrix3<f64>) -> Matrix6<f64> {
    let mut big = Matrix6::zeros();
    big.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    big.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
    big * c * big.transpose()
}

impl<'a> Mission<'a> {
    /// A mission with everything Idle, arms at home.
    pub fn new(p: MissionParams, planner: &'a Planner, object: &'a ObjectModel) -> Mission<'a> {
        let home = [
            planner.platform.arms[0].q_home.clone(),
            planner.platform.arms[1].q_home.clone(),
        ];
        let d = p.object_prior - p.home;
        let yaw = d.y.atan2(d.x);
        let n = [home[0].len(), home[1].len()];
        Mission {
            planner,
            object,
            global: GlobalState::Idle,
            uav: UavState::Idle,
            vision: VisionState::Idle,
            planner_state: PlannerState::Idle,
            arm: ArmState::Idle,
            log: Vec::new(),
            yaw,
            // The filter runs in the world frame, where the object is static
            // or slow (a crawler): low process noise gives a smooth target
            // while the body's own motion comes exactly from telemetry.
            ekf: PoseEkf::new(EkfParams {
                accel_psd: 0.01,
                angular_accel_psd: 0.02,
                ..EkfParams::default()
            }),
            accepted: 0,
            vision_counts: [0; 3],
            world_from_object: None,
            last_seen: None,
            object_velocity: Vector3::zeros(),
            body_from_object: None,
            body_from_object_next: None,
            recent: std::collections::VecDeque::new(),
            waypoint: p.home,
            in_place_since: None,
            approach_sent: false,
            ranked: Vec::new(),
            current: 0,
            current_arms: None,
            bad_checks: 0,
            last_switch: f64::NEG_INFINITY,
            next_check: 0.0,
            next_plan: 0.0,
            last_plan: f64::NEG_INFINITY,
            plan_tries: 0,
            settled_since: None,
            closures_aborted: 0,
            aborted_here: 0,
            slips: 0,
            force_switch: false,
            switches: Vec::new(),
            plans: 0,
            attempts: 0,
            reason: None,
            time_to_grasp: None,
            targets: [None, None],
            target_ok: [false; 2],
            desired_tool: [None, None],
            tracking: [false; 2],
            v_cmd: [vec![0.0; n[0]], vec![0.0; n[1]]],
            limits: [
                planner.platform.arms[0].limits(false),
                planner.platform.arms[1].limits(false),
            ],
            frozen: home.clone(),
            q_cmd: home,
            frames: Frames::default(),
            refused: 0,
            refusing: [false; 2],
            gripper_cmd: [false; 2],
            estop_requested: None,
            estop_t: None,
            last_uav_cmd: None,
            started: false,
            ticks: 0,
            p,
        }
    }

    /// The settings.
    pub fn params(&self) -> &MissionParams {
        &self.p
    }

    /// Ask for the emergency stop (honoured in the next tick).
    pub fn request_estop(&mut self, cause: &str) {
        if self.estop_requested.is_none() {
            self.estop_requested = Some(cause.to_string());
        }
    }

    /// When the emergency stop was entered.
    pub fn estop_time(&self) -> Option<f64> {
        self.estop_t
    }

    /// The joints frozen by the emergency stop.
    pub fn frozen_joints(&self) -> &[Vec<f64>; 2] {
        &self.frozen
    }

    /// The last command sent to the UAV.
    pub fn last_uav_command(&self) -> Option<UavCommand> {
        self.last_uav_cmd
    }

    /// The transitions so far.
    pub fn transitions(&self) -> &[Transition] {
        &self.log
    }

    /// Joint targets the planner currently asks for (before the arm
    /// controller's limits).
    pub fn targets(&self) -> &[Option<Vec<f64>>; 2] {
        &self.targets
    }

    /// The two arms' grasp being servoed to (or held), if any.
    pub fn current_grasp(&self) -> Option<&[ArmGrasp; 2]> {
        self.current_arms.as_ref()
    }

    /// The filtered `world_from_object`, while Found.
    pub fn estimate(&self) -> Option<Isometry3<f64>> {
        self.world_from_object
    }

    /// Whether the mission has ended (after this, `tick` does nothing).
    pub fn finished(&self, t: f64) -> bool {
        match self.global {
            GlobalState::Done => true,
            GlobalState::Aborted => self.uav == UavState::Landed,
            GlobalState::EStopped => self.estop_t.is_some_and(|e| t >= e + 1.0),
            _ => t > self.p.timeout_s + 60.0,
        }
    }

    fn uav_cmd<B: Backend>(&mut self, b: &mut B, c: UavCommand) {
        b.command_uav(c);
        self.last_uav_cmd = Some(c);
    }

    /// Run one control tick at the backend's current time (module doc).
    pub fn tick<B: Backend>(&mut self, b: &mut B) {
        let t = b.now();
        self.ticks += 1;
        if let Some(at) = self.p.estop_at {
            if t >= at {
                self.request_estop("scenario estop_at_s");
            }
        }
        if self.arm == ArmState::EStop {
            for arm in 0..2 {
                b.command_joints(arm, &self.frozen[arm]);
            }
            self.uav_cmd(b, UavCommand::Hold);
            return;
        }
        if let Some(cause) = self.estop_requested.clone() {
            self.enter_estop(b, t, &cause);
            return;
        }
        let tel = b.uav_telemetry();
        self.step_vision(b, t, &tel);
        self.step_global(t);
        self.step_uav(b, t, &tel);
        self.step_planner(b, t);
        self.step_arms(b, t);
    }

    fn enter_estop<B: Backend>(&mut self, b: &mut B, t: f64, cause: &str) {
        for arm in 0..2 {
            self.frozen[arm] = b.joints(arm).to_vec();
            self.q_cmd[arm] = self.frozen[arm].clone();
            self.v_cmd[arm].iter_mut().for_each(|v| *v = 0.0);
            b.freeze_joints(arm, &self.frozen[arm]);
        }
        self.uav_cmd(b, UavCommand::Hold);
        self.estop_t = Some(t);
        let log = &mut self.log;
        set_state(log, t, Machine::Arm, &mut self.arm, ArmState::EStop, cause);
        set_state(
            log,
            t,
            Machine::Global,
            &mut self.global,
            GlobalState::EStopped,
            cause,
        );
        set_state(log, t, Machine::Uav, &mut self.uav, UavState::Hover, cause);
        set_state(
            log,
            t,
            Machine::Planner,
            &mut self.planner_state,
            PlannerState::Stopped,
            cause,
        );
    }

    fn step_vision<B: Backend>(&mut self, b: &mut B, t: f64, tel: &UavTelemetry) {
        if self.vision == VisionState::Idle {
            if !self.started {
                return;
            }
            set_state(
                &mut self.log,
                t,
                Machine::Vision,
                &mut self.vision,
                VisionState::Searching,
                "start",
            );
        }
        let body_from_camera = b.body_from_camera();
        while let Some(obs) = b.poll_observation() {
            self.vision_counts[0] += 1;
            let Some(c) = obs.camera_from_object else {
                continue;
            };
            self.vision_counts[1] += 1;
            let world_from_camera = tel.world_from_body * body_from_camera;
            let meas = world_from_camera * c;
            let r = world_from_camera.rotation.to_rotation_matrix().into_inner();
            let cov = rotate_covariance(&obs.covariance, &r);
            let was = self.ekf.state();
            if let Ok(o) = self.ekf.update(obs.t.min(t), &meas, &cov) {
                use crate::perception::ekf::UpdateOutcome;
                match o {
                    UpdateOutcome::Initialised => self.accepted = 1,
                    UpdateOutcome::Accepted { .. } => self.accepted += 1,
                    UpdateOutcome::Rejected { .. } => self.vision_counts[2] += 1,
                }
                if was == TrackState::Lost && self.ekf.state() == TrackState::Tracking {
                    self.accepted = 1;
                }
            }
        }
        if self.ekf.state() != TrackState::Uninitialised {
            let _ = self.ekf.predict(t);
        }
        let state = self.ekf.state();
        match self.vision {
            VisionState::Searching | VisionState::Lost => {
                if state == TrackState::Tracking && self.accepted >= 3 {
                    set_state(
                        &mut self.log,
                        t,
                        Machine::Vision,
                        &mut self.vision,
                        VisionState::Found,
                        "3 estimates accepted by the filter",
                    );
                }
            }
            VisionState::Found => {
                if state == TrackState::Lost {
                    set_state(
                        &mut self.log,
                        t,
                        Machine::Vision,
                        &mut self.vision,
                        VisionState::Lost,
                        "no accepted estimate for 0.5 s",
                    );
                }
            }
            VisionState::Idle => {}
        }
        if self.vision == VisionState::Found {
            let w = self.ekf.pose().ok();
            self.world_from_object = w;
            if let Some(w) = w {
                self.last_seen = Some(Point3::from(w.translation.vector));
            }
            self.object_velocity = self.ekf.velocities().0;
            if let Some(w) = w {
                let body = tel.world_from_body;
                let bo = body.inverse() * w;
                self.body_from_object = Some(bo);
                self.recent.push_back((t, bo.translation.vector));
                while self.recent.front().is_some_and(|(t0, _)| t - t0 > 2.0) {
                    self.recent.pop_front();
                }
                // One tick ahead: the command applies at the next servo cycle.
                let dt = self.p.dt;
                let body_next = Isometry3::from_parts(
                    Translation3::from(body.translation.vector + tel.velocity * dt),
                    UnitQuaternion::from_scaled_axis(tel.angular_velocity * dt) * body.rotation,
                );
                let w_next = Isometry3::from_parts(
                    Translation3::from(w.translation.vector + self.object_velocity * dt),
                    w.rotation,
                );
                self.body_from_object_next = Some(body_next.inverse() * w_next);
            }
        } else {
            self.world_from_object = None;
            self.body_from_object = None;
            self.body_from_object_next = None;
            self.recent.clear();
        }
    }

    fn step_global(&mut self, t: f64) {
        let log = &mut self.log;
        if !self.started {
            self.started = true;
            set_state(
                log,
                t,
                Machine::Global,
                &mut self.global,
                GlobalState::Approach,
                "start",
            );
            set_state(
                log,
                t,
                Machine::Uav,
                &mut self.uav,
                UavState::TakeOff,
                "take_off",
            );
            set_state(
                log,
                t,
                Machine::Arm,
                &mut self.arm,
                ArmState::Active,
                "start",
            );
            return;
        }
        if t > self.p.timeout_s && matches!(self.global, GlobalState::Approach | GlobalState::Grasp)
        {
            self.reason = Some(format!("timeout after {:.0} s", self.p.timeout_s));
            self.abort(t, "timeout");
            return;
        }
        match self.global {
            GlobalState::Approach if self.uav == UavState::Tracking && self.approach_sent => {
                set_state(
                    log,
                    t,
                    Machine::Global,
                    &mut self.global,
                    GlobalState::Grasp,
                    "approach: object in place",
                );
            }
            GlobalState::Grasp => {
                if self.planner_state == PlannerState::Holding {
                    set_state(
                        log,
                        t,
                        Machine::Global,
                        &mut self.global,
                        GlobalState::Homing,
                        "grasped",
                    );
                    self.waypoint = Point3::new(
                        self.p.home.x,
                        self.p.home.y,
                        self.p.home.z + self.p.takeoff_height,
                    );
                    set_state(
                        log,
                        t,
                        Machine::Uav,
                        &mut self.uav,
                        UavState::Waypoint,
                        "homing",
                    );
                } else if self.planner_state == PlannerState::Failed {
                    let why = self
                        .reason
                        .clone()
                        .unwrap_or_else(|| "planner failed".into());
                    self.abort(t, &why);
                }
            }
            GlobalState::Homing if self.uav == UavState::Landed => {
                set_state(
                    log,
                    t,
                    Machine::Global,
                    &mut self.global,
                    GlobalState::Done,
                    "landed",
                );
            }
            _ => {}
        }
    }

    fn abort(&mut self, t: f64, cause: &str) {
        let log = &mut self.log;
        set_state(
            log,
            t,
            Machine::Global,
            &mut self.global,
            GlobalState::Aborted,
            cause,
        );
        if !matches!(self.planner_state, PlannerState::Holding) {
            set_state(
                log,
                t,
                Machine::Planner,
                &mut self.planner_state,
                PlannerState::Failed,
                cause,
            );
        }
        self.waypoint = Point3::new(
            self.p.home.x,
            self.p.home.y,
            self.p.home.z + self.p.takeoff_height,
        );
        if !matches!(
            self.uav,
            UavState::Idle | UavState::Landed | UavState::Landing
        ) {
            set_state(
                log,
                t,
                Machine::Uav,
                &mut self.uav,
                UavState::Waypoint,
                "abort: homing",
            );
        }
    }

    fn observe_point(&self) -> Point3<f64> {
        let rz = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw);
        self.p.object_prior - rz * self.p.observe_offset
    }

    fn step_uav<B: Backend>(&mut self, b: &mut B, t: f64, tel: &UavTelemetry) {
        let pos = Point3::from(tel.world_from_body.translation.vector);
        let speed = tel.velocity.norm();
        let cmd = match self.uav {
            UavState::Idle => UavCommand::Idle,
            UavState::TakeOff => {
                let h = self.p.home.z + self.p.takeoff_height;
                if (pos.z - h).abs() < 0.1 {
                    set_state(
                        &mut self.log,
                        t,
                        Machine::Uav,
                        &mut self.uav,
                        UavState::Waypoint,
                        "take-off height reached: initial waypoint",
                    );
                    self.waypoint = self.observe_point();
                }
                UavCommand::TakeOff {
                    height: self.p.takeoff_height,
                }
            }
            UavState::Waypoint => {
                let homing = matches!(self.global, GlobalState::Homing | GlobalState::Aborted);
                if (pos - self.waypoint).norm() < 0.15 && speed < 0.3 {
                    let (to, why) = if homing {
                        (UavState::Landing, "home reached: landing")
                    } else {
                        (UavState::Hover, "waypoint reached: hold until found")
                    };
                    set_state(&mut self.log, t, Machine::Uav, &mut self.uav, to, why);
                }
                UavCommand::Goto {
                    position: self.waypoint,
                    yaw: self.yaw,
                }
            }
            UavState::Hover => {
                if matches!(self.global, GlobalState::Approach | GlobalState::Grasp)
                    && self.vision == VisionState::Found
                {
                    {
                        set_state(
                            &mut self.log,
                            t,
                            Machine::Uav,
                            &mut self.uav,
                            UavState::Tracking,
                            "found",
                        );
                    }
                }
                UavCommand::Hold
            }
            UavState::Tracking => {
                if self.vision != VisionState::Found {
                    set_state(
                        &mut self.log,
                        t,
                        Machine::Uav,
                        &mut self.uav,
                        UavState::Hover,
                        "lost",
                    );
                    self.in_place_since = None;
                    // Back off to where the camera saw the whole object:
                    // the observing pose about where it was last seen (from
                    // near by, the camera may see none of it, or only a
                    // part that no cold start can place).
                    if let Some(w) = self.last_seen {
                        let rz = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw);
                        self.waypoint = w - rz * self.p.observe_offset;
                        set_state(
                            &mut self.log,
                            t,
                            Machine::Uav,
                            &mut self.uav,
                            UavState::Waypoint,
                            "lost: back to the observing pose",
                        );
                    }
                    UavCommand::Hold
                } else if let (Some(w), Some(bo)) = (self.world_from_object, self.body_from_object)
                {
                    // Until Approach is sent, turn so that the object's
                    // heading in the body frame is the nominal one; then
                    // keep the heading (no yaw with the arms out).
                    // Of the two headings that put the object's x axis
                    // along the nominal one (either way: the plan covers
                    // both sides, and a near-symmetric object's estimate
                    // may flip between them), the nearer: a flip must not
                    // turn the UAV, and the object out of view, by 180 deg.
                    if !self.approach_sent {
                        let x = w.rotation * Vector3::x();
                        let want = x.y.atan2(x.x) - self.p.grasp_yaw;
                        let wrap = |a: f64| {
                            (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                                - std::f64::consts::PI
                        };
                        let d = wrap(want - self.yaw);
                        let d = if d.abs() > std::f64::consts::FRAC_PI_2 {
                            wrap(d + std::f64::consts::PI)
                        } else {
                            d
                        };
                        self.yaw += d;
                    }
                    let rz = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw);
                    let target = Point3::from(w.translation.vector) - rz * self.p.grasp_position;
                    let off = (bo.translation.vector - self.p.grasp_position).norm();
                    let x = bo.rotation * Vector3::x();
                    let yaw_off = (x.y.atan2(x.x) - self.p.grasp_yaw).sin().abs();
                    if off < 0.08 && yaw_off < 5f64.to_radians().sin() {
                        let since = *self.in_place_since.get_or_insert(t);
                        if t - since >= 0.5 && !self.approach_sent {
                            self.approach_sent = true;
                            self.log.push(Transition {
                                t,
                                machine: Machine::Uav,
                                from: "Tracking".into(),
                                to: "Tracking".into(),
                                cause: "object in place: Approach sent".into(),
                            });
                        }
                    } else {
                        self.in_place_since = None;
                    }
                    UavCommand::Track {
                        position: target,
                        velocity: self.object_velocity,
                        yaw: self.yaw,
                    }
                } else {
                    UavCommand::Hold
                }
            }
            UavState::Landing => {
                if tel.landed {
                    set_state(
                        &mut self.log,
                        t,
                        Machine::Uav,
                        &mut self.uav,
                        UavState::Landed,
                        "touchdown",
                    );
                    UavCommand::Idle
                } else {
                    UavCommand::Land
                }
            }
            UavState::Landed => UavCommand::Idle,
        };
        self.uav_cmd(b, cmd);
    }

    fn set_planner(&mut self, t: f64, to: PlannerState, cause: &str) {
        set_state(
            &mut self.log,
            t,
            Machine::Planner,
            &mut self.planner_state,
            to,
            cause,
        );
    }

    /// Plan at the latest estimate; returns whether a grasp was found.
    fn plan(&mut self, t: f64) -> bool {
        let Some(bo) = self.body_from_object else {
            return false;
        };
        let (list, _) = self.planner.plan(self.object, &bo, 3 * self.p.top);
        self.plans += 1;
        self.last_plan = t;
        if list.is_empty() {
            return false;
        }
        // Robust to the oscillation: re-order by how many poses of the
        // envelope seen over the last 2 s (its centre and both ends of each
        // axis) keep the grasp feasible, then by score.
        let poses = self.envelope_poses(&bo);
        let mut robust: Vec<(usize, DualGrasp)> = list
            .into_iter()
            .map(|g| {
                let n = poses
                    .iter()
                    .filter(|p| self.planner.still_feasible(self.object, &g, p).is_some())
                    .count();
                (n, g)
            })
            .collect();
        robust.sort_by(|a, b| b.0.cmp(&a.0).then(b.1.score.total_cmp(&a.1.score)));
        robust.truncate(self.p.top);
        self.ranked = robust.into_iter().map(|(_, g)| g).collect();
        self.current = 0;
        self.current_arms = Some(self.ranked[0].arms.clone());
        self.bad_checks = 0;
        true
    }

    /// The current estimate moved to the centre and to both ends of each
    /// axis of the recent relative motion (7 poses).
    fn envelope_poses(&self, bo: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
        let (mut lo, mut hi) = (bo.translation.vector, bo.translation.vector);
        for (_, p) in &self.recent {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let c = (lo + hi) / 2.0;
        let h = (hi - lo) / 2.0;
        let mut out = vec![Isometry3::from_parts(Translation3::from(c), bo.rotation)];
        for k in 0..3 {
            for s in [-1.0, 1.0] {
                let mut v = c;
                v[k] += s * h[k];
                out.push(Isometry3::from_parts(Translation3::from(v), bo.rotation));
            }
        }
        out
    }

    /// The re-check of the current grasp and the switch (module doc).
    fn check_and_switch(&mut self, t: f64) {
        if t < self.next_check {
            return;
        }
        self.next_check = t + self.p.check_period;
        let Some(bo) = self.body_from_object else {
            return;
        };
        let Some(current) = self.ranked.get(self.current) else {
            return;
        };
        if self.force_switch {
            // Failed where it was tried: not tried again now, whatever the
            // re-check says.
            self.bad_checks = self.p.switch_after;
        } else {
            match self.planner.still_feasible(self.object, current, &bo) {
                Some(arms) => {
                    self.bad_checks = 0;
                    self.current_arms = Some(arms);
                }
                None => self.bad_checks += 1,
            }
            if self.bad_checks < self.p.switch_after || t - self.last_switch < self.p.switch_dwell {
                return;
            }
        }
        let from_rank = self.ranked[self.current].rank;
        let mut found = None;
        for (k, g) in self.ranked.iter().enumerate() {
            if k == self.current {
                continue;
            }
            if let Some(arms) = self.planner.still_feasible(self.object, g, &bo) {
                found = Some((k, arms));
                break;
            }
        }
        let replanned = found.is_none();
        if let Some((k, arms)) = found {
            self.current = k;
            self.current_arms = Some(arms);
            self.tracking = [false; 2];
        } else if t - self.last_plan >= 1.0 && self.plan(t) {
            self.tracking = [false; 2];
        } else {
            // Nothing feasible now: keep the current targets, try again later.
            return;
        }
        self.bad_checks = 0;
        self.force_switch = false;
        self.last_switch = t;
        self.settled_since = None;
        self.switches.push(SwitchEvent {
            t,
            from_rank,
            to_rank: self.ranked[self.current].rank,
            replanned,
        });
        self.log.push(Transition {
            t,
            machine: Machine::Planner,
            from: format!("{:?}", self.planner_state),
            to: format!("{:?}", PlannerState::Servo),
            cause: format!(
                "grasp {from_rank} infeasible: switched to {}{}",
                self.ranked[self.current].rank,
                if replanned { " (re-planned)" } else { "" }
            ),
        });
        // A new grasp needs its approach first.
        self.planner_state = PlannerState::Servo;
        self.gripper_cmd = [false; 2];
    }

    /// IK toward the current grasp (`approach`: backed off along the
    /// approach axis) at the predicted pose; updates the joint targets and
    /// the desired tool poses. Seeds, in order: the arm's commanded joints
    /// (continuity), the re-check's solution at the latest pose. Returns
    /// whether both arms have a converged target.
    fn servo_targets(&mut self, approach: bool) -> bool {
        let (Some(bo), Some(arms)) = (self.body_from_object_next, self.current_arms.clone()) else {
            return false;
        };
        let back = if approach {
            self.planner.gripper.approach_distance
        } else {
            0.0
        };
        for g in arms.iter() {
            let arm = g.arm;
            let chain = &self.planner.platform.arms[arm];
            let base_from_body = self.planner.platform.body_from_base[arm].inverse();
            let target =
                base_from_body * bo * g.object_from_tool * Translation3::new(0.0, 0.0, -back);
            self.desired_tool[arm] = Some(target);
            let task = if chain.dof() >= 6 {
                Task::Pose
            } else {
                Task::Position
            };
            let planned = if approach {
                &g.approach_joints
            } else {
                &g.joints
            };
            // A fresh grasp: joint-space move to the re-check's solution
            // (collision-checked, on its IK branch) until close; then the
            // resolved-rate DLS servo (paper eqs. 7-9, a few damped steps per
            // tick from the commanded joints, so the targets are continuous).
            let far = planned
                .iter()
                .zip(&self.q_cmd[arm])
                .any(|(a, b)| (a - b).abs() > 0.15);
            if !self.tracking[arm] && far {
                self.targets[arm] = Some(planned.clone());
                self.target_ok[arm] = false;
                continue;
            }
            self.tracking[arm] = true;
            let opts = IkOptions {
                task,
                max_iterations: 3,
                max_step: 0.08,
                position_tolerance: 2e-4,
                rotation_tolerance: 2e-3,
                ..IkOptions::default()
            };
            let mut solver = IkSolver::new(chain);
            match solver.solve(&target, &self.q_cmd[arm], &opts) {
                Ok(s) => {
                    self.targets[arm] = Some(s.joints);
                    self.target_ok[arm] = true;
                }
                Err(_) => self.target_ok[arm] = false,
            }
        }
        self.target_ok.iter().all(|&ok| ok)
    }

    /// Whether both grippers' jaws, closing from the measured joints, would
    /// land on the object at the latest estimate (see
    /// [`Mission::jaw_contacts`]).
    fn jaws_land<B: Backend>(&self, b: &B) -> bool {
        self.jaw_contacts(b).is_some()
    }

    /// The four contacts (object frame) of both grippers closing from the
    /// measured joints on the object at the latest estimate, by the
    /// gripper's jaw rule (`Gripper::jaw_contacts`, the world's own);
    /// `None` where a jaw would close on nothing, too narrow or outside the
    /// cone. The mission's own check, from its estimate and encoders, never
    /// the truth.
    fn jaw_contacts<B: Backend>(&self, b: &B) -> Option<Vec<crate::quality::ContactPoint>> {
        let object_from_body = self.body_from_object?.inverse();
        let mut contacts = Vec::with_capacity(4);
        for arm in 0..2 {
            let body_from_tool = self.planner.platform.body_from_base[arm]
                * self.planner.platform.arms[arm].fk(b.joints(arm));
            let c = self
                .planner
                .gripper
                .jaw_contacts(&self.object.shape, &(object_from_body * body_from_tool))
                .ok()?;
            contacts.extend(c);
        }
        Some(contacts)
    }

    /// Whether the grip the object's weight needs at the jaw contacts of
    /// the measured joints (at the estimate) is within `share` of the
    /// gripper's force: the world's hold rule, from the mission's own
    /// estimate.
    fn grip_suffices<B: Backend>(&self, b: &B, share: f64) -> bool {
        let (Some(contacts), Some(wo)) = (self.jaw_contacts(b), self.world_from_object) else {
            return false;
        };
        let gravity_in_object = wo.rotation.inverse() * Vector3::new(0.0, 0.0, -1.0);
        crate::planner::gripper::grip_needed(
            &contacts,
            &self.object.contact_model,
            &gravity_in_object,
            self.p.object_mass_kg * crate::planner::gripper::GRAVITY,
        )
        .is_some_and(|need| need <= share * self.p.grip_force_n)
    }

    /// Whether both tools (measured joints) are within `pos` metres and
    /// `rot` radians of their desired poses.
    fn settled<B: Backend>(&mut self, b: &B, pos: f64, rot: f64) -> bool {
        (0..2).all(|arm| {
            let Some(want) = self.desired_tool[arm] else {
                return false;
            };
            if !self.target_ok[arm] {
                return false;
            }
            let have = self.planner.platform.arms[arm].fk(b.joints(arm));
            (have.translation.vector - want.translation.vector).norm() < pos
                && (have.rotation.inverse() * want.rotation).angle() < rot
        })
    }

    fn step_planner<B: Backend>(&mut self, b: &mut B, t: f64) {
        match self.planner_state {
            PlannerState::Idle => {
                if self.global == GlobalState::Grasp {
                    self.set_planner(t, PlannerState::Planning, "approach");
                    self.next_plan = t;
                    self.plan_tries = 0;
                }
            }
            PlannerState::Planning => {
                if t >= self.next_plan && self.body_from_object.is_some() {
                    self.plan_tries += 1;
                    if self.plan(t) {
                        let cause = format!(
                            "{} ranked grasps, best score {:.3}",
                            self.ranked.len(),
                            self.ranked[0].score
                        );
                        self.tracking = [false; 2];
                        self.set_planner(t, PlannerState::Servo, &cause);
                    } else if self.plan_tries >= 6 {
                        self.reason = Some("no feasible dual grasp at the object pose".into());
                        self.set_planner(t, PlannerState::Failed, "no feasible dual grasp");
                    } else {
                        self.next_plan = t + 0.5;
                    }
                }
            }
            PlannerState::Servo | PlannerState::Grasp => {
                if self.body_from_object.is_none() {
                    // Lost: hold the arms where they are commanded.
                    self.settled_since = None;
                    return;
                }
                self.check_and_switch(t);
                let approach = self.planner_state == PlannerState::Servo;
                let converged = self.servo_targets(approach);
                let (pos, rot) = if approach {
                    (0.015, 6f64.to_radians())
                } else {
                    CLOSE_TOLERANCE
                };
                // The closure starts only where the jaws, closed from the
                // measured joints, land on the object at the estimate and
                // the weight's grip is within the gripper's force.
                let lands = approach || (self.jaws_land(b) && self.grip_suffices(b, GRIP_SHARE));
                let ok = converged && lands && self.settled(b, pos, rot);
                if ok {
                    let since = *self.settled_since.get_or_insert(t);
                    let hold = if approach { 0.3 } else { 0.05 };
                    if t - since >= hold {
                        self.settled_since = None;
                        if approach {
                            self.set_planner(t, PlannerState::Grasp, "at the approach pose");
                        } else {
                            self.gripper_cmd = [true, true];
                            self.set_planner(t, PlannerState::Closing, "at the grasp: closing");
                        }
                    }
                } else {
                    self.settled_since = None;
                }
            }
            PlannerState::Closing => {
                let _ = self.servo_targets(false);
                let closed = (0..2).all(|k| b.gripper_closed(k));
                // Without an estimate (a frame gap) nothing says they
                // would miss: the closure goes on.
                if !closed && self.body_from_object.is_some() && !self.jaws_land(b) {
                    // A tool moved off before the jaws met (its jaws would
                    // close beside the object at the estimate): reopen and
                    // settle again rather than close on nothing.
                    // After three in a row on one grasp, that grasp counts
                    // as infeasible here and the re-check switches.
                    self.gripper_cmd = [false, false];
                    self.closures_aborted += 1;
                    self.aborted_here += 1;
                    if self.aborted_here >= 3 {
                        self.aborted_here = 0;
                        self.force_switch = true;
                        self.next_check = t;
                    }
                    self.set_planner(
                        t,
                        PlannerState::Grasp,
                        "closure stopped: the jaws would miss",
                    );
                    return;
                }
                if closed {
                    self.aborted_here = 0;
                    self.attempts += 1;
                    if b.holding_object() {
                        self.time_to_grasp = Some(t);
                        self.targets = [Some(b.joints(0).to_vec()), Some(b.joints(1).to_vec())];
                        self.set_planner(t, PlannerState::Holding, "grippers closed: holding");
                    } else {
                        self.gripper_cmd = [false, false];
                        self.slips += 1;
                        let why = b.slip_reason().unwrap_or_else(|| "no hold".into());
                        self.set_planner(
                            t,
                            PlannerState::Release,
                            &format!("grippers closed: slipped ({why})"),
                        );
                    }
                }
            }
            PlannerState::Release => {
                let _ = self.servo_targets(true);
                if (0..2).all(|k| !b.gripper_closed(k)) {
                    if self.attempts >= self.p.grasp_attempts {
                        self.reason = Some(format!("the grasp slipped {} times", self.attempts));
                        self.set_planner(t, PlannerState::Failed, "attempts exhausted");
                    } else {
                        // Not the same miss again: the next re-check
                        // switches to another grasp (or re-plans).
                        self.force_switch = true;
                        self.next_check = t;
                        self.set_planner(t, PlannerState::Servo, "retry with another grasp");
                    }
                }
            }
            PlannerState::Holding => {}
            PlannerState::Failed => {
                self.targets = [
                    Some(self.planner.platform.arms[0].q_home.clone()),
                    Some(self.planner.platform.arms[1].q_home.clone()),
                ];
                self.gripper_cmd = [false, false];
            }
            PlannerState::Stopped => {}
        }
    }

    fn step_arms<B: Backend>(&mut self, b: &mut B, t: f64) {
        let dt = self.p.dt;
        let vmax = self.p.max_joint_speed;
        let amax = self.p.max_joint_accel;
        for arm in 0..2 {
            let Some(target) = self.targets[arm].clone() else {
                b.command_joints(arm, &self.q_cmd[arm]);
                b.command_gripper(arm, self.gripper_cmd[arm]);
                continue;
            };
            let mut next = self.q_cmd[arm].clone();
            let mut vel = self.v_cmd[arm].clone();
            for j in 0..next.len() {
                let (lo, hi) = self.limits[arm][j];
                let e = target[j].clamp(lo, hi) - self.q_cmd[arm][j];
                let stop = (2.0 * amax * e.abs()).sqrt();
                let v_des = (e / dt).clamp(-vmax, vmax).clamp(-stop, stop);
                let v = (vel[j] + (v_des - vel[j]).clamp(-amax * dt, amax * dt)).clamp(-vmax, vmax);
                // Never step past the target.
                let step = v * dt;
                let step = if step.abs() > e.abs() { e } else { step };
                next[j] = (self.q_cmd[arm][j] + step).clamp(lo, hi);
                vel[j] = (next[j] - self.q_cmd[arm][j]) / dt;
            }
            // Where the servos will be: a joint that lags its command by
            // more than a tick's step (stalled, or late) stays where it is
            // measured while the others go on. That mixture was never
            // checked, so it is checked too: a stalled servo must not let
            // the others carry the arm into the keep-out box.
            let measured = b.joints(arm);
            let lag_tol = vmax * dt * 1.01;
            let reach: Vec<f64> = next
                .iter()
                .zip(measured)
                .zip(&self.q_cmd[arm])
                .map(|((&n, &m), &c)| if (m - c).abs() > lag_tol { m } else { n })
                .collect();
            // Without a lagging joint `reach` is `next`: one check serves.
            let reach_bad = reach != next && {
                self.planner.platform.arms[arm].fk_into(&reach, &mut self.frames);
                self.planner.platform.violates_keep_out(arm, &self.frames)
            };
            self.planner.platform.arms[arm].fk_into(&next, &mut self.frames);
            let keep_out = reach_bad || self.planner.platform.violates_keep_out(arm, &self.frames);
            // The other arm where it is commanded now (arm 0 is checked
            // against arm 1's last command, arm 1 against arm 0's new one).
            let other = &self.q_cmd[1 - arm];
            let pair: [&[f64]; 2] = if arm == 0 {
                [&next, other]
            } else {
                [other, &next]
            };
            let touches = !keep_out && self.planner.links_collide_at(pair);
            if keep_out || touches {
                if !self.refusing[arm] {
                    self.log.push(Transition {
                        t,
                        machine: Machine::Arm,
                        from: "Active".into(),
                        to: "Active".into(),
                        cause: format!(
                            "arm {arm}: command refused, {}",
                            if keep_out {
                                "it enters the keep-out box"
                            } else {
                                "the arms' links would touch"
                            }
                        ),
                    });
                }
                self.refusing[arm] = true;
                self.refused += 1;
                self.v_cmd[arm].iter_mut().for_each(|v| *v = 0.0);
            } else {
                self.refusing[arm] = false;
                self.q_cmd[arm] = next;
                self.v_cmd[arm] = vel;
            }
            b.command_joints(arm, &self.q_cmd[arm]);
            b.command_gripper(arm, self.gripper_cmd[arm]);
        }
    }

    /// The report of the mission so far.
    pub fn report<B: Backend>(&self, b: &B, safety: Vec<SafetyEvent>) -> MissionReport {
        let t = b.now();
        let outcome = match self.global {
            GlobalState::Done if b.holding_object() => Outcome::Success,
            GlobalState::Done => Outcome::Failed,
            GlobalState::Aborted if self.uav == UavState::Landed => Outcome::Aborted,
            GlobalState::EStopped => Outcome::EStopped,
            _ => Outcome::TimedOut,
        };
        let reason = match outcome {
            Outcome::Success => None,
            Outcome::Failed => Some("landed without the object".to_string()),
            Outcome::EStopped => Some("emergency stop".to_string()),
            Outcome::TimedOut => Some(format!("not landed by {:.0} s", t)),
            Outcome::Aborted => self.reason.clone(),
        };
        MissionReport {
            outcome,
            sim_time_s: t,
            time_to_grasp_s: self.time_to_grasp,
            switches: self.switches.clone(),
            plans: self.plans,
            grasp_attempts: self.attempts,
            closures_aborted: self.closures_aborted,
            slips: self.slips,
            refused_commands: self.refused,
            safety,
            transitions: self.log.clone(),
            ticks: self.ticks,
            reason,
            vision_frames: self.vision_counts,
        }
    }
}

/// Checks the safety invariants at every control tick from what the
/// backend measures, independently of the mission's own bookkeeping: joints
/// within limits, joint speed within the limit, no link in the keep-out box,
/// and, after an emergency stop, joints frozen from the next tick on and the
/// UAV told to hold.
#[derive(Default)]
pub struct SafetyMonitor {
    prev: Option<[Vec<f64>; 2]>,
    frames: Frames,
    /// Broken invariants so far.
    pub events: Vec<SafetyEvent>,
}

impl SafetyMonitor {
    /// Check the state after a tick.
    pub fn check<B: Backend>(&mut self, b: &B, m: &Mission<'_>) {
        let t = b.now();
        let platform = &m.planner.platform;
        let dt = m.p.dt;
        let now = [b.joints(0).to_vec(), b.joints(1).to_vec()];
        for arm in 0..2 {
            let limits = platform.arms[arm].limits(false);
            for (j, (&q, &(lo, hi))) in now[arm].iter().zip(&limits).enumerate() {
                if q < lo - 1e-9 || q > hi + 1e-9 {
                    self.events.push(SafetyEvent {
                        t,
                        kind: "joint_limit".into(),
                        detail: format!("arm {arm} joint {j} at {q:.4} outside [{lo:.4}, {hi:.4}]"),
                    });
                }
            }
            if let Some(prev) = &self.prev {
                for (j, (a, p)) in now[arm].iter().zip(&prev[arm]).enumerate() {
                    let v = (a - p).abs() / dt;
                    if v > m.p.max_joint_speed * (1.0 + 1e-6) {
                        self.events.push(SafetyEvent {
                            t,
                            kind: "joint_speed".into(),
                            detail: format!("arm {arm} joint {j} at {v:.3} rad/s"),
                        });
                    }
                }
            }
            platform.arms[arm].fk_into(&now[arm], &mut self.frames);
            if platform.violates_keep_out(arm, &self.frames) {
                self.events.push(SafetyEvent {
                    t,
                    kind: "keep_out".into(),
                    detail: format!("arm {arm} enters the keep-out box"),
                });
            }
            if arm == 1 && m.planner.links_collide_at([&now[0], &now[1]]) {
                self.events.push(SafetyEvent {
                    t,
                    kind: "arm_collision".into(),
                    detail: "the arms' links touch each other".into(),
                });
            }
            if let Some(te) = m.estop_time() {
                if t > te + dt * 0.5 && now[arm] != m.frozen_joints()[arm] {
                    self.events.push(SafetyEvent {
                        t,
                        kind: "estop".into(),
                        detail: format!("arm {arm} moved after the emergency stop"),
                    });
                }
            }
        }
        if m.estop_time().is_some() && m.last_uav_command() != Some(UavCommand::Hold) {
            self.events.push(SafetyEvent {
                t,
                kind: "estop".into(),
                detail: "the UAV was not told to hold after the emergency stop".into(),
            });
        }
        self.prev = Some(now);
    }
}

/// Run `mission` on `backend` until it ends: tick, let `observe` look,
/// advance the clock, check the invariants. Never loops past the mission's
/// hard limit (timeout + 60 s).
pub fn run<B: Backend>(
    mission: &mut Mission<'_>,
    backend: &mut B,
    mut observe: impl FnMut(&Mission<'_>, &B),
) -> MissionReport {
    let mut monitor = SafetyMonitor::default();
    let dt = mission.p.dt;
    while !mission.finished(backend.now()) {
        mission.tick(backend);
        observe(mission, backend);
        backend.advance(dt);
        monitor.check(backend, mission);
    }
    mission.report(backend, monitor.events)
}
