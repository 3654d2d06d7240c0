//! geometry_msgs (orientation, poses, twists, transforms), tf2_msgs/TFMessage
//! and nav_msgs/Odometry: their values, CDR layout and conversions to
//! nalgebra.

use super::*;

ros_type! {
    /// geometry_msgs/Quaternion, (x, y, z, w); the default is the identity.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct Quaternion = "geometry_msgs/Quaternion" {
        /// x
        pub x: f64 = "float64 x 0",
        /// y
        pub y: f64 = "float64 y 0",
        /// z
        pub z: f64 = "float64 z 0",
        /// w
        pub w: f64 = "float64 w 1",
    }
    deps []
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

ros_type! {
    /// geometry_msgs/Pose: position and orientation.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct Pose = "geometry_msgs/Pose" {
        /// Position.
        pub position: Point = "Point position",
        /// Orientation.
        pub orientation: Quaternion = "Quaternion orientation",
    }
    deps ["geometry_msgs/Point", "geometry_msgs/Quaternion"]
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

ros_type! {
    /// geometry_msgs/PoseStamped.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct PoseStamped = "geometry_msgs/PoseStamped" {
        /// Stamp and the frame the pose is expressed in.
        pub header: Header = "std_msgs/Header header",
        /// `header.frame_id`-from-object pose.
        pub pose: Pose = "Pose pose",
    }
    deps ["std_msgs/Header", "geometry_msgs/Pose"]
}

impl RosMessage for PoseStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseStamped";
}

ros_type! {
    /// geometry_msgs/PoseWithCovariance: a pose and its row-major 6x6 covariance
    /// (x, y, z, rotation about X, Y, Z).
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct PoseWithCovariance = "geometry_msgs/PoseWithCovariance" {
        /// The pose.
        pub pose: Pose = "Pose pose",
        /// Row-major 6x6 covariance.
        pub covariance: [f64; 36] = "float64[36] covariance",
    }
    deps ["geometry_msgs/Pose"]
}

impl Default for PoseWithCovariance {
    fn default() -> Self {
        PoseWithCovariance {
            pose: Pose::default(),
            covariance: [0.0; 36],
        }
    }
}

ros_type! {
    /// geometry_msgs/PoseWithCovarianceStamped.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct PoseWithCovarianceStamped = "geometry_msgs/PoseWithCovarianceStamped" {
        /// Stamp and frame.
        pub header: Header = "std_msgs/Header header",
        /// The pose and its covariance.
        pub pose: PoseWithCovariance = "PoseWithCovariance pose",
    }
    deps ["std_msgs/Header", "geometry_msgs/PoseWithCovariance"]
}

impl RosMessage for PoseWithCovarianceStamped {
    const TYPE: &'static str = "geometry_msgs/msg/PoseWithCovarianceStamped";
}

ros_type! {
    /// geometry_msgs/Twist: linear and angular velocity.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct Twist = "geometry_msgs/Twist" {
        /// Linear velocity (m/s).
        pub linear: Vector3 = "Vector3  linear",
        /// Angular velocity (rad/s).
        pub angular: Vector3 = "Vector3  angular",
    }
    deps ["geometry_msgs/Vector3"]
}

ros_type! {
    /// geometry_msgs/TwistWithCovariance.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct TwistWithCovariance = "geometry_msgs/TwistWithCovariance" {
        /// The twist.
        pub twist: Twist = "Twist twist",
        /// Row-major 6x6 covariance.
        pub covariance: [f64; 36] = "float64[36] covariance",
    }
    deps ["geometry_msgs/Twist"]
}

impl Default for TwistWithCovariance {
    fn default() -> Self {
        TwistWithCovariance {
            twist: Twist::default(),
            covariance: [0.0; 36],
        }
    }
}

ros_type! {
    /// geometry_msgs/Transform: `parent_from_child` as translation and rotation.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct Transform = "geometry_msgs/Transform" {
        /// Translation (m).
        pub translation: Vector3 = "Vector3 translation",
        /// Rotation.
        pub rotation: Quaternion = "Quaternion rotation",
    }
    deps ["geometry_msgs/Vector3", "geometry_msgs/Quaternion"]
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

ros_type! {
    /// geometry_msgs/TransformStamped: `header.frame_id`-from-`child_frame_id`.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct TransformStamped = "geometry_msgs/TransformStamped" {
        /// Stamp and parent frame.
        pub header: Header = "std_msgs/Header header",
        /// Child frame.
        pub child_frame_id: String = "string child_frame_id",
        /// parent_from_child.
        pub transform: Transform = "Transform transform",
    }
    deps ["std_msgs/Header", "geometry_msgs/Transform"]
}

impl RosMessage for TransformStamped {
    const TYPE: &'static str = "geometry_msgs/msg/TransformStamped";
}

// ---------------------------------------------------------------------------
// tf2_msgs, nav_msgs

ros_type! {
    /// tf2_msgs/TFMessage: a batch of transforms (/tf, /tf_static).
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct TfMessage = "tf2_msgs/TFMessage" {
        /// The transforms.
        pub transforms: Vec<TransformStamped> = "geometry_msgs/TransformStamped[] transforms",
    }
    deps ["geometry_msgs/TransformStamped"]
}

impl RosMessage for TfMessage {
    const TYPE: &'static str = "tf2_msgs/msg/TFMessage";
}

ros_type! {
    /// nav_msgs/Odometry.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct Odometry = "nav_msgs/Odometry" {
        /// Stamp and the frame of the pose.
        pub header: Header = "std_msgs/Header header",
        /// The frame of the twist.
        pub child_frame_id: String = "string child_frame_id",
        /// The pose in `header.frame_id`.
        pub pose: PoseWithCovariance = "geometry_msgs/PoseWithCovariance pose",
        /// The twist in `child_frame_id`.
        pub twist: TwistWithCovariance = "geometry_msgs/TwistWithCovariance twist",
    }
    deps ["std_msgs/Header", "geometry_msgs/PoseWithCovariance", "geometry_msgs/TwistWithCovariance"]
}

impl RosMessage for Odometry {
    const TYPE: &'static str = "nav_msgs/msg/Odometry";
}
