//! The vision machine: each camera estimate, moved to the world frame
//! through the autopilot's body pose and the mount, into the
//! constant-velocity EKF; Searching, Found and Lost. Does not own
//! perception itself (`perception`), only what the mission does with it.

use super::*;

/// What the vision machine remembers: the world-frame filter and what it saw.
pub(super) struct VisionMemory {
    pub(super) ekf: PoseEkf,
    pub(super) accepted: usize,
    /// Camera frames, estimates in them, estimates rejected by the gate.
    pub(super) vision_counts: [usize; 3],
    pub(super) world_from_object: Option<Isometry3<f64>>,
    /// Where the object was last seen (world), while Found.
    pub(super) last_seen: Option<Point3<f64>>,
    pub(super) object_velocity: Vector3<f64>,
    pub(super) body_from_object: Option<Isometry3<f64>>,
    pub(super) body_from_object_next: Option<Isometry3<f64>>,
    /// Recent `body_from_object` positions (2 s): the oscillation envelope.
    pub(super) recent: std::collections::VecDeque<(f64, Vector3<f64>)>,
}

/// Rotate a 6x6 pose covariance (position, rotation blocks) by `r`.
fn rotate_covariance(c: &Matrix6<f64>, r: &Matrix3<f64>) -> Matrix6<f64> {
    let mut big = Matrix6::zeros();
    big.fixed_view_mut::<3, 3>(0, 0).copy_from(r);
    big.fixed_view_mut::<3, 3>(3, 3).copy_from(r);
    big * c * big.transpose()
}

impl<'a> Mission<'a> {
    pub(super) fn step_vision<B: Backend>(&mut self, b: &mut B, t: f64, tel: &UavTelemetry) {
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
            self.eyes.vision_counts[0] += 1;
            let Some(c) = obs.camera_from_object else {
                continue;
            };
            self.eyes.vision_counts[1] += 1;
            let world_from_camera = tel.world_from_body * body_from_camera;
            let meas = world_from_camera * c;
            let r = world_from_camera.rotation.to_rotation_matrix().into_inner();
            let cov = rotate_covariance(&obs.covariance, &r);
            let was = self.eyes.ekf.state();
            if let Ok(o) = self.eyes.ekf.update(obs.t.min(t), &meas, &cov) {
                use crate::perception::ekf::UpdateOutcome;
                match o {
                    UpdateOutcome::Initialised => self.eyes.accepted = 1,
                    UpdateOutcome::Accepted { .. } => self.eyes.accepted += 1,
                    UpdateOutcome::Rejected { .. } => self.eyes.vision_counts[2] += 1,
                }
                if was == TrackState::Lost && self.eyes.ekf.state() == TrackState::Tracking {
                    self.eyes.accepted = 1;
                }
            }
        }
        if self.eyes.ekf.state() != TrackState::Uninitialised {
            let _ = self.eyes.ekf.predict(t);
        }
        let state = self.eyes.ekf.state();
        match self.vision {
            VisionState::Searching | VisionState::Lost => {
                if state == TrackState::Tracking && self.eyes.accepted >= 3 {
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
            let w = self.eyes.ekf.pose().ok();
            self.eyes.world_from_object = w;
            if let Some(w) = w {
                self.eyes.last_seen = Some(Point3::from(w.translation.vector));
            }
            self.eyes.object_velocity = self.eyes.ekf.velocities().0;
            if let Some(w) = w {
                let body = tel.world_from_body;
                let bo = body.inverse() * w;
                self.eyes.body_from_object = Some(bo);
                self.eyes.recent.push_back((t, bo.translation.vector));
                while self.eyes.recent.front().is_some_and(|(t0, _)| t - t0 > 2.0) {
                    self.eyes.recent.pop_front();
                }
                // One tick ahead: the command applies at the next servo cycle.
                let dt = self.p.dt;
                let body_next = Isometry3::from_parts(
                    Translation3::from(body.translation.vector + tel.velocity * dt),
                    UnitQuaternion::from_scaled_axis(tel.angular_velocity * dt) * body.rotation,
                );
                let w_next = Isometry3::from_parts(
                    Translation3::from(w.translation.vector + self.eyes.object_velocity * dt),
                    w.rotation,
                );
                self.eyes.body_from_object_next = Some(body_next.inverse() * w_next);
            }
        } else {
            self.eyes.world_from_object = None;
            self.eyes.body_from_object = None;
            self.eyes.body_from_object_next = None;
            self.eyes.recent.clear();
        }
    }
}
