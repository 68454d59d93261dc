//! ONNX Runtime plumbing: finding the shared library, opening sessions, checking that a
//! model's inputs and outputs fit its role, and running it on plain arrays.

use std::collections::HashMap;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::{Mutex, OnceLock};

use ndarray::{ArrayD, IxDyn};
use ort::environment::Environment;
use ort::session::{Session, SessionInputValue};
use ort::value::{Tensor, TensorElementType, ValueType};

use crate::error::{PerceptionError, Result};

/// File name of the ONNX Runtime library inside the data folder.
pub const ORT_LIBRARY_FILE: &str = "libonnxruntime.so";

/// Environment variable naming o3dsim's data folder (runtime library, text model, models).
pub const HOME_ENV: &str = "O3DSIM_HOME";

/// o3dsim's data folder, where installed binaries find the ONNX Runtime library
/// (`onnxruntime/`), the MiniLM text model (`minilm/`) and detector/embedder models (`models/`):
/// `$O3DSIM_HOME`, else `$XDG_DATA_HOME/o3dsim`, else `$HOME/.local/share/o3dsim`; `None` when
/// none of the three is set.
pub fn o3dsim_home() -> Option<PathBuf> {
    home_from(&|k| std::env::var_os(k))
}

/// [`o3dsim_home`] over an arbitrary environment (testable without touching the process's).
fn home_from(env: &dyn Fn(&str) -> Option<OsString>) -> Option<PathBuf> {
    let set = |k: &str| env(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    set(HOME_ENV)
        .or_else(|| set("XDG_DATA_HOME").map(|d| d.join("o3dsim")))
        .or_else(|| set("HOME").map(|h| h.join(".local").join("share").join("o3dsim")))
}

/// Where a data item (`onnxruntime/libonnxruntime.so`, `minilm`, `models/...`) is looked for,
/// first match wins:
/// 1. `$O3DSIM_HOME/<rel>` when `O3DSIM_HOME` is set (no fallback: a set home is authoritative);
/// 2. `$O3DSIM_CACHE/<rel>` when `O3DSIM_CACHE` is set (the fetch scripts' older variable);
/// 3. the XDG default home (see [`o3dsim_home`]) when the item is there;
/// 4. a source checkout's `<repo>/.cache/<rel>` (and `<repo>/../shared/<rel>` for `models/`),
///    when this binary runs from the checkout it was built in and the item is there;
/// 5. else the XDG default home, so that "not found" errors name where to install it.
pub fn data_path(rel: impl AsRef<Path>) -> PathBuf {
    data_path_from(rel.as_ref(), &|k| std::env::var_os(k), &source_checkout_candidates)
}

/// [`data_path`] over an arbitrary environment and source-checkout candidates.
fn data_path_from(
    rel: &Path,
    env: &dyn Fn(&str) -> Option<OsString>,
    checkout: &dyn Fn(&Path) -> Vec<PathBuf>,
) -> PathBuf {
    let set = |k: &str| env(k).filter(|v| !v.is_empty()).map(PathBuf::from);
    if let Some(home) = set(HOME_ENV) {
        return home.join(rel);
    }
    if let Some(cache) = set("O3DSIM_CACHE") {
        return cache.join(rel);
    }
    let home = home_from(env).map(|h| h.join(rel));
    if let Some(h) = home.as_ref().filter(|h| h.exists()) {
        return h.clone();
    }
    let candidates = checkout(rel);
    if let Some(c) = candidates.iter().find(|c| c.exists()) {
        return c.clone();
    }
    home.or_else(|| candidates.into_iter().next()).unwrap_or_else(|| rel.to_path_buf())
}

/// The source checkout's places for a data item: `<repo>/.cache/<rel>`, plus
/// `<repo>/../shared/<rel>` for `models/...`. Empty when the checkout this binary was built in
/// is gone (an installed binary), so that no build-folder path leaks into an installation.
fn source_checkout_candidates(rel: &Path) -> Vec<PathBuf> {
    let root = repo_root();
    if !root.join("Cargo.toml").is_file() {
        return Vec::new();
    }
    let mut out = vec![root.join(".cache").join(rel)];
    if rel.starts_with("models") {
        out.push(root.join("..").join("shared").join(rel));
    }
    out
}

/// Expands a configured path that starts with `$O3DSIM_HOME/` or `${O3DSIM_HOME}/` to
/// [`data_path`] of the rest (parameter files name models that way); `None` for other paths.
pub fn expand_home(configured: &str) -> Option<PathBuf> {
    ["$O3DSIM_HOME/", "${O3DSIM_HOME}/"].iter().find_map(|prefix| configured.strip_prefix(prefix)).map(data_path)
}

/// The repository root this crate was compiled in (two folders above its manifest): the
/// source-checkout fallback of [`data_path`] and the base of relative model paths in tests.
/// It does not exist for an installed binary.
pub fn repo_root() -> PathBuf {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    manifest.parent().and_then(Path::parent).map_or_else(|| manifest.join("..").join(".."), Path::to_path_buf)
}

/// Where the ONNX Runtime library is looked for: `$ORT_DYLIB_PATH` if set, else
/// [`data_path`]`("onnxruntime/libonnxruntime.so")` (filled by `scripts/fetch_onnxruntime.sh`).
pub fn ort_library_path() -> PathBuf {
    match std::env::var_os("ORT_DYLIB_PATH") {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => data_path(Path::new("onnxruntime").join(ORT_LIBRARY_FILE)),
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
    env.as_ref().map_err(|message| PerceptionError::OrtLibraryLoad { path, message: message.clone() })
}

/// Which ONNX Runtime execution provider a session asks for (`execution_provider` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExecutionProviderKind {
    /// The CPU provider (always present).
    #[default]
    Cpu,
    /// NVIDIA CUDA (needs the `onnxruntime-gpu` library, `scripts/fetch_onnxruntime.sh --gpu`).
    Cuda,
    /// NVIDIA TensorRT (same library; falls back to CUDA, then CPU, per node inside ONNX Runtime).
    Tensorrt,
}

impl ExecutionProviderKind {
    /// The provider's name as ONNX Runtime lists it (`GetAvailableProviders`).
    pub fn ort_name(self) -> &'static str {
        match self {
            Self::Cpu => "CPUExecutionProvider",
            Self::Cuda => "CUDAExecutionProvider",
            Self::Tensorrt => "TensorrtExecutionProvider",
        }
    }
}

