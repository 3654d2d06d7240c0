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

/// geometry_msgs/Quaternion, (x, y, z, w); the default is the identity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Quaternion {
    /// x
    pub x: f64,
    /// y
    pub y: f64,
    /// z
    pub z: f64,
    /// w
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl Quaternion {
    /// Normalised as a nalgebra unit quaternion; `None` if zero or not finite.
    pub fn to_unit(self) -> Option<UnitQuaternion<f64>> {
        let q = NaQuaternion::new(self.w, self.x, self.y, self.z);
        if !q.coords.iter().all(|c| c.is_finite()) {
            return None;
        }
        UnitQuaternion::try_new(q, 1e-12)
    }
}

impl From<UnitQuaternion<f64>> for Quaternion {
    fn from(q: UnitQuaternion<f64>) -> Self {
        Quaternion {
            x: q.i,
            y: q.j,
            z: q.k,
            w: q.w,
        }
    }
}

impl Cdr for Quaternion {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.f64_array(&[self.x, self.y, self.z, self.w]);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [x, y, z, w] = r.f64_array::<4>("Quaternion")?;
        Ok(Quaternion { x, y, z, w })
    }
}

/// geometry_msgs/Pose: position and orientation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// Position.
    pub position: Point,
    /// Orientation.
    pub orientation: Quaternion,
}

impl Pose {
    /// As `parent_from_child`; `None` if the quaternion is zero or not finite.
    pub fn to_isometry(&self) -> Option<Isometry3<f64>> {
        let t = self.position.to_vector();
        if !t.iter().all(|c| c.is_finite()) {
            return None;
        }
        Some(Isometry3::from_parts(
            Translation3::from(t),
            self.orientation.to_unit()?,
        ))
    }
}

impl From<&Isometry3<f64>> for Pose {
    fn from(p: &Isometry3<f64>) -> Self {
        Pose {
            position: p.translation.vector.into(),
            orientation: p.rotation.into(),
        }
    }
}

impl Cdr for Pose {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.position.write_cdr(w);
        self.orientation.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Pose {
            position: Point::read_cdr(r)?,
            orientation: Quaternion::read_cdr(r)?,
        })
    }
}

/// geometry_msgs/PoseStamped.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseStamped {
    /// Stamp and the frame the pose is expressed in.
    pub header: Header,
    /// `header.frame_id`-from-object pose.
    pub pose: Pose,
}

impl Cdr for PoseStamped {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        self.pose.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(PoseStamped {
            header: Header::read_cdr(r)?,
            pose: Pose::read_cdr(r)?,
        })
    }
}

impl RosMessage for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
}

/// geometry_msgs/PoseWithCovariance: a pose and its row-major 6x6 covariance
/// (x, y, z, rotation about X, Y, Z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseWithCovariance {
    /// The pose.
    pub pose: Pose,
    /// Row-major 6x6 covariance.
    pub covariance: [f64; 36],
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

impl Cdr for PoseWithCovariance {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.pose.write_cdr(w);
        w.f64_array(&self.covariance);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(PoseWithCovariance {
            pose: Pose::read_cdr(r)?,
            covariance: r.f64_array::<36>("covariance")?,
        })
    }
}

/// geometry_msgs/PoseWithCovarianceStamped.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PoseWithCovarianceStamped {
    /// Stamp and frame.
    pub header: Header,
    /// The pose and its covariance.
    pub pose: PoseWithCovariance,
}

impl Cdr for PoseWithCovarianceStamped {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        self.pose.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(PoseWithCovarianceStamped {
            header: Header::read_cdr(r)?,
            pose: PoseWithCovariance::read_cdr(r)?,
        })
    }
}

impl RosMessage for PoseWithCovarianceStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseWithCovarianceStamped";
}

/// geometry_msgs/Twist: linear and angular velocity.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Twist {
    /// Linear velocity (m/s).
    pub linear: Vector3,
    /// Angular velocity (rad/s).
    pub angular: Vector3,
}

