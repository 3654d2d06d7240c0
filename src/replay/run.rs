//! One replay of a recording, start to report: the inputs found, the
//! detector (if any) and the tracker set up for the recorded camera, every
//! depth frame tracked (the detector's best box as the region, a cold start
//! from it on the first frame and after Lost; seeded from the motion
//! capture only when [`ReplayOptions::init_from_mocap`] asks), then the
//! clock and rigid-body offsets calibrated if asked, and the track scored
//! against the truth. [`run`] hands back a [`Replay`]: the
//! [`ReplayReport`] (`Serialize`, the keys `pose-replay --json` prints),
//! the estimates and the truth per frame (for `--out`, `--tum`, `--plot`)
//! and the warnings.
//!
//! Owns the order of a replay and its report. Does not own the command
//! line, the files a replay writes or the exit codes (the `pose-replay`
//! subcommand), the tracker (`perception::tracker`) or the scores
//! (`replay::score`).

use std::path::PathBuf;
use std::time::Instant;

use nalgebra::{Isometry3, Point3, Vector3};

use super::frames::RecordedFrames;
use super::inputs::{InputOptions, Inputs, ReplayError};
use super::summary::{calibration_report, DetectorReport, FramesReport, MeanMax, MsPerFrame};
use super::tally::Tally;
use super::{FrameRec, MotionKind, Observability, ReplayReport, Scores};
use crate::mesh::{self, Units};
use crate::perception::detector::{Detector, OnnxDetector};
use crate::perception::icp::OBSERVABILITY_RATIO;
use crate::perception::tracker::{StageTimes, Tracker, TrackerParams};
use crate::recording::tum::{self, TumPose};
use crate::recording::Bag;
use crate::report::calibrate::{self, CalibrateOptions, Offsets};
use crate::report::Stats;

/// The mocap clock minus the camera clock.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    /// Known (s).
    Given(f64),
    /// Estimated from the track, within ±`max_s`.
    Auto {
        /// The largest offset searched (s).
        max_s: f64,
    },
}

impl Clock {
    /// The offset the track is scored with before any calibration: the one
    /// given, or 0 until it is estimated.
    pub fn before_calibration(&self) -> f64 {
        match self {
            Clock::Given(s) => *s,
            Clock::Auto { .. } => 0.0,
        }
    }

    /// The offsets searched by the calibration, when it estimates them.
    pub fn search_range(&self) -> Option<(f64, f64)> {
        match self {
            Clock::Auto { max_s } => Some((-max_s, *max_s)),
            Clock::Given(_) => None,
        }
    }
}

/// `pose-replay`'s default `--hold-degenerate`: the motions whose
/// information is below this share of the largest are held.
pub const DEFAULT_HOLD_DEGENERATE: f64 = 0.035;

/// What a replay is asked to do; [`ReplayOptions::new`] gives
/// `pose-replay`'s defaults. The names of the options in its errors are
/// the subcommand's flags.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    /// The recording.
    pub bag: PathBuf,
    /// The object's mesh.
    pub mesh: PathBuf,
    /// The mesh's units.
    pub units: Units,
    /// A detector of the object (ONNX with its sidecar).
    pub model: Option<PathBuf>,
    /// The detector's class (name or index); default: the mesh's name.
    pub class: Option<String>,
    /// Topics, frames, the camera mount and the mocap gap.
    pub inputs: InputOptions,
    /// Seed the first frame and every re-acquisition from the truth (to
    /// score the tracker alone); else a cold start from the detector.
    pub init_from_mocap: bool,
    /// Filter in the world frame, the camera placed by the UAV's mocap.
    pub ego_motion: bool,
    /// Hold the motions the geometry leaves unfixed (ratio; 0: off).
    pub hold_degenerate: f64,
    /// Correspondence metric's scale along the camera ray (1: Euclidean).
    pub ray_scale: f64,
    /// The projective refinement against the rendered mesh.
    pub refine: bool,
    /// The mocap clock.
    pub clock: Clock,
    /// Estimate the mesh's frame in the mocap rigid body's.
    pub calibrate_object: bool,
    /// A symmetry axis of the object (point, unit direction; object frame).
    pub symmetry_axis: Option<(Point3<f64>, Vector3<f64>)>,
}

