//! Labelled images for training and scoring detectors (`aerograsp
//! sim-dataset`): each image shows one of the given meshes, with others
//! around it, rendered by the exact z-buffer of [`super::render`] at random
//! poses, over a random background, under random lighting, through a
//! randomised camera; its labels are the boxes of the pixels that see each
//! labelled object.
//!
//! Per image `index` (every draw from `rng::stream(seed, DATASET_STREAM,
//! index)`, so the bytes depend on the seed only, not on threads):
//! - the main object of class `index % meshes` (classes stay balanced): its
//!   bounding-box centre at depth `z` uniform in [`DatasetConfig::distance_m`]
//!   (0.4-2.5 m) with a uniformly random rotation, on the ray of a uniform
//!   pixel kept far enough from the border for the object to fit (redrawn up
//!   to [`POSE_TRIES`] times until it touches no border), or, with chance
//!   [`Randomize::truncation`], of any pixel (it may be cut by the border);
//! - up to [`Randomize::max_extras`] more objects, drawn from the other
//!   classes and the distractors, anywhere in the image or, with chance
//!   [`Randomize::occlusion`], over the main object's box and nearer;
//! - a background: a solid colour, a linear gradient, value noise (random
//!   colours on a grid of 8-64 px cells, bilinearly blended) or a crop of
//!   one of the objects' textures, with random rectangles and discs on half;
//! - each surface's colour from its texture (perspective-correct texture
//!   coordinates, `mesh::appearance`), or a random uniform albedo for a mesh
//!   without one; Lambert shading with an ambient fraction (0.1-0.5), gain
//!   (0.7-1.2) and a light direction in the hemisphere in front of the camera;
//! - the camera: Gaussian blur on half the images, an exposure gain, a
//!   per-channel white balance, Gaussian noise and +-`noise_levels` of
//!   uniform noise per channel.
//!
//! Labels: the box `[c0, r0, c1 + 1, r1 + 1]` of the first and last columns
//! and rows that see an object, in pixels of an image spanning
//! `[0, width] x [0, height]` (COCO's convention), for each object of a
//! class with at least [`MIN_LABEL_PIXELS`] seen and at least
//! [`Randomize::min_visible`] of its own pixels in the image. The exact
//! depth ([`Sample::depth_mm`]) and the instance of every pixel
//! ([`Sample::mask`]) are kept with the image, to check the labels against
//! and for RGB-D work. [`Randomize::NONE`] gives one whole object per image
//! and no camera effects but the uniform noise.
//!
//! Pure except [`write_dataset`], which writes the files through
//! `perception::detector::dataset` (the layout its loader reads).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::camera::Intrinsics;
use super::render::{self, NO_FACE};
use super::rng::{stream, Rng};
use super::SimError;
use crate::mesh::appearance::{Appearance, Texture};
use crate::mesh::Mesh;
use crate::perception::detector::dataset::{self as ds, LabelledImage};
use crate::perception::detector::map::GtBox;

/// Purpose code of the dataset streams.
const DATASET_STREAM: u64 = 4;

/// Poses drawn per image before the last one is kept as it is.
pub const POSE_TRIES: usize = 32;

/// One object of the dataset: a mesh, its look and its name.
#[derive(Debug, Clone)]
pub struct DatasetObject {
    /// The mesh (metres, its own frame).
    pub mesh: Mesh,
    /// Closed and oriented outward (`MeshReport::watertight`): back faces culled.
    pub closed: bool,
    /// Class name (labels, names file, COCO categories); the file stem of a distractor.
    pub name: String,
    /// Its texture and materials (OBJ + MTL); `None`: a random uniform
    /// colour per image.
    pub appearance: Option<Appearance>,
}

/// Domain randomisation beyond pose, background and lighting.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Randomize {
    /// Up to this many more objects per image (uniform 0..=n), drawn from
    /// the other classes (labelled) and the distractors (not labelled).
    pub max_extras: usize,
    /// Chance that an extra object is put between the camera and the main
    /// object, over its box (partial occlusion).
    pub occlusion: f64,
    /// Chance that the main object is placed anywhere in the image, so it
    /// may be cut by the border (truncation); otherwise it is kept whole in view.
    pub truncation: f64,
    /// Largest Gaussian blur (sigma, pixels), applied to half the images.
    pub blur_px: f64,
    /// Range of the exposure gain.
    pub exposure: (f64, f64),
    /// Largest sigma of Gaussian sensor noise (grey levels), with a per-channel white balance.
    pub noise_sigma: f64,
    /// An object is labelled when at least this fraction of its own pixels
    /// in the image is seen (and [`MIN_LABEL_PIXELS`]).
    pub min_visible: f64,
}

