//! Denavit-Hartenberg tables: the JSON model format, conversion to a
//! [`Chain`], and the derivation of a standard DH table from any chain of
//! revolute joints (how the built-in arms' tables were made).
//!
//! Owns: [`DhModel`], [`DhRow`], [`DhConvention`], `derive_standard_dh`.
//! Does not own: reading files (`model_file.rs`), FK maths (`chain.rs`).
//!
//! Conventions, per row `i` with joint value `q_i`:
//! - standard (distal, the paper's and roboticstoolbox's `DHRobot`):
//!   `A_i = Rz(q_i + offset_i) Tz(d_i) Tx(a_i) Rx(alpha_i)`;
//! - modified (proximal, Craig): `A_i = Rx(alpha_i) Tx(a_i) Rz(q_i + offset_i) Tz(d_i)`,
//!   where row `i` holds Craig's `alpha_{i-1}`, `a_{i-1}`.
//!
//! `base_from_tool = base * A_0 * ... * A_{n-1} * tool`.

use nalgebra::{Isometry3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};

use super::chain::{Chain, JointKind, Link};
use super::KinematicsError;

/// Which DH convention a table uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DhConvention {
    /// Distal (standard) DH.
    #[default]
    Standard,
    /// Proximal (modified, Craig) DH.
    Modified,
}

/// One DH row (metres, radians).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DhRow {
    /// Joint name (optional in files; `J<i>` when missing).
    #[serde(default)]
    pub name: String,
    /// Link length `a`.
    pub a: f64,
    /// Link twist `alpha`.
    pub alpha: f64,
    /// Link offset `d`.
    pub d: f64,
    /// Joint angle offset added to `q`.
    #[serde(default)]
    pub offset: f64,
    /// Joint limits `[lower, upper]`.
    pub qlim: [f64; 2],
}

/// A fixed transform in a model file: translation and URDF-style roll,
/// pitch, yaw (`R = Rz(yaw) Ry(pitch) Rx(roll)`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct XyzRpy {
    /// Translation, metres.
    pub xyz: [f64; 3],
    /// Roll, pitch, yaw, radians.
    pub rpy: [f64; 3],
}

impl XyzRpy {
    /// As an isometry.
    pub fn isometry(&self) -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(self.xyz[0], self.xyz[1], self.xyz[2]),
            UnitQuaternion::from_euler_angles(self.rpy[0], self.rpy[1], self.rpy[2]),
        )
    }

    /// From an isometry.
    pub fn from_isometry(iso: &Isometry3<f64>) -> XyzRpy {
        let (r, p, y) = iso.rotation.euler_angles();
        let t = iso.translation.vector;
        XyzRpy {
            xyz: [t.x, t.y, t.z],
            rpy: [r, p, y],
        }
    }

    fn identity() -> XyzRpy {
        XyzRpy {
            xyz: [0.0; 3],
            rpy: [0.0; 3],
        }
    }
}

/// A DH model as stored in `*.dh.json` (also reads the peer benchmark's
/// `arm*_dh.json`, whose extra fields are ignored and whose missing `base`,
/// `tool` and `convention` default to identity, identity, standard).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DhModel {
    /// Model name.
    pub name: String,
    /// DH convention of the rows.
    #[serde(default)]
    pub convention: DhConvention,
    /// Pose of the first DH frame in the arm's base frame.
    #[serde(default = "XyzRpy::identity")]
    pub base: XyzRpy,
    /// Pose of the tool in the last DH frame.
    #[serde(default = "XyzRpy::identity")]
    pub tool: XyzRpy,
    /// The rows, base outwards.
    pub links: Vec<DhRow>,
    /// Home joints (default IK start); zeros when missing.
    #[serde(default)]
    pub q_home: Vec<f64>,
}

impl DhModel {
    /// Parse a JSON DH model; `origin` names the file in errors.
    pub fn from_json_str(text: &str, origin: &str) -> Result<DhModel, KinematicsError> {
        let bad = |problem: String| KinematicsError::Model {
            origin: origin.to_string(),
            problem,
        };
        let m: DhModel = serde_json::from_str(text).map_err(|e| bad(e.to_string()))?;
        let mut nums: Vec<(String, f64)> = Vec::new();
        for (i, r) in m.links.iter().enumerate() {
            for (k, v) in [
                ("a", r.a),
                ("alpha", r.alpha),
                ("d", r.d),
                ("offset", r.offset),
                ("qlim[0]", r.qlim[0]),
                ("qlim[1]", r.qlim[1]),
            ] {
                nums.push((format!("links[{i}].{k}"), v));
            }
        }
        for (k, t) in [("base", &m.base), ("tool", &m.tool)] {
            for v in t.xyz.iter().chain(&t.rpy) {
                nums.push((k.to_string(), *v));
            }
        }
        if let Some((k, v)) = nums.iter().find(|(_, v)| !v.is_finite()) {
            return Err(bad(format!("{k} is not finite ({v})")));
        }
        if m.links.is_empty() {
            return Err(bad("no links".into()));
        }
        Ok(m)
    }

