//! Arm models, forward kinematics, Jacobians and damped-least-squares IK for
//! the hecatonquiros arms of the paper (and any serial arm given as a DH
//! table, an offset chain or a URDF).
//!
//! Owns: pure kinematics maths. Three descriptions, one [`Chain`] type:
//! - [`dh`]: Denavit-Hartenberg tables (standard or modified, JSON);
//! - [`chain`]: fixed offsets and joint axes (the form of ARMS.md), FK of
//!   every link frame, the geometric Jacobian, manipulability;
//! - [`urdf`]: URDF text (urdf-rs).
//!
//! Plus [`ik`] (DLS, paper eqs. 7-9), [`platform`] (two arms on the UAV,
//! keep-out box, reachability) and [`hecatonquiros`] (the built-in arms from
//! the `models/` files, and the ARMS.md tables as offset steps).
//! [`model_file`] is the only file I/O here (reading model files).
//! Does not own: collision shapes, planning, servo loops, plotting.
//!
//! Names: poses are `a_from_b` (`base_from_tool`), lengths in metres,
//! angles in radians unless a name says `_deg`.

pub mod chain;
pub mod dh;
pub mod hecatonquiros;
pub mod ik;
pub mod model_file;
pub mod platform;
pub mod urdf;

pub use chain::{Chain, Frames, JointKind, Link};
pub use ik::{IkOptions, IkSolution, IkSolver, Task};

/// Why a model, a joint vector or a target was rejected. Display is one line.
#[derive(Debug, thiserror::Error)]
pub enum KinematicsError {
    /// A model file or built-in model is malformed (`origin` is the file).
    #[error("{origin}: {problem}")]
    Model {
        /// File path or built-in name.
        origin: String,
        /// What is wrong, and where.
        problem: String,
    },
    /// A model file could not be read.
    #[error("{origin}: {source}")]
    Io {
        /// File path.
        origin: String,
        /// The I/O error.
        source: std::io::Error,
    },
    /// Wrong number of joint values.
    #[error("expected {expected} joint values, got {got}")]
    JointCount {
        /// The chain's DoF.
        expected: usize,
        /// Values given.
        got: usize,
    },
    /// A joint value outside its limits.
    #[error("joint {joint} = {value:.6} rad is outside its limits [{lower:.6}, {upper:.6}] rad")]
    JointOutOfLimits {
        /// Joint name.
        joint: String,
        /// The value given.
        value: f64,
        /// Lower limit.
        lower: f64,
        /// Upper limit.
        upper: f64,
    },
    /// A NaN or infinite number where a finite one is needed.
    #[error("{0} is not finite")]
    NotFinite(String),
    /// A quaternion whose norm is not 1 (within 1e-6).
    #[error("quaternion (x, y, z, w) has norm {norm:.9}, not 1 (within 1e-6): normalise it")]
    NonUnitQuaternion {
        /// Its norm.
        norm: f64,
    },
    /// Neither a built-in arm name nor a model file.
    #[error("unknown arm {0:?}: use 4dof, 6dof, or a .dh.json / .urdf file")]
    UnknownArm(String),
}

/// A pose from x, y, z and a quaternion in ROS order (x, y, z, w), rejecting
/// non-finite values and quaternions whose norm is off 1 by more than 1e-6.
pub fn pose_from_xyz_quat(v: [f64; 7]) -> Result<nalgebra::Isometry3<f64>, KinematicsError> {
    if v.iter().any(|x| !x.is_finite()) {
        return Err(KinematicsError::NotFinite("pose".into()));
    }
    let q = nalgebra::Quaternion::new(v[6], v[3], v[4], v[5]);
    let norm = q.norm();
    if (norm - 1.0).abs() > 1e-6 {
        return Err(KinematicsError::NonUnitQuaternion { norm });
    }
    Ok(nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(v[0], v[1], v[2]),
        nalgebra::UnitQuaternion::new_normalize(q),
    ))
}

/// x, y, z, qx, qy, qz, qw of a pose (ROS order, qw >= 0).
pub fn pose_to_xyz_quat(p: &nalgebra::Isometry3<f64>) -> [f64; 7] {
    let t = p.translation.vector;
    let q = p.rotation.coords; // (i, j, k, w)
    let s = if q.w < 0.0 { -1.0 } else { 1.0 };
    [t.x, t.y, t.z, s * q.x, s * q.y, s * q.z, s * q.w]
}
