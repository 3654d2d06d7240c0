//! The ROS 2 message types our recordings carry, as plain Rust structs with
//! CDR encode/decode ([`RosMessage`]) and their `ros2msg` schema text
//! ([`schema_text`]): the `.msg` definitions with the dependencies appended
//! the way rosbag2 writes them (a line of 80 `=`, then `MSG: pkg/Type`).
//!
//! Field names and order follow the ROS 2 Humble `.msg` files exactly
//! (std_msgs, builtin_interfaces, geometry_msgs, sensor_msgs, nav_msgs,
//! tf2_msgs, vision_msgs 4.x). Owns the value layout only: no file I/O (see
//! the parent module) and no interpretation beyond conversions to nalgebra
//! and to pixel buffers. Quaternions are (x, y, z, w) as in ROS.
//!
//! This file holds the traits, builtin_interfaces and std_msgs/Header,
//! geometry's Point and Vector3, and the schema text of every type; the
//! messages are in one file per package group: `geometry` (with tf2 and
//! nav), `images` (Image, CompressedImage), `mocap` (mocap4r2_msgs),
//! `sensor` (the rest of sensor_msgs, std_msgs/String), `vision`. All are re-exported here.

use nalgebra::{
    Isometry3, Quaternion as NaQuaternion, Translation3, UnitQuaternion, Vector3 as NaVector3,
};

use super::cdr::{CdrError, CdrReader, CdrWriter};

/// A type with a CDR layout (every message and every nested type).
pub trait Cdr: Sized {
    /// Append the fields, aligned, to `w`.
    fn write_cdr(&self, w: &mut CdrWriter);
    /// Read the fields in order from `r`.
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError>;
}

/// A top-level ROS 2 message: its type name and its CDR encoding.
pub trait RosMessage: Cdr {
    /// The ROS 2 type name as MCAP schemas carry it, e.g. `sensor_msgs/msg/Image`.
    const TYPE: &'static str;

    /// The whole message as CDR bytes (encapsulation header included).
    fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::new();
        self.write_cdr(&mut w);
        w.finish()
    }

    /// Decode a CDR buffer (encapsulation header included). Trailing bytes
    /// (padding some writers add) are allowed.
    fn decode(buf: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(buf)?;
        Self::read_cdr(&mut r)
    }

    /// Decode the ROS 1 serialisation of the same message (a ROS 1 bag's
    /// message data): the ROS 1 and ROS 2 definitions of every type here
    /// have the same fields in the same order, std_msgs/Header's `seq`
    /// aside.
    fn decode_ros1(buf: &[u8]) -> Result<Self, CdrError> {
        Self::read_cdr(&mut CdrReader::ros1(buf))
    }

    /// The `ros2msg` schema text for [`RosMessage::TYPE`].
    fn schema() -> String {
        schema_text(Self::TYPE).unwrap_or_default()
    }
}

// ---------------------------------------------------------------------------
// builtin_interfaces, std_msgs

/// builtin_interfaces/Time: seconds and nanoseconds since the epoch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, PartialOrd, Ord)]
pub struct Time {
    /// Seconds (may be negative).
    pub sec: i32,
    /// Nanoseconds in [0, 1e9).
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the epoch (non-negative, as MCAP log times).
    pub fn from_nanos(ns: u64) -> Time {
        Time {
            sec: (ns / 1_000_000_000) as i32,
            nanosec: (ns % 1_000_000_000) as u32,
        }
    }
    /// Nanoseconds since the epoch (negative times saturate at 0).
    pub fn to_nanos(self) -> u64 {
        (self.sec as i64 * 1_000_000_000 + self.nanosec as i64).max(0) as u64
    }
    /// Seconds as a float.
    pub fn to_secs(self) -> f64 {
        self.sec as f64 + self.nanosec as f64 * 1e-9
    }
}

impl Cdr for Time {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Time {
            sec: r.i32("stamp.sec")?,
            nanosec: r.u32("stamp.nanosec")?,
        })
    }
}

