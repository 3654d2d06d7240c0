//! The D435 sensor model over a [`DepthRender`]: what depth the camera
//! reports (noise, quantisation, holes) and what colour it sees (Lambert
//! shading over a procedural background). Pure and deterministic: the
//! noise comes from `rng::stream(seed, .., frame, row)`.
//!
//! Depth model (documented constants in [`DepthNoise::d435`]):
//! - stereo depth error grows with the square of the distance: a disparity
//!   error of `subpixel` pixels gives `sigma_z = z^2 * subpixel / (f * b)`,
//!   with `f` the depth imagers' focal length in pixels and `b` the stereo
//!   baseline (Intel's RealSense depth-RMS formula); Gaussian, independent
//!   per pixel;
//! - quantised to whole millimetres (16UC1, rounding to nearest);
//! - no depth (0) closer than `min_depth_m` or farther than `max_depth_m`,
//!   where the surface is seen at a grazing angle (|n . ray| below
//!   `grazing_cos`), and at object edges: any pixel whose 8 neighbours
//!   include background or a depth jump larger than `edge_jump_m`;
//! - the background is out of range (no depth), as if far behind.

use nalgebra::{Point3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::camera::CameraInfo;
use super::render::{DepthRender, NO_FACE};
use super::rng::{hash01, stream};
use crate::mesh::appearance::Appearance;

/// Purpose codes of the noise streams.
const DEPTH_STREAM: u64 = 1;
const COLOR_STREAM: u64 = 2;

/// Parameters of the depth sensor model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DepthNoise {
    /// Depth imagers' focal length in pixels at the output resolution.
    pub stereo_focal_px: f64,
    /// Stereo baseline (m).
    pub baseline_m: f64,
    /// RMS disparity error (pixels).
    pub subpixel: f64,
    /// Nearest reported depth (m).
    pub min_depth_m: f64,
    /// Farthest reported depth (m).
    pub max_depth_m: f64,
    /// Smallest |cos| between the surface normal and the ray with depth.
    pub grazing_cos: f64,
    /// A neighbour farther or nearer than this (m) makes a pixel an edge.
    pub edge_jump_m: f64,
    /// Add the Gaussian noise (false: holes and quantisation only).
    pub noisy: bool,
}

impl DepthNoise {
    /// The Intel RealSense D435 at 640x480: depth imagers of 387 px focal
    /// length, 50 mm baseline, 0.08 px subpixel RMS (Intel's figure for a
    /// well-textured scene), depth from 0.2 m (PAPER.md) to 10 m; no depth
    /// beyond 80 degrees from the normal (cos < 0.17) and at jumps over 3 cm.
    /// sigma_z is then 4.1 mm at 1 m and 25.8 mm at 2.5 m.
    pub fn d435() -> DepthNoise {
        DepthNoise {
            stereo_focal_px: 387.0,
            baseline_m: 0.050,
            subpixel: 0.08,
            min_depth_m: 0.2,
            max_depth_m: 10.0,
            grazing_cos: 0.17,
            edge_jump_m: 0.03,
            noisy: true,
        }
    }

    /// Standard deviation of the depth error at depth `z` (m).
    pub fn sigma_m(&self, z: f64) -> f64 {
        z * z * self.subpixel / (self.stereo_focal_px * self.baseline_m)
    }
}

pub use crate::camera::render::face_normals_in_camera;

/// The depth image in millimetres (0 = no depth) the sensor reports for a
/// render; `normals` are [`face_normals_in_camera`]; `frame` selects the
/// noise stream.
pub fn depth_image_mm(
    render: &DepthRender,
    normals: &[Vector3<f64>],
    intr: &CameraInfo,
    noise: &DepthNoise,
    seed: u64,
    frame: u64,
) -> Vec<u16> {
    let (w, h) = (render.width as usize, render.height as usize);
    let mut out = vec![0u16; w * h];
    let Some([c0, r0, c1, r1]) = render.bbox else {
        return out;
    };
    out.par_chunks_mut(w.max(1))
        .enumerate()
        .skip(r0)
        .take(r1 + 1 - r0)
        .for_each(|(row, line)| {
            let mut rng = stream(
                seed,
                DEPTH_STREAM,
                frame.wrapping_mul(h as u64) + row as u64,
            );
            for (col, px) in line.iter_mut().enumerate().take(c1 + 1).skip(c0) {
                let i = row * w + col;
                let f = render.face[i];
                if f == NO_FACE {
                    continue;
                }
                let z = render.depth[i];
                if !(z >= noise.min_depth_m && z <= noise.max_depth_m) {
                    continue;
                }
                let n = normals[f as usize];
                let ray = intr.ray(col as f64, row as f64);
                if n.dot(&ray).abs() < noise.grazing_cos * ray.norm() {
                    continue;
                }
                if is_edge(render, col, row, noise.edge_jump_m) {
                    continue;
                }
                let zn = if noise.noisy {
                    z + noise.sigma_m(z) * rng.normal()
                } else {
                    z
                };
                if !(zn >= noise.min_depth_m && zn <= noise.max_depth_m) {
                    continue;
                }
                *px = (zn * 1000.0).round().clamp(1.0, 65535.0) as u16;
            }
        });
    out
}

