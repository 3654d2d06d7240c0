//! Triangle meshes: loading OBJ, STL and PLY files into one canonical [`Mesh`].
//!
//! Owns: file parsing (`obj.rs`, `stl.rs`, `ply.rs`), unit conversion,
//! validation, exact vertex welding, degenerate-face removal, the watertight
//! and orientation checks, and the content hash of the canonical geometry.
//! Does not own: anything about grasps, rays or robots (see `contact`).
//!
//! Canonical geometry, the input of the content hash, is defined as:
//! 1. coordinates converted to metres (`Units`), `-0.0` replaced by `0.0`;
//! 2. vertices welded when their coordinates are bit-for-bit equal (YCB STL
//!    files repeat each vertex once per face; exact welding restores the
//!    shared topology without ever merging two distinct points, so thin
//!    features are never collapsed);
//! 3. faces whose three corners are collinear (exact predicate) dropped;
//! 4. vertices renumbered in order of first use by the faces (unused ones
//!    removed), faces in file order;
//! 5. a closed mesh whose signed volume is negative has every face flipped, so
//!    that normals point outward.

pub mod appearance;
mod canon;
mod obj;
pub(crate) mod ply;
mod stl;

use std::fmt;
use std::path::{Path, PathBuf};

use nalgebra::{Point3, Vector3};
use sha2::{Digest, Sha256};

pub use canon::canonicalize;
pub(crate) use canon::canonicalize_tracked;

/// The unit of the coordinates in a mesh file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum Units {
    /// Metres (YCB models).
    Metres,
    /// Millimetres (LM-O / BOP models).
    Millimetres,
}

impl Units {
    /// Factor that converts a coordinate in this unit to metres.
    pub fn to_metres(self) -> f64 {
        match self {
            Units::Metres => 1.0,
            Units::Millimetres => 1e-3,
        }
    }

    /// Short name as used on the command line (`m`, `mm`).
    pub fn name(self) -> &'static str {
        match self {
            Units::Metres => "m",
            Units::Millimetres => "mm",
        }
    }
}

/// Why a mesh file could not be loaded. Every variant names what is wrong;
/// [`MeshError`] adds the file.
#[derive(Debug, thiserror::Error)]
pub enum MeshProblem {
    /// The file could not be read at all.
    #[error("cannot read file: {0}")]
    Io(#[from] std::io::Error),
    /// The extension is not one of .obj, .stl, .ply.
    #[error("unknown mesh format (expected .obj, .stl or .ply)")]
    UnknownFormat,
    /// The file has zero bytes.
    #[error("empty file")]
    Empty,
    /// The file ends before the data its header announces.
    #[error("truncated: {0}")]
    Truncated(String),
    /// A syntax or header error, with the line where it was found when known.
    #[error("{}{msg}", line.map(|l| format!("line {l}: ")).unwrap_or_default())]
    Parse {
        /// 1-based line number, for text formats.
        line: Option<usize>,
        /// What is wrong.
        msg: String,
    },
    /// A vertex coordinate is NaN or infinite.
    #[error("vertex {vertex} has a non-finite coordinate ({x}, {y}, {z})")]
    NonFinite {
        /// 0-based vertex index in the file.
        vertex: usize,
        /// Coordinates as read.
        x: f64,
        /// Coordinates as read.
        y: f64,
        /// Coordinates as read.
        z: f64,
    },
    /// A face refers to a vertex that does not exist.
    #[error("face {face} refers to vertex {index}, but the file has {vertices} vertices")]
    IndexOutOfRange {
        /// 0-based face index in the file (after triangulation).
        face: usize,
        /// The offending 0-based index.
        index: u64,
        /// Number of vertices in the file.
        vertices: usize,
    },
    /// The file contains no faces, or only degenerate ones.
    #[error("no faces{}", if *.degenerate > 0 { format!(" (all {} faces are degenerate)", .degenerate) } else { String::new() })]
    NoFaces {
        /// Degenerate faces that were dropped.
        degenerate: usize,
    },
}

/// A mesh file that could not be loaded: the path and the problem.
#[derive(Debug, thiserror::Error)]
#[error("{}: {problem}", path.display())]
pub struct MeshError {
    /// The file.
    pub path: PathBuf,
    /// What is wrong with it.
    pub problem: MeshProblem,
}

/// Triangles as read from a file, before validation and welding.
#[derive(Debug, Default, Clone)]
pub struct RawMesh {
    /// Vertex positions in file units.
    pub positions: Vec<[f64; 3]>,
    /// Triangles as indices into `positions` (not yet range-checked).
    pub faces: Vec<[u64; 3]>,
}

/// A validated, welded, outward-oriented triangle mesh in metres.
#[derive(Debug, Clone, PartialEq)]
pub struct Mesh {
    /// Vertex positions in the mesh frame, metres.
    pub vertices: Vec<Point3<f64>>,
    /// Triangles, counter-clockwise seen from outside when `report.watertight`.
    pub faces: Vec<[u32; 3]>,
}

/// What loading found out about a mesh; printed by `graspgen`.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct MeshReport {
    /// Units the file was read in.
    pub units: &'static str,
    /// Vertices in the file.
    pub file_vertices: usize,
    /// Triangles in the file (after fan triangulation of polygons).
    pub file_faces: usize,
    /// Vertices after exact welding.
    pub vertices: usize,
    /// Triangles kept.
    pub faces: usize,
    /// Zero-area triangles dropped.
    pub degenerate_faces: usize,
    /// Undirected edges used by only one triangle.
    pub boundary_edges: usize,
    /// Undirected edges used by three or more triangles.
    pub non_manifold_edges: usize,
    /// Edges used twice in the same direction (inconsistent winding).
    pub misoriented_edges: usize,
    /// Every edge shared by exactly two triangles with opposite winding.
    pub watertight: bool,
    /// Faces were flipped because the closed mesh was oriented inward.
    pub flipped: bool,
    /// Axis-aligned extent in metres.
    pub extent: [f64; 3],
    /// Signed volume in cubic metres (meaningful when watertight).
    pub volume: f64,
    /// Human-readable warnings (wrong units, not watertight, ...).
    pub warnings: Vec<String>,
}

