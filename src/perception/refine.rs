//! Projective refinement of a pose against the depth image: the mesh is
//! rendered at the pose, and a few Gauss-Newton steps fit (a) each pixel's
//! measured depth to the rendered depth along the same ray and (b) the
//! rendered occluding contour to the measured silhouette (where the depth
//! image passes from the object to the background).
//!
//! Why, after the ICP: stereo depth noise is along the rays and grows with
//! `z^2` (26 mm per pixel at 2.5 m for a D435). Nearest-neighbour
//! correspondences pair a noisy point with the model point nearest to it,
//! which is biased where the noise is as large as the model's curvature
//! (a mug is 4 cm in radius); pairing by pixel is not (the depth residual
//! along a ray is the noise itself). And a small object far away fixes its
//! position across the line of sight by its outline much better than by
//! the shape of its surface under that noise: one pixel is 4 mm at 2.5 m,
//! and the outline has a hundred of them. This is the generative
//! measurement model of model-based depth trackers (render and compare).
//!
//! The rendered outline, to sub-pixel precision: points on the mesh's
//! silhouette edges (an edge between a face that faces the camera and one
//! that does not, or an open mesh's border), projected, and per rendered
//! edge pixel the outermost of those that leave it (the outline is their
//! envelope: a disk seen edge-on has its far rim half a pixel inside its
//! near one). Taking the edge pixels' centres instead makes the residual
//! jump in whole pixels; with a mug's straight, axis-aligned sides that
//! left its tilt towards the camera (which the outline barely shows at
//! 2.5 m) wherever those jumps balanced, 3 to 4 degrees off with the
//! object 15 cm above the optical axis, noise-free.
//!
//! The measured silhouette: a pixel of the window is the object when its
//! depth lies within the rendered depth range widened by a slack; the
//! background when it has no depth or lies behind that range; unknown
//! (an occluder) when it lies in front. The contour is searched along the
//! rendered outline's normal; its edge is halfway between the last object
//! pixel and the first background one, accepted only where nothing
//! unknown lies on the way. The outline is compared only where the
//! sensor sees the surface just inside it: not where that surface is
//! grazing or steep (the bottom of a mug seen from slightly below spans
//! 5 cm of depth within a pixel, and the sensor drops it), or the
//! estimate tilts until the rendered outline loses what the sensor does
//! not show (the mug 15 cm above the axis at 2.5 m: 2.18 deg RMS on a
//! 5 s bag, 1.54 without those samples). A D435 (and
//! `sim::sensor`) reports no depth at the object's edge pixels: the
//! measured outline is the true one eroded by `edge_erosion_px` (a square
//! structuring element, so by `e (|nu_x| + |nu_y|)` along the normal `nu`).
//!
//! Owns: [`RefineMesh`] (the edges, indexed once per mesh), the two
//! residuals, their Jacobians and the constrained step (the
//! motions a degeneracy-aware ICP held stay held, through the ICP's own
//! constrained solve). Does not own: the
//! rasteriser (`camera::render`, the one the simulator draws with), the ICP
//! that gives the starting pose, or the filter. Pure.

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use super::cloud::{CameraInfo, DepthImage, PixelBox};
use super::icp::{damped, solve_constrained, Held};
use crate::camera::render::{face_normals_in_camera, render_depth_vertices, NO_FACE};
use crate::mesh::Mesh;

/// Refinement settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefineParams {
    /// Most Gauss-Newton steps (each renders the mesh once); they stop
    /// early once a step moves less than 0.1 mm and 1 mrad.
    pub iterations: usize,
    /// Depth noise at 1 m, metres; it grows with `z^2`.
    pub depth_sigma_1m: f64,
    /// Standard deviation of a contour residual, pixels.
    pub contour_sigma_px: f64,
    /// Robust (Huber) threshold, in standard deviations.
    pub huber: f64,
    /// Depth residuals beyond this many standard deviations are dropped.
    pub depth_gate: f64,
    /// Pixels the sensor drops at the object's edge (0: none).
    pub edge_erosion_px: f64,
    /// A depth jump between neighbouring pixels beyond which the sensor
    /// reports neither (metres; `sim::sensor`'s `edge_jump_m`).
    pub edge_jump_m: f64,
    /// Surfaces seen at a smaller |cos| between normal and ray have no
    /// depth (`sim::sensor`'s `grazing_cos`).
    pub grazing_cos: f64,
    /// Farthest the measured contour is searched from the rendered one, pixels.
    pub search_px: usize,
    /// Pixels rendered around the given box, per side.
    pub window_margin_px: f64,
    /// Depth beyond the rendered range (plus three noise deviations) that
    /// still counts as the object, metres.
    pub depth_slack_m: f64,
    /// Least length of outline matched in the measured silhouette for a
    /// result, image pixels.
    pub min_contour: usize,
    /// Depth residuals are taken on a grid of every `k`-th pixel (weighted
    /// `k^2`), `k` the smallest that leaves at most this many of the pixels
    /// that see the mesh: near the camera an object covers 50 000 pixels,
    /// and a few thousand fix its depth and tilt as well.
    pub max_depth_pixels: usize,
    /// The window is rendered and read on every `k`-th pixel, `k` the
    /// smallest that leaves at most this many (an object at the gripper
    /// fills the image; each sample then counts for `k^2` pixels, each
    /// outline sample for `k`).
    pub max_window_pixels: usize,
}