impl ReplayOptions {
    /// `pose-replay`'s defaults for `bag` and `mesh`.
    pub fn new(bag: impl Into<PathBuf>, mesh: impl Into<PathBuf>) -> ReplayOptions {
        ReplayOptions {
            bag: bag.into(),
            mesh: mesh.into(),
            units: Units::Metres,
            model: None,
            class: None,
            inputs: InputOptions::default(),
            init_from_mocap: false,
            ego_motion: false,
            hold_degenerate: DEFAULT_HOLD_DEGENERATE,
            ray_scale: TrackerParams::default().icp.ray_scale,
            refine: true,
            clock: Clock::Given(0.0),
            calibrate_object: false,
            symmetry_axis: None,
        }
    }

    /// The first option out of its range, as an error.
    pub fn validate(&self) -> Result<(), ReplayError> {
        let bad =
            |option: &'static str, problem: String| Err(ReplayError::Option { option, problem });
        if let Some(g) = self.inputs.max_gap {
            if !(g.is_finite() && g > 0.0) {
                return bad(
                    "--max-gap",
                    format!("{g}: must be a positive number of seconds"),
                );
            }
        }
        if !self.init_from_mocap && self.model.is_none() {
            return Err(ReplayError::NoDetector);
        }
        if !(0.0..1.0).contains(&self.hold_degenerate) {
            return bad(
                "--hold-degenerate",
                format!(
                    "{}: must be a ratio in [0, 1) (0: off)",
                    self.hold_degenerate
                ),
            );
        }
        if !(self.ray_scale > 0.0 && self.ray_scale <= 1.0) {
            return bad(
                "--ray-scale",
                format!("{}: must be in (0, 1] (1: Euclidean)", self.ray_scale),
            );
        }
        if self.class.is_some() && self.model.is_none() {
            return bad(
                "--class",
                "needs --model (the detector whose class it names)".into(),
            );
        }
        if let Clock::Auto { max_s } = self.clock {
            if !(max_s.is_finite() && max_s > 0.0) {
                return bad(
                    "--max-time-offset",
                    format!("{max_s}: must be a positive number of seconds"),
                );
            }
        }
        Ok(())
    }
}

/// A finished replay.
#[derive(Debug, Clone)]
pub struct Replay {
    /// What `pose-replay --json` prints.
    pub report: ReplayReport,
    /// The filtered estimate (`camera_from_object`) at each frame that had
    /// one, with the frame's stamp (ns).
    pub estimates: Vec<(u64, TumPose)>,
    /// The truth at every frame the motion capture covers, after the
    /// calibration.
    pub truth: Vec<TumPose>,
    /// The object points ADD-S is taken over (object frame).
    pub model_points: Vec<Point3<f64>>,
    /// One line each: what the user should know but did not stop the run.
    pub warnings: Vec<String>,
}

/// What the frames gave: one record per frame, the estimates, the counts
/// and the time spent.
struct Track {
    recs: Vec<FrameRec>,
    estimates: Vec<(u64, TumPose)>,
    tally: Tally,
    decode_s: f64,
    detect_s: f64,
    stages: StageTimes,
}

