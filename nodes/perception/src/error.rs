//! The one error type of the perception library.

use std::path::PathBuf;

/// Everything that can go wrong while loading or running the perception models.
#[derive(Debug, thiserror::Error)]
pub enum PerceptionError {
    /// The ONNX Runtime shared library was not found where we looked.
    #[error("ONNX Runtime library not found at {path} (set ORT_DYLIB_PATH, or run scripts/fetch_onnxruntime.sh)")]
    OrtLibraryMissing {
        /// The path that was tried.
        path: PathBuf,
    },
    /// The ONNX Runtime library exists but could not be loaded or initialised.
    #[error("ONNX Runtime library at {path} could not be loaded: {message}")]
    OrtLibraryLoad {
        /// The library path.
        path: PathBuf,
        /// What ONNX Runtime or the loader said.
        message: String,
    },
    /// A model file (or its side file: labels, tokenizer) is missing.
    #[error("{role}: model file not found: {path}")]
    ModelMissing {
        /// The model role ("detector", "clip_image", ...).
        role: &'static str,
        /// The path that was tried.
        path: PathBuf,
    },
    /// The model's inputs or outputs do not match what its role needs.
    #[error("{role}: model {path} does not fit its role: {detail}")]
    ModelMismatch {
        /// The model role.
        role: &'static str,
        /// The model path.
        path: PathBuf,
        /// What was expected and what was found.
        detail: String,
    },
    /// ONNX Runtime failed while building a session or running a model.
    #[error("{role}: ONNX Runtime error: {message}")]
    Ort {
        /// The model role.
        role: &'static str,
        /// What ONNX Runtime said.
        message: String,
    },
    /// The candle (MiniLM) backend failed.
    #[error("{role}: candle error: {message}")]
    Candle {
        /// The model role.
        role: &'static str,
        /// What candle said.
        message: String,
    },
    /// A tokenizer could not be loaded or failed on a string.
    #[error("tokenizer {path}: {message}")]
    Tokenizer {
        /// Tokenizer file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The parameter file is missing or malformed.
    #[error("params {path}: {message}")]
    Params {
        /// The parameter file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A caller passed an image (or depth image) of the wrong size.
    #[error("bad input: {0}")]
    BadInput(String),
    /// Reading a side file failed.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
}

/// Result alias for the perception library.
pub type Result<T> = std::result::Result<T, PerceptionError>;
