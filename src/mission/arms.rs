//! The arm controller machine: rate limits on speed and acceleration,
//! joint limits, keep-out and arm-arm refusal of commands (a step that
//! would break either goes on with one or two joints held where that is
//! clear, else it is refused), the grippers. Does not own the servo driver
//! (`backend`).

use super::*;

/// What the arm controller remembers: targets, commands, limits, refusals.
pub(super) struct ArmMemory {
    pub(super) targets: [Option<Vec<f64>>; 2],
    pub(super) target_ok: [bool; 2],
    pub(super) desired_tool: [Option<Isometry3<f64>>; 2],
    pub(super) tracking: [bool; 2],
    /// The targets of the last tick (the servo's motion of its target is
    /// the controller's feed-forward).
    pub(super) last_targets: [Option<Vec<f64>>; 2],
    pub(super) q_cmd: [Vec<f64>; 2],
    pub(super) v_cmd: [Vec<f64>; 2],
    pub(super) limits: [Vec<(f64, f64)>; 2],
    pub(super) frames: Frames,
    pub(super) refused: usize,
    pub(super) refusing: [bool; 2],
    pub(super) gripper_cmd: [bool; 2],
}

/// How near the arms' links may be commanded to each other (m) while a
/// joint of either arm lags its command (stalled, or late). The check
/// places a lagging joint where it is measured and the others at their
/// commands, but those run up to a tick's step behind too (about 0.01 rad
/// each under gusts, millimetres at the links), so the measured mixture
/// could touch where the checked one was clear at zero margin. On the
/// faulted moving clamp (seeds 1-100) the safety monitor saw 10 contacts
/// at no clearance, 1 at 5 mm and none at 10 mm. With no joint lagging
/// the margin stays 0: a 10 mm margin there cost the flat screwdriver 8
/// points of success (two grippers close together on a thin tool).
const LINK_CLEARANCE_M: f64 = 0.01;

impl<'a> Mission<'a> {
    /// Why the command `next` of `arm` may not be sent: `Some(true)` a link
    /// enters the keep-out box, `Some(false)` the arms' links would touch.
    fn step_fault<B: Backend>(&mut self, b: &B, arm: usize, next: &[f64]) -> Option<bool> {
        // Where the servos will be: a joint that lags its command by
        // more than a tick's step (stalled, or late) stays where it is
        // measured while the others go on. That mixture was never
        // checked, so it is checked too: a stalled servo must not let
        // the others carry the arm into the keep-out box.
        let lag_tol = self.p.max_joint_speed * self.p.dt * 1.01;
        let lagging = |k: usize, to: &[f64]| -> Vec<f64> {
            to.iter()
                .zip(b.joints(k))
                .zip(&self.arms.q_cmd[k])
                .map(|((&n, &m), &c)| if (m - c).abs() > lag_tol { m } else { n })
                .collect()
        };
        let reach = lagging(arm, next);
        // Without a lagging joint `reach` is `next`: one check serves.
        let reach_bad = reach != next && {
            self.planner.platform.arms[arm].fk_into(&reach, &mut self.arms.frames);
            self.planner
                .platform
                .violates_keep_out(arm, &self.arms.frames)
        };
        self.planner.platform.arms[arm].fk_into(next, &mut self.arms.frames);
        if reach_bad
            || self
                .planner
                .platform
                .violates_keep_out(arm, &self.arms.frames)
        {
            return Some(true);
        }
        // The other arm where it is commanded now (arm 0 is checked
        // against arm 1's last command, arm 1 against arm 0's new one),
        // and both arms where their lagging joints hold them: a stalled
        // servo of either arm must not let the other run into it.
        let other = &self.arms.q_cmd[1 - arm];
        let other_reach = lagging(1 - arm, other);
        let lags = reach != next || other_reach != *other;
        let margin = if lags { LINK_CLEARANCE_M } else { 0.0 };
        let touch = |a: &[f64], o: &[f64]| {
            let pair: [&[f64]; 2] = if arm == 0 { [a, o] } else { [o, a] };
            self.planner.links_within(pair, margin)
        };
        (touch(next, other) || (lags && touch(&reach, &other_reach))).then_some(false)
    }

