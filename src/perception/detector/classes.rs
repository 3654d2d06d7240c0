//! Which of a detector's classes is the object: the class named like the
//! mesh (file stem, or the folder of a `textured.obj` / `model.obj`), or a
//! `--class` given by name or index. Shared by `pose-replay` and `fly`.
//! Owns the lookup and its errors, not the detector.

use std::path::{Path, PathBuf};

/// Why no class of a detector could be chosen.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ClassError {
    /// No class is named like the mesh.
    #[error("{}: the detector has no class {name:?} for {} (its classes: {}); train one for this mesh or name the class with --class", model.display(), mesh.display(), if classes.is_empty() { "none named".to_string() } else { classes.join(", ") })]
    NoClassForMesh {
        /// The model file.
        model: PathBuf,
        /// The mesh.
        mesh: PathBuf,
        /// The name looked for.
        name: String,
        /// The detector's class names.
        classes: Vec<String>,
    },
    /// A class index past the detector's classes.
    #[error("--class {index}: {} has {count} classes (0..{})", model.display(), count.saturating_sub(1))]
    IndexOutOfRange {
        /// The model file.
        model: PathBuf,
        /// The index given.
        index: usize,
        /// Classes the detector has.
        count: usize,
    },
    /// A class name the detector does not have.
    #[error("--class {name:?}: not a class of {} (a name from its class list, or an index)", model.display())]
    UnknownName {
        /// The model file.
        model: PathBuf,
        /// The name given.
        name: String,
    },
}

/// The class of `names` (the detector's, from `model`) named like `mesh`,
/// case-insensitive.
pub fn class_of_mesh(names: &[String], model: &Path, mesh: &Path) -> Result<usize, ClassError> {
    let name = crate::mesh::object_name(mesh);
    names
        .iter()
        .position(|n| n.eq_ignore_ascii_case(&name))
        .ok_or_else(|| ClassError::NoClassForMesh {
            model: model.to_path_buf(),
            mesh: mesh.to_path_buf(),
            name,
            classes: names.to_vec(),
        })
}

/// `--class` as an index into `names`: a name (case-insensitive) or an
/// index (any index when the detector names no classes); `None` for none.
pub fn class_index(
    names: &[String],
    model: &Path,
    class: Option<&str>,
) -> Result<Option<usize>, ClassError> {
    let Some(c) = class else { return Ok(None) };
    if let Ok(index) = c.trim().parse::<usize>() {
        if names.is_empty() || index < names.len() {
            return Ok(Some(index));
        }
        return Err(ClassError::IndexOutOfRange {
            model: model.to_path_buf(),
            index,
            count: names.len(),
        });
    }
    match names.iter().position(|n| n.eq_ignore_ascii_case(c.trim())) {
        Some(i) => Ok(Some(i)),
        None => Err(ClassError::UnknownName {
            model: model.to_path_buf(),
            name: c.to_string(),
        }),
    }
}
