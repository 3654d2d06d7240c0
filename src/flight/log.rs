//! The ROS 2 MCAP log of a simulated `fly` mission, for Foxglove: the
//! rendered camera (colour, depth, camera info), the filtered object
//! estimate and the true poses, TF (world -> body every tick, body ->
//! camera and arm bases static), both arms' joint states and targets, and
//! every state transition as text. Owns what is logged and when; the file
//! is written by `recording::BagWriter` (temp file, fsync, rename).

use std::path::Path;

use nalgebra::Isometry3;

use crate::mesh::Mesh;
use crate::mission::{ArmBackend, Clock, Mission, VisionSource};
use crate::recording::msgs::{
    CameraInfo, Header, Image, JointState, PoseStamped, StringMsg, TfMessage, TransformStamped,
};
use crate::recording::{latched_qos, topics, BagWriter, TopicId, WriteOptions};
use crate::sim::record::{camera_info, pose_msg as pose};
use crate::sim::world::SimWorld;
use crate::sim::{Scene, SimError};

/// Topic names of the log.
pub mod log_topics {
    /// True body pose (world).
    pub const UAV_POSE: &str = "/uav/pose";
    /// True object pose (world).
    pub const OBJECT_POSE: &str = "/object/pose";
    /// Filtered object estimate (world).
    pub const ESTIMATE: &str = "/vision/object_pose";
    /// Dynamic TF.
    pub const TF: &str = "/tf";
    /// Measured joints, left arm.
    pub const LEFT_JOINTS: &str = "/arms/left/joint_states";
    /// Measured joints, right arm.
    pub const RIGHT_JOINTS: &str = "/arms/right/joint_states";
    /// Planner targets, left arm.
    pub const LEFT_TARGETS: &str = "/arms/left/joint_targets";
    /// Planner targets, right arm.
    pub const RIGHT_TARGETS: &str = "/arms/right/joint_targets";
    /// State transitions.
    pub const TRANSITIONS: &str = "/mission/transitions";
}

struct Topics {
    color: TopicId<Image>,
    depth: TopicId<Image>,
    info: TopicId<CameraInfo>,
    uav: TopicId<PoseStamped>,
    object: TopicId<PoseStamped>,
    estimate: TopicId<PoseStamped>,
    tf: TopicId<TfMessage>,
    joints: [TopicId<JointState>; 2],
    targets: [TopicId<JointState>; 2],
    transitions: TopicId<StringMsg>,
}

/// A mission log being written.
pub struct FlightLog {
    w: BagWriter,
    topics: Topics,
    scene: Scene,
    camera_period: f64,
    next_camera: f64,
    frame: u64,
    logged_transitions: usize,
    names: [Vec<String>; 2],
}

fn ns(t: f64) -> u64 {
    // Missions start at 1 s so that a stamp is never zero.
    ((t + 1.0) * 1e9).round() as u64
}

impl FlightLog {
    /// Start a log at `path`; the camera is rendered at `camera_hz`.
    pub fn create(
        path: &Path,
        mesh: &Mesh,
        world: &SimWorld<'_>,
        camera_hz: f64,
    ) -> Result<FlightLog, SimError> {
        let mut w = BagWriter::create(
            path,
            WriteOptions {
                zstd_level: Some(3),
                ..WriteOptions::default()
            },
        )?;
        let none = Default::default();
        let topics = Topics {
            color: w.add_topic(topics::COLOR, &none)?,
            depth: w.add_topic(topics::DEPTH, &none)?,
            info: w.add_topic(topics::CAMERA_INFO, &none)?,
            uav: w.add_topic(log_topics::UAV_POSE, &none)?,
            object: w.add_topic(log_topics::OBJECT_POSE, &none)?,
            estimate: w.add_topic(log_topics::ESTIMATE, &none)?,
            tf: w.add_topic(log_topics::TF, &none)?,
            joints: [
                w.add_topic(log_topics::LEFT_JOINTS, &none)?,
                w.add_topic(log_topics::RIGHT_JOINTS, &none)?,
            ],
            targets: [
                w.add_topic(log_topics::LEFT_TARGETS, &none)?,
                w.add_topic(log_topics::RIGHT_TARGETS, &none)?,
            ],
            transitions: w.add_topic(log_topics::TRANSITIONS, &none)?,
        };
        let tf_static: TopicId<TfMessage> = w.add_topic(topics::TF_STATIC, &latched_qos())?;
        let t0 = ns(0.0);
        let platform = world.platform();
        let mut transforms = vec![TransformStamped {
            header: Header::new(t0, topics::BODY),
            child_frame_id: topics::CAMERA.into(),
            transform: (&world.body_from_camera()).into(),
        }];
        for (k, side) in ["left", "right"].iter().enumerate() {
            transforms.push(TransformStamped {
                header: Header::new(t0, topics::BODY),
                child_frame_id: format!("{side}_arm_base"),
                transform: (&platform.body_from_base[k]).into(),
            });
        }
        w.write(tf_static, t0, &TfMessage { transforms })?;
        let mut scene = Scene::new(
            mesh.clone(),
            crate::sim::motion::ObjectTrajectory::Static(Isometry3::identity()),
        );
        scene.body_from_camera = world.body_from_camera();
        let names = [0, 1].map(|k| {
            platform.arms[k]
                .joints()
                .map(|l| l.joint_name.clone())
                .collect::<Vec<_>>()
        });
        Ok(FlightLog {
            w,
            topics,
            scene,
            camera_period: 1.0 / camera_hz,
            next_camera: 0.0,
            frame: 0,
            logged_transitions: 0,
            names,
        })
    }