/// std_msgs/Header: stamp and coordinate frame.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Header {
    /// Time of the data.
    pub stamp: Time,
    /// Frame the data is expressed in.
    pub frame_id: String,
}

impl Header {
    /// A header at `ns` nanoseconds in `frame`.
    pub fn new(ns: u64, frame: &str) -> Header {
        Header {
            stamp: Time::from_nanos(ns),
            frame_id: frame.to_string(),
        }
    }
}

impl Cdr for Header {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.stamp.write_cdr(w);
        w.string(&self.frame_id);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        if r.is_ros1() {
            r.u32("header.seq")?; // ROS 1 only; not kept
        }
        Ok(Header {
            stamp: Time::read_cdr(r)?,
            frame_id: r.string("header.frame_id")?,
        })
    }
}

// ---------------------------------------------------------------------------
// geometry_msgs

macro_rules! xyz_type {
    ($name:ident, $doc:literal) => {
        #[doc = $doc]
        #[derive(Debug, Clone, Copy, PartialEq, Default)]
        pub struct $name {
            /// x
            pub x: f64,
            /// y
            pub y: f64,
            /// z
            pub z: f64,
        }
        impl Cdr for $name {
            fn write_cdr(&self, w: &mut CdrWriter) {
                w.f64(self.x);
                w.f64(self.y);
                w.f64(self.z);
            }
            fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
                Ok($name {
                    x: r.f64(stringify!($name))?,
                    y: r.f64(stringify!($name))?,
                    z: r.f64(stringify!($name))?,
                })
            }
        }
        impl From<NaVector3<f64>> for $name {
            fn from(v: NaVector3<f64>) -> Self {
                $name {
                    x: v.x,
                    y: v.y,
                    z: v.z,
                }
            }
        }
        impl $name {
            /// As a nalgebra vector.
            pub fn to_vector(self) -> NaVector3<f64> {
                NaVector3::new(self.x, self.y, self.z)
            }
        }
    };
}

xyz_type!(Point, "geometry_msgs/Point: a position in metres.");
xyz_type!(Vector3, "geometry_msgs/Vector3: a free vector.");

mod geometry;
mod images;
mod mocap;
mod sensor;
mod vision;

pub use geometry::*;
pub use images::*;
pub use mocap::*;
pub use sensor::*;
pub use vision::*;

/// The ROS 2 name of a ROS 1 message type (`sensor_msgs/Image` ->
/// `sensor_msgs/msg/Image`); ROS 1's `tf/tfMessage` is
/// `tf2_msgs/msg/TFMessage`, the same layout. A name that already has the
/// `msg` part is returned as it is.
pub fn ros2_name_of_ros1(type_name: &str) -> String {
    match type_name {
        "tf/tfMessage" | "tf2_msgs/TFMessage" => "tf2_msgs/msg/TFMessage".to_string(),
        t => match t.split_once('/') {
            Some((pkg, name)) if !name.contains('/') => format!("{pkg}/msg/{name}"),
            _ => t.to_string(),
        },
    }
}

// ---------------------------------------------------------------------------
// Schema text

/// One `.msg` definition: its name in `MSG:` lines, its text (comments left
/// out), and the types it refers to, in field order.
struct Definition {
    name: &'static str,
    text: &'static str,
    deps: &'static [&'static str],
}

