//! The simulated camera side of the world: the calibrated error model or
//! the rendered pipeline (frames rendered at the true pose and handed to
//! `perception::pipeline`), the handed frames and their scores, and the
//! [`VisionSource`] the mission polls. Owns no perception algorithm.

use super::*;

/// The rendered vision of `vision.mode = "pipeline"`, in two halves that
/// share nothing but the frame: the camera (`scene`: the sim-record
/// renderer, D435 depth noise, shading, the mesh's texture) renders from the
/// true poses; the vision (`perceiver`) is handed the rendered frame and the
/// autopilot's estimated `world_from_camera`, as pose-replay is handed a
/// bag. A track starts, and restarts after a loss, by a cold start in the
/// detector's box (or the prior's, without a detector).
pub struct Pipeline {
    pub(super) scene: super::super::Scene,
    pub(super) perceiver: crate::perception::pipeline::Perceiver,
    /// Milliseconds spent rendering and perceiving, per frame.
    pub ms: Vec<(f64, f64)>,
    /// Cold starts run and their seconds.
    pub cold_starts: Vec<f64>,
    /// Frames the detector ran on and found nothing.
    pub detector_missed: usize,
    pub(super) keep_frames: bool,
    pub(super) frames: Vec<HandedFrame>,
    /// The measurements scored against the truth (evaluation only).
    pub errors: VisionErrors,
}

/// One frame as the vision was handed it (kept for tests, see
/// [`SimWorld::keep_handed_frames`]).
#[derive(Debug, Clone)]
pub struct HandedFrame {
    /// The rendered frame (its `camera_from_object` is the truth, which the
    /// vision is not given: only `rgb`, `depth_mm` and `t`).
    pub frame: super::super::Frame,
    /// The estimated `world_from_camera` handed with it.
    pub world_from_camera: Isometry3<f64>,
}

/// A detector for the pipeline vision: the model, how to load it, and the
/// class that is the object. Loaded once per flight's world.
#[derive(Debug, Clone)]
pub struct DetectorSpec {
    /// The ONNX file.
    pub model: std::path::PathBuf,
    /// Backend, threads, sidecar.
    pub options: crate::perception::detector::LoadOptions,
    /// The object's class id (`None`: the best box of any class).
    pub class: Option<usize>,
}

/// What the pipeline vision renders and how it starts a track.
#[derive(Clone, Copy)]
pub struct Visual<'a> {
    /// The object mesh (metres).
    pub mesh: &'a crate::mesh::Mesh,
    /// The mesh is closed and oriented (back faces skipped).
    pub closed: bool,
    /// Its texture, if it has one.
    pub appearance: Option<&'a std::sync::Arc<crate::mesh::appearance::Appearance>>,
    /// The detector whose box seeds a cold start; `None`: the prior's box.
    pub detector: Option<&'a DetectorSpec>,
    /// The prior region's radius beyond the object's own (m).
    pub prior_radius_m: f64,
    /// The prior's centre (world): the mission's waypoint target.
    pub prior: Point3<f64>,
    /// Run the tracker's projective refinement (`vision.refine`).
    pub refine: bool,
}

pub(super) fn visible_center(
    i: &CameraInfo,
    c: &Point3<f64>,
    range: f64,
    min: f64,
    max: f64,
) -> bool {
    c.z >= min && range <= max && i.project_pinhole(c).is_some_and(|(u, v)| i.contains(u, v))
}

/// The vision side of the pipeline for `v`: a tracker of the mesh seen by
/// the simulated D435, seeded by the detector or, without one, by the
/// prior region (`v.prior_radius_m` plus the object's own radius about
/// `center_in_object`). What [`SimWorld::use_pipeline`] hands the frames
/// to; a fresh one fed the same frames gives the same outputs. The camera
/// is the simulated D435's; [`perceiver_for`] takes another (a live one).
pub fn perceiver(
    v: &Visual<'_>,
    center_in_object: &Point3<f64>,
) -> Result<crate::perception::pipeline::Perceiver, PipelineError> {
    perceiver_for(v, center_in_object, CameraInfo::d435())
}

