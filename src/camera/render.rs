//! Depth rendering of a mesh by rasterisation with a z-buffer: every
//! triangle is projected, the pixel centres inside it are found with edge
//! functions, and each gets the exact depth of the triangle's plane along
//! its ray (`1/z` is affine in the pixel coordinates for a plane, so this is
//! ray casting done exactly, triangle by triangle). Both sides of every
//! face are drawn (open meshes show their inside). Pure: no noise, no I/O.
//!
//! The work is scheduled for speed without changing a bit of the result:
//! faces are projected in parallel and drawn in bands of rows in index
//! order (the lower index wins a tie, as drawn one by one); a narrow
//! triangle tests every pixel centre of its box without branches, a wide
//! one finds each row's covered run first from the same edge functions
//! (`tests/sim.rs` holds the plain rasteriser they are compared with).
//!
//! Faces with a vertex closer than `near` (or behind the camera) are left
//! out rather than clipped; with `near` below the sensor's minimum range
//! (0.2 m) that only matters for objects touching the lens.

use nalgebra::{Isometry3, Point3, Vector3};
use rayon::prelude::*;

use super::CameraInfo;
use crate::mesh::appearance::Appearance;
use crate::mesh::Mesh;

/// `face` value of a pixel that sees no surface.
pub const NO_FACE: u32 = u32::MAX;

/// Triangles whose box spans more than this many columns find each row's
/// covered run first ([`row_span`]); the others test every centre of
/// their box.
const WIDE: usize = 8;

/// Rows per band of the parallel rasteriser.
const BAND_ROWS: usize = 8;

/// A rendered depth map: per pixel (rows top to bottom) the depth along the
/// optical axis in metres (`f64::INFINITY` where no surface) and the face
/// seen there ([`NO_FACE`] where none).
#[derive(Debug, Clone, PartialEq)]
pub struct DepthRender {
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// z in metres, row-major.
    pub depth: Vec<f64>,
    /// Face index, row-major.
    pub face: Vec<u32>,
    /// Bounding box of the pixels that see the mesh: first column, first
    /// row, last column, last row (inclusive); `None` when none does.
    pub bbox: Option<[usize; 4]>,
}

impl Default for DepthRender {
    fn default() -> Self {
        DepthRender::empty()
    }
}

impl DepthRender {
    /// A render of no pixels (a buffer to render into).
    pub const fn empty() -> DepthRender {
        DepthRender {
            width: 0,
            height: 0,
            depth: Vec::new(),
            face: Vec::new(),
            bbox: None,
        }
    }

    /// Pixels that see the mesh.
    pub fn covered(&self) -> usize {
        self.face.iter().filter(|&&f| f != NO_FACE).count()
    }
}

struct Tri {
    /// Per edge (opposite corner 0, 1, 2): its first corner `(ua, va)`
    /// and its run `(ub - ua, vb - va)`; the edge function at pixel
    /// centre `(px, py)` is `(du (py - va) - dv (px - ua)) * area_sign`,
    /// exactly the operations of [`edge`].
    edges: [[f64; 4]; 3],
    area_sign: f64,
    cols: (usize, usize),
    rows: (usize, usize),
    // 1/z = a u + b v + c
    a: f64,
    b: f64,
    c: f64,
    face: u32,
}

fn edge(ax: f64, ay: f64, bx: f64, by: f64, px: f64, py: f64) -> f64 {
    (bx - ax) * (py - ay) - (by - ay) * (px - ax)
}

/// The mesh's vertices in the camera's optical frame.
pub fn vertices_in_camera(mesh: &Mesh, camera_from_object: &Isometry3<f64>) -> Vec<Point3<f64>> {
    mesh.vertices
        .iter()
        .map(|p| camera_from_object * p)
        .collect()
}

/// Render the depth of `mesh` seen by a camera with intrinsics `intr`,
/// the mesh placed at `camera_from_object`, both sides of every face.
pub fn render_depth(
    mesh: &Mesh,
    camera_from_object: &Isometry3<f64>,
    intr: &CameraInfo,
    near: f64,
) -> DepthRender {
    let vertices_in_camera = vertices_in_camera(mesh, camera_from_object);
    render_depth_vertices(&vertices_in_camera, &mesh.faces, intr, near, false)
}

/// [`render_depth`] for vertices already in the optical frame.
/// `cull_back_faces` skips the faces that turn their back (outward normal
/// by the right-hand rule) to the camera: exact, and twice as fast, for a
/// closed mesh oriented outward (what `mesh::load` makes of a watertight
/// file); wrong for an open one.
pub fn render_depth_vertices(
    vertices_in_camera: &[Point3<f64>],
    faces: &[[u32; 3]],
    intr: &CameraInfo,
    near: f64,
    cull_back_faces: bool,
) -> DepthRender {
    let mut out = DepthRender::empty();
    render_depth_vertices_into(
        &mut out,
        vertices_in_camera,
        faces,
        intr,
        near,
        cull_back_faces,
    );
    out
}

