//! ONNX Runtime plumbing: finding the shared library, opening sessions, checking that a
//! model's inputs and outputs fit its role, and running it on plain arrays.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ndarray::{ArrayD, IxDyn};
use ort::environment::Environment;
use ort::session::{Session, SessionInputValue};
use ort::value::{Tensor, TensorElementType, ValueType};

use crate::error::{PerceptionError, Result};

/// File name of the ONNX Runtime library inside the cache folder.
pub const ORT_LIBRARY_FILE: &str = "libonnxruntime.so";

/// Root of the on-disk cache for fetched runtime files: `$O3DSIM_CACHE` if set, else
/// `<repo>/.cache` (the repository root as seen when this crate was compiled).
pub fn cache_root() -> PathBuf {
    match std::env::var_os("O3DSIM_CACHE") {
        Some(dir) if !dir.is_empty() => PathBuf::from(dir),
        _ => repo_root().join(".cache"),
    }
}

/// The repository root (two folders above this crate's manifest), used to resolve the
/// default cache and relative model paths in tests.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join("..")
}

/// Where the ONNX Runtime library is looked for: `$ORT_DYLIB_PATH` if set, else
/// `<cache_root>/onnxruntime/libonnxruntime.so` (filled by `scripts/fetch_onnxruntime.sh`).
pub fn ort_library_path() -> PathBuf {
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => cache_root().join("onnxruntime").join(ORT_LIBRARY_FILE),
    }
}

static ENVIRONMENT: OnceLock<std::result::Result<Environment, String>> = OnceLock::new();

/// Loads ONNX Runtime once per process and returns its environment.
///
/// Fails with [`PerceptionError::OrtLibraryMissing`] when the library file does not exist.
pub fn environment() -> Result<&'static Environment> {
    let path = ort_library_path();
    if !path.exists() {
        return Err(PerceptionError::OrtLibraryMissing { path });
    }
    let env = ENVIRONMENT.get_or_init(|| {
        tracing::info!(path = %path.display(), "loading ONNX Runtime");
        let builder = ort::init_from(&path).map_err(|e| e.to_string())?;
        builder.with_name("o3dsim").build().map_err(|e| e.to_string())
    });
    env.as_ref().map_err(|message| PerceptionError::OrtLibraryLoad {
        path,
        message: message.clone(),
    })
}

/// Names and element type a role requires of one model input or output.
#[derive(Debug, Clone, Copy)]
pub struct PortSpec {
    /// Port name as in the ONNX graph.
    pub name: &'static str,
    /// Required rank (number of dimensions), when the role depends on it.
    pub rank: Option<usize>,
}

impl PortSpec {
    /// A port with a required name and rank.
    pub const fn new(name: &'static str, rank: usize) -> Self {
        Self { name, rank: Some(rank) }
    }
}

/// One input value for [`OrtModel::run`].
#[derive(Debug, Clone)]
pub enum InputArray {
    /// A float tensor.
    F32(ArrayD<f32>),
    /// An int64 tensor (token ids, masks).
    I64(ArrayD<i64>),
    /// A boolean tensor (attention masks of some exports).
    Bool(ArrayD<bool>),
}

/// An ONNX model opened for one role, with its session behind a mutex so that roles can be
/// shared (`&self`) across the pipeline.
#[derive(Debug)]
pub struct OrtModel {
    role: &'static str,
    path: PathBuf,
    session: Mutex<Session>,
    input_types: HashMap<String, (Option<TensorElementType>, Vec<i64>)>,
    output_names: Vec<String>,
}

impl OrtModel {
    /// Opens `path` for `role` and checks that every required input and output exists with
    /// the required rank; `intra_threads` = 0 lets ONNX Runtime choose.
    pub fn open(
        role: &'static str,
        path: &Path,
        inputs: &[PortSpec],
        outputs: &[PortSpec],
        intra_threads: usize,
    ) -> Result<Self> {
        if !path.is_file() {
            return Err(PerceptionError::ModelMissing { role, path: path.to_path_buf() });
        }
        let env = environment()?;
        let ort_err = |e: String| PerceptionError::Ort { role, message: e };
        let mut builder = Session::builder(env).map_err(|e| ort_err(e.to_string()))?;
        if intra_threads > 0 {
            builder = builder
                .with_intra_threads(intra_threads)
                .map_err(|e| ort_err(e.to_string()))?;
        }
        let session = builder.commit_from_file(path).map_err(|e| PerceptionError::ModelMismatch {
            role,
            path: path.to_path_buf(),
            detail: format!("not a loadable ONNX model: {e}"),
        })?;
        let describe = |t: &ValueType| -> (Option<TensorElementType>, Vec<i64>) {
            match t {
                ValueType::Tensor { ty, shape, .. } => (Some(*ty), shape.to_vec()),
                _ => (None, Vec::new()),
            }
        };
        let input_types: HashMap<String, (Option<TensorElementType>, Vec<i64>)> = session
            .inputs()
            .iter()
            .map(|o| (o.name().to_string(), describe(o.dtype())))
            .collect();
        let output_types: HashMap<String, (Option<TensorElementType>, Vec<i64>)> = session
            .outputs()
            .iter()
            .map(|o| (o.name().to_string(), describe(o.dtype())))
            .collect();
        let output_names = session.outputs().iter().map(|o| o.name().to_string()).collect();
        let check = |kind: &str, have: &HashMap<String, (Option<TensorElementType>, Vec<i64>)>, want: &[PortSpec]| -> Result<()> {
            for spec in want {
                let Some((_, shape)) = have.get(spec.name) else {
                    let mut names: Vec<&String> = have.keys().collect();
                    names.sort();
                    return Err(PerceptionError::ModelMismatch {
                        role,
                        path: path.to_path_buf(),
                        detail: format!("needs {kind} `{}`, model has {kind}s {names:?}", spec.name),
                    });
                };
                if let Some(rank) = spec.rank {
                    if shape.len() != rank {
                        return Err(PerceptionError::ModelMismatch {
                            role,
                            path: path.to_path_buf(),
                            detail: format!(
                                "{kind} `{}` must have rank {rank}, model declares shape {shape:?}",
                                spec.name
                            ),
                        });
                    }
                }
            }
            Ok(())
        };
        check("input", &input_types, inputs)?;
        check("output", &output_types, outputs)?;
        tracing::info!(role, path = %path.display(), "opened ONNX model");
        Ok(Self { role, path: path.to_path_buf(), session: Mutex::new(session), input_types, output_names })
    }

