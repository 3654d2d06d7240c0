//! The parallel-jaw gripper model: opening range, finger and palm
//! geometry for collision, pad friction, the approach distance.
//!
//! Owns: the gripper data (JSON, `models/gripper_strong.json` is built in),
//! its collision capsules in the tool frame, and the jaw rule (where the
//! closing jaws meet a shape, [`Gripper::jaw_contacts`], and the grip the
//! weight then needs, [`grip_needed`]), used by the simulated world to
//! decide a grasp and by the mission to check one before closing. Does not
//! own: reading files (the caller passes the text).
//!
//! Tool frame (the arm's tool point): origin midway between the two pads,
//! `+z` the approach direction (from the palm toward the object), `+x` the
//! closing axis (the jaws move along `x`). At opening `w` the pad centres are
//! at `x = +-w/2`, `z = 0`; each pad is a capsule of radius
//! `finger_radius` along `z` over `pad_length`, touching the contact; each
//! finger shaft is a capsule of the same radius from the palm
//! (`z = -finger_length`) to behind the pad, set back by `pad_thickness`
//! (the pads stand proud of the fingers); the palm is a capsule across `x`
//! behind the fingers.

use nalgebra::{Isometry3, Point3, Vector3};
use serde::{Deserialize, Serialize};

use crate::collision::{Capsule, ObjectShape};
use crate::quality::{self, ContactModel, ContactPoint};

/// Gravity (m/s^2), for the weight a grip holds.
pub const GRAVITY: f64 = 9.81;

/// One step of [`Gripper::jaw_tolerance`]: 1 mm of tool position and
/// 1.5 degrees of tilt of the closing axis (the servo's error at the grasp
/// under a 5 cm / 1 Hz sway is about 1.7 mm, median, in the object's true
/// frame).
pub const JAW_TOLERANCE_STEP: (f64, f64) = (1e-3, 1.5 * std::f64::consts::PI / 180.0);
/// The steps [`Gripper::jaw_tolerance`] tries.
pub const JAW_TOLERANCE_LEVELS: usize = 3;

/// Why closing jaws do not grip (see [`Gripper::jaw_contacts`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum JawMiss {
    /// A jaw meets no surface within half the opening.
    Nothing,
    /// The jaws meet closer than the minimum opening (the width, m).
    TooNarrow(f64),
    /// A contact normal is outside the friction cone about the closing axis.
    OutsideCone,
}

/// The grip force (N per gripper) that holds `weight_n` at `contacts`
/// (object frame) against gravity along `gravity_in_object`: the weight over
/// the grasp's gravity margin; `None` when the contacts are not in force
/// closure or have no margin.
pub fn grip_needed(
    contacts: &[ContactPoint],
    model: &ContactModel,
    gravity_in_object: &Vector3<f64>,
    weight_n: f64,
) -> Option<f64> {
    let q = quality::evaluate(contacts, model, gravity_in_object);
    (q.force_closure && q.gravity_margin > 0.0).then(|| weight_n / q.gravity_margin)
}

/// The built-in gripper, `models/gripper_strong.json`.
pub const STRONG_GRIPPER_JSON: &str = include_str!("../../models/gripper_strong.json");

/// The largest length (m) a gripper file may give: no hand of a small
/// aerial arm comes near it, and it keeps the collision queries finite.
pub const MAX_LENGTH_M: f64 = 2.0;
/// The most roll angles a gripper file may ask to sample (one per degree).
pub const MAX_ROLL_SAMPLES: usize = 360;

/// A parallel-jaw gripper (lengths in metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Gripper {
    /// Free text.
    pub name: String,
    /// Largest jaw opening.
    pub max_opening: f64,
    /// Smallest object width the jaws can hold.
    pub min_opening: f64,
    /// Extra opening beyond the object width before closing.
    pub clearance: f64,
    /// Finger length from the palm to the pad centres.
    pub finger_length: f64,
    /// Finger capsule radius.
    pub finger_radius: f64,
    /// Pad length along the approach axis (the part allowed to touch).
    pub pad_length: f64,
    /// How far the pads stand proud of the fingers, toward the object.
    pub pad_thickness: f64,
    /// Palm capsule radius.
    pub palm_radius: f64,
    /// Pre-grasp back-off along the approach axis.
    pub approach_distance: f64,
    /// Pad friction coefficient.
    pub mu: f64,
    /// Soft-finger torsion coefficient (m).
    pub torsion: f64,
    /// Roll angles about the closing axis sampled per contact pair.
    pub roll_samples: usize,
}

