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
//! Pure except [`write_dataset`] (`write.rs`), which writes the files
//! through `perception::detector::dataset` (the layout its loader reads);
//! backgrounds and blur are in `look.rs`.

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

mod look;
mod write;

pub use write::{write_dataset, DatasetSummary, ImageEncoding, LabelFormats};

use look::{background, blur};

use super::camera::CameraInfo;
use super::render::{self, NO_FACE};
use super::rng::{stream, Rng};
use crate::mesh::appearance::{Appearance, Texture};
use crate::mesh::Mesh;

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
    pub intrinsics: CameraInfo,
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
            intrinsics: CameraInfo::d435(),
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

pub(super) fn uniform_in(rng: &mut Rng, lo: f64, hi: f64) -> f64 {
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
    let centre_in_camera = Point3::from(intr.ray(u, v) * z);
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
    let (main, tries) = place_main(&objects[class_id], cfg, &mut rng, truncate);
    let mut placed: Vec<(Option<usize>, &DatasetObject, Placed)> =
        vec![(Some(class_id), &objects[class_id], main)];
    place_extras(objects, distractors, class_id, cfg, &mut rng, &mut placed);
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
    let lighting = Lighting {
        ambient,
        gain,
        light,
        albedos,
    };
    let textures: Vec<&Texture> = objects
        .iter()
        .chain(distractors)
        .filter_map(|o| o.appearance.as_ref())
        .flat_map(|a| a.materials.iter().filter_map(|m| m.texture.as_ref()))
        .collect();
    let bg = background(&mut rng, w, h, &textures);
    let c = composite(&placed, intr, &lighting, bg);
    let rgb = camera_effects(c.img, w, h, cfg, &mut rng);
    let instances: Vec<Instance> = placed
        .iter()
        .enumerate()
        .map(|(k, (class, _, p))| {
            let alone = p.render.covered();
            let bbox = c.boxes[k]
                .map(|[c0, r0, c1, r1]| [c0 as u32, r0 as u32, c1 as u32 + 1, r1 as u32 + 1]);
            let seen = c.visible[k];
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
        depth_mm: c.depth_mm,
        mask: c.mask,
        instances,
        tries,
    }
}

/// The sample's own object placed: wholly inside the image, or (a
/// truncated sample) anywhere it shows enough pixels; and the tries it took.
fn place_main(
    obj: &DatasetObject,
    cfg: &DatasetConfig,
    rng: &mut Rng,
    truncate: bool,
) -> (Placed, usize) {
    let (w, h) = (
        cfg.intrinsics.width as usize,
        cfg.intrinsics.height as usize,
    );
    let mut tries = 0;
    loop {
        tries += 1;
        let p = place(
            obj,
            cfg,
            rng,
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
            return (p, tries);
        }
    }
}

/// Up to `max_extras` of the other objects and the distractors, each in
/// front of the sample's object (an occluder, with the occlusion's chance)
/// or anywhere, appended to `placed`.
fn place_extras<'a>(
    objects: &'a [DatasetObject],
    distractors: &'a [DatasetObject],
    class_id: usize,
    cfg: &DatasetConfig,
    rng: &mut Rng,
    placed: &mut Vec<(Option<usize>, &'a DatasetObject, Placed)>,
) {
    let rz = &cfg.randomize;
    let pool: Vec<(Option<usize>, &DatasetObject)> = (0..objects.len())
        .filter(|&c| c != class_id)
        .map(|c| (Some(c), &objects[c]))
        .chain(distractors.iter().map(|d| (None, d)))
        .collect();
    if rz.max_extras == 0 || pool.is_empty() {
        return;
    }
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
        let p = place(obj, cfg, rng, where_);
        placed.push((class, obj, p));
    }
}

/// The image's light: ambient share, gain, direction, and each placed
/// object's albedo where it has no texture.
struct Lighting {
    ambient: f64,
    gain: f64,
    light: Vector3<f64>,
    albedos: Vec<[f64; 3]>,
}

/// The placed objects composited over the background: the shaded colour,
/// the instance mask, the depth, and each instance's visible pixels and box.
struct Composite {
    img: Vec<[f64; 3]>,
    mask: Vec<u8>,
    depth_mm: Vec<u16>,
    visible: Vec<usize>,
    boxes: Vec<Option<[usize; 4]>>,
}

/// The nearest instance per pixel, shaded, over `bg`.
fn composite(
    placed: &[(Option<usize>, &DatasetObject, Placed)],
    intr: &CameraInfo,
    lighting: &Lighting,
    bg: Vec<[f64; 3]>,
) -> Composite {
    let (w, h) = (intr.width as usize, intr.height as usize);
    let Lighting {
        ambient,
        gain,
        light,
        albedos,
    } = lighting;
    let (ambient, gain) = (*ambient, *gain);
    let normals: Vec<Vec<Vector3<f64>>> = placed
        .iter()
        .map(|(_, o, p)| render::face_normals_in_camera(&p.vertices, &o.mesh.faces))
        .collect();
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
        let shade = gain * (ambient + (1.0 - ambient) * (-n.dot(light)).max(0.0));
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
    Composite {
        img,
        mask,
        depth_mm,
        visible,
        boxes,
    }
}

/// The camera's effects on the composite `img`: blur, exposure, white
/// balance and noise; as RGB8.
fn camera_effects(
    mut img: Vec<[f64; 3]>,
    w: usize,
    h: usize,
    cfg: &DatasetConfig,
    rng: &mut Rng,
) -> Vec<u8> {
    let rz = &cfg.randomize;
    if rz.blur_px > 0.0 && rng.uniform() < 0.5 {
        let sigma = uniform_in(rng, 0.3, rz.blur_px.max(0.3));
        blur(&mut img, w, h, sigma);
    }
    let exposure = uniform_in(rng, rz.exposure.0, rz.exposure.1);
    let balance = if rz.noise_sigma > 0.0 {
        [0, 1, 2].map(|_| uniform_in(rng, 0.9, 1.1))
    } else {
        [1.0; 3]
    };
    let sigma = uniform_in(rng, 0.0, rz.noise_sigma);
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
    rgb
}
