//! The file boundary of `perception`: reading and writing PLY point clouds
//! (ASCII and binary little-endian; vertex properties `x y z`, optional
//! `nx ny nz`, optional `red green blue`, as Open3D writes them). This is
//! the only file in `perception` that touches the file system.
//!
//! Owns: the PLY header, property types (char/uchar/short/ushort/int/uint/
//! float/double and their `int8`..`float64` aliases), colour scaling (`uchar`
//! 0..255 to 0..1; float colours taken as 0..1). Does not own: meshes (see
//! `mesh`), or dropping NaN points (the caller decides, see
//! [`super::cloud::PointCloud::drop_non_finite`]). Elements other than
//! `vertex` are allowed after it and ignored; before it only elements without
//! list properties are skipped.

use std::path::{Path, PathBuf};

use super::cloud::PointCloud;

/// Why a PLY point cloud could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum PlyProblem {
    /// The file could not be read or written.
    #[error(transparent)]
    Io(#[from] std::io::Error),
    /// The header is malformed or uses something this reader does not support.
    #[error("bad PLY header: {0}")]
    Header(String),
    /// The vertex data is malformed.
    #[error("bad PLY data: {0}")]
    Data(String),
    /// The file ends before the vertices its header announces.
    #[error("truncated: {0}")]
    Truncated(String),
}

/// A PLY file that could not be read or written: the path and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct PlyError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong.
    pub problem: PlyProblem,
}

impl From<crate::ply::PlyError> for PlyProblem {
    fn from(e: crate::ply::PlyError) -> Self {
        use crate::ply::PlyError as E;
        match e {
            E::Header { .. } => PlyProblem::Header(e.to_string()),
            E::Data { .. } => PlyProblem::Data(e.to_string()),
            E::Truncated(s) => PlyProblem::Truncated(s),
        }
    }
}

/// Reads a PLY point cloud. Faces and other elements after the vertices are
/// ignored. NaN coordinates are kept (see
/// [`PointCloud::drop_non_finite`]).
pub fn read_ply(path: &Path) -> Result<PointCloud, PlyError> {
    let err = |problem| PlyError {
        path: path.to_path_buf(),
        problem,
    };
    let bytes = std::fs::read(path).map_err(|e| err(PlyProblem::Io(e)))?;
    parse_ply(&bytes).map_err(err)
}

/// Parses the bytes of a PLY point cloud (see [`read_ply`]) through the
/// one PLY reader ([`crate::ply`]): the `vertex` element's `x y z`, and
/// `nx ny nz` and `red green blue` where all three are there (integer
/// colours scaled from 0..255 to 0..1).
pub fn parse_ply(bytes: &[u8]) -> Result<PointCloud, PlyProblem> {
    let h = crate::ply::parse_header(bytes)?;
    let (vi, vertex) = h
        .element("vertex")
        .ok_or_else(|| PlyProblem::Header("no vertex element".into()))?;
    let idx = |name: &str| vertex.scalar(name);
    let mut xyz = [0usize; 3];
    for (k, need) in ["x", "y", "z"].iter().enumerate() {
        xyz[k] = idx(need)
            .ok_or_else(|| PlyProblem::Header(format!("vertex element has no property {need}")))?
            .0;
    }
    let all = |names: [&str; 3]| -> Option<[(usize, crate::ply::Scalar); 3]> {
        Some([idx(names[0])?, idx(names[1])?, idx(names[2])?])
    };
    let nrm = all(["nx", "ny", "nz"]);
    let rgb = all(["red", "green", "blue"]);
    let n = vertex.count;
    let mut points = Vec::with_capacity(n);
    let mut normals = nrm.map(|_| Vec::with_capacity(n));
    let mut colors = rgb.map(|_| Vec::with_capacity(n));
    h.read_rows(bytes, vi, |ei, _, s, _| {
        if ei != vi {
            return Ok(());
        }
        points.push(xyz.map(|i| s[i] as f32));
        if let (Some(v), Some(o)) = (normals.as_mut(), nrm) {
            v.push(o.map(|(i, _)| s[i] as f32));
        }
        if let (Some(v), Some(o)) = (colors.as_mut(), rgb) {
            v.push(o.map(|(i, t)| {
                let scale = if t.is_int() { 1.0 / 255.0 } else { 1.0 };
                (s[i] * scale) as f32
            }));
        }
        Ok(())
    })?;
    Ok(PointCloud {
        points,
        normals,
        colors,
    })
}

/// PLY encoding to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlyFormat {
    /// Text, one vertex per line.
    Ascii,
    /// Binary little-endian (what Open3D writes by default).
    BinaryLittleEndian,
}

/// Serialises a cloud as PLY: `float x y z`, `float nx ny nz` when it has
/// normals, `uchar red green blue` when it has colours (rounded from 0..1).
pub fn ply_bytes(cloud: &PointCloud, format: PlyFormat) -> Vec<u8> {
    let mut out = Vec::with_capacity(cloud.len() * 27 + 256);
    let fmt = match format {
        PlyFormat::Ascii => "ascii",
        PlyFormat::BinaryLittleEndian => "binary_little_endian",
    };
    let mut hdr = format!(
        "ply\nformat {fmt} 1.0\ncomment written by aerograsp\nelement vertex {}\nproperty float x\nproperty float y\nproperty float z\n",
        cloud.len()
    );
    if cloud.normals.is_some() {
        hdr.push_str("property float nx\nproperty float ny\nproperty float nz\n");
    }
    if cloud.colors.is_some() {
        hdr.push_str("property uchar red\nproperty uchar green\nproperty uchar blue\n");
    }
    hdr.push_str("end_header\n");
    out.extend_from_slice(hdr.as_bytes());
    let byte = |c: f32| (c.clamp(0.0, 1.0) * 255.0).round() as u8;
    for i in 0..cloud.len() {
        let p = cloud.points[i];
        let n = cloud.normals.as_ref().map(|v| v[i]);
        let c = cloud.colors.as_ref().map(|v| v[i].map(byte));
        match format {
            PlyFormat::BinaryLittleEndian => {
                for v in p.iter().chain(n.iter().flatten()) {
                    out.extend_from_slice(&v.to_le_bytes());
                }
                if let Some(c) = c {
                    out.extend_from_slice(&c);
                }
            }
            PlyFormat::Ascii => {
                let mut line = format!("{} {} {}", p[0], p[1], p[2]);
                if let Some(n) = n {
                    line.push_str(&format!(" {} {} {}", n[0], n[1], n[2]));
                }
                if let Some(c) = c {
                    line.push_str(&format!(" {} {} {}", c[0], c[1], c[2]));
                }
                line.push('\n');
                out.extend_from_slice(line.as_bytes());
            }
        }
    }
    out
}

/// Writes a cloud as PLY (see [`ply_bytes`]) with `fs::write_atomic`.
pub fn write_ply(path: &Path, cloud: &PointCloud, format: PlyFormat) -> Result<(), PlyError> {
    let err = |e: std::io::Error| PlyError {
        path: path.to_path_buf(),
        problem: PlyProblem::Io(e),
    };
    crate::fs::write_atomic(path, &ply_bytes(cloud, format)).map_err(err)
}
