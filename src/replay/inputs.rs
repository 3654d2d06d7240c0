//! What a replay reads from a recording before its first frame: the
//! topics (given or discovered), the camera (its info message, distortion
//! model included), the TF tree and the body-to-camera chain (or a mount
//! given by hand), the two motion-capture streams and the gap bridged
//! between their samples; and the image streams themselves, compressed or
//! not. Owns the choices and their one-line errors; not the bag format
//! (`recording`) or the tracking.

use std::path::PathBuf;

use nalgebra::Isometry3;

use crate::camera::{BadCamera, CameraInfo};
use crate::mesh::MeshError;
use crate::perception::detector::DetectorError;
use crate::perception::tracker::TrackerError;
use crate::recording::discover::{discover_mocap, discover_topics, read_mocap, Topics};
use crate::recording::msgs::{CameraInfo as CameraInfoMsg, Header, Image};
use crate::recording::tf::TfTree;
use crate::recording::tum::TumPose;
use crate::recording::{topics, Bag, RecordingError};

/// Why a replay could not run: its inputs, its options, the mesh, the
/// detector, a frame; or (`is_failed_check`) it ran and its check failed.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// The recording could not be read, or its topics or mocap streams
    /// were not found.
    #[error(transparent)]
    Recording(#[from] RecordingError),
    /// A topic the replay needs holds nothing.
    #[error("{}: topic {topic} has no messages", bag.display())]
    NoMessages {
        /// The recording.
        bag: PathBuf,
        /// The topic.
        topic: String,
    },
    /// The camera info describes no usable camera.
    #[error("{}: {topic}: {source}", bag.display())]
    BadCamera {
        /// The recording.
        bag: PathBuf,
        /// The camera info topic.
        topic: String,
        /// What is wrong.
        source: BadCamera,
    },
    /// The UAV's frame cannot be told from the TF tree.
    #[error("{}: which TF frame does the UAV's motion capture track? name it with --body-frame (TF roots: {})", bag.display(), roots.join(", "))]
    WhichBody {
        /// The recording.
        bag: PathBuf,
        /// The roots of its TF trees.
        roots: Vec<String>,
    },
    /// No TF chain from the body to the camera.
    #[error(transparent)]
    NoTfPath(Box<NoTfPath>),
    /// A depth frame that decodes as an image but not as depth, or does
    /// not fit the camera.
    #[error("{}: {topic} at {stamp_ns} ns: {problem}", bag.display())]
    Frame {
        /// The recording.
        bag: PathBuf,
        /// The depth topic.
        topic: String,
        /// The frame's stamp.
        stamp_ns: u64,
        /// What is wrong.
        problem: String,
    },
    /// An option out of its range (named by its `pose-replay` flag).
    #[error("{option} {problem}")]
    Option {
        /// The flag.
        option: &'static str,
        /// What is wrong, with the value given.
        problem: String,
    },
    /// Neither a detector nor the truth to start the track from.
    #[error("no detector: give --model (a detector of the object, e.g. models/ycb_tools.onnx) or --init-from-mocap true (seed from the truth, to score the tracker alone)")]
    NoDetector,
    /// The mesh could not be read.
    #[error(transparent)]
    Mesh(#[from] MeshError),
    /// The detector could not be loaded or run, or has no class for the
    /// object.
    #[error(transparent)]
    Detector(#[from] DetectorError),
    /// The tracker cannot be built for the mesh.
    #[error("{}: {source}", mesh.display())]
    Model {
        /// The mesh.
        mesh: PathBuf,
        /// Why.
        source: TrackerError,
    },
    /// The tracker refused a frame.
    #[error("{}: frame at {stamp_ns} ns: {source}", bag.display())]
    Step {
        /// The recording.
        bag: PathBuf,
        /// The frame's stamp.
        stamp_ns: u64,
        /// Why.
        source: TrackerError,
    },
    /// The depth topic gave no frame.
    #[error("{}: topic {topic} has no frames", bag.display())]
    NoFrames {
        /// The recording.
        bag: PathBuf,
        /// The depth topic.
        topic: String,
    },
    /// A failed check: the detector never found the object.
    #[error("{}: the detector never found {} in {frames} frames ({})", bag.display(), class.as_ref().map_or("the object".to_string(), |n| format!("class {n:?}")), model.display())]
    NeverDetected {
        /// The recording.
        bag: PathBuf,
        /// Frames replayed.
        frames: usize,
        /// The class looked for.
        class: Option<String>,
        /// The detector.
        model: PathBuf,
    },
    /// A failed check: too few frames to calibrate the offsets from.
    #[error("{}: cannot calibrate: {measured} measured frames have motion-capture truth over the whole clock range (at least {needed} needed)", bag.display())]
    CannotCalibrate {
        /// The recording.
        bag: PathBuf,
        /// Frames measured.
        measured: usize,
        /// Frames needed.
        needed: usize,
    },
}

impl ReplayError {
    /// The replay ran but its check failed (exit 1), rather than its input
    /// being bad (exit 2).
    pub fn is_failed_check(&self) -> bool {
        matches!(
            self,
            ReplayError::NeverDetected { .. } | ReplayError::CannotCalibrate { .. }
        )
    }
}

/// No TF chain from the body to the camera: what was looked for, and in
/// what.
#[derive(Debug, thiserror::Error)]
#[error("{}: no TF path from {body} to {camera} on {tf_static} and {tf} (frames: {}); name them with --body-frame and --camera-frame", bag.display(), if frames.is_empty() { "none".to_string() } else { frames.join(", ") })]
pub struct NoTfPath {
    /// The recording.
    pub bag: PathBuf,
    /// The body frame.
    pub body: String,
    /// The camera frame.
    pub camera: String,
    /// The static TF topic.
    pub tf_static: String,
    /// The TF topic.
    pub tf: String,
    /// Every frame the tree has.
    pub frames: Vec<String>,
}

/// A topic's images, each with its header: sensor_msgs/Image as it is,
/// CompressedImage decoded (`Err` with the reason where it does not
/// decode, so that the caller counts it instead of stopping).
pub type ImageItem = Result<(Header, Result<Image, String>), RecordingError>;

/// The images of `topic`, compressed or not.
pub fn image_stream<'a>(
    bag: &'a Bag,
    topic: &str,
) -> Result<Box<dyn Iterator<Item = ImageItem> + 'a>, RecordingError> {
    use crate::recording::msgs::{CompressedImage, RosMessage};
    let compressed = bag
        .topics()
        .iter()
        .any(|i| i.topic == topic && i.type_name == CompressedImage::TYPE);
    Ok(if compressed {
        Box::new(bag.read::<CompressedImage>(topic)?.map(|m| {
            m.map(|m| {
                (
                    m.msg.header.clone(),
                    m.msg.decode().map_err(|e| e.to_string()),
                )
            })
        }))
    } else {
        Box::new(
            bag.read::<Image>(topic)?
                .map(|m| m.map(|m| (m.msg.header.clone(), Ok(m.msg)))),
        )
    })
}

