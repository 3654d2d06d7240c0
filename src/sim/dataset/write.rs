//! Writing a dataset folder (`write_dataset`): images, depth, masks,
//! labels, names and poses, through `perception::detector::dataset` (each
//! file atomic, the folder staged and renamed into place). Rendering is
//! `super::render_sample`'s.

use std::path::{Path, PathBuf};

use rayon::prelude::*;

use super::{render_sample, DatasetConfig, DatasetObject, Sample};
use crate::perception::detector::dataset::{self as ds, LabelledImage};
use crate::perception::detector::map::GtBox;
use crate::sim::SimError;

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
    check_request(objects, cfg, dir)?;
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
    let out = Staged {
        dir,
        digits,
        ext,
        labels,
        size: (w, h),
    };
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
        for (k, (s, files)) in batch.into_iter().enumerate() {
            let i = start + k;
            let im = write_image(&out, i, &s, &files, &mut summary, &mut poses)?;
            listed.push(im);
            summary.images += 1;
        }
        progress(end, cfg.count);
    }
    write_index(dir, labels, &listed, &names, &poses)?;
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

/// The request checked before anything is written: objects, a count, a
/// distance range beyond the near plane, and `dir` absent or empty.
fn check_request(
    objects: &[DatasetObject],
    cfg: &DatasetConfig,
    dir: &Path,
) -> Result<(), SimError> {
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
    Ok(())
}

/// Where and how the images are written: the staging folder, the digits
/// of a file's number, the image extension, the label formats and the
/// image size.
struct Staged<'a> {
    dir: &'a Path,
    digits: usize,
    ext: &'a str,
    labels: LabelFormats,
    size: (u32, u32),
}

/// Image `i`'s files (`files`, encoded from `s`) and YOLO label in the
/// staging folder, its rows appended to `poses`, counted in `summary`; its
/// COCO entry.
fn write_image(
    out: &Staged<'_>,
    i: usize,
    s: &Sample,
    files: &Encoded,
    summary: &mut DatasetSummary,
    poses: &mut String,
) -> Result<LabelledImage, SimError> {
    let Encoded { img, depth, mask } = files;
    let Staged {
        dir,
        digits,
        ext,
        labels,
        size: (w, h),
    } = *out;
    let path =
        |sub: &str, stem: &str, e: &str| -> PathBuf { dir.join(sub).join(format!("{stem}.{e}")) };
    let stem = format!("{i:0digits$}");
    let file_name = format!("{stem}.{ext}");
    ds::write_file(&path("images", &stem, ext), img)?;
    ds::write_file(&path("depth", &stem, "png"), depth)?;
    ds::write_file(&path("masks", &stem, "png"), mask)?;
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
    Ok(im)
}

/// The files about the whole dataset: COCO annotations, class names, the
/// ultralytics data.yaml and the poses.
fn write_index(
    dir: &Path,
    labels: LabelFormats,
    listed: &[LabelledImage],
    names: &[String],
    poses: &str,
) -> Result<(), SimError> {
    if labels != LabelFormats::Yolo {
        ds::write_file(
            &dir.join("annotations.json"),
            ds::coco_json(listed, names).as_bytes(),
        )?;
    }
    ds::write_file(&dir.join("names.txt"), ds::names_text(names).as_bytes())?;
    let mut yaml = String::from(
        "# ultralytics dataset file (sim-dataset)\npath: .\ntrain: images\nval: images\nnames:\n",
    );
    for (i, n) in names.iter().enumerate() {
        yaml.push_str(&format!("  {i}: {n:?}\n"));
    }
    ds::write_file(&dir.join("data.yaml"), yaml.as_bytes())?;
    ds::write_file(&dir.join("poses.csv"), poses.as_bytes())?;
    Ok(())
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