/// Graph optimisation level of a session (`graph_optimization` parameter).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GraphOptimization {
    /// No graph rewrites.
    Disable,
    /// Constant folding, redundant-node removal, simple fusions.
    Basic,
    /// Basic plus the extended (provider-specific) fusions.
    Extended,
    /// Everything, including layout optimisation (NCHWc on the CPU); ONNX Runtime's default.
    #[default]
    All,
}

/// How ONNX Runtime sessions are made: threads, spinning, graph optimisation, execution
/// provider. One value serves every role of a pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionOptions {
    /// Intra-op threads per session; 0 = ONNX Runtime's default (one per core).
    pub intra_threads: usize,
    /// Inter-op threads (parallel execution of independent nodes); 0 = sequential execution.
    pub inter_threads: usize,
    /// Whether idle pool threads spin before sleeping (burns a core between runs).
    pub spinning: bool,
    /// Graph optimisation level.
    pub graph_optimization: GraphOptimization,
    /// Execution provider asked for; the CPU is the fallback when it is not in the library.
    pub execution_provider: ExecutionProviderKind,
    /// GPU index for the CUDA and TensorRT providers.
    pub device_id: i32,
}

impl Default for SessionOptions {
    fn default() -> Self {
        Self::threads(0)
    }
}

impl SessionOptions {
    /// CPU sessions with `intra_threads` threads (0 = ONNX Runtime's choice), no spinning.
    pub const fn threads(intra_threads: usize) -> Self {
        Self {
            intra_threads,
            inter_threads: 0,
            spinning: false,
            graph_optimization: GraphOptimization::All,
            execution_provider: ExecutionProviderKind::Cpu,
            device_id: 0,
        }
    }
}

impl From<usize> for SessionOptions {
    fn from(intra_threads: usize) -> Self {
        Self::threads(intra_threads)
    }
}

impl From<&SessionOptions> for SessionOptions {
    fn from(opts: &SessionOptions) -> Self {
        *opts
    }
}

/// Whether the loaded ONNX Runtime library has an execution provider (by its ORT name).
pub fn provider_available(kind: ExecutionProviderKind) -> Result<bool> {
    if kind == ExecutionProviderKind::Cpu {
        return Ok(true);
    }
    environment()?;
    let ort_err = |e: ort::Error| PerceptionError::Ort { role: "runtime", message: e.to_string() };
    use ort::ep::ExecutionProvider as _;
    match kind {
        ExecutionProviderKind::Cpu => Ok(true),
        ExecutionProviderKind::Cuda => ort::ep::CUDA::is_available().map_err(ort_err),
        ExecutionProviderKind::Tensorrt => ort::ep::TensorRT::is_available().map_err(ort_err),
    }
}

