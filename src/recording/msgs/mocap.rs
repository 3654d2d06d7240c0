//! mocap4r2_msgs (the MOCAP4ROS2 drivers' output, as released for Humble
//! and later): `RigidBodies`, one message per capture frame with every
//! tracked rigid body's pose by name. Only the layout: which body is
//! which is the caller's choice.

use super::*;

ros_type! {
    /// mocap4r2_msgs/Marker: one marker of a rigid body.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct MocapMarker = "mocap4r2_msgs/Marker" [
        "int8 USE_NAME=0",
        "int8 USE_INDEX=1",
        "int8 USE_BOTH=2",
    ] {
        /// How the marker is identified (`USE_NAME` 0, `USE_INDEX` 1, `USE_BOTH` 2).
        pub id_type: i8 = "int8 id_type",
        /// Its index.
        pub marker_index: i32 = "int32 marker_index",
        /// Its name.
        pub marker_name: String = "string marker_name",
        /// Its position.
        pub translation: Point = "geometry_msgs/Point translation",
    }
    deps ["geometry_msgs/Point"]
}

ros_type! {
    /// mocap4r2_msgs/RigidBody: a named body, its markers and its pose.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct RigidBody = "mocap4r2_msgs/RigidBody" {
        /// The body's name in the capture software.
        pub rigid_body_name: String = "string rigid_body_name",
        /// Its markers.
        pub markers: Vec<MocapMarker> = "mocap4r2_msgs/Marker[] markers",
        /// Its pose in the header's frame.
        pub pose: Pose = "geometry_msgs/Pose pose",
    }
    deps ["mocap4r2_msgs/Marker", "geometry_msgs/Pose"]
}

ros_type! {
    /// mocap4r2_msgs/RigidBodies: every rigid body of one capture frame.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct RigidBodies = "mocap4r2_msgs/RigidBodies" {
        /// Stamp and the capture's world frame.
        pub header: Header = "std_msgs/Header header",
        /// The capture system's frame counter.
        pub frame_number: u32 = "uint32 frame_number",
        /// The bodies.
        pub rigidbodies: Vec<RigidBody> = "mocap4r2_msgs/RigidBody[] rigidbodies",
    }
    deps ["std_msgs/Header", "mocap4r2_msgs/RigidBody"]
}

impl RosMessage for RigidBodies {
    const TYPE: &'static str = "mocap4r2_msgs/msg/RigidBodies";
}
