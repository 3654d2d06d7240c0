//! The replay room: what a recorded track is scored by, apart from how the
//! bag was read. A replay leaves one [`FrameRec`] per depth frame (the
//! filtered estimate, the frame's own measurement, what its registration
//! could not fix, the track's state); [`score`] compares them with the
//! motion capture's truth (per-axis, position, rotation, symmetric-axis and
//! ADD-S errors, over all frames, while tracking and settled after a
//! re-acquisition), [`observability`] groups the motions the geometry
//! left unfixed, and [`calibration_samples`] hands the measurements to
//! `report::calibrate`. All serialise as `pose-replay --json` prints them.
//!
//! [`inputs`] finds and reads what a replay needs from a recording before
//! its first frame (topics, camera, TF chain, motion capture); [`frames`]
//! hands its depth frames decoded, undistorted and paired with their
//! colour; [`tally`] counts what the tracker did frame by frame; [`run`]
//! runs one replay from its options to its report ([`summary`]).
//!
//! Owns the scores, their JSON shape and the inputs' choices. Does not own
//! the bag format or the tracker (`recording`, `perception`), nor the
//! command line and the files `pose-replay` writes.

pub mod frames;
pub mod inputs;
pub mod run;
pub mod summary;
pub mod tally;

pub use inputs::ReplayError;
pub use run::{run, Clock, Replay, ReplayOptions};
pub use summary::ReplayReport;

use nalgebra::{Isometry3, Point3, Vector3};
use serde::Serialize;

use crate::perception::icp::Held;
use crate::recording::tum::TumPose;
use crate::report::{self, calibrate::Sample, Stats};

/// What one frame gave, scored after the replay (once the clock and
/// rigid-body offsets are known).
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRec {
    /// Camera stamp (s).
    pub t: f64,
    /// The filtered estimate, `camera_from_object`.
    pub estimate: Option<Isometry3<f64>>,
    /// The frame's own measurement, when the filter took one.
    pub measured: Option<Isometry3<f64>>,
    /// A registration ran on this frame.
    pub registered: bool,
    /// What it could not fix (object frame).
    pub unobserved: Vec<Held>,
    /// Tracking after this frame.
    pub tracking: bool,
    /// Five frames or more after a re-acquisition, still Tracking.
    pub settled: bool,
}

/// The errors of a replay against the truth (metres, degrees; `None` where
/// no frame was scored). Keys as `pose-replay --json` prints them.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Scores {
    /// Frames with both an estimate and the truth.
    pub frames_scored: usize,
    /// Frames the motion capture does not cover (within the gap bridged).
    pub frames_without_truth: usize,
    /// RMSE of |x| error.
    pub rmse_x: Option<f64>,
    /// RMSE of |y| error.
    pub rmse_y: Option<f64>,
    /// RMSE of |z| error.
    pub rmse_z: Option<f64>,
    /// RMSE of the position error.
    pub rmse_position: Option<f64>,
    /// The same over the frames the track was Tracking.
    pub rmse_position_tracking: Option<f64>,
    /// The same from the 5th frame after each re-acquisition on.
    pub rmse_position_after_reacquisition: Option<f64>,
    /// RMSE of the rotation error (degrees).
    pub rmse_rotation_deg: Option<f64>,
    /// RMSE of the symmetry axis' direction error (degrees), with an axis.
    pub rmse_rotation_symmetric_deg: Option<f64>,
    /// RMSE of the axis point's position error, with an axis.
    pub rmse_position_axis_point: Option<f64>,
    /// Mean ADD-S over the scored frames.
    pub add_s: Option<f64>,
}