impl Default for RefineParams {
    fn default() -> Self {
        RefineParams {
            iterations: 5,
            depth_sigma_1m: 0.0041,
            contour_sigma_px: 1.0,
            huber: 2.0,
            depth_gate: 3.0,
            edge_erosion_px: 1.0,
            edge_jump_m: 0.03,
            grazing_cos: 0.17,
            search_px: 6,
            window_margin_px: 8.0,
            depth_slack_m: 0.02,
            min_contour: 20,
            max_depth_pixels: 3000,
            max_window_pixels: 40_000,
        }
    }
}

/// A refined pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Refined {
    /// The refined `camera_from_object`.
    pub camera_from_object: Isometry3<f64>,
    /// Information (inverse covariance) of the last step, in the
    /// perturbation `p' = p + e_t`, `R' = exp(e_r) R` (camera frame), the
    /// order `(tx, ty, tz, rx, ry, rz)`.
    pub information: Matrix6<f64>,
    /// Depth residuals of the last step.
    pub depth_residuals: usize,
    /// Outline samples of the last step (about one per window pixel of
    /// outline).
    pub contour_residuals: usize,
}

/// A mesh prepared for [`refine`]: its edges, each with the faces on its
/// two sides, from which the outline is found at every pose.
#[derive(Debug, Clone)]
pub struct RefineMesh {
    mesh: Mesh,
    edges: Vec<Edge>,
}

/// An edge and its faces (the second is `NO_FACE` on an open mesh's
/// border; an edge shared by more than two faces appears once per pair of
/// consecutive ones).
#[derive(Debug, Clone, Copy)]
struct Edge {
    vertices: [u32; 2],
    faces: [u32; 2],
}

impl RefineMesh {
    /// Index the edges of `mesh` (metres).
    pub fn new(mesh: Mesh) -> RefineMesh {
        let mut half: Vec<([u32; 2], u32)> = Vec::with_capacity(3 * mesh.faces.len());
        for (f, t) in mesh.faces.iter().enumerate() {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                if a != b {
                    half.push(([a.min(b), a.max(b)], f as u32));
                }
            }
        }
        half.sort_unstable();
        let mut edges = Vec::with_capacity(half.len() / 2 + 1);
        for run in half.chunk_by(|x, y| x.0 == y.0) {
            let vertices = run[0].0;
            if run.len() == 1 {
                edges.push(Edge {
                    vertices,
                    faces: [run[0].1, NO_FACE],
                });
            }
            for w in run.windows(2) {
                edges.push(Edge {
                    vertices,
                    faces: [w[0].1, w[1].1],
                });
            }
        }
        RefineMesh { mesh, edges }
    }
}

/// A point of the rendered outline: how far it lies outside the centre of
/// its edge pixel along `nu` (`t`), that pixel, its window position `q`,
/// the outward normal `nu` and the point in the camera frame.
#[derive(Clone, Copy)]
struct OutlineSample {
    t: f64,
    pixel: usize,
    q: (f64, f64),
    nu: (f64, f64),
    x: Vector3<f64>,
}

#[derive(Clone, Copy, PartialEq)]
enum Class {
    Object,
    Background,
    Unknown,
}

