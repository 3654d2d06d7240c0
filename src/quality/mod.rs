//! Grasp quality: contact wrenches, the grasp matrix, force closure,
//! Ferrari-Canny Q1, and task-oriented measures (paper section 4.1).
//!
//! Owns: pure functions from contacts (points and inward normals in the
//! object frame) to quality numbers. Does not own: which contacts form a
//! grasp, or whether a robot can reach them (see `planner`).
//!
//! # Contact model (the one `rank` reports)
//! Each contact pushes along its inward unit normal `n` with unit normal
//! force. Coulomb friction `mu` is linearised by a cone of `edges` edges
//! `f_j = n + mu (cos a_j t1 + sin a_j t2)`, `a_j = 2 pi j / edges`, with the
//! tangent basis `t1 = normalise(e_k - (e_k . n) n)`, `k = argmin |n_k|` (first
//! index on ties), `t2 = n x t1`. A soft finger (a pad, as the grippers have)
//! also resists torsion about `n`: each edge appears twice, with the moment
//! `+- torsion * n` added. Wrenches are `[f ; ((p - c) x f + torsion) / rho]`
//! with `c` the centre of mass and `rho` the torque scale (the largest
//! distance from `c` to the mesh). This is exactly the model of
//! `shared/peers/quality.py`, so Q1 can be checked against Qhull.
//!
//! Q1 (Ferrari-Canny, L1 version) is the distance from the origin to the
//! boundary of the convex hull of all primitive wrenches, zero when the
//! origin is not strictly inside (no force closure).

pub mod hull;

use nalgebra::{DMatrix, Vector3};
use serde::Serialize;

pub use hull::{Hull, HullError, Wrench};

/// A contact: a point on the object and the inward unit normal (the
/// direction the finger pushes), object frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactPoint {
    /// Contact point (m).
    pub point: Vector3<f64>,
    /// Inward unit normal.
    pub normal_in: Vector3<f64>,
}

/// The friction and torque model of all contacts of a grasp.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ContactModel {
    /// Coulomb friction coefficient.
    pub mu: f64,
    /// Edges of the linearised friction cone.
    pub edges: usize,
    /// Soft-finger torsion coefficient (m): moment per unit normal force;
    /// zero for hard point contacts.
    pub torsion: f64,
    /// Torque scale rho (m).
    pub torque_scale: f64,
    /// Centre of the wrench space: the object's centre of mass (m).
    pub center: [f64; 3],
}

impl ContactModel {
    /// The model of `shared/peers/quality.py`'s defaults with the given
    /// centre and torque scale: mu 0.5, 8 edges, torsion 0.005 m.
    pub fn soft(center: Vector3<f64>, torque_scale: f64) -> ContactModel {
        ContactModel {
            mu: 0.5,
            edges: 8,
            torsion: 0.005,
            torque_scale,
            center: [center.x, center.y, center.z],
        }
    }
}

/// The tangent basis rule of the module docs.
pub fn tangent_basis(n: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let mut k = 0;
    for i in 1..3 {
        if n[i].abs() < n[k].abs() {
            k = i;
        }
    }
    let mut a = Vector3::zeros();
    a[k] = 1.0;
    let t1 = (a - n * a.dot(n)).normalize();
    let t2 = n.cross(&t1);
    (t1, t2)
}

/// Every primitive wrench of the contacts (`edges` per contact, twice that
/// for soft fingers).
pub fn primitive_wrenches(contacts: &[ContactPoint], model: &ContactModel) -> Vec<Wrench> {
    let c = Vector3::from(model.center);
    let rho = model.torque_scale;
    let mut out = Vec::with_capacity(contacts.len() * model.edges * 2);
    for ct in contacts {
        let n = ct.normal_in;
        let (t1, t2) = tangent_basis(&n);
        let r = ct.point - c;
        for j in 0..model.edges {
            let a = 2.0 * std::f64::consts::PI * j as f64 / model.edges as f64;
            let f = n + (t1 * a.cos() + t2 * a.sin()) * model.mu;
            let tau = r.cross(&f);
            let signs: &[f64] = if model.torsion > 0.0 {
                &[1.0, -1.0]
            } else {
                &[0.0]
            };
            for &s in signs {
                let t = (tau + n * (s * model.torsion)) / rho;
                out.push([f.x, f.y, f.z, t.x, t.y, t.z]);
            }
        }
    }
    out
}