/// A session builder with `opts` applied; returns the provider actually used (the CPU when the
/// one asked for is not in the loaded library or fails to register, with a warning).
fn session_builder(
    role: &'static str,
    env: &Environment,
    opts: &SessionOptions,
) -> Result<(ort::session::builder::SessionBuilder, ExecutionProviderKind)> {
    use ort::session::builder::GraphOptimizationLevel as L;
    let ort_err = |e: String| PerceptionError::Ort { role, message: e };
    let base = || -> Result<ort::session::builder::SessionBuilder> {
        let mut b = Session::builder(env).map_err(|e| ort_err(e.to_string()))?;
        if opts.intra_threads > 0 {
            b = b.with_intra_threads(opts.intra_threads).map_err(|e| ort_err(e.to_string()))?;
        }
        if opts.inter_threads > 0 {
            b = b.with_parallel_execution(true).map_err(|e| ort_err(e.to_string()))?;
            b = b.with_inter_threads(opts.inter_threads).map_err(|e| ort_err(e.to_string()))?;
        }
        let level = match opts.graph_optimization {
            GraphOptimization::Disable => L::Disable,
            GraphOptimization::Basic => L::Level1,
            GraphOptimization::Extended => L::Level2,
            GraphOptimization::All => L::All,
        };
        b = b.with_optimization_level(level).map_err(|e| ort_err(e.to_string()))?;
        b = b.with_intra_op_spinning(opts.spinning).map_err(|e| ort_err(e.to_string()))?;
        b.with_inter_op_spinning(opts.spinning).map_err(|e| ort_err(e.to_string()))
    };
    let builder = base()?;
    let kind = opts.execution_provider;
    if kind == ExecutionProviderKind::Cpu {
        return Ok((builder, kind));
    }
    if !provider_available(kind)? {
        tracing::warn!(
            role,
            provider = kind.ort_name(),
            library = %ort_library_path().display(),
            "execution provider not in the loaded ONNX Runtime library; falling back to the CPU \
             (scripts/fetch_onnxruntime.sh --gpu fetches the GPU build)"
        );
        return Ok((builder, ExecutionProviderKind::Cpu));
    }
    let dispatch = match kind {
        ExecutionProviderKind::Cuda => ort::ep::CUDA::default().with_device_id(opts.device_id).build(),
        _ => ort::ep::TensorRT::default().with_device_id(opts.device_id).build(),
    };
    match builder.with_execution_providers([dispatch.error_on_failure()]) {
        Ok(b) => Ok((b, kind)),
        Err(e) => {
            // A GPU build without a usable GPU (driver, CUDA/cuDNN libraries): the CPU still works.
            tracing::warn!(
                role,
                provider = kind.ort_name(),
                "execution provider failed to register ({e}); falling back to the CPU"
            );
            Ok((base()?, ExecutionProviderKind::Cpu))
        }
    }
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
    provider: ExecutionProviderKind,
}

