//! `perception::detector`: ONNX object detectors behind one trait (the
//! detector of DESIGN.md's `perception` room).
//!
//! Owns: the [`Detector`] trait and its one implementation [`OnnxDetector`]
//! (a [`ModelSpec`] plus an inference [`backend`]), pre-processing
//! ([`preprocess`]: resize or letterbox, RGB/BGR, scale and mean, NCHW f32),
//! the output decoders ([`decode`]: ultralytics, FastestDet, SSD,
//! torchvision Faster R-CNN), class-aware NMS ([`nms`]), the optional sidecar
//! file ([`spec`]), image decoding and labelled datasets ([`dataset`]),
//! COCO mAP ([`map`]) and detections as vision_msgs messages over
//! recordings ([`ros`]). It touches files (models, images, sidecars, labels).
//! It does not own timing tables or printing (the `detect-bench` subcommand
//! does) nor anything 3-D (cloud, ICP, EKF live in `perception`).
//!
//! Boxes are `[x1, y1, x2, y2]` in pixels of the original image.

pub mod backend;
pub mod classes;
pub mod dataset;
pub mod decode;
pub mod map;
pub mod nms;
pub mod preprocess;
pub mod ros;
pub mod spec;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

pub use backend::{BackendKind, Device};
pub use decode::Layout;
pub use spec::ModelSpec;

