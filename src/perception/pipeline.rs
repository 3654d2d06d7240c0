//! The per-frame chain from pixels to a pose measurement, with no truth in
//! it: a box that holds the object (a detector's best box of the class, or,
//! with no detector, the mission's prior region projected through the
//! estimated camera pose), the cold start in that box whenever the track
//! needs a seed, and the tracker (crop, gated ICP, filter) on every frame.
//!
//! Owns: choosing the box ([`best_box`], [`prior_box`]), when the detector
//! runs (only while the track needs a seed: a first frame, or after it was
//! lost), and the [`Percept`] of a frame. Does not own: the registration
//! and filter (`tracker`), the network (`detector`), rendering or any true
//! pose (the simulator renders frames and hands them in, as a camera
//! driver does on hardware).
//!
//! A [`Perceiver`] is a function of its inputs alone: the frames (colour,
//! depth, time) and the estimated `world_from_camera` each carries. The
//! same inputs give the same outputs, whatever made the images.

use nalgebra::{Isometry3, Point3, Vector3};

use super::cloud::{CameraInfo, PixelBox};
use super::detector::{Detection, Detector, DetectorError};
use super::tracker::{RgbdFrame, TrackOutput, Tracker, TrackerError};

/// Why a frame could not be perceived.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// The tracker refused the frame (size, time, reference).
    #[error(transparent)]
    Tracker(#[from] TrackerError),
    /// The detector failed on the frame.
    #[error(transparent)]
    Detector(#[from] DetectorError),
    /// The frame has no colour, or colour of the wrong size, for the detector.
    #[error("frame at {t:.3} s: {why}")]
    Frame {
        /// Frame time (s).
        t: f64,
        /// What is wrong.
        why: String,
    },
}

/// Where the object is expected before it is seen: a point in the world
/// (the mission's waypoint target) and how far from it the object may be.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Prior {
    /// The expected object centre (world).
    pub world_point: Point3<f64>,
    /// Radius of the region it is in (m): the prior's uncertainty plus the
    /// object's own radius.
    pub radius_m: f64,
}

/// What gives the box a cold start searches.
pub enum Seeding {
    /// A detector and the class that is the object (`None`: any class).
    Detector {
        /// The network.
        detector: Box<dyn Detector>,
        /// The object's class id.
        class: Option<usize>,
    },
    /// No detector: the prior region projected through the frame's
    /// estimated `world_from_camera`.
    Prior(Prior),
}

/// Where a frame's box came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BoxSource {
    /// The detector's best box of the class.
    Detector,
    /// The prior region's projection.
    Prior,
}

/// The result of one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Percept {
    /// The tracker's output (its `measured` is this frame's measurement).
    pub output: TrackOutput,
    /// The box handed to the tracker, if any, and where it came from.
    pub hint: Option<(PixelBox, BoxSource)>,
    /// Whether the detector ran on this frame and found nothing.
    pub detector_missed: bool,
    /// Seconds in the detector.
    pub detect_s: f64,
}

/// The detector's best-scoring box of `class` (any class when `None`).
pub fn best_box(detections: &[Detection], class: Option<usize>) -> Option<PixelBox> {
    detections
        .iter()
        .filter(|d| class.is_none_or(|c| d.class_id == c))
        .max_by(|x, y| x.score.total_cmp(&y.score))
        .map(|d| PixelBox {
            u_min: d.bbox[0] as f64,
            v_min: d.bbox[1] as f64,
            u_max: d.bbox[2] as f64,
            v_max: d.bbox[3] as f64,
        })
}

/// The pixel box of the cube of half-size `prior.radius_m` about the prior
/// point, seen from `world_from_camera` and clipped to the image; `None`
/// when the point is behind the camera (or nearer than the cube) or the box
/// misses the image.
pub fn prior_box(
    prior: &Prior,
    world_from_camera: &Isometry3<f64>,
    camera: &CameraInfo,
) -> Option<PixelBox> {
    let c = world_from_camera.inverse() * prior.world_point;
    let r = prior.radius_m;
    if c.z - r < 0.05 {
        return None;
    }
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for k in 0..8 {
        let s = |bit: usize| if k & bit == 0 { -r } else { r };
        let p = c.coords + Vector3::new(s(1), s(2), s(4));
        let (u, v) = camera.project(&p)?;
        u0 = u0.min(u);
        v0 = v0.min(v);
        u1 = u1.max(u);
        v1 = v1.max(v);
    }
    let (w, h) = (camera.width as f64 - 1.0, camera.height as f64 - 1.0);
    let b = PixelBox {
        u_min: u0.max(0.0),
        v_min: v0.max(0.0),
        u_max: u1.min(w),
        v_max: v1.min(h),
    };
    (b.u_min < b.u_max && b.v_min < b.v_max).then_some(b)
}

