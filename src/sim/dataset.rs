//! Labelled images for training and scoring detectors (`aerograsp
//! sim-dataset`): each image shows one of the given meshes, rendered by the
//! exact z-buffer of [`super::render`] at a random pose, over a random
//! background, under random lighting; its label is the box of the pixels
//! that see the object.
//!
//! Per image `index` (every draw from `rng::stream(seed, DATASET_STREAM,
//! index)`, so the bytes depend on the seed only, not on threads):
//! - class `index % meshes` (classes stay balanced);
//! - the object's bounding-box centre at depth `z` uniform in
//!   [`DatasetConfig::distance_m`] (0.4-2.5 m), on the ray of a uniform
//!   pixel kept far enough from the border for the object to fit, with a
//!   uniformly random rotation; redrawn (up to [`POSE_TRIES`] times) until
//!   the object is seen and touches no image border;
//! - a background: a solid colour, a linear gradient between two colours at
//!   a random angle, or value noise (random colours on a grid of 8-64 px
//!   cells, bilinearly blended), one third each;
//! - Lambert shading with a random albedo, ambient fraction (0.1-0.5), gain
//!   (0.7-1.2) and light direction (in the hemisphere in front of the
//!   camera), then +-`noise_levels` of uniform sensor noise per channel.
//!
//! Labels: the box `[c0, r0, c1 + 1, r1 + 1]` of the first and last columns
//! and rows that see the object, in pixels of an image spanning
//! `[0, width] x [0, height]` (COCO's convention). The exact depth of those
//! pixels is kept with the image ([`Sample::depth_mm`]): a coverage mask to
//! check the labels against, and depth for RGB-D work.
//!
//! Pure except [`write_dataset`], which writes the files through
//! `perception::detector::dataset` (the layout its loader reads).

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use super::camera::Intrinsics;
use super::render::{self, NO_FACE};
use super::rng::{stream, Rng};
use super::{sensor, SimError};
use crate::mesh::Mesh;
use crate::perception::detector::dataset::{self as ds, LabelledImage};
use crate::perception::detector::map::GtBox;

/// Purpose code of the dataset streams.
const DATASET_STREAM: u64 = 4;

/// Poses drawn per image before the last one is kept as it is.
pub const POSE_TRIES: usize = 32;

/// One class of the dataset: a mesh and its name.
#[derive(Debug, Clone)]
pub struct DatasetObject {
    /// The mesh (metres, its own frame).
    pub mesh: Mesh,
    /// Closed and oriented outward (`MeshReport::watertight`): back faces culled.
    pub closed: bool,
    /// Class name (labels, names file, COCO categories).
    pub name: String,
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
}

impl Default for DatasetConfig {
    /// 100 images, seed 0, the D435 colour camera (640x480), 0.4-2.5 m,
    /// +-2 levels of noise.
    fn default() -> Self {
        DatasetConfig {
            count: 100,
            seed: 0,
            intrinsics: Intrinsics::d435(),
            distance_m: (0.4, 2.5),
            noise_levels: 2.0,
            near_m: 0.05,
        }
    }
}

/// One rendered, labelled image.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    /// Class id (index into the objects).
    pub class_id: usize,
    /// `camera_from_object` (the mesh frame in the optical frame).
    pub camera_from_object: Isometry3<f64>,
    /// rgb8, rows top to bottom.
    pub rgb: Vec<u8>,
    /// Exact depth in millimetres of the pixels that see the object
    /// (rounded, at least 1), 0 elsewhere: no noise, no holes.
    pub depth_mm: Vec<u16>,
    /// `[x1, y1, x2, y2]` of the object's pixels (see the module doc);
    /// `None` when no pixel sees it (only if every pose try failed).
    pub bbox: Option<[u32; 4]>,
    /// Pose tries used.
    pub tries: usize,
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