impl Cdr for Twist {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.linear.write_cdr(w);
        self.angular.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Twist {
            linear: Vector3::read_cdr(r)?,
            angular: Vector3::read_cdr(r)?,
        })
    }
}

/// geometry_msgs/TwistWithCovariance.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TwistWithCovariance {
    /// The twist.
    pub twist: Twist,
    /// Row-major 6x6 covariance.
    pub covariance: [f64; 36],
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

impl Cdr for TwistWithCovariance {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.twist.write_cdr(w);
        w.f64_array(&self.covariance);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(TwistWithCovariance {
            twist: Twist::read_cdr(r)?,
            covariance: r.f64_array::<36>("covariance")?,
        })
    }
}

/// geometry_msgs/Transform: `parent_from_child` as translation and rotation.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Transform {
    /// Translation (m).
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

impl Transform {
    /// As an isometry; `None` if the quaternion is zero or not finite.
    pub fn to_isometry(&self) -> Option<Isometry3<f64>> {
        Pose {
            position: Point {
                x: self.translation.x,
                y: self.translation.y,
                z: self.translation.z,
            },
            orientation: self.rotation,
        }
        .to_isometry()
    }
}

impl From<&Isometry3<f64>> for Transform {
    fn from(p: &Isometry3<f64>) -> Self {
        Transform {
            translation: p.translation.vector.into(),
            rotation: p.rotation.into(),
        }
    }
}

impl Cdr for Transform {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.translation.write_cdr(w);
        self.rotation.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Transform {
            translation: Vector3::read_cdr(r)?,
            rotation: Quaternion::read_cdr(r)?,
        })
    }
}

/// geometry_msgs/TransformStamped: `header.frame_id`-from-`child_frame_id`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// parent_from_child.
    pub transform: Transform,
}

impl Cdr for TransformStamped {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.string(&self.child_frame_id);
        self.transform.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(TransformStamped {
            header: Header::read_cdr(r)?,
            child_frame_id: r.string("child_frame_id")?,
            transform: Transform::read_cdr(r)?,
        })
    }
}

impl RosMessage for TransformStamped {
    const TYPE: &'static str = "geometry_msgs/msg/TransformStamped";
}

// ---------------------------------------------------------------------------
// tf2_msgs, nav_msgs

/// tf2_msgs/TFMessage: a batch of transforms (/tf, /tf_static).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

impl Cdr for TfMessage {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.seq_len(self.transforms.len());
        for t in &self.transforms {
            t.write_cdr(w);
        }
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        // A TransformStamped takes at least 8 + 4 + 4 + 56 bytes.
        let n = r.seq_len("transforms", 72)?;
        let transforms = (0..n)
            .map(|_| TransformStamped::read_cdr(r))
            .collect::<Result<_, _>>()?;
        Ok(TfMessage { transforms })
    }
}

impl RosMessage for TfMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
}

/// nav_msgs/Odometry.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Odometry {
    /// Stamp and the frame of the pose.
    pub header: Header,
    /// The frame of the twist.
    pub child_frame_id: String,
    /// The pose in `header.frame_id`.
    pub pose: PoseWithCovariance,
    /// The twist in `child_frame_id`.
    pub twist: TwistWithCovariance,
}

impl Cdr for Odometry {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.string(&self.child_frame_id);
        self.pose.write_cdr(w);
        self.twist.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Odometry {
            header: Header::read_cdr(r)?,
            child_frame_id: r.string("child_frame_id")?,
            pose: PoseWithCovariance::read_cdr(r)?,
            twist: TwistWithCovariance::read_cdr(r)?,
        })
    }
}

impl RosMessage for Odometry {
    const TYPE: &'static str = "nav_msgs/msg/Odometry";
}

// ---------------------------------------------------------------------------
// sensor_msgs

