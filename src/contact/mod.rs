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

/// All contacts of a mesh for one grid, untransformed (mesh frame), as the
/// paper stores them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ContactSet {
    /// Box the rays start from.
    pub box_kind: BoxKind,
    /// Grid spacing (m).
    pub resolution: f64,
    /// Ray origins lie this far (m) outside the box.
    pub margin: f64,
    /// Rotation of the box frame in the mesh frame, row-major.
    pub mesh_from_box_rotation: [f64; 9],
    /// Origin of the box frame in the mesh frame.
    pub mesh_from_box_translation: [f64; 3],
    /// Box corners in the box frame.
    pub box_min: [f64; 3],
    /// Box corners in the box frame.
    pub box_max: [f64; 3],
    /// Lines along box axes 0, 1, 2.
    pub lines: Vec<AxisLines>,
    /// Every hit, grouped by line (see [`AxisLines::offsets`]).
    pub hits: Vec<Contact>,
}

/// One ray of the grid.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Ray id (see the module docs for the order).
    pub id: usize,
    /// Box axis the ray runs along.
    pub axis: usize,
    /// Line index within that axis.
    pub line: usize,
    /// True when travelling along `+axis` (cast from the `-axis` face).
    pub forward: bool,
    /// Origin, mesh frame.
    pub origin: Point3<f64>,
    /// Unit direction, mesh frame.
    pub direction: Vector3<f64>,
}

/// Counts over all rays, as `graspgen --json` reports them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
pub struct ContactStats {
    /// Rays cast (two per grid line).
    pub rays: u64,
    /// Rays with at least one hit.
    pub rays_hit: u64,
    /// Hits over all rays (every hit is seen by two rays).
    pub hits: u64,
    /// Rays with an odd number of hits (zero on a watertight mesh).
    pub odd_rays: u64,
    /// Largest number of entries along one ray (the paper's M_folds).
    pub max_folds: u64,
    /// Distinct entry/exit pairs (eq. 4, counted once per grid line).
    pub pairs: u64,
}

impl ContactSet {
    /// Rotation of the box frame in the mesh frame.
    pub fn mesh_from_box_rotation(&self) -> Matrix3<f64> {
        Matrix3::from_row_slice(&self.mesh_from_box_rotation)
    }

    /// Box-frame point to mesh frame.
    pub fn box_to_mesh(&self, p: &Point3<f64>) -> Point3<f64> {
        let t = Vector3::from(self.mesh_from_box_translation);
        Point3::from(self.mesh_from_box_rotation() * p.coords + t)
    }

    /// Number of rays (two per grid line).
    pub fn ray_count(&self) -> usize {
        self.lines.iter().map(|l| 2 * l.len()).sum()
    }

    /// Hits of one grid line, sorted along `+axis`.
    pub fn line_hits(&self, axis: usize, line: usize) -> &[Contact] {
        let l = &self.lines[axis];
        &self.hits[l.offsets[line] as usize..l.offsets[line + 1] as usize]
    }

