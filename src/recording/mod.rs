//! Recordings: ROS 2 MCAP files (profile `ros2`, `ros2msg` schemas, CDR
//! messages) read and written, as `ros2 bag record` makes them and Foxglove
//! shows them; ROS 1 bags (format 2.0, chunks plain, bz2 or lz4) read
//! into the same index, their types named as in ROS 2 and their messages
//! decoded by the same types ([`cdr::CdrReader::ros1`]).
//!
//! Owns moving timestamped messages between files and typed values: [`Bag`]
//! reads a file (every chunk, zstd-compressed or not) into an index of raw
//! messages and decodes a topic lazily, in log-time order, into a
//! [`msgs::RosMessage`]; [`BagWriter`] writes one atomically (a temporary
//! file beside the target, fsync, rename). It estimates nothing and knows no
//! sensor: the simulated world is in `sim`, the estimators in `perception`.
//! The byte layout of messages is in [`cdr`], the message types and their
//! schema text in [`msgs`]; `read.rs` (with its children `mcap_in.rs` and
//! `ros1.rs`) and `write.rs` are the only files here that touch
//! files (`tum` writes through `fs::write_atomic`).
//!
//! A truncated file is not an error: [`Bag::open`] keeps every whole message
//! (also those of a partly written uncompressed chunk) and reports one
//! warning in [`Bag::warning`]. A topic whose encoding is not CDR (or ROS
//! 1), whose schema is not `ros2msg` (or `ros1msg`) or whose type is not the one asked for is an
//! error naming the topic.

pub mod cdr;
pub mod discover;
pub mod msgs;
pub mod tf;
pub mod tum;

mod read;
mod write;

pub use read::*;
pub use write::*;

use std::collections::{BTreeMap, HashMap};
use std::io::{BufWriter, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};

use cdr::CdrError;
use msgs::RosMessage;

/// Topic names and frames of the recordings `sim-record` writes and
/// `pose-replay` reads (their defaults).
pub mod topics {
    /// sensor_msgs/Image, rgb8.
    pub const COLOR: &str = "/camera/color/image_raw";
    /// sensor_msgs/Image, 16UC1 millimetres, aligned with the colour image.
    pub const DEPTH: &str = "/camera/depth/image_rect_raw";
    /// sensor_msgs/CameraInfo of both images.
    pub const CAMERA_INFO: &str = "/camera/camera_info";
    /// geometry_msgs/PoseStamped, `world_from_object`, frame [`WORLD`].
    pub const MOCAP_OBJECT: &str = "/mocap/object/pose";
    /// geometry_msgs/PoseStamped, `world_from_body`, frame [`WORLD`].
    pub const MOCAP_UAV: &str = "/mocap/uav/pose";
    /// tf2_msgs/TFMessage with `body_from_camera` (parent [`BODY`], child [`CAMERA`]).
    pub const TF_STATIC: &str = "/tf_static";
    /// The motion-capture (world) frame.
    pub const WORLD: &str = "world";
    /// The UAV body frame.
    pub const BODY: &str = "body";
    /// The camera's optical frame (z forward, x right, y down).
    pub const CAMERA: &str = "camera_color_optical_frame";
}

/// The 8 bytes every MCAP file starts and ends with.
pub const MAGIC: &[u8; 8] = b"\x89MCAP0\r\n";