const DEFINITIONS: &[Definition] = &[
    Definition {
        name: "builtin_interfaces/Time",
        text: "int32 sec\nuint32 nanosec\n",
        deps: &[],
    },
    Definition {
        name: "std_msgs/Header",
        text: "builtin_interfaces/Time stamp\nstring frame_id\n",
        deps: &["builtin_interfaces/Time"],
    },
    Definition {
        name: "sensor_msgs/JointState",
        text: "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n",
        deps: &["std_msgs/Header"],
    },
    Definition {
        name: "std_msgs/String",
        text: "string data\n",
        deps: &[],
    },
    Definition {
        name: "geometry_msgs/Point",
        text: "float64 x\nfloat64 y\nfloat64 z\n",
        deps: &[],
    },
    Definition {
        name: "geometry_msgs/Vector3",
        text: "float64 x\nfloat64 y\nfloat64 z\n",
        deps: &[],
    },
    Definition {
        name: "geometry_msgs/Quaternion",
        text: "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
        deps: &[],
    },
    Definition {
        name: "geometry_msgs/Pose",
        text: "Point position\nQuaternion orientation\n",
        deps: &["geometry_msgs/Point", "geometry_msgs/Quaternion"],
    },
    Definition {
        name: "geometry_msgs/PoseStamped",
        text: "std_msgs/Header header\nPose pose\n",
        deps: &["std_msgs/Header", "geometry_msgs/Pose"],
    },
    Definition {
        name: "mocap4r2_msgs/RigidBodies",
        text: "std_msgs/Header header\nuint32 frame_number\nmocap4r2_msgs/RigidBody[] rigidbodies\n",
        deps: &["std_msgs/Header", "mocap4r2_msgs/RigidBody"],
    },
    Definition {
        name: "mocap4r2_msgs/RigidBody",
        text: "string rigid_body_name\nmocap4r2_msgs/Marker[] markers\ngeometry_msgs/Pose pose\n",
        deps: &["mocap4r2_msgs/Marker", "geometry_msgs/Pose"],
    },
    Definition {
        name: "mocap4r2_msgs/Marker",
        text: "int8 USE_NAME=0\nint8 USE_INDEX=1\nint8 USE_BOTH=2\nint8 id_type\nint32 marker_index\nstring marker_name\ngeometry_msgs/Point translation\n",
        deps: &["geometry_msgs/Point"],
    },
    Definition {
        name: "geometry_msgs/PoseWithCovariance",
        text: "Pose pose\nfloat64[36] covariance\n",
        deps: &["geometry_msgs/Pose"],
    },
    Definition {
        name: "geometry_msgs/PoseWithCovarianceStamped",
        text: "std_msgs/Header header\nPoseWithCovariance pose\n",
        deps: &["std_msgs/Header", "geometry_msgs/PoseWithCovariance"],
    },
    Definition {
        name: "geometry_msgs/Twist",
        text: "Vector3  linear\nVector3  angular\n",
        deps: &["geometry_msgs/Vector3"],
    },
    Definition {
        name: "geometry_msgs/TwistWithCovariance",
        text: "Twist twist\nfloat64[36] covariance\n",
        deps: &["geometry_msgs/Twist"],
    },
    Definition {
        name: "geometry_msgs/Transform",
        text: "Vector3 translation\nQuaternion rotation\n",
        deps: &["geometry_msgs/Vector3", "geometry_msgs/Quaternion"],
    },
    Definition {
        name: "geometry_msgs/TransformStamped",
        text: "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
        deps: &["std_msgs/Header", "geometry_msgs/Transform"],
    },
    Definition {
        name: "tf2_msgs/TFMessage",
        text: "geometry_msgs/TransformStamped[] transforms\n",
        deps: &["geometry_msgs/TransformStamped"],
    },
    Definition {
        name: "nav_msgs/Odometry",
        text: "std_msgs/Header header\nstring child_frame_id\n\
               geometry_msgs/PoseWithCovariance pose\ngeometry_msgs/TwistWithCovariance twist\n",
        deps: &[
            "std_msgs/Header",
            "geometry_msgs/PoseWithCovariance",
            "geometry_msgs/TwistWithCovariance",
        ],
    },
    Definition {
        name: "sensor_msgs/Image",
        text: "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
               uint8 is_bigendian\nuint32 step\nuint8[] data\n",
        deps: &["std_msgs/Header"],
    },
    Definition {
        name: "sensor_msgs/CompressedImage",
        text: "std_msgs/Header header\nstring format\nuint8[] data\n",
        deps: &["std_msgs/Header"],
    },
    Definition {
        name: "sensor_msgs/RegionOfInterest",
        text: "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
        deps: &[],
    },
    Definition {
        name: "sensor_msgs/CameraInfo",
        text: "std_msgs/Header header\nuint32 height\nuint32 width\nstring distortion_model\n\
               float64[] d\nfloat64[9]  k\nfloat64[9]  r\nfloat64[12] p\n\
               uint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
        deps: &["std_msgs/Header", "sensor_msgs/RegionOfInterest"],
    },
    Definition {
        name: "sensor_msgs/PointField",
        text: "uint8 INT8    = 1\nuint8 UINT8   = 2\nuint8 INT16   = 3\nuint8 UINT16  = 4\n\
               uint8 INT32   = 5\nuint8 UINT32  = 6\nuint8 FLOAT32 = 7\nuint8 FLOAT64 = 8\n\
               string name\nuint32 offset\nuint8  datatype\nuint32 count\n",
        deps: &[],
    },
    Definition {
        name: "sensor_msgs/PointCloud2",
        text: "std_msgs/Header header\nuint32 height\nuint32 width\nPointField[] fields\n\
               bool    is_bigendian\nuint32  point_step\nuint32  row_step\nuint8[] data\nbool is_dense\n",
        deps: &["std_msgs/Header", "sensor_msgs/PointField"],
    },
    Definition {
        name: "vision_msgs/Point2D",
        text: "float64 x\nfloat64 y\n",
        deps: &[],
    },
    Definition {
        name: "vision_msgs/Pose2D",
        text: "vision_msgs/Point2D position\nfloat64 theta\n",
        deps: &["vision_msgs/Point2D"],
    },
    Definition {
        name: "vision_msgs/BoundingBox2D",
        text: "vision_msgs/Pose2D center\nfloat64 size_x\nfloat64 size_y\n",
        deps: &["vision_msgs/Pose2D"],
    },
    Definition {
        name: "vision_msgs/ObjectHypothesis",
        text: "string class_id\nfloat64 score\n",
        deps: &[],
    },
    Definition {
        name: "vision_msgs/ObjectHypothesisWithPose",
        text: "ObjectHypothesis hypothesis\ngeometry_msgs/PoseWithCovariance pose\n",
        deps: &["vision_msgs/ObjectHypothesis", "geometry_msgs/PoseWithCovariance"],
    },
    Definition {
        name: "vision_msgs/Detection2D",
        text: "std_msgs/Header header\nObjectHypothesisWithPose[] results\nBoundingBox2D bbox\nstring id\n",
        deps: &[
            "std_msgs/Header",
            "vision_msgs/ObjectHypothesisWithPose",
            "vision_msgs/BoundingBox2D",
        ],
    },
    Definition {
        name: "vision_msgs/Detection2DArray",
        text: "std_msgs/Header header\nDetection2D[] detections\n",
        deps: &["std_msgs/Header", "vision_msgs/Detection2D"],
    },
];