    /// Pretty JSON text of the model (what `models/*.dh.json` hold).
    pub fn to_json_string(&self) -> String {
        // ok: serialising plain numbers and strings cannot fail
        serde_json::to_string_pretty(self).unwrap_or_default()
    }

    /// The chain: a fixed `dh_base` link, one link per row, a fixed `tool`.
    pub fn to_chain(&self, origin: &str) -> Result<Chain, KinematicsError> {
        let mut links = Vec::with_capacity(self.links.len() + 2);
        links.push(Link {
            name: "dh_base".into(),
            joint_name: String::new(),
            parent_from_joint: self.base.isometry(),
            joint: JointKind::Fixed,
            joint_from_link: Isometry3::identity(),
            limits: None,
        });
        for (i, r) in self.links.iter().enumerate() {
            let (pre, post) = match self.convention {
                DhConvention::Standard => (rz(r.offset), tz(r.d) * tx(r.a) * rx(r.alpha)),
                DhConvention::Modified => (
                    rx(r.alpha) * tx(r.a) * tz(r.d) * rz(r.offset),
                    Isometry3::identity(),
                ),
            };
            let name = if r.name.is_empty() {
                format!("J{i}")
            } else {
                r.name.clone()
            };
            links.push(Link {
                name: format!("dh{}", i + 1),
                joint_name: name,
                parent_from_joint: pre,
                joint: JointKind::Revolute {
                    axis: Vector3::z_axis(),
                },
                joint_from_link: post,
                limits: Some((r.qlim[0], r.qlim[1])),
            });
        }
        links.push(Link {
            name: "tool".into(),
            joint_name: String::new(),
            parent_from_joint: self.tool.isometry(),
            joint: JointKind::Fixed,
            joint_from_link: Isometry3::identity(),
            limits: None,
        });
        let q_home = if self.q_home.is_empty() {
            vec![0.0; self.links.len()]
        } else {
            self.q_home.clone()
        };
        Chain::new(&self.name, links, q_home).map_err(|e| match e {
            KinematicsError::Model { problem, .. } => KinematicsError::Model {
                origin: origin.to_string(),
                problem,
            },
            other => other,
        })
    }
}

fn rz(t: f64) -> Isometry3<f64> {
    Isometry3::rotation(Vector3::z() * t)
}
fn rx(t: f64) -> Isometry3<f64> {
    Isometry3::rotation(Vector3::x() * t)
}
fn tz(d: f64) -> Isometry3<f64> {
    Isometry3::translation(0.0, 0.0, d)
}
fn tx(a: f64) -> Isometry3<f64> {
    Isometry3::translation(a, 0.0, 0.0)
}

/// Signed angle from `u` to `v` about `axis` (all unit, `u`, `v` normal to `axis`).
fn angle_about(u: &Vector3<f64>, v: &Vector3<f64>, axis: &Vector3<f64>) -> f64 {
    u.cross(v).dot(axis).atan2(u.dot(v))
}

/// Any unit vector normal to `z`.
fn any_normal(z: &Vector3<f64>) -> Vector3<f64> {
    let t = if z.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    (t - z * z.dot(&t)).normalize()
}

