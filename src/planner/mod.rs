//! Dual-arm grasp planning (paper section 4.2): grasp candidates from the
//! contact database, per-arm feasibility (IK, joint limits, keep-out box,
//! collisions), dual pairing, quality, one ranked list, and cheap
//! re-checks at a new object pose for grasp switching.
//!
//! Owns: what a grasp is and how grasps are scored. Does not own: contacts
//! (`contact`), arm maths (`kinematics`), shapes (`collision`), wrench
//! maths (`quality`), or files.
//!
//! # Grasps
//! A single-arm grasp closes the jaws on an entry/exit pair of the database
//! (eq. 4) whose width fits the opening and whose contact normals lie within
//! the pads' friction cones about the closing axis (antipodal within
//! `atan(mu)`). Its tool frame has `x` along the closing axis, the origin
//! midway between the contacts and `z` (approach) perpendicular to `x`,
//! sampled at `roll_samples` angles about `x`; the pre-grasp pose backs off
//! `approach_distance` along `-z`.
//!
//! # Feasibility, per arm, at `body_from_object`
//! IK of the grasp and of the pre-grasp (6-DoF: full pose with restarts;
//! 4-DoF: the tool point fixes the approach axis, so the position task is
//! solved and the grasp is kept only when that approach is perpendicular to
//! the closing axis within `axis_tolerance`; the jaw roll then follows from
//! J3), joints within limits, no link in the keep-out box, no link or
//! gripper part (pads excepted) touching the object at the grasp, nothing
//! touching it at the pre-grasp.
//!
//! # Score
//! `score = epsilon / epsilon_ref + w_gravity * min(1, gravity_margin / margin_ref)
//!          + w_balance * balance + w_tolerance * tolerance`, with
//! `epsilon_ref = 0.1`, `margin_ref = mu`, `w_gravity = 0.5`,
//! `w_balance = 0.5`, `w_tolerance = 1`; only force-closure pairs are ranked.
//! `balance` (see `quality::load_sharing`) is 1 when the two grippers enclose
//! the centre of mass symmetrically, the paper's preference. `tolerance` is
//! the weaker gripper's `Gripper::jaw_tolerance` over its levels: 1 when
//! both jaw lines still grip with the tool 3 mm off or tilted 4.5 degrees
//! any way, 0 when one grips only at its exact pose (a thin edge, a normal
//! at the cone's rim), which the servo's millimetre of error under sway
//! then misses.

pub mod gripper;
pub mod hold;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::collision::{self, Capsule, ObjectShape};
use crate::contact::ContactSet;
use crate::kinematics::chain::{Chain, Frames};
use crate::kinematics::ik::{IkOptions, IkSolver, Task};
use crate::kinematics::platform::DualArm;
use crate::quality::{self, ContactModel, ContactPoint};

pub use gripper::{Gripper, GripperError, GripperPart};

mod check;
mod collide;
mod rank;
use collide::*;
pub use rank::PairScore;

/// A contact pair the gripper can close on, object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Index of the candidate in the list.
    pub id: usize,
    /// Hit indices (entry, exit) in the contact set.
    pub hits: (usize, usize),
    /// Jaw opening at contact (m).
    pub width: f64,
    /// Midpoint of the two contacts.
    pub center: Point3<f64>,
    /// Unit closing axis, from the first contact to the second.
    pub axis: Vector3<f64>,
    /// The two contacts with inward normals.
    pub contacts: [ContactPoint; 2],
}

/// Every antipodal pair of the contact set that fits the gripper.
pub fn candidates(set: &ContactSet, gripper: &Gripper) -> Vec<Candidate> {
    let cos_cone = (1.0 / (1.0 + gripper.mu * gripper.mu)).sqrt(); // cos(atan(mu))
    let mut out = Vec::new();
    for (k, lines) in set.lines.iter().enumerate() {
        for line in 0..lines.len() {
            for (a, b) in set.line_pairs(k, line) {
                let (ha, hb) = (&set.hits[a], &set.hits[b]);
                let pa = Vector3::from(ha.point);
                let pb = Vector3::from(hb.point);
                let d = pb - pa;
                let width = d.norm();
                if !gripper.fits(width) || width == 0.0 {
                    continue;
                }
                let axis = d / width;
                let n = |c: &crate::contact::Contact| {
                    Vector3::new(c.normal[0] as f64, c.normal[1] as f64, c.normal[2] as f64)
                };
                // inward normals: the pads push along +axis at a, -axis at b
                let (na, nb) = (-n(ha), -n(hb));
                if na.dot(&axis) < cos_cone || nb.dot(&-axis) < cos_cone {
                    continue;
                }
                out.push(Candidate {
                    id: out.len(),
                    hits: (a, b),
                    width,
                    center: Point3::from((pa + pb) / 2.0),
                    axis,
                    contacts: [
                        ContactPoint {
                            point: pa,
                            normal_in: na,
                        },
                        ContactPoint {
                            point: pb,
                            normal_in: nb,
                        },
                    ],
                });
            }
        }
    }
    out
}