impl OrtModel {
    /// Opens `path` for `role` and checks that every required input and output exists with
    /// the required rank. `session` is a [`SessionOptions`] or just the intra-op thread count
    /// (0 lets ONNX Runtime choose); a provider missing from the library falls back to the CPU.
    pub fn open(
        role: &'static str,
        path: &Path,
        inputs: &[PortSpec],
        outputs: &[PortSpec],
        session: impl Into<SessionOptions>,
    ) -> Result<Self> {
        let opts = &session.into();
        if !path.is_file() {
            return Err(PerceptionError::ModelMissing { role, path: path.to_path_buf() });
        }
        let env = environment()?;
        let (mut builder, provider) = session_builder(role, env, opts)?;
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
        let input_types: HashMap<String, (Option<TensorElementType>, Vec<i64>)> =
            session.inputs().iter().map(|o| (o.name().to_string(), describe(o.dtype()))).collect();
        let output_types: HashMap<String, (Option<TensorElementType>, Vec<i64>)> =
            session.outputs().iter().map(|o| (o.name().to_string(), describe(o.dtype()))).collect();
        let output_names = session.outputs().iter().map(|o| o.name().to_string()).collect();
        let check = |kind: &str,
                     have: &HashMap<String, (Option<TensorElementType>, Vec<i64>)>,
                     want: &[PortSpec]|
         -> Result<()> {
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
        tracing::info!(role, path = %path.display(), provider = provider.ort_name(), "opened ONNX model");
        Ok(Self { role, path: path.to_path_buf(), session: Mutex::new(session), input_types, output_names, provider })
    }

    /// The execution provider the session runs on (the CPU after a fallback).
    pub fn provider(&self) -> ExecutionProviderKind {
        self.provider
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
        let mut session =
            self.session.lock().map_err(|_| PerceptionError::Ort { role, message: "session mutex poisoned".into() })?;
        let result = session.run(values).map_err(ort_err)?;
        let mut out = HashMap::new();
        for name in outputs {
            let value = result.get(name).ok_or_else(|| self.mismatch(format!("run produced no output `{name}`")))?;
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
            out.insert(
                (*name).to_string(),
                array.into_dimensionality::<IxDyn>().map_err(|e| self.mismatch(e.to_string()))?,
            );
        }
        Ok(out)
    }
}

/// Takes one named output out of a [`OrtModel::run`] result.
pub(crate) fn take(map: &mut HashMap<String, ArrayD<f32>>, model: &OrtModel, name: &str) -> Result<ArrayD<f32>> {
    map.remove(name).ok_or_else(|| model.mismatch(format!("missing output `{name}`")))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A fresh scratch folder under the system temp dir (perception has no tempfile dependency).
    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("o3dsim_runtime_{}_{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).expect("scratch dir");
        d
    }

    fn env_of(vars: &'static [(&'static str, &'static str)]) -> impl Fn(&str) -> Option<OsString> {
        move |k| vars.iter().find(|(n, _)| *n == k).map(|(_, v)| OsString::from(v))
    }

    #[test]
    fn home_is_o3dsim_home_then_xdg_then_local_share() {
        let all = env_of(&[("O3DSIM_HOME", "/opt/o3"), ("XDG_DATA_HOME", "/x"), ("HOME", "/h")]);
        assert_eq!(home_from(&all), Some(PathBuf::from("/opt/o3")));
        let xdg = env_of(&[("O3DSIM_HOME", ""), ("XDG_DATA_HOME", "/x"), ("HOME", "/h")]);
        assert_eq!(home_from(&xdg), Some(PathBuf::from("/x/o3dsim")));
        let plain = env_of(&[("HOME", "/h")]);
        assert_eq!(home_from(&plain), Some(PathBuf::from("/h/.local/share/o3dsim")));
        assert_eq!(home_from(&env_of(&[])), None);
    }

    #[test]
    fn a_set_home_wins_and_has_no_fallback() {
        let dir = scratch("set_home");
        let checkout = dir.join("checkout/.cache/minilm");
        std::fs::create_dir_all(&checkout).expect("mkdir");
        let c = checkout.clone();
        let candidates = move |_: &Path| vec![c.clone()];
        // O3DSIM_HOME set but empty of the item: still the home path (errors name it), not the checkout.
        let env = env_of(&[("O3DSIM_HOME", "/nonexistent/o3"), ("HOME", "/h")]);
        assert_eq!(data_path_from(Path::new("minilm"), &env, &candidates), PathBuf::from("/nonexistent/o3/minilm"));
        let env = env_of(&[("O3DSIM_CACHE", "/c"), ("HOME", "/h")]);
        assert_eq!(data_path_from(Path::new("minilm"), &env, &candidates), PathBuf::from("/c/minilm"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn unset_home_prefers_an_installed_item_then_the_checkout_then_names_the_home() {
        let dir = scratch("unset_home");
        let home = dir.join("home");
        let checkout = dir.join("checkout/.cache/minilm");
        std::fs::create_dir_all(&checkout).expect("mkdir");
        let c = checkout.clone();
        let candidates = move |_: &Path| vec![c.clone()];
        let h = home.to_string_lossy().into_owned();
        let env = move |k: &str| (k == "HOME").then(|| OsString::from(&h));
        // Not installed: the checkout's copy.
        assert_eq!(data_path_from(Path::new("minilm"), &env, &candidates), checkout);
        // Installed in the XDG default home: that copy, before the checkout's.
        let installed = home.join(".local/share/o3dsim/minilm");
        std::fs::create_dir_all(&installed).expect("mkdir");
        assert_eq!(data_path_from(Path::new("minilm"), &env, &candidates), installed);
        // Neither (an installed binary, checkout gone): the home path, for the error message.
        let none = |_: &Path| Vec::new();
        let want = home.join(".local/share/o3dsim/onnxruntime/x.so");
        assert_eq!(data_path_from(Path::new("onnxruntime/x.so"), &env, &none), want);
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn only_home_prefixed_paths_expand() {
        assert!(expand_home("models/a.onnx").is_none());
        assert!(expand_home("/abs/$O3DSIM_HOME/a.onnx").is_none());
        let a = expand_home("$O3DSIM_HOME/models/centernet/a.onnx").expect("expanded");
        let b = expand_home("${O3DSIM_HOME}/models/centernet/a.onnx").expect("expanded");
        assert_eq!(a, b);
        assert!(a.ends_with("models/centernet/a.onnx"), "{}", a.display());
    }
}