    /// Every ray, in id order.
    pub fn rays(&self) -> impl Iterator<Item = Ray> + '_ {
        let rot = self.mesh_from_box_rotation();
        let mut base = 0usize;
        let mut all = Vec::new();
        for (k, lines) in self.lines.iter().enumerate() {
            let (ua, va) = lines.uv_axes();
            for forward in [false, true] {
                let start = base;
                base += lines.len();
                all.push((k, ua, va, forward, start));
            }
        }
        all.into_iter()
            .flat_map(move |(k, ua, va, forward, start)| {
                let lines = &self.lines[k];
                let nv = lines.nv as usize;
                (0..lines.len()).map(move |line| {
                    let mut p = [0.0; 3];
                    p[ua] = lines.u0 + (line / nv) as f64 * self.resolution;
                    p[va] = lines.v0 + (line % nv) as f64 * self.resolution;
                    p[k] = if forward {
                        self.box_min[k] - self.margin
                    } else {
                        self.box_max[k] + self.margin
                    };
                    let mut d = Vector3::zeros();
                    d[k] = if forward { 1.0 } else { -1.0 };
                    Ray {
                        id: start + line,
                        axis: k,
                        line,
                        forward,
                        origin: self.box_to_mesh(&Point3::from(p)),
                        direction: rot * d,
                    }
                })
            })
    }

    /// Hits of one ray in the order the ray meets them, with `entering`
    /// flags for that ray's direction.
    pub fn ray_hits(&self, ray: &Ray) -> Vec<(Contact, bool)> {
        let hits = self.line_hits(ray.axis, ray.line);
        if ray.forward {
            hits.iter().map(|h| (*h, h.enters_forward)).collect()
        } else {
            hits.iter().rev().map(|h| (*h, !h.enters_forward)).collect()
        }
    }

    /// Entry/exit pairs of one grid line (eq. 4) as indices into
    /// [`ContactSet::hits`]: `(entry, exit)` for a ray along `+axis`; the same
    /// two contacts form the pair of the opposite ray.
    pub fn line_pairs(&self, axis: usize, line: usize) -> Vec<(usize, usize)> {
        let l = &self.lines[axis];
        let (a, b) = (l.offsets[line] as usize, l.offsets[line + 1] as usize);
        let mut out = Vec::new();
        for i in a..b {
            if self.hits[i].enters_forward {
                for j in i + 1..b {
                    if !self.hits[j].enters_forward {
                        out.push((i, j));
                    }
                }
            }
        }
        out
    }

    /// Checks that the set is one [`generate`] could have made for `mesh`:
    /// three axes in order, `offsets` of `nu * nv + 1` entries from 0,
    /// monotone, ending at the number of hits; every hit on a face of
    /// `mesh`, with that face's normal, on its grid line, on the face's
    /// plane, sorted along the line, with the entry flag the normal gives.
    /// A database whose CRC was recomputed over a changed payload fails
    /// here instead of planning on wrong contacts. The error names the
    /// first thing wrong.
    pub fn validate(&self, mesh: &Mesh) -> Result<(), String> {
        // Geometry tolerance (m): far above the rounding of a hit (1e-16 m),
        // far below any change that moves a grasp.
        const TOL: f64 = 1e-6;
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        let grid_ok = self.resolution.is_finite()
            && self.resolution > 0.0
            && finite(&self.mesh_from_box_rotation)
            && finite(&self.mesh_from_box_translation)
            && finite(&self.box_min)
            && finite(&self.box_max)
            && self.margin.is_finite();
        if !grid_ok {
            return Err("grid parameters are not finite".into());
        }
        if self.lines.len() != 3 {
            return Err(format!("{} axes of lines, expected 3", self.lines.len()));
        }
        let nverts = mesh.vertices.len();
        if let Some(f) = mesh
            .faces
            .iter()
            .position(|f| f.iter().any(|&v| v as usize >= nverts))
        {
            return Err(format!(
                "face {f} names a vertex beyond the {nverts} vertices"
            ));
        }
        if !mesh.vertices.iter().all(|v| finite(v.coords.as_slice())) {
            return Err("a vertex is not finite".into());
        }
        let rot = self.mesh_from_box_rotation();
        let origin = Vector3::from(self.mesh_from_box_translation);
        let normals: Vec<[f32; 3]> = (0..mesh.faces.len())
            .map(|f| {
                let n = mesh.face_normal(f);
                [n.x as f32, n.y as f32, n.z as f32]
            })
            .collect();
        for (k, l) in self.lines.iter().enumerate() {
            if l.axis as usize != k || !l.u0.is_finite() || !l.v0.is_finite() {
                return Err(format!("axis {k}: bad line header"));
            }
            let n = (l.nu as usize)
                .checked_mul(l.nv as usize)
                .and_then(|n| n.checked_add(1));
            if n != Some(l.offsets.len()) {
                return Err(format!(
                    "axis {k}: {} offsets for a {}x{} grid",
                    l.offsets.len(),
                    l.nu,
                    l.nv
                ));
            }
            let (ua, va) = l.uv_axes();
            let nv = l.nv as usize;
            for (line, w) in l.offsets.windows(2).enumerate() {
                let (a, b) = (w[0] as usize, w[1] as usize);
                if a > b || b > self.hits.len() {
                    return Err(format!(
                        "axis {k} line {line}: offsets {a}..{b} out of order"
                    ));
                }
                let u = l.u0 + (line / nv) as f64 * self.resolution;
                let v = l.v0 + (line % nv) as f64 * self.resolution;
                let mut along = f64::NEG_INFINITY;
                for (i, h) in self.hits[a..b].iter().enumerate() {
                    let what = || format!("axis {k} line {line} hit {i}");
                    let f = h.face as usize;
                    if f >= mesh.faces.len() {
                        return Err(format!("{}: face {f} of {}", what(), mesh.faces.len()));
                    }
                    if h.normal != normals[f] {
                        return Err(format!("{}: normal is not face {f}'s", what()));
                    }
                    let pm = Vector3::from(h.point);
                    if !finite(&h.point) {
                        return Err(format!("{}: point is not finite", what()));
                    }
                    let pb = rot.transpose() * (pm - origin);
                    if (pb[ua] - u).abs() > TOL || (pb[va] - v).abs() > TOL {
                        return Err(format!("{}: point is off its grid line", what()));
                    }
                    if pb[k] < along - TOL {
                        return Err(format!("{}: hits are not sorted along the line", what()));
                    }
                    along = along.max(pb[k]);
                    let nm = mesh.face_normal(f);
                    let v0 = mesh.vertices[mesh.faces[f][0] as usize].coords;
                    if nm.dot(&(pm - v0)).abs() > TOL {
                        return Err(format!("{}: point is off face {f}", what()));
                    }
                    let n_along = (rot.transpose() * nm)[k];
                    if n_along.abs() > TOL && (n_along < 0.0) != h.enters_forward {
                        return Err(format!("{}: entry flag disagrees with face {f}", what()));
                    }
                }
            }
        }
        if self.lines[0].offsets.first() != Some(&0)
            || self.lines[2].offsets.last().map(|&o| o as usize) != Some(self.hits.len())
            || self.lines[0].offsets.last() != self.lines[1].offsets.first()
            || self.lines[1].offsets.last() != self.lines[2].offsets.first()
        {
            return Err(format!(
                "line offsets do not cover the {} hits",
                self.hits.len()
            ));
        }
        Ok(())
    }

    /// Ray, hit, fold and pair counts.
    pub fn stats(&self) -> ContactStats {
        let mut s = ContactStats {
            rays: self.ray_count() as u64,
            rays_hit: 0,
            hits: 0,
            odd_rays: 0,
            max_folds: 0,
            pairs: 0,
        };
        for l in &self.lines {
            for w in l.offsets.windows(2) {
                let hits = &self.hits[w[0] as usize..w[1] as usize];
                let n = hits.len() as u64;
                if n > 0 {
                    s.rays_hit += 2;
                }
                s.hits += 2 * n;
                if n % 2 == 1 {
                    s.odd_rays += 2;
                }
                let mut entries = 0u64;
                let mut pairs = 0u64;
                for h in hits {
                    if h.enters_forward {
                        entries += 1;
                    } else {
                        pairs += entries;
                    }
                }
                let exits = n - entries;
                s.max_folds = s.max_folds.max(entries).max(exits);
                s.pairs += pairs;
            }
        }
        s
    }
}