/// Pixel encodings of [`Image`] this crate reads and writes.
pub mod encoding {
    /// 8-bit red, green, blue.
    pub const RGB8: &str = "rgb8";
    /// 8-bit blue, green, red.
    pub const BGR8: &str = "bgr8";
    /// 16-bit unsigned, one channel (depth in millimetres).
    pub const MONO16_DEPTH: &str = "16UC1";
    /// 32-bit float, one channel (depth in metres).
    pub const DEPTH32F: &str = "32FC1";
}

/// sensor_msgs/Image: an uncompressed image, rows of `step` bytes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Image {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Pixel encoding (see [`encoding`]).
    pub encoding: String,
    /// 1 if multi-byte pixels are big endian.
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    /// `step * height` bytes.
    pub data: Vec<u8>,
}

/// Why an [`Image`] cannot be read as the pixels asked for.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ImageError {
    /// The encoding is not the one asked for.
    #[error("image encoding is {got:?}, expected {expected}")]
    Encoding {
        /// Encoding found.
        got: String,
        /// Encodings accepted.
        expected: &'static str,
    },
    /// A compressed image that does not decode.
    #[error("{format:?} image does not decode: {problem}")]
    Decode {
        /// The message's `format`.
        format: String,
        /// What the decoder said.
        problem: String,
    },
    /// An image with no pixel: zero width or zero height.
    #[error("image of {width}x{height} has no pixel")]
    Empty {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
    },
    /// `data`, `step`, `width` and `height` disagree.
    #[error(
        "image of {width}x{height}, step {step} has {len} data bytes (needs rows of {row} bytes)"
    )]
    Size {
        /// Columns.
        width: u32,
        /// Rows.
        height: u32,
        /// Bytes per row.
        step: u32,
        /// Data bytes.
        len: usize,
        /// Bytes per row the encoding needs.
        row: usize,
    },
}

impl Image {
    /// An rgb8 image from `width * height * 3` bytes, rows top to bottom.
    pub fn from_rgb8(header: Header, width: u32, height: u32, data: Vec<u8>) -> Image {
        Image {
            header,
            height,
            width,
            encoding: encoding::RGB8.into(),
            is_bigendian: 0,
            step: width * 3,
            data,
        }
    }

    /// A 16UC1 depth image (millimetres, 0 = no depth) from `width * height` values.
    pub fn from_depth_mm(header: Header, width: u32, height: u32, depth_mm: &[u16]) -> Image {
        let mut data = vec![0u8; depth_mm.len() * 2];
        for (b, d) in data.chunks_exact_mut(2).zip(depth_mm) {
            b.copy_from_slice(&d.to_le_bytes());
        }
        Image {
            header,
            height,
            width,
            encoding: encoding::MONO16_DEPTH.into(),
            is_bigendian: 0,
            step: width * 2,
            data,
        }
    }

    fn rows(&self, bytes_per_pixel: usize) -> Result<(), ImageError> {
        if self.width == 0 || self.height == 0 {
            return Err(ImageError::Empty {
                width: self.width,
                height: self.height,
            });
        }
        let row = self.width as usize * bytes_per_pixel;
        if (self.step as usize) < row || self.data.len() < self.step as usize * self.height as usize
        {
            return Err(ImageError::Size {
                width: self.width,
                height: self.height,
                step: self.step,
                len: self.data.len(),
                row,
            });
        }
        Ok(())
    }