thread_local! {
    /// Each thread's render buffers, lent by [`with_scratch`].
    static SCRATCH: std::cell::Cell<DepthRender> = const { std::cell::Cell::new(DepthRender::empty()) };
}

/// Runs `f` with this thread's reusable render (for
/// [`render_depth_vertices_into`]). It is taken out while `f` runs: a
/// rayon worker that steals another job needing one while it waits inside
/// `f` gets an empty one, never the same.
pub fn with_scratch<R>(f: impl FnOnce(&mut DepthRender) -> R) -> R {
    let mut r = SCRATCH.take();
    let out = f(&mut r);
    SCRATCH.set(r);
    out
}

/// [`render_depth_vertices`] into `out`, whose buffers are reused: a
/// caller that renders frame after frame (the simulator) then touches no
/// freshly mapped pages. Fresh 640x480 buffers (3.7 MB) every frame made
/// `fly`'s pipeline render take 7.0 ms per frame instead of 3.6.
pub fn render_depth_vertices_into(
    out: &mut DepthRender,
    vertices_in_camera: &[Point3<f64>],
    faces: &[[u32; 3]],
    intr: &CameraInfo,
    near: f64,
    cull_back_faces: bool,
) {
    let (w, h) = (intr.width as usize, intr.height as usize);
    // Each vertex projected once (faces with a vertex nearer than `near` are dropped below).
    let uv: Vec<(f64, f64)> = vertices_in_camera
        .par_iter()
        .with_min_len(1024)
        .map(|p| intr.project_pinhole(p).unwrap_or((f64::NAN, f64::NAN)))
        .collect();
    let tris: Vec<Tri> = faces
        .par_iter()
        .with_min_len(1024)
        .enumerate()
        .filter_map(|(fi, f)| {
            project_triangle(
                vertices_in_camera,
                &uv,
                f,
                fi as u32,
                intr,
                near,
                cull_back_faces,
            )
        })
        .collect();
    (out.width, out.height, out.bbox) = (intr.width, intr.height, None);
    out.depth.clear();
    out.depth.resize(w * h, f64::INFINITY);
    out.face.clear();
    out.face.resize(w * h, NO_FACE);
    if w == 0 || h == 0 {
        return;
    }
    // Bin the triangles by the bands of rows they touch.
    let bands = h.div_ceil(BAND_ROWS);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bands];
    for (ti, t) in tris.iter().enumerate() {
        for bin in &mut bins[t.rows.0 / BAND_ROWS..=t.rows.1 / BAND_ROWS] {
            bin.push(ti as u32);
        }
    }
    let boxes: Vec<Option<[usize; 4]>> = (out.depth)
        .par_chunks_mut(BAND_ROWS * w)
        .zip(out.face.par_chunks_mut(BAND_ROWS * w))
        .zip(bins.par_iter())
        .enumerate()
        .map(|(band, ((depth, face), bin))| {
            let r0 = band * BAND_ROWS;
            raster_band(&tris, bin, r0, r0 + depth.len() / w, w, depth, face)
        })
        .collect();
    out.bbox = boxes.into_iter().flatten().reduce(|a, b| {
        [
            a[0].min(b[0]),
            a[1].min(b[1]),
            a[2].max(b[2]),
            a[3].max(b[3]),
        ]
    });
}