/// The box frame: rotation (mesh from box) and origin, and the mesh's
/// vertices expressed in it.
struct BoxFrame {
    rotation: Matrix3<f64>,
    origin: Vector3<f64>,
    vertices: Vec<[f64; 3]>,
}

fn box_frame(mesh: &Mesh, kind: BoxKind) -> BoxFrame {
    match kind {
        BoxKind::Aabb => BoxFrame {
            rotation: Matrix3::identity(),
            origin: Vector3::zeros(),
            vertices: mesh.vertices.iter().map(|p| [p.x, p.y, p.z]).collect(),
        },
        BoxKind::Pca => {
            let (rotation, origin) = principal_axes(mesh);
            let box_from_mesh = rotation.transpose();
            let vertices = mesh
                .vertices
                .iter()
                .map(|p| {
                    let q = box_from_mesh * (p.coords - origin);
                    [q.x, q.y, q.z]
                })
                .collect();
            BoxFrame {
                rotation,
                origin,
                vertices,
            }
        }
    }
}

/// Principal axes of the surface (area-weighted second moments), as the
/// columns of a right-handed rotation sorted by decreasing variance, and the
/// area centroid. Each axis is signed so that its largest component is
/// positive, which makes the frame deterministic.
pub fn principal_axes(mesh: &Mesh) -> (Matrix3<f64>, Vector3<f64>) {
    let mut area = 0.0;
    let mut first = Vector3::zeros();
    let mut second = Matrix3::zeros();
    for f in 0..mesh.faces.len() {
        let [a, b, c] = mesh.triangle(f).map(|p| p.coords);
        let ar = (b - a).cross(&(c - a)).norm() * 0.5;
        let s = a + b + c;
        area += ar;
        first += s * (ar / 3.0);
        second += (a * a.transpose() + b * b.transpose() + c * c.transpose() + s * s.transpose())
            * (ar / 12.0);
    }
    if area <= 0.0 {
        return (Matrix3::identity(), Vector3::zeros());
    }
    let mean = first / area;
    let cov = second / area - mean * mean.transpose();
    let eig = nalgebra::SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&i, &j| eig.eigenvalues[j].total_cmp(&eig.eigenvalues[i]));
    let mut axes: Vec<Vector3<f64>> = order
        .iter()
        .map(|&i| {
            let v: Vector3<f64> = eig.eigenvectors.column(i).into();
            let big = (0..3)
                .max_by(|&p, &q| v[p].abs().total_cmp(&v[q].abs()))
                .unwrap_or(0);
            if v[big] < 0.0 {
                -v
            } else {
                v
            }
        })
        .collect();
    axes[2] = axes[0].cross(&axes[1]);
    (Matrix3::from_columns(&axes), mean)
}