/// The angle (degrees) between the symmetry axis as the truth and as the
/// estimate turn it: the rotation error that a rotationally symmetric
/// object leaves observable (a turn about the axis itself is not).
pub fn axis_error_deg(truth: &Isometry3<f64>, est: &Isometry3<f64>, axis: &Vector3<f64>) -> f64 {
    let a = truth.rotation * axis;
    let b = est.rotation * axis;
    a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Scores `recs` against `truth(t)` (`camera_from_object` at camera time
/// `t`, or `None` where the motion capture has none): the errors, and the
/// truth at every frame it covers (for `truth.tum`). `model` are the
/// object points ADD-S is taken over; `axis` a point and direction of a
/// symmetry axis (object frame).
pub fn score(
    recs: &[FrameRec],
    truth: impl Fn(f64) -> Option<Isometry3<f64>>,
    model: &[Point3<f64>],
    axis: Option<&(Point3<f64>, Vector3<f64>)>,
) -> (Scores, Vec<TumPose>) {
    let (mut ex, mut ey, mut ez, mut ep, mut er, mut eadd) =
        (vec![], vec![], vec![], vec![], vec![], vec![]);
    let (mut er_sym, mut ep_axis, mut ep_settled, mut ep_tracking) =
        (vec![], vec![], vec![], vec![]);
    let mut truth_tum = vec![];
    let mut no_truth = 0;
    for r in recs {
        let Some(g) = truth(r.t) else {
            no_truth += 1;
            continue;
        };
        truth_tum.push(TumPose { t: r.t, pose: g });
        let Some(e) = r.estimate else { continue };
        let d = e.translation.vector - g.translation.vector;
        ex.push(d.x.abs());
        ey.push(d.y.abs());
        ez.push(d.z.abs());
        ep.push(d.norm());
        if r.tracking {
            ep_tracking.push(d.norm());
        }
        if r.settled {
            ep_settled.push(d.norm());
        }
        er.push((g.rotation.inverse() * e.rotation).angle().to_degrees());
        if let Some((point, dir)) = axis {
            er_sym.push(axis_error_deg(&g, &e, dir));
            ep_axis.push((g * point - e * point).norm());
        }
        if let Some(v) = report::add_s(model, &g, &e) {
            eadd.push(v);
        }
    }
    let rmse = |v: &[f64]| Stats::of(v).map(|s| s.rmse);
    let scores = Scores {
        frames_scored: ep.len(),
        frames_without_truth: no_truth,
        rmse_x: rmse(&ex),
        rmse_y: rmse(&ey),
        rmse_z: rmse(&ez),
        rmse_position: rmse(&ep),
        rmse_position_tracking: rmse(&ep_tracking),
        rmse_position_after_reacquisition: rmse(&ep_settled),
        rmse_rotation_deg: rmse(&er),
        rmse_rotation_symmetric_deg: rmse(&er_sym),
        rmse_position_axis_point: rmse(&ep_axis),
        add_s: Stats::of(&eadd).map(|s| s.mean),
    };
    (scores, truth_tum)
}

/// The frames' measurements as `report::calibrate` takes them, each with
/// the motions its geometry did not fix.
pub fn calibration_samples(recs: &[FrameRec]) -> Vec<Sample> {
    recs.iter()
        .filter_map(|r| {
            let mut s = Sample::new(r.t, r.measured?);
            for h in &r.unobserved {
                match h {
                    Held::Turn(u) => s.unfixed_turns.push(*u),
                    Held::Slide(d) => s.unfixed_slides.push(*d),
                }
            }
            Some(s)
        })
        .collect()
}

/// A turn or a slide.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MotionKind {
    /// A turn about an axis.
    Turn,
    /// A slide along a direction.
    Slide,
}

/// A motion the geometry left unfixed, over the frames.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Unfixed {
    /// Turn or slide.
    pub kind: MotionKind,
    /// Its axis or direction in the object frame (sign arbitrary).
    pub axis_object: [f64; 3],
    /// Frames it was unfixed on.
    pub frames: usize,
    /// `frames` over the registered frames.
    pub share: f64,
}

/// One frame's unfixed motions (object frame).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FrameUnfixed {
    /// Camera stamp (s).
    pub t: f64,
    /// Axes of the turns.
    pub turns: Vec<[f64; 3]>,
    /// Directions of the slides.
    pub slides: Vec<[f64; 3]>,
}

/// The unfixed motions of a replay, grouped by kind and direction.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Observability {
    /// The eigenvalue ratio below which a motion counts as unfixed.
    pub ratio: f64,
    /// Frames a registration ran on.
    pub frames_registered: usize,
    /// Of those, frames with an unfixed motion.
    pub frames_with_unfixed_motion: usize,
    /// The groups, most frequent first.
    pub unfixed_motions: Vec<Unfixed>,
    /// Every frame with an unfixed motion.
    pub per_frame: Vec<FrameUnfixed>,
}

fn arr(v: &Vector3<f64>) -> [f64; 3] {
    [v.x, v.y, v.z]
}

/// Groups the frames' unfixed motions: one group per kind and direction
/// (within 20 degrees, either sign), each counted once per frame.
pub fn observability(recs: &[FrameRec], ratio: f64) -> Observability {
    let cos = 20f64.to_radians().cos();
    let mut groups: Vec<(MotionKind, Vector3<f64>, usize)> = Vec::new();
    let (mut registered, mut with_unfixed) = (0, 0);
    for r in recs.iter().filter(|r| r.registered) {
        registered += 1;
        with_unfixed += usize::from(!r.unobserved.is_empty());
        let mut seen: Vec<usize> = Vec::new();
        for h in &r.unobserved {
            let (kind, d) = match h {
                Held::Turn(u) => (MotionKind::Turn, *u),
                Held::Slide(s) => (MotionKind::Slide, *s),
            };
            let k = match groups
                .iter()
                .position(|g| g.0 == kind && g.1.dot(&d).abs() >= cos)
            {
                Some(k) => k,
                None => {
                    groups.push((kind, d, 0));
                    groups.len() - 1
                }
            };
            if !seen.contains(&k) {
                seen.push(k);
                groups[k].2 += 1;
            }
        }
    }
    let mut unfixed_motions: Vec<Unfixed> = groups
        .iter()
        .map(|(kind, d, frames)| Unfixed {
            kind: *kind,
            axis_object: arr(d),
            frames: *frames,
            share: *frames as f64 / registered.max(1) as f64,
        })
        .collect();
    unfixed_motions.sort_by_key(|m| std::cmp::Reverse(m.frames));
    let per_frame = recs
        .iter()
        .filter(|r| !r.unobserved.is_empty())
        .map(|r| FrameUnfixed {
            t: r.t,
            turns: r
                .unobserved
                .iter()
                .filter_map(|h| match h {
                    Held::Turn(u) => Some(arr(u)),
                    Held::Slide(_) => None,
                })
                .collect(),
            slides: r
                .unobserved
                .iter()
                .filter_map(|h| match h {
                    Held::Slide(s) => Some(arr(s)),
                    Held::Turn(_) => None,
                })
                .collect(),
        })
        .collect();
    Observability {
        ratio,
        frames_registered: registered,
        frames_with_unfixed_motion: with_unfixed,
        unfixed_motions,
        per_frame,
    }
}
