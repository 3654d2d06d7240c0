//! The one serial-chain type every arm description turns into, its forward
//! kinematics (every link frame), geometric Jacobian and manipulability, and
//! the builder for the fixed-offset form of ARMS.md.
//!
//! Owns: [`Chain`], [`Link`], [`JointKind`], [`OffsetStep`], FK, Jacobian.
//! Does not own: DH tables (`dh.rs`), URDF (`urdf.rs`), IK (`ik.rs`), files.
//!
//! Link frame rule (covers the offset chain, URDF and both DH conventions):
//! `base_from_link[i] = base_from_link[i-1] * parent_from_joint[i] *
//! motion(axis, q) * joint_from_link[i]`, with `base_from_link[-1] = I`.
//! The tool frame is the last link's frame.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, Unit, UnitQuaternion, Vector3};

use super::KinematicsError;

/// How a link moves relative to its parent.
#[derive(Debug, Clone, PartialEq)]
pub enum JointKind {
    /// Rigidly attached.
    Fixed,
    /// Turns about `axis` (unit, in the joint frame) through the joint origin;
    /// radians.
    Revolute {
        /// Rotation axis in the joint frame.
        axis: Unit<Vector3<f64>>,
    },
    /// Slides along `axis` (unit, in the joint frame); metres.
    Prismatic {
        /// Translation axis in the joint frame.
        axis: Unit<Vector3<f64>>,
    },
}

/// One body of the chain and the joint that connects it to its parent.
#[derive(Debug, Clone, PartialEq)]
pub struct Link {
    /// Name of the body.
    pub name: String,
    /// Name of the joint (empty for fixed links without a name).
    pub joint_name: String,
    /// Joint frame in the parent link's frame (the rest offset).
    pub parent_from_joint: Isometry3<f64>,
    /// The joint.
    pub joint: JointKind,
    /// Link frame in the joint frame after the motion (identity for offset
    /// chains and URDF; `Tz(d) Tx(a) Rx(alpha)` for standard DH).
    pub joint_from_link: Isometry3<f64>,
    /// Joint limits `(lower, upper)`; `None` for fixed or unlimited
    /// (continuous) joints.
    pub limits: Option<(f64, f64)>,
}

impl Link {
    /// Whether this link adds a joint variable.
    pub fn is_moving(&self) -> bool {
        !matches!(self.joint, JointKind::Fixed)
    }
}

/// A serial chain: base frame, links in order, tool = last link.
#[derive(Debug, Clone, PartialEq)]
pub struct Chain {
    /// Model name.
    pub name: String,
    /// Bodies from the base outwards.
    pub links: Vec<Link>,
    /// Home joint values (the default IK start).
    pub q_home: Vec<f64>,
}

/// Workspace of one FK evaluation: every link frame plus each joint's axis
/// and origin in the base frame (what the Jacobian needs).
#[derive(Debug, Clone, Default)]
pub struct Frames {
    /// `base_from_link` for every link, in chain order (last = tool).
    pub base_from_link: Vec<Isometry3<f64>>,
    /// Joint axis in the base frame, one per joint variable.
    pub axis_in_base: Vec<Vector3<f64>>,
    /// Joint origin in the base frame, one per joint variable.
    pub origin_in_base: Vec<Point3<f64>>,
    /// Whether each joint variable is prismatic.
    pub prismatic: Vec<bool>,
}

impl Frames {
    /// The tool pose (`base_from_tool`).
    pub fn base_from_tool(&self) -> Isometry3<f64> {
        self.base_from_link
            .last()
            .copied()
            .unwrap_or_else(Isometry3::identity)
    }
}