    /// Pixels as `[r, g, b]` rows top to bottom: rgb8, bgr8, rgba8, bgra8
    /// (alpha dropped) or mono8 (grey to all three).
    pub fn rgb8(&self) -> Result<Vec<[u8; 3]>, ImageError> {
        let (bpp, order): (usize, [usize; 3]) = match self.encoding.as_str() {
            encoding::RGB8 => (3, [0, 1, 2]),
            encoding::BGR8 => (3, [2, 1, 0]),
            "rgba8" => (4, [0, 1, 2]),
            "bgra8" => (4, [2, 1, 0]),
            "mono8" => (1, [0, 0, 0]),
            _ => {
                return Err(ImageError::Encoding {
                    got: self.encoding.clone(),
                    expected: "rgb8, bgr8, rgba8, bgra8 or mono8",
                })
            }
        };
        self.rows(bpp)?;
        let mut out = Vec::with_capacity(self.width as usize * self.height as usize);
        for row in self
            .data
            .chunks(self.step as usize)
            .take(self.height as usize)
        {
            for p in row[..self.width as usize * bpp].chunks_exact(bpp) {
                out.push([p[order[0]], p[order[1]], p[order[2]]]);
            }
        }
        Ok(out)
    }

    /// Depth in metres per pixel, rows top to bottom, `NaN` where there is no
    /// depth: 16UC1 (millimetres, 0 = none) or 32FC1 (metres, 0 or non-finite
    /// = none).
    pub fn depth_m(&self) -> Result<Vec<f32>, ImageError> {
        let (bpp, mm) = match self.encoding.as_str() {
            encoding::MONO16_DEPTH => (2, true),
            encoding::DEPTH32F => (4, false),
            _ => {
                return Err(ImageError::Encoding {
                    got: self.encoding.clone(),
                    expected: "16UC1 or 32FC1",
                })
            }
        };
        self.rows(bpp)?;
        let be = self.is_bigendian != 0;
        let n = self.width as usize * self.height as usize;
        if mm && !be && self.step as usize == self.width as usize * 2 {
            // The common layout: rows without padding, little endian.
            return Ok(self.data[..n * 2]
                .chunks_exact(2)
                .map(|p| match u16::from_le_bytes([p[0], p[1]]) {
                    0 => f32::NAN,
                    d => d as f32 * 1e-3,
                })
                .collect());
        }
        let mut out = Vec::with_capacity(n);
        for row in self
            .data
            .chunks(self.step as usize)
            .take(self.height as usize)
        {
            for p in row[..self.width as usize * bpp].chunks_exact(bpp) {
                let v = if mm {
                    let b = [p[0], p[1]];
                    let d = if be {
                        u16::from_be_bytes(b)
                    } else {
                        u16::from_le_bytes(b)
                    };
                    if d == 0 {
                        f32::NAN
                    } else {
                        d as f32 * 1e-3
                    }
                } else {
                    let b = [p[0], p[1], p[2], p[3]];
                    let d = if be {
                        f32::from_be_bytes(b)
                    } else {
                        f32::from_le_bytes(b)
                    };
                    if d > 0.0 && d.is_finite() {
                        d
                    } else {
                        f32::NAN
                    }
                };
                out.push(v);
            }
        }
        Ok(out)
    }

    /// Raw 16UC1 values (millimetres, 0 = no depth), rows top to bottom.
    pub fn depth_mm(&self) -> Result<Vec<u16>, ImageError> {
        if self.encoding != encoding::MONO16_DEPTH {
            return Err(ImageError::Encoding {
                got: self.encoding.clone(),
                expected: "16UC1",
            });
        }
        self.rows(2)?;
        let be = self.is_bigendian != 0;
        let mut out = Vec::with_capacity(self.width as usize * self.height as usize);
        for row in self
            .data
            .chunks(self.step as usize)
            .take(self.height as usize)
        {
            for p in row[..self.width as usize * 2].chunks_exact(2) {
                let b = [p[0], p[1]];
                out.push(if be {
                    u16::from_be_bytes(b)
                } else {
                    u16::from_le_bytes(b)
                });
            }
        }
        Ok(out)
    }
}

impl Cdr for Image {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes(&self.data);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Image {
            header: Header::read_cdr(r)?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            encoding: r.string("encoding")?,
            is_bigendian: r.u8("is_bigendian")?,
            step: r.u32("step")?,
            data: r.bytes("data")?.to_vec(),
        })
    }
}

