//! The global machine (Idle -> Approach -> Grasp -> Homing -> Done,
//! Aborted) and the emergency stop that overrides every machine in the tick
//! that sees it. Does not own the UAV's or the arms' own steps.

use super::*;

/// The emergency stop: the request, when it was entered, the frozen joints.
pub(super) struct EStopMemory {
    pub(super) estop_requested: Option<String>,
    pub(super) estop_t: Option<f64>,
    pub(super) frozen: [Vec<f64>; 2],
}

impl<'a> Mission<'a> {
    pub(super) fn enter_estop<B: Backend>(&mut self, b: &mut B, t: f64, cause: &str) {
        for arm in 0..2 {
            self.stop.frozen[arm] = b.joints(arm).to_vec();
            self.arms.q_cmd[arm] = self.stop.frozen[arm].clone();
            self.arms.v_cmd[arm].iter_mut().for_each(|v| *v = 0.0);
            b.freeze_joints(arm, &self.stop.frozen[arm]);
        }
        self.uav_cmd(b, UavCommand::Hold);
        self.stop.estop_t = Some(t);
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

    pub(super) fn step_global(&mut self, t: f64) {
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
            GlobalState::Approach if self.uav == UavState::Tracking && self.nav.approach_sent => {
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
                    self.nav.waypoint = Point3::new(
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

    pub(super) fn abort(&mut self, t: f64, cause: &str) {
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
        self.nav.waypoint = Point3::new(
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
}