fn is_edge(render: &DepthRender, col: usize, row: usize, jump: f64) -> bool {
    let (w, h) = (render.width as usize, render.height as usize);
    let z = render.depth[row * w + col];
    for dr in [-1i64, 0, 1] {
        for dc in [-1i64, 0, 1] {
            let (r, c) = (row as i64 + dr, col as i64 + dc);
            if (dr == 0 && dc == 0) || r < 0 || c < 0 || r >= h as i64 || c >= w as i64 {
                continue;
            }
            let j = r as usize * w + c as usize;
            if render.face[j] == NO_FACE || (render.depth[j] - z).abs() > jump {
                return true;
            }
        }
    }
    false
}

/// How the colour image is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shading {
    /// Object colour (linear 0..1 per channel).
    pub albedo: [f64; 3],
    /// Ambient fraction of the light.
    pub ambient: f64,
    /// Direction the light travels, in the optical frame (unit).
    pub light_in_camera: Vector3<f64>,
    /// Uniform sensor noise, +- this many grey levels (rounded to an integer).
    pub noise_levels: f64,
}

impl Default for Shading {
    fn default() -> Self {
        Shading {
            albedo: [0.85, 0.35, 0.12],
            ambient: 0.25,
            // From above the camera, slightly to the left, forward.
            light_in_camera: Vector3::new(0.3, 0.6, 1.0).normalize(),
            noise_levels: 2.0,
        }
    }
}

/// A textured surface for [`color_image`]: the mesh's look and its
/// vertices in the optical frame (the render's faces index them).
#[derive(Debug, Clone, Copy)]
pub struct Surface<'a> {
    /// Materials and texture coordinates per face.
    pub appearance: &'a Appearance,
    /// The mesh's vertices in the optical frame.
    pub vertices_in_camera: &'a [Point3<f64>],
    /// The mesh's faces.
    pub faces: &'a [[u32; 3]],
}

/// The rgb8 image (rows top to bottom) for a render: the object Lambert-
/// shaded in its albedo, or in its texture's colour with `surface`, over a
/// checker-and-noise texture fixed to the world at infinity (it turns with
/// the camera, `world_from_camera_rotation`, but shows no parallax).
#[allow(clippy::too_many_arguments)]
pub fn color_image(
    render: &DepthRender,
    normals: &[Vector3<f64>],
    intr: &CameraInfo,
    world_from_camera_rotation: &UnitQuaternion<f64>,
    shading: &Shading,
    surface: Option<Surface>,
    seed: u64,
    frame: u64,
) -> Vec<u8> {
    let (w, h) = (render.width as usize, render.height as usize);
    let mut out = vec![0u8; w * h * 3];
    let m = *world_from_camera_rotation.to_rotation_matrix().matrix();
    // Noise: uniform integers in [-levels, levels], read from a table of
    // NOISE_LEN draws at a random offset per band of rows.
    let levels = shading.noise_levels.round().clamp(0.0, 64.0) as i32;
    let span = (2 * levels + 1) as u64;
    let mut table_rng = stream(seed, COLOR_STREAM, u64::MAX);
    let band_bytes = BLOCK * w * 3;
    let table: Vec<i8> = (0..NOISE_LEN + band_bytes)
        .map(|_| (((table_rng.next_u64() >> 32) * span) >> 32) as i8 - levels as i8)
        .collect();
    let to_u8 = |v: f64| ((v * 255.0).clamp(0.0, 255.0) + 0.5) as u8; // round, no libm call
    let bands = h.div_ceil(BLOCK) as u64;
    let object_rows = render.bbox.map(|b| (b[1], b[3], b[0], b[2]));
    out.par_chunks_mut(band_bytes.max(1))
        .enumerate()
        .for_each(|(band, lines)| {
            let mut rng = stream(seed, COLOR_STREAM, frame.wrapping_mul(bands) + band as u64);
            let r0 = band * BLOCK;
            let rows = lines.len() / (w * 3);
            background_band(&m, intr, r0, &|c| c.map(to_u8), lines);
            if let Some((top, bottom, left, right)) = object_rows {
                for row in r0.max(top)..(r0 + rows).min(bottom + 1) {
                    for col in left..=right {
                        let f = render.face[row * w + col];
                        if f == NO_FACE {
                            continue;
                        }
                        let ray = intr.ray(col as f64, row as f64);
                        let mut n = normals[f as usize];
                        if n.dot(&ray) > 0.0 {
                            n = -n; // the side facing the camera
                        }
                        let lambert = (-n.dot(&shading.light_in_camera)).max(0.0);
                        let k = shading.ambient + (1.0 - shading.ambient) * lambert;
                        let at = ((row - r0) * w + col) * 3;
                        let albedo = match &surface {
                            Some(s) => crate::camera::render::surface_colour(
                                s.appearance,
                                s.vertices_in_camera,
                                s.faces,
                                f,
                                intr,
                                col as f64,
                                row as f64,
                            )
                            .map(f64::from),
                            None => shading.albedo,
                        };
                        lines[at..at + 3].copy_from_slice(&albedo.map(|a| to_u8(a * k)));
                    }
                }
            }
            let offset = (rng.next_u64() as usize) & NOISE_MASK;
            let len = lines.len();
            for (p, n) in lines.iter_mut().zip(&table[offset..offset + len]) {
                *p = p.saturating_add_signed(*n);
            }
        });
    out
}