impl RosMessage for Image {
    const TYPE: &'static str = "sensor_msgs/msg/Image";
    fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(self.data.len() + 64 + self.header.frame_id.len());
        self.write_cdr(&mut w);
        w.finish()
    }
}

/// sensor_msgs/CompressedImage: `format` is e.g. "jpeg" or "png".
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CompressedImage {
    /// Stamp and optical frame.
    pub header: Header,
    /// Compression format.
    pub format: String,
    /// The compressed bytes.
    pub data: Vec<u8>,
}

impl CompressedImage {
    /// Decodes to an [`Image`]: colour JPEG or PNG (`format` "jpeg", "png",
    /// "rgb8; jpeg compressed bgr8", ...) as rgb8, and
    /// compressed_depth_image_transport's "16UC1; compressedDepth png" (a
    /// 12-byte header, then a 16-bit PNG) as 16UC1, or its 32FC1 form (an
    /// inverse-depth quantised PNG, `depth = a / (v - b)`) as 32FC1.
    pub fn decode(&self) -> Result<Image, ImageError> {
        let bad = |problem: String| ImageError::Decode {
            format: self.format.clone(),
            problem,
        };
        const PNG: &[u8] = b"\x89PNG";
        let depth = self.format.contains("compressedDepth");
        let body = if depth && !self.data.starts_with(PNG) {
            self.data.get(12..).unwrap_or(&[])
        } else {
            &self.data[..]
        };
        let img = image::load_from_memory(body).map_err(|e| bad(e.to_string()))?;
        let (width, height) = (img.width(), img.height());
        if width == 0 || height == 0 {
            return Err(ImageError::Empty { width, height });
        }
        let header = self.header.clone();
        if !depth {
            let data = img.into_rgb8().into_raw();
            return Ok(Image::from_rgb8(header, width, height, data));
        }
        let raw = img.into_luma16().into_raw();
        if self.format.starts_with("32FC1") {
            let f = |k: usize| {
                self.data
                    .get(4 + 4 * k..8 + 4 * k)
                    .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
                    .unwrap_or(f32::NAN)
            };
            let (qa, qb) = (f(0), f(1));
            let data = raw
                .iter()
                .flat_map(|&v| {
                    let d = if v == 0 {
                        f32::NAN
                    } else {
                        qa / (v as f32 - qb)
                    };
                    d.to_le_bytes()
                })
                .collect();
            return Ok(Image {
                header,
                height,
                width,
                encoding: encoding::DEPTH32F.into(),
                is_bigendian: 0,
                step: width * 4,
                data,
            });
        }
        Ok(Image {
            header,
            height,
            width,
            encoding: encoding::MONO16_DEPTH.into(),
            is_bigendian: 0,
            step: width * 2,
            data: raw.iter().flat_map(|v| v.to_le_bytes()).collect(),
        })
    }
}

impl Cdr for CompressedImage {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.string(&self.format);
        w.bytes(&self.data);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(CompressedImage {
            header: Header::read_cdr(r)?,
            format: r.string("format")?,
            data: r.bytes("data")?.to_vec(),
        })
    }
}

impl RosMessage for CompressedImage {
    const TYPE: &'static str = "sensor_msgs/msg/CompressedImage";
}

/// sensor_msgs/RegionOfInterest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RegionOfInterest {
    /// Leftmost pixel.
    pub x_offset: u32,
    /// Topmost pixel.
    pub y_offset: u32,
    /// Rows.
    pub height: u32,
    /// Columns.
    pub width: u32,
    /// Whether the ROI is to be rectified.
    pub do_rectify: bool,
}

impl Cdr for RegionOfInterest {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.u32(self.x_offset);
        w.u32(self.y_offset);
        w.u32(self.height);
        w.u32(self.width);
        w.bool(self.do_rectify);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(RegionOfInterest {
            x_offset: r.u32("roi.x_offset")?,
            y_offset: r.u32("roi.y_offset")?,
            height: r.u32("roi.height")?,
            width: r.u32("roi.width")?,
            do_rectify: r.bool("roi.do_rectify")?,
        })
    }
}