/// Why a gripper description is unusable.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum GripperError {
    /// Not valid JSON for a gripper.
    #[error("gripper {origin}: {msg}")]
    Parse {
        /// Where the text came from.
        origin: String,
        /// What is wrong.
        msg: String,
    },
}

/// Which part of the gripper a capsule is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GripperPart {
    /// The palm.
    Palm,
    /// A finger's shaft (must not touch the object).
    Finger,
    /// A finger's pad (touches the object at the contact, by design).
    Pad,
}

impl Gripper {
    /// The built-in strong gripper (`models/gripper_strong.json`).
    pub fn strong() -> Result<Gripper, GripperError> {
        Gripper::from_json_str(STRONG_GRIPPER_JSON, "built-in strong gripper")
    }

    /// Parse and validate a gripper description: lengths in (0, 2] m,
    /// friction, torsion and distances in [0, 2], `roll_samples` 1 to 360.
    pub fn from_json_str(text: &str, origin: &str) -> Result<Gripper, GripperError> {
        let err = |msg: String| GripperError::Parse {
            origin: origin.to_string(),
            msg,
        };
        let g: Gripper = serde_json::from_str(text).map_err(|e| err(e.to_string()))?;
        let lengths = [
            ("max_opening", g.max_opening),
            ("finger_length", g.finger_length),
            ("finger_radius", g.finger_radius),
            ("pad_length", g.pad_length),
            ("pad_thickness", g.pad_thickness),
            ("palm_radius", g.palm_radius),
        ];
        for (name, v) in lengths {
            if !(v.is_finite() && v > 0.0 && v <= MAX_LENGTH_M) {
                return Err(err(format!(
                    "{name} must be a positive length up to {MAX_LENGTH_M} m, got {v}"
                )));
            }
        }
        for (name, v) in [
            ("min_opening", g.min_opening),
            ("clearance", g.clearance),
            ("approach_distance", g.approach_distance),
            ("mu", g.mu),
            ("torsion", g.torsion),
        ] {
            if !(v.is_finite() && (0.0..=MAX_LENGTH_M).contains(&v)) {
                return Err(err(format!(
                    "{name} must be in [0, {MAX_LENGTH_M}], got {v}"
                )));
            }
        }
        if g.min_opening >= g.max_opening {
            return Err(err("min_opening must be below max_opening".into()));
        }
        if g.roll_samples == 0 || g.roll_samples > MAX_ROLL_SAMPLES {
            return Err(err(format!(
                "roll_samples must be 1 to {MAX_ROLL_SAMPLES}, got {}",
                g.roll_samples
            )));
        }
        Ok(g)
    }

    /// Whether an object width fits between the jaws (with clearance).
    pub fn fits(&self, width: f64) -> bool {
        width >= self.min_opening && width + self.clearance <= self.max_opening
    }

    /// Where the jaws, closing along the tool x axis at `object_from_tool`,
    /// meet `shape` (object frame): each jaw starts at half the maximum
    /// opening and travels to the tool origin; they grip when both meet the
    /// surface, at least the minimum opening apart, with the inward normals
    /// within the friction cone about the closing axis. The contacts are
    /// the `-x` jaw's, then the `+x` jaw's.
    pub fn jaw_contacts(
        &self,
        shape: &ObjectShape,
        object_from_tool: &Isometry3<f64>,
    ) -> Result<[ContactPoint; 2], JawMiss> {
        let half = self.max_opening / 2.0;
        let cos_cone = (1.0 / (1.0 + self.mu * self.mu)).sqrt();
        let o = Point3::from(object_from_tool.translation.vector);
        let x = object_from_tool.rotation * Vector3::x();
        let (a0, b0) = (o - x * half, o + x * half);
        let (Some((ta, na)), Some((tb, nb))) = (
            shape.first_hit(&a0, &x, half),
            shape.first_hit(&b0, &-x, half),
        ) else {
            return Err(JawMiss::Nothing);
        };
        let (pa, pb) = (a0 + x * ta, b0 - x * tb);
        let width = (pb - pa).norm();
        if width < self.min_opening {
            return Err(JawMiss::TooNarrow(width));
        }
        let (na_in, nb_in) = (-na, -nb);
        if na_in.dot(&x) < cos_cone || nb_in.dot(&-x) < cos_cone {
            return Err(JawMiss::OutsideCone);
        }
        Ok([
            ContactPoint {
                point: pa.coords,
                normal_in: na_in,
            },
            ContactPoint {
                point: pb.coords,
                normal_in: nb_in,
            },
        ])
    }