/// The separator rosbag2 puts before each dependency's definition.
pub const SCHEMA_SEPARATOR: &str =
    "================================================================================";

/// The `ros2msg` schema text of a type (`pkg/msg/Type` or `pkg/Type`): its
/// definition, then every type it depends on (depth first, each once) after
/// a separator line and `MSG: pkg/Type`. `None` for a type not in this crate.
pub fn schema_text(type_name: &str) -> Option<String> {
    let short = type_name.replacen("/msg/", "/", 1);
    let find = |n: &str| DEFINITIONS.iter().find(|d| d.name == n);
    let root = find(&short)?;
    let mut order: Vec<&'static str> = Vec::new();
    fn visit(
        d: &Definition,
        find: &dyn Fn(&str) -> Option<&'static Definition>,
        order: &mut Vec<&'static str>,
    ) {
        for dep in d.deps {
            if !order.contains(dep) {
                order.push(dep);
                if let Some(dd) = find(dep) {
                    visit(dd, find, order);
                }
            }
        }
    }
    visit(root, &find, &mut order);
    let mut s = root.text.to_string();
    for n in order {
        if let Some(d) = find(n) {
            s.push('\n');
            s.push_str(SCHEMA_SEPARATOR);
            s.push_str("\nMSG: ");
            s.push_str(d.name);
            s.push('\n');
            s.push_str(d.text);
        }
    }
    Some(s)
}
