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
//! not show (the mug 15 cm above the axis at 2.5 m; BENCHMARKS.md has
//! the figures with and without those samples). A D435 (and
//! `sim::sensor`) reports no depth at the object's edge pixels: the
//! measured outline is the true one eroded by `edge_erosion_px` (a square
//! structuring element, so by `e (|nu_x| + |nu_y|)` along the normal `nu`).
//!
//! Owns: [`RefineMesh`] (the edges, indexed once per mesh), the two
//! residuals (the depth here, the outline in `outline`), their Jacobians
//! and the constrained step (the
//! motions a degeneracy-aware ICP held stay held, through the ICP's own
//! constrained solve). Does not own: the
//! rasteriser (`camera::render`, the one the simulator draws with), the ICP
//! that gives the starting pose, or the filter. Pure.

use nalgebra::{Isometry3, Matrix6, Point3, Translation3, UnitQuaternion, Vector3, Vector6};

use super::cloud::{CameraInfo, DepthImage, PixelBox};
use super::icp::{damped, solve_constrained, Held};
use crate::camera::render::{
    face_normals_in_camera, render_depth_vertices_into, with_scratch, DepthRender, NO_FACE,
};

mod outline;
use crate::mesh::Mesh;
use outline::{contour_terms, outline_samples};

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
    /// Closed and outward: back faces are culled when it is rendered.
    closed: bool,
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
        let closed = mesh.is_closed_outward();
        RefineMesh {
            mesh,
            edges,
            closed,
        }
    }
}

/// The part of the image compared: the region's box widened by the
/// margin, read on every `k`-th pixel (window pixel `(u, v)` is image pixel
/// `(u0 + k u, v0 + k v)`), with the intrinsics scaled by `1 / k` about
/// the window's corner.
struct Window {
    ww: usize,
    wh: usize,
    k: usize,
    kf: f64,
    intr: CameraInfo,
    /// The measured depth per window pixel (m).
    measured: Vec<Option<f64>>,
}

impl Window {
    /// The window of `region` in `depth`; `None` when it is empty.
    fn new(
        camera: &CameraInfo,
        depth: DepthImage<'_>,
        region: &PixelBox,
        params: &RefineParams,
    ) -> Option<Window> {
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
        Some(Window {
            ww,
            wh,
            k,
            kf,
            intr,
            measured,
        })
    }

    /// The window pixel nearest to `q`, if inside.
    fn pixel(&self, q: (f64, f64)) -> Option<usize> {
        let u = round_in(q.0, self.ww)?;
        let v = round_in(q.1, self.wh)?;
        Some(v * self.ww + u)
    }
}

/// `x.round()` (half away from zero) as an index when it lies in `0..n`:
/// inline, as `f64::round` is a libm call without SSE4.1. `x - trunc(x)`
/// is exact, so the half is decided as `round` decides it.
fn round_in(x: f64, n: usize) -> Option<usize> {
    if !(x > -0.5 && x < n as f64) {
        return None;
    }
    // Through i64: f64 <-> u64 takes several instructions on x86-64.
    let t = x.max(0.0) as i64;
    let i = (t + i64::from(x - t as f64 >= 0.5)) as usize;
    (i < n).then_some(i)
}

/// The mesh rendered at one pose in the window: its vertices and face
/// normals in the camera frame, the depth and face per window pixel.
struct View<'a> {
    verts: Vec<Point3<f64>>,
    r: &'a DepthRender,
    normals: Vec<Vector3<f64>>,
}

/// The Gauss-Newton sums of one step, Huber-weighted.
struct Normal {
    hm: Matrix6<f64>,
    g: Vector6<f64>,
    huber: f64,
}

impl Normal {
    /// Adds the residual `res` (deviation `s`) with Jacobian `j`, counted
    /// `times`.
    fn add(&mut self, j: Vector6<f64>, res: f64, s: f64, times: f64) {
        let e = (res / s).abs();
        let wt = times * if e <= self.huber { 1.0 } else { self.huber / e } / (s * s);
        self.hm += j * j.transpose() * wt;
        self.g += j * (res * wt);
    }
}

