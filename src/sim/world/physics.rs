//! The world's dynamics: the UAV's point mass under gusts and the
//! autopilot's setpoint, the sway, the arms' servos, the grippers and the
//! grasp verdict by the world's jaw rule; the autopilot, servo and clock
//! sides of the backend.

use super::*;

pub(super) fn sat(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max {
        v * (max / n)
    } else {
        v
    }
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
        self.step_grippers(dt);
    }
}

impl<'a> SimWorld<'a> {
    /// Height of the oscillation envelope: none on the ground, full from
    /// 0.5 m above home.
    pub(super) fn airborne_share(&self) -> f64 {
        if self.landed {
            0.0
        } else {
            ((self.p.z - self.home.z) / 0.5).clamp(0.0, 1.0)
        }
    }

    pub(super) fn oscillation(&self, t: f64) -> Isometry3<f64> {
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

    pub(super) fn rigid(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::from(self.p),
            UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw),
        )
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

    pub(super) fn step_uav(&mut self, dt: f64) {
        if self.external_uav {
            return;
        }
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

    pub(super) fn step_arms(&mut self, dt: f64) {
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
                if self.external_arms || self.t < self.stalled_until[arm][j] {
                    continue;
                }
                let (lo, hi) = self.limits[arm][j];
                let target = self.q_cmd[arm][j].clamp(lo, hi);
                *q += (target - *q).clamp(-cap, cap);
            }
            self.platform.arms[arm].fk_into(&self.q[arm], &mut self.frames[arm]);
        }
    }

    /// The grippers' step, after the clock has moved on, so that the body,
    /// the arms and the object are all at the step's new time: the jaws
    /// move, a closure just completed holds or slips (the jaws cast at the
    /// true pose), and an opening drops a held object where it is. Judged
    /// inside the arms' step, the arms would have moved for the new time
    /// against a body whose sway and an object still at the old one.
    pub(super) fn step_grippers(&mut self, dt: f64) {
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