/// Tracks every frame of `decoded`.
fn track(
    o: &ReplayOptions,
    inputs: &Inputs,
    decoded: &mut RecordedFrames,
    tracker: &mut Tracker,
    mut detector: Option<(OnnxDetector, Option<usize>)>,
    progress: &mut dyn FnMut(usize),
    warnings: &mut Vec<String>,
) -> Result<Track, ReplayError> {
    let cam = decoded.camera();
    let given_clock = o.clock.before_calibration();
    let mut k = Track {
        recs: vec![],
        estimates: vec![],
        tally: Tally::default(),
        decode_s: 0.0,
        detect_s: 0.0,
        stages: StageTimes::default(),
    };
    loop {
        let t0 = Instant::now();
        let next = decoded.next();
        warnings.extend(decoded.take_warnings());
        let Some(f) = next else { break };
        let f = f?;
        let (t, stamp_ns) = (f.t, f.stamp_ns);
        k.decode_s += t0.elapsed().as_secs_f64();
        let truth = inputs.truth_shifted(t, given_clock);
        if o.init_from_mocap && tracker.needs_init() {
            if let Some(g) = truth {
                tracker.init(g);
            }
        }
        // The detector's best box of the class, if one is asked for.
        let mut hint = None;
        if let (Some((det, class)), Some(rgb)) = (detector.as_mut(), f.rgb.as_ref()) {
            let t1 = Instant::now();
            let img =
                image::RgbImage::from_raw(cam.width, cam.height, rgb.clone()).ok_or_else(|| {
                    ReplayError::Frame {
                        bag: o.bag.clone(),
                        topic: inputs.topics.color.clone(),
                        stamp_ns,
                        problem: format!(
                            "the colour image is not {}x{} RGB",
                            cam.width, cam.height
                        ),
                    }
                })?;
            let (dets, _) = det.detect(&img)?;
            hint = crate::perception::pipeline::best_box(&dets, *class);
            k.detect_s += t1.elapsed().as_secs_f64();
            k.tally.detector.frames_detector_missed += usize::from(hint.is_none());
        }
        let world_from_camera = o
            .ego_motion
            .then(|| {
                inputs.body_from_camera_at(t).map(|bc| {
                    tum::interpolate_clamped(&inputs.uav_mocap, t)
                        .unwrap_or_else(Isometry3::identity)
                        * bc
                })
            })
            .flatten();
        let out = tracker
            .step(&f.rgbd(world_from_camera), hint)
            .map_err(|source| ReplayError::Step {
                bag: o.bag.clone(),
                stamp_ns,
                source,
            })?;
        k.stages.add(&out.times);
        let in_view = truth.is_some_and(|g| tracker.projected_box(&g).is_some());
        k.recs
            .push(k.tally.record(t, &out, in_view, detector.is_some()));
        if let Some(e) = out.estimate {
            k.estimates.push((stamp_ns, TumPose { t, pose: e }));
        }
        progress(k.recs.len());
    }
    if k.tally.frames == 0 {
        return Err(ReplayError::NoFrames {
            bag: o.bag.clone(),
            topic: inputs.topics.depth.clone(),
        });
    }
    if let (Some((d, class)), Some(model)) = (detector.as_ref(), o.model.as_ref()) {
        if k.tally.detector.frames_with_box == 0 {
            // The object never detected: a failed check, not empty metrics.
            return Err(ReplayError::NeverDetected {
                bag: o.bag.clone(),
                frames: k.tally.frames,
                class: class.and_then(|c| d.class_names().get(c).cloned()),
                model: model.clone(),
            });
        }
    }
    Ok(k)
}

/// Runs the replay `o` asks for. `progress(done, total)` is called after
/// every depth frame.
///
/// The replay runs on a thread of rayon's pool, so that the tracker's
/// parallel steps (the ICP's sums, the refinement's renders: a dozen per
/// frame) start on the calling thread at once, rather than each waiting
/// for a sleeping worker to wake and then for itself to be woken: that
/// cost 0.5 to 1.5 ms per frame (BENCHMARKS.md, "The rasteriser and the
/// pool's wake-ups"). The results are the same.
pub fn run(
    o: &ReplayOptions,
    progress: &mut (dyn FnMut(usize, usize) + Send),
) -> Result<Replay, ReplayError> {
    rayon::scope(|_| run_in_pool(o, progress))
}