/// SHA-256 of the canonical geometry (see the module docs).
#[derive(Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub struct ContentHash(pub [u8; 32]);

impl ContentHash {
    /// Lower-case hexadecimal digits.
    pub fn to_hex(&self) -> String {
        self.0.iter().map(|b| format!("{b:02x}")).collect()
    }
}

impl fmt::Debug for ContentHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "ContentHash({})", self.to_hex())
    }
}

impl fmt::Display for ContentHash {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.to_hex())
    }
}

/// File stems that name a file format's convention, not the object: such a
/// mesh is named by its folder (`ycb_051_large_clamp/textured.obj`).
pub const GENERIC_STEMS: [&str; 5] = [
    "textured",
    "model",
    "mesh",
    "nontextured",
    "textured_simple",
];

/// The object's name for a mesh file: its stem, or its folder's name for a
/// [`GENERIC_STEMS`] file (detector classes and dataset labels use it).
pub fn object_name(path: &Path) -> String {
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "object".into());
    if GENERIC_STEMS.contains(&stem.to_ascii_lowercase().as_str()) {
        if let Some(dir) = path.parent().and_then(|d| d.file_name()) {
            return dir.to_string_lossy().into_owned();
        }
    }
    stem
}

/// Load a mesh file (format from its extension) in the given units.
pub fn load(path: &Path, units: Units) -> Result<(Mesh, MeshReport), MeshError> {
    let err = |problem| MeshError {
        path: path.to_path_buf(),
        problem,
    };
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let bytes = std::fs::read(path).map_err(|e| err(MeshProblem::Io(e)))?;
    from_bytes(&bytes, ext.as_deref().unwrap_or(""), units).map_err(err)
}

/// Parse the bytes of a mesh file of `format` (`"stl"`, `"ply"` or
/// `"obj"`, lower case) in the given units: [`load`] without the file.
pub fn from_bytes(
    bytes: &[u8],
    format: &str,
    units: Units,
) -> Result<(Mesh, MeshReport), MeshProblem> {
    if bytes.is_empty() {
        return Err(MeshProblem::Empty);
    }
    let raw = match format {
        "stl" => stl::parse(bytes),
        "ply" => ply::parse(bytes),
        "obj" => obj::parse(bytes),
        _ => Err(MeshProblem::UnknownFormat),
    }?;
    canonicalize(raw, units)
}

impl Mesh {
    /// Closed, oriented consistently and outward (positive volume): what
    /// `load` makes of a watertight file. Back-face culling is exact on it.
    pub fn is_closed_outward(&self) -> bool {
        canon::closes(&self.faces) && self.signed_volume() > 0.0
    }

