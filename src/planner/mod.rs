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
//!          + w_balance * balance`, with `epsilon_ref = 0.1`, `margin_ref = mu`,
//! `w_gravity = 0.5`, `w_balance = 0.5`; only force-closure pairs are ranked.
//! `balance` (see `quality::load_sharing`) is 1 when the two grippers enclose
//! the centre of mass symmetrically, the paper's preference.

pub mod gripper;

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::Serialize;

use crate::collision::{self, Capsule, ObjectShape};
use crate::contact::ContactSet;
use crate::kinematics::chain::{Chain, Frames};
use crate::kinematics::ik::{IkOptions, IkSolver, Task};
use crate::kinematics::platform::DualArm;
use crate::quality::{self, ContactModel, ContactPoint};

pub use gripper::{Gripper, GripperError, GripperPart};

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
    /// Collision-free pairs whose exact dual-grasp quality is computed (the
    /// best by the weaker gripper's own Q1 and balance; at least 3 x top).
    pub quality_pool: usize,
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
            quality_pool: 60,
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
    /// Feasible single grasps, left.
    pub feasible_left: usize,
    /// Feasible single grasps, right.
    pub feasible_right: usize,
    /// Dual pairs examined.
    pub pairs: usize,
    /// Of them, free of arm-arm collision.
    pub collision_free_pairs: usize,
    /// Of the pairs whose exact quality was computed, force closure.
    pub force_closure_pairs: usize,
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

/// (left index, right index, score, quality, load share) of a pair.
type ScoredPair = (usize, usize, f64, quality::Quality, (f64, f64));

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

