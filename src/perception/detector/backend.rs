//! Inference backends: ONNX Runtime (through `ort`, the library loaded at
//! run time from `--ort-lib` or `ORT_DYLIB_PATH`, CPU or CUDA provider) and
//! tract (pure Rust, CPU, one thread). Each loads a model file and runs one
//! NCHW f32 input to plain output tensors. No pre- or post-processing here.

use std::path::{Path, PathBuf};
use std::sync::Mutex;

use serde::Serialize;

use super::{DetectorError, LoadOptions};

/// Which inference engine.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum BackendKind {
    /// ONNX Runtime through `ort` (dynamic library).
    Ort,
    /// tract, pure Rust.
    Tract,
}

impl BackendKind {
    /// `ort` or `tract`.
    pub fn name(self) -> &'static str {
        match self {
            BackendKind::Ort => "ort",
            BackendKind::Tract => "tract",
        }
    }
}

/// Where inference runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Device {
    /// The CPU.
    Cpu,
    /// An NVIDIA GPU through ONNX Runtime's CUDA provider.
    Cuda,
}

impl Device {
    /// `cpu` or `cuda`.
    pub fn name(self) -> &'static str {
        match self {
            Device::Cpu => "cpu",
            Device::Cuda => "cuda",
        }
    }
}

/// Output element data.
#[derive(Debug, Clone)]
pub enum TensorData {
    /// 32-bit floats.
    F32(Vec<f32>),
    /// 64-bit integers (labels).
    I64(Vec<i64>),
}

/// One output tensor, row-major.
#[derive(Debug, Clone)]
pub struct OutTensor {
    /// Dimensions.
    pub shape: Vec<usize>,
    /// Elements.
    pub data: TensorData,
}

impl OutTensor {
    /// (shape, is float): what layout inference looks at.
    pub fn signature(&self) -> (Vec<usize>, bool) {
        (self.shape.clone(), matches!(self.data, TensorData::F32(_)))
    }
}

/// A loaded model on one engine.
pub trait Backend {
    /// The input shape it was loaded with (`[1, 3, H, W]` or `[3, H, W]`).
    fn input_shape(&self) -> &[usize];
    /// Run on `input` (NCHW, `input_shape` elements).
    fn run(&mut self, input: &[f32]) -> Result<Vec<OutTensor>, DetectorError>;
    /// `ort` or `tract`.
    fn name(&self) -> &'static str;
}

/// Load `path` on the backend and device of `opts`. `size_hint` (width,
/// height) fills dynamic input dimensions (default 640).
pub fn load(
    path: &Path,
    opts: &LoadOptions,
    size_hint: Option<(usize, usize)>,
) -> Result<Box<dyn Backend>, DetectorError> {
    if !path.is_file() {
        return Err(DetectorError::Io {
            path: path.to_path_buf(),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "no such model file"),
        });
    }
    match opts.backend {
        BackendKind::Ort => Ok(Box::new(OrtBackend::load(path, opts, size_hint)?)),
        BackendKind::Tract => {
            if opts.device != Device::Cpu {
                return Err(DetectorError::Unsupported(format!(
                    "{}: tract runs on the CPU only (use --backend ort for --device cuda)",
                    path.display()
                )));
            }
            Ok(Box::new(TractBackend::load(path, size_hint)?))
        }
    }
}

/// Fill dynamic dims: rank 4 `[N, C, H, W]` or rank 3 `[C, H, W]`.
fn concrete_input(dims: &[Option<usize>], hint: Option<(usize, usize)>) -> Option<Vec<usize>> {
    let (w, h) = hint.unwrap_or((640, 640));
    let fill = |d: Option<usize>, v: usize| Some(d.unwrap_or(v));
    match dims {
        [n, c, hh, ww] => Some(vec![
            fill(*n, 1)?,
            fill(*c, 3)?,
            fill(*hh, h)?,
            fill(*ww, w)?,
        ]),
        [c, hh, ww] => Some(vec![fill(*c, 3)?, fill(*hh, h)?, fill(*ww, w)?]),
        _ => None,
    }
}

// ---------------------------------------------------------------- ort

/// The library path ONNX Runtime was initialised from (once per process).
static ORT_INIT: Mutex<Option<PathBuf>> = Mutex::new(None);

/// ONNX Runtime when its library is at hand (`explicit`, else
/// `ORT_DYLIB_PATH`), else tract: the backend a subcommand uses when none
/// is asked for.
pub fn auto(explicit: Option<&Path>) -> BackendKind {
    if ort_library(explicit).is_some() {
        BackendKind::Ort
    } else {
        BackendKind::Tract
    }
}

/// The ONNX Runtime library to load: `explicit`, else `ORT_DYLIB_PATH`.
pub fn ort_library(explicit: Option<&Path>) -> Option<PathBuf> {
    explicit
        .map(Path::to_path_buf)
        .or_else(|| std::env::var_os("ORT_DYLIB_PATH").map(PathBuf::from))
}