    /// Build a mesh from in-memory triangles in metres (validated and welded
    /// like a file; used by tests and generators).
    pub fn from_triangles(
        positions: Vec<[f64; 3]>,
        faces: Vec<[u32; 3]>,
    ) -> Result<(Mesh, MeshReport), MeshProblem> {
        canonicalize(
            RawMesh {
                positions,
                faces: faces.iter().map(|f| f.map(u64::from)).collect(),
            },
            Units::Metres,
        )
    }

    /// The three corners of face `f`.
    pub fn triangle(&self, f: usize) -> [Point3<f64>; 3] {
        self.faces[f].map(|i| self.vertices[i as usize])
    }

    /// Unnormalised normal (b - a) x (c - a) of face `f`; length is twice the area.
    pub fn face_cross(&self, f: usize) -> Vector3<f64> {
        let [a, b, c] = self.triangle(f);
        (b - a).cross(&(c - a))
    }

    /// Outward unit normal of face `f` (zero for a face too small to normalise).
    pub fn face_normal(&self, f: usize) -> Vector3<f64> {
        self.face_cross(f)
            .try_normalize(0.0)
            .unwrap_or_else(Vector3::zeros)
    }

    /// Axis-aligned bounding box (min, max) in the mesh frame.
    pub fn aabb(&self) -> (Point3<f64>, Point3<f64>) {
        let mut lo = Point3::new(f64::INFINITY, f64::INFINITY, f64::INFINITY);
        let mut hi = Point3::new(f64::NEG_INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY);
        for v in &self.vertices {
            for k in 0..3 {
                lo[k] = lo[k].min(v[k]);
                hi[k] = hi[k].max(v[k]);
            }
        }
        (lo, hi)
    }

    /// Extent of the axis-aligned bounding box, metres.
    pub fn extent(&self) -> [f64; 3] {
        let (lo, hi) = self.aabb();
        [hi.x - lo.x, hi.y - lo.y, hi.z - lo.z]
    }

    /// Signed volume (divergence theorem); positive for an outward-oriented closed mesh.
    pub fn signed_volume(&self) -> f64 {
        self.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| self.vertices[i as usize].coords);
                a.dot(&b.cross(&c))
            })
            .sum::<f64>()
            / 6.0
    }

    /// Volume and centre of mass of the enclosed solid (uniform density),
    /// by the divergence theorem over tetrahedra from the origin. Meaningful
    /// for a closed, outward-oriented mesh; `None` when the volume is not
    /// positive.
    pub fn mass_properties(&self) -> Option<(f64, Point3<f64>)> {
        let mut vol6 = 0.0;
        let mut first = Vector3::zeros();
        for f in &self.faces {
            let [a, b, c] = f.map(|i| self.vertices[i as usize].coords);
            let d = a.dot(&b.cross(&c));
            vol6 += d;
            first += (a + b + c) * d;
        }
        if vol6.is_nan() || vol6 <= 0.0 {
            return None;
        }
        Some((vol6 / 6.0, Point3::from(first / (4.0 * vol6))))
    }

    /// Largest distance from `c` to a vertex (the torque scale of grasp quality).
    pub fn max_distance_from(&self, c: &Point3<f64>) -> f64 {
        self.vertices
            .iter()
            .map(|v| (v - c).norm())
            .fold(0.0, f64::max)
    }

    /// Total surface area, square metres.
    pub fn area(&self) -> f64 {
        (0..self.faces.len())
            .map(|f| self.face_cross(f).norm() * 0.5)
            .sum()
    }

    /// SHA-256 of the canonical geometry: a domain tag, the vertex count, the
    /// coordinates as little-endian f64 bits, the face count and the indices
    /// as little-endian u32.
    pub fn content_hash(&self) -> ContentHash {
        let mut h = Sha256::new();
        h.update(b"aerograsp-mesh-v1");
        h.update((self.vertices.len() as u64).to_le_bytes());
        for v in &self.vertices {
            for k in 0..3 {
                h.update(v[k].to_bits().to_le_bytes());
            }
        }
        h.update((self.faces.len() as u64).to_le_bytes());
        for f in &self.faces {
            for &i in f {
                h.update(i.to_le_bytes());
            }
        }
        ContentHash(h.finalize().into())
    }
}

/// Parse a decimal number, as the text formats need.
fn parse_f64(tok: &str, line: usize, what: &str) -> Result<f64, MeshProblem> {
    tok.parse::<f64>().map_err(|_| MeshProblem::Parse {
        line: Some(line),
        msg: format!("{what}: '{tok}' is not a number"),
    })
}
