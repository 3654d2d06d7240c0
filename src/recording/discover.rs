//! Which topics and streams of a recording a replay reads, found when not
//! named: colour, depth and camera info by message type and driver naming
//! ([`discover_topics`]), the motion capture of the object and the UAV
//! among every pose stream ([`discover_mocap`]), and a motion-capture
//! stream read into poses in any of its common forms ([`read_mocap`]:
//! PoseStamped, TransformStamped, Odometry, a mocap4r2 rigid body, a TF
//! frame).
//!
//! Owns the choice and the reading. Does not own what is done with the
//! streams (`pose-replay` scores a track against them) or the CLI's flags
//! (the errors name `--topics`, which every caller here offers).

use nalgebra::Isometry3;

use super::msgs::{
    CameraInfo as CameraInfoMsg, CompressedImage, Image, Odometry, PoseStamped, RigidBodies,
    RosMessage, TfMessage, TransformStamped,
};
use super::tf::TfTree;
use super::tum::TumPose;
use super::{err, topics, Bag, RecordingError, RecordingProblem, TopicInfo};

/// The topics a replay reads.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Topics {
    /// Colour images (Image or CompressedImage).
    pub color: String,
    /// Depth images registered to the colour (Image or compressedDepth).
    pub depth: String,
    /// The depth image's camera info.
    pub camera_info: String,
    /// The object's motion capture (`TOPIC` or `TOPIC#NAME`).
    pub mocap_object: String,
    /// The UAV's motion capture (`TOPIC` or `TOPIC#NAME`).
    pub mocap_uav: String,
    /// Static TF.
    pub tf_static: String,
    /// Time-stamped TF.
    pub tf: String,
}

impl Default for Topics {
    /// sim-record's topics.
    fn default() -> Topics {
        Topics {
            color: topics::COLOR.into(),
            depth: topics::DEPTH.into(),
            camera_info: topics::CAMERA_INFO.into(),
            mocap_object: topics::MOCAP_OBJECT.into(),
            mocap_uav: topics::MOCAP_UAV.into(),
            tf_static: topics::TF_STATIC.into(),
            tf: "/tf".into(),
        }
    }
}

/// Fails the discovery with a one-line reason about `bag`.
macro_rules! fail {
    ($bag:expr, $($arg:tt)*) => {
        return Err(err($bag.path(), RecordingProblem::Discovery(format!($($arg)*))))
    };
}

/// Picks the colour, depth and camera-info topics that `--topics` did not
/// give and whose default is not in the bag, by message type and by the
/// names realsense-ros (`.../color/image_raw`,
/// `.../aligned_depth_to_color/image_raw`), Azure Kinect
/// (`/rgb/image_raw`, `/depth_to_rgb/image_raw`) and OAK
/// (`/oak/rgb/image_raw`, `/oak/stereo/image_raw`) drivers give them.
/// Two equally good candidates are an error listing them.
pub fn discover_topics(bag: &Bag, tp: &mut Topics, given: &[String]) -> Result<(), RecordingError> {
    // Topics with messages only: a channel announced and never used is no
    // candidate.
    let all: Vec<_> = bag.topics().into_iter().filter(|i| i.count > 0).collect();
    let present = |t: &str| all.iter().any(|i| i.topic == t);
    let images: Vec<(&str, bool)> = all
        .iter()
        .filter(|i| i.type_name == Image::TYPE || i.type_name == CompressedImage::TYPE)
        .map(|i| (i.topic.as_str(), i.type_name == CompressedImage::TYPE))
        .collect();
    let pick = |key: &str, scored: Vec<(i32, &str)>| -> Result<Option<String>, RecordingError> {
        let Some(best) = scored.iter().map(|s| s.0).max() else {
            return Ok(None);
        };
        let top: Vec<&str> = scored.iter().filter(|s| s.0 == best).map(|s| s.1).collect();
        if top.len() > 1 {
            fail!(
                bag,
                "which {key} topic? candidates: {}; name one with --topics {key}=TOPIC",
                top.join(", ")
            );
        }
        Ok(Some(top[0].to_string()))
    };
    // Names compared lower-case: the RealSense SDK's own bags say
    // `/device_0/sensor_0/Depth_0/image/data`.
    let is_depth = |n: &str| {
        let n = n.to_ascii_lowercase();
        n.contains("depth") || n.contains("/stereo/")
    };
    let unwanted = |n: &str| {
        let n = n.to_ascii_lowercase();
        ["/ir", "infra", "mask", "label", "confidence"]
            .iter()
            .any(|w| n.contains(w))
    };
    if !given.iter().any(|g| g == "depth") && !present(&tp.depth) {
        let scored = images
            .iter()
            .filter(|(n, _)| is_depth(n) && !unwanted(n))
            .map(|&(n, compressed)| {
                let l = n.to_ascii_lowercase();
                let aligned = l.contains("aligned_depth_to_color") || l.contains("depth_to_rgb");
                (4 * i32::from(aligned) + 2 * i32::from(!compressed) + 1, n)
            })
            .collect();
        if let Some(t) = pick("depth", scored)? {
            tp.depth = t;
        }
    }
    if !given.iter().any(|g| g == "color") && !present(&tp.color) {
        let scored = images
            .iter()
            .filter(|(n, _)| !is_depth(n) && !unwanted(n))
            .map(|&(n, compressed)| {
                let l = n.to_ascii_lowercase();
                let colour = l.contains("color") || l.contains("rgb");
                let rect = l.contains("rect");
                (
                    4 * i32::from(colour) + 2 * i32::from(!compressed) - i32::from(rect),
                    n,
                )
            })
            .collect();
        if let Some(t) = pick("color", scored)? {
            tp.color = t;
        }
    }
    if !given.iter().any(|g| g == "camera_info") && !present(&tp.camera_info) {
        // The camera info of the image that is back-projected: the depth's
        // (aligned depth is in the colour camera, whose info then serves),
        // the one sharing the longest leading path with it; the colour's
        // next.
        let segments = |t: &str| -> Vec<String> {
            t.split('/')
                .filter(|w| !w.is_empty())
                .map(str::to_ascii_lowercase)
                .collect()
        };
        let common = |a: &str, b: &str| {
            segments(a)
                .iter()
                .zip(segments(b))
                .take_while(|(x, y)| *x == y)
                .count() as i32
        };
        let scored = all
            .iter()
            .filter(|i| i.type_name == CameraInfoMsg::TYPE)
            .map(|i| {
                (
                    8 * common(&i.topic, &tp.depth) + common(&i.topic, &tp.color),
                    i.topic.as_str(),
                )
            })
            .collect();
        if let Some(t) = pick("camera_info", scored)? {
            tp.camera_info = t;
        }
    }
    Ok(())
}