impl Chain {
    /// Build a chain, checking that `q_home` has one value per joint, is
    /// finite and lies within the limits.
    pub fn new(name: &str, links: Vec<Link>, q_home: Vec<f64>) -> Result<Chain, KinematicsError> {
        let chain = Chain {
            name: name.to_string(),
            links,
            q_home,
        };
        if chain.links.is_empty() {
            return Err(KinematicsError::Model {
                origin: name.to_string(),
                problem: "the chain has no links".into(),
            });
        }
        for l in &chain.links {
            if let Some((lo, hi)) = l.limits {
                if !(lo.is_finite() && hi.is_finite() && lo <= hi) {
                    return Err(KinematicsError::Model {
                        origin: name.to_string(),
                        problem: format!("joint {} has bad limits {lo}..{hi}", l.joint_name),
                    });
                }
            }
            let finite = |iso: &Isometry3<f64>| {
                iso.translation.vector.iter().all(|v| v.is_finite())
                    && iso.rotation.coords.iter().all(|v| v.is_finite())
            };
            if !finite(&l.parent_from_joint) || !finite(&l.joint_from_link) {
                return Err(KinematicsError::Model {
                    origin: name.to_string(),
                    problem: format!("link {} has a non-finite offset", l.name),
                });
            }
        }
        chain
            .check_joints(&chain.q_home)
            .map_err(|e| KinematicsError::Model {
                origin: name.to_string(),
                problem: format!("q_home: {e}"),
            })?;
        Ok(chain)
    }

    /// Number of joint variables.
    pub fn dof(&self) -> usize {
        self.links.iter().filter(|l| l.is_moving()).count()
    }

    /// The links that carry a joint variable, in joint order.
    pub fn joints(&self) -> impl Iterator<Item = &Link> {
        self.links.iter().filter(|l| l.is_moving())
    }

    /// Limits per joint variable; unlimited joints give `(-pi, pi)` for
    /// sampling purposes only when `for_sampling` is true, else `(-inf, inf)`.
    pub fn limits(&self, for_sampling: bool) -> Vec<(f64, f64)> {
        let open = if for_sampling {
            (-std::f64::consts::PI, std::f64::consts::PI)
        } else {
            (f64::NEG_INFINITY, f64::INFINITY)
        };
        self.joints().map(|l| l.limits.unwrap_or(open)).collect()
    }

    /// Check a joint vector: right length, finite, within limits (1e-9 slack).
    pub fn check_joints(&self, q: &[f64]) -> Result<(), KinematicsError> {
        if q.len() != self.dof() {
            return Err(KinematicsError::JointCount {
                expected: self.dof(),
                got: q.len(),
            });
        }
        for (l, &v) in self.joints().zip(q) {
            if !v.is_finite() {
                return Err(KinematicsError::NotFinite(format!(
                    "joint {}",
                    l.joint_name
                )));
            }
            if let Some((lo, hi)) = l.limits {
                if v < lo - 1e-9 || v > hi + 1e-9 {
                    return Err(KinematicsError::JointOutOfLimits {
                        joint: l.joint_name.clone(),
                        value: v,
                        lower: lo,
                        upper: hi,
                    });
                }
            }
        }
        Ok(())
    }

    /// Forward kinematics for every link into `out` (reused buffers).
    /// `q` must have [`Chain::dof`] values; extra values are ignored and
    /// missing ones read as 0 (callers validate with [`Chain::check_joints`]).
    pub fn fk_into(&self, q: &[f64], out: &mut Frames) {
        out.base_from_link.clear();
        out.axis_in_base.clear();
        out.origin_in_base.clear();
        out.prismatic.clear();
        let mut base_from_parent = Isometry3::identity();
        let mut j = 0;
        for l in &self.links {
            let base_from_joint = if is_identity(&l.parent_from_joint) {
                base_from_parent
            } else {
                base_from_parent * l.parent_from_joint
            };
            let motion = match &l.joint {
                JointKind::Fixed => None,
                JointKind::Revolute { axis } => {
                    let v = q.get(j).copied().unwrap_or(0.0);
                    Some((
                        axis,
                        false,
                        Isometry3::from_parts(
                            Translation3::identity(),
                            UnitQuaternion::from_axis_angle(axis, v),
                        ),
                    ))
                }
                JointKind::Prismatic { axis } => {
                    let v = q.get(j).copied().unwrap_or(0.0);
                    Some((
                        axis,
                        true,
                        Isometry3::from_parts(
                            Translation3::from(axis.into_inner() * v),
                            UnitQuaternion::identity(),
                        ),
                    ))
                }
            };
            let base_from_link = match motion {
                None if is_identity(&l.joint_from_link) => base_from_joint,
                None => base_from_joint * l.joint_from_link,
                Some((_, _, m)) if is_identity(&l.joint_from_link) => {
                    push_joint(out, &base_from_joint, l);
                    j += 1;
                    base_from_joint * m
                }
                Some((_, _, m)) => {
                    push_joint(out, &base_from_joint, l);
                    j += 1;
                    base_from_joint * m * l.joint_from_link
                }
            };
            out.base_from_link.push(base_from_link);
            base_from_parent = base_from_link;
        }
    }

