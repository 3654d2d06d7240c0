//! The flight room, above `mission` and `sim`: a scenario file
//! ([`scenario`]), the assembly of its parts ([`setup`]: object, database,
//! planner, textures, detector), one simulated flight from them ([`Flight`]:
//! the world, the mission, a run), the Foxglove log of a flight ([`log`]),
//! and a Monte Carlo campaign's records and summary ([`campaign`]). The one
//! place that knows both the mission and the simulated world; `fly` and
//! `merge` only parse, call and print.
//!
//! Owns: how a scenario becomes a world and a mission, the seeded fault
//! E-stop of a run, the campaign's statistics. Does not own: physics
//! (`sim`), the state machines (`mission`), perception.

pub mod campaign;
pub mod hil;
pub mod live;
pub mod log;
pub mod scenario;
pub mod setup;

use nalgebra::Point3;

use crate::sim::world::{PipelineError, SimWorld, VisionErrors, Visual};
use std::path::{Path, PathBuf};

use crate::contact::{BoxKind, ContactSet, GridParams};
use crate::grasp_db::{self, MeshSummary};
use crate::mesh::{self, Mesh};
pub use scenario::{Scenario, ScenarioError, VisionMode};
pub use setup::{Assembly, SetupError};

use crate::sim::world::FAULT_STREAM;

/// The object of a flight (and of `rank --mesh`): the canonical mesh and
/// its contacts, from the database cached in a folder (generated there on a
/// miss, axis-aligned lattice).
pub struct MeshObject {
    /// The canonical mesh.
    pub mesh: Mesh,
    /// Whether it is closed and oriented outward.
    pub watertight: bool,
    /// Its contacts.
    pub contacts: ContactSet,
    /// The database file they came from.
    pub db: PathBuf,
    /// The mesh file and what a database records of it (for `regrid`).
    source: (PathBuf, MeshSummary),
}

/// Why a flight's object could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum ObjectError {
    /// The mesh file.
    #[error(transparent)]
    Mesh(#[from] mesh::MeshError),
    /// Its contact database could not be loaded or generated.
    #[error("{}: {source}", path.display())]
    Db {
        /// The mesh file.
        path: PathBuf,
        /// What went wrong.
        source: grasp_db::GenerateError,
    },
}

impl MeshObject {
    /// The mesh at `path` and its contacts at `resolution` (m) from the
    /// database in `db_dir`; also the mesh loader's warnings, each naming
    /// the file.
    pub fn load(
        path: &Path,
        units: mesh::Units,
        resolution: f64,
        db_dir: &Path,
    ) -> Result<(MeshObject, Vec<String>), ObjectError> {
        let (m, report) = mesh::load(path, units)?;
        let summary = MeshSummary::of(&m, &report);
        let warnings = report
            .warnings
            .iter()
            .map(|w| format!("{}: {w}", path.display()))
            .collect();
        let (contacts, db) = contacts_of(&m, path, &summary, resolution, db_dir)?;
        Ok((
            MeshObject {
                mesh: m,
                watertight: report.watertight,
                contacts,
                db,
                source: (path.to_path_buf(), summary),
            },
            warnings,
        ))
    }

    /// The same mesh's contacts at another `resolution` (m), from (or
    /// generated into) the database in `db_dir`; the mesh is not read again.
    pub fn regrid(&mut self, resolution: f64, db_dir: &Path) -> Result<(), ObjectError> {
        let (path, summary) = &self.source;
        (self.contacts, self.db) = contacts_of(&self.mesh, path, summary, resolution, db_dir)?;
        Ok(())
    }
}

