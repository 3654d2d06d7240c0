//! The assembly of a flight from its scenario: the object's mesh (the
//! scenario's, or one given instead) with its contact database, the arm
//! model and the gripper file resolved beside the scenario file, the
//! planner on the platform's mounts, the planner's object model (refused
//! when the gripper has no candidate on it), and what the pipeline vision
//! needs: the mesh's texture and the scenario's detector with the object's
//! class. [`Assembly`] owns all of it; [`Assembly::flight`] lends it as a
//! [`Flight`]. [`planner`] is the platform alone (`rank`, `hold`).
//!
//! Owns the order of the assembly and its one-line errors. Does not own
//! the scenario file's format (`flight::scenario`), the database
//! (`grasp_db`) or what a flight does (`flight`, `mission`, `sim`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use nalgebra::Point3;

use super::{Flight, MeshObject, ObjectError, Scenario, VisionMode};
use crate::collision::CollisionError;
use crate::kinematics::{model_file, platform::DualArm, KinematicsError};
use crate::mesh::appearance::Appearance;
use crate::mesh::{MeshError, Units};
use crate::perception::detector::{DetectorError, OnnxDetector};
use crate::planner::{Gripper, GripperError, ObjectModel, Planner, PlannerOptions};
use crate::sim::world::{DetectorSpec, Visual};

