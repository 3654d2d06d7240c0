//! The ROS 2 message types our recordings carry, as plain Rust structs with
//! CDR encode/decode ([`RosMessage`]) and their `ros2msg` schema text
//! ([`schema_text`]): the `.msg` definitions with the dependencies appended
//! the way rosbag2 writes them (a line of 80 `=`, then `MSG: pkg/Type`).
//! One `ros_type!` declaration per type gives its struct, its CDR layout
//! and its definition; only std_msgs/Header (a ROS 1 `seq` to skip) is
//! written by hand.
//!
//! Field names and order follow the ROS 2 Humble `.msg` files exactly
//! (std_msgs, builtin_interfaces, geometry_msgs, sensor_msgs, nav_msgs,
//! tf2_msgs, vision_msgs 4.x). Owns the value layout only: no file I/O (see
//! the parent module) and no interpretation beyond conversions to nalgebra
//! and to pixel buffers. Quaternions are (x, y, z, w) as in ROS.
//!
//! This file holds the traits, the `ros_type!` macro and its [`Field`]s,
//! builtin_interfaces and std_msgs/Header, geometry's Point and Vector3,
//! and the assembly of the schema text; the
//! messages are in one file per package group: `geometry` (with tf2 and
//! nav), `images` (Image, CompressedImage), `mocap` (mocap4r2_msgs),
//! `sensor` (the rest of sensor_msgs, std_msgs/String), `vision`. All are re-exported here.

use nalgebra::{
    Isometry3, Quaternion as NaQuaternion, Translation3, UnitQuaternion, Vector3 as NaVector3,
};

use super::cdr::{CdrError, CdrReader, CdrWriter};

/// A type with a CDR layout (every message and every nested type).
pub trait Cdr: Sized {
    /// The fewest bytes a value takes (alignment aside, ROS 1 strings
    /// without their NUL): what a sequence count is checked against before
    /// it sizes an allocation.
    const MIN_BYTES: usize = 1;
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

/// A field of a message: a primitive, a nested type, a fixed array or a
/// sequence. [`ros_type!`] reads and writes every field through it, and
/// sums its [`Field::MIN_BYTES`] into the type's [`Cdr::MIN_BYTES`].
pub(crate) trait Field: Sized {
    /// The fewest bytes the field takes.
    const MIN_BYTES: usize;
    /// Append it, aligned, to `w`.
    fn put(&self, w: &mut CdrWriter);
    /// Read it from `r`; `what` names it in errors.
    fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError>;
}

/// The primitives: `$t` read and written by the reader's and writer's
/// method `$m`, `$n` bytes.
macro_rules! primitive_field {
    ($($t:ty => $m:ident, $n:expr;)*) => {
        $(impl Field for $t {
            const MIN_BYTES: usize = $n;
            fn put(&self, w: &mut CdrWriter) {
                w.$m(*self);
            }
            fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
                r.$m(what)
            }
        })*
    };
}

primitive_field! {
    u8 => u8, 1;
    bool => bool, 1;
    u32 => u32, 4;
    i32 => i32, 4;
    f64 => f64, 8;
}

impl Field for i8 {
    const MIN_BYTES: usize = 1;
    fn put(&self, w: &mut CdrWriter) {
        w.u8(*self as u8);
    }
    fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
        Ok(r.u8(what)? as i8)
    }
}

impl Field for String {
    // The length; a ROS 1 string has no NUL.
    const MIN_BYTES: usize = 4;
    fn put(&self, w: &mut CdrWriter) {
        w.string(self);
    }
    fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
        r.string(what)
    }
}

/// `uint8[]`.
impl Field for Vec<u8> {
    const MIN_BYTES: usize = 4;
    fn put(&self, w: &mut CdrWriter) {
        w.bytes(self);
    }
    fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
        Ok(r.bytes(what)?.to_vec())
    }
}

/// `float64[]`.
impl Field for Vec<f64> {
    const MIN_BYTES: usize = 4;
    fn put(&self, w: &mut CdrWriter) {
        w.f64_seq(self);
    }
    fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
        r.f64_seq(what)
    }
}

/// `string[]`.
impl Field for Vec<String> {
    const MIN_BYTES: usize = 4;
    fn put(&self, w: &mut CdrWriter) {
        w.seq_len(self.len());
        for s in self {
            w.string(s);
        }
    }
    fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
        let n = r.seq_len(what, <String as Field>::MIN_BYTES)?;
        (0..n).map(|_| r.string(what)).collect()
    }
}

/// `float64[N]`.
impl<const N: usize> Field for [f64; N] {
    const MIN_BYTES: usize = 8 * N;
    fn put(&self, w: &mut CdrWriter) {
        w.f64_array(self);
    }
    fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
        r.f64_array::<N>(what)
    }
}

/// A nested type.
impl<T: Cdr> Field for T {
    const MIN_BYTES: usize = T::MIN_BYTES;
    fn put(&self, w: &mut CdrWriter) {
        self.write_cdr(w);
    }
    fn get(r: &mut CdrReader<'_>, _what: &'static str) -> Result<Self, CdrError> {
        T::read_cdr(r)
    }
}

