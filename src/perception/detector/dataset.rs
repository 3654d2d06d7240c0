//! Labelled image datasets for `detect-bench`: a folder of JPEG/PNG images
//! (`DIR/images/` or `DIR/`) with YOLO txt labels (`DIR/labels/<stem>.txt`
//! or `<stem>.txt` beside the image: `class cx cy w h`, fractions of the
//! image) or one COCO JSON file (`DIR/annotations.json`, or the one `*.json`
//! in DIR with `images` and `annotations`). Reads files; knows nothing of
//! models beyond mapping COCO category names to class ids.
//!
//! The writing side ([`yolo_label_text`], [`coco_json`], [`names_text`],
//! [`write_file`]) produces the same layout, for `sim-dataset`
//! (`sim::dataset`): each file is written atomically (temporary file, fsync,
//! rename). COCO category ids are 1-based (`class_id + 1`) and named, so
//! [`load`] maps them back to class ids by name.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::map::GtBox;
use super::DetectorError;

/// Where labels came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum LabelFormat {
    /// No labels: timing only.
    None,
    /// YOLO txt files.
    Yolo,
    /// A COCO JSON file.
    Coco,
}

/// One image and its ground truth.
#[derive(Debug, Clone)]
pub struct Sample {
    /// The image file.
    pub image: PathBuf,
    /// Ground-truth boxes (empty when unlabelled).
    pub boxes: Vec<GtBox>,
}

/// A dataset: images in a fixed (sorted) order.
#[derive(Debug, Clone)]
pub struct Dataset {
    /// The samples.
    pub samples: Vec<Sample>,
    /// The label format found.
    pub labels: LabelFormat,
}

fn dataset_err(path: &Path, problem: impl Into<String>) -> DetectorError {
    DetectorError::Dataset {
        path: path.to_path_buf(),
        problem: problem.into(),
    }
}

fn is_image(p: &Path) -> bool {
    matches!(
        p.extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase)
            .as_deref(),
        Some("jpg" | "jpeg" | "png")
    )
}

fn list(dir: &Path) -> Result<Vec<PathBuf>, DetectorError> {
    let rd = std::fs::read_dir(dir).map_err(|source| DetectorError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut v: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    v.sort();
    Ok(v)
}

#[derive(Deserialize)]
struct CocoFile {
    images: Vec<CocoImage>,
    annotations: Vec<CocoAnn>,
    #[serde(default)]
    categories: Vec<CocoCat>,
}
#[derive(Deserialize)]
struct CocoImage {
    id: u64,
    file_name: String,
}
#[derive(Deserialize)]
struct CocoAnn {
    image_id: u64,
    category_id: u64,
    bbox: [f32; 4],
}
#[derive(Deserialize)]
struct CocoCat {
    id: u64,
    name: String,
}

/// Load `dir`. `class_names` maps COCO category names to class ids (a
/// category whose name is not among them keeps its id as the class id).
pub fn load(dir: &Path, class_names: &[String]) -> Result<Dataset, DetectorError> {
    if !dir.is_dir() {
        return Err(dataset_err(dir, "not a folder"));
    }
    let entries = list(dir)?;
    let coco = {
        let a = dir.join("annotations.json");
        if a.is_file() {
            Some(a)
        } else {
            entries
                .iter()
                .find(|p| p.extension().is_some_and(|e| e == "json"))
                .cloned()
        }
    };
    if let Some(c) = coco {
        return load_coco(dir, &c, class_names);
    }
    let img_dir = if dir.join("images").is_dir() {
        dir.join("images")
    } else {
        dir.to_path_buf()
    };
    let images: Vec<PathBuf> = list(&img_dir)?
        .into_iter()
        .filter(|p| is_image(p))
        .collect();
    if images.is_empty() {
        return Err(dataset_err(
            dir,
            "no .jpg/.jpeg/.png images (looked in DIR/images and DIR)",
        ));
    }
    let mut any = false;
    let mut samples = Vec::with_capacity(images.len());
    for image in images {
        let stem = image
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let cands = [
            dir.join("labels").join(format!("{stem}.txt")),
            image.with_extension("txt"),
        ];
        let mut boxes = Vec::new();
        if let Some(lbl) = cands.iter().find(|p| p.is_file()) {
            any = true;
            boxes = read_yolo(lbl, &image)?;
        }
        samples.push(Sample { image, boxes });
    }
    Ok(Dataset {
        samples,
        labels: if any {
            LabelFormat::Yolo
        } else {
            LabelFormat::None
        },
    })
}

/// YOLO txt: `class cx cy w h` per line, fractions of the image size.
fn read_yolo(lbl: &Path, image: &Path) -> Result<Vec<GtBox>, DetectorError> {
    let text = std::fs::read_to_string(lbl).map_err(|source| DetectorError::Io {
        path: lbl.to_path_buf(),
        source,
    })?;
    let (w, h) = image::image_dimensions(image).map_err(|e| DetectorError::Image {
        path: image.to_path_buf(),
        problem: e.to_string(),
    })?;
    let (w, h) = (w as f32, h as f32);
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.is_empty() {
            continue;
        }
        let bad = || dataset_err(lbl, format!("line {}: expected `class cx cy w h`", i + 1));
        if f.len() < 5 {
            return Err(bad());
        }
        let class_id: usize = f[0].parse().map_err(|_| bad())?;
        let v: Vec<f32> = f[1..5]
            .iter()
            .map(|s| s.parse::<f32>())
            .collect::<Result<_, _>>()
            .map_err(|_| bad())?;
        let (cx, cy, bw, bh) = (v[0] * w, v[1] * h, v[2] * w, v[3] * h);
        out.push(GtBox {
            class_id,
            bbox: [cx - bw / 2.0, cy - bh / 2.0, cx + bw / 2.0, cy + bh / 2.0],
        });
    }
    Ok(out)
}