    /// Every link frame (`base_from_link`, chain order, last = tool).
    pub fn fk_all(&self, q: &[f64]) -> Vec<Isometry3<f64>> {
        let mut f = Frames::default();
        self.fk_into(q, &mut f);
        f.base_from_link
    }

    /// The tool pose `base_from_tool`.
    pub fn fk(&self, q: &[f64]) -> Isometry3<f64> {
        let mut f = Frames::default();
        self.fk_into(q, &mut f);
        f.base_from_tool()
    }

    /// Geometric Jacobian 6xN in the base frame at the tool origin: rows
    /// (vx, vy, vz, wx, wy, wz), one column per joint, column-major.
    pub fn jacobian(&self, q: &[f64]) -> Vec<[f64; 6]> {
        let mut f = Frames::default();
        self.fk_into(q, &mut f);
        jacobian_from_frames(&f)
    }
}

fn is_identity(iso: &Isometry3<f64>) -> bool {
    iso.translation.vector == Vector3::zeros()
        && iso.rotation.coords == UnitQuaternion::identity().coords
}

fn push_joint(out: &mut Frames, base_from_joint: &Isometry3<f64>, l: &Link) {
    let (axis, prismatic) = match &l.joint {
        JointKind::Revolute { axis } => (axis, false),
        JointKind::Prismatic { axis } => (axis, true),
        JointKind::Fixed => return,
    };
    out.axis_in_base
        .push(base_from_joint.rotation * axis.into_inner());
    out.origin_in_base
        .push(Point3::from(base_from_joint.translation.vector));
    out.prismatic.push(prismatic);
}

/// The geometric Jacobian from an FK workspace (see [`Chain::jacobian`]).
pub fn jacobian_from_frames(f: &Frames) -> Vec<[f64; 6]> {
    let p_tool = Point3::from(f.base_from_tool().translation.vector);
    f.axis_in_base
        .iter()
        .zip(&f.origin_in_base)
        .zip(&f.prismatic)
        .map(|((z, o), &pr)| {
            if pr {
                [z.x, z.y, z.z, 0.0, 0.0, 0.0]
            } else {
                let v = z.cross(&(p_tool - o));
                [v.x, v.y, v.z, z.x, z.y, z.z]
            }
        })
        .collect()
}

/// Yoshikawa manipulability `sqrt(det(J J^T))` of the rows `rows` of a
/// Jacobian (columns of ~zero norm, e.g. a wrist roll that cannot move the
/// tool point, are left out first); when fewer useful columns than rows
/// remain, `sqrt(det(J^T J))` of the useful columns is returned instead, the
/// measure for over-determined tasks. 0 at a singularity.
pub fn manipulability(jac: &[[f64; 6]], rows: &[usize]) -> f64 {
    let cols: Vec<&[f64; 6]> = jac
        .iter()
        .filter(|c| rows.iter().map(|&r| c[r] * c[r]).sum::<f64>() > 1e-18)
        .collect();
    let m = rows.len();
    let n = cols.len();
    if n == 0 || m == 0 {
        return 0.0;
    }
    let k = m.min(n);
    let mut a = vec![0.0; k * k];
    for i in 0..k {
        for j in 0..k {
            a[i * k + j] = if m <= n {
                cols.iter().map(|c| c[rows[i]] * c[rows[j]]).sum()
            } else {
                rows.iter().map(|&r| cols[i][r] * cols[j][r]).sum()
            };
        }
    }
    match cholesky_in_place(&mut a, k) {
        Some(()) => (0..k).map(|i| a[i * k + i]).product::<f64>().abs(),
        None => 0.0,
    }
}