/// The tool frame of candidate `c` at roll angle `roll` about the closing
/// axis: `object_from_tool`.
pub fn tool_frame(c: &Candidate, roll: f64) -> Isometry3<f64> {
    let x = c.axis;
    // a deterministic perpendicular: the axis least aligned with x
    let mut k = 0;
    for i in 1..3 {
        if x[i].abs() < x[k].abs() {
            k = i;
        }
    }
    let mut e = Vector3::zeros();
    e[k] = 1.0;
    let z0 = (e - x * x.dot(&e)).normalize();
    let y0 = z0.cross(&x);
    let z = z0 * roll.cos() + y0 * roll.sin();
    let y = z.cross(&x);
    let r = Rotation3::from_basis_unchecked(&[x, y, z]);
    Isometry3::from_parts(
        Translation3::from(c.center.coords),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// The pool of the mission's plans and the hold search's counts: the 60
/// collision-free pairs most promising by the weaker gripper's own Q1 and
/// the balance, scored exactly. Ranking every pair instead (the default of
/// [`PlannerOptions::quality_pool`], as `rank` does) gives the mission
/// higher-scored pairs with weaker single grips: on `clamp_moving`, 40
/// runs, 7 slips against 3 and 25.3 s to grasp against 19.9 s (both 100 %).
pub const PROMISING_POOL: usize = 60;

/// Planner settings (documented defaults).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PlannerOptions {
    /// 4-DoF: largest angle (rad) between the arm's approach axis and the
    /// plane perpendicular to the candidate's closing axis (the jaw line is
    /// then re-cast on the mesh and its contacts checked for friction).
    pub axis_tolerance: f64,
    /// Success tolerance on the tool position (m).
    pub position_tolerance: f64,
    /// Success tolerance on the tool orientation (rad).
    pub rotation_tolerance: f64,
    /// Random IK restarts per 6-DoF grasp.
    pub restarts: usize,
    /// Radius of the arm-link capsules (m).
    pub link_radius: f64,
    /// Safety margin of collision checks (m).
    pub margin: f64,
    /// Single grasps per arm carried into the dual pairing (best by
    /// single-grasp quality).
    pub pair_pool: usize,
    /// Friction cone edges of the quality model.
    pub cone_edges: usize,
    /// 0: every collision-free pair is ranked, exactly, by branch and bound
    /// on the top list. Otherwise only this many are scored (the best by
    /// the weaker gripper's own Q1 and balance; at least 3 x top), as the
    /// hold search counts force-closure pairs.
    pub quality_pool: usize,
    /// Check every candidate for feasibility, even a 6-DoF arm's once its
    /// pool is full (the pool is the same; only the counts and the time
    /// differ).
    pub count_every_feasible: bool,
}

impl Default for PlannerOptions {
    fn default() -> Self {
        PlannerOptions {
            axis_tolerance: 25f64.to_radians(),
            position_tolerance: 1e-3,
            rotation_tolerance: 2f64.to_radians(),
            restarts: 3,
            link_radius: 0.02,
            margin: 0.0,
            pair_pool: 40,
            cone_edges: 8,
            quality_pool: 0,
            count_every_feasible: false,
        }
    }
}

/// Why a single-arm grasp was refused (counted in [`PlanStats::rejected`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Reject {
    /// The grasp point is beyond the arm's reach.
    OutOfReach,
    /// IK of the grasp pose did not converge (within limits).
    NoIk,
    /// 4-DoF: the approach the position imposes is not perpendicular enough
    /// to the closing axis.
    ApproachAxis,
    /// 4-DoF: the re-cast jaw line misses, does not fit or slips.
    JawLine,
    /// A link enters the keep-out box.
    KeepOut,
    /// A link or gripper part (pads excepted) touches the object at the grasp.
    CollisionAtGrasp,
    /// IK of the pre-grasp pose failed or it enters the keep-out box.
    NoApproach,
    /// Something touches the object at the pre-grasp pose.
    CollisionAtApproach,
}

/// Where a single-arm check starts: the IK seed (home when `None`) and,
/// for a re-check, the one (roll, jaws swapped) sample to try.
#[derive(Debug, Clone, Copy, Default)]
pub struct Start<'a> {
    /// Warm-start joints.
    pub seed: Option<&'a [f64]>,
    /// Only this roll sample.
    pub only: Option<(f64, bool)>,
}