/// A background image (linear 0..1 colours, row-major).
fn background(rng: &mut Rng, w: usize, h: usize) -> Vec<[f64; 3]> {
    match rng.next_u64() % 3 {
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
        _ => {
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
    }
}

/// Render image `index` of the dataset. `objects` must not be empty.
pub fn render_sample(objects: &[DatasetObject], cfg: &DatasetConfig, index: u64) -> Sample {
    let intr = &cfg.intrinsics;
    let (w, h) = (intr.width as usize, intr.height as usize);
    let mut rng = stream(cfg.seed, DATASET_STREAM, index);
    let class_id = (index % objects.len().max(1) as u64) as usize;
    let obj = &objects[class_id];
    let (lo, hi) = obj.mesh.aabb();
    let centre = Point3::from((lo.coords + hi.coords) / 2.0);
    let radius = obj.mesh.max_distance_from(&centre);
    let mut tries = 0;
    let (pose, r) = loop {
        tries += 1;
        let z = uniform_in(&mut rng, cfg.distance_m.0, cfg.distance_m.1);
        // Keep the centre's pixel a projected radius (plus 2 px) from the border.
        let margin =
            |f: f64, size: f64| (f * radius / (z - radius).max(1e-3) + 2.0).min(size / 2.0);
        let (mu, mv) = (margin(intr.fx, w as f64), margin(intr.fy, h as f64));
        let u = uniform_in(&mut rng, mu - 0.5, w as f64 - 0.5 - mu);
        let v = uniform_in(&mut rng, mv - 0.5, h as f64 - 0.5 - mv);
        let rot = random_rotation(&mut rng);
        let centre_in_camera = intr.unproject(u, v, z);
        // camera_from_object = T(centre_in_camera) * R * T(-centre).
        let pose = Isometry3::from_parts(Translation3::from(centre_in_camera.coords), rot)
            * Translation3::from(-centre.coords);
        let r = render::render_depth_vertices(
            &render::vertices_in_camera(&obj.mesh, &pose),
            &obj.mesh.faces,
            intr,
            cfg.near_m,
            obj.closed,
        );
        let inside = r
            .bbox
            .is_some_and(|[c0, r0, c1, r1]| c0 > 0 && r0 > 0 && c1 + 1 < w && r1 + 1 < h);
        if inside || tries >= POSE_TRIES {
            break (pose, r);
        }
    };
    // Lighting.
    let albedo = [0, 1, 2].map(|_| uniform_in(&mut rng, 0.1, 0.95));
    let ambient = uniform_in(&mut rng, 0.1, 0.5);
    let gain = uniform_in(&mut rng, 0.7, 1.2);
    let light = loop {
        let d = rng.unit_vector();
        // Light travels away from the camera side: positive z component.
        if d.z > 0.2 {
            break d;
        }
    };
    let bg = background(&mut rng, w, h);
    let vertices = render::vertices_in_camera(&obj.mesh, &pose);
    let normals = sensor::face_normals_in_camera(&vertices, &obj.mesh.faces);
    let levels = cfg.noise_levels.round().clamp(0.0, 64.0) as i64;
    let mut rgb = Vec::with_capacity(w * h * 3);
    let mut depth_mm = vec![0u16; w * h];
    for i in 0..w * h {
        let f = r.face[i];
        let c = if f == NO_FACE {
            bg[i]
        } else {
            let ray: Vector3<f64> = intr.ray((i % w) as f64, (i / w) as f64);
            let mut n = normals[f as usize];
            if n.dot(&ray) > 0.0 {
                n = -n;
            }
            let k = gain * (ambient + (1.0 - ambient) * (-n.dot(&light)).max(0.0));
            depth_mm[i] = (r.depth[i] * 1000.0).round().clamp(1.0, 65535.0) as u16;
            albedo.map(|a| a * k)
        };
        for ch in c {
            let noise = if levels > 0 {
                (rng.next_u64() % (2 * levels as u64 + 1)) as i64 - levels
            } else {
                0
            };
            let v = (ch.clamp(0.0, 1.0) * 255.0).round() as i64 + noise;
            rgb.push(v.clamp(0, 255) as u8);
        }
    }
    Sample {
        class_id,
        camera_from_object: pose,
        rgb,
        depth_mm,
        bbox: r
            .bbox
            .map(|[c0, r0, c1, r1]| [c0 as u32, r0 as u32, c1 as u32 + 1, r1 as u32 + 1]),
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
/// `poses.csv` (`file,class,tx,ty,tz,qx,qy,qz,qw`: `camera_from_object`).
/// `progress(done, total)` after each batch.
pub fn write_dataset(
    objects: &[DatasetObject],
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
    let mut poses = String::from("file,class,tx,ty,tz,qx,qy,qz,qw\n");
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
        let batch: Vec<(Sample, Vec<u8>, Vec<u8>)> = (start..end)
            .into_par_iter()
            .map(|i| {
                let s = render_sample(objects, cfg, i as u64);
                let (img, depth) = encode(&s, w, h, encoding)
                    .map_err(|e| SimError::Config(format!("image {i}: cannot encode: {e}")))?;
                Ok((s, img, depth))
            })
            .collect::<Result<_, SimError>>()?;
        for (k, (s, img, depth)) in batch.into_iter().enumerate() {
            let i = start + k;
            let stem = format!("{i:0digits$}");
            let file_name = format!("{stem}.{ext}");
            ds::write_file(&path("images", &stem, ext), &img)?;
            ds::write_file(&path("depth", &stem, "png"), &depth)?;
            let boxes: Vec<GtBox> = s
                .bbox
                .map(|b| GtBox {
                    class_id: s.class_id,
                    bbox: b.map(|v| v as f32),
                })
                .into_iter()
                .collect();
            let inside = s
                .bbox
                .is_some_and(|[x1, y1, x2, y2]| x1 > 0 && y1 > 0 && x2 < w && y2 < h);
            summary.clipped += usize::from(!inside);
            summary.boxes += boxes.len();
            summary.per_class[s.class_id] += 1;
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
            let t = s.camera_from_object.translation.vector;
            let q = s.camera_from_object.rotation.coords;
            poses.push_str(&format!(
                "{file_name},{},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9},{:.9}\n",
                s.class_id, t.x, t.y, t.z, q.x, q.y, q.z, q.w
            ));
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

/// The image and depth files of a sample, encoded in memory.
fn encode(
    s: &Sample,
    w: u32,
    h: u32,
    encoding: ImageEncoding,
) -> Result<(Vec<u8>, Vec<u8>), image::ImageError> {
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
    Ok((img, depth))
}