/// [`perceiver`] for the camera `cam`.
pub fn perceiver_for(
    v: &Visual<'_>,
    center_in_object: &Point3<f64>,
    cam: CameraInfo,
) -> Result<crate::perception::pipeline::Perceiver, PipelineError> {
    use crate::perception::pipeline::{Perceiver, Prior, Seeding};
    let mut tp = crate::perception::tracker::TrackerParams::default();
    if !v.refine {
        tp.refine = None;
    }
    let tracker = crate::perception::tracker::Tracker::from_mesh(v.mesh, cam, tp)?;
    let seeding = match v.detector {
        Some(d) => Seeding::Detector {
            detector: Box::new(crate::perception::detector::OnnxDetector::load(
                &d.model, &d.options,
            )?),
            class: d.class,
        },
        None => {
            let own = v
                .mesh
                .vertices
                .iter()
                .map(|p| (p - center_in_object).norm())
                .fold(0.0, f64::max);
            Seeding::Prior(Prior {
                world_point: v.prior,
                radius_m: v.prior_radius_m + own,
            })
        }
    };
    Ok(Perceiver::new(tracker, seeding))
}

impl VisionSource for SimWorld<'_> {
    fn poll_observation(&mut self) -> Option<Observation> {
        if self.t + 1e-9 < self.next_frame {
            return None;
        }
        self.next_frame += self.camera_period;
        self.frame_index += 1;
        let t = self.t;
        let world_from_camera = self.world_from_body() * self.body_from_camera;
        let world_from_object = self.world_from_object();
        let camera_from_object = world_from_camera.inverse() * world_from_object;
        let c = camera_from_object * self.center_in_object;
        let range = c.coords.norm();
        let s = &self.vision;
        let sp = s.position_sigma_m + range * s.position_sigma_per_m;
        let sr = s.rotation_sigma_deg.to_radians().max(1e-4);
        let mut cov = Matrix6::zeros();
        for k in 0..3 {
            cov[(k, k)] = sp.max(1e-4).powi(2);
            cov[(3 + k, 3 + k)] = sr * sr;
        }
        let none = |covariance| {
            Some(Observation {
                t,
                camera_from_object: None,
                covariance,
            })
        };
        // Faults: a blackout sends nothing, a frozen frame the last estimate.
        if self.faults.camera_blackout_s > 0.0 && (self.blackout.0..self.blackout.1).contains(&t) {
            return none(cov);
        }
        if self.faults.frozen_frame_rate > 0.0
            && self.rng_fault.uniform() < self.faults.frozen_frame_rate
            && self.last_observation.is_some()
        {
            return Some(Observation {
                t,
                camera_from_object: self.last_observation.map(|o| o.0),
                covariance: self.last_observation.map_or(cov, |o| o.1),
            });
        }
        if self.pipeline.is_some() {
            // The camera's pose as the vision knows it: the autopilot's
            // estimate, never the truth.
            let estimated = self.uav_telemetry().world_from_body * self.body_from_camera;
            let p = self.pipeline.as_mut()?;
            let t0 = std::time::Instant::now();
            // The camera renders from the truth ...
            // (colour only when the vision reads it: the detector's).
            let colour = p.perceiver.wants_colour() || p.keep_frames;
            let f = p.scene.frame_with(
                &world_from_camera,
                &world_from_object,
                t,
                self.frame_index,
                colour,
            );
            let t1 = std::time::Instant::now();
            // ... and the vision sees only the frame and the estimate.
            let percept = p.perceiver.step(&f.rgbd(Some(estimated))).ok();
            p.ms.push((
                (t1 - t0).as_secs_f64() * 1e3,
                t1.elapsed().as_secs_f64() * 1e3,
            ));
            if let Some(cs) = percept.as_ref().and_then(|q| q.output.cold_start) {
                p.cold_starts.push(cs.1);
            }
            p.detector_missed += usize::from(percept.as_ref().is_some_and(|q| q.detector_missed));
            if p.keep_frames {
                p.frames.push(HandedFrame {
                    frame: f,
                    world_from_camera: estimated,
                });
            }
            let measured = percept.and_then(|q| q.output.measured);
            // Scored against the truth after the vision is done with the
            // frame; nothing of it goes back.
            if visible_center(&self.intrinsics, &c, range, self.min_range, self.max_range) {
                p.errors.in_view += 1;
                if let Some((pose, _)) = &measured {
                    p.errors.measured += 1;
                    let e = pose * self.center_in_object - c;
                    let r = (pose.rotation.inverse() * camera_from_object.rotation).angle();
                    p.errors.samples.push((range, [e.x, e.y, e.z], r));
                }
            }
            self.last_observation = measured.or(self.last_observation);
            return match measured {
                Some((pose, covariance)) => Some(Observation {
                    t,
                    camera_from_object: Some(pose),
                    covariance,
                }),
                None => none(cov),
            };
        }
        let r = &mut self.rng_vision;
        let visible = visible_center(&self.intrinsics, &c, range, self.min_range, self.max_range);
        let (drop, outlier) = (r.uniform(), r.uniform());
        let (dp, dr) = if outlier < s.outlier_rate {
            displacement(r, 0.05, 20f64.to_radians(), true)
        } else {
            displacement(r, sp, sr, false)
        };
        if !visible || drop < s.drop_rate {
            return none(cov);
        }
        let est = displaced(&camera_from_object, &dp, &dr);
        self.last_observation = Some((est, cov));
        Some(Observation {
            t,
            camera_from_object: Some(est),
            covariance: cov,
        })
    }

    fn body_from_camera(&self) -> Isometry3<f64> {
        self.body_from_camera
    }
}

