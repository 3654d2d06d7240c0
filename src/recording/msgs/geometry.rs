//! geometry_msgs (orientation, poses, twists, transforms), tf2_msgs/TFMessage
//! and nav_msgs/Odometry: their values, CDR layout and conversions to
//! nalgebra. Schema text is in the parent module.

use super::*;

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