fn segment_capsules(
    body_from_base: &Isometry3<f64>,
    frames: &Frames,
    gripper: &Gripper,
    opening: f64,
    link_radius: f64,
) -> Vec<Capsule> {
    let mut caps = Vec::new();
    let n = frames.base_from_link.len();
    let tool = body_from_base * frames.base_from_tool();
    // the gripper body begins behind the palm
    let palm_back =
        tool * Point3::new(0.0, 0.0, -gripper.finger_length - 2.0 * gripper.palm_radius);
    let mut prev: Option<Point3<f64>> = None;
    for (i, f) in frames.base_from_link.iter().enumerate() {
        let mut p = body_from_base * Point3::from(f.translation.vector);
        if i + 1 == n {
            p = palm_back;
        }
        if let Some(q) = prev {
            if (p - q).norm() > 1e-6 {
                caps.push(Capsule {
                    a: q,
                    b: p,
                    radius: link_radius,
                });
            }
        }
        prev = Some(p);
    }
    for (_, c) in gripper.capsules_in_tool(opening) {
        caps.push(c.transformed(&tool));
    }
    caps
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

    fn ik_opts(&self, task: Task) -> IkOptions {
        IkOptions {
            task,
            position_tolerance: 1e-4,
            rotation_tolerance: 1e-3,
            ..IkOptions::default()
        }
    }

    /// The planner accepts an IK answer within its own tolerances (the
    /// solver aims at 0.1 mm / 1 mrad; the grasp needs 1 mm / 2 degrees).
    fn close_enough(&self, s: &crate::kinematics::ik::IkSolution) -> bool {
        s.position_error <= self.options.position_tolerance
            && s.rotation_error <= self.options.rotation_tolerance
    }

    /// Is candidate `c` feasible for `arm` at `body_from_object`? Returns
    /// the grasp for the first roll sample that works.
    pub fn check_single(
        &self,
        object: &ObjectModel,
        c: &Candidate,
        arm: usize,
        body_from_object: &Isometry3<f64>,
        seed: Option<&[f64]>,
    ) -> Result<ArmGrasp, Reject> {
        self.check_single_counted(
            object,
            c,
            arm,
            body_from_object,
            Start { seed, only: None },
            &std::cell::Cell::new(0),
        )
    }

    /// [`Planner::check_single`], adding the number of grasp poses tried
    /// (candidate x roll x jaw assignment) to `checks`; `only` restricts the
    /// search to one (roll, jaws swapped) sample, as a re-check does.
    pub fn check_single_counted(
        &self,
        object: &ObjectModel,
        c: &Candidate,
        arm: usize,
        body_from_object: &Isometry3<f64>,
        start: Start<'_>,
        checks: &std::cell::Cell<usize>,
    ) -> Result<ArmGrasp, Reject> {
        let Start { seed, only } = start;
        let chain: &Chain = &self.platform.arms[arm];
        let body_from_base = self.platform.body_from_base[arm];
        let base_from_body = body_from_base.inverse();
        let mut solver = IkSolver::new(chain);
        let home = chain.q_home.clone();
        let seed: Vec<f64> = seed.map(|s| s.to_vec()).unwrap_or(home);
        // Cheap reach test: the tool point must be within the arm's reach of
        // the first joint (sum of link lengths) .
        let center_in_base = base_from_body * (body_from_object * c.center);
        let reach: f64 = {
            let mut f = Frames::default();
            chain.fk_into(&chain.q_home, &mut f);
            let mut r = 0.0;
            for w in f.base_from_link.windows(2) {
                r += (w[1].translation.vector - w[0].translation.vector).norm();
            }
            r
        };
        if center_in_base.coords.norm() > reach + 1e-6 {
            return Err(Reject::OutOfReach);
        }
        let dof = chain.dof();
        let mut frames = Frames::default();
        let mut why = Reject::NoIk;
        // 6-DoF: roll samples about the closing axis, each with both jaw
        // assignments (a parallel gripper is symmetric under swapping its
        // jaws, i.e. a half turn about the approach axis; the wrist limits
        // make the two differ for the arm).
        let rolls: Vec<(f64, bool)> = if let Some(r) = only {
            vec![r]
        } else if dof >= 6 {
            (0..self.gripper.roll_samples)
                .flat_map(|i| {
                    let r =
                        2.0 * std::f64::consts::PI * i as f64 / self.gripper.roll_samples as f64;
                    [(r, false), (r, true)]
                })
                .collect()
        } else {
            vec![(0.0, false)]
        };
        for (roll, swapped) in rolls {
            let mut grasp_c = *c;
            let (object_from_tool, q) = if dof >= 6 {
                let mut object_from_tool = tool_frame(c, roll);
                if swapped {
                    object_from_tool *=
                        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::PI);
                }
                let target = base_from_body * body_from_object * object_from_tool;
                // The roll samples already act as restarts: each is seeded
                // with the home pose, random restarts only for the first.
                let opts = IkOptions {
                    restarts: if roll == 0.0 && !swapped {
                        self.options.restarts
                    } else {
                        0
                    },
                    ..self.ik_opts(Task::Pose)
                };
                checks.set(checks.get() + 1);
                let sol = solver
                    .solve(&target, &seed, &opts)
                    .map_err(|_| Reject::NoIk)?;
                if !self.close_enough(&sol) {
                    continue;
                }
                (object_from_tool, sol.joints)
            } else {
                // 4-DoF: position first; the arm then dictates the approach.
                let target_pos = Isometry3::from_parts(
                    Translation3::from(center_in_base.coords),
                    UnitQuaternion::identity(),
                );
                let opts = IkOptions {
                    restarts: self.options.restarts,
                    ..self.ik_opts(Task::Position)
                };
                checks.set(checks.get() + 1);
                let sol = solver
                    .solve(&target_pos, &seed, &opts)
                    .map_err(|_| Reject::NoIk)?;
                if sol.position_error > self.options.position_tolerance {
                    return Err(Reject::NoIk);
                }
                chain.fk_into(&sol.joints, &mut frames);
                let base_from_tool = frames.base_from_tool();
                let object_from_base = (base_from_body * body_from_object).inverse();
                let z = object_from_base * (base_from_tool.rotation * Vector3::z());
                if z.dot(&c.axis).abs() > self.options.axis_tolerance.sin() {
                    return Err(Reject::ApproachAxis);
                }
                // The jaws close along x' = the closing axis projected
                // perpendicular to the approach (J3 sets that roll). The pads
                // then touch where the line center + s x' meets the surface
                // near the candidate's contacts; those must still lie within
                // the friction cones.
                let x = (c.axis - z * z.dot(&c.axis)).normalize();
                let jaw = self.jaw_contacts(object, c, &x).ok_or(Reject::JawLine)?;
                let mut best: Option<(Isometry3<f64>, Vec<f64>, Candidate)> = None;
                for sign in [1.0, -1.0] {
                    let xs = x * sign;
                    let y = z.cross(&xs);
                    let r = Rotation3::from_basis_unchecked(&[xs, y, z]);
                    let object_from_tool = Isometry3::from_parts(
                        Translation3::from(jaw.center.coords),
                        UnitQuaternion::from_rotation_matrix(&r),
                    );
                    let target = base_from_body * body_from_object * object_from_tool;
                    if let Ok(s) = solver.solve(&target, &sol.joints, &self.ik_opts(Task::Pose)) {
                        if self.close_enough(&s) {
                            best = Some((object_from_tool, s.joints, jaw));
                            break;
                        }
                    }
                }
                let (t, q, jaw) = best.ok_or(Reject::NoIk)?;
                grasp_c = jaw;
                (t, q)
            };
            // verify by FK (independent of the solver's own report)
            chain.fk_into(&q, &mut frames);
            let body_from_tool = body_from_base * frames.base_from_tool();
            let want = body_from_object * object_from_tool;
            if (body_from_tool.translation.vector - want.translation.vector).norm()
                > self.options.position_tolerance
                || body_from_tool.rotation.angle_to(&want.rotation)
                    > self.options.rotation_tolerance
            {
                continue;
            }
            if self.platform.violates_keep_out(arm, &frames) {
                why = Reject::KeepOut;
                continue;
            }
            let c = &grasp_c;
            let caps_grasp = segment_capsules(
                &body_from_base,
                &frames,
                &self.gripper,
                c.width,
                self.options.link_radius,
            );
            // at the grasp only the pads may touch the object
            let parts = self.gripper.capsules_in_tool(c.width);
            let n_links = caps_grasp.len() - parts.len();
            let touches = caps_grasp.iter().enumerate().any(|(i, cap)| {
                let is_pad = i >= n_links && parts[i - n_links].0 == GripperPart::Pad;
                !is_pad
                    && object
                        .shape
                        .intersects_capsule(body_from_object, cap, self.options.margin)
            });
            if touches {
                why = Reject::CollisionAtGrasp;
                continue;
            }
            // pre-grasp: backed off along -z, jaws open by the clearance
            let object_from_pre = object_from_tool
                * Isometry3::translation(0.0, 0.0, -self.gripper.approach_distance);
            let target = base_from_body * body_from_object * object_from_pre;
            // 4-DoF: the position fixes the approach, checked below.
            let task = if dof >= 6 { Task::Pose } else { Task::Position };
            let Ok(pre) = solver.solve(&target, &q, &self.ik_opts(task)) else {
                why = Reject::NoApproach;
                continue;
            };
            chain.fk_into(&pre.joints, &mut frames);
            let body_from_pre = body_from_base * frames.base_from_tool();
            let want = body_from_object * object_from_pre;
            let pos_err = (body_from_pre.translation.vector - want.translation.vector).norm();
            let z_err =
                (body_from_pre.rotation * Vector3::z()).angle(&(want.rotation * Vector3::z()));
            if pos_err > self.options.position_tolerance
                || z_err
                    > self
                        .options
                        .axis_tolerance
                        .max(self.options.rotation_tolerance)
                || self.platform.violates_keep_out(arm, &frames)
            {
                why = Reject::NoApproach;
                continue;
            }
            let caps_pre = segment_capsules(
                &body_from_base,
                &frames,
                &self.gripper,
                (c.width + self.gripper.clearance).min(self.gripper.max_opening),
                self.options.link_radius,
            );
            if caps_pre.iter().any(|cap| {
                object
                    .shape
                    .intersects_capsule(body_from_object, cap, self.options.margin)
            }) {
                why = Reject::CollisionAtApproach;
                continue;
            }
            let single_epsilon = if dof >= 6 {
                object.single_epsilon[c.id]
            } else {
                quality::epsilon(&quality::primitive_wrenches(
                    &c.contacts,
                    &object.contact_model,
                ))
            };
            return Ok(ArmGrasp {
                candidate: c.id,
                arm,
                roll,
                swapped,
                object_from_tool,
                joints: q,
                approach_joints: pre.joints,
                capsules_grasp: caps_grasp,
                capsules_approach: caps_pre,
                single_epsilon,
                contacts: c.contacts,
                width: c.width,
            });
        }
        Err(why)
    }

    /// The contacts of a jaw line along unit `x` through the candidate's
    /// centre: rays from outside each candidate contact (one clearance
    /// beyond it) toward the centre; `None` when a ray misses, the width no
    /// longer fits, or a normal leaves the friction cone.
    fn jaw_contacts(
        &self,
        object: &ObjectModel,
        c: &Candidate,
        x: &Vector3<f64>,
    ) -> Option<Candidate> {
        let x = if x.dot(&c.axis) < 0.0 { -x } else { *x };
        let back = c.width / 2.0 + self.gripper.clearance;
        let cos_cone = (1.0 / (1.0 + self.gripper.mu * self.gripper.mu)).sqrt();
        let start_a = c.center - x * back;
        let start_b = c.center + x * back;
        let (ta, na) = object.shape.first_hit(&start_a, &x, back)?;
        let (tb, nb) = object.shape.first_hit(&start_b, &-x, back)?;
        let pa = start_a + x * ta;
        let pb = start_b - x * tb;
        let width = (pb - pa).norm();
        let (na, nb) = (-na, -nb);
        if !self.gripper.fits(width) || na.dot(&x) < cos_cone || nb.dot(&-x) < cos_cone {
            return None;
        }
        Some(Candidate {
            width,
            center: nalgebra::center(&pa, &pb),
            axis: x,
            contacts: [
                ContactPoint {
                    point: pa.coords,
                    normal_in: na,
                },
                ContactPoint {
                    point: pb.coords,
                    normal_in: nb,
                },
            ],
            ..*c
        })
    }

    /// Whether the two arms' links at joints `q` touch each other: their
    /// link capsules (the planner's link radius, from the base to the back
    /// of the palm) intersect, with no margin. The grippers are left out:
    /// two grippers on one object come close by design, and their shape
    /// depends on how far they are open. What the mission checks on every
    /// servo command and its safety monitor on every tick.
    pub fn links_collide_at(&self, q: [&[f64]; 2]) -> bool {
        let mut frames = Frames::default();
        let caps: Vec<Vec<Capsule>> = (0..2)
            .map(|arm| {
                self.platform.arms[arm].fk_into(q[arm], &mut frames);
                let mut c = segment_capsules(
                    &self.platform.body_from_base[arm],
                    &frames,
                    &self.gripper,
                    self.gripper.max_opening,
                    self.options.link_radius,
                );
                c.truncate(c.len() - self.gripper.capsules_in_tool(0.0).len());
                c
            })
            .collect();
        caps[0].iter().any(|x| {
            caps[1]
                .iter()
                .any(|y| collision::intersects_capsule_capsule(x, y, 0.0))
        })
    }

    /// Whether the two arm grasps collide with each other (grasp or approach).
    pub fn arms_collide(&self, a: &ArmGrasp, b: &ArmGrasp) -> bool {
        let m = self.options.margin;
        for (ca, cb) in [
            (&a.capsules_grasp, &b.capsules_grasp),
            (&a.capsules_approach, &b.capsules_approach),
        ] {
            for x in ca {
                for y in cb {
                    if collision::intersects_capsule_capsule(x, y, m) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Score and quality of a left/right pair (module docs).
    pub fn score_pair(
        &self,
        object: &ObjectModel,
        left: &ArmGrasp,
        right: &ArmGrasp,
        body_from_object: &Isometry3<f64>,
    ) -> (f64, quality::Quality, (f64, f64)) {
        let contacts = [
            left.contacts[0],
            left.contacts[1],
            right.contacts[0],
            right.contacts[1],
        ];
        let gravity_in_object = body_from_object.rotation.inverse() * -Vector3::z();
        let q = quality::evaluate(&contacts, &object.contact_model, &gravity_in_object);
        let com = Vector3::from(object.contact_model.center);
        let mid = |g: &ArmGrasp| (g.contacts[0].point + g.contacts[1].point) / 2.0;
        let share = quality::load_sharing(&mid(left), &mid(right), &com);
        let score = if q.force_closure {
            q.epsilon / 0.1
                + 0.5 * (q.gravity_margin / object.contact_model.mu.max(1e-9)).min(1.0)
                + 0.5 * share.1
        } else {
            0.0
        };
        (score, q, share)
    }

    /// Plan at `body_from_object`: feasible grasps per arm, pairs, ranking.
    pub fn plan(
        &self,
        object: &ObjectModel,
        body_from_object: &Isometry3<f64>,
        top: usize,
    ) -> (Vec<DualGrasp>, PlanStats) {
        use rayon::prelude::*;
        use std::time::Instant;
        let mut stats = PlanStats {
            candidates: object.candidates.len(),
            ..PlanStats::default()
        };
        let t0 = Instant::now();
        let mut per_arm: [Vec<ArmGrasp>; 2] = [Vec::new(), Vec::new()];
        for (arm, slot) in per_arm.iter_mut().enumerate() {
            let results: Vec<(Result<ArmGrasp, Reject>, usize)> = object
                .candidates
                .par_iter()
                .map(|c| {
                    let n = std::cell::Cell::new(0);
                    let r = self.check_single_counted(
                        object,
                        c,
                        arm,
                        body_from_object,
                        Start::default(),
                        &n,
                    );
                    (r, n.get())
                })
                .collect();
            for (r, n) in results {
                stats.feasibility_checks += n;
                match r {
                    Ok(g) => slot.push(g),
                    Err(why) => {
                        let name = serde_json::to_value(why)
                            .ok()
                            .and_then(|v| v.as_str().map(str::to_string))
                            .unwrap_or_default();
                        *stats.rejected.entry(name).or_insert(0) += 1;
                    }
                }
            }
        }
        stats.feasible_left = per_arm[0].len();
        stats.feasible_right = per_arm[1].len();
        stats.feasibility_s = t0.elapsed().as_secs_f64();
        let t1 = Instant::now();
        for v in &mut per_arm {
            v.sort_by(|a, b| b.single_epsilon.total_cmp(&a.single_epsilon));
            v.truncate(self.options.pair_pool);
        }
        let pairs: Vec<(usize, usize)> = (0..per_arm[0].len())
            .flat_map(|i| (0..per_arm[1].len()).map(move |j| (i, j)))
            .collect();
        stats.pairs = pairs.len();
        // Arm-arm collisions first (cheap), then the exact 6-D hull only for
        // the most promising pairs: ranked by the weaker gripper's own Q1
        // plus the balance term, the best `quality_pool` go through
        // `score_pair`.
        let mut free: Vec<(usize, usize, f64)> = pairs
            .par_iter()
            .filter_map(|&(i, j)| {
                let (l, r) = (&per_arm[0][i], &per_arm[1][j]);
                if l.candidate == r.candidate || self.arms_collide(l, r) {
                    return None;
                }
                let mid = |g: &ArmGrasp| (g.contacts[0].point + g.contacts[1].point) / 2.0;
                let com = Vector3::from(object.contact_model.center);
                let balance = quality::load_sharing(&mid(l), &mid(r), &com).1;
                Some((
                    i,
                    j,
                    l.single_epsilon.min(r.single_epsilon) / 0.1 + 0.5 * balance,
                ))
            })
            .collect();
        stats.collision_free_pairs = free.len();
        free.sort_by(|a, b| b.2.total_cmp(&a.2));
        free.truncate(self.options.quality_pool.max(3 * top));
        let scored: Vec<ScoredPair> = free
            .par_iter()
            .map(|&(i, j, _)| {
                let (l, r) = (&per_arm[0][i], &per_arm[1][j]);
                let (s, q, share) = self.score_pair(object, l, r, body_from_object);
                (i, j, s, q, share)
            })
            .collect();
        stats.quality_evaluations = scored.len();
        let mut fc: Vec<_> = scored.into_iter().filter(|x| x.3.force_closure).collect();
        stats.force_closure_pairs = fc.len();
        fc.sort_by(|a, b| b.2.total_cmp(&a.2));
        let out = fc
            .into_iter()
            .take(top)
            .enumerate()
            .map(|(k, (i, j, score, q, share))| DualGrasp {
                rank: k + 1,
                score,
                arms: [per_arm[0][i].clone(), per_arm[1][j].clone()],
                quality: q,
                load_share: share,
            })
            .collect();
        stats.quality_s = t1.elapsed().as_secs_f64();
        stats.candidates_s = 0.0;
        (out, stats)
    }

    /// Is this dual grasp still feasible at a new object pose? Re-runs both
    /// arms' checks seeded with the current joints (warm start) and the
    /// arm-arm test; the candidates and quality do not depend on the pose
    /// and are reused.
    pub fn still_feasible(
        &self,
        object: &ObjectModel,
        grasp: &DualGrasp,
        body_from_object: &Isometry3<f64>,
    ) -> Option<[ArmGrasp; 2]> {
        let mut out = Vec::with_capacity(2);
        for g in &grasp.arms {
            let c = &object.candidates[g.candidate];
            let only = Some((g.roll, g.swapped));
            let n = std::cell::Cell::new(0);
            out.push(
                self.check_single_counted(
                    object,
                    c,
                    g.arm,
                    body_from_object,
                    Start {
                        seed: Some(&g.joints),
                        only,
                    },
                    &n,
                )
                .ok()?,
            );
        }
        let (l, r) = (out[0].clone(), out[1].clone());
        if self.arms_collide(&l, &r) {
            return None;
        }
        Some([l, r])
    }
}
