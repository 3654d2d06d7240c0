//! TUM trajectory files (`timestamp tx ty tz qx qy qz qw` per line, `#`
//! comments), the format of the TUM RGB-D benchmark and of evo: parsing
//! with the checks a user needs (finite numbers, strictly increasing stamps,
//! non-zero quaternions), and writing. [`parse`] is pure; [`read`] and
//! [`write`] touch the file. [`TumPose`] lists are the one stamped-pose
//! stream of the crate, and [`interpolate`] / [`interpolate_clamped`] the
//! one interpolation (linear + SLERP) that `report`, `sim::motion`,
//! `recording::tf` and `pose-replay` use. No alignment (`report` compares
//! trajectories).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};

/// One pose of a TUM file: time (s) and `world_from_frame`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TumPose {
    /// Seconds (any epoch).
    pub t: f64,
    /// The pose.
    pub pose: Isometry3<f64>,
}

/// Interpolate a pose at time `t` in a time-sorted list of stamped poses:
/// linear in position, SLERP in rotation between the two neighbours.
/// `None` outside the list's time span, or when the neighbours are more
/// than `max_gap` seconds apart (a motion-capture dropout: no truth there
/// rather than a made-up one).
pub fn interpolate(poses: &[TumPose], t: f64, max_gap: f64) -> Option<Isometry3<f64>> {
    let k = poses.partition_point(|p| p.t < t);
    if let Some(p) = poses.get(k) {
        if p.t == t {
            return Some(p.pose);
        }
    }
    if k == 0 || k >= poses.len() {
        return None;
    }
    let (a, b) = (&poses[k - 1], &poses[k]);
    if b.t - a.t > max_gap {
        return None;
    }
    let s = (t - a.t) / (b.t - a.t);
    let pos = a
        .pose
        .translation
        .vector
        .lerp(&b.pose.translation.vector, s);
    let rot = a.pose.rotation.slerp(&b.pose.rotation, s);
    Some(Isometry3::from_parts(Translation3::from(pos), rot))
}

/// The pose at `t`, clamped to the first and last sample outside their
/// span, any gap bridged; `None` only for an empty list.
pub fn interpolate_clamped(poses: &[TumPose], t: f64) -> Option<Isometry3<f64>> {
    let (first, last) = (poses.first()?, poses.last()?);
    if t <= first.t {
        return Some(first.pose);
    }
    if t >= last.t {
        return Some(last.pose);
    }
    interpolate(poses, t, f64::INFINITY)
}

/// What is wrong with a TUM file.
#[derive(Debug, thiserror::Error)]
pub enum TumProblem {
    /// The file could not be read or written.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// A line without 8 numbers.
    #[error("line {line}: expected 8 numbers (t tx ty tz qx qy qz qw), found {found} fields")]
    Fields {
        /// 1-based line number.
        line: usize,
        /// Fields found.
        found: usize,
    },
    /// A field that is not a finite number (NaN, inf, text).
    #[error("line {line}: field {field} ({text:?}) is not a finite number")]
    NotFinite {
        /// 1-based line number.
        line: usize,
        /// 1-based field.
        field: usize,
        /// The text.
        text: String,
    },
    /// A stamp not after the previous one.
    #[error("line {line}: timestamp {t} is not after the previous one ({previous}); stamps must increase")]
    Unsorted {
        /// 1-based line number.
        line: usize,
        /// This stamp.
        t: f64,
        /// The previous stamp.
        previous: f64,
    },
    /// A zero quaternion.
    #[error("line {line}: the quaternion is zero")]
    ZeroQuaternion {
        /// 1-based line number.
        line: usize,
    },
    /// No pose at all.
    #[error("no poses (only comments or blank lines)")]
    Empty,
}

/// A TUM file and what is wrong with it, one line.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct TumError {
    /// The file.
    pub path: PathBuf,
    /// The problem.
    pub problem: TumProblem,
}

/// Parse TUM text. Quaternions are normalised.
pub fn parse(text: &str) -> Result<Vec<TumPose>, TumProblem> {
    let mut out: Vec<TumPose> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        let l = raw.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let fields: Vec<&str> = l
            .split(|c: char| c.is_whitespace() || c == ',')
            .filter(|s| !s.is_empty())
            .collect();
        if fields.len() != 8 {
            return Err(TumProblem::Fields {
                line,
                found: fields.len(),
            });
        }
        let mut v = [0.0; 8];
        for (k, f) in fields.iter().enumerate() {
            match f.parse::<f64>() {
                Ok(x) if x.is_finite() => v[k] = x,
                _ => {
                    return Err(TumProblem::NotFinite {
                        line,
                        field: k + 1,
                        text: f.to_string(),
                    })
                }
            }
        }
        if let Some(p) = out.last() {
            if v[0] <= p.t {
                return Err(TumProblem::Unsorted {
                    line,
                    t: v[0],
                    previous: p.t,
                });
            }
        }
        let q = UnitQuaternion::try_new(Quaternion::new(v[7], v[4], v[5], v[6]), 1e-12)
            .ok_or(TumProblem::ZeroQuaternion { line })?;
        out.push(TumPose {
            t: v[0],
            pose: Isometry3::from_parts(Translation3::from(Vector3::new(v[1], v[2], v[3])), q),
        });
    }
    if out.is_empty() {
        return Err(TumProblem::Empty);
    }
    Ok(out)
}

/// Read and parse a TUM file.
pub fn read(path: &Path) -> Result<Vec<TumPose>, TumError> {
    let e = |problem| TumError {
        path: path.to_path_buf(),
        problem,
    };
    let text = std::fs::read_to_string(path).map_err(|x| e(x.into()))?;
    parse(&text).map_err(e)
}

/// TUM text for poses (stamps with 9 decimals, the rest with 9 significant
/// digits after the point).
pub fn format(poses: &[TumPose]) -> String {
    let mut s = String::new();
    for p in poses {
        let t = p.pose.translation.vector;
        let q = p.pose.rotation;
        let _ = writeln!(
            s,
            "{:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9} {:.9}",
            p.t, t.x, t.y, t.z, q.i, q.j, q.k, q.w
        );
    }
    s
}

/// Write poses as a TUM file, atomically.
pub fn write(path: &Path, poses: &[TumPose]) -> Result<(), TumError> {
    crate::fs::write_atomic(path, format(poses).as_bytes()).map_err(|x| TumError {
        path: path.to_path_buf(),
        problem: x.into(),
    })
}