/// Fewest seen pixels of a labelled object.
pub const MIN_LABEL_PIXELS: usize = 40;

impl Randomize {
    /// One whole object per image, in view; no blur, exposure or Gaussian noise.
    pub const NONE: Randomize = Randomize {
        max_extras: 0,
        occlusion: 0.0,
        truncation: 0.0,
        blur_px: 0.0,
        exposure: (1.0, 1.0),
        noise_sigma: 0.0,
        min_visible: 0.0,
    };
    /// For training: up to 3 extra objects, 30 % occluders, 25 % truncated,
    /// blur up to 1.5 px, exposure 0.6-1.4, noise up to 4 levels (a D435's
    /// colour noise in daylight is 1-3 levels), labels from 30 % visible.
    pub const FULL: Randomize = Randomize {
        max_extras: 3,
        occlusion: 0.3,
        truncation: 0.25,
        blur_px: 1.5,
        exposure: (0.6, 1.4),
        noise_sigma: 4.0,
        min_visible: 0.3,
    };
}

/// How the images are made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DatasetConfig {
    /// Images.
    pub count: usize,
    /// Seed of every draw.
    pub seed: u64,
    /// The camera.
    pub intrinsics: Intrinsics,
    /// Range of the object centre's depth (m).
    pub distance_m: (f64, f64),
    /// Uniform sensor noise, +- this many grey levels.
    pub noise_levels: f64,
    /// Faces closer than this (m) are not drawn.
    pub near_m: f64,
    /// Clutter, occlusion, truncation and camera effects.
    pub randomize: Randomize,
}

impl Default for DatasetConfig {
    /// 100 images, seed 0, the D435 colour camera (640x480), 0.4-2.5 m,
    /// +-2 levels of noise, [`Randomize::FULL`].
    fn default() -> Self {
        DatasetConfig {
            count: 100,
            seed: 0,
            intrinsics: Intrinsics::d435(),
            distance_m: (0.4, 2.5),
            noise_levels: 2.0,
            near_m: 0.05,
            randomize: Randomize::FULL,
        }
    }
}

/// One object placed in an image.
#[derive(Debug, Clone, PartialEq)]
pub struct Instance {
    /// Class id, `None` for a distractor.
    pub class_id: Option<usize>,
    /// `camera_from_object`.
    pub camera_from_object: Isometry3<f64>,
    /// `[x1, y1, x2, y2]` of its seen pixels (COCO convention), `None` when none.
    pub bbox: Option<[u32; 4]>,
    /// Pixels that see it in the image.
    pub visible: usize,
    /// Its pixels in the image with nothing in front.
    pub alone: usize,
    /// Written as a label.
    pub labelled: bool,
}

/// One rendered, labelled image.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// rgb8, rows top to bottom.
    pub rgb: Vec<u8>,
    /// Exact depth in millimetres of the pixels that see an object
    /// (rounded, at least 1), 0 elsewhere: no noise, no holes.
    pub depth_mm: Vec<u16>,
    /// Per pixel: 0 for background, `k + 1` where instance `k` is seen.
    pub mask: Vec<u8>,
    /// Every object in the image, the main one (of class `index % classes`) first.
    pub instances: Vec<Instance>,
    /// Pose tries used for the main object.
    pub tries: usize,
}

impl Sample {
    /// The main object.
    pub fn main(&self) -> &Instance {
        &self.instances[0]
    }
}

fn uniform_in(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.uniform()
}

fn random_rotation(rng: &mut Rng) -> UnitQuaternion<f64> {
    loop {
        let q = nalgebra::Quaternion::new(rng.normal(), rng.normal(), rng.normal(), rng.normal());
        if q.norm() > 1e-6 {
            return UnitQuaternion::from_quaternion(q);
        }
    }
}

fn random_color(rng: &mut Rng) -> [f64; 3] {
    [rng.uniform(), rng.uniform(), rng.uniform()]
}

