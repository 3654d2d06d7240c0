//! The mission's vocabulary: the five machines' states, the logged
//! transition, switch and safety events, how a mission ends, and the one
//! way a state changes (`set_state`, which logs the cause). Owns no
//! behaviour: each machine's step is in its own file.

use serde::Serialize;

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

pub(super) fn set_state<S: std::fmt::Debug + PartialEq + Copy>(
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
