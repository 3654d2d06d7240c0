//! The `--out` recording of `pose-replay`: the estimate as PoseStamped
//! and TF, and the model cloud at the estimate, in the camera frame.

use std::path::Path;

use aerograsp::recording::msgs::{
    Header, PointCloud2, PoseStamped, TfMessage, Transform, TransformStamped,
};
use aerograsp::recording::{topics, BagWriter, RecordingError, TopicId, WriteOptions};
use nalgebra::{Isometry3, Point3};

/// The open `--out` file and its three topics.
pub(super) struct EstimateWriter {
    w: BagWriter,
    pose: TopicId<PoseStamped>,
    tf: TopicId<TfMessage>,
    cloud: TopicId<PointCloud2>,
}

impl EstimateWriter {
    /// Creates `path` with its topics.
    pub(super) fn create(path: &Path) -> Result<EstimateWriter, RecordingError> {
        let mut w = BagWriter::create(path, WriteOptions::default())?;
        let pose = w.add_topic::<PoseStamped>("/object/pose", &Default::default())?;
        let tf = w.add_topic::<TfMessage>("/tf", &Default::default())?;
        let cloud = w.add_topic::<PointCloud2>("/object/model_cloud", &Default::default())?;
        Ok(EstimateWriter { w, pose, tf, cloud })
    }

    /// The estimate `e` (camera_from_object) at `stamp_ns`, and `model` (the
    /// ADD-S subsample) moved to it.
    pub(super) fn write(
        &mut self,
        stamp_ns: u64,
        e: &Isometry3<f64>,
        model: &[Point3<f64>],
    ) -> Result<(), RecordingError> {
        let header = Header::new(stamp_ns, topics::CAMERA);
        self.w.write(
            self.pose,
            stamp_ns,
            &PoseStamped {
                header: header.clone(),
                pose: e.into(),
            },
        )?;
        let tf = TfMessage {
            transforms: vec![TransformStamped {
                header: header.clone(),
                child_frame_id: "object_estimate".into(),
                transform: Transform::from(e),
            }],
        };
        self.w.write(self.tf, stamp_ns, &tf)?;
        let pts: Vec<[f32; 3]> = model
            .iter()
            .map(|p| {
                let q = e * p;
                [q.x as f32, q.y as f32, q.z as f32]
            })
            .collect();
        let cloud = PointCloud2::from_points(header, &pts, None);
        self.w.write(self.cloud, stamp_ns, &cloud)
    }

    /// Finishes the file (temp file, fsync, rename).
    pub(super) fn finish(self) -> Result<(), RecordingError> {
        self.w.finish().map(|_| ())
    }
}