/// sensor_msgs/CameraInfo: calibration of a pinhole camera.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfo {
    /// Stamp and optical frame.
    pub header: Header,
    /// Rows of the calibrated image.
    pub height: u32,
    /// Columns of the calibrated image.
    pub width: u32,
    /// Distortion model, e.g. "plumb_bob".
    pub distortion_model: String,
    /// Distortion parameters.
    pub d: Vec<f64>,
    /// Intrinsic matrix K, row-major 3x3.
    pub k: [f64; 9],
    /// Rectification matrix R, row-major 3x3.
    pub r: [f64; 9],
    /// Projection matrix P, row-major 3x4.
    pub p: [f64; 12],
    /// Horizontal binning.
    pub binning_x: u32,
    /// Vertical binning.
    pub binning_y: u32,
    /// Region of interest.
    pub roi: RegionOfInterest,
}

impl Cdr for CameraInfo {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64_seq(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        self.roi.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(CameraInfo {
            header: Header::read_cdr(r)?,
            height: r.u32("height")?,
            width: r.u32("width")?,
            distortion_model: r.string("distortion_model")?,
            d: r.f64_seq("d")?,
            k: r.f64_array::<9>("k")?,
            r: r.f64_array::<9>("r")?,
            p: r.f64_array::<12>("p")?,
            binning_x: r.u32("binning_x")?,
            binning_y: r.u32("binning_y")?,
            roi: RegionOfInterest::read_cdr(r)?,
        })
    }
}

impl RosMessage for CameraInfo {
    const TYPE: &'static str = "sensor_msgs/msg/CameraInfo";
}

/// sensor_msgs/PointField: one field of a [`PointCloud2`] point.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct PointField {
    /// Field name, e.g. "x" or "rgb".
    pub name: String,
    /// Byte offset in the point.
    pub offset: u32,
    /// One of the [`point_field`] datatype codes.
    pub datatype: u8,
    /// Elements in the field.
    pub count: u32,
}

/// The datatype codes of sensor_msgs/PointField.
pub mod point_field {
    /// int8
    pub const INT8: u8 = 1;
    /// uint8
    pub const UINT8: u8 = 2;
    /// int16
    pub const INT16: u8 = 3;
    /// uint16
    pub const UINT16: u8 = 4;
    /// int32
    pub const INT32: u8 = 5;
    /// uint32
    pub const UINT32: u8 = 6;
    /// float32
    pub const FLOAT32: u8 = 7;
    /// float64
    pub const FLOAT64: u8 = 8;
}

impl Cdr for PointField {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.string(&self.name);
        w.u32(self.offset);
        w.u8(self.datatype);
        w.u32(self.count);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(PointField {
            name: r.string("fields.name")?,
            offset: r.u32("fields.offset")?,
            datatype: r.u8("fields.datatype")?,
            count: r.u32("fields.count")?,
        })
    }
}

/// sensor_msgs/PointCloud2: points as rows of `point_step` bytes.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud2 {
    /// Stamp and frame of the points.
    pub header: Header,
    /// Rows (1 for an unordered cloud).
    pub height: u32,
    /// Points per row.
    pub width: u32,
    /// The layout of one point.
    pub fields: Vec<PointField>,
    /// Multi-byte fields are big endian.
    pub is_bigendian: bool,
    /// Bytes per point.
    pub point_step: u32,
    /// Bytes per row.
    pub row_step: u32,
    /// The points.
    pub data: Vec<u8>,
    /// No invalid (NaN) points.
    pub is_dense: bool,
}