fn run_in_pool(
    o: &ReplayOptions,
    progress: &mut (dyn FnMut(usize, usize) + Send),
) -> Result<Replay, ReplayError> {
    o.validate()?;
    let detector = match &o.model {
        Some(p) => {
            let (d, _, class) = OnnxDetector::load_for_object(p, o.class.as_deref(), &o.mesh)?;
            Some((d, class))
        }
        None => None,
    };
    let class = detector.as_ref().and_then(|d| d.1);
    let bag = Bag::open(&o.bag)?;
    let inputs = Inputs::open(&bag, &mesh::object_name(&o.mesh), &o.inputs)?;
    let mut warnings = inputs.warnings.clone();
    let tp = &inputs.topics;
    let (m, rep) = mesh::load(&o.mesh, o.units)?;
    warnings.extend(
        rep.warnings
            .iter()
            .map(|w| format!("{}: {w}", o.mesh.display())),
    );
    let mut params = TrackerParams::default();
    params.icp.degenerate_ratio = o.hold_degenerate;
    params.icp.ray_scale = o.ray_scale;
    if !o.refine {
        params.refine = None;
    }
    // A distorted camera's images are remapped onto its pinhole twin before
    // anything looks at them (replay::frames).
    let mut decoded = RecordedFrames::open(&bag, &tp.depth, &tp.color, inputs.camera)?;
    let mut tracker =
        Tracker::from_mesh(&m, decoded.camera(), params).map_err(|source| ReplayError::Model {
            mesh: o.mesh.clone(),
            source,
        })?;
    let model_points: Vec<Point3<f64>> = tracker
        .model()
        .cloud
        .points
        .iter()
        .step_by(8) // 500 points: ADD-S and the --out cloud
        .map(|p| Point3::new(p[0] as f64, p[1] as f64, p[2] as f64))
        .collect();
    let depth_n = bag
        .topics()
        .iter()
        .find(|t| t.topic == tp.depth)
        .map_or(0, |t| t.count);
    let mut k = track(
        o,
        &inputs,
        &mut decoded,
        &mut tracker,
        detector,
        &mut |done| progress(done, depth_n),
        &mut warnings,
    )?;
    // The mocap's clock and rigid-body offsets, from the track's own
    // measurements (unfiltered: no filter lag in them).
    let calibration = calibrate_offsets(o, &k.recs, &inputs)?;
    let clock = calibration
        .as_ref()
        .map_or(o.clock.before_calibration(), |c| c.clock_s);
    let marker_from_mesh = calibration
        .as_ref()
        .map_or(Isometry3::identity(), |c| c.marker_from_mesh);
    if let Some(c) = calibration.as_ref().filter(|_| o.calibrate_object) {
        warn_undetermined(o, c, &mut warnings);
    }
    let (scores, truth) = super::score(
        &k.recs,
        |t| inputs.truth_shifted(t, clock).map(|g| g * marker_from_mesh),
        &model_points,
        o.symmetry_axis.as_ref(),
    );
    let observability = super::observability(
        &k.recs,
        if o.hold_degenerate > 0.0 {
            o.hold_degenerate
        } else {
            OBSERVABILITY_RATIO
        },
    );
    warn_unfixed(o, &observability, &mut warnings);
    let estimates = std::mem::take(&mut k.estimates);
    let scored = Scored {
        scores,
        observability,
        calibration,
        clock,
        class,
    };
    let report = assemble(o, &inputs, &decoded, k, scored);
    Ok(Replay {
        report,
        estimates,
        truth,
        model_points,
        warnings,
    })
}

/// What the scoring gave.
struct Scored {
    scores: Scores,
    observability: Observability,
    calibration: Option<Offsets>,
    clock: f64,
    class: Option<usize>,
}