/// What went wrong with a recording.
#[derive(Debug, thiserror::Error)]
pub enum RecordingProblem {
    /// The file could not be read or written.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The file does not start with the MCAP magic nor the ROS 1 bag's.
    #[error("not an MCAP file nor a ROS 1 bag (no MCAP magic bytes and no \"#ROSBAG V2.0\" at the start)")]
    NotMcap,
    /// A ROS 1 bag the rosbag crate rejects, or one cut off before its
    /// index was written.
    #[error("bad ROS 1 bag: {0}")]
    Ros1(String),
    /// A record the mcap crate rejects.
    #[error("bad MCAP record at byte {offset}: {source}")]
    Mcap {
        /// File offset of the record.
        offset: usize,
        /// The crate's error.
        source: mcap::McapError,
    },
    /// Writing failed inside the mcap crate.
    #[error("MCAP write failed: {0}")]
    Write(mcap::McapError),
    /// A message refers to a channel that was never defined.
    #[error("message at byte {offset} refers to undefined channel {channel}")]
    UnknownChannel {
        /// File offset of the message (or its chunk).
        offset: usize,
        /// Channel id.
        channel: u16,
    },
    /// The topic is not in the bag.
    #[error("no topic {topic} in the bag (topics: {available})")]
    NoTopic {
        /// Topic asked for.
        topic: String,
        /// Topics present, comma-separated.
        available: String,
    },
    /// The topic's message encoding is neither CDR nor ROS 1.
    #[error("topic {topic} has message encoding {encoding:?}; only \"cdr\" (ROS 2) and \"ros1\" are supported")]
    Encoding {
        /// Topic.
        topic: String,
        /// Its encoding.
        encoding: String,
    },
    /// The topic's schema is missing or not `ros2msg` (`ros1msg` for ROS 1
    /// messages).
    #[error("topic {topic} has schema encoding {encoding:?}; only \"ros2msg\" and \"ros1msg\" are supported")]
    SchemaEncoding {
        /// Topic.
        topic: String,
        /// Its schema encoding ("" when there is no schema).
        encoding: String,
    },
    /// The topic carries another type than the one asked for.
    #[error("topic {topic} has type {found}, expected {expected}")]
    WrongType {
        /// Topic.
        topic: String,
        /// Its schema name.
        found: String,
        /// Type asked for.
        expected: &'static str,
    },
    /// The topic's type has no decoder in this crate.
    #[error("topic {topic} has type {found}, which this reader cannot decode")]
    UnknownType {
        /// Topic.
        topic: String,
        /// Its schema name.
        found: String,
    },
    /// A message's CDR does not decode as its type.
    #[error("topic {topic} message {index} (log time {log_time} ns) does not decode as {type_name}: {source}")]
    Decode {
        /// Topic.
        topic: String,
        /// Index of the message in the topic's time order.
        index: usize,
        /// Its log time.
        log_time: u64,
        /// The type.
        type_name: &'static str,
        /// What is wrong.
        source: CdrError,
    },
    /// A topic registered twice with different types when writing.
    #[error("topic {topic} was added as {first} and again as {second}")]
    TopicConflict {
        /// Topic.
        topic: String,
        /// Its first type.
        first: String,
        /// The second type.
        second: String,
    },
    /// The topics or streams a replay needs could not be told apart (or
    /// are not there): which, and what to name.
    #[error("{0}")]
    Discovery(String),
    /// A write to a topic that was never added.
    #[error("write to topic id {0}, which was never added")]
    NoSuchTopicId(usize),
}

/// An error about one recording file: the file and the problem, one line.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct RecordingError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: RecordingProblem,
}

fn err(path: &Path, problem: RecordingProblem) -> RecordingError {
    RecordingError {
        path: path.to_path_buf(),
        problem,
    }
}

/// One topic of a bag: name, type, encodings, message count and time range.
#[derive(Debug, Clone, PartialEq)]
pub struct TopicInfo {
    /// Topic name.
    pub topic: String,
    /// Schema name, e.g. `sensor_msgs/msg/Image` ("" without a schema).
    pub type_name: String,
    /// Message encoding (`cdr` for ROS 2).
    pub message_encoding: String,
    /// Schema encoding (`ros2msg` for ROS 2; "" without a schema).
    pub schema_encoding: String,
    /// Messages read.
    pub count: usize,
    /// Earliest log time (ns), if any message.
    pub first_ns: Option<u64>,
    /// Latest log time (ns), if any message.
    pub last_ns: Option<u64>,
}
