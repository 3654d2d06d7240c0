//! The safety monitor: the invariants re-checked every tick from what the
//! backend measures, apart from the machines' own bookkeeping. Does not
//! stop anything: it records what broke.

use super::*;

/// Checks the safety invariants at every control tick from what the
/// backend measures, independently of the mission's own bookkeeping: joints
/// within limits, joint speed within the limit (the servos' own measured
/// speed where the backend gives it, `ArmBackend::joint_speeds`; else
/// positions `dt` apart), no link in the keep-out box,
/// and, after an emergency stop, joints frozen from the next tick on (within
/// the backend's `ArmBackend::stop_tolerance` while real servos brake) and
/// the UAV told to hold.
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
            let measured = b.joint_speeds(arm).map(<[f64]>::to_vec);
            let speeds: Option<Vec<f64>> = measured.or_else(|| {
                self.prev.as_ref().map(|prev| {
                    now[arm]
                        .iter()
                        .zip(&prev[arm])
                        .map(|(a, p)| (a - p).abs() / dt)
                        .collect()
                })
            });
            for (j, &v) in speeds.iter().flatten().enumerate() {
                if v > m.p.max_joint_speed * (1.0 + 1e-6) {
                    self.events.push(SafetyEvent {
                        t,
                        kind: "joint_speed".into(),
                        detail: format!("arm {arm} joint {j} at {v:.3} rad/s"),
                    });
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
                let tol = b.stop_tolerance(arm);
                let moved = now[arm]
                    .iter()
                    .zip(&m.frozen_joints()[arm])
                    .enumerate()
                    .find(|(j, (q, f))| {
                        (*q - *f).abs() > tol.and_then(|t| t.get(*j)).copied().unwrap_or(0.0)
                    });
                if let (true, Some((j, (q, f)))) = (t > te + dt * 0.5, moved) {
                    self.events.push(SafetyEvent {
                        t,
                        kind: "estop".into(),
                        detail: format!(
                            "arm {arm} moved after the emergency stop (joint {j} {:.4} rad from where it was frozen{})",
                            (q - f).abs(),
                            tol.and_then(|t| t.get(j))
                                .map_or(String::new(), |t| format!(", {t:.4} allowed while it stops"))
                        ),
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