/// Everything that can go wrong loading or running a detector. Every message
/// is one line naming the file and the problem.
#[derive(Debug, thiserror::Error)]
pub enum DetectorError {
    /// A file could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The ONNX Runtime shared library was not found or did not load.
    #[error("{0}")]
    OrtLibrary(String),
    /// The detector has no class for the object, or the class asked for.
    #[error(transparent)]
    Class(#[from] classes::ClassError),
    /// The model file did not load in the backend (not ONNX, unsupported op...).
    #[error("{path}: cannot load the model with {backend}: {problem}")]
    Model {
        /// The model file.
        path: PathBuf,
        /// The backend's name.
        backend: &'static str,
        /// What the backend said.
        problem: String,
    },
    /// Running the model failed.
    #[error("{path}: inference failed with {backend}: {problem}")]
    Inference {
        /// The model file.
        path: PathBuf,
        /// The backend's name.
        backend: &'static str,
        /// What the backend said.
        problem: String,
    },
    /// The model's outputs match none of the known layouts and no sidecar
    /// file describes them.
    #[error("{path}: unknown output layout {shapes}; describe it in a sidecar {sidecar} (see models/MODELS.md)")]
    UnknownLayout {
        /// The model file.
        path: PathBuf,
        /// The output shapes, as text.
        shapes: String,
        /// Where the sidecar would be looked for.
        sidecar: String,
    },
    /// The outputs do not fit the layout the sidecar names.
    #[error("{path}: outputs {shapes} do not fit layout {layout}")]
    LayoutMismatch {
        /// The model file.
        path: PathBuf,
        /// The output shapes, as text.
        shapes: String,
        /// The layout asked for.
        layout: String,
    },
    /// The model's input is not an image tensor we can feed.
    #[error("{path}: unsupported input {problem}")]
    Input {
        /// The model file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// A sidecar file is malformed.
    #[error("{path}: bad sidecar: {problem}")]
    Sidecar {
        /// The sidecar file.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// An image did not decode.
    #[error("{path}: cannot decode the image: {problem}")]
    Image {
        /// The image file.
        path: PathBuf,
        /// What the decoder said.
        problem: String,
    },
    /// A dataset (folder, labels, COCO JSON) is malformed.
    #[error("{path}: {problem}")]
    Dataset {
        /// The file or folder.
        path: PathBuf,
        /// What is wrong.
        problem: String,
    },
    /// The backend asked for is not available for this device.
    #[error("{0}")]
    Unsupported(String),
    /// A recording could not be read or written (`ros::detect_bag`).
    #[error(transparent)]
    Recording(#[from] crate::recording::RecordingError),
}

/// One detected object.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Detection {
    /// Class index in the model's class list.
    pub class_id: usize,
    /// Confidence in [0, 1].
    pub score: f32,
    /// `[x1, y1, x2, y2]` in pixels of the original image.
    pub bbox: [f32; 4],
}

/// Time spent in each step of one detection.
#[derive(Debug, Clone, Copy, Default)]
pub struct StepTimes {
    /// Resize, colour order, normalisation, layout.
    pub pre: Duration,
    /// The backend's run.
    pub inference: Duration,
    /// Decoding and NMS.
    pub post: Duration,
}

/// An object detector on RGB images.
pub trait Detector {
    /// Detect objects in an RGB8 image; returns the detections after NMS
    /// (sorted by score, best first) and the time of each step.
    fn detect(
        &mut self,
        image: &image::RgbImage,
    ) -> Result<(Vec<Detection>, StepTimes), DetectorError>;
    /// The class names (index = class id).
    fn class_names(&self) -> &[String];
}

/// Options for loading an [`OnnxDetector`].
#[derive(Debug, Clone)]
pub struct LoadOptions {
    /// Which backend runs the model.
    pub backend: BackendKind,
    /// CPU or CUDA (ort only).
    pub device: Device,
    /// Intra-op threads (ort; tract runs on one thread).
    pub threads: usize,
    /// The ONNX Runtime library (else `ORT_DYLIB_PATH`).
    pub ort_lib: Option<PathBuf>,
    /// A sidecar file to use instead of the one beside the model.
    pub sidecar: Option<PathBuf>,
    /// Score threshold override.
    pub score_threshold: Option<f32>,
    /// NMS IoU threshold override.
    pub nms_iou: Option<f32>,
}

impl Default for LoadOptions {
    fn default() -> Self {
        Self {
            backend: BackendKind::Tract,
            device: Device::Cpu,
            threads: 1,
            ort_lib: None,
            sidecar: None,
            score_threshold: None,
            nms_iou: None,
        }
    }
}

/// An ONNX model, its pre-processing and decoder, on one backend.
pub struct OnnxDetector {
    backend: Box<dyn backend::Backend>,
    /// What the model wants and how its outputs read.
    pub spec: ModelSpec,
    path: PathBuf,
    input: Vec<f32>,
}

impl OnnxDetector {
    /// The detector at `model` on the best backend at hand (ONNX Runtime
    /// where it loads, else tract), with the options it was loaded with,
    /// and which of its classes is the object: `class` (a name or an
    /// index), else the one named like `mesh` ([`classes`]).
    pub fn load_for_object(
        model: &Path,
        class: Option<&str>,
        mesh: &Path,
    ) -> Result<(OnnxDetector, LoadOptions, Option<usize>), DetectorError> {
        let opts = LoadOptions {
            backend: backend::auto(None),
            ..LoadOptions::default()
        };
        let d = OnnxDetector::load(model, &opts)?;
        let class = match class {
            Some(c) => classes::class_index(d.class_names(), d.path(), Some(c))?,
            None => Some(classes::class_of_mesh(d.class_names(), d.path(), mesh)?),
        };
        Ok((d, opts, class))
    }

    /// Load `path` on the backend of `opts`: read the sidecar (if any), load
    /// the model, run it once on a blank image to learn the output shapes and
    /// pick the layout.
    pub fn load(path: &Path, opts: &LoadOptions) -> Result<Self, DetectorError> {
        let sidecar = spec::find_sidecar(path, opts.sidecar.as_deref());
        let side = match &sidecar {
            Some(p) => Some(spec::Sidecar::read(p)?),
            None => None,
        };
        let input_hint = side.as_ref().and_then(|s| s.input_size());
        let mut be = backend::load(path, opts, input_hint)?;
        let in_shape = be.input_shape().to_vec();
        let (h, w) = match in_shape.as_slice() {
            [1, 3, h, w] | [3, h, w] => (*h, *w),
            other => {
                return Err(DetectorError::Input {
                    path: path.to_path_buf(),
                    problem: format!("shape {other:?}: expected [1, 3, H, W] or [3, H, W]"),
                })
            }
        };
        if h == 0 || w == 0 || h > spec::MAX_INPUT_SIDE || w > spec::MAX_INPUT_SIDE {
            return Err(DetectorError::Input {
                path: path.to_path_buf(),
                problem: format!(
                    "size {w}x{h}: each side must be 1 to {}",
                    spec::MAX_INPUT_SIDE
                ),
            });
        }
        let zeros = vec![0f32; 3 * h * w];
        let outs = be.run(&zeros)?;
        let shapes = outs
            .iter()
            .map(backend::OutTensor::signature)
            .collect::<Vec<_>>();
        let spec = ModelSpec::resolve(path, side.as_ref(), sidecar.as_deref(), &shapes, (w, h))?;
        let mut spec = spec;
        if let Some(s) = opts.score_threshold {
            spec.score_threshold = s;
        }
        if let Some(s) = opts.nms_iou {
            spec.nms_iou = s;
        }
        spec.check().map_err(|problem| DetectorError::Sidecar {
            path: sidecar.clone().unwrap_or_else(|| path.to_path_buf()),
            problem,
        })?;
        Ok(Self {
            backend: be,
            spec,
            path: path.to_path_buf(),
            input: Vec::new(),
        })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The backend's name (`ort` or `tract`).
    pub fn backend_name(&self) -> &'static str {
        self.backend.name()
    }

    /// Decode every candidate above the score threshold, before NMS (what
    /// the FastestDet reference file lists).
    pub fn detect_raw(
        &mut self,
        image: &image::RgbImage,
    ) -> Result<(Vec<Detection>, StepTimes), DetectorError> {
        let t0 = Instant::now();
        let tf = preprocess::preprocess(image, &self.spec.pre, &mut self.input);
        let t1 = Instant::now();
        let outs = self.backend.run(&self.input)?;
        let t2 = Instant::now();
        let dets = decode::decode(
            &self.spec.layout,
            &outs,
            &tf,
            self.spec.score_threshold,
            &self.path,
        )?;
        let t3 = Instant::now();
        Ok((
            dets,
            StepTimes {
                pre: t1 - t0,
                inference: t2 - t1,
                post: t3 - t2,
            },
        ))
    }
}

impl Detector for OnnxDetector {
    fn detect(
        &mut self,
        image: &image::RgbImage,
    ) -> Result<(Vec<Detection>, StepTimes), DetectorError> {
        let (raw, mut times) = self.detect_raw(image)?;
        let t = Instant::now();
        let dets = nms::nms_class_aware(raw, self.spec.nms_iou, self.spec.max_detections);
        times.post += t.elapsed();
        Ok((dets, times))
    }

    fn class_names(&self) -> &[String] {
        &self.spec.classes
    }
}

/// Decode a JPEG or PNG file into RGB8.
pub fn load_image(path: &Path) -> Result<image::RgbImage, DetectorError> {
    let bytes = std::fs::read(path).map_err(|source| DetectorError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    // The JPEG decoder fills a truncated scan with grey and says nothing:
    // a JPEG must end with its end-of-image marker (padding aside).
    if bytes.starts_with(&[0xFF, 0xD8]) {
        let end = bytes
            .iter()
            .rposition(|&b| b != 0 && !b.is_ascii_whitespace())
            .map_or(0, |i| i + 1);
        if !bytes[..end].ends_with(&[0xFF, 0xD9]) {
            return Err(DetectorError::Image {
                path: path.to_path_buf(),
                problem: "truncated JPEG: no end-of-image marker".into(),
            });
        }
    }
    let img = image::load_from_memory(&bytes).map_err(|e| DetectorError::Image {
        path: path.to_path_buf(),
        problem: e.to_string().replace('\n', " "),
    })?;
    if img.width() == 0 || img.height() == 0 {
        return Err(DetectorError::Image {
            path: path.to_path_buf(),
            problem: "the image is empty".into(),
        });
    }
    Ok(img.into_rgb8())
}