/// Orientation sign of the infinitesimally perturbed point `p + (e, e^2)`
/// relative to the directed edge `p_from -> p_to` when `p` lies exactly on
/// the edge's line (simulation of simplicity). Antisymmetric in the edge.
#[inline]
fn sos_sign(from: [f64; 2], to: [f64; 2]) -> f64 {
    if from[1] != to[1] {
        if from[1] > to[1] {
            1.0
        } else {
            -1.0
        }
    } else if to[0] > from[0] {
        1.0
    } else {
        -1.0
    }
}

#[inline]
fn orient(a: [f64; 2], b: [f64; 2], c: [f64; 2]) -> f64 {
    robust::orient2d(
        robust::Coord { x: a[0], y: a[1] },
        robust::Coord { x: b[0], y: b[1] },
        robust::Coord { x: c[0], y: c[1] },
    )
}

/// Signed edge value of `p` against edge `from -> to`, never zero.
#[inline]
fn edge(from: [f64; 2], to: [f64; 2], p: [f64; 2]) -> (f64, f64) {
    let e = orient(from, to, p);
    if e != 0.0 {
        (e, e.signum())
    } else {
        (0.0, sos_sign(from, to))
    }
}

/// A triangle projected on the grid plane of one axis.
struct ProjTri {
    /// Corners in grid-plane coordinates `(u, v)`.
    q: [[f64; 2]; 3],
    /// Corner coordinates along the axis.
    depth: [f64; 3],
    /// Exact orientation of `q` (never zero).
    orientation: f64,
    /// First and last grid column the triangle may cover.
    cols: (usize, usize),
    /// Face index in the mesh.
    face: u32,
}

/// Grid indices `i` in `0..n` whose coordinate `x0 + i * s` lies in
/// `[lo, hi]`, decided with the same expression the rasteriser evaluates (a
/// superset of the points the exact test can accept), or `None`.
#[inline]
fn grid_range(lo: f64, hi: f64, x0: f64, s: f64, n: usize) -> Option<(usize, usize)> {
    let at = |i: usize| x0 + i as f64 * s;
    let guess_lo = ((lo - x0) / s).floor();
    let guess_hi = ((hi - x0) / s).ceil();
    if guess_hi < -1.0 || guess_lo > n as f64 {
        return None;
    }
    let mut a = (guess_lo.max(0.0) as usize).min(n - 1);
    let mut b = (guess_hi.max(0.0) as usize).min(n - 1);
    while a > 0 && at(a - 1) >= lo {
        a -= 1;
    }
    while a < n && at(a) < lo {
        a += 1;
    }
    while b + 1 < n && at(b + 1) <= hi {
        b += 1;
    }
    while b > 0 && at(b) > hi {
        b -= 1;
    }
    if a >= n || at(b) > hi || a > b {
        return None;
    }
    Some((a, b))
}