/// (a) The depth residuals along the rays, on every `stride`-th window
/// pixel that sees the mesh, added to `n` (counted `stride^2 k^2`); how
/// many. `p`: the pose's translation.
fn depth_terms(
    win: &Window,
    view: &View,
    p: &Vector3<f64>,
    params: &RefineParams,
    n: &mut Normal,
) -> usize {
    let (ww, wh, r) = (win.ww, win.wh, &view.r);
    let stride = (r.covered() as f64 / params.max_depth_pixels.max(1) as f64)
        .sqrt()
        .ceil()
        .max(1.0) as usize;
    let stride_weight = (stride * stride * win.k * win.k) as f64;
    let sigma = |z: f64| params.depth_sigma_1m * z * z;
    let mut nd = 0;
    for v in (0..wh).step_by(stride) {
        for u in (0..ww).step_by(stride) {
            let i = v * ww + u;
            let f = r.face[i];
            if f == NO_FACE {
                continue;
            }
            let Some(zm) = win.measured[i] else {
                continue;
            };
            let zr = r.depth[i];
            let d = win.intr.ray(u as f64, v as f64);
            let x = d * zr;
            let nf = view.normals[f as usize];
            let (s, res) = (sigma(zr), zm - zr);
            if nf != Vector3::zeros() && res.abs() <= params.depth_gate * s {
                // Facing the camera (both sides are drawn).
                let nf = if nf.dot(&x) > 0.0 { -nf } else { nf };
                let c = nf.dot(&d);
                if c.abs() > 0.3 * d.norm() {
                    let rot = (x - p).cross(&nf);
                    let j = Vector6::new(nf.x, nf.y, nf.z, rot.x, rot.y, rot.z) / c;
                    n.add(j, res, s, stride_weight);
                    nd += 1;
                }
            }
        }
    }
    nd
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
    let win = Window::new(camera, depth, region, params)?;
    // The held motions, turned into the camera frame.
    let constraints: Vec<Vector6<f64>> = held
        .iter()
        .map(|hd| match hd {
            Held::Turn(a) => Held::Turn(camera_from_object.rotation * a),
            Held::Slide(s) => Held::Slide(camera_from_object.rotation * s),
        })
        .map(|hd| hd.row())
        .collect();
    // On a thread of rayon's pool (at once when called from one), so that
    // each render's parallel passes start without waiting for a worker;
    // the renders go into that thread's reused buffers (no fresh pages).
    rayon::scope(|_| {
        with_scratch(|r| {
            steps(
                mesh,
                camera,
                &win,
                camera_from_object,
                &constraints,
                params,
                r,
            )
        })
    })
}

/// The Gauss-Newton steps of [`refine`], each rendering into `r`.
fn steps(
    mesh: &RefineMesh,
    camera: &CameraInfo,
    win: &Window,
    camera_from_object: &Isometry3<f64>,
    constraints: &[Vector6<f64>],
    params: &RefineParams,
    r: &mut DepthRender,
) -> Option<Refined> {
    let mut pose = *camera_from_object;
    let mut last = None;
    for _ in 0..params.iterations.max(1) {
        let verts: Vec<Point3<f64>> = mesh.mesh.vertices.iter().map(|p| pose * p).collect();
        render_depth_vertices_into(r, &verts, &mesh.mesh.faces, &win.intr, 0.05, mesh.closed);
        r.bbox?;
        let normals = face_normals_in_camera(&verts, &mesh.mesh.faces);
        let view = View { verts, r, normals };
        let p = pose.translation.vector;
        let mut n = Normal {
            hm: Matrix6::zeros(),
            g: Vector6::zeros(),
            huber: params.huber,
        };
        let nd = depth_terms(win, &view, &p, params, &mut n);
        // (b) the outline: sample points on the projected silhouette edges
        // (sub-pixel, so the residual moves with the pose rather than in
        // whole pixels), each searched along its normal in the measured
        // silhouette.
        let kept = outline_samples(mesh, win, &view, params);
        let (nc, length) = contour_terms(win, &view, &kept, camera, &p, params, &mut n);
        if length < params.min_contour as f64 {
            return None;
        }
        let step = solve_constrained(&damped(&n.hm), &n.g, constraints)?;
        let dt = Vector3::new(step[0], step[1], step[2]);
        let dr = Vector3::new(step[3], step[4], step[5]);
        pose = Isometry3::from_parts(
            Translation3::from(p + dt),
            UnitQuaternion::from_scaled_axis(dr) * pose.rotation,
        );
        last = Some((n.hm, nd, nc));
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

#[cfg(test)]
mod tests {
    use super::round_in;

    /// `round_in` is `f64::round` followed by the bounds check, on the
    /// values where a cheaper rounding goes wrong (the largest double
    /// below a half, halves, the window's ends, NaN).
    #[test]
    fn round_in_is_round_then_bounds() {
        let n = 7;
        let below_half = 0.5f64.next_down();
        let mut xs = vec![f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300, -1e300];
        for base in [-1.0, 0.0, 1.0, 3.0, 5.0, 6.0, 7.0] {
            for d in [-0.5, -below_half, -0.25, 0.0, 0.25, below_half, 0.5, 0.75] {
                xs.push(base + d);
                xs.push((base + d).next_up());
                xs.push((base + d).next_down());
            }
        }
        for x in xs {
            let r = x.round();
            let want = (r >= 0.0 && r < n as f64).then_some(r as usize);
            assert_eq!(round_in(x, n), want, "x = {x:e}");
        }
    }
}