/// Picks the motion-capture streams `--topics` did not name and whose
/// default is not in the bag, among every pose stream: PoseStamped,
/// TransformStamped and Odometry topics, the bodies of mocap4r2
/// RigidBodies topics, and the frames hung time-stamped from a root of the
/// TF tree (a mocap node's TF). The object's is the one whose name (the
/// topic's last specific segment, the child frame, the body) is a word of
/// the mesh's name (`drill` for `ycb_035_power_drill.stl`); the UAV's is
/// the TF frame the camera hangs from, else the one named like a vehicle,
/// else the one left. Anything else ambiguous is exit 2 listing the
/// candidates.
pub fn discover_mocap(
    bag: &Bag,
    tp: &mut Topics,
    given: &[String],
    object_name: &str,
    tree: &TfTree,
    camera_frame: &str,
) -> Result<(), RecordingError> {
    let all: Vec<_> = bag.topics().into_iter().filter(|i| i.count > 0).collect();
    let present = |t: &str| {
        all.iter()
            .any(|i| i.topic == t.split('#').next().unwrap_or(t))
    };
    let want_obj = !given.iter().any(|g| g == "mocap_object") && !present(&tp.mocap_object);
    let want_uav = !given.iter().any(|g| g == "mocap_uav") && !present(&tp.mocap_uav);
    if !want_obj && !want_uav {
        return Ok(());
    }
    let cands = mocap_candidates(bag, &all, tp, tree, camera_frame)?;
    let words: Vec<String> = object_name
        .to_ascii_lowercase()
        .split(|c: char| !c.is_ascii_alphanumeric())
        .filter(|w| w.len() >= 3 && w != &"ycb" && !w.chars().all(|c| c.is_ascii_digit()))
        .map(str::to_string)
        .collect();
    let list = |c: &[&Candidate]| -> String {
        c.iter()
            .map(|x| x.spec.as_str())
            .collect::<Vec<_>>()
            .join(", ")
    };
    let all_c: Vec<&Candidate> = cands.iter().collect();
    let mut rest = all_c.clone();
    if want_obj {
        let hits: Vec<&Candidate> = cands
            .iter()
            .filter(|c| {
                c.names
                    .iter()
                    .any(|n| words.iter().any(|w| n.contains(w.as_str())))
            })
            .collect();
        if hits.len() != 1 {
            fail!(
                bag,
                "which motion capture is the object? {} (candidates: {}); name it with --topics mocap_object=TOPIC[#NAME]",
                if hits.is_empty() { "none is named like the mesh".to_string() } else { format!("{} are named like the mesh", hits.len()) },
                if all_c.is_empty() { "none".to_string() } else { list(&all_c) }
            );
        }
        tp.mocap_object = hits[0].spec.clone();
        rest.retain(|c| c.spec != tp.mocap_object);
    }
    if want_uav {
        rest.retain(|c| c.spec != tp.mocap_object);
        const VEHICLE: &[&str] = &[
            "uav",
            "drone",
            "quad",
            "body",
            "base_link",
            "robot",
            "vehicle",
            "rig",
            "platform",
            "camera",
            "kinect",
        ];
        let hanging: Vec<_> = rest.iter().filter(|c| c.hangs).copied().collect();
        let named: Vec<_> = rest
            .iter()
            .filter(|c| {
                c.names
                    .iter()
                    .any(|n| VEHICLE.iter().any(|v| n.contains(v)))
            })
            .copied()
            .collect();
        let pick = if hanging.len() == 1 {
            hanging[0]
        } else if named.len() == 1 {
            named[0]
        } else if rest.len() == 1 {
            rest[0]
        } else {
            fail!(
                bag,
                "which motion capture is the UAV's? candidates: {}; name it with --topics mocap_uav=TOPIC[#NAME]",
                if rest.is_empty() { "none".to_string() } else { list(&rest) }
            );
        };
        tp.mocap_uav = pick.spec.clone();
    }
    Ok(())
}

