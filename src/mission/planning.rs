//! The grasp planner machine: the ranked list at the estimated pose, the
//! servo toward the approach and grasp poses (DLS IK), the re-check and
//! switch with hysteresis, the closure checks from the estimate and the
//! encoders, slips and retries. Does not own feasibility (`planner`).

use super::*;
use crate::planner::PROMISING_POOL;

/// What the grasp planner remembers: the ranked list, the current grasp, re-check and closure bookkeeping.
pub(super) struct PlannerMemory {
    pub(super) ranked: Vec<DualGrasp>,
    pub(super) current: usize,
    pub(super) current_arms: Option<[ArmGrasp; 2]>,
    pub(super) bad_checks: usize,
    pub(super) last_switch: f64,
    pub(super) next_check: f64,
    pub(super) next_plan: f64,
    pub(super) last_plan: f64,
    pub(super) plan_tries: usize,
    /// Repositionings tried (`REPOSITIONS`).
    pub(super) repositions: usize,
    pub(super) settled_since: Option<f64>,
    /// Closures stopped before the jaws met (the tools left the tolerance).
    pub(super) closures_aborted: usize,
    /// Of those, in a row on the current grasp.
    pub(super) aborted_here: usize,
    /// Closures that closed and did not hold.
    pub(super) slips: usize,
    /// The current grasp failed (it slipped, or its closures kept being
    /// stopped): the next re-check switches away from it.
    pub(super) force_switch: bool,
    pub(super) switches: Vec<SwitchEvent>,
    pub(super) plans: usize,
    pub(super) attempts: usize,
    pub(super) time_to_grasp: Option<f64>,
}

/// Where the object is held next, in turn, when a plan finds nothing at
/// the grasp position (body frame offsets, m): nearer, farther, higher,
/// lower.
const REPOSITIONS: [[f64; 3]; 4] = [
    [-0.05, 0.0, 0.0],
    [0.05, 0.0, 0.0],
    [0.0, 0.0, 0.05],
    [0.0, 0.0, -0.05],
];