    pub(super) fn step_arms<B: Backend>(&mut self, b: &mut B, t: f64) {
        let dt = self.p.dt;
        let vmax = self.p.max_joint_speed;
        let amax = self.p.max_joint_accel;
        for arm in 0..2 {
            let last = self.arms.last_targets[arm].take();
            let Some(target) = self.arms.targets[arm].clone() else {
                b.command_joints(arm, &self.arms.q_cmd[arm]);
                b.command_gripper(arm, self.arms.gripper_cmd[arm]);
                continue;
            };
            let mut next = self.arms.q_cmd[arm].clone();
            let mut vel = self.arms.v_cmd[arm].clone();
            // A target the servo moves (tracking the object) has a velocity
            // of its own; the joint stops in time relative to it. Braking to
            // a standstill at a target that moves on would lag it by
            // v^2 / (2 amax) (2.2 rad/s: 0.05 rad, a centimetre at the tool).
            let moving =
                self.arms.tracking[arm] && last.as_ref().is_some_and(|l| l.len() == target.len());
            for j in 0..next.len() {
                let (lo, hi) = self.arms.limits[arm][j];
                let goal = target[j].clamp(lo, hi);
                let v_t = match &last {
                    Some(l) if moving => ((goal - l[j].clamp(lo, hi)) / dt).clamp(-vmax, vmax),
                    _ => 0.0,
                };
                let e = goal - self.arms.q_cmd[arm][j];
                let stop = (2.0 * amax * (e - v_t * dt).abs()).sqrt();
                let v_des = (e / dt).clamp(-vmax, vmax).clamp(v_t - stop, v_t + stop);
                let v = (vel[j] + (v_des - vel[j]).clamp(-amax * dt, amax * dt)).clamp(-vmax, vmax);
                // Never step past the target.
                let step = v * dt;
                let step = if step.abs() > e.abs() { e } else { step };
                next[j] = (self.arms.q_cmd[arm][j] + step).clamp(lo, hi);
                vel[j] = (next[j] - self.arms.q_cmd[arm][j]) / dt;
            }
            // A step that would enter the keep-out box or touch the other
            // arm is refused, unless the same step with one or two joints
            // held where they are commanded is clear: those wait (a
            // detour: an arm mounted pitched forward must turn its shoulder
            // yaw before its shoulder pitch lifts the elbow, or the elbow
            // passes the rotors).
            self.arms.last_targets[arm] = Some(target);
            let mut why = self.step_fault(b, arm, &next);
            if why.is_some() {
                let n = next.len();
                let holds = (0..n)
                    .map(|i| (i, i))
                    .chain((0..n).flat_map(|i| (i + 1..n).map(move |k| (i, k))));
                for (i, k) in holds {
                    let mut alt = next.clone();
                    alt[i] = self.arms.q_cmd[arm][i];
                    alt[k] = self.arms.q_cmd[arm][k];
                    if alt == self.arms.q_cmd[arm] || self.step_fault(b, arm, &alt).is_some() {
                        continue;
                    }
                    vel[i] = 0.0;
                    vel[k] = 0.0;
                    next = alt;
                    why = None;
                    break;
                }
            }
            let (keep_out, touches) = (why == Some(true), why == Some(false));
            if keep_out || touches {
                if !self.arms.refusing[arm] {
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
                self.arms.refusing[arm] = true;
                self.arms.refused += 1;
                self.arms.v_cmd[arm].iter_mut().for_each(|v| *v = 0.0);
            } else {
                self.arms.refusing[arm] = false;
                self.arms.q_cmd[arm] = next;
                self.arms.v_cmd[arm] = vel;
            }
            b.command_joints(arm, &self.arms.q_cmd[arm]);
            b.command_gripper(arm, self.arms.gripper_cmd[arm]);
        }
    }
}