/// Refuses a file that cannot be ONNX Runtime's shared library before it
/// reaches the loader: an ELF, Mach-O or PE file that names `OrtGetApiBase`.
fn looks_like_onnxruntime(lib: &Path) -> Result<(), DetectorError> {
    let bytes = std::fs::read(lib)
        .map_err(|e| DetectorError::OrtLibrary(format!("{}: cannot read: {e}", lib.display())))?;
    let magic = bytes.get(..4).unwrap_or(&[]);
    let binary = magic == b"\x7fELF"
        || magic.starts_with(b"MZ")
        || [
            [0xcf, 0xfa, 0xed, 0xfe],
            [0xce, 0xfa, 0xed, 0xfe],
            [0xca, 0xfe, 0xba, 0xbe],
        ]
        .iter()
        .any(|m| magic == m);
    if !binary {
        return Err(DetectorError::OrtLibrary(format!(
            "{}: not a shared library (pass --ort-lib PATH or set ORT_DYLIB_PATH to libonnxruntime.so)",
            lib.display()
        )));
    }
    let symbol: &[u8] = b"OrtGetApiBase";
    if !bytes.windows(symbol.len()).any(|w| w == symbol) {
        return Err(DetectorError::OrtLibrary(format!(
            "{}: a shared library, but not ONNX Runtime (no OrtGetApiBase)",
            lib.display()
        )));
    }
    Ok(())
}

/// Load the ONNX Runtime library (once per process; later calls must name
/// the same file or none).
pub fn init_ort(explicit: Option<&Path>) -> Result<(), DetectorError> {
    let mut done = ORT_INIT.lock().unwrap_or_else(|p| p.into_inner());
    let lib = ort_library(explicit);
    if let Some(have) = done.as_ref() {
        return match lib {
            Some(l) if &l != have => Err(DetectorError::OrtLibrary(format!(
                "{}: ONNX Runtime is already loaded from {} in this process",
                l.display(),
                have.display()
            ))),
            _ => Ok(()),
        };
    }
    let Some(lib) = lib else {
        return Err(DetectorError::OrtLibrary(
            "ONNX Runtime library not given: pass --ort-lib PATH or set ORT_DYLIB_PATH to libonnxruntime.so (pip install onnxruntime==1.32.0: onnxruntime/capi/)".into(),
        ));
    };
    if !lib.is_file() {
        return Err(DetectorError::OrtLibrary(format!(
            "{}: ONNX Runtime library not found (pass --ort-lib PATH or set ORT_DYLIB_PATH)",
            lib.display()
        )));
    }
    // ort leaves its library cell half-initialised when a load fails, and
    // the next ort call then waits on it forever: look at the file first.
    looks_like_onnxruntime(&lib)?;
    let builder = ort::init_from(&lib).map_err(|e| {
        DetectorError::OrtLibrary(format!("{}: cannot load ONNX Runtime: {e}", lib.display()))
    })?;
    let _ = builder.with_name("aerograsp").commit();
    *done = Some(lib);
    Ok(())
}

/// ONNX Runtime session.
pub struct OrtBackend {
    session: ort::session::Session,
    input_name: String,
    shape: Vec<usize>,
    path: PathBuf,
}

fn ort_err(path: &Path, e: impl std::fmt::Display) -> DetectorError {
    DetectorError::Model {
        path: path.to_path_buf(),
        backend: "ort",
        problem: e.to_string().replace('\n', " "),
    }
}

impl OrtBackend {
    /// Create a session on `opts.device` with `opts.threads` intra-op
    /// threads.
    pub fn load(
        path: &Path,
        opts: &LoadOptions,
        size_hint: Option<(usize, usize)>,
    ) -> Result<Self, DetectorError> {
        init_ort(opts.ort_lib.as_deref())?;
        use ort::session::builder::GraphOptimizationLevel;
        let mut b = ort::session::Session::builder()
            .map_err(|e| ort_err(path, e))?
            .with_optimization_level(GraphOptimizationLevel::Level3)
            .map_err(|e| ort_err(path, e))?
            .with_intra_threads(opts.threads.max(1))
            .map_err(|e| ort_err(path, e))?;
        if opts.device == Device::Cuda {
            b = b
                .with_execution_providers([ort::ep::CUDA::default().build().error_on_failure()])
                .map_err(|e| {
                    DetectorError::Unsupported(format!(
                        "{}: the CUDA provider is not available in this ONNX Runtime library (install onnxruntime-gpu): {}",
                        path.display(),
                        e.to_string().replace('\n', " ")
                    ))
                })?;
        }
        let session = b.commit_from_file(path).map_err(|e| ort_err(path, e))?;
        let input = session
            .inputs()
            .first()
            .ok_or_else(|| DetectorError::Input {
                path: path.to_path_buf(),
                problem: "none: the model has no input".into(),
            })?;
        let dims: Vec<Option<usize>> = input
            .dtype()
            .tensor_shape()
            .map(|s| s.iter().map(|&d| (d > 0).then_some(d as usize)).collect())
            .unwrap_or_default();
        let shape = concrete_input(&dims, size_hint).ok_or_else(|| DetectorError::Input {
            path: path.to_path_buf(),
            problem: format!("of rank {}: expected [1, 3, H, W] or [3, H, W]", dims.len()),
        })?;
        Ok(Self {
            input_name: input.name().to_string(),
            session,
            shape,
            path: path.to_path_buf(),
        })
    }
}

