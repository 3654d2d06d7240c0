//! The live camera as the mission's `VisionSource` (issue 24, item 3): the
//! frames of `hardware::live::McapTail` (a recording still being written)
//! through the perception chain of paper section 3 (detector box, cold
//! start, gated ICP; `perception::pipeline::Perceiver`), each frame's
//! measurement and covariance handed to the mission as it lands.
//!
//! Time: an observation's `t` is the mission clock at which its frame
//! landed: the wall time since the source was made (a mission on hardware
//! runs in real time from then), or the clock [`LiveVision::poll_at`] is
//! given; the recorder's stamps order the frames, they are not compared
//! with our clock.
//!
//! A camera outruns a busy perceiver: with [`LiveVision::newest_only`] only
//! the newest of the frames that landed since the last poll is perceived
//! and the rest are counted as dropped, so the mission never acts on a
//! backlog (what `fly --camera` does); without it every frame is perceived
//! in order (what a comparison with the finished recording needs).
//!
//! Owns: [`LiveVision`], [`LiveStats`], [`Flight::live_perceiver`]. Does
//! not own tailing (`hardware::live`) or the chain (`perception`).

use std::time::Instant;

use nalgebra::{Isometry3, Matrix6};

use crate::camera::CameraInfo;
use crate::hardware::live::{McapTail, TailStats};
use crate::mission::{Observation, VisionSource};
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
    world_from_body: Option<Isometry3<f64>>,
    newest_only: bool,
    t0: Instant,
    log: Vec<LiveMeasurement>,
    /// Frames that came before the calibration, or that the chain refused.
    pub skipped: usize,
    /// Frames passed over for a newer one (with `newest_only`).
    pub dropped: usize,
    /// The last error of the chain, if any.
    pub last_error: Option<String>,
}

/// What the live camera gave over a run (`fly --camera`'s report).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct LiveStats {
    /// The tail's counts and why it ended, if it has.
    pub tail: TailStats,
    /// Frames perceived.
    pub perceived: usize,
    /// Of those, frames that gave a measurement of the object.
    pub measured: usize,
    /// Frames passed over for a newer one.
    pub dropped: usize,
    /// Frames before the calibration, or refused by the chain.
    pub skipped: usize,
    /// The chain's last error.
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
            world_from_body: None,
            newest_only: false,
            t0: Instant::now(),
            log: Vec::new(),
            skipped: 0,
            dropped: 0,
            last_error: None,
        }
    }

    /// Perceive only the newest frame of those that landed since the last
    /// poll (the others are counted in `dropped`).
    pub fn newest_only(mut self, yes: bool) -> LiveVision {
        self.newest_only = yes;
        self
    }

    /// The newest observation at mission time `now`, the UAV's estimated
    /// pose being `world_from_body` (handed to the chain with each frame:
    /// the tracker's filter then runs in the world frame, and a prior
    /// region is placed in the image). Its `t` is `now`: a frame is
    /// perceived in the tick it lands.
    pub fn poll_at(
        &mut self,
        now: f64,
        world_from_body: Option<Isometry3<f64>>,
    ) -> Option<Observation> {
        self.world_from_body = world_from_body;
        let mut o = self.drain()?;
        o.t = now;
        Some(o)
    }

    /// The run's figures so far.
    pub fn stats(&self) -> LiveStats {
        LiveStats {
            tail: self.tail.stats(),
            perceived: self.log.len(),
            measured: self.log.iter().filter(|m| m.measured.is_some()).count(),
            dropped: self.dropped,
            skipped: self.skipped,
            last_error: self.last_error.clone(),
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
        while let Some(mut f) = self.tail.try_next() {
            if self.newest_only {
                while let Some(g) = self.tail.try_next() {
                    self.dropped += 1;
                    f = g;
                }
            }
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
            let depth = f.depth.as_image();
            let frame = RgbdFrame {
                t: f.stamp_s,
                depth,
                rgb: f.rgb.as_deref(),
                world_from_camera: self.world_from_body.map(|w| w * self.body_from_camera),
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

impl LiveVision {
    /// The dry run's go/no-go line for the camera: watch the frames for up
    /// to `wait_s` (less once the object was measured in a frame, or the
    /// recording ended), perceiving each (a dry run is not paced by the
    /// camera). A go needs the calibration and at least one perceived
    /// frame; whether the object was in view is told, not required (on the
    /// ground it may well not be). Moves nothing.
    pub fn check(mut self, wait_s: f64) -> crate::hardware::Check {
        self.newest_only = false;
        let t0 = Instant::now();
        loop {
            // Ended before the drain: every frame it sent has been drained.
            let ended = self.tail.stats().ended.is_some();
            self.drain();
            let seen = self.log.iter().any(|m| m.measured.is_some());
            if (seen && self.perceiver.is_some()) || ended || t0.elapsed().as_secs_f64() >= wait_s {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
        let s = self.stats();
        let cam = self.tail.camera();
        let waited = t0.elapsed().as_secs_f64();
        let landed = s.perceived + s.dropped + s.skipped;
        let detail = match (cam, s.perceived) {
            (None, _) => format!(
                "no camera calibration within {waited:.1} s ({landed} frames landed{})",
                s.tail
                    .ended
                    .as_deref()
                    .map_or(String::new(), |e| format!("; {e}"))
            ),
            (Some(_), 0) => format!(
                "no frame perceived within {waited:.1} s ({landed} landed{}{})",
                s.last_error
                    .as_deref()
                    .map_or(String::new(), |e| format!("; {e}")),
                s.tail
                    .ended
                    .as_deref()
                    .map_or(String::new(), |e| format!("; {e}"))
            ),
            (Some(c), n) => {
                let near = self
                    .log
                    .iter()
                    .rev()
                    .find_map(|m| m.measured.map(|(p, _)| p.translation.vector.norm()));
                format!(
                    "{}x{} fx {:.1}: {landed} frames in {waited:.1} s, {n} perceived, {}",
                    c.width,
                    c.height,
                    c.fx,
                    match near {
                        Some(d) => format!("the object measured in {} at {d:.2} m", s.measured),
                        None => "the object not in view".into(),
                    }
                )
            }
        };
        crate::hardware::Check {
            check: "camera".into(),
            go: cam.is_some() && s.perceived > 0,
            detail,
        }
    }
}

impl crate::flight::Flight<'_> {
    /// The perceiver of this flight's object for a live camera: what
    /// `vision.mode = "pipeline"` perceives the rendered frames with (the
    /// mesh, the scenario's detector or the prior's box, `vision.refine`),
    /// built for the camera's own calibration once it lands. `None` without
    /// the flight's [`Visual`](crate::sim::world::Visual).
    pub fn live_perceiver(&self) -> Option<MakePerceiver> {
        let v = self.visual?;
        let mesh = v.mesh.clone();
        let detector = v.detector.cloned();
        let (closed, prior_radius_m, prior, refine) =
            (v.closed, v.prior_radius_m, v.prior, v.refine);
        let center = nalgebra::Point3::from(self.object.contact_model.center);
        Some(Box::new(move |cam| {
            let v = crate::sim::world::Visual {
                mesh: &mesh,
                closed,
                appearance: None,
                detector: detector.as_ref(),
                prior_radius_m,
                prior,
                refine,
            };
            crate::sim::world::perceiver_for(&v, &center, cam).map_err(|e| match e {
                crate::sim::world::PipelineError::Tracker(t) => PipelineError::Tracker(t),
                crate::sim::world::PipelineError::Detector(d) => PipelineError::Detector(d),
            })
        }))
    }
}