/// Refine `camera_from_object` of `mesh` against `depth` (registered to
/// `camera`, whose distortion is ignored) over the pixels of `region`;
/// `held` (object frame) are kept fixed. `None` when the mesh is not seen
/// in the window or too little of its contour is found.
pub fn refine(
    mesh: &RefineMesh,
    camera: &CameraInfo,
    depth: DepthImage<'_>,
    region: &PixelBox,
    camera_from_object: &Isometry3<f64>,
    held: &[Held],
    params: &RefineParams,
) -> Option<Refined> {
    let (w, h) = (camera.width as usize, camera.height as usize);
    if w == 0 || h == 0 || depth.len() != w * h {
        return None;
    }
    let m = params.window_margin_px;
    let u0 = (region.u_min - m).floor().max(0.0) as usize;
    let v0 = (region.v_min - m).floor().max(0.0) as usize;
    let u1 = ((region.u_max + m).ceil().max(0.0) as usize).min(w - 1);
    let v1 = ((region.v_max + m).ceil().max(0.0) as usize).min(h - 1);
    if u0 > u1 || v0 > v1 {
        return None;
    }
    // Window pixel (u, v) is image pixel (u0 + k u, v0 + k v): rendered
    // with the intrinsics scaled by 1/k about the window's corner.
    let (fw, fh) = (u1 - u0 + 1, v1 - v0 + 1);
    let k = ((fw * fh) as f64 / params.max_window_pixels.max(1) as f64)
        .sqrt()
        .ceil()
        .max(1.0) as usize;
    let kf = k as f64;
    let (ww, wh) = (fw.div_ceil(k), fh.div_ceil(k));
    let intr = CameraInfo::pinhole(
        ww as u32,
        wh as u32,
        camera.fx / kf,
        camera.fy / kf,
        (camera.cx - u0 as f64) / kf,
        (camera.cy - v0 as f64) / kf,
    );
    let measured: Vec<Option<f64>> = (0..wh)
        .flat_map(|v| (0..ww).map(move |u| (v0 + k * v) * w + u0 + k * u))
        .map(|i| depth.metres(i))
        .collect();
    // The held motions, turned into the camera frame.
    let constraints: Vec<Vector6<f64>> = held
        .iter()
        .map(|hd| match hd {
            Held::Turn(a) => Held::Turn(camera_from_object.rotation * a),
            Held::Slide(s) => Held::Slide(camera_from_object.rotation * s),
        })
        .map(|hd| hd.row())
        .collect();
    let mut pose = *camera_from_object;
    let mut last = None;
    for _ in 0..params.iterations.max(1) {
        let verts: Vec<Point3<f64>> = mesh.mesh.vertices.iter().map(|p| pose * p).collect();
        let r = render_depth_vertices(&verts, &mesh.mesh.faces, &intr, 0.05, false);
        r.bbox?;
        let normals = face_normals_in_camera(&verts, &mesh.mesh.faces);
        let stride = (r.covered() as f64 / params.max_depth_pixels.max(1) as f64)
            .sqrt()
            .ceil()
            .max(1.0) as usize;
        let stride_weight = (stride * stride * k * k) as f64;
        let (mut zr0, mut zr1) = (f64::MAX, f64::MIN);
        for &z in r.depth.iter().filter(|z| z.is_finite()) {
            zr0 = zr0.min(z);
            zr1 = zr1.max(z);
        }
        let sigma = |z: f64| params.depth_sigma_1m * z * z;
        let slack = params.depth_slack_m + 3.0 * sigma(zr1);
        let class = |u: usize, v: usize| match measured[v * ww + u] {
            None => Class::Background,
            Some(z) if z > zr1 + slack => Class::Background,
            Some(z) if z < zr0 - slack => Class::Unknown,
            Some(_) => Class::Object,
        };
        let p = pose.translation.vector;
        let mut hm = Matrix6::zeros();
        let mut g = Vector6::zeros();
        let (mut nd, mut nc) = (0usize, 0usize);
        let add = |j: Vector6<f64>,
                   res: f64,
                   s: f64,
                   times: f64,
                   hm: &mut Matrix6<f64>,
                   g: &mut Vector6<f64>| {
            let e = (res / s).abs();
            let wt = times
                * if e <= params.huber {
                    1.0
                } else {
                    params.huber / e
                }
                / (s * s);
            *hm += j * j.transpose() * wt;
            *g += j * (res * wt);
        };
        // (a) depth along the ray, on the grid.
        for v in (0..wh).step_by(stride) {
            for u in (0..ww).step_by(stride) {
                let i = v * ww + u;
                let f = r.face[i];
                if f == NO_FACE {
                    continue;
                }
                let Some(zm) = measured[i] else {
                    continue;
                };
                let zr = r.depth[i];
                let d = intr.ray(u as f64, v as f64);
                let x = d * zr;
                let n = normals[f as usize];
                let (s, res) = (sigma(zr), zm - zr);
                if n != Vector3::zeros() && res.abs() <= params.depth_gate * s {
                    // Facing the camera (both sides are drawn).
                    let n = if n.dot(&x) > 0.0 { -n } else { n };
                    let c = n.dot(&d);
                    if c.abs() > 0.3 * d.norm() {
                        let rot = (x - p).cross(&n);
                        let j = Vector6::new(n.x, n.y, n.z, rot.x, rot.y, rot.z) / c;
                        add(j, res, s, stride_weight, &mut hm, &mut g);
                        nd += 1;
                    }
                }
            }
        }
        // (b) the outline: sample points on the projected silhouette edges
        // (sub-pixel, so the residual moves with the pose rather than in
        // whole pixels), each searched along its normal in the measured
        // silhouette.
        let project = |x: &Vector3<f64>| intr.project_pinhole(&Point3::from(*x));
        let facing: Vec<bool> = (mesh.mesh.faces.iter().zip(&normals))
            .map(|(f, n)| n.dot(&verts[f[0] as usize].coords) < 0.0)
            .collect();
        let pixel = |q: (f64, f64)| {
            let (u, v) = (q.0.round(), q.1.round());
            (u >= 0.0 && v >= 0.0 && u < ww as f64 && v < wh as f64)
                .then(|| v as usize * ww + u as usize)
        };
        // Per rendered edge pixel, the outermost sample that leaves it
        // (the outline is the envelope of the silhouette edges: a disk
        // seen edge-on has its far rim just inside its near one).
        let mut owner = vec![u32::MAX; ww * wh];
        let mut kept: Vec<OutlineSample> = Vec::new();
        for e in &mesh.edges {
            let outline = match e.faces {
                [_, NO_FACE] => true,
                [f, g] => facing[f as usize] != facing[g as usize],
            };
            if !outline {
                continue;
            }
            let [a, b] = e.vertices.map(|k| verts[k as usize].coords);
            if a.z < 0.05 || b.z < 0.05 {
                continue;
            }
            let (Some(pa), Some(pb)) = (project(&a), project(&b)) else {
                continue;
            };
            let (du, dv) = (pb.0 - pa.0, pb.1 - pa.1);
            let len = (du * du + dv * dv).sqrt();
            if len.is_nan() || len <= 1e-9 {
                continue;
            }
            let samples = len.ceil().max(1.0);
            for j in 0..samples as usize {
                let x = a + (b - a) * ((j as f64 + 0.5) / samples);
                let Some(q) = project(&x) else {
                    continue;
                };
                let mut nu = (-dv / len, du / len);
                let side =
                    |s: f64| pixel((q.0 + s * nu.0, q.1 + s * nu.1)).map(|i| r.face[i] != NO_FACE);
                match (side(1.0), side(-1.0)) {
                    (Some(false), Some(true)) => {}
                    (Some(true), Some(false)) => nu = (-nu.0, -nu.1),
                    _ => continue,
                }
                let Some(i) =
                    pixel((q.0 - 0.5 * nu.0, q.1 - 0.5 * nu.1)).filter(|&i| r.face[i] != NO_FACE)
                else {
                    continue;
                };
                // Hidden behind another part of the object (the body's
                // outline behind a handle): not the silhouette.
                if r.depth[i] < x.z - params.depth_slack_m {
                    continue;
                }
                let (cu, cv) = ((i % ww) as f64, (i / ww) as f64);
                // Its pixel must be on the rendered outline: an inner edge
                // half a pixel inside the outer one is not.
                if pixel((cu + nu.0, cv + nu.1)).is_none_or(|o| r.face[o] != NO_FACE) {
                    continue;
                }
                let t = (q.0 - cu) * nu.0 + (q.1 - cv) * nu.1;
                match owner[i] {
                    u32::MAX => {
                        owner[i] = kept.len() as u32;
                        kept.push(OutlineSample {
                            t,
                            pixel: i,
                            q,
                            nu,
                            x,
                        });
                    }
                    o if t > kept[o as usize].t => {
                        kept[o as usize] = OutlineSample {
                            t,
                            pixel: i,
                            q,
                            nu,
                            x,
                        }
                    }
                    _ => {}
                }
            }
        }
        let mut length = 0.0;
        // The sensor shows the object up to one pixel inside its edge only
        // where the surface just inside is neither grazing nor steep (the
        // bottom of a mug seen from below spans 5 cm of depth in a pixel):
        // elsewhere it drops more, and that outline is not compared.
        let jump = params.edge_jump_m * kf;
        let seen_inside = |i: usize, nu: (f64, f64)| {
            let (cu, cv) = ((i % ww) as f64, (i / ww) as f64);
            let (Some(a), Some(b)) = (
                pixel((cu - nu.0, cv - nu.1)),
                pixel((cu - 2.0 * nu.0, cv - 2.0 * nu.1)),
            ) else {
                return false;
            };
            let f = r.face[a];
            if f == NO_FACE
                || r.face[b] == NO_FACE
                || (r.depth[a] - r.depth[i]).abs() > jump
                || (r.depth[b] - r.depth[a]).abs() > jump
            {
                return false;
            }
            let d = intr.ray((a % ww) as f64, (a / ww) as f64);
            normals[f as usize].dot(&d).abs() >= params.grazing_cos * d.norm()
        };
        for &OutlineSample {
            pixel: i, q, nu, x, ..
        } in &kept
        {
            if !seen_inside(i, nu) {
                continue;
            }
            let Some(m) =
                find_contour(q, nu, params.search_px.div_ceil(k) as isize, ww, wh, &class)
            else {
                continue;
            };
            // In image pixels.
            let off = kf * m + params.edge_erosion_px * (nu.0.abs() + nu.1.abs());
            let a = Vector3::new(
                nu.0 * camera.fx / x.z,
                nu.1 * camera.fy / x.z,
                -(nu.0 * camera.fx * x.x + nu.1 * camera.fy * x.y) / (x.z * x.z),
            );
            let rot = (x - p).cross(&a);
            let j = Vector6::new(a.x, a.y, a.z, rot.x, rot.y, rot.z);
            // Each edge pixel stands for k image pixels of outline.
            add(j, off, params.contour_sigma_px, kf, &mut hm, &mut g);
            nc += 1;
            length += kf;
        }
        if length < params.min_contour as f64 {
            return None;
        }
        let step = solve_constrained(&damped(&hm), &g, &constraints)?;
        let dt = Vector3::new(step[0], step[1], step[2]);
        let dr = Vector3::new(step[3], step[4], step[5]);
        pose = Isometry3::from_parts(
            Translation3::from(p + dt),
            UnitQuaternion::from_scaled_axis(dr) * pose.rotation,
        );
        last = Some((hm, nd, nc));
        if dt.norm() < 1e-4 && dr.norm() < 1e-3 {
            break;
        }
    }
    let (information, depth_residuals, contour_residuals) = last?;
    Some(Refined {
        camera_from_object: pose,
        information,
        depth_residuals,
        contour_residuals,
    })
}