/// In-place Cholesky of a symmetric k x k row-major matrix (lower factor in
/// the lower triangle). `None` when it is not positive definite.
pub(crate) fn cholesky_in_place(a: &mut [f64], k: usize) -> Option<()> {
    for j in 0..k {
        let mut d = a[j * k + j];
        for p in 0..j {
            d -= a[j * k + p] * a[j * k + p];
        }
        if d <= 0.0 || !d.is_finite() {
            return None;
        }
        let d = d.sqrt();
        a[j * k + j] = d;
        for i in j + 1..k {
            let mut s = a[i * k + j];
            for p in 0..j {
                s -= a[i * k + p] * a[j * k + p];
            }
            a[i * k + j] = s / d;
        }
    }
    Some(())
}

/// Solve `L L^T x = b` in place with the factor from [`cholesky_in_place`].
pub(crate) fn cholesky_solve(l: &[f64], k: usize, b: &mut [f64]) {
    for i in 0..k {
        let mut s = b[i];
        for p in 0..i {
            s -= l[i * k + p] * b[p];
        }
        b[i] = s / l[i * k + i];
    }
    for i in (0..k).rev() {
        let mut s = b[i];
        for p in i + 1..k {
            s -= l[p * k + i] * b[p];
        }
        b[i] = s / l[i * k + i];
    }
}

/// A principal axis, for the rotations of an [`OffsetStep`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Axis {
    /// x
    X,
    /// y
    Y,
    /// z
    Z,
}

impl Axis {
    fn unit(self) -> Unit<Vector3<f64>> {
        match self {
            Axis::X => Vector3::x_axis(),
            Axis::Y => Vector3::y_axis(),
            Axis::Z => Vector3::z_axis(),
        }
    }
}

/// One row of an ARMS.md table: a body placed from its parent by a
/// translation (in the parent frame) and rotations about the parent's fixed
/// axes (each applied after the ones before), then an optional joint about
/// an axis of the child frame through the child's origin.
#[derive(Debug, Clone, PartialEq)]
pub struct OffsetStep {
    /// Body name.
    pub body: String,
    /// Translation in the parent frame, metres.
    pub translation: [f64; 3],
    /// Rotations `(axis, degrees)`, applied in order about fixed axes.
    pub rotations_deg: Vec<(Axis, f64)>,
    /// Joint: `(name, axis in the child frame, limits in degrees)`; `None` = fixed.
    pub joint: Option<(String, [f64; 3], (f64, f64))>,
}

/// Rest offset `[R | t]` of an [`OffsetStep`]: `R = R_last * ... * R_first`.
pub fn offset_isometry(translation: [f64; 3], rotations_deg: &[(Axis, f64)]) -> Isometry3<f64> {
    let mut r = Rotation3::identity();
    for &(ax, deg) in rotations_deg {
        r = Rotation3::from_axis_angle(&ax.unit(), deg.to_radians()) * r;
    }
    Isometry3::from_parts(
        Translation3::new(translation[0], translation[1], translation[2]),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

/// Build a chain from fixed-offset steps (the form of ARMS.md). The base
/// frame is the frame the first step is placed from.
pub fn chain_from_offsets(
    name: &str,
    steps: &[OffsetStep],
    q_home: Vec<f64>,
) -> Result<Chain, KinematicsError> {
    let mut links = Vec::with_capacity(steps.len());
    for s in steps {
        let (joint_name, joint, limits) = match &s.joint {
            None => (String::new(), JointKind::Fixed, None),
            Some((jn, ax, (lo, hi))) => {
                let axis =
                    Unit::try_new(Vector3::new(ax[0], ax[1], ax[2]), 1e-12).ok_or_else(|| {
                        KinematicsError::Model {
                            origin: name.to_string(),
                            problem: format!("joint {jn} has a zero axis"),
                        }
                    })?;
                (
                    jn.clone(),
                    JointKind::Revolute { axis },
                    Some((lo.to_radians(), hi.to_radians())),
                )
            }
        };
        links.push(Link {
            name: s.body.clone(),
            joint_name,
            parent_from_joint: offset_isometry(s.translation, &s.rotations_deg),
            joint,
            joint_from_link: Isometry3::identity(),
            limits,
        });
    }
    Chain::new(name, links, q_home)
}