/// Length of the colour noise table (a power of two) and its index mask.
const NOISE_LEN: usize = 1 << 14;
const NOISE_MASK: usize = NOISE_LEN - 1;

/// Rows and columns per block of the background and per band of the colour image.
const BLOCK: usize = 8;

/// Background colours (rgb8) into `bg`, whole rows of the image from row
/// `r0`. A cell of the
/// cube at infinity is a convex cone of directions, so a block of pixels
/// whose four corner rays fall in one cell lies in it: such blocks are
/// filled at once, the others pixel by pixel.
fn background_band(
    world_from_camera: &nalgebra::Matrix3<f64>,
    intr: &CameraInfo,
    r0: usize,
    quantise: &dyn Fn([f64; 3]) -> [u8; 3],
    bg: &mut [u8],
) {
    let w = intr.width as usize;
    let rows = bg.len() / (w * 3).max(1);
    if rows == 0 {
        return;
    }
    let du = world_from_camera * Vector3::new(1.0 / intr.fx, 0.0, 0.0);
    let dir = |u: usize, v: usize| world_from_camera * intr.ray(u as f64, v as f64);
    let r1 = r0 + rows - 1;
    let mut c0 = 0;
    while c0 < w {
        let c1 = (c0 + BLOCK).min(w) - 1;
        let corners =
            [dir(c0, r0), dir(c1, r0), dir(c0, r1), dir(c1, r1)].map(|d| background_cell(&d));
        if corners.iter().all(|c| c.0 == corners[0].0) {
            let rgb = quantise(background_color(corners[0].0, corners[0].1));
            for j in 0..rows {
                for px in bg[(j * w + c0) * 3..(j * w + c1 + 1) * 3].chunks_exact_mut(3) {
                    px.copy_from_slice(&rgb);
                }
            }
        } else {
            for j in 0..rows {
                let d0 = dir(0, r0 + j);
                let mut last = ((u64::MAX, u64::MAX), [0u8; 3]);
                for col in c0..=c1 {
                    let (cell, base) = background_cell(&(d0 + du * col as f64));
                    if cell != last.0 {
                        last = (cell, quantise(background_color(cell, base)));
                    }
                    let at = (j * w + col) * 3;
                    bg[at..at + 3].copy_from_slice(&last.1);
                }
            }
        }
        c0 = c1 + 1;
    }
}

/// floor for |x| < 2^20 without a libm call.
fn floor_small(x: f64) -> i64 {
    (x + 1_048_576.0) as i64 - 1_048_576
}

/// The cube-face cell a world direction `d` falls in, and its checker shade.
fn background_cell(d: &Vector3<f64>) -> ((u64, u64), f64) {
    let a = d.map(f64::abs);
    let (axis, s, t, m) = if a.x >= a.y && a.x >= a.z {
        (0u64, d.y, d.z, d.x)
    } else if a.y >= a.z {
        (1, d.x, d.z, d.y)
    } else {
        (2, d.x, d.y, d.z)
    };
    let face = axis * 2 + (m < 0.0) as u64;
    let k = 8.0 / m.abs();
    let (cs, ct) = (floor_small(s * k), floor_small(t * k));
    let cell = ((cs + 64) as u64) << 8 | (ct + 64) as u64;
    let base = if (cs + ct).rem_euclid(2) == 0 {
        0.62
    } else {
        0.38
    };
    ((face, cell), base)
}

/// The background colour of a cube-face cell at infinity: a checker of
/// 1/8-face cells, each tinted by a hash.
fn background_color(cell: (u64, u64), base: f64) -> [f64; 3] {
    let tint = hash01(cell.0, cell.1);
    let g = base + 0.15 * (tint - 0.5);
    [g * 0.95, g, g * (0.9 + 0.2 * tint)]
}
