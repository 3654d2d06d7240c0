//! vision_msgs 4.x (Point2D, Pose2D, BoundingBox2D, hypotheses,
//! Detection2D and Detection2DArray): values and CDR layout. Schema text is
//! in the parent module.

use super::*;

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