/// A motion-capture stream that could be the object's or the UAV's: its
/// `--topics` spec (`TOPIC` or `TOPIC#NAME`), the names it goes by (the
/// last telling word of its topic, its child frame or body name), and
/// whether the camera hangs below it in the TF tree.
struct Candidate {
    spec: String,
    names: Vec<String>,
    hangs: bool,
}

/// Every pose stream of `all` (PoseStamped, TransformStamped, Odometry),
/// every body of a RigidBodies topic, and every TF frame straight below a
/// root that moves.
fn mocap_candidates(
    bag: &Bag,
    all: &[TopicInfo],
    tp: &Topics,
    tree: &TfTree,
    camera_frame: &str,
) -> Result<Vec<Candidate>, RecordingError> {
    const GENERIC: &[&str] = &[
        "pose",
        "poses",
        "odom",
        "odometry",
        "transform",
        "mocap",
        "vrpn_client_node",
        "vrpn",
        "vicon",
        "optitrack",
        "natnet",
        "qualisys",
        "world",
        "ground_truth",
        "groundtruth",
        "gt",
        "data",
        "rigid_body",
        "rigid_bodies",
        "msg",
    ];
    let mut cands: Vec<Candidate> = Vec::new();
    for i in all {
        let t = i.type_name.as_str();
        if t == PoseStamped::TYPE || t == TransformStamped::TYPE || t == Odometry::TYPE {
            let mut names: Vec<String> = i
                .topic
                .split('/')
                .rfind(|w| !w.is_empty() && !GENERIC.contains(&w.to_ascii_lowercase().as_str()))
                .map(|w| vec![w.to_ascii_lowercase()])
                .unwrap_or_default();
            let child = match t {
                TransformStamped::TYPE => bag
                    .read::<TransformStamped>(&i.topic)?
                    .next()
                    .transpose()?
                    .map(|m| m.msg.child_frame_id),
                Odometry::TYPE => bag
                    .read::<Odometry>(&i.topic)?
                    .next()
                    .transpose()?
                    .map(|m| m.msg.child_frame_id),
                _ => None,
            };
            let child = child.map(|c| c.trim_start_matches('/').to_string());
            let hangs = child
                .as_deref()
                .is_some_and(|c| tree.is_ancestor(c, camera_frame));
            names.extend(child.map(|c| c.to_ascii_lowercase()));
            cands.push(Candidate {
                spec: i.topic.clone(),
                names,
                hangs,
            });
        } else if t == RigidBodies::TYPE {
            let mut bodies: Vec<String> = Vec::new();
            if let Some(m) = bag.read::<RigidBodies>(&i.topic)?.next() {
                bodies = m?
                    .msg
                    .rigidbodies
                    .into_iter()
                    .map(|b| b.rigid_body_name)
                    .collect();
            }
            for b in bodies {
                let hangs = tree.is_ancestor(&b, camera_frame);
                cands.push(Candidate {
                    spec: format!("{}#{b}", i.topic),
                    names: vec![b.to_ascii_lowercase()],
                    hangs,
                });
            }
        }
    }
    if all.iter().any(|i| i.topic == tp.tf) {
        for f in tree.frames() {
            let from_root = tree.parent(&f).is_some_and(|p| tree.parent(p).is_none());
            if from_root && !tree.stamps(&f).is_empty() {
                let hangs = tree.is_ancestor(&f, camera_frame);
                cands.push(Candidate {
                    spec: format!("{}#{f}", tp.tf),
                    names: vec![f.to_ascii_lowercase()],
                    hangs,
                });
            }
        }
    }
    Ok(cands)
}