/// The report from the track `k` and its scores `s`.
fn assemble(
    o: &ReplayOptions,
    inputs: &Inputs,
    decoded: &RecordedFrames,
    k: Track,
    s: Scored,
) -> ReplayReport {
    let per = |x: f64| x * 1e3 / k.tally.frames as f64;
    let ms_per_frame = MsPerFrame {
        decode: per(k.decode_s),
        stages: k.stages.scaled(1e3 / k.tally.frames as f64),
        total: per(k.decode_s + k.stages.total()),
        detector: per(k.detect_s),
    };
    ReplayReport {
        bag: o.bag.display().to_string(),
        mesh: o.mesh.display().to_string(),
        frames_undecoded_depth: decoded.undecoded_depth,
        frames_undecoded_color: decoded.undecoded_color,
        init_from_mocap: o.init_from_mocap,
        seed: if o.init_from_mocap {
            "mocap"
        } else {
            "detector_cold_start"
        },
        cold_starts: k.tally.cold_start_s.len(),
        cold_start_ms: Stats::of(&k.tally.cold_start_s).map(|s| MeanMax {
            mean: s.mean * 1e3,
            max: s.max * 1e3,
        }),
        lock_delay_s: k.tally.lock_delay_s(),
        max_gap_s: inputs.max_gap,
        time_offset_s: s.clock,
        calibration: s.calibration.as_ref().map(|c| calibration_report(o, c)),
        topics: (&inputs.topics).into(),
        frames_tf: FramesReport {
            body: inputs.body_frame.clone(),
            camera: inputs.camera_frame.clone(),
            is_static: inputs.tf_static_chain,
            chain: inputs.tf_chain.clone(),
            from: if inputs.fixed_mount.is_some() {
                "--body-from-camera"
            } else {
                "tf"
            },
        },
        ego_motion: o.ego_motion,
        hold_degenerate: o.hold_degenerate,
        ray_scale: o.ray_scale,
        undistorted: decoded.undistorted(),
        refine: o.refine,
        observability: s.observability,
        detector: o.model.as_ref().map(|p| DetectorReport {
            counts: k.tally.detector.clone(),
            model: p.display().to_string(),
            class: s.class,
        }),
        ms_per_frame,
        scores: s.scores,
        tally: k.tally,
    }
}

/// The parts of the object's rigid-body offset the calibration could not
/// determine, one warning each.
fn warn_undetermined(o: &ReplayOptions, c: &Offsets, warnings: &mut Vec<String>) {
    for (kind, dirs) in [
        ("turn about", &c.undetermined_turns),
        ("slide along", &c.undetermined_slides),
    ] {
        for d in dirs {
            warnings.push(format!(
                "{}: --calibrate-object: too few frames fix a {kind} the object's ({:.2}, {:.2}, {:.2}): that part of the offset is the plain mean of the track, not determined by it",
                o.bag.display(),
                d.x,
                d.y,
                d.z
            ));
        }
    }
}

/// The motions the geometry left unfixed in a fifth of the frames or more,
/// one warning each.
fn warn_unfixed(o: &ReplayOptions, obs: &Observability, warnings: &mut Vec<String>) {
    for m in obs.unfixed_motions.iter().filter(|m| m.share >= 0.2) {
        let turn = m.kind == MotionKind::Turn;
        warnings.push(format!(
            "{}: the geometry does not fix a {} the object's ({:.2}, {:.2}, {:.2}) in {:.0} % of the registered frames: the estimate can drift {} it (see \"observability\" in --json)",
            o.bag.display(),
            if turn { "turn about" } else { "slide along" },
            m.axis_object[0],
            m.axis_object[1],
            m.axis_object[2],
            100.0 * m.share,
            if turn { "about" } else { "along" },
        ));
    }
}

/// The clock and rigid-body offsets, when `o` asks for either.
fn calibrate_offsets(
    o: &ReplayOptions,
    recs: &[FrameRec],
    inputs: &Inputs,
) -> Result<Option<Offsets>, ReplayError> {
    let clock_range_s = o.clock.search_range();
    if clock_range_s.is_none() && !o.calibrate_object {
        return Ok(None);
    }
    // Each counts along the motions its geometry fixed only.
    let measured = super::calibration_samples(recs);
    let opts = CalibrateOptions {
        clock_range_s,
        clock_s: o.clock.before_calibration(),
        object: o.calibrate_object,
        ..Default::default()
    };
    calibrate::calibrate(&measured, |t| inputs.truth_shifted(t, 0.0), &opts)
        .map(Some)
        .ok_or_else(|| ReplayError::CannotCalibrate {
            bag: o.bag.clone(),
            measured: measured.len(),
            needed: calibrate::MIN_FRAMES,
        })
}
