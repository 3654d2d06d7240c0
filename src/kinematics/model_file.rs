//! The file I/O boundary of `kinematics`: reads an arm model file and hands
//! its text to the pure parsers (`dh.rs` for `.json`, `urdf.rs` for
//! `.urdf`/`.xml`), or resolves a built-in name.
//!
//! Owns: reading files, choosing the parser by extension. Does not own: any
//! parsing or maths.

use std::path::Path;

use super::{dh::DhModel, hecatonquiros, urdf, Chain, KinematicsError};

/// Load `4dof`, `6dof` (built-in) or a model file (`*.json`: DH, `*.urdf`
/// or `*.xml`: URDF).
pub fn load_arm(spec: &str) -> Result<Chain, KinematicsError> {
    if let Some(c) = hecatonquiros::builtin(spec) {
        return c;
    }
    let path = Path::new(spec);
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let kind = match ext.as_deref() {
        Some("json") => "dh",
        Some("urdf") | Some("xml") => "urdf",
        _ => return Err(KinematicsError::UnknownArm(spec.to_string())),
    };
    let text = std::fs::read_to_string(path).map_err(|source| KinematicsError::Io {
        origin: spec.to_string(),
        source,
    })?;
    match kind {
        "dh" => DhModel::from_json_str(&text, spec)?.to_chain(spec),
        _ => urdf::chain_from_urdf_str(&text, spec),
    }
}