/// The median sample interval (s) of a pose stream (`None` for one sample).
pub fn median_interval(poses: &[TumPose]) -> Option<f64> {
    let mut d: Vec<f64> = poses.windows(2).map(|w| w[1].t - w[0].t).collect();
    if d.is_empty() {
        return None;
    }
    d.sort_by(f64::total_cmp);
    Some(d[d.len() / 2])
}

/// The camera of the first message on `topic`, and a warning when its
/// distortion model is one whose coefficients are not applied (plumb_bob's
/// and rational_polynomial's are).
pub fn camera_of(bag: &Bag, topic: &str) -> Result<(CameraInfo, Option<String>), ReplayError> {
    let Some(m) = bag.read::<CameraInfoMsg>(topic)?.next() else {
        return Err(ReplayError::NoMessages {
            bag: bag.path().to_path_buf(),
            topic: topic.to_string(),
        });
    };
    let m = m?.msg;
    let model = m.distortion_model.as_str();
    let (c, ignored) = m.camera();
    let warning = ignored.iter().any(|d| *d != 0.0).then(|| {
        format!(
            "{}: {topic}: distortion model {model:?}: coefficients {ignored:?} are not applied (plumb_bob and rational_polynomial are)",
            bag.path().display()
        )
    });
    c.check().map_err(|source| ReplayError::BadCamera {
        bag: bag.path().to_path_buf(),
        topic: topic.to_string(),
        source,
    })?;
    Ok((c, warning))
}

/// What the user may fix about a replay's inputs; the rest is found.
#[derive(Debug, Clone, Default)]
pub struct InputOptions {
    /// The topics (sim-record's where not given).
    pub topics: Topics,
    /// The keys of `topics` the user gave (the others are discovered).
    pub given: Vec<String>,
    /// The UAV's TF frame.
    pub body_frame: Option<String>,
    /// The camera's optical frame (default: the depth image's).
    pub camera_frame: Option<String>,
    /// The motion capture's world frame, for mocap given as TF.
    pub world_frame: Option<String>,
    /// The camera in the UAV's body frame, replacing the TF chain.
    pub body_from_camera: Option<Isometry3<f64>>,
    /// The largest mocap gap bridged (s); default 1.5 times the slower
    /// stream's median interval, at least 0.05 s.
    pub max_gap: Option<f64>,
}

/// A replay's inputs, found and read.
pub struct Inputs {
    /// Every topic, resolved.
    pub topics: Topics,
    /// The depth image's camera (as recorded: distortion included).
    pub camera: CameraInfo,
    /// The recording's TF tree.
    pub tree: TfTree,
    /// The camera's optical frame.
    pub camera_frame: String,
    /// The UAV's frame.
    pub body_frame: String,
    /// Whether the body-to-camera chain is static.
    pub tf_static_chain: bool,
    /// Its frames, body first.
    pub tf_chain: Vec<String>,
    /// The mount given by hand, if any (it replaces the chain).
    pub fixed_mount: Option<Isometry3<f64>>,
    /// The object's motion capture (world frame, mocap clock).
    pub object_mocap: Vec<TumPose>,
    /// The UAV's motion capture.
    pub uav_mocap: Vec<TumPose>,
    /// The largest gap bridged between mocap samples (s).
    pub max_gap: f64,
    /// Warnings found on the way (one line each).
    pub warnings: Vec<String>,
}

