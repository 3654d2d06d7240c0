//! The other sensor_msgs of our recordings (RegionOfInterest, CameraInfo,
//! PointField, PointCloud2, JointState) and std_msgs/String: values and CDR
//! layout. Schema text is in the parent module.

use super::*;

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
