//! Motion of the simulated world: the object's trajectory
//! ([`ObjectTrajectory`], parsed from a `--trajectory` SPEC by
//! [`parse_spec`]), the hovering UAV with its oscillation ([`Hover`]), the
//! camera mount ([`body_from_camera_default`]) and motion-capture noise
//! ([`mocap_noise`]). All poses are `a_from_b` isometries in the world
//! (mocap) frame, z up; times in seconds from the start of the sequence.
//!
//! The default layout: the UAV body hovers at world (0, 0, 1.5) m facing
//! +x (body frame x forward, y left, z up); the camera is 0.10 m ahead of
//! and 0.05 m below the body origin, looking along +x (optical frame z
//! forward, x right, y down), so it sits at world (0.10, 0, 1.45) and the
//! point 1 m in front of it is world (1.10, 0, 1.45), the default object
//! position.

use std::f64::consts::TAU;
use std::path::PathBuf;

use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

use super::rng::Rng;
use super::SimError;
use crate::recording::tum::TumPose;

/// World position of the hovering body (m).
pub const HOVER_POSITION: [f64; 3] = [0.0, 0.0, 1.5];

/// World position 1 m in front of the hover camera: the default object spot.
pub const DEFAULT_OBJECT_POSITION: [f64; 3] = [1.10, 0.0, 1.45];

/// The camera mount: 0.10 m forward, 0.05 m down, optical axis along body +x.
pub fn body_from_camera_default() -> Isometry3<f64> {
    // Columns: the optical axes in body coordinates (x right = -y_body,
    // y down = -z_body, z forward = +x_body).
    let m = Matrix3::new(0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0);
    let r = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    Isometry3::from_parts(Translation3::new(0.10, 0.0, -0.05), r)
}

/// Where the object is over time (`world_from_object`).
#[derive(Debug, Clone, PartialEq)]
pub enum ObjectTrajectory {
    /// Fixed.
    Static(Isometry3<f64>),
    /// Constant velocity from a start pose (orientation fixed).
    Linear {
        /// Pose at t = 0.
        start: Isometry3<f64>,
        /// m/s in the world frame.
        velocity: Vector3<f64>,
    },
    /// A circle in the world's vertical y-z plane (facing the hover camera),
    /// starting at `center + (0, radius, 0)`, counter-clockwise seen from
    /// the camera; orientation fixed.
    Circle {
        /// Centre (world).
        center: Point3<f64>,
        /// Radius (m).
        radius: f64,
        /// Seconds per turn.
        period_s: f64,
        /// The fixed orientation.
        rotation: UnitQuaternion<f64>,
    },
    /// Samples played from their first stamp (t = 0), interpolated
    /// (linear in position, SLERP in rotation); after the last sample the
    /// last pose holds.
    Samples(Vec<TumPose>),
}

impl ObjectTrajectory {
    /// A TUM trajectory moved so that its first pose lands on `anchor`: the
    /// object follows the file's motion relative to its first pose
    /// (`anchor * first^-1 * pose(t)`), from time 0.
    pub fn from_tum(poses: &[TumPose], anchor: &Isometry3<f64>) -> ObjectTrajectory {
        let Some(first) = poses.first() else {
            return ObjectTrajectory::Static(*anchor);
        };
        let shift = anchor * first.pose.inverse();
        ObjectTrajectory::Samples(
            poses
                .iter()
                .map(|p| TumPose {
                    t: p.t - first.t,
                    pose: shift * p.pose,
                })
                .collect(),
        )
    }

    /// `world_from_object` at time `t` (s).
    pub fn world_from_object(&self, t: f64) -> Isometry3<f64> {
        match self {
            ObjectTrajectory::Static(p) => *p,
            ObjectTrajectory::Linear { start, velocity } => Isometry3::from_parts(
                Translation3::from(start.translation.vector + velocity * t),
                start.rotation,
            ),
            ObjectTrajectory::Circle {
                center,
                radius,
                period_s,
                rotation,
            } => {
                let a = TAU * t / period_s;
                let p = center + Vector3::new(0.0, radius * a.cos(), radius * a.sin());
                Isometry3::from_parts(Translation3::from(p.coords), *rotation)
            }
            ObjectTrajectory::Samples(s) => interpolate(s, t),
        }
    }
}

/// The pose at `t` between samples (clamped to the first and last;
/// identity for no sample): `recording::tum::interpolate_clamped`.
pub fn interpolate(samples: &[TumPose], t: f64) -> Isometry3<f64> {
    crate::recording::tum::interpolate_clamped(samples, t).unwrap_or_else(Isometry3::identity)
}

/// A `--trajectory` SPEC before any file is read.
#[derive(Debug, Clone, PartialEq)]
pub enum TrajectorySpec {
    /// A trajectory given in full.
    Ready(ObjectTrajectory),
    /// `tum:FILE`: read the file (recording::tum::read), then
    /// [`ObjectTrajectory::from_tum`] with the default object pose.
    Tum(PathBuf),
}

/// The SPEC syntax, for help texts and errors.
pub const SPEC_SYNTAX: &str = "static:X,Y,Z | linear:X,Y,Z,VX,VY,VZ | circle:CX,CY,CZ,RADIUS,PERIOD | front:DISTANCE | tum:FILE (metres, seconds, world frame)";