impl Inputs {
    /// Finds and reads the inputs of a replay of `bag` showing the object
    /// named `object_name` (the mesh's name: it picks its mocap stream).
    pub fn open(bag: &Bag, object_name: &str, o: &InputOptions) -> Result<Inputs, ReplayError> {
        let mut tp = o.topics.clone();
        let mut warnings = Vec::new();
        discover_topics(bag, &mut tp, &o.given)?;
        if let Some(w) = bag.warning() {
            warnings.push(w.to_string());
        }
        let (camera, w) = camera_of(bag, &tp.camera_info)?;
        warnings.extend(w);
        let tree = TfTree::from_bag(bag, &tp.tf_static, &tp.tf)?;
        let camera_frame = match &o.camera_frame {
            Some(f) => f.clone(),
            None => image_stream(bag, &tp.depth)?
                .next()
                .transpose()?
                .map(|(h, _)| h.frame_id.trim_start_matches('/').to_string())
                .filter(|f| !f.is_empty())
                .unwrap_or_else(|| topics::CAMERA.to_string()),
        };
        discover_mocap(bag, &mut tp, &o.given, object_name, &tree, &camera_frame)?;
        let world = o.world_frame.as_deref();
        let (object_mocap, _) = read_mocap(bag, &tp.mocap_object, &tp.tf, &tree, world)?;
        let (uav_mocap, uav_frame) = read_mocap(bag, &tp.mocap_uav, &tp.tf, &tree, world)?;
        // The gap bridged: measured against the mocap streams' own rates.
        let max_gap = o.max_gap.unwrap_or_else(|| {
            let slow = [&object_mocap, &uav_mocap]
                .iter()
                .filter_map(|s| median_interval(s))
                .fold(0.0, f64::max);
            (1.5 * slow).max(0.05)
        });
        let fixed_mount = o.body_from_camera;
        // The UAV's frame: as given; `body`; the frame the UAV's mocap
        // message names; else the root of the TF tree when it has only one
        // (with a mount given by hand the name only labels the output).
        let frames = tree.frames();
        let roots: Vec<&String> = frames.iter().filter(|f| tree.parent(f).is_none()).collect();
        let body_frame = match (&o.body_frame, uav_frame) {
            (Some(f), _) => f.clone(),
            _ if frames.contains(topics::BODY) => topics::BODY.to_string(),
            (None, Some(f)) if frames.contains(&f) => f,
            _ if roots.len() == 1 => roots[0].clone(),
            (None, f) if fixed_mount.is_some() => f.unwrap_or_else(|| topics::BODY.to_string()),
            _ => {
                return Err(ReplayError::WhichBody {
                    bag: bag.path().to_path_buf(),
                    roots: roots.iter().map(|r| r.to_string()).collect(),
                })
            }
        };
        let (tf_static_chain, tf_chain) = match fixed_mount {
            Some(_) => (Some(true), vec![body_frame.clone(), camera_frame.clone()]),
            None => (
                tree.is_static_between(&body_frame, &camera_frame),
                tree.path(&body_frame, &camera_frame).unwrap_or_default(),
            ),
        };
        let Some(tf_static_chain) = tf_static_chain else {
            return Err(ReplayError::NoTfPath(Box::new(NoTfPath {
                bag: bag.path().to_path_buf(),
                body: body_frame,
                camera: camera_frame,
                tf_static: tp.tf_static.clone(),
                tf: tp.tf.clone(),
                frames: frames.iter().map(|f| f.to_string()).collect(),
            })));
        };
        Ok(Inputs {
            topics: tp,
            camera,
            tree,
            camera_frame,
            body_frame,
            tf_static_chain,
            tf_chain,
            fixed_mount,
            object_mocap,
            uav_mocap,
            max_gap,
            warnings,
        })
    }

    /// The camera in the body frame at camera time `t`: the mount given by
    /// hand, else the TF chain (a static chain is one pose; a chain through
    /// `/tf` is looked up per frame).
    pub fn body_from_camera_at(&self, t: f64) -> Option<Isometry3<f64>> {
        match self.fixed_mount {
            Some(p) => Some(p),
            None => self
                .tree
                .lookup(&self.body_frame, &self.camera_frame, t, self.max_gap),
        }
    }

    /// `camera_from_marker` at camera time `t` with the mocap clock `clock`
    /// seconds ahead (the mount's TF is on the camera's clock): the truth.
    pub fn truth_shifted(&self, t: f64, clock: f64) -> Option<Isometry3<f64>> {
        let wo = crate::report::interpolate(&self.object_mocap, t + clock, self.max_gap)?;
        let wb = crate::report::interpolate(&self.uav_mocap, t + clock, self.max_gap)?;
        Some((wb * self.body_from_camera_at(t)?).inverse() * wo)
    }
}