/// The poses of a motion-capture stream, and the frame they track when the
/// message names it (TransformStamped's and Odometry's `child_frame_id`,
/// the TF frame or rigid body of `TOPIC#NAME`). `spec` is a topic of
/// PoseStamped, TransformStamped or Odometry, or `TOPIC#NAME`: the rigid
/// body NAME of a mocap4r2_msgs/RigidBodies topic, or the TF frame NAME of
/// a tf2_msgs/TFMessage topic (a mocap node's TF), taken in `world` (default:
/// the root of its tree) at the stamps of its own TF samples.
pub fn read_mocap(
    bag: &Bag,
    spec: &str,
    tf_topic: &str,
    tree: &TfTree,
    world: Option<&str>,
) -> Result<(Vec<TumPose>, Option<String>), RecordingError> {
    let (topic, name) = match spec.split_once('#') {
        Some((t, n)) => (t, Some(n.trim_start_matches('/'))),
        None => (spec, None),
    };
    let ty = bag
        .topics()
        .into_iter()
        .find(|i| i.topic == topic)
        .map(|i| i.type_name);
    let mut raw: Vec<(f64, Option<Isometry3<f64>>)> = Vec::new();
    let mut child: Option<String> = None;
    let needs_name = |what: &str| -> Result<&str, RecordingError> {
        name.ok_or_else(|| {
            err(
                bag.path(),
                RecordingProblem::Discovery(format!(
                    "{topic} carries {what}: name the one the motion capture tracks as {topic}#NAME in --topics"
                )),
            )
        })
    };
    match ty.as_deref() {
        Some(TfMessage::TYPE) => {
            let name = needs_name("TF frames")?;
            // The TF topic pose-replay reads anyway is in `tree`; another
            // one (a mocap node's own) is read here.
            let own;
            let tree = if topic == tf_topic {
                tree
            } else {
                own = TfTree::from_bag(bag, "", topic)?;
                &own
            };
            let stamps = tree.stamps(name);
            if stamps.is_empty() {
                fail!(
                    bag,
                    "{topic} has no time-stamped TF frame {name:?} (frames: {})",
                    tree.frames().into_iter().collect::<Vec<_>>().join(", ")
                );
            }
            let world = world.unwrap_or_else(|| tree.root_of(name));
            for t in stamps {
                raw.push((t, tree.lookup(world, name, t, f64::INFINITY)));
            }
            child = Some(name.to_string());
        }
        Some(RigidBodies::TYPE) => {
            let name = needs_name("rigid bodies")?;
            let mut seen: std::collections::BTreeSet<String> = Default::default();
            for m in bag.read::<RigidBodies>(topic)? {
                let m = m?.msg;
                let t = m.header.stamp.to_secs();
                match m.rigidbodies.iter().find(|b| b.rigid_body_name == name) {
                    // An untracked body (NaN or zero quaternion) is skipped.
                    Some(b) => raw.push((t, b.pose.to_isometry())),
                    None => seen.extend(m.rigidbodies.iter().map(|b| b.rigid_body_name.clone())),
                }
            }
            if raw.is_empty() {
                fail!(
                    bag,
                    "{topic} has no rigid body {name:?} (bodies: {})",
                    seen.into_iter().collect::<Vec<_>>().join(", ")
                );
            }
            child = Some(name.to_string());
        }
        _ if name.is_some() => fail!(
            bag,
            "{topic}: `#NAME` picks a rigid body of mocap4r2_msgs/RigidBodies or a frame of tf2_msgs/TFMessage, not of {}",
            ty.as_deref().unwrap_or("a missing topic")
        ),
        Some(TransformStamped::TYPE) => {
            for m in bag.read::<TransformStamped>(topic)? {
                let m = m?.msg;
                child.get_or_insert_with(|| m.child_frame_id.trim_start_matches('/').to_string());
                raw.push((m.header.stamp.to_secs(), m.transform.to_isometry()));
            }
        }
        Some(Odometry::TYPE) => {
            for m in bag.read::<Odometry>(topic)? {
                let m = m?.msg;
                child.get_or_insert_with(|| m.child_frame_id.trim_start_matches('/').to_string());
                raw.push((m.header.stamp.to_secs(), m.pose.pose.to_isometry()));
            }
        }
        _ => {
            for m in bag.read::<PoseStamped>(topic)? {
                let m = m?.msg;
                raw.push((m.header.stamp.to_secs(), m.pose.to_isometry()));
            }
        }
    }
    let mut out: Vec<TumPose> = Vec::new();
    for (t, pose) in raw {
        let Some(pose) = pose else {
            continue;
        };
        if out.last().is_some_and(|p| t <= p.t) {
            continue; // out of order or duplicate stamp
        }
        out.push(TumPose { t, pose });
    }
    if out.is_empty() {
        fail!(bag, "{spec} has no motion-capture poses");
    }
    Ok((out, child.filter(|c| !c.is_empty())))
}