impl Backend for OrtBackend {
    fn input_shape(&self) -> &[usize] {
        &self.shape
    }

    fn name(&self) -> &'static str {
        "ort"
    }

    fn run(&mut self, input: &[f32]) -> Result<Vec<OutTensor>, DetectorError> {
        let err = |e: ort::Error| DetectorError::Inference {
            path: self.path.clone(),
            backend: "ort",
            problem: e.to_string().replace('\n', " "),
        };
        let shape: Vec<i64> = self.shape.iter().map(|&d| d as i64).collect();
        let t = ort::value::TensorRef::from_array_view((shape, input)).map_err(err)?;
        let outs = self
            .session
            .run(ort::inputs![self.input_name.as_str() => t])
            .map_err(|e| DetectorError::Inference {
                path: self.path.clone(),
                backend: "ort",
                problem: e.to_string().replace('\n', " "),
            })?;
        let mut v = Vec::with_capacity(outs.len());
        for (_, val) in outs.iter() {
            let conv = |e: ort::Error| DetectorError::Inference {
                path: self.path.clone(),
                backend: "ort",
                problem: e.to_string().replace('\n', " "),
            };
            let t = if let Ok((s, d)) = val.try_extract_tensor::<f32>() {
                OutTensor {
                    shape: s.iter().map(|&x| x as usize).collect(),
                    data: TensorData::F32(d.to_vec()),
                }
            } else {
                let (s, d) = val.try_extract_tensor::<i64>().map_err(conv)?;
                OutTensor {
                    shape: s.iter().map(|&x| x as usize).collect(),
                    data: TensorData::I64(d.to_vec()),
                }
            };
            v.push(t);
        }
        Ok(v)
    }
}

// ---------------------------------------------------------------- tract

type TractPlan = tract_onnx::prelude::TypedRunnableModel;

/// tract, optimised for one fixed input shape.
pub struct TractBackend {
    plan: std::sync::Arc<TractPlan>,
    shape: Vec<usize>,
    path: PathBuf,
}

impl TractBackend {
    /// Load and optimise `path` for a fixed input shape.
    pub fn load(path: &Path, size_hint: Option<(usize, usize)>) -> Result<Self, DetectorError> {
        use tract_onnx::prelude::*;
        use tract_onnx::tract_hir::infer::Factoid;
        let err = |e: TractError| DetectorError::Model {
            path: path.to_path_buf(),
            backend: "tract",
            problem: format!("{e}").replace('\n', " "),
        };
        let model = tract_onnx::onnx().model_for_path(path).map_err(err)?;
        let fact = model.input_fact(0).map_err(err)?;
        let dims: Vec<Option<usize>> = fact
            .shape
            .dims()
            .map(|d| {
                d.concretize()
                    .and_then(|t| t.to_i64().ok())
                    .map(|v| v as usize)
            })
            .collect();
        let shape = concrete_input(&dims, size_hint).ok_or_else(|| DetectorError::Input {
            path: path.to_path_buf(),
            problem: format!("of rank {}: expected [1, 3, H, W] or [3, H, W]", dims.len()),
        })?;
        let plan = model
            .with_input_fact(0, f32::fact(shape.clone()).into())
            .and_then(|m| m.into_optimized())
            .and_then(|m| m.into_runnable())
            .map_err(err)?;
        Ok(Self {
            plan,
            shape,
            path: path.to_path_buf(),
        })
    }
}

impl Backend for TractBackend {
    fn input_shape(&self) -> &[usize] {
        &self.shape
    }

    fn name(&self) -> &'static str {
        "tract"
    }

    fn run(&mut self, input: &[f32]) -> Result<Vec<OutTensor>, DetectorError> {
        use tract_onnx::prelude::*;
        let err = |e: TractError| DetectorError::Inference {
            path: self.path.clone(),
            backend: "tract",
            problem: format!("{e}").replace('\n', " "),
        };
        let t = Tensor::from_shape(&self.shape, input).map_err(err)?;
        let outs = self.plan.run(tvec!(t.into_tvalue())).map_err(err)?;
        let mut v = Vec::with_capacity(outs.len());
        for o in outs.iter() {
            let shape = o.shape().to_vec();
            let data = if o.datum_type() == i64::datum_type() {
                TensorData::I64(
                    o.try_as_plain_ram()
                        .and_then(|v| v.as_slice::<i64>())
                        .map_err(err)?
                        .to_vec(),
                )
            } else {
                let f = o.cast_to::<f32>().map_err(err)?;
                TensorData::F32(
                    f.try_as_plain_ram()
                        .and_then(|v| v.as_slice::<f32>())
                        .map_err(err)?
                        .to_vec(),
                )
            };
            v.push(OutTensor { shape, data });
        }
        Ok(v)
    }
}
