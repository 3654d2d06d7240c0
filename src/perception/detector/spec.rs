//! The model description: pre-processing, output layout, classes and
//! thresholds ([`ModelSpec`]), resolved from the output shapes and, where
//! present, a sidecar JSON file (`<model stem>.detector.json` beside the
//! model; format in models/MODELS.md). Reads the sidecar and class-name
//! files; knows nothing of backends.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::decode::{shapes_text, Layout};
use super::preprocess::{ChannelOrder, Preprocess, Resize};
use super::DetectorError;

/// Everything needed to turn an image into detections with one model.
#[derive(Debug, Clone)]
pub struct ModelSpec {
    /// Pre-processing.
    pub pre: Preprocess,
    /// Output layout.
    pub layout: Layout,
    /// Class names, index = class id.
    pub classes: Vec<String>,
    /// Candidates at or below this score are dropped.
    pub score_threshold: f32,
    /// NMS IoU threshold.
    pub nms_iou: f32,
    /// At most this many detections per image after NMS.
    pub max_detections: usize,
}

/// The sidecar file: every field optional; what is given overrides what
/// was inferred.
#[derive(Debug, Clone, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Sidecar {
    /// Output layout (with its parameters).
    pub layout: Option<Layout>,
    /// Input width (for models with a dynamic input).
    pub width: Option<usize>,
    /// Input height.
    pub height: Option<usize>,
    /// `stretch` or `letterbox`.
    pub resize: Option<Resize>,
    /// `rgb` or `bgr`.
    pub channels: Option<ChannelOrder>,
    /// Multiplier of the 0..255 values.
    pub scale: Option<f32>,
    /// Per-channel mean (after scaling).
    pub mean: Option<[f32; 3]>,
    /// Per-channel std (after scaling).
    pub std: Option<[f32; 3]>,
    /// Letterbox pad value (0..255).
    pub pad_value: Option<f32>,
    /// Class names.
    pub classes: Option<Vec<String>>,
    /// A file of class names, one a line, relative to the sidecar.
    pub names_file: Option<PathBuf>,
    /// Score threshold.
    pub score_threshold: Option<f32>,
    /// NMS IoU threshold.
    pub nms_iou: Option<f32>,
    /// Maximum detections per image.
    pub max_detections: Option<usize>,
}

