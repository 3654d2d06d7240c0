//! What several subcommands share on the command line: the mesh units
//! flag, the platform flags of `rank` and `hold`, the `--topics` syntax of
//! `pose-replay` and `fly --camera-topics`, and a mesh's object with its
//! warnings on stderr. No subcommand is a library for another.

use std::path::PathBuf;

use aerograsp::flight::setup::{self, SetupError};
use aerograsp::flight::MeshObject;
use aerograsp::mesh::{self, Units};
use aerograsp::planner::Planner;
use aerograsp::recording::discover::Topics;
use anyhow::bail;
use clap::ValueEnum;

use crate::output::warn;

/// Units of the mesh file's coordinates.
#[derive(Clone, Copy, ValueEnum)]
pub(crate) enum UnitsArg {
    /// Metres.
    M,
    /// Millimetres.
    Mm,
}

impl From<UnitsArg> for Units {
    fn from(u: UnitsArg) -> Units {
        match u {
            UnitsArg::M => Units::Metres,
            UnitsArg::Mm => Units::Millimetres,
        }
    }
}

/// The arms, their mounts and the gripper (`rank`, `hold`).
#[derive(clap::Args)]
pub(crate) struct PlatformArgs {
    /// Arm model on both sides: 4dof, 6dof, or a .urdf / .dh.json file.
    #[arg(long, default_value = "4dof")]
    pub(crate) arms: String,
    /// Both arm mounts pitched forward by this much (deg; a scenario's
    /// arms.mount_pitch_deg).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true)]
    pub(crate) mount_pitch: f64,
    /// Gripper description (JSON, see models/gripper_strong.json).
    #[arg(long)]
    pub(crate) gripper: Option<PathBuf>,
}

impl PlatformArgs {
    /// The planner of these arms, mounts and gripper (the strong one
    /// without `--gripper`), with the default options.
    pub(crate) fn planner(&self) -> Result<Planner, SetupError> {
        setup::planner(&self.arms, self.mount_pitch, self.gripper.as_deref())
    }
}

/// The object of a mesh file: [`MeshObject::load`], with its warnings
/// printed on stderr.
pub(crate) fn object_from_mesh(
    mp: &std::path::Path,
    units: mesh::Units,
    resolution: f64,
    db_dir: &std::path::Path,
) -> anyhow::Result<MeshObject> {
    let (o, warnings) = MeshObject::load(mp, units, resolution, db_dir)?;
    for w in &warnings {
        warn(w);
    }
    Ok(o)
}

/// The topics of `flag` (`--topics`; sim-record's defaults for the rest),
/// and which keys were given.
pub(crate) fn parse_topics(flag: &str, s: Option<&str>) -> anyhow::Result<(Topics, Vec<String>)> {
    let mut t = Topics::default();
    let mut given = Vec::new();
    for kv in s.unwrap_or("").split(',').filter(|x| !x.trim().is_empty()) {
        let Some((k, v)) = kv.split_once('=') else {
            bail!("{flag} {kv:?}: expected KEY=TOPIC");
        };
        let slot = match k.trim() {
            "color" => &mut t.color,
            "depth" => &mut t.depth,
            "camera_info" => &mut t.camera_info,
            "mocap_object" => &mut t.mocap_object,
            "mocap_uav" => &mut t.mocap_uav,
            "tf_static" => &mut t.tf_static,
            "tf" => &mut t.tf,
            other => bail!("{flag}: unknown key {other:?} (color, depth, camera_info, mocap_object, mocap_uav, tf_static, tf)"),
        };
        *slot = v.trim().to_string();
        given.push(k.trim().to_string());
    }
    Ok((t, given))
}
