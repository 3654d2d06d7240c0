//! vision_msgs 4.x (Point2D, Pose2D, BoundingBox2D, hypotheses,
//! Detection2D and Detection2DArray): values, CDR layout and schema text, one `ros_type!` each. Schema text is
//! in the parent module.

use super::*;

// ---------------------------------------------------------------------------
// vision_msgs (4.x, ROS 2 Humble and later)

ros_type! {
    /// vision_msgs/Point2D.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct Point2D = "vision_msgs/Point2D" {
        /// x (pixels for image boxes).
        pub x: f64 = "float64 x",
        /// y (pixels for image boxes).
        pub y: f64 = "float64 y",
    }
    deps []
}

ros_type! {
    /// vision_msgs/Pose2D.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct Pose2D = "vision_msgs/Pose2D" {
        /// Position.
        pub position: Point2D = "vision_msgs/Point2D position",
        /// Rotation (rad).
        pub theta: f64 = "float64 theta",
    }
    deps ["vision_msgs/Point2D"]
}

ros_type! {
    /// vision_msgs/BoundingBox2D: centre pose and size.
    #[derive(Debug, Clone, Copy, PartialEq, Default)]
    pub struct BoundingBox2D = "vision_msgs/BoundingBox2D" {
        /// Centre of the box.
        pub center: Pose2D = "vision_msgs/Pose2D center",
        /// Width.
        pub size_x: f64 = "float64 size_x",
        /// Height.
        pub size_y: f64 = "float64 size_y",
    }
    deps ["vision_msgs/Pose2D"]
}

ros_type! {
    /// vision_msgs/ObjectHypothesis: a class and its score.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct ObjectHypothesis = "vision_msgs/ObjectHypothesis" {
        /// Class identifier.
        pub class_id: String = "string class_id",
        /// Score or probability.
        pub score: f64 = "float64 score",
    }
    deps []
}

ros_type! {
    /// vision_msgs/ObjectHypothesisWithPose.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct ObjectHypothesisWithPose = "vision_msgs/ObjectHypothesisWithPose" {
        /// Class and score.
        pub hypothesis: ObjectHypothesis = "ObjectHypothesis hypothesis",
        /// Pose of the object, if estimated.
        pub pose: PoseWithCovariance = "geometry_msgs/PoseWithCovariance pose",
    }
    deps ["vision_msgs/ObjectHypothesis", "geometry_msgs/PoseWithCovariance"]
}

ros_type! {
    /// vision_msgs/Detection2D: one detection in an image.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct Detection2D = "vision_msgs/Detection2D" {
        /// Stamp and image frame.
        pub header: Header = "std_msgs/Header header",
        /// Class hypotheses.
        pub results: Vec<ObjectHypothesisWithPose> = "ObjectHypothesisWithPose[] results",
        /// The box in pixels.
        pub bbox: BoundingBox2D = "BoundingBox2D bbox",
        /// Tracking identifier (may be empty).
        pub id: String = "string id",
    }
    deps ["std_msgs/Header", "vision_msgs/ObjectHypothesisWithPose", "vision_msgs/BoundingBox2D"]
}

ros_type! {
    /// vision_msgs/Detection2DArray.
    #[derive(Debug, Clone, PartialEq, Default)]
    pub struct Detection2DArray = "vision_msgs/Detection2DArray" {
        /// Stamp and image frame.
        pub header: Header = "std_msgs/Header header",
        /// The detections.
        pub detections: Vec<Detection2D> = "Detection2D[] detections",
    }
    deps ["std_msgs/Header", "vision_msgs/Detection2D"]
}

impl RosMessage for Detection2DArray {
    const TYPE: &'static str = "vision_msgs/msg/Detection2DArray";
}