/// Derive a standard DH table (plus base and tool transforms) from a chain
/// whose joints are all revolute, by the common normals of consecutive joint
/// axes at q = 0. Each DH `z_i` points along the chain's joint axis (so the
/// DH joint value equals the chain's); for parallel axes the normal through
/// the previous origin is taken (d = 0); the first DH origin is the foot of
/// the base origin on the first axis, `x_0 = x_1`, and the last row is
/// all-zero (the tool transform absorbs the rest).
pub fn derive_standard_dh(chain: &Chain) -> Result<DhModel, KinematicsError> {
    if chain
        .links
        .iter()
        .any(|l| matches!(l.joint, JointKind::Prismatic { .. }))
    {
        return Err(KinematicsError::Model {
            origin: chain.name.clone(),
            problem: "DH derivation supports revolute joints only".into(),
        });
    }
    let n = chain.dof();
    if n == 0 {
        return Err(KinematicsError::Model {
            origin: chain.name.clone(),
            problem: "DH derivation needs at least one revolute joint; every joint is fixed".into(),
        });
    }
    let q0 = vec![0.0; n];
    let mut f = super::chain::Frames::default();
    chain.fk_into(&q0, &mut f);
    let axes: Vec<(Point3<f64>, Vector3<f64>)> = f
        .origin_in_base
        .iter()
        .zip(&f.axis_in_base)
        .map(|(p, z)| (*p, z.normalize()))
        .collect();
    let (p0, z0) = axes[0];
    let o0 = p0 + z0 * z0.dot(&(Point3::origin() - p0));
    // DH origin, z and x of frame i (frame before row i's joint).
    let mut o = o0;
    let mut z = z0;
    let mut x: Option<Vector3<f64>> = None;
    let mut first_x: Option<Vector3<f64>> = None;
    let mut rows_geom = Vec::with_capacity(n);
    for &(p1, z1) in axes.iter().skip(1) {
        let cross = z.cross(&z1);
        let (ci, c1, xn) = if cross.norm() > 1e-9 {
            // closest points of the lines o + s z and p1 + t z1
            let w = o - p1;
            let b = z.dot(&z1);
            let d = z.dot(&w);
            let e = z1.dot(&w);
            let den = 1.0 - b * b;
            let s = (b * e - d) / den;
            let t = (e - b * d) / den;
            let ci = o + z * s;
            let c1 = p1 + z1 * t;
            let dv = c1 - ci;
            let xn = if dv.norm() > 1e-12 {
                dv.normalize()
            } else {
                cross.normalize()
            };
            (ci, c1, xn)
        } else {
            let c1 = p1 + z1 * z1.dot(&(o - p1));
            let dv = c1 - o;
            let xn = if dv.norm() > 1e-12 {
                dv.normalize()
            } else {
                x.unwrap_or_else(|| any_normal(&z))
            };
            (o, c1, xn)
        };
        let xi = x.unwrap_or(xn);
        if first_x.is_none() {
            first_x = Some(xn);
        }
        rows_geom.push((
            (ci - o).dot(&z),
            (c1 - ci).dot(&xn),
            angle_about(&z, &z1, &xn),
            angle_about(&xi, &xn, &z),
        ));
        o = c1;
        z = z1;
        x = Some(xn);
    }
    rows_geom.push((0.0, 0.0, 0.0, 0.0));
    let x0 = first_x.unwrap_or_else(|| any_normal(&z0));
    let y0 = z0.cross(&x0);
    let base_rot = Rotation3::from_basis_unchecked(&[x0, y0, z0]);
    let base = Isometry3::from_parts(
        Translation3::from(o0.coords),
        UnitQuaternion::from_rotation_matrix(&base_rot),
    );
    let limits = chain.limits(false);
    let names: Vec<String> = chain.joints().map(|l| l.joint_name.clone()).collect();
    let rows: Vec<DhRow> = rows_geom
        .iter()
        .enumerate()
        .map(|(i, &(d, a, alpha, offset))| DhRow {
            name: names[i].clone(),
            d: tidy_len(d),
            a: tidy_len(a),
            alpha: tidy_angle(alpha),
            offset: tidy_angle(offset),
            qlim: [limits[i].0, limits[i].1],
        })
        .collect();
    let mut model = DhModel {
        name: chain.name.clone(),
        convention: DhConvention::Standard,
        base: tidy(XyzRpy::from_isometry(&base)),
        tool: XyzRpy {
            xyz: [0.0; 3],
            rpy: [0.0; 3],
        },
        links: rows,
        q_home: chain.q_home.clone(),
    };
    let dh_chain = model.to_chain(&chain.name)?;
    let all = dh_chain.fk_all(&q0);
    // frame after the last row = the link before the fixed tool link
    let base_from_dhn = all[all.len() - 2];
    let tool = base_from_dhn.inverse() * f.base_from_tool();
    model.tool = tidy(XyzRpy::from_isometry(&tool));
    Ok(model)
}

/// Snap derivation round-off: lengths to a 1e-12 m grid, angles within
/// 1e-12 rad of a multiple of pi/2 onto it (keeps files readable; the FK
/// test bounds the effect far below 1e-9).
fn tidy_len(v: f64) -> f64 {
    let r = (v * 1e12).round() / 1e12;
    if r == 0.0 {
        0.0
    } else {
        r
    }
}

fn tidy_angle(v: f64) -> f64 {
    let q = std::f64::consts::FRAC_PI_2;
    let k = (v / q).round();
    if (v - k * q).abs() < 1e-12 {
        if k == 0.0 {
            0.0
        } else {
            k * q
        }
    } else {
        v
    }
}

fn tidy(t: XyzRpy) -> XyzRpy {
    XyzRpy {
        xyz: t.xyz.map(tidy_len),
        rpy: t.rpy.map(tidy_angle),
    }
}