/// Generate every contact of `mesh` on the grid of `params`.
///
/// `progress(done, total)` is called as bands of grid lines complete.
pub fn generate(
    mesh: &Mesh,
    params: &GridParams,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<ContactSet, ContactError> {
    let s = params.resolution;
    if !(s.is_finite() && s > 0.0) {
        return Err(ContactError::BadResolution(s));
    }
    if !(params.margin_fraction.is_finite() && params.margin_fraction >= 0.0) {
        return Err(ContactError::BadMargin(params.margin_fraction));
    }
    let frame = box_frame(mesh, params.box_kind);
    let mut box_min = [f64::INFINITY; 3];
    let mut box_max = [f64::NEG_INFINITY; 3];
    for v in &frame.vertices {
        for k in 0..3 {
            box_min[k] = box_min[k].min(v[k]);
            box_max[k] = box_max[k].max(v[k]);
        }
    }
    let ext: Vec<f64> = (0..3).map(|k| box_max[k] - box_min[k]).collect();
    let count = |k: usize| -> u64 { ((ext[k] / s).floor() as u64).max(1) };
    let total_lines: u64 = (0..3)
        .map(|k| {
            let (u, v) = uv_axes(k);
            count(u).saturating_mul(count(v))
        })
        .fold(0u64, |a, b| a.saturating_add(b));
    if total_lines > MAX_LINES || ext.iter().any(|e| (e / s) > 1e9) {
        return Err(ContactError::TooManyRays {
            resolution: s,
            lines: total_lines,
            limit: MAX_LINES,
        });
    }
    let margin = params.margin_fraction * ext.iter().cloned().fold(0.0, f64::max);
    let normals: Vec<[f32; 3]> = (0..mesh.faces.len())
        .map(|f| {
            let n = mesh.face_normal(f);
            [n.x as f32, n.y as f32, n.z as f32]
        })
        .collect();

    // Per axis: grid geometry and bands of columns.
    let threads = rayon::current_num_threads().max(1);
    struct AxisPlan {
        k: usize,
        nu: usize,
        nv: usize,
        u0: f64,
        v0: f64,
        bands: Vec<(usize, usize)>,
    }
    let plans: Vec<AxisPlan> = (0..3)
        .map(|k| {
            let (ua, va) = uv_axes(k);
            let (nu, nv) = (count(ua) as usize, count(va) as usize);
            let u0 = 0.5 * (box_min[ua] + box_max[ua]) - 0.5 * (nu as f64 - 1.0) * s;
            let v0 = 0.5 * (box_min[va] + box_max[va]) - 0.5 * (nv as f64 - 1.0) * s;
            let nb = nu.min(threads * 16).max(1);
            let bands = (0..nb)
                .map(|b| (b * nu / nb, (b + 1) * nu / nb))
                .filter(|(a, b)| b > a)
                .collect();
            AxisPlan {
                k,
                nu,
                nv,
                u0,
                v0,
                bands,
            }
        })
        .collect();
    let total_bands: usize = plans.iter().map(|p| p.bands.len()).sum();
    let done = AtomicUsize::new(0);
    let rotation = frame.rotation;
    let origin = frame.origin;

    let mut lines_out = Vec::with_capacity(3);
    let mut hits: Vec<Contact> = Vec::new();
    for plan in &plans {
        let k = plan.k;
        let (ua, va) = uv_axes(k);
        let sigma = if k == 1 { -1.0 } else { 1.0 };
        // Projected triangles and their column ranges.
        let tris: Vec<ProjTri> = mesh
            .faces
            .iter()
            .enumerate()
            .filter_map(|(fi, f)| {
                let p = f.map(|i| frame.vertices[i as usize]);
                let q = p.map(|v| [v[ua], v[va]]);
                let o = orient(q[0], q[1], q[2]);
                if o == 0.0 {
                    return None;
                }
                let umin = q[0][0].min(q[1][0]).min(q[2][0]);
                let umax = q[0][0].max(q[1][0]).max(q[2][0]);
                let (lo, hi) = grid_range(umin, umax, plan.u0, s, plan.nu)?;
                Some(ProjTri {
                    q,
                    depth: [p[0][k], p[1][k], p[2][k]],
                    orientation: o,
                    cols: (lo, hi),
                    face: fi as u32,
                })
            })
            .collect();
        // Bucket triangle ids by band.
        let nb = plan.bands.len();
        let band_of_col = |c: usize| -> usize {
            // bands are (b*nu/nb .. (b+1)*nu/nb)
            let mut b = (c * nb) / plan.nu.max(1);
            while b + 1 < nb && plan.bands[b + 1].0 <= c {
                b += 1;
            }
            while b > 0 && plan.bands[b].0 > c {
                b -= 1;
            }
            b
        };
        let mut buckets: Vec<Vec<u32>> = vec![Vec::new(); nb];
        for (ti, t) in tris.iter().enumerate() {
            let (b0, b1) = (band_of_col(t.cols.0), band_of_col(t.cols.1));
            for bucket in &mut buckets[b0..=b1] {
                bucket.push(ti as u32);
            }
        }
        let band_results: Vec<(Vec<u32>, Vec<Contact>)> = plan
            .bands
            .par_iter()
            .zip(buckets.par_iter())
            .map(|(&(c0, c1), bucket)| {
                let nv = plan.nv;
                let mut raw: Vec<(u32, f64, u32, bool)> = Vec::new();
                for &ti in bucket {
                    let ProjTri {
                        q,
                        depth,
                        orientation: o,
                        cols: (lo, hi),
                        face,
                    } = &tris[ti as usize];
                    let sign = o.signum();
                    let vmin = q[0][1].min(q[1][1]).min(q[2][1]);
                    let vmax = q[0][1].max(q[1][1]).max(q[2][1]);
                    let Some((jlo, jhi)) = grid_range(vmin, vmax, plan.v0, s, nv) else {
                        continue;
                    };
                    let enters_forward = sigma * o < 0.0;
                    for iu in (*lo).max(c0)..=(*hi).min(c1 - 1) {
                        let pu = plan.u0 + iu as f64 * s;
                        for iv in jlo..=jhi {
                            let p = [pu, plan.v0 + iv as f64 * s];
                            let (e0, s0) = edge(q[1], q[2], p);
                            if s0 != sign {
                                continue;
                            }
                            let (e1, s1) = edge(q[2], q[0], p);
                            if s1 != sign {
                                continue;
                            }
                            let (e2, s2) = edge(q[0], q[1], p);
                            if s2 != sign {
                                continue;
                            }
                            let t =
                                (e0 * depth[0] + e1 * depth[1] + e2 * depth[2]) / (e0 + e1 + e2);
                            let t = if t.is_finite() {
                                t
                            } else {
                                (depth[0] + depth[1] + depth[2]) / 3.0
                            };
                            let local = ((iu - c0) * nv + iv) as u32;
                            raw.push((local, t, *face, enters_forward));
                        }
                    }
                }
                // Counting sort by line, then sort each line along +axis.
                let nlines = (c1 - c0) * nv;
                let mut offsets = vec![0u32; nlines + 1];
                for r in &raw {
                    offsets[r.0 as usize + 1] += 1;
                }
                for i in 0..nlines {
                    offsets[i + 1] += offsets[i];
                }
                let mut cursor = offsets.clone();
                let mut sorted = vec![(0u32, 0.0f64, 0u32, false); raw.len()];
                for r in raw {
                    let c = &mut cursor[r.0 as usize];
                    sorted[*c as usize] = r;
                    *c += 1;
                }
                for w in offsets.windows(2) {
                    sorted[w[0] as usize..w[1] as usize]
                        .sort_unstable_by(|a, b| a.1.total_cmp(&b.1).then(a.2.cmp(&b.2)));
                }
                let contacts = sorted
                    .iter()
                    .map(|&(local, t, face, enters_forward)| {
                        let l = local as usize;
                        let mut pb = Vector3::zeros();
                        pb[ua] = plan.u0 + (c0 + l / nv) as f64 * s;
                        pb[va] = plan.v0 + (l % nv) as f64 * s;
                        pb[k] = t;
                        let pm = rotation * pb + origin;
                        Contact {
                            point: [pm.x, pm.y, pm.z],
                            normal: normals[face as usize],
                            face,
                            enters_forward,
                        }
                    })
                    .collect();
                let n = done.fetch_add(1, Ordering::Relaxed) + 1;
                progress(n, total_bands);
                (offsets, contacts)
            })
            .collect();
        let mut offsets = Vec::with_capacity(plan.nu * plan.nv + 1);
        offsets.push(hits.len() as u32);
        for (off, contacts) in band_results {
            let base = hits.len() as u32;
            offsets.extend(off[1..].iter().map(|o| base + o));
            hits.extend(contacts);
        }
        lines_out.push(AxisLines {
            axis: k as u8,
            nu: plan.nu as u32,
            nv: plan.nv as u32,
            u0: plan.u0,
            v0: plan.v0,
            offsets,
        });
    }
    let r = frame.rotation;
    Ok(ContactSet {
        box_kind: params.box_kind,
        resolution: s,
        margin,
        mesh_from_box_rotation: [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
        ],
        mesh_from_box_translation: [frame.origin.x, frame.origin.y, frame.origin.z],
        box_min,
        box_max,
        lines: lines_out,
        hits,
    })
}
