//! Depth rendering of a mesh by rasterisation with a z-buffer: every
//! triangle is projected, the pixel centres inside it are found with edge
//! functions, and each gets the exact depth of the triangle's plane along
//! its ray (`1/z` is affine in the pixel coordinates for a plane, so this is
//! ray casting done exactly, triangle by triangle). Both sides of every
//! face are drawn (open meshes show their inside). Pure: no noise, no I/O.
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

impl DepthRender {
    /// Pixels that see the mesh.
    pub fn covered(&self) -> usize {
        self.face.iter().filter(|&&f| f != NO_FACE).count()
    }
}

struct Tri {
    u: [f64; 3],
    v: [f64; 3],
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
    let (w, h) = (intr.width as usize, intr.height as usize);
    // Each vertex projected once (faces with a vertex nearer than `near` are dropped below).
    let uv: Vec<(f64, f64)> = vertices_in_camera
        .iter()
        .map(|p| intr.project_pinhole(p).unwrap_or((f64::NAN, f64::NAN)))
        .collect();
    let tris: Vec<Tri> = faces
        .iter()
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
    let mut depth = vec![f64::INFINITY; w * h];
    let mut face = vec![NO_FACE; w * h];
    if w == 0 || h == 0 {
        return DepthRender {
            width: intr.width,
            height: intr.height,
            depth,
            face,
            bbox: None,
        };
    }
    // Bin the triangles by the bands of rows they touch.
    let bands = h.div_ceil(BAND_ROWS);
    let mut bins: Vec<Vec<u32>> = vec![Vec::new(); bands];
    for (ti, t) in tris.iter().enumerate() {
        for bin in &mut bins[t.rows.0 / BAND_ROWS..=t.rows.1 / BAND_ROWS] {
            bin.push(ti as u32);
        }
    }
    let boxes: Vec<Option<[usize; 4]>> = depth
        .par_chunks_mut(BAND_ROWS * w)
        .zip(face.par_chunks_mut(BAND_ROWS * w))
        .zip(bins.par_iter())
        .enumerate()
        .map(|(band, ((depth, face), bin))| {
            let r0 = band * BAND_ROWS;
            let r1 = r0 + depth.len() / w; // exclusive
            let mut bbox: Option<[usize; 4]> = None;
            for &ti in bin {
                let t = &tris[ti as usize];
                let (ra, rb) = (t.rows.0.max(r0), t.rows.1.min(r1 - 1));
                for row in ra..=rb {
                    let py = row as f64;
                    let line = (row - r0) * w;
                    for col in t.cols.0..=t.cols.1 {
                        let px = col as f64;
                        let w0 = edge(t.u[1], t.v[1], t.u[2], t.v[2], px, py) * t.area_sign;
                        let w1 = edge(t.u[2], t.v[2], t.u[0], t.v[0], px, py) * t.area_sign;
                        let w2 = edge(t.u[0], t.v[0], t.u[1], t.v[1], px, py) * t.area_sign;
                        if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                            continue;
                        }
                        let inv_z = t.a * px + t.b * py + t.c;
                        if inv_z <= 0.0 {
                            continue;
                        }
                        let z = 1.0 / inv_z;
                        let i = line + col;
                        if z < depth[i] {
                            depth[i] = z;
                            face[i] = t.face;
                            bbox = Some(match bbox {
                                None => [col, row, col, row],
                                Some([c0, r0, c1, r1]) => {
                                    [c0.min(col), r0.min(row), c1.max(col), r1.max(row)]
                                }
                            });
                        }
                    }
                }
            }
            bbox
        })
        .collect();
    let bbox = boxes.into_iter().flatten().reduce(|a, b| {
        [
            a[0].min(b[0]),
            a[1].min(b[1]),
            a[2].max(b[2]),
            a[3].max(b[3]),
        ]
    });
    DepthRender {
        width: intr.width,
        height: intr.height,
        depth,
        face,
        bbox,
    }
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
    let mut u = [0.0; 3];
    let mut v = [0.0; 3];
    for k in 0..3 {
        (u[k], v[k]) = uv[f[k] as usize];
    }
    let area = edge(u[0], v[0], u[1], v[1], u[2], v[2]);
    if area == 0.0 || !area.is_finite() {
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
    let (umin, umax) = (u[0].min(u[1]).min(u[2]), u[0].max(u[1]).max(u[2]));
    let (vmin, vmax) = (v[0].min(v[1]).min(v[2]), v[0].max(v[1]).max(v[2]));
    let c0 = umin.ceil().max(0.0);
    let c1 = umax.floor().min(intr.width as f64 - 1.0);
    let r0 = vmin.ceil().max(0.0);
    let r1 = vmax.floor().min(intr.height as f64 - 1.0);
    if c0 > c1 || r0 > r1 {
        return None;
    }
    Some(Tri {
        u,
        v,
        area_sign: area.signum(),
        cols: (c0 as usize, c1 as usize),
        rows: (r0 as usize, r1 as usize),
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