/// A background image (0..1 colours, row-major): one of a solid colour, a
/// linear gradient, value noise, a crop of one of `textures` (photographic
/// structure that is no object), each overlaid, half the time, with up to 8
/// random rectangles and discs.
fn background(rng: &mut Rng, w: usize, h: usize, textures: &[&Texture]) -> Vec<[f64; 3]> {
    let kinds = if textures.is_empty() { 3 } else { 4 };
    let mut out = match rng.next_u64() % kinds {
        0 => vec![random_color(rng); w * h],
        1 => {
            let (a, b) = (random_color(rng), random_color(rng));
            let angle = uniform_in(rng, 0.0, std::f64::consts::TAU);
            let (c, s) = (angle.cos(), angle.sin());
            // Project the corners to find the span of u c + v s.
            let proj = |u: f64, v: f64| u * c + v * s;
            let ends = [
                proj(0.0, 0.0),
                proj(w as f64, 0.0),
                proj(0.0, h as f64),
                proj(w as f64, h as f64),
            ];
            let lo = ends.iter().cloned().fold(f64::INFINITY, f64::min);
            let hi = ends.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
            let mut out = Vec::with_capacity(w * h);
            for v in 0..h {
                for u in 0..w {
                    let t = (proj(u as f64 + 0.5, v as f64 + 0.5) - lo) / (hi - lo).max(1e-9);
                    out.push([0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * t));
                }
            }
            out
        }
        2 => {
            let cell = 8 + (rng.next_u64() % 57) as usize;
            let (gw, gh) = (w / cell + 2, h / cell + 2);
            let grid: Vec<[f64; 3]> = (0..gw * gh).map(|_| random_color(rng)).collect();
            let mut out = Vec::with_capacity(w * h);
            for v in 0..h {
                let fy = v as f64 / cell as f64;
                let (gy, ty) = (fy as usize, fy.fract());
                for u in 0..w {
                    let fx = u as f64 / cell as f64;
                    let (gx, tx) = (fx as usize, fx.fract());
                    let at = |x: usize, y: usize| grid[y * gw + x];
                    let (c00, c10, c01, c11) = (
                        at(gx, gy),
                        at(gx + 1, gy),
                        at(gx, gy + 1),
                        at(gx + 1, gy + 1),
                    );
                    out.push([0, 1, 2].map(|k| {
                        let top = c00[k] + (c10[k] - c00[k]) * tx;
                        let bottom = c01[k] + (c11[k] - c01[k]) * tx;
                        top + (bottom - top) * ty
                    }));
                }
            }
            out
        }
        _ => {
            let t = textures[(rng.next_u64() % textures.len() as u64) as usize];
            // A window of 1/8 to 1/2 of the texture, at a random place.
            let span = uniform_in(rng, 0.125, 0.5) as f32;
            let (u0, v0) = (rng.uniform() as f32, rng.uniform() as f32);
            let step = span / w.max(h) as f32;
            let mut out = Vec::with_capacity(w * h);
            for v in 0..h {
                for u in 0..w {
                    let c = t.sample([u0 + u as f32 * step, v0 - v as f32 * step]);
                    out.push(c.map(f64::from));
                }
            }
            out
        }
    };
    if rng.uniform() < 0.5 {
        for _ in 0..(rng.next_u64() % 9) {
            let col = random_color(rng);
            let (cx, cy) = (
                uniform_in(rng, 0.0, w as f64),
                uniform_in(rng, 0.0, h as f64),
            );
            let (rx, ry) = (
                uniform_in(rng, 5.0, w as f64 / 4.0),
                uniform_in(rng, 5.0, h as f64 / 4.0),
            );
            let disc = rng.uniform() < 0.5;
            let (c0, c1) = ((cx - rx).max(0.0) as usize, ((cx + rx) as usize).min(w));
            let (r0, r1) = ((cy - ry).max(0.0) as usize, ((cy + ry) as usize).min(h));
            for v in r0..r1 {
                for u in c0..c1 {
                    let (dx, dy) = ((u as f64 - cx) / rx, (v as f64 - cy) / ry);
                    if !disc || dx * dx + dy * dy <= 1.0 {
                        out[v * w + u] = col;
                    }
                }
            }
        }
    }
    out
}