impl PointCloud2 {
    /// An unordered cloud of `x, y, z` (float32) and, when given, `rgb`
    /// (the PCL convention: a float32 field holding 0x00RRGGBB), 16 bytes per point.
    pub fn from_points(
        header: Header,
        points: &[[f32; 3]],
        colors: Option<&[[u8; 3]]>,
    ) -> PointCloud2 {
        let f = |name: &str, offset: u32| PointField {
            name: name.into(),
            offset,
            datatype: point_field::FLOAT32,
            count: 1,
        };
        let mut fields = vec![f("x", 0), f("y", 4), f("z", 8)];
        if colors.is_some() {
            fields.push(f("rgb", 12));
        }
        let mut data = Vec::with_capacity(points.len() * 16);
        for (i, p) in points.iter().enumerate() {
            for c in p {
                data.extend_from_slice(&c.to_le_bytes());
            }
            let rgb = colors
                .and_then(|c| c.get(i))
                .map(|c| u32::from_le_bytes([c[2], c[1], c[0], 0]))
                .unwrap_or(0);
            data.extend_from_slice(&rgb.to_le_bytes());
        }
        PointCloud2 {
            header,
            height: 1,
            width: points.len() as u32,
            fields,
            is_bigendian: false,
            point_step: 16,
            row_step: 16 * points.len() as u32,
            data,
            is_dense: points.iter().all(|p| p.iter().all(|c| c.is_finite())),
        }
    }
}

impl Cdr for PointCloud2 {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.u32(self.height);
        w.u32(self.width);
        w.seq_len(self.fields.len());
        for f in &self.fields {
            f.write_cdr(w);
        }
        w.bool(self.is_bigendian);
        w.u32(self.point_step);
        w.u32(self.row_step);
        w.bytes(&self.data);
        w.bool(self.is_dense);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read_cdr(r)?;
        let height = r.u32("height")?;
        let width = r.u32("width")?;
        let n = r.seq_len("fields", 13)?;
        let fields = (0..n)
            .map(|_| PointField::read_cdr(r))
            .collect::<Result<_, _>>()?;
        Ok(PointCloud2 {
            header,
            height,
            width,
            fields,
            is_bigendian: r.bool("is_bigendian")?,
            point_step: r.u32("point_step")?,
            row_step: r.u32("row_step")?,
            data: r.bytes("data")?.to_vec(),
            is_dense: r.bool("is_dense")?,
        })
    }
}

impl RosMessage for PointCloud2 {
    const TYPE: &'static str = "sensor_msgs/msg/PointCloud2";
}

// ---------------------------------------------------------------------------
// sensor_msgs/JointState, std_msgs/String (mission logs)

/// sensor_msgs/JointState: named joints' positions, velocities and efforts
/// (either of the last two may be empty).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    /// Stamp and frame.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// rad or m.
    pub position: Vec<f64>,
    /// rad/s or m/s.
    pub velocity: Vec<f64>,
    /// N m or N.
    pub effort: Vec<f64>,
}

impl Cdr for JointState {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.seq_len(self.name.len());
        for n in &self.name {
            w.string(n);
        }
        w.f64_seq(&self.position);
        w.f64_seq(&self.velocity);
        w.f64_seq(&self.effort);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read_cdr(r)?;
        let n = r.seq_len("name", 4)?;
        let mut name = Vec::with_capacity(n);
        for _ in 0..n {
            name.push(r.string("name")?);
        }
        Ok(JointState {
            header,
            name,
            position: r.f64_seq("position")?,
            velocity: r.f64_seq("velocity")?,
            effort: r.f64_seq("effort")?,
        })
    }
}

impl RosMessage for JointState {
    const TYPE: &'static str = "sensor_msgs/msg/JointState";
}

/// std_msgs/String.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct StringMsg {
    /// The text.
    pub data: String,
}

impl Cdr for StringMsg {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.string(&self.data);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(StringMsg {
            data: r.string("data")?,
        })
    }
}

impl RosMessage for StringMsg {
    const TYPE: &'static str = "std_msgs/msg/String";
}

// ---------------------------------------------------------------------------
// vision_msgs (4.x, ROS 2 Humble and later)

