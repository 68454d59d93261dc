//! perception: each RGB(-D) frame becomes object instances (box, mask, label, score, CLIP
//! and DINOv2 embeddings, label text embedding), as in O3D-SIM's front end.
//!
//! One role per model, each behind a small trait: [`tagger::Tagger`] (RAM),
//! [`detector::Detector`] (Grounding DINO, CenterNet), [`segmenter::Segmenter`] (SAM, or
//! box + depth), [`embed::ImageEmbedder`] (CLIP image, DINOv2), [`text::TextEncoder`]
//! (CLIP text, MiniLM). ONNX models run in ONNX Runtime loaded from `ORT_DYLIB_PATH` or
//! `<repo>/.cache/onnxruntime/libonnxruntime.so` (`scripts/fetch_onnxruntime.sh`).
//! [`pipeline::Perceiver`] wires the roles from `params/perception.yaml`.

pub mod config;
pub mod detector;
pub mod embed;
pub mod error;
pub mod gt;
pub mod overlay;
pub mod pipeline;
pub mod preprocess;
pub mod runtime;
pub mod segmenter;
pub mod tagger;
pub mod text;
pub mod types;

pub use config::{DetectorKind, PerceptionParams};
pub use error::{PerceptionError, Result};
pub use gt::{
    depth_component_mask, depth_component_masks, detections_from_instance_boxes, detections_from_instance_ids, BoxMask,
    BoxModeParams,
};
pub use overlay::{draw_overlay, summarize, DetectionSummary, FrameSummary};
pub use pipeline::{Perceiver, RoleTimings, SharedTextEncoder};
pub use text::{CachedTextEncoder, ClipTextEncoder, ClipTokenizer, MiniLmEncoder, TextEncoder};
pub use types::{Detection, Mask};