/// Where an object may be put in the image.
#[derive(Clone, Copy)]
enum Place {
    /// Its projected bounding sphere inside the image.
    Inside,
    /// Its centre anywhere in the image (it may be cut by the border).
    Anywhere,
    /// Its centre on a pixel of this box, nearer than `max_z`.
    Over([u32; 4], f64),
}

/// An object at a random pose, rendered alone.
struct Placed {
    pose: Isometry3<f64>,
    vertices: Vec<Point3<f64>>,
    render: render::DepthRender,
}

fn place(obj: &DatasetObject, cfg: &DatasetConfig, rng: &mut Rng, where_: Place) -> Placed {
    let intr = &cfg.intrinsics;
    let (w, h) = (intr.width as f64, intr.height as f64);
    let (lo, hi) = obj.mesh.aabb();
    let centre = Point3::from((lo.coords + hi.coords) / 2.0);
    let radius = obj.mesh.max_distance_from(&centre);
    let (dlo, dhi) = cfg.distance_m;
    let (z, u, v) = match where_ {
        Place::Inside | Place::Anywhere => {
            let z = uniform_in(rng, dlo, dhi);
            let (mu, mv) = match where_ {
                // Keep the centre's pixel a projected radius (plus 2 px) from the border.
                Place::Inside => {
                    let margin = |f: f64, size: f64| {
                        (f * radius / (z - radius).max(1e-3) + 2.0).min(size / 2.0)
                    };
                    (margin(intr.fx, w), margin(intr.fy, h))
                }
                _ => (0.5, 0.5),
            };
            (
                z,
                uniform_in(rng, mu - 0.5, w - 0.5 - mu),
                uniform_in(rng, mv - 0.5, h - 0.5 - mv),
            )
        }
        Place::Over([x1, y1, x2, y2], max_z) => {
            let z_lo = (cfg.near_m + radius + 0.02).max(dlo.min(max_z) * 0.5);
            let z = uniform_in(rng, z_lo, max_z.max(z_lo));
            (
                z,
                uniform_in(rng, f64::from(x1), f64::from(x2)),
                uniform_in(rng, f64::from(y1), f64::from(y2)),
            )
        }
    };
    let rot = random_rotation(rng);
    let centre_in_camera = intr.unproject(u, v, z);
    // camera_from_object = T(centre_in_camera) * R * T(-centre).
    let pose = Isometry3::from_parts(Translation3::from(centre_in_camera.coords), rot)
        * Translation3::from(-centre.coords);
    let vertices = render::vertices_in_camera(&obj.mesh, &pose);
    let render =
        render::render_depth_vertices(&vertices, &obj.mesh.faces, intr, cfg.near_m, obj.closed);
    Placed {
        pose,
        vertices,
        render,
    }
}

/// Separable Gaussian blur of a row-major colour image.
fn blur(img: &mut [[f64; 3]], w: usize, h: usize, sigma: f64) {
    let r = (3.0 * sigma).ceil() as i64;
    if r < 1 {
        return;
    }
    let k: Vec<f64> = (-r..=r)
        .map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp())
        .collect();
    let s: f64 = k.iter().sum();
    let k: Vec<f64> = k.iter().map(|x| x / s).collect();
    let mut tmp = vec![[0.0; 3]; w * h];
    blur_pass(img, &mut tmp, w, h, &k, r, true);
    blur_pass(&tmp, img, w, h, &k, r, false);
}

/// One 1-D pass of [`blur`] along rows (`horizontal`) or columns, clamping
/// at the border.
fn blur_pass(
    src: &[[f64; 3]],
    dst: &mut [[f64; 3]],
    w: usize,
    h: usize,
    k: &[f64],
    r: i64,
    horizontal: bool,
) {
    for y in 0..h {
        for x in 0..w {
            let mut acc = [0.0; 3];
            for (j, kv) in k.iter().enumerate() {
                let o = j as i64 - r;
                let i = if horizontal {
                    y * w + (x as i64 + o).clamp(0, w as i64 - 1) as usize
                } else {
                    (y as i64 + o).clamp(0, h as i64 - 1) as usize * w + x
                };
                for c in 0..3 {
                    acc[c] += kv * src[i][c];
                }
            }
            dst[y * w + x] = acc;
        }
    }
}