impl Sidecar {
    /// Read and parse a sidecar file.
    pub fn read(path: &Path) -> Result<Self, DetectorError> {
        let text = std::fs::read_to_string(path).map_err(|source| DetectorError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let mut s: Sidecar = serde_json::from_str(&text).map_err(|e| DetectorError::Sidecar {
            path: path.to_path_buf(),
            problem: e.to_string(),
        })?;
        if let Some(f) = s.names_file.take() {
            let f = path.parent().unwrap_or(Path::new(".")).join(f);
            s.classes = Some(read_names(&f)?);
        }
        let bad = |problem: String| DetectorError::Sidecar {
            path: path.to_path_buf(),
            problem,
        };
        if s.classes.as_ref().is_some_and(Vec::is_empty) {
            return Err(bad("classes is empty".into()));
        }
        for (name, v) in [("width", s.width), ("height", s.height)] {
            if let Some(v) = v {
                if v == 0 || v > MAX_INPUT_SIDE {
                    return Err(bad(format!("{name} {v} must be 1 to {MAX_INPUT_SIDE}")));
                }
            }
        }
        Ok(s)
    }

    /// The input size the sidecar fixes, `(width, height)`.
    pub fn input_size(&self) -> Option<(usize, usize)> {
        Some((self.width?, self.height?))
    }
}

/// The largest input side (pixels) a detector may ask for: 4096 x 4096 x 3
/// floats is 200 MB; a model declaring 30000 x 30000 is refused before its
/// input is allocated.
pub const MAX_INPUT_SIDE: usize = 4096;

/// The sidecar to use: `explicit`, else `<stem>.detector.json` beside the
/// model if it exists.
pub fn find_sidecar(model: &Path, explicit: Option<&Path>) -> Option<PathBuf> {
    if let Some(p) = explicit {
        return Some(p.to_path_buf());
    }
    let p = sidecar_path(model);
    p.is_file().then_some(p)
}

/// Where the sidecar of `model` is looked for.
pub fn sidecar_path(model: &Path) -> PathBuf {
    let stem = model
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    model.with_file_name(format!("{stem}.detector.json"))
}

/// Read a class-names file (one a line, blank lines skipped).
pub fn read_names(path: &Path) -> Result<Vec<String>, DetectorError> {
    let text = std::fs::read_to_string(path).map_err(|source| DetectorError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(String::from)
        .collect())
}

impl ModelSpec {
    /// Combine the inferred layout (from `outs`: shape, is-float per output)
    /// with the sidecar. Defaults by layout: FastestDet BGR / 255 plain
    /// resize; ultralytics RGB / 255 letterbox (pad 114); SSD and Faster
    /// R-CNN RGB / 255 plain resize. Class names: the sidecar's, else
    /// `coco.names` beside an 80-class model, else `class<i>`.
    pub fn resolve(
        model: &Path,
        side: Option<&Sidecar>,
        side_path: Option<&Path>,
        outs: &[(Vec<usize>, bool)],
        (width, height): (usize, usize),
    ) -> Result<Self, DetectorError> {
        let d = Sidecar::default();
        let s = side.unwrap_or(&d);
        let layout = match &s.layout {
            Some(l) => {
                if !l.fits(outs) {
                    return Err(DetectorError::LayoutMismatch {
                        path: side_path.unwrap_or(model).to_path_buf(),
                        shapes: shapes_text(outs),
                        layout: l.name().into(),
                    });
                }
                l.clone()
            }
            None => Layout::infer(outs).ok_or_else(|| DetectorError::UnknownLayout {
                path: model.to_path_buf(),
                shapes: shapes_text(outs),
                sidecar: sidecar_path(model).display().to_string(),
            })?,
        };
        let (resize, channels) = match layout {
            Layout::FastestDet { .. } => (Resize::Stretch, ChannelOrder::Bgr),
            Layout::UltralyticsV8 { .. } | Layout::UltralyticsV5 { .. } => {
                (Resize::Letterbox, ChannelOrder::Rgb)
            }
            Layout::Ssd { .. } | Layout::FasterRcnn { .. } => (Resize::Stretch, ChannelOrder::Rgb),
        };
        let pre = Preprocess {
            width,
            height,
            resize: s.resize.unwrap_or(resize),
            channels: s.channels.unwrap_or(channels),
            scale: s.scale.unwrap_or(1.0 / 255.0),
            mean: s.mean.unwrap_or([0.0; 3]),
            std: s.std.unwrap_or([1.0; 3]),
            pad_value: s.pad_value.unwrap_or(114.0),
        };
        let nc = layout.num_classes();
        let classes = match (&s.classes, nc) {
            (Some(c), _) => c.clone(),
            (None, Some(80)) => {
                let f = model.with_file_name("coco.names");
                if f.is_file() {
                    read_names(&f)?
                } else {
                    (0..80).map(|i| format!("class{i}")).collect()
                }
            }
            (None, Some(n)) => (0..n).map(|i| format!("class{i}")).collect(),
            (None, None) => Vec::new(),
        };
        let default_thr = match layout {
            Layout::FastestDet { .. } => 0.65,
            _ => 0.25,
        };
        Ok(ModelSpec {
            pre,
            layout,
            classes,
            score_threshold: s.score_threshold.unwrap_or(default_thr),
            nms_iou: s.nms_iou.unwrap_or(0.45),
            max_detections: s.max_detections.unwrap_or(300),
        })
    }

    /// Refuses what no detector can run with: thresholds outside [0, 1] or
    /// not finite, a zero or non-finite `std`, `scale`, `mean` or pad value,
    /// an empty class list or one whose length is not the output's class
    /// count, no detection allowed. The error names the field.
    pub fn check(&self) -> Result<(), String> {
        let unit = |name: &str, v: f32| {
            if v.is_finite() && (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("{name} {v} must be in [0, 1]"))
            }
        };
        unit("score threshold", self.score_threshold)?;
        unit("NMS IoU", self.nms_iou)?;
        let p = &self.pre;
        if !p.std.iter().all(|s| s.is_finite() && *s > 0.0) {
            return Err(format!("std {:?} must be 3 positive numbers", p.std));
        }
        if !(p.scale.is_finite() && p.scale > 0.0) {
            return Err(format!("scale {} must be a positive number", p.scale));
        }
        if !p.mean.iter().all(|m| m.is_finite()) || !p.pad_value.is_finite() {
            return Err(format!(
                "mean {:?} and pad_value {} must be finite",
                p.mean, p.pad_value
            ));
        }
        if self.classes.is_empty() && self.layout.num_classes().is_some_and(|n| n > 0) {
            return Err("classes is empty".into());
        }
        if let Some(n) = self.layout.num_classes() {
            if self.classes.len() != n {
                return Err(format!(
                    "the class list has {} names but the model's output has {n} classes",
                    self.classes.len()
                ));
            }
        }
        if self.max_detections == 0 {
            return Err("max_detections must be at least 1".into());
        }
        Ok(())
    }

    /// The name of class `id` (`class<id>` past the list).
    pub fn class_name(&self, id: usize) -> String {
        self.classes
            .get(id)
            .cloned()
            .unwrap_or_else(|| format!("class{id}"))
    }
}