impl<'a> SimWorld<'a> {
    /// Use the rendered pipeline (see [`Pipeline`]) instead of the
    /// calibrated error model.
    pub fn use_pipeline(&mut self, v: &Visual<'_>) -> Result<(), PipelineError> {
        let mut scene = super::super::Scene::new(
            v.mesh.clone(),
            super::super::motion::ObjectTrajectory::Static(Isometry3::identity()),
        );
        scene.body_from_camera = self.body_from_camera;
        scene.closed_mesh = v.closed;
        scene.seed = self.seed;
        scene.appearance = v.appearance.cloned();
        let perceiver = perceiver(v, &self.center_in_object)?;
        self.pipeline = Some(Box::new(Pipeline {
            scene,
            perceiver,
            ms: Vec::new(),
            cold_starts: Vec::new(),
            detector_missed: 0,
            keep_frames: false,
            frames: Vec::new(),
            errors: VisionErrors::default(),
        }));
        Ok(())
    }

    /// Keep every frame handed to the pipeline vision (for tests: a
    /// replay of them into a fresh perceiver must give the same outputs).
    pub fn keep_handed_frames(&mut self) {
        if let Some(p) = self.pipeline.as_mut() {
            p.keep_frames = true;
        }
    }

    /// The frames handed to the pipeline vision, when kept.
    pub fn handed_frames(&self) -> &[HandedFrame] {
        self.pipeline.as_ref().map_or(&[], |p| p.frames.as_slice())
    }

    /// The pipeline vision's measurements scored against the truth.
    pub fn vision_errors(&self) -> Option<&VisionErrors> {
        self.pipeline.as_ref().map(|p| &p.errors)
    }

    /// The pipeline vision's cold starts (seconds each) and the frames its
    /// detector found nothing on.
    pub fn pipeline_cold_starts(&self) -> Option<(&[f64], usize)> {
        self.pipeline
            .as_ref()
            .map(|p| (p.cold_starts.as_slice(), p.detector_missed))
    }

    /// The rendered pipeline's per-frame (render, track) milliseconds.
    pub fn pipeline_times(&self) -> Option<&[(f64, f64)]> {
        self.pipeline.as_ref().map(|p| p.ms.as_slice())
    }
}
