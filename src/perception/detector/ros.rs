//! Detections as ROS 2 messages: [`to_detection2d_array`] turns the boxes of
//! one image into a vision_msgs/Detection2DArray (the 4.x layout of ROS 2
//! Humble and later, `recording::msgs`), and [`detect_bag`] runs a
//! [`Detector`] over every image message of a recording and writes one
//! array per image into a new recording.
//!
//! Owns the mapping between [`Detection`] and the message fields only:
//! - `bbox.center.position` is the box centre and `size_x`, `size_y` its
//!   width and height, in pixels of the original image (the image spans
//!   `[0, width] x [0, height]`, as the detector's `[x1, y1, x2, y2]`);
//!   `theta` is 0 (axis-aligned boxes);
//! - one hypothesis per detection: `class_id` is the model's class name
//!   (`ModelSpec::class_name`: `class<N>` for an unnamed class), `score` the
//!   detector's score; the pose is left at its default (no 3-D estimate);
//! - both headers are the image's (stamp and optical frame), and the array
//!   is logged at the image message's log time; `id` is empty (no tracking).
//!
//! The conversion is pure; [`detect_bag`] touches files only through
//! `recording::Bag` (read) and `recording::BagWriter` (atomic write: a
//! temporary file, fsync, rename).

use std::collections::BTreeMap;
use std::path::Path;

use super::{Detection, Detector, DetectorError, StepTimes};
use crate::recording::msgs::{
    BoundingBox2D, CompressedImage, Detection2D, Detection2DArray, Header, Image, ObjectHypothesis,
    ObjectHypothesisWithPose, Point2D, Pose2D, PoseWithCovariance, RosMessage,
};
use crate::recording::{Bag, BagWriter, WriteOptions};

/// The topic `aerograsp detect --bag` writes by default.
pub const DETECTIONS_TOPIC: &str = "/detections";

/// The message of one image's detections; `class_name` names a class id.
pub fn to_detection2d_array(
    header: &Header,
    detections: &[Detection],
    class_name: &dyn Fn(usize) -> String,
) -> Detection2DArray {
    Detection2DArray {
        header: header.clone(),
        detections: detections
            .iter()
            .map(|d| {
                let [x1, y1, x2, y2] = d.bbox.map(f64::from);
                Detection2D {
                    header: header.clone(),
                    results: vec![ObjectHypothesisWithPose {
                        hypothesis: ObjectHypothesis {
                            class_id: class_name(d.class_id),
                            score: f64::from(d.score),
                        },
                        pose: PoseWithCovariance::default(),
                    }],
                    bbox: BoundingBox2D {
                        center: Pose2D {
                            position: Point2D {
                                x: (x1 + x2) / 2.0,
                                y: (y1 + y2) / 2.0,
                            },
                            theta: 0.0,
                        },
                        size_x: x2 - x1,
                        size_y: y2 - y1,
                    },
                    id: String::new(),
                }
            })
            .collect(),
    }
}

/// `[x1, y1, x2, y2]` of a message box (the inverse of the mapping above,
/// ignoring `theta`).
pub fn corners(b: &BoundingBox2D) -> [f64; 4] {
    let (cx, cy) = (b.center.position.x, b.center.position.y);
    [
        cx - b.size_x / 2.0,
        cy - b.size_y / 2.0,
        cx + b.size_x / 2.0,
        cy + b.size_y / 2.0,
    ]
}

/// What [`detect_bag`] did.
#[derive(Debug, Clone, Default)]
pub struct BagDetectSummary {
    /// Image messages read (and arrays written).
    pub images: usize,
    /// Detections written, over all images.
    pub detections: usize,
    /// Size of the written file.
    pub bytes: u64,
    /// The step times of every image, in order.
    pub times: Vec<StepTimes>,
    /// The input's truncation warning, if any (`Bag::warning`).
    pub warning: Option<String>,
}

fn image_err(
    bag: &Path,
    topic: &str,
    index: usize,
    problem: impl std::fmt::Display,
) -> DetectorError {
    DetectorError::Dataset {
        path: bag.to_path_buf(),
        problem: format!("topic {topic}, image {index}: {problem}"),
    }
}

/// Run `detector` on every image message of `image_topic` in the recording
/// `input` (sensor_msgs/Image rgb8 or bgr8, or sensor_msgs/CompressedImage
/// JPEG/PNG) and write one Detection2DArray per image on `out_topic` of a new
/// recording `out` (written atomically; nothing is left at `out` on error).
/// `progress(done, total)` is called after each image.
pub fn detect_bag(
    detector: &mut dyn Detector,
    class_name: &dyn Fn(usize) -> String,
    input: &Path,
    image_topic: &str,
    out: &Path,
    out_topic: &str,
    progress: &dyn Fn(usize, usize),
) -> Result<BagDetectSummary, DetectorError> {
    let bag = Bag::open(input)?;
    let ty = bag.ros2_type(image_topic)?;
    // Headers and RGB frames, decoded lazily one at a time.
    let total = bag.raw(image_topic)?.count();
    let mut writer = BagWriter::create(out, WriteOptions::default())?;
    let topic = writer.add_topic::<Detection2DArray>(out_topic, &BTreeMap::new())?;
    let mut summary = BagDetectSummary {
        warning: bag.warning().map(str::to_string),
        ..Default::default()
    };
    let mut one = |index: usize,
                   log_time: u64,
                   header: Header,
                   rgb: image::RgbImage|
     -> Result<(), DetectorError> {
        let (dets, t) = detector.detect(&rgb)?;
        let msg = to_detection2d_array(&header, &dets, class_name);
        writer.write(topic, log_time, &msg)?;
        summary.images += 1;
        summary.detections += dets.len();
        summary.times.push(t);
        progress(index + 1, total);
        Ok(())
    };
    if ty == Image::TYPE {
        for (i, m) in bag.read::<Image>(image_topic)?.enumerate() {
            let m = m?;
            let px = m
                .msg
                .rgb8()
                .map_err(|e| image_err(input, image_topic, i, e))?;
            let flat: Vec<u8> = px.into_iter().flatten().collect();
            let rgb = image::RgbImage::from_raw(m.msg.width, m.msg.height, flat)
                .filter(|im| im.width() > 0 && im.height() > 0)
                .ok_or_else(|| image_err(input, image_topic, i, "empty image"))?;
            one(i, m.log_time, m.msg.header, rgb)?;
        }
    } else if ty == CompressedImage::TYPE {
        for (i, m) in bag.read::<CompressedImage>(image_topic)?.enumerate() {
            let m = m?;
            let rgb = image::load_from_memory(&m.msg.data)
                .map_err(|e| image_err(input, image_topic, i, e.to_string().replace('\n', " ")))?
                .into_rgb8();
            one(i, m.log_time, m.msg.header, rgb)?;
        }
    } else {
        return Err(DetectorError::Dataset {
            path: input.to_path_buf(),
            problem: format!(
                "topic {image_topic} has type {ty}, expected {} or {}",
                Image::TYPE,
                CompressedImage::TYPE
            ),
        });
    }
    summary.bytes = writer.finish()?.bytes;
    Ok(summary)
}