/// The grasp matrix G (6 x 3k, or 6 x 4k with soft fingers): column blocks
/// map each contact's force (and torsional moment) to the object wrench
/// about the centre, torques divided by the torque scale.
pub fn grasp_matrix(contacts: &[ContactPoint], model: &ContactModel) -> DMatrix<f64> {
    let c = Vector3::from(model.center);
    let per = if model.torsion > 0.0 { 4 } else { 3 };
    let mut g = DMatrix::zeros(6, per * contacts.len());
    for (i, ct) in contacts.iter().enumerate() {
        let r = (ct.point - c) / model.torque_scale;
        for a in 0..3 {
            let mut e = Vector3::zeros();
            e[a] = 1.0;
            let t = r.cross(&e);
            for k in 0..3 {
                g[(k, per * i + a)] = e[k];
                g[(3 + k, per * i + a)] = t[k];
            }
        }
        if per == 4 {
            for k in 0..3 {
                g[(3 + k, per * i + 3)] = ct.normal_in[k] / model.torque_scale;
            }
        }
    }
    g
}

/// Quality of one grasp.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Quality {
    /// The origin is strictly inside the wrench hull.
    pub force_closure: bool,
    /// Ferrari-Canny Q1 (0 without force closure).
    pub epsilon: f64,
    /// Largest multiple of the gravity wrench direction the grasp resists
    /// per unit of total normal force (0 without force closure).
    pub gravity_margin: f64,
}

impl Quality {
    /// No force closure.
    pub const NONE: Quality = Quality {
        force_closure: false,
        epsilon: 0.0,
        gravity_margin: 0.0,
    };
}

/// Q1 and the gravity margin of a grasp. `gravity_in_object` is the unit
/// direction of gravity expressed in the object frame (the weight acts at
/// the centre of mass, so it is a pure force there).
pub fn evaluate(
    contacts: &[ContactPoint],
    model: &ContactModel,
    gravity_in_object: &Vector3<f64>,
) -> Quality {
    let w = primitive_wrenches(contacts, model);
    let Some(eps) = hull::origin_depth(&w) else {
        return Quality::NONE;
    };
    Quality {
        force_closure: true,
        epsilon: eps,
        gravity_margin: gravity_margin(&w, gravity_in_object),
    }
}

/// How far the grasp of wrenches `w` (force closure) can push against
/// gravity: the exit of the ray along the wrench opposing the weight, a
/// pure force at the centre of mass, from the wrench hull.
pub fn gravity_margin(w: &[Wrench], gravity_in_object: &Vector3<f64>) -> f64 {
    let g = -gravity_in_object;
    hull::ray_exit(w, &[g.x, g.y, g.z, 0.0, 0.0, 0.0])
}

/// Ferrari-Canny Q1 of a set of primitive wrenches (0 without force closure).
pub fn epsilon(wrenches: &[Wrench]) -> f64 {
    hull::origin_depth(wrenches).unwrap_or(0.0)
}

/// Load sharing of a dual grasp about the centre of mass: with the arms
/// holding the object at `a` and `b`, the share of the weight the arm at `b`
/// carries is the position `s` of the centre of mass projected on the line
/// from `a` to `b` (`s = 0` at `a`, `1` at `b`). Returns `(s, balance)` with
/// `balance = 1 - |2 s - 1|` clipped to [0, 1]: 1 when the grippers enclose
/// the centre of mass symmetrically, 0 when it lies outside the segment.
pub fn load_sharing(a: &Vector3<f64>, b: &Vector3<f64>, com: &Vector3<f64>) -> (f64, f64) {
    let ab = b - a;
    let l2 = ab.norm_squared();
    if l2 == 0.0 {
        return (0.5, 0.0);
    }
    let s = (com - a).dot(&ab) / l2;
    (s, (1.0 - (2.0 * s - 1.0).abs()).clamp(0.0, 1.0))
}
