//! Where to hold an object for the arms (issue 18: the 4-DoF arms' grasps
//! exist only in a thin part of their reach): a search over hold poses in
//! the body frame (the object `x` ahead and `z` above or below the mounts,
//! centred between the arms, turned by a heading about z), each scored by
//! the dual grasps (`Planner::plan`'s force-closure pairs) at the hold and
//! at the ends of the hover's sway about it. The hold a scenario should
//! use is the one whose worst sway pose keeps the most pairs
//! (`arms.grasp_position`, `arms.grasp_yaw_deg`; `aerograsp hold`).
//!
//! Owns the grid, the sway envelope and the scores. Does not own the
//! planning (`rank`) or what the mission does with the hold.

use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Serialize;

use super::{ObjectModel, Planner, PROMISING_POOL};

/// The hold poses to try.
#[derive(Debug, Clone, PartialEq)]
pub struct HoldGrid {
    /// Distances ahead of the mounts (m).
    pub x: Vec<f64>,
    /// Heights relative to the body origin (m).
    pub z: Vec<f64>,
    /// Headings of the object's x axis in the body frame (deg).
    pub yaw_deg: Vec<f64>,
}

/// How far the hover moves the object about its hold (the scenario's
/// oscillation: 5 cm / 1 Hz gives about these).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sway {
    /// Half-amplitudes along body x, y, z (m).
    pub m: [f64; 3],
    /// Half-amplitude of the heading (deg).
    pub yaw_deg: f64,
}

impl Default for Sway {
    fn default() -> Self {
        Sway {
            m: [0.025, 0.05, 0.025],
            yaw_deg: 10.0,
        }
    }
}

/// One hold and how its grasps fare.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct HoldScore {
    /// The object's position in the body frame (m).
    pub position: [f64; 3],
    /// Its heading (deg).
    pub yaw_deg: f64,
    /// Force-closure dual grasps at the hold.
    pub at_hold: usize,
    /// The fewest at any end of the sway (the hold's own included).
    pub worst: usize,
    /// Their mean over the hold and the sway's ends.
    pub mean: f64,
}

fn pose(p: [f64; 3], yaw_deg: f64) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[0], p[1], p[2]),
        UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians()),
    )
}

impl Planner {
    /// Force-closure dual grasps of `object` at `body_from_object`, among
    /// the [`PROMISING_POOL`] most promising collision-free pairs (a count,
    /// so no ranking bound may leave pairs out).
    pub fn dual_grasps_at(&self, object: &ObjectModel, body_from_object: &Isometry3<f64>) -> usize {
        self.plan_with_pool(object, body_from_object, 1, PROMISING_POOL)
            .1
            .force_closure_pairs
    }

    /// Score every hold of `grid` at the hold itself, then the `keep`
    /// best of those over the sway's ends (each axis' two, the heading's
    /// two, two opposite corners); best first (the most at the worst sway
    /// pose, then the most on average).
    pub fn search_hold(
        &self,
        object: &ObjectModel,
        grid: &HoldGrid,
        sway: &Sway,
        keep: usize,
    ) -> Vec<HoldScore> {
        use rayon::prelude::*;
        let holds: Vec<([f64; 3], f64)> = grid
            .x
            .iter()
            .flat_map(|&x| {
                grid.z
                    .iter()
                    .flat_map(move |&z| grid.yaw_deg.iter().map(move |&y| ([x, 0.0, z], y)))
            })
            .collect();
        let mut first: Vec<(usize, [f64; 3], f64)> = holds
            .par_iter()
            .map(|&(p, y)| (self.dual_grasps_at(object, &pose(p, y)), p, y))
            .collect();
        first.sort_by_key(|h| std::cmp::Reverse(h.0));
        first.retain(|h| h.0 > 0);
        first.truncate(keep);
        let [sx, sy, sz] = sway.m;
        let ends: Vec<([f64; 3], f64)> = vec![
            ([sx, 0.0, 0.0], 0.0),
            ([-sx, 0.0, 0.0], 0.0),
            ([0.0, sy, 0.0], 0.0),
            ([0.0, -sy, 0.0], 0.0),
            ([0.0, 0.0, sz], 0.0),
            ([0.0, 0.0, -sz], 0.0),
            ([0.0, 0.0, 0.0], sway.yaw_deg),
            ([0.0, 0.0, 0.0], -sway.yaw_deg),
            ([sx, sy, sz], 0.0),
            ([-sx, -sy, -sz], 0.0),
        ];
        let mut out: Vec<HoldScore> = first
            .par_iter()
            .map(|&(at, p, y)| {
                let counts: Vec<usize> = ends
                    .iter()
                    .map(|(d, dy)| {
                        let q = [p[0] + d[0], p[1] + d[1], p[2] + d[2]];
                        self.dual_grasps_at(object, &pose(q, y + dy))
                    })
                    .chain([at])
                    .collect();
                HoldScore {
                    position: p,
                    yaw_deg: y,
                    at_hold: at,
                    worst: counts.iter().copied().min().unwrap_or(0),
                    mean: counts.iter().sum::<usize>() as f64 / counts.len() as f64,
                }
            })
            .collect();
        out.sort_by(|a, b| {
            b.worst
                .cmp(&a.worst)
                .then(b.mean.total_cmp(&a.mean))
                .then(b.at_hold.cmp(&a.at_hold))
        });
        out
    }
}