/// Draws the triangles `bin` (in order) into one band of rows `r0..r1`
/// (`depth` and `face` hold those rows); the bounding box of the pixels it
/// wrote. Branch-free per pixel: on triangles of a few pixels the
/// branches were a coin toss. An edge test fails only on a negative value
/// (a NaN passes), as in the first rasteriser; a NaN `1/z` never writes.
#[allow(clippy::neg_cmp_op_on_partial_ord)]
fn raster_band(
    tris: &[Tri],
    bin: &[u32],
    r0: usize,
    r1: usize,
    w: usize,
    depth: &mut [f64],
    face: &mut [u32],
) -> Option<[usize; 4]> {
    let (mut c_lo, mut c_hi, mut row_lo, mut row_hi) = (usize::MAX, 0, usize::MAX, 0);
    for &ti in bin {
        let t = &tris[ti as usize];
        let (ra, rb) = (t.rows.0.max(r0), t.rows.1.min(r1 - 1));
        for row in ra..=rb {
            let py = row as i64 as f64;
            let line = (row - r0) * w;
            let (mut lo, mut hi) = (usize::MAX, 0);
            // Pixel `col` of this row, where the edge tests gave `inside`;
            // written without branches.
            let mut plot = |col: usize, inside: bool| {
                let px = col as i64 as f64;
                let inv_z = t.a * px + t.b * py + t.c;
                let z = 1.0 / inv_z;
                let i = line + col;
                let d = depth[i];
                let upd = inside & (inv_z > 0.0) & (z < d);
                depth[i] = if upd { z } else { d };
                face[i] = if upd { t.face } else { face[i] };
                lo = if upd { lo.min(col) } else { lo };
                hi = if upd { hi.max(col) } else { hi };
            };
            if t.cols.1 - t.cols.0 < WIDE {
                // Narrow: every centre tested.
                for col in t.cols.0..=t.cols.1 {
                    let px = col as i64 as f64;
                    let pass = |[ua, va, du, dv]: [f64; 4]| {
                        !((du * (py - va) - dv * (px - ua)) * t.area_sign < 0.0)
                    };
                    plot(col, pass(t.edges[0]) & pass(t.edges[1]) & pass(t.edges[2]));
                }
            } else if let Some((c0, c1)) = row_span(t, py) {
                for col in c0..=c1 {
                    plot(col, true);
                }
            }
            if lo <= hi {
                c_lo = c_lo.min(lo);
                c_hi = c_hi.max(hi);
                row_lo = row_lo.min(row);
                row_hi = row_hi.max(row);
            }
        }
    }
    (c_lo <= c_hi).then_some([c_lo, row_lo, c_hi, row_hi])
}

/// The columns of row `py` whose centres pass all three edge tests of
/// `t` (`None` when none does): each computed edge function is monotone
/// in the column (every rounded operation is), so the passing columns of
/// each edge are a run whose end is estimated from the line's crossing
/// and then settled by evaluating the edge function itself, which makes
/// the run exactly the set of columns where it is not negative.
fn row_span(t: &Tri, py: f64) -> Option<(usize, usize)> {
    let (mut lo, mut hi) = (t.cols.0 as i64, t.cols.1 as i64);
    let s = t.area_sign;
    for &[ua, va, du, dv] in &t.edges {
        let r = du * (py - va);
        let fails = |col: i64| (r - dv * (col as f64 - ua)) * s < 0.0;
        if dv == 0.0 {
            // The same at every column.
            if fails(lo) {
                return None;
            }
            continue;
        }
        // The crossing, estimated (r - dv (x - ua) = 0), to the column
        // toward zero: the loops below settle it either way.
        let x = (ua + r / dv).clamp(lo as f64 - 1.0, hi as f64 + 1.0);
        if dv * s < 0.0 {
            // Increasing: the passing columns start somewhere.
            let mut c = (x as i64).max(lo);
            while c > lo && !fails(c - 1) {
                c -= 1;
            }
            while c <= hi && fails(c) {
                c += 1;
            }
            lo = c;
        } else {
            // Decreasing: they end somewhere.
            let mut c = (x as i64).min(hi);
            while c < hi && !fails(c + 1) {
                c += 1;
            }
            while c >= lo && fails(c) {
                c -= 1;
            }
            hi = c;
        }
        if lo > hi {
            return None;
        }
    }
    Some((lo as usize, hi as usize))
}

/// `x.ceil().max(0.0)` for a finite `x`, exact where it matters: once
/// above `n` (columns or rows) it is only compared with a last index
/// below `n`. Inline (`f64::ceil` is a libm call without SSE4.1).
fn ceil_in(x: f64, n: u32) -> f64 {
    let x = x.clamp(0.0, n as f64);
    let t = x as i64 as f64;
    if t < x {
        t + 1.0
    } else {
        t
    }
}

/// `x.floor().min(n - 1)` for a finite `x`, exact where it matters: once
/// below 0 it is only compared with a first index of at least 0.
fn floor_in(x: f64, n: u32) -> f64 {
    let x = x.clamp(-1.0, n as f64 - 1.0);
    if x < 0.0 {
        return -1.0;
    }
    x as i64 as f64
}

