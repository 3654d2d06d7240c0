//! The other sensor_msgs of our recordings (RegionOfInterest, CameraInfo,
//! PointField, PointCloud2, JointState) and std_msgs/String: values and CDR
//! layout.

use super::*;

ros_type! {
    /// sensor_msgs/RegionOfInterest.
    #[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
    pub struct RegionOfInterest = "sensor_msgs/RegionOfInterest" {
        /// Leftmost pixel.
        pub x_offset: u32 = "uint32 x_offset",
        /// Topmost pixel.
        pub y_offset: u32 = "uint32 y_offset",
        /// Rows.
        pub height: u32 = "uint32 height",
        /// Columns.
        pub width: u32 = "uint32 width",
        /// Whether the ROI is to be rectified.
        pub do_rectify: bool = "bool do_rectify",
    }
    deps []
}

ros_type! {
    /// sensor_msgs/CameraInfo: calibration of a pinhole camera.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct CameraInfo = "sensor_msgs/CameraInfo" {
        /// Stamp and optical frame.
        pub header: Header = "std_msgs/Header header",
        /// Rows of the calibrated image.
        pub height: u32 = "uint32 height",
        /// Columns of the calibrated image.
        pub width: u32 = "uint32 width",
        /// Distortion model, e.g. "plumb_bob".
        pub distortion_model: String = "string distortion_model",
        /// Distortion parameters.
        pub d: Vec<f64> = "float64[] d",
        /// Intrinsic matrix K, row-major 3x3.
        pub k: [f64; 9] = "float64[9]  k",
        /// Rectification matrix R, row-major 3x3.
        pub r: [f64; 9] = "float64[9]  r",
        /// Projection matrix P, row-major 3x4.
        pub p: [f64; 12] = "float64[12] p",
        /// Horizontal binning.
        pub binning_x: u32 = "uint32 binning_x",
        /// Vertical binning.
        pub binning_y: u32 = "uint32 binning_y",
        /// Region of interest.
        pub roi: RegionOfInterest = "RegionOfInterest roi",
    }
    deps ["std_msgs/Header", "sensor_msgs/RegionOfInterest"]
}

impl RosMessage for CameraInfo {
    const TYPE: &'static str = "sensor_msgs/msg/CameraInfo";
}

impl CameraInfo {
    /// The camera model of this calibration, and the distortion
    /// coefficients it leaves out: plumb_bob's `[k1, k2, p1, p2, k3]` and
    /// rational_polynomial's `[k1, k2, p1, p2, k3, k4, k5, k6]` are the
    /// model's; any other model's coefficients mean something else and none
    /// is applied.
    pub fn camera(&self) -> (crate::camera::CameraInfo, &[f64]) {
        let m = self;
        let mut c =
            crate::camera::CameraInfo::pinhole(m.width, m.height, m.k[0], m.k[4], m.k[2], m.k[5]);
        let known = match m.distortion_model.as_str() {
            "" | "plumb_bob" => 5,
            "rational_polynomial" => 8,
            _ => 0,
        };
        let n = known.min(m.d.len());
        c.distortion[..n].copy_from_slice(&m.d[..n]);
        (c, &m.d[n..])
    }
}

ros_type! {
    /// sensor_msgs/PointField: one field of a [`PointCloud2`] point.
    #[derive(Debug, Clone, PartialEq, Eq, Default)]
    pub struct PointField = "sensor_msgs/PointField" [
        "uint8 INT8    = 1",
        "uint8 UINT8   = 2",
        "uint8 INT16   = 3",
        "uint8 UINT16  = 4",
        "uint8 INT32   = 5",
        "uint8 UINT32  = 6",
        "uint8 FLOAT32 = 7",
        "uint8 FLOAT64 = 8",
    ] {
        /// Field name, e.g. "x" or "rgb".
        pub name: String = "string name",
        /// Byte offset in the point.
        pub offset: u32 = "uint32 offset",
        /// One of the [`point_field`] datatype codes.
        pub datatype: u8 = "uint8  datatype",
        /// Elements in the field.
        pub count: u32 = "uint32 count",
    }
    deps []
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

ros_type! {
    /// sensor_msgs/PointCloud2: points as rows of `point_step` bytes.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct PointCloud2 = "sensor_msgs/PointCloud2" {
        /// Stamp and frame of the points.
        pub header: Header = "std_msgs/Header header",
        /// Rows (1 for an unordered cloud).
        pub height: u32 = "uint32 height",
        /// Points per row.
        pub width: u32 = "uint32 width",
        /// The layout of one point.
        pub fields: Vec<PointField> = "PointField[] fields",
        /// Multi-byte fields are big endian.
        pub is_bigendian: bool = "bool    is_bigendian",
        /// Bytes per point.
        pub point_step: u32 = "uint32  point_step",
        /// Bytes per row.
        pub row_step: u32 = "uint32  row_step",
        /// The points.
        pub data: Vec<u8> = "uint8[] data",
        /// No invalid (NaN) points.
        pub is_dense: bool = "bool is_dense",
    }
    deps ["std_msgs/Header", "sensor_msgs/PointField"]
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

impl RosMessage for PointCloud2 {
    const TYPE: &'static str = "sensor_msgs/msg/PointCloud2";
}

// ---------------------------------------------------------------------------
// sensor_msgs/JointState, std_msgs/String (mission logs)

ros_type! {
    /// sensor_msgs/JointState: named joints' positions, velocities and efforts
    /// (either of the last two may be empty).
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct JointState = "sensor_msgs/JointState" {
        /// Stamp and frame.
        pub header: Header = "std_msgs/Header header",
        /// Joint names.
        pub name: Vec<String> = "string[] name",
        /// rad or m.
        pub position: Vec<f64> = "float64[] position",
        /// rad/s or m/s.
        pub velocity: Vec<f64> = "float64[] velocity",
        /// N m or N.
        pub effort: Vec<f64> = "float64[] effort",
    }
    deps ["std_msgs/Header"]
}

impl RosMessage for JointState {
    const TYPE: &'static str = "sensor_msgs/msg/JointState";
}

ros_type! {
    /// std_msgs/String.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct StringMsg = "std_msgs/String" {
        /// The text.
        pub data: String = "string data",
    }
    deps []
}

impl RosMessage for StringMsg {
    const TYPE: &'static str = "std_msgs/msg/String";
}