/// Offset along `nu` from `q` (window pixels) of the measured silhouette's
/// edge on the line through `q` along `nu`: halfway between the centres of
/// the last object pixel and the first background pixel, the transition
/// nearest to `q` within `reach`, with nothing unknown between.
fn find_contour(
    q: (f64, f64),
    nu: (f64, f64),
    reach: isize,
    ww: usize,
    wh: usize,
    class: &impl Fn(usize, usize) -> Class,
) -> Option<f64> {
    let at = |k: isize| {
        let uu = (q.0 + k as f64 * nu.0).round();
        let vv = (q.1 + k as f64 * nu.1).round();
        let c = if uu < 0.0 || vv < 0.0 || uu >= ww as f64 || vv >= wh as f64 {
            Class::Unknown
        } else {
            class(uu as usize, vv as usize)
        };
        (c, (uu - q.0) * nu.0 + (vv - q.1) * nu.1)
    };
    let samples: Vec<(Class, f64)> = (-reach..=reach + 1).map(at).collect();
    let idx = |k: isize| (k + reach) as usize;
    let mut best: Option<(isize, f64)> = None;
    for k in -reach..=reach {
        let ((c0, o0), (c1, o1)) = (samples[idx(k)], samples[idx(k + 1)]);
        if c0 == Class::Object && c1 == Class::Background {
            let m = 0.5 * (o0 + o1);
            if best.is_none_or(|(_, b)| m.abs() < b.abs()) {
                best = Some((k, m));
            }
        }
    }
    let (k, m) = best?;
    let (lo, hi) = if k >= 0 { (0, k) } else { (k, 0) };
    if (lo..=hi).any(|j| samples[idx(j)].0 == Class::Unknown) {
        return None;
    }
    Some(m)
}