/// Why a flight could not be assembled.
#[derive(Debug, thiserror::Error)]
pub enum SetupError {
    /// Neither the scenario nor the caller names the object's mesh.
    #[error("no object mesh: give --mesh or set object.mesh in the scenario")]
    NoMesh,
    /// A file the scenario names could not be read.
    #[error("{}: cannot read {what}: {source}", path.display())]
    Read {
        /// The file.
        path: PathBuf,
        /// What it was to be.
        what: &'static str,
        /// Why.
        source: std::io::Error,
    },
    /// The arm model.
    #[error(transparent)]
    Arm(#[from] KinematicsError),
    /// The gripper file.
    #[error(transparent)]
    Gripper(#[from] GripperError),
    /// The object's mesh or its database.
    #[error(transparent)]
    Object(#[from] ObjectError),
    /// The object's collision shape.
    #[error(transparent)]
    Shape(#[from] CollisionError),
    /// The gripper has no grasp candidate on the object.
    #[error("{}: no grasp candidates for this gripper (opening {min_opening:.3}-{max_opening:.3} m, friction {mu}): the object cannot be grasped", mesh.display())]
    NoCandidates {
        /// The mesh.
        mesh: PathBuf,
        /// The gripper's smallest opening (m).
        min_opening: f64,
        /// Its largest (m).
        max_opening: f64,
        /// Its friction coefficient.
        mu: f64,
    },
    /// The mesh's texture.
    #[error(transparent)]
    Appearance(#[from] MeshError),
    /// The scenario's detector, or its class for the object.
    #[error(transparent)]
    Detector(#[from] DetectorError),
}

/// Everything a flight borrows, owned.
pub struct Assembly {
    /// The scenario, as given.
    pub scenario: Scenario,
    /// The object's mesh file.
    pub mesh_path: PathBuf,
    /// Its units.
    pub units: Units,
    /// The mesh and its contacts.
    pub object: MeshObject,
    /// The platform, gripper and planner options.
    pub planner: Planner,
    /// The planner's model of the object.
    pub model: ObjectModel,
    /// The mesh's texture, for the pipeline vision's renders.
    pub appearance: Option<Arc<Appearance>>,
    /// The scenario's detector, when something perceives.
    pub detector: Option<DetectorSpec>,
    /// The mesh loader's warnings, one line each.
    pub warnings: Vec<String>,
}

/// A path of a scenario file: relative paths are beside the file.
pub fn resolve(scenario_file: Option<&Path>, rel: &str) -> PathBuf {
    let p = PathBuf::from(rel);
    match scenario_file.and_then(Path::parent) {
        Some(dir) if p.is_relative() => dir.join(p),
        _ => p,
    }
}

/// The planner of the platform: `arm_model` (4dof, 6dof, or a .urdf /
/// .dh.json file) on both sides, the mounts pitched forward by
/// `mount_pitch_deg`, the gripper of `gripper_file` (the strong one
/// without), the default options.
pub fn planner(
    arm_model: &str,
    mount_pitch_deg: f64,
    gripper_file: Option<&Path>,
) -> Result<Planner, SetupError> {
    let chain = model_file::load_arm(arm_model)?;
    let gripper = match gripper_file {
        Some(path) => {
            let text = std::fs::read_to_string(path).map_err(|source| SetupError::Read {
                path: path.to_path_buf(),
                what: "gripper file",
                source,
            })?;
            Gripper::from_json_str(&text, &path.display().to_string())?
        }
        None => Gripper::strong()?,
    };
    Ok(Planner {
        platform: DualArm::hecatonquiros(chain).with_mount_pitch(mount_pitch_deg),
        gripper,
        options: PlannerOptions::default(),
    })
}

impl Assembly {
    /// Assembles `scenario`, read from `scenario_file` (where its relative
    /// paths start; `None`: the working directory), on `mesh` (else the
    /// scenario's), the database cached in `db_dir`. `live_camera`: a real
    /// camera perceives, so the detector is loaded whatever the vision mode.
    pub fn new(
        scenario: Scenario,
        scenario_file: Option<&Path>,
        mesh: Option<&Path>,
        db_dir: &Path,
        live_camera: bool,
    ) -> Result<Assembly, SetupError> {
        let base = scenario_file;
        let mesh_path = match (mesh, &scenario.object.mesh) {
            (Some(m), _) => m.to_path_buf(),
            (None, Some(m)) => resolve(base, m),
            (None, None) => return Err(SetupError::NoMesh),
        };
        let units = if scenario.object.units == "mm" {
            Units::Millimetres
        } else {
            Units::Metres
        };
        let arm_model =
            if scenario.arms.model.ends_with(".urdf") || scenario.arms.model.ends_with(".json") {
                resolve(base, &scenario.arms.model).display().to_string()
            } else {
                scenario.arms.model.clone()
            };
        let gripper_file = scenario.gripper.file.as_deref().map(|f| resolve(base, f));
        let planner = planner(
            &arm_model,
            scenario.arms.mount_pitch_deg,
            gripper_file.as_deref(),
        )?;
        let mut resolution = scenario.mission.resolution_m;
        let (mut object, warnings) = MeshObject::load(&mesh_path, units, resolution, db_dir)?;
        let mut model = planner.object_model(&object.mesh, &object.contacts)?;
        // Too few candidates (a thin tool on a 5 mm lattice): a finer one.
        let floor = super::scenario::MIN_RESOLUTION_M;
        while model.candidates.len() < scenario.mission.min_candidates && resolution > floor {
            resolution = (resolution * 0.6).max(floor);
            object.regrid(resolution, db_dir)?;
            model = planner.object_model(&object.mesh, &object.contacts)?;
        }
        if model.candidates.is_empty() {
            return Err(SetupError::NoCandidates {
                mesh: mesh_path,
                min_opening: planner.gripper.min_opening,
                max_opening: planner.gripper.max_opening,
                mu: planner.gripper.mu,
            });
        }
        // The pipeline vision: the mesh's texture, and the detector if the
        // scenario names one (tract unless ONNX Runtime is at hand); the
        // live camera's perception is the same chain.
        let pipeline = scenario.vision.mode == VisionMode::Pipeline;
        let appearance = if pipeline {
            let (m, _, look) = crate::mesh::appearance::load_with_appearance(&mesh_path, units)?;
            look.filter(|_| m.faces.len() == object.mesh.faces.len())
                .map(Arc::new)
        } else {
            None
        };
        let detector = match &scenario.vision.detector {
            Some(d) if pipeline || live_camera => {
                let model = resolve(base, d);
                let (_, options, class) = OnnxDetector::load_for_object(
                    &model,
                    scenario.vision.class.as_deref(),
                    &mesh_path,
                )?;
                Some(DetectorSpec {
                    model,
                    options,
                    class,
                })
            }
            _ => None,
        };
        Ok(Assembly {
            scenario,
            mesh_path,
            units,
            object,
            planner,
            model,
            appearance,
            detector,
            warnings,
        })
    }

    /// The flight of this assembly.
    pub fn flight(&self) -> Flight<'_> {
        let sc = &self.scenario;
        Flight {
            scenario: sc,
            planner: &self.planner,
            object: &self.model,
            visual: Some(Visual {
                mesh: &self.object.mesh,
                closed: self.object.watertight,
                appearance: self.appearance.as_ref(),
                detector: self.detector.as_ref(),
                prior_radius_m: sc.vision.prior_radius_m,
                prior: Point3::from(sc.object.position),
                refine: sc.vision.refine,
            }),
        }
    }
}