    /// The model file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Whether the graph has an input of this name.
    pub fn has_input(&self, name: &str) -> bool {
        self.input_types.contains_key(name)
    }

    /// Whether the graph has an output of this name.
    pub fn has_output(&self, name: &str) -> bool {
        self.output_names.iter().any(|n| n == name)
    }

    /// The declared shape of an input (`-1` = dynamic), when the input exists.
    pub fn input_shape(&self, name: &str) -> Option<&[i64]> {
        self.input_types.get(name).map(|(_, s)| s.as_slice())
    }

    /// The declared element type of an input.
    pub fn input_type(&self, name: &str) -> Option<TensorElementType> {
        self.input_types.get(name).and_then(|(t, _)| *t)
    }

    /// A mismatch error for this model, for role code that checks shapes at run time.
    pub fn mismatch(&self, detail: impl Into<String>) -> PerceptionError {
        PerceptionError::ModelMismatch { role: self.role, path: self.path.clone(), detail: detail.into() }
    }

    /// Runs the model on named inputs and returns the requested float outputs by name.
    ///
    /// Integer inputs are converted to the graph's declared integer type (int64 or int32),
    /// so one caller serves both kinds of export.
    pub fn run(&self, inputs: Vec<(&str, InputArray)>, outputs: &[&str]) -> Result<HashMap<String, ArrayD<f32>>> {
        let role = self.role;
        let ort_err = |e: ort::Error| PerceptionError::Ort { role, message: e.to_string() };
        let mut values: Vec<(std::borrow::Cow<'_, str>, SessionInputValue<'_>)> = Vec::with_capacity(inputs.len());
        for (name, array) in inputs {
            let declared = self.input_type(name);
            let value: SessionInputValue<'_> = match (array, declared) {
                (InputArray::F32(a), _) => Tensor::from_array(a).map_err(ort_err)?.into(),
                (InputArray::I64(a), Some(TensorElementType::Int32)) => {
                    let a32 = a.mapv(|v| v as i32);
                    Tensor::from_array(a32).map_err(ort_err)?.into()
                }
                (InputArray::I64(a), Some(TensorElementType::Bool)) => {
                    let ab = a.mapv(|v| v != 0);
                    Tensor::from_array(ab).map_err(ort_err)?.into()
                }
                (InputArray::I64(a), _) => Tensor::from_array(a).map_err(ort_err)?.into(),
                (InputArray::Bool(a), Some(TensorElementType::Int64)) => {
                    let ai = a.mapv(i64::from);
                    Tensor::from_array(ai).map_err(ort_err)?.into()
                }
                (InputArray::Bool(a), _) => Tensor::from_array(a).map_err(ort_err)?.into(),
            };
            values.push((std::borrow::Cow::Owned(name.to_string()), value));
        }
        let mut session = self
            .session
            .lock()
            .map_err(|_| PerceptionError::Ort { role, message: "session mutex poisoned".into() })?;
        let result = session.run(values).map_err(ort_err)?;
        let mut out = HashMap::new();
        for name in outputs {
            let value = result
                .get(name)
                .ok_or_else(|| self.mismatch(format!("run produced no output `{name}`")))?;
            let array = match value.try_extract_array::<f32>() {
                Ok(view) => view.to_owned(),
                Err(_) => match value.try_extract_array::<i64>() {
                    Ok(view) => view.mapv(|v| v as f32),
                    Err(_) => value
                        .try_extract_array::<bool>()
                        .map_err(|e| self.mismatch(format!("output `{name}` is not f32/i64/bool: {e}")))?
                        .mapv(|v| if v { 1.0 } else { 0.0 }),
                },
            };
            out.insert((*name).to_string(), array.into_dimensionality::<IxDyn>().map_err(|e| self.mismatch(e.to_string()))?);
        }
        Ok(out)
    }
}

/// Takes one named output out of a [`OrtModel::run`] result.
pub(crate) fn take(map: &mut HashMap<String, ArrayD<f32>>, model: &OrtModel, name: &str) -> Result<ArrayD<f32>> {
    map.remove(name).ok_or_else(|| model.mismatch(format!("missing output `{name}`")))
}
