//! Synthetic indoor scenes with exact ground truth, the embedded demo bag, and the evaluation
//! harness of o3dsim.
//!
//! A seed fixes a furnished room ([`layout`]): walls with doorways, floor, ceiling and furniture
//! built from parry3d primitives, with several instances of some classes placed so that ordinal
//! and relational commands ("the second chair from the left", "the chair between the table and
//! the sofa") have one right answer. [`render`] ray-casts it into Azure-Kinect-like colour,
//! registered depth (with the sensor's noise and holes) and instance-id images along a robot
//! trajectory ([`trajectory`]); [`writer`] stores them as a rosbag2 MCAP with the ground truth
//! (`scene.json`) and a query set built from the geometry ([`queries`]). [`eval`] scores any
//! mapping + command pipeline against that truth; [`oracle`] is a reference pipeline that reads
//! the truth channels, so the harness itself can be checked end to end.

pub mod config;
pub mod demo;
pub mod eval;
pub mod fixture;
pub mod floorplan;
pub mod layout;
pub mod oracle;
pub mod queries;
pub mod render;
pub mod trajectory;
pub mod truth;
pub mod writer;

pub use config::SynthConfig;
pub use demo::{ensure_demo, DEMO_SEED};
pub use eval::{evaluate_scene, EvalReport, GoalOutcome, MapInstance, MapSummary, Pipeline, SceneReport};
pub use queries::{generate_queries, Query, QueryKind, QuerySet, QueryStep};
pub use truth::{SceneTruth, TruthObject, Viewpoint};
pub use writer::{generate_scene, SceneOutput};

use std::path::PathBuf;

/// Why a scene could not be generated, stored, loaded or evaluated.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    /// A file or folder could not be created, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The bag could not be written or read back.
    #[error(transparent)]
    Bag(#[from] o3dsim_kit::bag::BagError),
    /// A JSON file is malformed or could not be encoded.
    #[error("{path}: {source}")]
    Json {
        /// The file.
        path: PathBuf,
        /// The parser's error.
        source: serde_json::Error,
    },
    /// A configuration value is out of range.
    #[error("invalid synth configuration: {0}")]
    Config(String),
    /// The layout could not be built (furniture overlaps or leaves the room).
    #[error("layout for seed {seed}: {detail}")]
    Layout {
        /// The seed.
        seed: u64,
        /// What went wrong.
        detail: String,
    },
    /// A pipeline stage failed in a way that stops the whole scene (not one query).
    #[error("pipeline {stage}: {detail}")]
    Pipeline {
        /// `build` or `command`.
        stage: &'static str,
        /// The pipeline's own message.
        detail: String,
    },
}

impl SynthError {
    /// An I/O error on `path`.
    pub(crate) fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> SynthError {
        let path = path.into();
        move |source| SynthError::Io { path, source }
    }
    /// A JSON error on `path`.
    pub(crate) fn json(path: impl Into<PathBuf>) -> impl FnOnce(serde_json::Error) -> SynthError {
        let path = path.into();
        move |source| SynthError::Json { path, source }
    }
}