/// The contacts of mesh `m` (read from `path`) at `resolution` from the
/// database cache in `db_dir`, and the database file.
fn contacts_of(
    m: &Mesh,
    path: &Path,
    summary: &MeshSummary,
    resolution: f64,
    db_dir: &Path,
) -> Result<(ContactSet, PathBuf), ObjectError> {
    let params = GridParams {
        resolution,
        box_kind: BoxKind::Aabb,
        ..GridParams::default()
    };
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "mesh".into());
    let g = grasp_db::load_or_generate(m, summary.clone(), &params, db_dir, &stem, &|_, _| {})
        .map_err(|source| ObjectError::Db {
            path: path.to_path_buf(),
            source,
        })?;
    Ok((g.payload.contacts, g.path))
}

/// Why a flight's world could not be built.
#[derive(Debug, thiserror::Error)]
pub enum FlightError {
    /// `vision.mode = "pipeline"` without a mesh to render.
    #[error("vision.mode = \"pipeline\" needs the object mesh")]
    NoMesh,
    /// The pipeline vision could not be set up.
    #[error(transparent)]
    Pipeline(#[from] PipelineError),
    /// A live camera without the servo bus (`flight::hil`).
    #[error("a live camera sees the real object, which only the real grippers can grasp: give the servo bus too")]
    CameraNeedsArms,
}

/// What a simulated flight needs besides the seed.
#[derive(Clone, Copy)]
pub struct Flight<'a> {
    /// The scenario.
    pub scenario: &'a Scenario,
    /// The planner (platform, gripper, options).
    pub planner: &'a crate::planner::Planner,
    /// The object (shape, candidates, contact model).
    pub object: &'a crate::planner::ObjectModel,
    /// What `vision.mode = "pipeline"` renders and how it seeds a track;
    /// unused by the calibrated model.
    pub visual: Option<Visual<'a>>,
}

impl<'a> Flight<'a> {
    /// The world of this flight for `seed` (vision aims at the centre of
    /// mass). Fails only when the pipeline vision is asked for without a
    /// mesh or its model cloud cannot be built.
    pub fn world(&self, seed: u64) -> Result<SimWorld<'a>, FlightError> {
        let mut w = SimWorld::new(
            &self.scenario.sim_spec(),
            seed,
            &self.planner.platform,
            &self.planner.gripper,
            &self.object.shape,
            self.object.contact_model,
            Point3::from(self.object.contact_model.center),
        );
        if self.scenario.vision.mode == VisionMode::Pipeline {
            let Some(v) = self.visual else {
                return Err(FlightError::NoMesh);
            };
            w.use_pipeline(&v)?;
        }
        Ok(w)
    }

    /// The mission of this flight, everything Idle.
    pub fn mission(&self) -> crate::mission::Mission<'a> {
        crate::mission::Mission::new(self.scenario.mission_params(), self.planner, self.object)
    }

    /// Fly once with `seed`; `observe` sees the mission and the world after
    /// every tick.
    pub fn fly(
        &self,
        seed: u64,
        observe: impl FnMut(&crate::mission::Mission<'_>, &SimWorld<'_>),
    ) -> Result<crate::mission::MissionReport, FlightError> {
        Ok(self.fly_scored(seed, observe)?.0)
    }

    /// [`Flight::fly`], with the pipeline vision's scores (`None` with the
    /// calibrated model).
    pub fn fly_scored(
        &self,
        seed: u64,
        observe: impl FnMut(&crate::mission::Mission<'_>, &SimWorld<'_>),
    ) -> Result<(crate::mission::MissionReport, Option<VisionErrors>), FlightError> {
        let mut world = self.world(seed)?;
        let mut params = self.scenario.mission_params();
        // Fault: an emergency stop at a seeded time in a share of the runs.
        let f = self.scenario.faults.estop_rate;
        if f > 0.0 {
            let mut r = crate::sim::rng::stream(seed, FAULT_STREAM, 3);
            if r.uniform() < f {
                params.estop_at = Some(r.uniform() * self.scenario.mission.timeout_s);
            }
        }
        let mut m = crate::mission::Mission::new(params, self.planner, self.object);
        let report = crate::mission::run(&mut m, &mut world, observe);
        Ok((report, world.vision_errors().cloned()))
    }
}
