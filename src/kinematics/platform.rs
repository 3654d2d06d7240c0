//! The dual-arm platform: two arms under the UAV body at the ARMS.md mount
//! offsets, the mount rotation, the keep-out box above the shoulders, and
//! sampled reachability (paper figure 2a).
//!
//! Owns: `body_from_arm_base` of each arm, the keep-out box, reach sampling
//! and voxel volumes. Does not own: collision between links (`collision`),
//! plotting (the `arm reach` subcommand).
//!
//! Body frame: x forward, y left, z up, origin at the manipulator frame of
//! the dual-arm controller. Both arm bases are turned by `Rx(180 deg)`: the
//! shoulder yaw axis points down, the arm hangs straight down at q = 0, and
//! J1 < 0 swings it forward (J1 = -90 deg points it straight ahead). The
//! keep-out box (rotors, frame, battery) spans x, y in [-0.40, 0.40] m and
//! z in [0.05, 0.30] m: it starts 1 cm above the arm base plates (z = 0.04)
//! and 7 cm above the shoulder pitch axes (z = -0.02), so every pose that
//! raises a link above the shoulders' plane by more than 7 cm is refused.

use std::collections::HashSet;

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

use super::chain::{Chain, Frames};
use super::ik::SplitMix64;

/// Left arm base in the body frame (m), from ARMS.md.
pub const LEFT_MOUNT_IN_BODY: [f64; 3] = [0.0, 0.1525, 0.04];
/// Right arm base in the body frame (m), from ARMS.md.
pub const RIGHT_MOUNT_IN_BODY: [f64; 3] = [0.0, -0.1525, 0.04];

/// An axis-aligned box in the body frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    /// Lower corner.
    pub min: Point3<f64>,
    /// Upper corner.
    pub max: Point3<f64>,
}

impl Aabb {
    /// Whether `p` lies inside (boundary included).
    pub fn contains(&self, p: &Point3<f64>) -> bool {
        (0..3).all(|k| p[k] >= self.min[k] && p[k] <= self.max[k])
    }
}

/// The mount rotation of both arm bases: `Rx(180 deg)` (arms hang down).
pub fn mount_rotation() -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI)
}

/// The keep-out box above the shoulders, body frame.
pub fn keep_out_box() -> Aabb {
    Aabb {
        min: Point3::new(-0.40, -0.40, 0.05),
        max: Point3::new(0.40, 0.40, 0.30),
    }
}

/// Two arms on the UAV body.
#[derive(Debug, Clone)]
pub struct DualArm {
    /// Arm models: `[left, right]`.
    pub arms: [Chain; 2],
    /// `body_from_arm_base` of `[left, right]`.
    pub body_from_base: [Isometry3<f64>; 2],
    /// Keep-out box in the body frame.
    pub keep_out_in_body: Aabb,
}

/// Reachability of the two arms, from random joint samples.
#[derive(Debug, Clone, PartialEq)]
pub struct Reach {
    /// Tool points (body frame) of accepted samples, per arm.
    pub tool_in_body: [Vec<Point3<f64>>; 2],
    /// Samples drawn per arm.
    pub samples: usize,
    /// Samples refused per arm because a link entered the keep-out box.
    pub refused: [usize; 2],
    /// Voxel edge used for the volumes (m).
    pub voxel: f64,
    /// Volume reached by each arm (m^3, occupied voxels).
    pub volume_m3: [f64; 2],
    /// Volume reached by both arms.
    pub both_m3: f64,
    /// Volume reached by both arms in front of (x > 0) and below (z < 0) the body.
    pub both_front_below_m3: f64,
}

impl DualArm {
    /// The hecatonquiros platform with the same arm model on both sides.
    pub fn hecatonquiros(arm: Chain) -> DualArm {
        let m = |t: [f64; 3]| {
            Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), mount_rotation())
        };
        DualArm {
            arms: [arm.clone(), arm],
            body_from_base: [m(LEFT_MOUNT_IN_BODY), m(RIGHT_MOUNT_IN_BODY)],
            keep_out_in_body: keep_out_box(),
        }
    }

    /// Both arm bases pitched forward by `deg` about the body's y axis at
    /// their mounts: the hanging arm (`q = 0`) then points `deg` ahead of
    /// straight down, and the whole workspace turns forward with it (the
    /// 4-DoF arms' grasps lie near the bottom of their reach, so this is
    /// what puts them in front of the camera; `arms.mount_pitch_deg`).
    pub fn with_mount_pitch(mut self, deg: f64) -> DualArm {
        let pitch = UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -deg.to_radians());
        for b in &mut self.body_from_base {
            b.rotation = pitch * b.rotation;
        }
        self
    }

    /// Whether any link origin, or the midpoint of two consecutive link
    /// origins, of `arm` at `q` lies in the keep-out box. The links whose
    /// origins sit at or above the base plate (they never move into the box:
    /// the base bodies) are skipped.
    pub fn violates_keep_out(&self, arm: usize, frames: &Frames) -> bool {
        let body_from_base = self.body_from_base[arm];
        let mut prev: Option<Point3<f64>> = None;
        for f in &frames.base_from_link {
            let p = body_from_base * Point3::from(f.translation.vector);
            let plate = body_from_base.translation.vector.z;
            if p.z < plate - 1e-9 || prev.is_some() {
                if self.keep_out_in_body.contains(&p) {
                    return true;
                }
                if let Some(q) = prev {
                    if self.keep_out_in_body.contains(&nalgebra::center(&p, &q)) {
                        return true;
                    }
                }
                prev = Some(p);
            }
        }
        false
    }

    /// Sample `n` random joint vectors per arm (deterministic from `seed`),
    /// keep those clear of the keep-out box, and measure the reached volume
    /// on a `voxel` grid.
    pub fn reach(&self, n: usize, voxel: f64, seed: u64) -> Reach {
        let mut rng = SplitMix64::new(seed);
        let mut pts: [Vec<Point3<f64>>; 2] = [Vec::new(), Vec::new()];
        let mut refused = [0; 2];
        let mut frames = Frames::default();
        for arm in 0..2 {
            let lim = self.arms[arm].limits(true);
            for _ in 0..n {
                let q = rng.joints(&lim);
                self.arms[arm].fk_into(&q, &mut frames);
                if self.violates_keep_out(arm, &frames) {
                    refused[arm] += 1;
                    continue;
                }
                pts[arm].push(
                    self.body_from_base[arm]
                        * Point3::from(frames.base_from_tool().translation.vector),
                );
            }
        }
        let key = |p: &Point3<f64>| {
            (
                (p.x / voxel).floor() as i64,
                (p.y / voxel).floor() as i64,
                (p.z / voxel).floor() as i64,
            )
        };
        let sets: Vec<HashSet<(i64, i64, i64)>> =
            pts.iter().map(|v| v.iter().map(key).collect()).collect();
        let v3 = voxel * voxel * voxel;
        let both: Vec<&(i64, i64, i64)> = sets[0].intersection(&sets[1]).collect();
        let front_below = both.iter().filter(|k| k.0 >= 0 && k.2 < 0).count();
        Reach {
            samples: n,
            refused,
            voxel,
            volume_m3: [sets[0].len() as f64 * v3, sets[1].len() as f64 * v3],
            both_m3: both.len() as f64 * v3,
            both_front_below_m3: front_below as f64 * v3,
            tool_in_body: pts,
        }
    }
}
