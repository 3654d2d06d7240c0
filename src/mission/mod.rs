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
//!    [`Mission::request_estop`], which [`run_live`] calls for a request on
//!    its stop channels before the tick, or the scenario's `estop_at_s`), the arm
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

mod arms;
pub mod backend;
mod global;
mod live;
mod planning;
mod safety;
mod state;
mod uav;
mod vision;

use nalgebra::{Isometry3, Matrix3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::kinematics::chain::Frames;
use crate::kinematics::ik::{IkOptions, IkSolver, Task};
use crate::perception::ekf::{EkfParams, PoseEkf, TrackState};
use crate::planner::{ArmGrasp, DualGrasp, ObjectModel, Planner};
pub use backend::{
    ArmBackend, Backend, Clock, Observation, UavBackend, UavCommand, UavTelemetry, VisionSource,
};

use arms::ArmMemory;
use global::EStopMemory;
pub use live::{run_live, AnyStop, ExternalStop, Live, NoStops, StopRequest, StopSource};
use planning::PlannerMemory;
pub use safety::SafetyMonitor;
use state::set_state;
pub use state::{
    ArmState, GlobalState, Machine, Outcome, PlannerState, SafetyEvent, SwitchEvent, Transition,
    UavState, VisionState,
};
use uav::UavMemory;
use vision::VisionMemory;

/// Final-approach tolerance of the tools before closing (m, rad).
const CLOSE_TOLERANCE: (f64, f64) = (0.008, 0.0873);
/// Share of the gripper's force the weight may need at the estimated
/// contacts when a closure starts.
const GRIP_SHARE: f64 = 0.9;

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
    /// Either of the two headings that put the object's x axis along
    /// `grasp_yaw` will do (the nearer is taken); `false`: only
    /// `grasp_yaw` itself (arms whose grasps cover one side only, like the
    /// 4-DoF ones), however far the UAV must turn for it.
    pub grasp_yaw_either_way: bool,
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
    /// The stop from outside that ended it, if one did ([`run_live`]).
    pub external_stop: Option<ExternalStop>,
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
    reason: Option<String>,
    last_uav_cmd: Option<UavCommand>,
    started: bool,
    ticks: u64,
    /// What the vision machine remembers: the world-frame filter and what it saw.
    eyes: VisionMemory,
    /// What the UAV controller remembers.
    nav: UavMemory,
    /// What the grasp planner remembers: the ranked list, the current grasp, re-check and closure bookkeeping.
    grasping: PlannerMemory,
    /// The emergency stop: the request, when it was entered, the frozen joints.
    stop: EStopMemory,
    /// What the arm controller remembers: targets, commands, limits, refusals.
    arms: ArmMemory,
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
            reason: None,
            last_uav_cmd: None,
            started: false,
            ticks: 0,
            eyes: VisionMemory {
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
            },
            nav: UavMemory {
                waypoint: p.home,
                in_place_since: None,
                approach_sent: false,
                hold_shift: Vector3::zeros(),
            },
            grasping: PlannerMemory {
                ranked: Vec::new(),
                current: 0,
                current_arms: None,
                bad_checks: 0,
                last_switch: f64::NEG_INFINITY,
                next_check: 0.0,
                next_plan: 0.0,
                last_plan: f64::NEG_INFINITY,
                plan_tries: 0,
                repositions: 0,
                settled_since: None,
                closures_aborted: 0,
                aborted_here: 0,
                slips: 0,
                force_switch: false,
                switches: Vec::new(),
                plans: 0,
                attempts: 0,
                time_to_grasp: None,
            },
            stop: EStopMemory {
                estop_requested: None,
                estop_t: None,
                frozen: home.clone(),
            },
            arms: ArmMemory {
                targets: [None, None],
                target_ok: [false; 2],
                desired_tool: [None, None],
                tracking: [false; 2],
                last_targets: [None, None],
                q_cmd: home,
                v_cmd: [vec![0.0; n[0]], vec![0.0; n[1]]],
                limits: [
                    planner.platform.arms[0].limits(false),
                    planner.platform.arms[1].limits(false),
                ],
                frames: Frames::default(),
                refused: 0,
                refusing: [false; 2],
                gripper_cmd: [false; 2],
            },
            p,
        }
    }

    /// The settings.
    pub fn params(&self) -> &MissionParams {
        &self.p
    }

    /// Ask for the emergency stop (honoured in the next tick).
    pub fn request_estop(&mut self, cause: &str) {
        if self.stop.estop_requested.is_none() {
            self.stop.estop_requested = Some(cause.to_string());
        }
    }

    /// When the emergency stop was entered.
    pub fn estop_time(&self) -> Option<f64> {
        self.stop.estop_t
    }

    /// The joints frozen by the emergency stop.
    pub fn frozen_joints(&self) -> &[Vec<f64>; 2] {
        &self.stop.frozen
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
        &self.arms.targets
    }

    /// The two arms' grasp being servoed to (or held), if any.
    pub fn current_grasp(&self) -> Option<&[ArmGrasp; 2]> {
        self.grasping.current_arms.as_ref()
    }

    /// The filtered `world_from_object`, while Found.
    pub fn estimate(&self) -> Option<Isometry3<f64>> {
        self.eyes.world_from_object
    }

    /// Whether the mission has ended (after this, `tick` does nothing).
    pub fn finished(&self, t: f64) -> bool {
        match self.global {
            GlobalState::Done => true,
            GlobalState::Aborted => self.uav == UavState::Landed,
            GlobalState::EStopped => self.stop.estop_t.is_some_and(|e| t >= e + 1.0),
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
                b.command_joints(arm, &self.stop.frozen[arm]);
            }
            self.uav_cmd(b, UavCommand::Hold);
            return;
        }
        if let Some(cause) = self.stop.estop_requested.clone() {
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
            time_to_grasp_s: self.grasping.time_to_grasp,
            switches: self.grasping.switches.clone(),
            plans: self.grasping.plans,
            grasp_attempts: self.grasping.attempts,
            closures_aborted: self.grasping.closures_aborted,
            slips: self.grasping.slips,
            refused_commands: self.arms.refused,
            safety,
            transitions: self.log.clone(),
            ticks: self.ticks,
            reason,
            vision_frames: self.eyes.vision_counts,
            external_stop: None,
        }
    }
}

/// Run `mission` on `backend` until it ends: tick, let `observe` look,
/// advance the clock, check the invariants. Never loops past the mission's
/// hard limit (timeout + 60 s). [`run_live`] with no stop channel, unpaced.
pub fn run<B: Backend>(
    mission: &mut Mission<'_>,
    backend: &mut B,
    observe: impl FnMut(&Mission<'_>, &B),
) -> MissionReport {
    let live = Live {
        pace: None,
        stops: &mut NoStops,
        on_transition: None,
    };
    run_live(mission, backend, live, observe)
}
