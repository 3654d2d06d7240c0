//! The running count of a replay, frame by frame: what the tracker did
//! (tracked, no region, failed or rejected registrations, refinements from
//! the seed, held motions, lost episodes and re-acquisitions), when the
//! object was first in view and first locked, the cold starts, and how the
//! detector's boxes were used. [`Tally::record`] turns each tracker output
//! into the frame's [`FrameRec`]. Serialises with `pose-replay --json`'s
//! keys. Owns the counting; not the decoding of the frames.

use serde::Serialize;

use super::FrameRec;
use crate::perception::ekf::TrackState;
use crate::perception::tracker::{Measurement, RegionSource, TrackOutput};

/// How the detector's boxes were used.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct DetectorTally {
    /// Frames whose region was the detector's box.
    pub frames_with_box: usize,
    /// Frames the detector found no box of the class on.
    pub frames_detector_missed: usize,
    /// Frames whose region came from elsewhere (the prediction).
    pub frames_fallback: usize,
    /// Boxes ignored as off the prediction.
    pub boxes_ignored: usize,
}

/// The counts of a replay so far.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct Tally {
    /// Frames run through the tracker.
    pub frames: usize,
    /// Of those, frames it was Tracking after.
    pub frames_tracked: usize,
    /// Frames without a region to look in.
    pub frames_without_region: usize,
    /// Frames whose registration failed.
    pub frames_registration_failed: usize,
    /// Frames refined from the seed alone (the ICP fit refused).
    pub frames_refined_from_seed: usize,
    /// Measurements the filter's gate rejected.
    pub measurements_rejected: usize,
    /// Times the track was lost.
    pub lost_episodes: usize,
    /// Times it was found again.
    pub reacquisitions: usize,
    /// Frames with a motion held at the prediction.
    pub frames_held: usize,
    /// When the object was first in view (s), by the truth.
    pub first_visible_s: Option<f64>,
    /// When the track first locked (s).
    pub first_lock_s: Option<f64>,
    /// Seconds of each cold start.
    #[serde(skip)]
    pub cold_start_s: Vec<f64>,
    /// The detector's part, when there is one.
    #[serde(skip)]
    pub detector: DetectorTally,
    /// Frames since the last re-acquisition, while Tracking.
    #[serde(skip)]
    since_reacquired: Option<usize>,
}

impl Tally {
    /// Counts the tracker's output `out` for the frame at `t`;
    /// `truth_in_view`: the truth projects into the image; `detector`: a
    /// detector is in use. The frame's record for scoring.
    pub fn record(
        &mut self,
        t: f64,
        out: &TrackOutput,
        truth_in_view: bool,
        detector: bool,
    ) -> FrameRec {
        self.frames += 1;
        if let Some((_, secs)) = out.cold_start {
            self.cold_start_s.push(secs);
        }
        if truth_in_view {
            self.first_visible_s.get_or_insert(t);
        }
        let tracking = out.state == TrackState::Tracking;
        if tracking {
            self.first_lock_s.get_or_insert(t);
            self.frames_tracked += 1;
        }
        if detector {
            match out.region_source {
                RegionSource::Hint => self.detector.frames_with_box += 1,
                _ => self.detector.frames_fallback += 1,
            }
            if out.hint_ignored {
                self.detector.boxes_ignored += 1;
            }
        }
        match out.measurement {
            Measurement::NoRegion => self.frames_without_region += 1,
            Measurement::RegistrationFailed => self.frames_registration_failed += 1,
            Measurement::Rejected { .. } => self.measurements_rejected += 1,
            Measurement::RefinedFromSeed { .. } => self.frames_refined_from_seed += 1,
            _ => {}
        }
        self.frames_held += usize::from(out.held > 0);
        if out.became_lost {
            self.lost_episodes += 1;
        }
        if out.reacquired {
            self.reacquisitions += 1;
            self.since_reacquired = Some(0);
        }
        if !tracking {
            self.since_reacquired = None; // the window ends when the track does
        }
        let rec = FrameRec {
            t,
            estimate: out.estimate,
            measured: out.measured.map(|m| m.0),
            registered: !matches!(
                out.measurement,
                Measurement::NoRegion | Measurement::RegistrationFailed
            ),
            unobserved: out.unobserved.clone(),
            tracking,
            // Settled: from the 5th frame after a re-acquisition on.
            settled: self.since_reacquired.is_some_and(|k| k >= 5),
        };
        if let Some(k) = self.since_reacquired.as_mut() {
            *k += 1;
        }
        rec
    }

    /// The time from first in view to first lock (s).
    pub fn lock_delay_s(&self) -> Option<f64> {
        self.first_visible_s
            .zip(self.first_lock_s)
            .map(|(a, b)| b - a)
    }
}