/// A frame's seed box and where it came from, whether the detector ran and
/// found nothing, and its seconds.
type SeedBox = (Option<(PixelBox, BoxSource)>, bool, f64);

/// One object's perception: the tracker and what seeds it.
pub struct Perceiver {
    tracker: Tracker,
    seeding: Seeding,
    /// The model's centre (object frame) and radius about it.
    centre: Point3<f64>,
    radius: f64,
    /// Where the object was last tracked (world centre, time), for the
    /// box of a re-acquisition without a detector.
    last_seen: Option<(Point3<f64>, f64)>,
}

/// How fast a lost object may have moved from where it was last tracked
/// (m/s), for the re-acquisition box without a detector.
const LOST_SPEED: f64 = 0.5;

impl Perceiver {
    /// A perceiver of the tracker's object, seeded by `seeding`.
    pub fn new(tracker: Tracker, seeding: Seeding) -> Perceiver {
        let c = tracker.box_corners();
        let centre = Point3::from((c[0] + c[7]) / 2.0);
        let radius = (c[7] - c[0]).norm() / 2.0;
        Perceiver {
            tracker,
            seeding,
            centre,
            radius,
            last_seen: None,
        }
    }

    /// The tracker.
    pub fn tracker(&self) -> &Tracker {
        &self.tracker
    }

    /// Whether the next frame's colour image is read: only by the detector,
    /// which runs only while the track needs a seed (the tracker reads
    /// depth alone). A camera that can skip colour may then skip it.
    pub fn wants_colour(&self) -> bool {
        matches!(self.seeding, Seeding::Detector { .. }) && self.tracker.needs_init()
    }

    /// The box a cold start searches this frame, if any: the detector's
    /// best box, or the prior region (about where the object was last
    /// tracked, once it was, grown by [`LOST_SPEED`] since). A cold start
    /// that fits poorly (a small or border-cut view) seeds nothing; the
    /// next frame tries again (`ColdStartParams::min_fitness`).
    fn seed_box(&mut self, frame: &RgbdFrame) -> Result<SeedBox, PipelineError> {
        let cam = *self.tracker.camera();
        let mut missed = false;
        let mut secs = 0.0;
        let hint = match &mut self.seeding {
            Seeding::Detector { detector, class } => {
                let t0 = std::time::Instant::now();
                let rgb = frame.rgb.ok_or_else(|| PipelineError::Frame {
                    t: frame.t,
                    why: "no colour image for the detector".into(),
                })?;
                let img = image::RgbImage::from_raw(cam.width, cam.height, rgb.to_vec())
                    .ok_or_else(|| PipelineError::Frame {
                        t: frame.t,
                        why: format!(
                            "colour image of {} bytes, not {}x{} rgb8",
                            rgb.len(),
                            cam.width,
                            cam.height
                        ),
                    })?;
                let (dets, _) = detector.detect(&img)?;
                let b = best_box(&dets, *class);
                missed = b.is_none();
                secs = t0.elapsed().as_secs_f64();
                b.map(|b| (b, BoxSource::Detector))
            }
            Seeding::Prior(prior) => {
                let last = self.last_seen.map(|(p, t)| Prior {
                    world_point: p,
                    radius_m: (self.radius + LOST_SPEED * (frame.t - t).max(0.0))
                        .min(prior.radius_m),
                });
                // Where it was last tracked, else (never tracked, or that
                // region out of view) the prior region.
                frame.world_from_camera.and_then(|wc| {
                    last.and_then(|l| prior_box(&l, &wc, &cam))
                        .or_else(|| prior_box(prior, &wc, &cam))
                        .map(|b| (b, BoxSource::Prior))
                })
            }
        };
        Ok((hint, missed, secs))
    }

    /// Perceive one frame. The detector (or the prior) gives a box only
    /// while the track needs a seed; while it is Tracking or Coasting the
    /// filter's prediction places the crop, as in paper section 3.
    pub fn step(&mut self, frame: &RgbdFrame) -> Result<Percept, PipelineError> {
        let (hint, detector_missed, detect_s) = if self.tracker.needs_init() {
            self.seed_box(frame)?
        } else {
            (None, false, 0.0)
        };
        let output = self.tracker.step(frame, hint.map(|h| h.0))?;
        if let (Some(e), Some(wc)) = (output.estimate, frame.world_from_camera) {
            if output.measured.is_some() {
                self.last_seen = Some((wc * e * self.centre, frame.t));
            }
        }
        Ok(Percept {
            output,
            hint,
            detector_missed,
            detect_s,
        })
    }
}