/// A feasible single-arm grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmGrasp {
    /// Which candidate.
    pub candidate: usize,
    /// 0 left, 1 right.
    pub arm: usize,
    /// Roll sample used (6-DoF) or the roll the arm imposes (4-DoF), rad.
    pub roll: f64,
    /// Whether the jaws are swapped (a half turn about the approach axis).
    pub swapped: bool,
    /// Tool frame at the grasp, object frame.
    pub object_from_tool: Isometry3<f64>,
    /// Joints at the grasp.
    pub joints: Vec<f64>,
    /// Joints at the pre-grasp (approach) pose.
    pub approach_joints: Vec<f64>,
    /// Link and gripper capsules at the grasp (body frame), for arm-arm checks.
    pub capsules_grasp: Vec<Capsule>,
    /// Link and gripper capsules at the pre-grasp (body frame).
    pub capsules_approach: Vec<Capsule>,
    /// Ferrari-Canny Q1 of this gripper's two contacts alone.
    pub single_epsilon: f64,
    /// Where the pads touch (object frame, inward normals): the candidate's
    /// contacts, or for a 4-DoF arm those of the jaw line the arm can take.
    pub contacts: [ContactPoint; 2],
    /// Jaw opening at contact (m).
    pub width: f64,
    /// Steps of tool error the jaw rule survives at this grasp
    /// ([`Gripper::jaw_tolerance`]); found by the plan (0 until then), and
    /// carried over by a re-check.
    pub jaw_tolerance: usize,
}

/// A ranked dual grasp.
#[derive(Debug, Clone, PartialEq)]
pub struct DualGrasp {
    /// Rank, 1 = best.
    pub rank: usize,
    /// Total score (see the module docs).
    pub score: f64,
    /// Left and right grasps.
    pub arms: [ArmGrasp; 2],
    /// Quality of the four contacts.
    pub quality: quality::Quality,
    /// Share of the weight on the right arm and its balance term.
    pub load_share: (f64, f64),
}

/// Counts and stage times of one plan.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct PlanStats {
    /// Candidate contact pairs.
    pub candidates: usize,
    /// Candidates checked for feasibility, both arms (a 6-DoF arm stops
    /// once its pool is full).
    pub checked_candidates: usize,
    /// Feasible single grasps found, left.
    pub feasible_left: usize,
    /// Feasible single grasps, right.
    pub feasible_right: usize,
    /// Dual pairs examined.
    pub pairs: usize,
    /// Of them, free of arm-arm collision.
    pub collision_free_pairs: usize,
    /// Of the pairs whose exact quality was computed, force closure.
    pub force_closure_pairs: usize,
    /// Collision-free pairs not scored exactly: certainly below the top
    /// list by the bound (every-pair ranking), or outside the pool.
    pub bounded_out: usize,
    /// Seconds: candidate generation.
    pub candidates_s: f64,
    /// Seconds: per-arm feasibility.
    pub feasibility_s: f64,
    /// Seconds: pairing and quality.
    pub quality_s: f64,
    /// Single-arm grasp poses checked (candidate x roll x jaw assignment).
    pub feasibility_checks: usize,
    /// Dual-grasp quality evaluations run.
    pub quality_evaluations: usize,
    /// Refused single-arm grasps by reason, both arms.
    pub rejected: std::collections::BTreeMap<String, usize>,
}

/// What the planner knows about an object, independent of its pose.
pub struct ObjectModel {
    /// Collision shape.
    pub shape: ObjectShape,
    /// Grasp candidates.
    pub candidates: Vec<Candidate>,
    /// Contact model for quality (centre of mass, torque scale, friction).
    pub contact_model: ContactModel,
    /// Ferrari-Canny Q1 of each candidate's two contacts alone (pose
    /// independent, computed once).
    pub single_epsilon: Vec<f64>,
}

/// The dual-arm planner: platform, gripper, options.
pub struct Planner {
    /// The two arms and the keep-out box.
    pub platform: DualArm,
    /// The gripper on both arms.
    pub gripper: Gripper,
    /// Settings.
    pub options: PlannerOptions,
}

impl Planner {
    /// The object model: collision shape, candidates, contact model.
    pub fn object_model(
        &self,
        mesh: &crate::mesh::Mesh,
        set: &ContactSet,
    ) -> Result<ObjectModel, collision::CollisionError> {
        let shape = ObjectShape::new(mesh)?;
        let (center, rho) = match mesh.mass_properties() {
            Some((_, c)) => (c, mesh.max_distance_from(&c)),
            None => {
                let (lo, hi) = mesh.aabb();
                let c = nalgebra::center(&lo, &hi);
                (c, mesh.max_distance_from(&c))
            }
        };
        let contact_model = ContactModel {
            mu: self.gripper.mu,
            edges: self.options.cone_edges,
            torsion: self.gripper.torsion,
            torque_scale: rho.max(1e-6),
            center: [center.x, center.y, center.z],
        };
        use rayon::prelude::*;
        let candidates = candidates(set, &self.gripper);
        let single_epsilon = candidates
            .par_iter()
            .map(|c| quality::epsilon(&quality::primitive_wrenches(&c.contacts, &contact_model)))
            .collect();
        Ok(ObjectModel {
            shape,
            candidates,
            contact_model,
            single_epsilon,
        })
    }
}