impl<'a> Mission<'a> {
    pub(super) fn set_planner(&mut self, t: f64, to: PlannerState, cause: &str) {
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
    pub(super) fn plan(&mut self, t: f64) -> bool {
        let Some(bo) = self.eyes.body_from_object else {
            return false;
        };
        let (list, _) =
            self.planner
                .plan_with_pool(self.object, &bo, 3 * self.p.top, PROMISING_POOL);
        self.grasping.plans += 1;
        self.grasping.last_plan = t;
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
        self.grasping.ranked = robust.into_iter().map(|(_, g)| g).collect();
        self.grasping.current = 0;
        self.grasping.current_arms = Some(self.grasping.ranked[0].arms.clone());
        self.grasping.bad_checks = 0;
        true
    }

    /// The current estimate moved to the centre and to both ends of each
    /// axis of the recent relative motion (7 poses).
    pub(super) fn envelope_poses(&self, bo: &Isometry3<f64>) -> Vec<Isometry3<f64>> {
        let (mut lo, mut hi) = (bo.translation.vector, bo.translation.vector);
        for (_, p) in &self.eyes.recent {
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
    pub(super) fn check_and_switch(&mut self, t: f64) {
        if t < self.grasping.next_check {
            return;
        }
        self.grasping.next_check = t + self.p.check_period;
        let Some(bo) = self.eyes.body_from_object else {
            return;
        };
        let Some(current) = self.grasping.ranked.get(self.grasping.current) else {
            return;
        };
        let forced = self.grasping.force_switch;
        if forced {
            // Failed where it was tried: not tried again now, whatever the
            // re-check says.
            self.grasping.bad_checks = self.p.switch_after;
        } else {
            match self.planner.still_feasible(self.object, current, &bo) {
                Some(arms) => {
                    self.grasping.bad_checks = 0;
                    self.grasping.current_arms = Some(arms);
                }
                None => self.grasping.bad_checks += 1,
            }
            if self.grasping.bad_checks < self.p.switch_after
                || t - self.grasping.last_switch < self.p.switch_dwell
            {
                return;
            }
        }
        let from_rank = self.grasping.ranked[self.grasping.current].rank;
        let mut found = None;
        for (k, g) in self.grasping.ranked.iter().enumerate() {
            if k == self.grasping.current {
                continue;
            }
            if let Some(arms) = self.planner.still_feasible(self.object, g, &bo) {
                found = Some((k, arms));
                break;
            }
        }
        let replanned = found.is_none();
        if let Some((k, arms)) = found {
            self.grasping.current = k;
            self.grasping.current_arms = Some(arms);
            self.arms.tracking = [false; 2];
        } else if t - self.grasping.last_plan >= 1.0 && self.plan(t) {
            self.arms.tracking = [false; 2];
        } else {
            // Nothing feasible now: keep the current targets, try again later.
            return;
        }
        self.grasping.bad_checks = 0;
        self.grasping.force_switch = false;
        self.grasping.last_switch = t;
        self.grasping.settled_since = None;
        self.grasping.switches.push(SwitchEvent {
            t,
            from_rank,
            to_rank: self.grasping.ranked[self.grasping.current].rank,
            replanned,
        });
        self.log.push(Transition {
            t,
            machine: Machine::Planner,
            from: format!("{:?}", self.planner_state),
            to: format!("{:?}", PlannerState::Servo),
            cause: format!(
                "grasp {from_rank} {}: switched to {}{}",
                if forced {
                    "failed where it was tried"
                } else {
                    "infeasible"
                },
                self.grasping.ranked[self.grasping.current].rank,
                if replanned { " (re-planned)" } else { "" }
            ),
        });
        // A new grasp needs its approach first.
        self.planner_state = PlannerState::Servo;
        self.arms.gripper_cmd = [false; 2];
    }

    /// IK toward the current grasp (`approach`: backed off along the
    /// approach axis) at the predicted pose; updates the joint targets and
    /// the desired tool poses. Seeds, in order: the arm's commanded joints
    /// (continuity), the re-check's solution at the latest pose. Returns
    /// whether both arms have a converged target.
    pub(super) fn servo_targets(&mut self, approach: bool) -> bool {
        let (Some(bo), Some(arms)) = (
            self.eyes.body_from_object_next,
            self.grasping.current_arms.clone(),
        ) else {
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
            self.arms.desired_tool[arm] = Some(target);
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
                .zip(&self.arms.q_cmd[arm])
                .any(|(a, b)| (a - b).abs() > 0.15);
            if !self.arms.tracking[arm] && far {
                self.arms.targets[arm] = Some(planned.clone());
                self.arms.target_ok[arm] = false;
                continue;
            }
            self.arms.tracking[arm] = true;
            let opts = IkOptions {
                task,
                max_iterations: 3,
                max_step: 0.08,
                position_tolerance: 2e-4,
                rotation_tolerance: 2e-3,
                ..IkOptions::default()
            };
            let mut solver = IkSolver::new(chain);
            match solver.solve(&target, &self.arms.q_cmd[arm], &opts) {
                Ok(s) => {
                    self.arms.targets[arm] = Some(s.joints);
                    self.arms.target_ok[arm] = true;
                }
                Err(_) => self.arms.target_ok[arm] = false,
            }
        }
        self.arms.target_ok.iter().all(|&ok| ok)
    }

    /// Whether both grippers' jaws, closing from the measured joints, would
    /// land on the object at the latest estimate (see
    /// [`Mission::jaw_contacts`]).
    ///
    /// They must land at the state of the next tick as well: the arms at
    /// the servo's targets (what the controller sends next), the object at
    /// the one-tick prediction. A closure completes, and is judged, a tick
    /// after the last check, and the arms move in that tick.
    pub(super) fn jaws_land<B: Backend>(&self, b: &B) -> bool {
        if self.jaw_contacts(b).is_none() {
            return false;
        }
        let (Some(bo), [Some(q0), Some(q1)]) =
            (self.eyes.body_from_object_next, &self.arms.targets)
        else {
            return true;
        };
        self.contacts_at(&bo, [q0, q1]).is_some()
    }

    /// The four contacts (object frame) of both grippers closing from the
    /// measured joints on the object at the latest estimate, by the
    /// gripper's jaw rule (`Gripper::jaw_contacts`, the world's own);
    /// `None` where a jaw would close on nothing, too narrow or outside the
    /// cone. The mission's own check, from its estimate and encoders, never
    /// the truth.
    pub(super) fn jaw_contacts<B: Backend>(
        &self,
        b: &B,
    ) -> Option<Vec<crate::quality::ContactPoint>> {
        self.contacts_at(&self.eyes.body_from_object?, [b.joints(0), b.joints(1)])
    }

    /// [`Mission::jaw_contacts`] with the arms at `joints` and the object
    /// at `body_from_object`.
    fn contacts_at(
        &self,
        body_from_object: &Isometry3<f64>,
        joints: [&[f64]; 2],
    ) -> Option<Vec<crate::quality::ContactPoint>> {
        let object_from_body = body_from_object.inverse();
        let mut contacts = Vec::with_capacity(4);
        for (arm, q) in joints.into_iter().enumerate() {
            let body_from_tool =
                self.planner.platform.body_from_base[arm] * self.planner.platform.arms[arm].fk(q);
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
    pub(super) fn grip_suffices<B: Backend>(&self, b: &B, share: f64) -> bool {
        let (Some(contacts), Some(wo)) = (self.jaw_contacts(b), self.eyes.world_from_object) else {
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
    /// `rot` radians of their desired poses (a 4-DoF tool: `pos` only).
    pub(super) fn settled<B: Backend>(&mut self, b: &B, pos: f64, rot: f64) -> bool {
        (0..2).all(|arm| {
            let Some(want) = self.arms.desired_tool[arm] else {
                return false;
            };
            if !self.arms.target_ok[arm] {
                return false;
            }
            let chain = &self.planner.platform.arms[arm];
            let have = chain.fk(b.joints(arm));
            // A 4-DoF tool's orientation follows from where it is (the
            // servo solves its position): only the position is asked of
            // it, and the jaws' landing is checked before any closure.
            (have.translation.vector - want.translation.vector).norm() < pos
                && (chain.dof() < 6 || (have.rotation.inverse() * want.rotation).angle() < rot)
        })
    }

    pub(super) fn step_planner<B: Backend>(&mut self, b: &mut B, t: f64) {
        match self.planner_state {
            PlannerState::Idle => {
                if self.global == GlobalState::Grasp {
                    self.set_planner(t, PlannerState::Planning, "approach");
                    self.grasping.next_plan = t;
                    self.grasping.plan_tries = 0;
                }
            }
            PlannerState::Planning => self.step_planning(t),
            PlannerState::Servo | PlannerState::Grasp => self.step_servo(b, t),
            PlannerState::Closing => self.step_closing(b, t),
            PlannerState::Release => {
                let _ = self.servo_targets(true);
                if (0..2).all(|k| !b.gripper_closed(k)) {
                    if self.grasping.attempts >= self.p.grasp_attempts {
                        self.reason = Some(format!(
                            "the grasp slipped {} times",
                            self.grasping.attempts
                        ));
                        self.set_planner(t, PlannerState::Failed, "attempts exhausted");
                    } else {
                        // Not the same miss again: the next re-check
                        // switches to another grasp (or re-plans).
                        self.grasping.force_switch = true;
                        self.grasping.next_check = t;
                        self.set_planner(t, PlannerState::Servo, "retry with another grasp");
                    }
                }
            }
            PlannerState::Holding => {}
            PlannerState::Failed => {
                self.arms.targets = [
                    Some(self.planner.platform.arms[0].q_home.clone()),
                    Some(self.planner.platform.arms[1].q_home.clone()),
                ];
                self.arms.gripper_cmd = [false, false];
            }
            PlannerState::Stopped => {}
        }
    }
    /// Planning: plan at the object's estimate every half second; after
    /// six empty plans reposition the hold (in turn), then fail.
    fn step_planning(&mut self, t: f64) {
        if t >= self.grasping.next_plan && self.eyes.body_from_object.is_some() {
            self.grasping.plan_tries += 1;
            if self.plan(t) {
                let cause = format!(
                    "{} ranked grasps, best score {:.3}",
                    self.grasping.ranked.len(),
                    self.grasping.ranked[0].score
                );
                self.arms.tracking = [false; 2];
                self.set_planner(t, PlannerState::Servo, &cause);
            } else if self.grasping.plan_tries >= 6 && self.grasping.repositions < REPOSITIONS.len()
            {
                // Nothing where the object is held: hold it a little
                // nearer, farther, higher or lower (in turn) and plan
                // again once the UAV has moved there.
                let d = REPOSITIONS[self.grasping.repositions];
                self.grasping.repositions += 1;
                self.nav.hold_shift = Vector3::from(d);
                self.grasping.plan_tries = 0;
                self.grasping.next_plan = t + 1.5;
                self.log.push(Transition {
                    t,
                    machine: Machine::Planner,
                    from: "Planning".into(),
                    to: "Planning".into(),
                    cause: format!(
                        "no feasible dual grasp: repositioning, the object held {:+.2}, {:+.2}, {:+.2} m off the grasp position",
                        d[0], d[1], d[2]
                    ),
                });
            } else if self.grasping.plan_tries >= 6 {
                self.reason = Some("no feasible dual grasp at the object pose".into());
                self.set_planner(t, PlannerState::Failed, "no feasible dual grasp");
            } else {
                self.grasping.next_plan = t + 0.5;
            }
        }
    }

    /// Servo and Grasp: re-check and switch, servo to the approach or the
    /// grasp pose, and move on once the arms have settled there (the
    /// closure only where the jaws would land and the grip suffices).
    fn step_servo<B: Backend>(&mut self, b: &mut B, t: f64) {
        if self.eyes.body_from_object.is_none() {
            // Lost: hold the arms where they are commanded.
            self.grasping.settled_since = None;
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
            let since = *self.grasping.settled_since.get_or_insert(t);
            let hold = if approach { 0.3 } else { 0.05 };
            if t - since >= hold {
                self.grasping.settled_since = None;
                if approach {
                    self.set_planner(t, PlannerState::Grasp, "at the approach pose");
                } else {
                    self.arms.gripper_cmd = [true, true];
                    self.set_planner(t, PlannerState::Closing, "at the grasp: closing");
                }
            }
        } else {
            self.grasping.settled_since = None;
        }
    }

    /// Closing: stop a closure whose jaws would miss; once closed, hold or
    /// release after a slip.
    fn step_closing<B: Backend>(&mut self, b: &mut B, t: f64) {
        let _ = self.servo_targets(false);
        let closed = (0..2).all(|k| b.gripper_closed(k));
        // Without an estimate (a frame gap) nothing says they
        // would miss: the closure goes on.
        if !closed && self.eyes.body_from_object.is_some() && !self.jaws_land(b) {
            // A tool moved off before the jaws met (its jaws would
            // close beside the object at the estimate): reopen and
            // settle again rather than close on nothing.
            // After three in a row on one grasp, that grasp counts
            // as infeasible here and the re-check switches.
            self.arms.gripper_cmd = [false, false];
            self.grasping.closures_aborted += 1;
            self.grasping.aborted_here += 1;
            if self.grasping.aborted_here >= 3 {
                self.grasping.aborted_here = 0;
                self.grasping.force_switch = true;
                self.grasping.next_check = t;
            }
            self.set_planner(
                t,
                PlannerState::Grasp,
                "closure stopped: the jaws would miss",
            );
            return;
        }
        if closed {
            self.grasping.aborted_here = 0;
            self.grasping.attempts += 1;
            if b.holding_object() {
                self.grasping.time_to_grasp = Some(t);
                self.arms.targets = [Some(b.joints(0).to_vec()), Some(b.joints(1).to_vec())];
                self.set_planner(t, PlannerState::Holding, "grippers closed: holding");
            } else {
                self.arms.gripper_cmd = [false, false];
                self.grasping.slips += 1;
                let why = b.slip_reason().unwrap_or_else(|| "no hold".into());
                self.set_planner(
                    t,
                    PlannerState::Release,
                    &format!("grippers closed: slipped ({why})"),
                );
            }
        }
    }
}