/// Render image `index` of the dataset: the main object of class
/// `index % objects.len()`, then (with [`Randomize::max_extras`]) others
/// from the other classes and `distractors`. `objects` must not be empty.
pub fn render_sample(
    objects: &[DatasetObject],
    distractors: &[DatasetObject],
    cfg: &DatasetConfig,
    index: u64,
) -> Sample {
    let intr = &cfg.intrinsics;
    let rz = &cfg.randomize;
    let (w, h) = (intr.width as usize, intr.height as usize);
    let mut rng = stream(cfg.seed, DATASET_STREAM, index);
    let class_id = (index % objects.len().max(1) as u64) as usize;
    let truncate = rz.truncation > 0.0 && rng.uniform() < rz.truncation;
    let mut tries = 0;
    let main = loop {
        tries += 1;
        let p = place(
            &objects[class_id],
            cfg,
            &mut rng,
            if truncate {
                Place::Anywhere
            } else {
                Place::Inside
            },
        );
        let ok = if truncate {
            p.render.covered() >= 4 * MIN_LABEL_PIXELS
        } else {
            p.render
                .bbox
                .is_some_and(|[c0, r0, c1, r1]| c0 > 0 && r0 > 0 && c1 + 1 < w && r1 + 1 < h)
        };
        if ok || tries >= POSE_TRIES {
            break p;
        }
    };
    let mut placed: Vec<(Option<usize>, &DatasetObject, Placed)> =
        vec![(Some(class_id), &objects[class_id], main)];
    let pool: Vec<(Option<usize>, &DatasetObject)> = (0..objects.len())
        .filter(|&c| c != class_id)
        .map(|c| (Some(c), &objects[c]))
        .chain(distractors.iter().map(|d| (None, d)))
        .collect();
    if rz.max_extras > 0 && !pool.is_empty() {
        let extras = (rng.next_u64() % (rz.max_extras as u64 + 1)) as usize;
        for _ in 0..extras {
            let (class, obj) = pool[(rng.next_u64() % pool.len() as u64) as usize];
            let main_z = placed[0].2.pose.translation.vector.z;
            let over = placed[0]
                .2
                .render
                .bbox
                .filter(|_| rng.uniform() < rz.occlusion);
            let where_ = match over {
                Some([c0, r0, c1, r1]) if main_z - 0.1 > cfg.near_m + 0.1 => Place::Over(
                    [c0 as u32, r0 as u32, c1 as u32 + 1, r1 as u32 + 1],
                    main_z - 0.1,
                ),
                _ => Place::Anywhere,
            };
            let p = place(obj, cfg, &mut rng, where_);
            placed.push((class, obj, p));
        }
    }
    // Lighting, shared by the image.
    let ambient = uniform_in(&mut rng, 0.1, 0.5);
    let gain = uniform_in(&mut rng, 0.7, 1.2);
    let light = loop {
        let d = rng.unit_vector();
        // Light travels away from the camera side: positive z component.
        if d.z > 0.2 {
            break d;
        }
    };
    let albedos: Vec<[f64; 3]> = placed
        .iter()
        .map(|_| [0, 1, 2].map(|_| uniform_in(&mut rng, 0.1, 0.95)))
        .collect();
    let textures: Vec<&Texture> = objects
        .iter()
        .chain(distractors)
        .filter_map(|o| o.appearance.as_ref())
        .flat_map(|a| a.materials.iter().filter_map(|m| m.texture.as_ref()))
        .collect();
    let bg = background(&mut rng, w, h, &textures);
    let normals: Vec<Vec<Vector3<f64>>> = placed
        .iter()
        .map(|(_, o, p)| render::face_normals_in_camera(&p.vertices, &o.mesh.faces))
        .collect();
    // Composite: the nearest instance per pixel.
    let mut mask = vec![0u8; w * h];
    let mut depth_mm = vec![0u16; w * h];
    let mut img: Vec<[f64; 3]> = bg;
    let mut visible = vec![0usize; placed.len()];
    let mut boxes: Vec<Option<[usize; 4]>> = vec![None; placed.len()];
    for i in 0..w * h {
        let mut best: Option<(usize, f64)> = None;
        for (k, (_, _, p)) in placed.iter().enumerate() {
            let z = p.render.depth[i];
            if p.render.face[i] != NO_FACE && best.is_none_or(|(_, b)| z < b) {
                best = Some((k, z));
            }
        }
        let Some((k, z)) = best else { continue };
        let (_, obj, p) = &placed[k];
        let f = p.render.face[i];
        let (col, row) = ((i % w) as f64, (i / w) as f64);
        let ray: Vector3<f64> = intr.ray(col, row);
        let mut n = normals[k][f as usize];
        if n.dot(&ray) > 0.0 {
            n = -n;
        }
        let shade = gain * (ambient + (1.0 - ambient) * (-n.dot(&light)).max(0.0));
        let surface = match &obj.appearance {
            Some(a) => render::surface_colour(a, &p.vertices, &obj.mesh.faces, f, intr, col, row)
                .map(f64::from),
            None => albedos[k],
        };
        img[i] = surface.map(|a| a * shade);
        mask[i] = (k + 1).min(255) as u8;
        depth_mm[i] = (z * 1000.0).round().clamp(1.0, 65535.0) as u16;
        visible[k] += 1;
        let (c, r) = (i % w, i / w);
        boxes[k] = Some(match boxes[k] {
            None => [c, r, c, r],
            Some([c0, r0, c1, r1]) => [c0.min(c), r0.min(r), c1.max(c), r1.max(r)],
        });
    }
    // The camera: blur, exposure, white balance, noise.
    if rz.blur_px > 0.0 && rng.uniform() < 0.5 {
        let sigma = uniform_in(&mut rng, 0.3, rz.blur_px.max(0.3));
        blur(&mut img, w, h, sigma);
    }
    let exposure = uniform_in(&mut rng, rz.exposure.0, rz.exposure.1);
    let balance = if rz.noise_sigma > 0.0 {
        [0, 1, 2].map(|_| uniform_in(&mut rng, 0.9, 1.1))
    } else {
        [1.0; 3]
    };
    let sigma = uniform_in(&mut rng, 0.0, rz.noise_sigma);
    let levels = cfg.noise_levels.round().clamp(0.0, 64.0) as i64;
    let mut rgb = Vec::with_capacity(w * h * 3);
    for px in &img {
        for (ch, c) in px.iter().enumerate() {
            let mut noise = if levels > 0 {
                ((rng.next_u64() % (2 * levels as u64 + 1)) as i64 - levels) as f64
            } else {
                0.0
            };
            if sigma > 0.0 {
                noise += sigma * rng.normal();
            }
            let v = (c * exposure * balance[ch]).clamp(0.0, 1.0) * 255.0 + noise;
            rgb.push(v.round().clamp(0.0, 255.0) as u8);
        }
    }
    let instances: Vec<Instance> = placed
        .iter()
        .enumerate()
        .map(|(k, (class, _, p))| {
            let alone = p.render.covered();
            let bbox = boxes[k]
                .map(|[c0, r0, c1, r1]| [c0 as u32, r0 as u32, c1 as u32 + 1, r1 as u32 + 1]);
            let seen = visible[k];
            Instance {
                class_id: *class,
                camera_from_object: p.pose,
                bbox,
                visible: seen,
                alone,
                labelled: class.is_some()
                    && bbox.is_some()
                    && (k == 0 && rz.max_extras == 0 && !truncate
                        || seen >= MIN_LABEL_PIXELS
                            && seen as f64 >= rz.min_visible * alone as f64),
            }
        })
        .collect();
    Sample {
        rgb,
        depth_mm,
        mask,
        instances,
        tries,
    }
}

