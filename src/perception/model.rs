//! The object's model cloud: area-uniform samples of the mesh surface with
//! their face normals and a colour ([`sample_surface`]), and at each frame
//! the part of it that the camera can see at a given pose
//! ([`visible_part`]), so that ICP matches the visible side of the model to
//! the visible side of the scene, not the whole surface.
//!
//! Owns: surface sampling, the visibility test, and the small deterministic
//! random generator ([`SplitMix64`]) that sampling (and the tests'
//! simulations) use. Does not own: meshes (see `mesh`), registration.
//!
//! Visibility is decided in three steps, all on the samples (no mesh
//! rasterisation): (1) back-face culling: a sample is kept only if its
//! normal faces the camera (`n . p < 0` in the camera frame); (2) the
//! field of view: it must project inside the image; (3) self-occlusion by a
//! z-buffer over the projected front-facing samples, on a grid of cells
//! whose size is the projected sample spacing; each sample writes its depth
//! into its cell and the 8 cells around it (so the front surface has no
//! holes a hidden sample could show through), and a sample is visible when
//! its depth is within `z_tolerance` of the nearest depth in its cell.

use nalgebra::{Isometry3, Point3};

use super::cloud::{to_f32, to_f64, CameraInfo, PointCloud};
use crate::mesh::Mesh;

pub use crate::rng::SplitMix64;

/// Why a model cloud could not be made.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ModelError {
    /// The mesh has no area to sample.
    #[error("mesh has zero surface area")]
    NoArea,
    /// Zero samples asked for.
    #[error("number of samples must be positive")]
    NoSamples,
}

/// The object model as a cloud in the object (mesh) frame.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelCloud {
    /// Samples with outward face normals and colours, object frame.
    pub cloud: PointCloud,
    /// Mean sample spacing `sqrt(area / n)`, metres.
    pub spacing: f64,
}

/// Samples `n` points uniformly by area on the mesh surface (faces chosen
/// with probability proportional to area, uniform barycentric coordinates),
/// each with its face's outward normal and the colour `color(point)`.
/// Deterministic for a given `seed`.
pub fn sample_surface(
    mesh: &Mesh,
    n: usize,
    seed: u64,
    color: impl Fn(&Point3<f64>) -> [f32; 3],
) -> Result<ModelCloud, ModelError> {
    if n == 0 {
        return Err(ModelError::NoSamples);
    }
    let mut cum = Vec::with_capacity(mesh.faces.len());
    let mut total = 0.0;
    for f in 0..mesh.faces.len() {
        total += mesh.face_cross(f).norm() * 0.5;
        cum.push(total);
    }
    if total.is_nan() || total <= 0.0 {
        return Err(ModelError::NoArea);
    }
    let mut rng = SplitMix64(seed);
    let mut points = Vec::with_capacity(n);
    let mut normals = Vec::with_capacity(n);
    let mut colors = Vec::with_capacity(n);
    for _ in 0..n {
        let x = rng.uniform() * total;
        let f = cum.partition_point(|&c| c <= x).min(cum.len() - 1);
        let [a, b, c] = mesh.triangle(f);
        let (r1, r2) = (rng.uniform().sqrt(), rng.uniform());
        let p = Point3::from(
            a.coords * (1.0 - r1) + b.coords * (r1 * (1.0 - r2)) + c.coords * (r1 * r2),
        );
        points.push(to_f32(&p.coords));
        normals.push(to_f32(&mesh.face_normal(f)));
        colors.push(color(&p));
    }
    Ok(ModelCloud {
        cloud: PointCloud {
            points,
            normals: Some(normals),
            colors: Some(colors),
        },
        spacing: (total / n as f64).sqrt(),
    })
}

/// Indices of the model samples visible from the camera when the object is
/// at `camera_from_object` (see the module doc). `z_tolerance` (metres)
/// is how far behind the nearest depth in its cell a sample may lie and
/// still count as visible; a good value is 2-3 sample spacings.
pub fn visible_indices(
    model: &ModelCloud,
    camera: &CameraInfo,
    camera_from_object: &Isometry3<f64>,
    z_tolerance: f64,
) -> Vec<usize> {
    let cloud = &model.cloud;
    let Some(normals) = cloud.normals.as_ref() else {
        return Vec::new();
    };
    // (index, u, v, z) of front-facing samples inside the image.
    let mut front = Vec::new();
    let mut zsum = 0.0;
    for (i, (p, n)) in cloud.points.iter().zip(normals).enumerate() {
        let pc = camera_from_object * Point3::from(to_f64(p));
        let nc = camera_from_object.rotation * to_f64(n);
        if nc.dot(&pc.coords) >= 0.0 {
            continue;
        }
        let Some((u, v)) = camera.project(&pc.coords) else {
            continue;
        };
        if u < -0.5 || v < -0.5 || u > camera.width as f64 - 0.5 || v > camera.height as f64 - 0.5 {
            continue;
        }
        zsum += pc.z;
        front.push((i, u, v, pc.z));
    }
    if front.is_empty() {
        return Vec::new();
    }
    let z_mean = zsum / front.len() as f64;
    let cell = (model.spacing * camera.fx.max(camera.fy) / z_mean).max(1.0);
    let (mut u0, mut v0, mut u1, mut v1) = (f64::MAX, f64::MAX, f64::MIN, f64::MIN);
    for &(_, u, v, _) in &front {
        u0 = u0.min(u);
        v0 = v0.min(v);
        u1 = u1.max(u);
        v1 = v1.max(v);
    }
    let nx = ((u1 - u0) / cell).floor() as usize + 3;
    let ny = ((v1 - v0) / cell).floor() as usize + 3;
    let cell_of = |u: f64, v: f64| {
        (
            ((u - u0) / cell).floor() as usize + 1,
            ((v - v0) / cell).floor() as usize + 1,
        )
    };
    let mut zbuf = vec![f64::INFINITY; nx * ny];
    for &(_, u, v, z) in &front {
        let (cx, cy) = cell_of(u, v);
        for y in cy - 1..=cy + 1 {
            for x in cx - 1..=cx + 1 {
                let s = &mut zbuf[y * nx + x];
                if z < *s {
                    *s = z;
                }
            }
        }
    }
    front
        .into_iter()
        .filter(|&(_, u, v, z)| {
            let (cx, cy) = cell_of(u, v);
            z <= zbuf[cy * nx + cx] + z_tolerance
        })
        .map(|(i, ..)| i)
        .collect()
}

/// The visible part of the model (see [`visible_indices`]) as a cloud in
/// the object frame, ready to be a registration source whose result is
/// `camera_from_object`.
pub fn visible_part(
    model: &ModelCloud,
    camera: &CameraInfo,
    camera_from_object: &Isometry3<f64>,
    z_tolerance: f64,
) -> PointCloud {
    let idx = visible_indices(model, camera, camera_from_object, z_tolerance);
    let pick = |v: &Vec<[f32; 3]>| idx.iter().map(|&i| v[i]).collect::<Vec<_>>();
    PointCloud {
        points: pick(&model.cloud.points),
        normals: model.cloud.normals.as_ref().map(pick),
        colors: model.cloud.colors.as_ref().map(pick),
    }
}
