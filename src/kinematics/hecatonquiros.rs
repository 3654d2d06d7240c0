//! The built-in hecatonquiros arms: `4dof` (base arm + strong gripper, used
//! in flight) and `6dof` (base arm + 2-DoF wrist), loaded from the same
//! `models/*.urdf` files users can copy, plus the ARMS.md tables as
//! [`OffsetStep`]s (the independent reference the tests compare against).
//!
//! Owns: built-in names and their data. Does not own: parsing (`urdf.rs`),
//! the dual-arm platform (`platform.rs`).

use super::chain::{chain_from_offsets, Axis, Chain, OffsetStep};
use super::{urdf, KinematicsError};

/// URDF text of the 4-DoF arm (`models/arm_4dof.urdf`).
pub const ARM_4DOF_URDF: &str = include_str!("../../models/arm_4dof.urdf");
/// URDF text of the 6-DoF arm (`models/arm_6dof.urdf`).
pub const ARM_6DOF_URDF: &str = include_str!("../../models/arm_6dof.urdf");
/// DH text of the 4-DoF arm (`models/arm_4dof.dh.json`).
pub const ARM_4DOF_DH: &str = include_str!("../../models/arm_4dof.dh.json");
/// DH text of the 6-DoF arm (`models/arm_6dof.dh.json`).
pub const ARM_6DOF_DH: &str = include_str!("../../models/arm_6dof.dh.json");

/// The built-in arm called `name` (`4dof` or `6dof`), or `None` for other names.
pub fn builtin(name: &str) -> Option<Result<Chain, KinematicsError>> {
    match name {
        "4dof" => Some(urdf::chain_from_urdf_str(ARM_4DOF_URDF, "built-in 4dof")),
        "6dof" => Some(urdf::chain_from_urdf_str(ARM_6DOF_URDF, "built-in 6dof")),
        _ => None,
    }
}

fn step(
    body: &str,
    t: [f64; 3],
    rot: &[(Axis, f64)],
    joint: Option<(&str, [f64; 3], (f64, f64))>,
) -> OffsetStep {
    OffsetStep {
        body: body.into(),
        translation: t,
        rotations_deg: rot.to_vec(),
        joint: joint.map(|(n, a, l)| (n.to_string(), a, l)),
    }
}

fn base_arm(wide: bool) -> Vec<OffsetStep> {
    let (j0, j1, j2, j3) = if wide {
        (
            (-110.0, 110.0),
            (-110.0, 110.0),
            (-110.0, 110.0),
            (-110.0, 110.0),
        )
    } else {
        (
            (-90.0, 90.0),
            (-100.0, 30.0),
            (-15.0, 150.0),
            (-110.0, 110.0),
        )
    };
    vec![
        step(
            "bottom",
            [0.0, 0.0, 0.03],
            &[],
            Some(("J0", [0.0, 0.0, -1.0], j0)),
        ),
        step(
            "link1",
            [0.0, 0.0, 0.03],
            &[(Axis::X, -90.0), (Axis::Y, -90.0), (Axis::Z, 180.0)],
            Some(("J1", [0.0, 0.0, 1.0], j1)),
        ),
        step(
            "link2",
            [0.148, 0.0, 0.0],
            &[],
            Some(("J2", [0.0, 0.0, 1.0], j2)),
        ),
        step(
            "effector_connector",
            [0.06, 0.0, 0.0],
            &[(Axis::Y, 90.0)],
            Some(("J3", [0.0, 0.0, -1.0], j3)),
        ),
    ]
}

/// ARMS.md's 4-DoF arm with the strong gripper, step by step (base = "top").
pub fn arms_md_4dof_steps() -> Vec<OffsetStep> {
    let mut s = base_arm(false);
    s.push(step("wrist", [0.0, 0.0, 0.02], &[(Axis::Z, 90.0)], None));
    s.push(step("tool_point", [0.0, 0.0, 0.215], &[], None));
    s
}

/// ARMS.md's 6-DoF arm, step by step (base = "top").
pub fn arms_md_6dof_steps() -> Vec<OffsetStep> {
    let mut s = base_arm(true);
    s.push(step("wrist1", [0.0; 3], &[], None));
    s.push(step(
        "wrist2",
        [0.0, 0.0, 0.115],
        &[(Axis::Y, -90.0)],
        Some(("J4", [0.0, 0.0, 1.0], (-100.0, 100.0))),
    ));
    s.push(step(
        "wrist3",
        [0.04, 0.0, 0.0],
        &[(Axis::Y, 90.0)],
        Some(("J5", [0.0, 0.0, -1.0], (-100.0, 100.0))),
    ));
    s.push(step("tool_point", [-0.015, 0.0, 0.15], &[], None));
    s
}

/// The ARMS.md offset chain of `4dof` or `6dof` (not from the model files).
pub fn arms_md_chain(name: &str) -> Option<Result<Chain, KinematicsError>> {
    match name {
        "4dof" => Some(chain_from_offsets(
            "hecatonquiros_4dof_strong_gripper",
            &arms_md_4dof_steps(),
            vec![0.0; 4],
        )),
        "6dof" => Some(chain_from_offsets(
            "hecatonquiros_6dof",
            &arms_md_6dof_steps(),
            vec![0.0; 6],
        )),
        _ => None,
    }
}