/// Which label files to write.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LabelFormats {
    /// `labels/<stem>.txt` only.
    Yolo,
    /// `annotations.json` only.
    Coco,
    /// Both.
    Both,
}

/// Image file encoding.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ImageEncoding {
    /// Lossless PNG.
    Png,
    /// JPEG at quality 95.
    Jpeg,
}

/// What [`write_dataset`] wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetSummary {
    /// Images written.
    pub images: usize,
    /// Labelled boxes (images whose object was seen).
    pub boxes: usize,
    /// Images where no pose try put the whole object in view.
    pub clipped: usize,
    /// Images per class.
    pub per_class: Vec<usize>,
}

/// Images rendered (in parallel) before they are written.
const BATCH: usize = 16;

/// Render `cfg.count` images and write, under `dir` (created; must be empty
/// or absent): `images/<n>.png|jpg`, `depth/<n>.png` (16-bit, millimetres,
/// 0 = background: [`Sample::depth_mm`]), `labels/<n>.txt` (YOLO) and/or
/// `annotations.json` (COCO), `names.txt`, `data.yaml` (ultralytics) and
/// `masks/<n>.png` (8-bit: 0 = background, `k` = the `k`-th instance),
/// `poses.csv` (`file,class,tx,ty,tz,qx,qy,qz,qw,instance,labelled,
/// visible_px,alone_px`: one row per instance, `camera_from_object`, class
/// -1 for a distractor).
/// `progress(done, total)` after each batch.
pub fn write_dataset(
    objects: &[DatasetObject],
    distractors: &[DatasetObject],
    cfg: &DatasetConfig,
    dir: &Path,
    labels: LabelFormats,
    encoding: ImageEncoding,
    progress: &dyn Fn(usize, usize),
) -> Result<DatasetSummary, SimError> {
    if objects.is_empty() {
        return Err(SimError::Config(
            "no mesh given: at least one --mesh".into(),
        ));
    }
    if cfg.count == 0 {
        return Err(SimError::Config("--count 0: at least one image".into()));
    }
    let (dlo, dhi) = cfg.distance_m;
    if !(dlo.is_finite() && dhi.is_finite() && dlo > cfg.near_m && dhi >= dlo) {
        return Err(SimError::Config(format!(
            "distance range {dlo}-{dhi} m must be finite, increasing and beyond {} m",
            cfg.near_m
        )));
    }
    if let Ok(mut rd) = std::fs::read_dir(dir) {
        if rd.next().is_some() {
            return Err(SimError::Config(format!(
                "{}: the folder exists and is not empty; remove it or choose another --out",
                dir.display()
            )));
        }
    } else if dir.exists() {
        return Err(SimError::Config(format!(
            "{}: exists and is not a folder",
            dir.display()
        )));
    }
    // Everything is written into a staging folder beside `dir` and renamed
    // onto it at the end: a full disk or a kill leaves no half dataset at
    // `dir` (the staging folder is removed when this returns an error).
    let final_dir = dir;
    let parent = dir
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let io = |source: std::io::Error| {
        SimError::Dataset(crate::perception::detector::DetectorError::Io {
            path: final_dir.to_path_buf(),
            source,
        })
    };
    // Locked while written; a killed run's folder is removed by the next.
    let (staging, lock) = crate::fs::temp_dir_beside(dir).map_err(io)?;
    let dir = staging.path();
    let names: Vec<String> = objects.iter().map(|o| o.name.clone()).collect();
    let digits = (cfg.count.saturating_sub(1)).to_string().len().max(6);
    let ext = match encoding {
        ImageEncoding::Png => "png",
        ImageEncoding::Jpeg => "jpg",
    };
    let (w, h) = (cfg.intrinsics.width, cfg.intrinsics.height);
    let mut listed: Vec<LabelledImage> = Vec::with_capacity(cfg.count);
    let mut poses =
        String::from("file,class,tx,ty,tz,qx,qy,qz,qw,instance,labelled,visible_px,alone_px\n");
    let mut summary = DatasetSummary {
        images: 0,
        boxes: 0,
        clipped: 0,
        per_class: vec![0; objects.len()],
    };
    let path =
        |sub: &str, stem: &str, e: &str| -> PathBuf { dir.join(sub).join(format!("{stem}.{e}")) };
    for start in (0..cfg.count).step_by(BATCH) {
        let end = (start + BATCH).min(cfg.count);
        let batch: Vec<(Sample, Encoded)> = (start..end)
            .into_par_iter()
            .map(|i| {
                let s = render_sample(objects, distractors, cfg, i as u64);
                let files = encode(&s, w, h, encoding)
                    .map_err(|e| SimError::Config(format!("image {i}: cannot encode: {e}")))?;
                Ok((s, files))
            })
            .collect::<Result<_, SimError>>()?;
        for (k, (s, Encoded { img, depth, mask })) in batch.into_iter().enumerate() {
            let i = start + k;
            let stem = format!("{i:0digits$}");
            let file_name = format!("{stem}.{ext}");
            ds::write_file(&path("images", &stem, ext), &img)?;
            ds::write_file(&path("depth", &stem, "png"), &depth)?;
            ds::write_file(&path("masks", &stem, "png"), &mask)?;
            let boxes: Vec<GtBox> = s
                .instances
                .iter()
                .filter(|i| i.labelled)
                .filter_map(|i| {
                    Some(GtBox {
                        class_id: i.class_id?,
                        bbox: i.bbox?.map(|v| v as f32),
                    })
                })
                .collect();
            let inside = s
                .main()
                .bbox
                .is_some_and(|[x1, y1, x2, y2]| x1 > 0 && y1 > 0 && x2 < w && y2 < h);
            summary.clipped += usize::from(!inside);
            summary.boxes += boxes.len();
            for b in &boxes {
                summary.per_class[b.class_id] += 1;
            }
            let im = LabelledImage {
                file_name: file_name.clone(),
                width: w,
                height: h,
                boxes,
            };
            if labels != LabelFormats::Coco {
                ds::write_file(
                    &path("labels", &stem, "txt"),
                    ds::yolo_label_text(&im).as_bytes(),
                )?;
            }
            for (n, inst) in s.instances.iter().enumerate() {
                let t = inst.camera_from_object.translation.vector;
                let q = inst.camera_from_object.rotation.coords;
                let class = inst.class_id.map_or(-1, |c| c as i64);
                poses.push_str(&format!(
                    "{file_name},{class},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{},{},{},{}\n",
                    t.x,
                    t.y,
                    t.z,
                    q.x,
                    q.y,
                    q.z,
                    q.w,
                    n + 1,
                    u8::from(inst.labelled),
                    inst.visible,
                    inst.alone
                ));
            }
            listed.push(im);
            summary.images += 1;
        }
        progress(end, cfg.count);
    }
    if labels != LabelFormats::Yolo {
        ds::write_file(
            &dir.join("annotations.json"),
            ds::coco_json(&listed, &names).as_bytes(),
        )?;
    }
    ds::write_file(&dir.join("names.txt"), ds::names_text(&names).as_bytes())?;
    let mut yaml = String::from(
        "# ultralytics dataset file (sim-dataset)\npath: .\ntrain: images\nval: images\nnames:\n",
    );
    for (i, n) in names.iter().enumerate() {
        yaml.push_str(&format!("  {i}: {n:?}\n"));
    }
    ds::write_file(&dir.join("data.yaml"), yaml.as_bytes())?;
    ds::write_file(&dir.join("poses.csv"), poses.as_bytes())?;
    // An empty `final_dir` is replaced by the rename; a non-empty one was
    // refused above.
    drop(lock);
    let staged = staging.keep();
    if let Err(e) = std::fs::rename(&staged, final_dir) {
        let _ = std::fs::remove_dir_all(&staged);
        return Err(io(e));
    }
    if let Ok(d) = std::fs::File::open(parent) {
        let _ = d.sync_all();
    }
    Ok(summary)
}