/// vision_msgs/Point2D.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Point2D {
    /// x (pixels for image boxes).
    pub x: f64,
    /// y (pixels for image boxes).
    pub y: f64,
}

/// vision_msgs/Pose2D.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose2D {
    /// Position.
    pub position: Point2D,
    /// Rotation (rad).
    pub theta: f64,
}

/// vision_msgs/BoundingBox2D: centre pose and size.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BoundingBox2D {
    /// Centre of the box.
    pub center: Pose2D,
    /// Width.
    pub size_x: f64,
    /// Height.
    pub size_y: f64,
}

impl Cdr for BoundingBox2D {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.f64_array(&[
            self.center.position.x,
            self.center.position.y,
            self.center.theta,
            self.size_x,
            self.size_y,
        ]);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let [x, y, theta, size_x, size_y] = r.f64_array::<5>("bbox")?;
        Ok(BoundingBox2D {
            center: Pose2D {
                position: Point2D { x, y },
                theta,
            },
            size_x,
            size_y,
        })
    }
}

/// vision_msgs/ObjectHypothesis: a class and its score.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ObjectHypothesis {
    /// Class identifier.
    pub class_id: String,
    /// Score or probability.
    pub score: f64,
}

/// vision_msgs/ObjectHypothesisWithPose.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ObjectHypothesisWithPose {
    /// Class and score.
    pub hypothesis: ObjectHypothesis,
    /// Pose of the object, if estimated.
    pub pose: PoseWithCovariance,
}

impl Cdr for ObjectHypothesisWithPose {
    fn write_cdr(&self, w: &mut CdrWriter) {
        w.string(&self.hypothesis.class_id);
        w.f64(self.hypothesis.score);
        self.pose.write_cdr(w);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(ObjectHypothesisWithPose {
            hypothesis: ObjectHypothesis {
                class_id: r.string("class_id")?,
                score: r.f64("score")?,
            },
            pose: PoseWithCovariance::read_cdr(r)?,
        })
    }
}

/// vision_msgs/Detection2D: one detection in an image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection2D {
    /// Stamp and image frame.
    pub header: Header,
    /// Class hypotheses.
    pub results: Vec<ObjectHypothesisWithPose>,
    /// The box in pixels.
    pub bbox: BoundingBox2D,
    /// Tracking identifier (may be empty).
    pub id: String,
}

impl Cdr for Detection2D {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.seq_len(self.results.len());
        for h in &self.results {
            h.write_cdr(w);
        }
        self.bbox.write_cdr(w);
        w.string(&self.id);
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read_cdr(r)?;
        let n = r.seq_len("results", 4 + 8 + 56 + 288)?;
        let results = (0..n)
            .map(|_| ObjectHypothesisWithPose::read_cdr(r))
            .collect::<Result<_, _>>()?;
        Ok(Detection2D {
            header,
            results,
            bbox: BoundingBox2D::read_cdr(r)?,
            id: r.string("id")?,
        })
    }
}

/// vision_msgs/Detection2DArray.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection2DArray {
    /// Stamp and image frame.
    pub header: Header,
    /// The detections.
    pub detections: Vec<Detection2D>,
}

impl Cdr for Detection2DArray {
    fn write_cdr(&self, w: &mut CdrWriter) {
        self.header.write_cdr(w);
        w.seq_len(self.detections.len());
        for d in &self.detections {
            d.write_cdr(w);
        }
    }
    fn read_cdr(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        let header = Header::read_cdr(r)?;
        let n = r.seq_len("detections", 8 + 4 + 4 + 40 + 4)?;
        let detections = (0..n)
            .map(|_| Detection2D::read_cdr(r))
            .collect::<Result<_, _>>()?;
        Ok(Detection2DArray { header, detections })
    }
}

impl RosMessage for Detection2DArray {
    const TYPE: &'static str = "vision_msgs/msg/Detection2DArray";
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