/// A sequence of a nested type, its count checked against the bytes left.
impl<T: Cdr> Field for Vec<T> {
    const MIN_BYTES: usize = 4;
    fn put(&self, w: &mut CdrWriter) {
        w.seq_len(self.len());
        for x in self {
            x.write_cdr(w);
        }
    }
    fn get(r: &mut CdrReader<'_>, what: &'static str) -> Result<Self, CdrError> {
        let n = r.seq_len(what, T::MIN_BYTES)?;
        (0..n).map(|_| T::read_cdr(r)).collect()
    }
}

/// One declaration of a ROS type gives its struct, its CDR layout (the
/// fields in order, through [`Field`]) and its `.msg` definition
/// (`DEFINITION`: the constant lines given in brackets after the name,
/// then each field's line, and the types it refers to).
macro_rules! ros_type {
    (
        $(#[$meta:meta])*
        pub struct $name:ident = $ros:literal $([$($konst:literal),* $(,)?])? {
            $( $(#[$fmeta:meta])* pub $field:ident : $ty:ty = $line:literal, )*
        }
        deps [$($dep:literal),* $(,)?]
    ) => {
        $(#[$meta])*
        pub struct $name {
            $( $(#[$fmeta])* pub $field: $ty, )*
        }
        impl Cdr for $name {
            const MIN_BYTES: usize = 0 $(+ <$ty as Field>::MIN_BYTES)*;
            fn write_cdr(&self, w: &mut CdrWriter) {
                $( Field::put(&self.$field, w); )*
            }
            fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
                Ok($name {
                    $( $field: <$ty as Field>::get(r, stringify!($field))?, )*
                })
            }
        }
        impl $name {
            /// The type's `.msg` definition.
            pub(in crate::recording::msgs) const DEFINITION: Definition = Definition {
                name: $ros,
                text: concat!($($($konst, "\n",)*)? $($line, "\n",)*),
                deps: &[$($dep),*],
            };
        }
    };
}

// ---------------------------------------------------------------------------
// builtin_interfaces, std_msgs

ros_type! {
    /// builtin_interfaces/Time: seconds and nanoseconds since the epoch.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default, PartialOrd, Ord)]
    pub struct Time = "builtin_interfaces/Time" {
        /// Seconds (may be negative).
        pub sec: i32 = "int32 sec",
        /// Nanoseconds in [0, 1e9).
        pub nanosec: u32 = "uint32 nanosec",
    }
    deps []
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

impl Header {
    /// The type's `.msg` definition.
    const DEFINITION: Definition = Definition {
        name: "std_msgs/Header",
        text: "builtin_interfaces/Time stamp\nstring frame_id\n",
        deps: &["builtin_interfaces/Time"],
    };
}

/// Written by hand: a ROS 1 header has a `seq` first, which is skipped.
impl Cdr for Header {
    const MIN_BYTES: usize = <Time as Cdr>::MIN_BYTES + <String as Field>::MIN_BYTES;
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
    ($name:ident, $ros:literal, $doc:literal) => {
        ros_type! {
            #[doc = $doc]
            #[derive(Debug, Clone, Copy, PartialEq, Default)]
            pub struct $name = $ros {
                /// x
                pub x: f64 = "float64 x",
                /// y
                pub y: f64 = "float64 y",
                /// z
                pub z: f64 = "float64 z",
            }
            deps []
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

xyz_type!(
    Point,
    "geometry_msgs/Point",
    "geometry_msgs/Point: a position in metres."
);
xyz_type!(
    Vector3,
    "geometry_msgs/Vector3",
    "geometry_msgs/Vector3: a free vector."
);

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
/// out), and the types it refers to, in field order; each type declares its
/// own ([`ros_type!`]).
struct Definition {
    name: &'static str,
    text: &'static str,
    deps: &'static [&'static str],
}

/// Every type's definition, declared with the type.
const DEFINITIONS: &[Definition] = &[
    Time::DEFINITION,
    Header::DEFINITION,
    JointState::DEFINITION,
    StringMsg::DEFINITION,
    Point::DEFINITION,
    Vector3::DEFINITION,
    Quaternion::DEFINITION,
    Pose::DEFINITION,
    PoseStamped::DEFINITION,
    RigidBodies::DEFINITION,
    RigidBody::DEFINITION,
    MocapMarker::DEFINITION,
    PoseWithCovariance::DEFINITION,
    PoseWithCovarianceStamped::DEFINITION,
    Twist::DEFINITION,
    TwistWithCovariance::DEFINITION,
    Transform::DEFINITION,
    TransformStamped::DEFINITION,
    TfMessage::DEFINITION,
    Odometry::DEFINITION,
    Image::DEFINITION,
    CompressedImage::DEFINITION,
    RegionOfInterest::DEFINITION,
    CameraInfo::DEFINITION,
    PointField::DEFINITION,
    PointCloud2::DEFINITION,
    Point2D::DEFINITION,
    Pose2D::DEFINITION,
    BoundingBox2D::DEFINITION,
    ObjectHypothesis::DEFINITION,
    ObjectHypothesisWithPose::DEFINITION,
    Detection2D::DEFINITION,
    Detection2DArray::DEFINITION,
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