    /// How many steps of tool error the jaw rule survives at
    /// `object_from_tool`: the largest `k <= JAW_TOLERANCE_LEVELS` such
    /// that the jaws still grip (`jaw_contacts`) with the tool moved by
    /// up to `k` times [`JAW_TOLERANCE_STEP`] (every quarter step) along
    /// each of its axes either way, and with its closing axis tilted as
    /// many times the step's angle about `y` and about `z` either way.
    /// 0 where only the exact pose grips (or not even that). A grasp on a
    /// thin edge, or with its normals at the friction cone's rim, scores
    /// 0: the servo's millimetre of error then closes on nothing or slips.
    pub fn jaw_tolerance(&self, shape: &ObjectShape, object_from_tool: &Isometry3<f64>) -> usize {
        use nalgebra::{Translation3, UnitQuaternion};
        let (dp, da) = JAW_TOLERANCE_STEP;
        // Every quarter step: a scanned surface's facets turn its normal
        // within a millimetre, so a grasp that grips 1 mm off may not grip
        // 0.25 mm off.
        for sub in 1..=4 * JAW_TOLERANCE_LEVELS {
            let f = sub as f64 / 4.0;
            let (d, a) = (dp * f, da * f);
            let moves = [
                Vector3::new(d, 0.0, 0.0),
                Vector3::new(-d, 0.0, 0.0),
                Vector3::new(0.0, d, 0.0),
                Vector3::new(0.0, -d, 0.0),
                Vector3::new(0.0, 0.0, d),
                Vector3::new(0.0, 0.0, -d),
            ]
            .map(|v| Isometry3::from_parts(Translation3::from(v), UnitQuaternion::identity()));
            let tilts = [
                Vector3::y() * a,
                Vector3::y() * -a,
                Vector3::z() * a,
                Vector3::z() * -a,
            ]
            .map(|w| {
                Isometry3::from_parts(
                    Translation3::identity(),
                    UnitQuaternion::from_scaled_axis(w),
                )
            });
            let grips = moves
                .iter()
                .chain(&tilts)
                .all(|m| self.jaw_contacts(shape, &(object_from_tool * m)).is_ok());
            if !grips {
                return (sub - 1) / 4;
            }
        }
        JAW_TOLERANCE_LEVELS
    }

    /// Collision capsules in the tool frame at jaw opening `opening`.
    pub fn capsules_in_tool(&self, opening: f64) -> Vec<(GripperPart, Capsule)> {
        let x = opening / 2.0 + self.finger_radius;
        let x_shaft = x + self.pad_thickness;
        let z_palm = -self.finger_length;
        let z_pad = -self.pad_length / 2.0;
        let z_tip = self.pad_length / 2.0;
        let mut out = vec![(
            GripperPart::Palm,
            Capsule {
                a: Point3::new(-x_shaft, 0.0, z_palm - self.palm_radius),
                b: Point3::new(x_shaft, 0.0, z_palm - self.palm_radius),
                radius: self.palm_radius,
            },
        )];
        for s in [-1.0, 1.0] {
            out.push((
                GripperPart::Finger,
                Capsule {
                    a: Point3::new(s * x_shaft, 0.0, z_palm),
                    b: Point3::new(s * x_shaft, 0.0, z_pad - self.finger_radius),
                    radius: self.finger_radius,
                },
            ));
            out.push((
                GripperPart::Pad,
                Capsule {
                    a: Point3::new(s * x, 0.0, z_pad),
                    b: Point3::new(s * x, 0.0, z_tip),
                    radius: self.finger_radius,
                },
            ));
        }
        out
    }
}