fn project_triangle(
    vs: &[Point3<f64>],
    uv: &[(f64, f64)],
    f: &[u32; 3],
    fi: u32,
    intr: &CameraInfo,
    near: f64,
    cull_back_faces: bool,
) -> Option<Tri> {
    // The tests in order of cost, the projected ones first: most faces of
    // a distant mesh cover no pixel centre. (A vertex behind the camera
    // projects to NaN, which fails the area test.)
    let mut u = [0.0; 3];
    let mut v = [0.0; 3];
    for k in 0..3 {
        (u[k], v[k]) = uv[f[k] as usize];
    }
    let area = edge(u[0], v[0], u[1], v[1], u[2], v[2]);
    if area == 0.0 || !area.is_finite() {
        return None;
    }
    let (umin, umax) = (u[0].min(u[1]).min(u[2]), u[0].max(u[1]).max(u[2]));
    let (vmin, vmax) = (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]));
    let c0 = ceil_in(umin, intr.width);
    let c1 = floor_in(umax, intr.width);
    let r0 = ceil_in(vmin, intr.height);
    let r1 = floor_in(vmax, intr.height);
    if c0 > c1 || r0 > r1 {
        return None;
    }
    let p = [vs[f[0] as usize], vs[f[1] as usize], vs[f[2] as usize]];
    if p.iter().any(|q| q.z.is_nan() || q.z < near) {
        return None;
    }
    let n: Vector3<f64> = (p[1] - p[0]).cross(&(p[2] - p[0]));
    let d = n.dot(&p[0].coords);
    // d < 0: the camera (at the origin) is on the side the normal points to.
    if cull_back_faces && d >= 0.0 {
        return None;
    }
    if d == 0.0 || !d.is_finite() {
        return None;
    }
    // n . (z * ray(u, v)) = d  =>  1/z = n . ray(u, v) / d, with
    // ray = ((u - cx) / fx, (v - cy) / fy, 1).
    let a = n.x / (intr.fx * d);
    let b = n.y / (intr.fy * d);
    let c = (n.z - n.x * intr.cx / intr.fx - n.y * intr.cy / intr.fy) / d;
    let edges = [(1, 2), (2, 0), (0, 1)].map(|(i, j)| [u[i], v[i], u[j] - u[i], v[j] - v[i]]);
    Some(Tri {
        edges,
        area_sign: area.signum(),
        // Through i64: f64 -> u64 takes several instructions on x86-64.
        cols: (c0 as i64 as usize, c1 as i64 as usize),
        rows: (r0 as i64 as usize, r1 as i64 as usize),
        a,
        b,
        c,
        face: fi,
    })
}

/// Unit face normals of the mesh in the optical frame (zero for a degenerate face).
pub fn face_normals_in_camera(
    vertices_in_camera: &[Point3<f64>],
    faces: &[[u32; 3]],
) -> Vec<Vector3<f64>> {
    faces
        .iter()
        .map(|f| {
            let [a, b, c] = f.map(|i| vertices_in_camera[i as usize]);
            (b - a)
                .cross(&(c - a))
                .try_normalize(0.0)
                .unwrap_or_else(Vector3::zeros)
        })
        .collect()
}

/// Perspective-correct barycentric weights (of corners 0, 1, 2) of the
/// point where the ray through pixel centre `(col, row)` meets the plane of
/// `face` (vertices in the optical frame): what a pixel of a
/// [`DepthRender`] sees on its face, for texturing. `None` when the ray is
/// parallel to the plane.
pub fn barycentric_at(
    vertices_in_camera: &[Point3<f64>],
    face: &[u32; 3],
    intr: &CameraInfo,
    col: f64,
    row: f64,
) -> Option<[f64; 3]> {
    let [a, b, c] = face.map(|i| vertices_in_camera[i as usize]);
    let n = (b - a).cross(&(c - a));
    let d = intr.ray(col, row);
    let den = n.dot(&d);
    let nn = n.norm_squared();
    if den == 0.0 || nn == 0.0 || !den.is_finite() {
        return None;
    }
    let p = Point3::from(d * (n.dot(&a.coords) / den));
    let w0 = n.dot(&(b - p).cross(&(c - p))) / nn;
    let w1 = n.dot(&(c - p).cross(&(a - p))) / nn;
    Some([w0, w1, 1.0 - w0 - w1])
}

/// The surface colour (0..1) that pixel centre `(col, row)` sees on `face`
/// of a textured mesh (vertices in the optical frame): its texture at the
/// pixel's perspective-correct coordinates ([`barycentric_at`]; the face's
/// centre where the ray is parallel to it).
pub fn surface_colour(
    appearance: &Appearance,
    vertices_in_camera: &[Point3<f64>],
    faces: &[[u32; 3]],
    face: u32,
    intr: &CameraInfo,
    col: f64,
    row: f64,
) -> [f32; 3] {
    let bary = barycentric_at(vertices_in_camera, &faces[face as usize], intr, col, row)
        .unwrap_or([1.0 / 3.0; 3]);
    appearance.colour(face as usize, bary)
}