fn load_coco(dir: &Path, file: &Path, class_names: &[String]) -> Result<Dataset, DetectorError> {
    let text = std::fs::read_to_string(file).map_err(|source| DetectorError::Io {
        path: file.to_path_buf(),
        source,
    })?;
    let c: CocoFile = serde_json::from_str(&text)
        .map_err(|e| dataset_err(file, format!("not COCO JSON: {e}")))?;
    let by_name: HashMap<&str, usize> = class_names
        .iter()
        .enumerate()
        .map(|(i, n)| (n.as_str(), i))
        .collect();
    let class_of: HashMap<u64, usize> = c
        .categories
        .iter()
        .map(|k| {
            (
                k.id,
                by_name
                    .get(k.name.as_str())
                    .copied()
                    .unwrap_or(k.id as usize),
            )
        })
        .collect();
    let mut images = c.images;
    images.sort_by_key(|i| i.id);
    let index: HashMap<u64, usize> = images
        .iter()
        .enumerate()
        .map(|(i, im)| (im.id, i))
        .collect();
    let img_dir = if dir.join("images").is_dir() {
        dir.join("images")
    } else {
        dir.to_path_buf()
    };
    let mut samples: Vec<Sample> = images
        .iter()
        .map(|im| Sample {
            image: img_dir.join(&im.file_name),
            boxes: Vec::new(),
        })
        .collect();
    for a in c.annotations {
        let i = *index.get(&a.image_id).ok_or_else(|| {
            dataset_err(
                file,
                format!("annotation for unknown image id {}", a.image_id),
            )
        })?;
        let [x, y, w, h] = a.bbox;
        samples[i].boxes.push(GtBox {
            class_id: class_of
                .get(&a.category_id)
                .copied()
                .unwrap_or(a.category_id as usize),
            bbox: [x, y, x + w, y + h],
        });
    }
    Ok(Dataset {
        samples,
        labels: LabelFormat::Coco,
    })
}

/// One image of a dataset being written: its file name (relative to
/// `DIR/images`), size, and boxes (`[x1, y1, x2, y2]` in pixels, the image
/// spanning `[0, width] x [0, height]`).
#[derive(Debug, Clone, PartialEq)]
pub struct LabelledImage {
    /// File name in `DIR/images`.
    pub file_name: String,
    /// Columns.
    pub width: u32,
    /// Rows.
    pub height: u32,
    /// Ground-truth boxes.
    pub boxes: Vec<GtBox>,
}

/// The YOLO txt label of one image: `class cx cy w h` per box, fractions of
/// the image size with 6 decimals.
pub fn yolo_label_text(image: &LabelledImage) -> String {
    let (w, h) = (f64::from(image.width), f64::from(image.height));
    let mut s = String::new();
    for b in &image.boxes {
        let [x1, y1, x2, y2] = b.bbox.map(f64::from);
        s.push_str(&format!(
            "{} {:.6} {:.6} {:.6} {:.6}\n",
            b.class_id,
            (x1 + x2) / 2.0 / w,
            (y1 + y2) / 2.0 / h,
            (x2 - x1) / w,
            (y2 - y1) / h
        ));
    }
    s
}

/// One COCO JSON file for the images (ids 1, 2, ... in order), their boxes
/// (`bbox` `[x, y, w, h]`, `area` w * h, `iscrowd` 0) and the categories
/// (`id` = class id + 1, `name`).
pub fn coco_json(images: &[LabelledImage], class_names: &[String]) -> String {
    let mut anns = Vec::new();
    for (i, im) in images.iter().enumerate() {
        for b in &im.boxes {
            let [x1, y1, x2, y2] = b.bbox.map(f64::from);
            anns.push(serde_json::json!({
                "id": anns.len() + 1,
                "image_id": i + 1,
                "category_id": b.class_id + 1,
                "bbox": [x1, y1, x2 - x1, y2 - y1],
                "area": (x2 - x1) * (y2 - y1),
                "iscrowd": 0,
            }));
        }
    }
    let v = serde_json::json!({
        "images": images.iter().enumerate().map(|(i, im)| serde_json::json!({
            "id": i + 1,
            "file_name": im.file_name,
            "width": im.width,
            "height": im.height,
        })).collect::<Vec<_>>(),
        "annotations": anns,
        "categories": class_names.iter().enumerate().map(|(i, n)| serde_json::json!({
            "id": i + 1,
            "name": n,
        })).collect::<Vec<_>>(),
    });
    let mut s = serde_json::to_string_pretty(&v).unwrap_or_default();
    s.push('\n');
    s
}

/// The names file: one class name per line, line number = class id (the
/// darknet `.names` form, as `coco.names`).
pub fn names_text(class_names: &[String]) -> String {
    class_names.iter().map(|n| format!("{n}\n")).collect()
}

/// Write `bytes` to `path` atomically (temporary file beside it, fsync,
/// rename); the error names the file.
pub fn write_file(path: &Path, bytes: &[u8]) -> Result<(), DetectorError> {
    crate::fs::write_atomic(path, bytes).map_err(|source| DetectorError::Io {
        path: path.to_path_buf(),
        source,
    })
}
