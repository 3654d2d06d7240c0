//! The outline residual of the refinement: the rendered outline sampled
//! to sub-pixel precision on the mesh's silhouette edges (per rendered
//! edge pixel the outermost sample), each compared where the sensor sees
//! the surface just inside it with the measured silhouette's edge,
//! searched along the outline's normal. Owns the sampling, the measured
//! silhouette's classes and the contour search; not the step (`refine`).

use nalgebra::{Vector3, Vector6};

use super::{Normal, RefineMesh, RefineParams, View, Window};
use crate::camera::render::NO_FACE;
use crate::camera::CameraInfo;

/// A point of the rendered outline: how far it lies outside the centre of
/// its edge pixel along `nu` (`t`), that pixel, its window position `q`,
/// the outward normal `nu` and the point in the camera frame.
#[derive(Clone, Copy)]
pub(super) struct OutlineSample {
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

/// The outline of `view`: per rendered edge pixel, the outermost sample
/// of the silhouette edges that leaves it (the outline is the envelope of
/// the silhouette edges: a disk seen edge-on has its far rim just inside
/// its near one).
pub(super) fn outline_samples(
    mesh: &RefineMesh,
    win: &Window,
    view: &View,
    params: &RefineParams,
) -> Vec<OutlineSample> {
    let (ww, wh, intr) = (win.ww, win.wh, &win.intr);
    let (verts, r, normals) = (&view.verts, &view.r, &view.normals);
    let project = |x: &Vector3<f64>| intr.project_pinhole(&nalgebra::Point3::from(*x));
    let facing: Vec<bool> = (mesh.mesh.faces.iter().zip(normals))
        .map(|(f, n)| n.dot(&verts[f[0] as usize].coords) < 0.0)
        .collect();
    let pixel = |q: (f64, f64)| win.pixel(q);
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
    kept
}

/// (b) The outline residuals of `kept`, added to `n` (each edge pixel
/// counted `k`: it stands for `k` image pixels of outline); how many, and
/// the length of outline compared (image pixels).
pub(super) fn contour_terms(
    win: &Window,
    view: &View,
    kept: &[OutlineSample],
    camera: &CameraInfo,
    p: &Vector3<f64>,
    params: &RefineParams,
    n: &mut Normal,
) -> (usize, f64) {
    let (ww, wh, k, kf, intr) = (win.ww, win.wh, win.k, win.kf, &win.intr);
    let (r, normals) = (&view.r, &view.normals);
    let pixel = |q: (f64, f64)| win.pixel(q);
    let (mut zr0, mut zr1) = (f64::MAX, f64::MIN);
    for &z in r.depth.iter().filter(|z| z.is_finite()) {
        zr0 = zr0.min(z);
        zr1 = zr1.max(z);
    }
    let sigma = |z: f64| params.depth_sigma_1m * z * z;
    let slack = params.depth_slack_m + 3.0 * sigma(zr1);
    let class = |u: usize, v: usize| match win.measured[v * ww + u] {
        None => Class::Background,
        Some(z) if z > zr1 + slack => Class::Background,
        Some(z) if z < zr0 - slack => Class::Unknown,
        Some(_) => Class::Object,
    };
    let mut nc = 0;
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
    } in kept
    {
        if !seen_inside(i, nu) {
            continue;
        }
        let Some(m) = find_contour(q, nu, params.search_px.div_ceil(k) as isize, ww, wh, &class)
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
        n.add(j, off, params.contour_sigma_px, kf);
        nc += 1;
        length += kf;
    }
    (nc, length)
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
