//! Contact candidates by parallel grid rays (paper section 4.1, eq. 4).
//!
//! Owns: the bounding box the rays start from (`BoxKind`), the ray grid, the
//! exact rasterisation of the mesh along each box axis, every hit along
//! every ray with its outward normal and entry/exit flag, and the
//! entry/exit pairing of eq. 4. Does not own: files (see `grasp_db`),
//! grippers, robots or grasp quality.
//!
//! # The rays
//! The box is either the mesh's axis-aligned box (`aabb`) or the box aligned
//! with the principal axes of the surface (`pca`: area-weighted second
//! moments of the triangles, axes sorted by decreasing variance,
//! right-handed). For each box axis `k`, the two other axes `(u, v)` (in
//! increasing order) carry a cell-centred square grid of spacing `s`:
//! `n_u = max(1, floor(E_u / s))` lines centred on the face. Each grid line
//! is cast twice, from the `+k` face (towards `-k`) and from the `-k` face
//! (towards `+k`), starting `margin` outside the box. Ray ids follow the
//! order axis, then `+` face before `-` face, then `u` index, then `v`
//! index (the order of `shared/peers/raycast.py`).
//!
//! # Exactness
//! All rays of one axis are parallel, so casting them is a 2-D
//! rasterisation of the triangles projected on the `(u, v)` plane. A grid
//! point is inside a projected triangle when the exact orientation
//! predicate (Shewchuk's `orient2d`, crate `robust`) puts it on the inner
//! side of all three edges. A point exactly on an edge or a vertex is
//! decided by simulation of simplicity: the point is taken as
//! `(u + e, v + e^2)` for an infinitesimal `e`. That rule depends only on
//! the edge, so of two triangles sharing an edge exactly one claims the
//! point, and around a shared vertex exactly one triangle of each sheet
//! does. Every ray through a watertight mesh therefore has an even number
//! of hits, and triangles whose projection has zero area are never hit.
//!
//! # Pairing (eq. 4)
//! Along a ray, every entry hit pairs with every exit hit after it. On a
//! ray with `F` folds (`2F` alternating hits) that gives the `F(F+1)/2`
//! pairs of eq. 4; the two rays of one grid line give the same pairs, so a
//! line's pairs are counted once.

use std::sync::atomic::{AtomicUsize, Ordering};

use nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::mesh::Mesh;

mod cast;
mod frame;
mod set;
pub use cast::*;
pub use frame::*;
pub use set::*;

/// Which bounding box the rays start from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum BoxKind {
    /// Axis-aligned in the mesh frame.
    Aabb,
    /// Aligned with the principal axes of the surface.
    Pca,
}

impl BoxKind {
    /// Name used on the command line.
    pub fn name(self) -> &'static str {
        match self {
            BoxKind::Aabb => "aabb",
            BoxKind::Pca => "pca",
        }
    }
    /// Stable byte code used in the database header.
    pub fn code(self) -> u8 {
        match self {
            BoxKind::Aabb => 0,
            BoxKind::Pca => 1,
        }
    }
    /// Inverse of [`BoxKind::code`].
    pub fn from_code(c: u8) -> Option<BoxKind> {
        match c {
            0 => Some(BoxKind::Aabb),
            1 => Some(BoxKind::Pca),
            _ => None,
        }
    }
}

/// Parameters of the ray grid; together with the mesh hash they are the
/// cache key of a contact database.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GridParams {
    /// Grid spacing in metres (the paper's "resolution").
    pub resolution: f64,
    /// Box the rays start from.
    pub box_kind: BoxKind,
    /// Distance of the ray origins outside the box, as a fraction of the
    /// box's largest extent.
    pub margin_fraction: f64,
}

impl Default for GridParams {
    fn default() -> Self {
        GridParams {
            resolution: 0.005,
            box_kind: BoxKind::Aabb,
            margin_fraction: 0.01,
        }
    }
}

/// Why contacts could not be generated.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum ContactError {
    /// The resolution is not a positive finite number.
    #[error("resolution must be a positive number of metres, got {0}")]
    BadResolution(f64),
    /// The margin is not a non-negative finite number.
    #[error("margin fraction must be a non-negative number, got {0}")]
    BadMargin(f64),
    /// The grid would be too large to hold in memory.
    #[error("resolution {resolution} m gives {lines} grid lines for this mesh (limit {limit}); use a coarser --resolution")]
    TooManyRays {
        /// Requested spacing.
        resolution: f64,
        /// Lines the grid would have.
        lines: u64,
        /// The limit.
        limit: u64,
    },
}

/// Most grid lines (all three axes) one generation may use.
pub const MAX_LINES: u64 = 100_000_000;

/// Bytes a generation holds per hit at its peak: the contact (48), the
/// per-band sort (2 x 24), and the encoded database with its file bytes.
pub const BYTES_PER_HIT: u64 = 150;

/// The hits a grid of spacing `resolution` (m) is expected to find on
/// `mesh`: each face's area projected on the three grid planes, over the
/// area of one grid cell (exact in expectation for the axis-aligned box,
/// within a few percent for the PCA box). With [`BYTES_PER_HIT`] it sizes
/// a generation before it starts.
pub fn expected_hits(mesh: &Mesh, resolution: f64) -> f64 {
    let projected: f64 = (0..mesh.faces.len())
        .map(|f| mesh.face_cross(f).abs().sum() / 2.0)
        .sum();
    projected / (resolution * resolution)
}

/// One intersection of a grid line with the mesh.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Contact {
    /// The point, in the mesh frame (metres).
    pub point: [f64; 3],
    /// Outward unit normal of the hit face, mesh frame.
    pub normal: [f32; 3],
    /// Index of the hit face in the canonical mesh.
    pub face: u32,
    /// Whether a ray travelling along `+axis` enters the object here.
    pub enters_forward: bool,
}

/// The grid lines of one box axis.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct AxisLines {
    /// The axis (0, 1, 2 in the box frame) the lines run along.
    pub axis: u8,
    /// Number of grid columns along the first other axis.
    pub nu: u32,
    /// Number of grid rows along the second other axis.
    pub nv: u32,
    /// Box-frame coordinate of the first column.
    pub u0: f64,
    /// Box-frame coordinate of the first row.
    pub v0: f64,
    /// `nu * nv + 1` indices into [`ContactSet::hits`]; line `iu * nv + iv`
    /// owns `hits[offsets[l]..offsets[l + 1]]`, sorted along `+axis`.
    pub offsets: Vec<u32>,
}

impl AxisLines {
    /// The two axes spanning the grid, in increasing order.
    pub fn uv_axes(&self) -> (usize, usize) {
        uv_axes(self.axis as usize)
    }
    /// Number of lines.
    pub fn len(&self) -> usize {
        self.nu as usize * self.nv as usize
    }
    /// True when the grid has no line.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

fn uv_axes(k: usize) -> (usize, usize) {
    match k {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}