    /// Log the state after a tick.
    pub fn record(&mut self, m: &Mission<'_>, world: &SimWorld<'_>) -> Result<(), SimError> {
        let t = world.now();
        let stamp = ns(t);
        let body = world.world_from_body();
        let object = world.world_from_object();
        let tp = &self.topics;
        self.w.write(tp.uav, stamp, &pose(stamp, &body))?;
        self.w.write(tp.object, stamp, &pose(stamp, &object))?;
        if let Some(e) = m.estimate() {
            self.w.write(tp.estimate, stamp, &pose(stamp, &e))?;
        }
        self.w.write(
            tp.tf,
            stamp,
            &TfMessage {
                transforms: vec![
                    TransformStamped {
                        header: Header::new(stamp, topics::WORLD),
                        child_frame_id: topics::BODY.into(),
                        transform: (&body).into(),
                    },
                    TransformStamped {
                        header: Header::new(stamp, topics::WORLD),
                        child_frame_id: "object".into(),
                        transform: (&object).into(),
                    },
                ],
            },
        )?;
        for arm in 0..2 {
            let js = JointState {
                header: Header::new(stamp, topics::BODY),
                name: self.names[arm].clone(),
                position: world.joints(arm).to_vec(),
                velocity: vec![],
                effort: vec![],
            };
            self.w.write(tp.joints[arm], stamp, &js)?;
            if let Some(q) = &m.targets()[arm] {
                let js = JointState {
                    position: q.clone(),
                    ..js
                };
                self.w.write(tp.targets[arm], stamp, &js)?;
            }
        }
        for tr in &m.transitions()[self.logged_transitions..] {
            let text = format!(
                "{:.3} s {:?}: {} -> {} ({})",
                tr.t, tr.machine, tr.from, tr.to, tr.cause
            );
            self.w
                .write(tp.transitions, ns(tr.t), &StringMsg { data: text })?;
        }
        self.logged_transitions = m.transitions().len();
        if t + 1e-9 >= self.next_camera {
            self.next_camera += self.camera_period;
            let world_from_camera = body * world.body_from_camera();
            let f = self
                .scene
                .frame_at(&world_from_camera, &object, t, self.frame);
            self.frame += 1;
            let header = Header::new(stamp, topics::CAMERA);
            let i = &self.scene.intrinsics;
            self.w
                .write(tp.info, stamp, &camera_info(&self.scene, header.clone()))?;
            self.w.write(
                tp.color,
                stamp,
                &Image::from_rgb8(header.clone(), i.width, i.height, f.rgb),
            )?;
            self.w.write(
                tp.depth,
                stamp,
                &Image::from_depth_mm(header, i.width, i.height, &f.depth_mm),
            )?;
        }
        Ok(())
    }

    /// Finish the file (atomic rename); returns messages and bytes written.
    pub fn finish(self) -> Result<(u64, u64), SimError> {
        let s = self.w.finish()?;
        Ok((s.messages, s.bytes))
    }
}
