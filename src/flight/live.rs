//! The live camera as the mission's `VisionSource` (issue 24, item 3): the
//! frames of `hardware::live::McapTail` (a recording still being written)
//! through the perception chain of paper section 3 (detector box, cold
//! start, gated ICP; `perception::pipeline::Perceiver`), each frame's
//! measurement and covariance handed to the mission as it lands.
//!
//! Time: an observation's `t` is the mission clock at which its frame
//! landed, the mission clock being the wall time since the source was made
//! (a mission on hardware runs in real time from then); the recorder's
//! stamps order the frames, they are not compared with our clock.
//!
//! Owns: [`LiveVision`]. Does not own tailing (`hardware::live`) or the
//! chain (`perception`).

use std::time::Instant;

use nalgebra::{Isometry3, Matrix6};

use crate::camera::CameraInfo;
use crate::hardware::live::{LiveDepth, McapTail};
use crate::mission::{Observation, VisionSource};
use crate::perception::cloud::DepthImage;
use crate::perception::pipeline::{Perceiver, PipelineError};
use crate::perception::tracker::RgbdFrame;

/// Builds the perceiver once the camera's calibration has landed.
pub type MakePerceiver = Box<dyn FnMut(CameraInfo) -> Result<Perceiver, PipelineError> + Send>;

/// What one landed frame gave.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveMeasurement {
    /// The recorder's stamp (s).
    pub stamp_s: f64,
    /// The tracker's measurement of `camera_from_object`, if any.
    pub measured: Option<(Isometry3<f64>, Matrix6<f64>)>,
}

/// The live camera: a `mission::VisionSource`.
pub struct LiveVision {
    tail: McapTail,
    make: MakePerceiver,
    perceiver: Option<Perceiver>,
    body_from_camera: Isometry3<f64>,
    t0: Instant,
    log: Vec<LiveMeasurement>,
    /// Frames that came before the calibration, or that the chain refused.
    pub skipped: usize,
    /// The last error of the chain, if any.
    pub last_error: Option<String>,
}

impl LiveVision {
    /// The source of `tail`'s frames, through the perceiver `make` builds
    /// for the camera, with the camera mounted at `body_from_camera`.
    pub fn new(
        tail: McapTail,
        make: MakePerceiver,
        body_from_camera: Isometry3<f64>,
    ) -> LiveVision {
        LiveVision {
            tail,
            make,
            perceiver: None,
            body_from_camera,
            t0: Instant::now(),
            log: Vec::new(),
            skipped: 0,
            last_error: None,
        }
    }

    /// Every frame's measurement so far, in the order they landed.
    pub fn measurements(&self) -> &[LiveMeasurement] {
        &self.log
    }

    /// The tail's own counts.
    pub fn tail(&self) -> &McapTail {
        &self.tail
    }

    /// Perceive every frame that has landed; the newest observation.
    fn drain(&mut self) -> Option<Observation> {
        let mut newest = None;
        while let Some(f) = self.tail.try_next() {
            if self.perceiver.is_none() {
                let Some(cam) = self.tail.camera() else {
                    self.skipped += 1;
                    continue;
                };
                match (self.make)(cam) {
                    Ok(p) => self.perceiver = Some(p),
                    Err(e) => {
                        self.last_error = Some(e.to_string());
                        self.skipped += 1;
                        continue;
                    }
                }
            }
            let Some(p) = self.perceiver.as_mut() else {
                continue;
            };
            let depth = match &f.depth {
                LiveDepth::Millimetres(d) => DepthImage::Millimetres(d),
                LiveDepth::Metres(d) => DepthImage::Metres(d),
            };
            let frame = RgbdFrame {
                t: f.stamp_s,
                depth,
                rgb: f.rgb.as_deref(),
                world_from_camera: None,
            };
            let measured = match p.step(&frame) {
                Ok(pc) => pc.output.measured,
                Err(e) => {
                    self.last_error = Some(e.to_string());
                    self.skipped += 1;
                    None
                }
            };
            self.log.push(LiveMeasurement {
                stamp_s: f.stamp_s,
                measured,
            });
            newest = Some(Observation {
                t: f.received.saturating_duration_since(self.t0).as_secs_f64(),
                camera_from_object: measured.map(|m| m.0),
                covariance: measured.map_or(Matrix6::identity(), |m| m.1),
            });
        }
        newest
    }
}

impl VisionSource for LiveVision {
    fn poll_observation(&mut self) -> Option<Observation> {
        self.drain()
    }

    fn body_from_camera(&self) -> Isometry3<f64> {
        self.body_from_camera
    }
}