/// Parse a trajectory SPEC (see [`SPEC_SYNTAX`]): `static:x,y,z`,
/// `linear:x,y,z,vx,vy,vz`, `circle:cx,cy,cz,radius,period`,
/// `front:d` (static, d metres in front of the hover camera) or
/// `tum:FILE`. Positions are in the world frame; the object keeps the
/// world's orientation (identity) except along a TUM trajectory.
pub fn parse_spec(spec: &str) -> Result<TrajectorySpec, SimError> {
    let bad = |why: String| SimError::Spec {
        spec: spec.to_string(),
        why,
    };
    let (kind, rest) = spec
        .split_once(':')
        .ok_or_else(|| bad(format!("expected KIND:VALUES, one of {SPEC_SYNTAX}")))?;
    if kind == "tum" {
        if rest.is_empty() {
            return Err(bad("tum: needs a file name".into()));
        }
        return Ok(TrajectorySpec::Tum(PathBuf::from(rest)));
    }
    let nums: Vec<f64> = rest
        .split(',')
        .map(|s| {
            s.trim()
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| bad(format!("{s:?} is not a finite number")))
        })
        .collect::<Result<_, _>>()?;
    let want = |n: usize| {
        if nums.len() == n {
            Ok(())
        } else {
            Err(bad(format!("{kind} takes {n} numbers, got {}", nums.len())))
        }
    };
    let at = |x: f64, y: f64, z: f64| Isometry3::translation(x, y, z);
    let t = match kind {
        "static" => {
            want(3)?;
            ObjectTrajectory::Static(at(nums[0], nums[1], nums[2]))
        }
        "front" => {
            want(1)?;
            if nums[0] <= 0.0 {
                return Err(bad("the distance must be positive".into()));
            }
            let cam =
                Isometry3::translation(HOVER_POSITION[0], HOVER_POSITION[1], HOVER_POSITION[2])
                    * body_from_camera_default();
            let p = cam * Point3::new(0.0, 0.0, nums[0]);
            ObjectTrajectory::Static(at(p.x, p.y, p.z))
        }
        "linear" => {
            want(6)?;
            ObjectTrajectory::Linear {
                start: at(nums[0], nums[1], nums[2]),
                velocity: Vector3::new(nums[3], nums[4], nums[5]),
            }
        }
        "circle" => {
            want(5)?;
            if nums[3] <= 0.0 || nums[4] <= 0.0 {
                return Err(bad("radius and period must be positive".into()));
            }
            ObjectTrajectory::Circle {
                center: Point3::new(nums[0], nums[1], nums[2]),
                radius: nums[3],
                period_s: nums[4],
                rotation: UnitQuaternion::identity(),
            }
        }
        _ => return Err(bad(format!("unknown kind {kind:?}; one of {SPEC_SYNTAX}"))),
    };
    Ok(TrajectorySpec::Ready(t))
}

/// The hovering UAV: a fixed set point plus an oscillation of amplitude
/// `amplitude_m` at `frequency_hz` (a hover that wobbles in the wind):
/// with w = 2 pi f t and A the amplitude, the body is displaced by
/// A * (0.5 sin(w + 1.3), sin w, 0.5 sin(2w + 0.4)) and turned by roll
/// 1.5 deg * s * sin(w + 0.7), pitch 1.0 deg * s * sin(w + 2.1), yaw
/// 0.5 deg * s * sin(0.5 w) with s = A / 0.05 m (so 5 cm of sway comes
/// with 1.5 degrees of roll).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hover {
    /// Set point of the body (world).
    pub position: Point3<f64>,
    /// Heading about world z (rad).
    pub yaw: f64,
    /// Oscillation amplitude (m).
    pub amplitude_m: f64,
    /// Oscillation frequency (Hz).
    pub frequency_hz: f64,
}

impl Default for Hover {
    fn default() -> Self {
        Hover {
            position: Point3::from(HOVER_POSITION),
            yaw: 0.0,
            amplitude_m: 0.0,
            frequency_hz: 0.0,
        }
    }
}

impl Hover {
    /// `world_from_body` at time `t` (s).
    pub fn world_from_body(&self, t: f64) -> Isometry3<f64> {
        let a = self.amplitude_m;
        let w = TAU * self.frequency_hz * t;
        let s = a / 0.05;
        let offset = a * Vector3::new(0.5 * (w + 1.3).sin(), w.sin(), 0.5 * (2.0 * w + 0.4).sin());
        let deg = std::f64::consts::PI / 180.0;
        let roll = 1.5 * deg * s * (w + 0.7).sin();
        let pitch = 1.0 * deg * s * (w + 2.1).sin();
        let yaw = self.yaw + 0.5 * deg * s * (0.5 * w).sin();
        Isometry3::from_parts(
            Translation3::from(self.position.coords + offset),
            UnitQuaternion::from_euler_angles(roll, pitch, yaw),
        )
    }
}

/// A motion-capture measurement of `truth`: Gaussian position noise of
/// `position_sigma_m` per axis and a rotation by a random axis-angle vector
/// with `rotation_sigma_rad` per component.
pub fn mocap_noise(
    truth: &Isometry3<f64>,
    position_sigma_m: f64,
    rotation_sigma_rad: f64,
    rng: &mut Rng,
) -> Isometry3<f64> {
    let dp = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * position_sigma_m;
    let dr = Vector3::new(rng.normal(), rng.normal(), rng.normal()) * rotation_sigma_rad;
    Isometry3::from_parts(
        Translation3::from(truth.translation.vector + dp),
        UnitQuaternion::from_scaled_axis(dr) * truth.rotation,
    )
}
