//! MAVLink's frames against ours: NED (x north, y east, z down) and FRD
//! (forward, right, down) against ENU and FLU (module doc of `mavlink`).
//! Owns: the maps. Does not own the link.

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};

/// The swap of NED and ENU (its own inverse).
pub fn swap(v: Vector3<f64>) -> Vector3<f64> {
    Vector3::new(v.y, v.x, -v.z)
}

/// `R_enu_flu` of a MAVLink attitude `R_ned_frd`.
pub fn enu_flu_from_ned_frd(q: &UnitQuaternion<f64>) -> UnitQuaternion<f64> {
    let c = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let d = Matrix3::from_diagonal(&Vector3::new(1.0, -1.0, -1.0));
    let r = c * q.to_rotation_matrix().matrix() * d;
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r))
}

/// The NED heading of an ENU heading (and back: the map is its own inverse).
pub fn yaw_ned_of_enu(yaw: f64) -> f64 {
    let y = std::f64::consts::FRAC_PI_2 - yaw;
    (y + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}