/// The image, depth and mask files of a sample, encoded in memory.
struct Encoded {
    img: Vec<u8>,
    depth: Vec<u8>,
    mask: Vec<u8>,
}

fn encode(
    s: &Sample,
    w: u32,
    h: u32,
    encoding: ImageEncoding,
) -> Result<Encoded, image::ImageError> {
    use image::ImageEncoder;
    let mut img = Vec::new();
    match encoding {
        ImageEncoding::Png => image::codecs::png::PngEncoder::new(&mut img).write_image(
            &s.rgb,
            w,
            h,
            image::ExtendedColorType::Rgb8,
        )?,
        ImageEncoding::Jpeg => image::codecs::jpeg::JpegEncoder::new_with_quality(&mut img, 95)
            .write_image(&s.rgb, w, h, image::ExtendedColorType::Rgb8)?,
    }
    // `image` takes 16-bit samples in native byte order.
    let depth_ne: Vec<u8> = s.depth_mm.iter().flat_map(|d| d.to_ne_bytes()).collect();
    let mut depth = Vec::new();
    image::codecs::png::PngEncoder::new(&mut depth).write_image(
        &depth_ne,
        w,
        h,
        image::ExtendedColorType::L16,
    )?;
    let mut mask = Vec::new();
    image::codecs::png::PngEncoder::new(&mut mask).write_image(
        &s.mask,
        w,
        h,
        image::ExtendedColorType::L8,
    )?;
    Ok(Encoded { img, depth, mask })
}
