//! The UAV controller machine: take-off, the observation waypoint,
//! tracking the estimate so the object sits at the grasp position in the
//! body frame, landing. Does not own the autopilot (`backend`).

use super::*;

/// What the UAV controller remembers.
pub(super) struct UavMemory {
    pub(super) waypoint: Point3<f64>,
    pub(super) in_place_since: Option<f64>,
    pub(super) approach_sent: bool,
    /// Added to `grasp_position` after a plan found nothing where the
    /// object was held (the planner's repositioning).
    pub(super) hold_shift: Vector3<f64>,
}

impl<'a> Mission<'a> {
    pub(super) fn observe_point(&self) -> Point3<f64> {
        let rz = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw);
        self.p.object_prior - rz * self.p.observe_offset
    }

    pub(super) fn step_uav<B: Backend>(&mut self, b: &mut B, t: f64, tel: &UavTelemetry) {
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
                    self.nav.waypoint = self.observe_point();
                }
                UavCommand::TakeOff {
                    height: self.p.takeoff_height,
                }
            }
            UavState::Waypoint => {
                let homing = matches!(self.global, GlobalState::Homing | GlobalState::Aborted);
                if (pos - self.nav.waypoint).norm() < 0.15 && speed < 0.3 {
                    let (to, why) = if homing {
                        (UavState::Landing, "home reached: landing")
                    } else {
                        (UavState::Hover, "waypoint reached: hold until found")
                    };
                    set_state(&mut self.log, t, Machine::Uav, &mut self.uav, to, why);
                }
                UavCommand::Goto {
                    position: self.nav.waypoint,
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
            UavState::Tracking => self.step_tracking(t),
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
    /// Tracking: hold the object at the grasp position in the body frame,
    /// turned to the nominal grasp heading until Approach is sent; send
    /// Approach once it has been in place for half a second; back off to
    /// the observing pose when the object is lost.
    fn step_tracking(&mut self, t: f64) -> UavCommand {
        if self.vision != VisionState::Found {
            set_state(
                &mut self.log,
                t,
                Machine::Uav,
                &mut self.uav,
                UavState::Hover,
                "lost",
            );
            self.nav.in_place_since = None;
            // Back off to where the camera saw the whole object:
            // the observing pose about where it was last seen (from
            // near by, the camera may see none of it, or only a
            // part that no cold start can place).
            if let Some(w) = self.eyes.last_seen {
                let rz = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw);
                self.nav.waypoint = w - rz * self.p.observe_offset;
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
        } else if let (Some(w), Some(bo)) =
            (self.eyes.world_from_object, self.eyes.body_from_object)
        {
            // Until Approach is sent, turn so that the object's
            // heading in the body frame is the nominal one; then
            // keep the heading (no yaw with the arms out).
            // Of the two headings that put the object's x axis
            // along the nominal one (either way: the plan covers
            // both sides, and a near-symmetric object's estimate
            // may flip between them), the nearer: a flip must not
            // turn the UAV, and the object out of view, by 180 deg.
            if !self.nav.approach_sent {
                let x = w.rotation * Vector3::x();
                let want = x.y.atan2(x.x) - self.p.grasp_yaw;
                let wrap = |a: f64| {
                    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU)
                        - std::f64::consts::PI
                };
                let d = wrap(want - self.yaw);
                let d = if self.p.grasp_yaw_either_way && d.abs() > std::f64::consts::FRAC_PI_2 {
                    wrap(d + std::f64::consts::PI)
                } else {
                    d
                };
                self.yaw += d;
            }
            let rz = UnitQuaternion::from_euler_angles(0.0, 0.0, self.yaw);
            let hold = self.p.grasp_position + self.nav.hold_shift;
            let target = Point3::from(w.translation.vector) - rz * hold;
            let off = (bo.translation.vector - hold).norm();
            let x = bo.rotation * Vector3::x();
            let a = x.y.atan2(x.x) - self.p.grasp_yaw;
            let yaw_off = if self.p.grasp_yaw_either_way {
                a.sin().abs()
            } else {
                // Within 90 deg of the one heading (else as far off as can be).
                if a.cos() > 0.0 {
                    a.sin().abs()
                } else {
                    1.0
                }
            };
            if off < 0.08 && yaw_off < 5f64.to_radians().sin() {
                let since = *self.nav.in_place_since.get_or_insert(t);
                if t - since >= 0.5 && !self.nav.approach_sent {
                    self.nav.approach_sent = true;
                    self.log.push(Transition {
                        t,
                        machine: Machine::Uav,
                        from: "Tracking".into(),
                        to: "Tracking".into(),
                        cause: "object in place: Approach sent".into(),
                    });
                }
            } else {
                self.nav.in_place_since = None;
            }
            UavCommand::Track {
                position: target,
                velocity: self.eyes.object_velocity,
                yaw: self.yaw,
            }
        } else {
            UavCommand::Hold
        }
    }
}
