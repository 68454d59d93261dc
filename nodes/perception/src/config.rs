//! Parameters of the perception pipeline, read from `params/perception.yaml`
//! (ROS 2 parameter-file form: `perception: ros__parameters: ...`).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::error::{PerceptionError, Result};
use crate::runtime::{ExecutionProviderKind, GraphOptimization, SessionOptions};

/// Which detector produces the boxes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DetectorKind {
    /// Closed-set CenterNet (COCO-80), the one real detector available here.
    #[default]
    Centernet,
    /// Text-prompted Grounding DINO, prompted with the tagger's tags.
    GroundingDino,
    /// No detector: detections come from a simulator's instance image (see `gt` module).
    GroundTruth,
}

/// Tagger (RAM-style multi-label classifier) settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct TaggerParams {
    /// ONNX model path (image -> tag logits); empty = no tagger.
    pub model_path: String,
    /// Tag list, one tag per line, index = logit index.
    pub tags_path: String,
    /// Square input side in pixels.
    pub input_size_px: u32,
    /// Sigmoid probability above which a tag is kept.
    pub threshold: f32,
    /// Tags never used as prompts, on top of the built-in wall/floor/ceiling/office.
    pub drop_tags: Vec<String>,
    /// Classes always added to the prompt.
    pub add_classes: Vec<String>,
}

/// Grounding DINO settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct GroundingDinoParams {
    /// ONNX model path.
    pub model_path: String,
    /// BERT tokenizer.json (bert-base-uncased vocabulary).
    pub tokenizer_path: String,
    /// Input height in pixels.
    pub input_height_px: u32,
    /// Input width in pixels.
    pub input_width_px: u32,
    /// Maximum prompt length in tokens (the export's text length).
    pub max_text_len: usize,
}

/// CenterNet settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct CenternetParams {
    /// ONNX model path.
    pub model_path: String,
    /// Class names, one a line, index = class id.
    pub labels_path: String,
    /// Square input side in pixels.
    pub input_size_px: u32,
    /// Minimum score kept (CenterNet scores are low: 0.3..0.55 on true objects).
    pub score_threshold: f32,
}

/// SAM settings (image encoder + prompt decoder).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct SamParams {
    /// Image encoder ONNX path; empty = no SAM (box mask refined by depth).
    pub encoder_path: String,
    /// Prompt decoder ONNX path (official SAM export).
    pub decoder_path: String,
    /// Long side of the encoder input in pixels.
    pub input_size_px: u32,
}

/// Image-embedding model settings (CLIP image tower or DINOv2).
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct ImageEmbedderParams {
    /// ONNX model path; empty = role off.
    pub model_path: String,
    /// Square crop side in pixels fed to the model.
    pub input_size_px: u32,
    /// Shortest side after resize, before the centre crop.
    pub resize_px: u32,
}

/// CLIP text tower settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct ClipTextParams {
    /// ONNX model path; empty = use MiniLM for text.
    pub model_path: String,
    /// Context length in tokens.
    pub context_length: usize,
}

/// MiniLM sentence-encoder settings.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct MinilmParams {
    /// Folder with config.json, model.safetensors, tokenizer.json; empty = `$O3DSIM_MINILM_DIR`
    /// or `$O3DSIM_HOME/minilm` (see [`crate::runtime::data_path`]).
    pub model_dir: String,
    /// Whether to compute label text embeddings at all.
    pub enabled: bool,
}

/// All perception parameters.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default)]
pub struct PerceptionParams {
    /// Which detector to run.
    pub detector: DetectorKind,
    /// Minimum box score kept (Grounding DINO box threshold; CenterNet score threshold).
    pub box_threshold: f32,
    /// Minimum token score for a token to join a Grounding DINO phrase.
    pub text_threshold: f32,
    /// IoU above which the lower-scored of two boxes of one label is dropped.
    pub nms_iou_threshold: f32,
    /// Whether NMS also suppresses across labels.
    pub nms_class_agnostic: bool,
    /// Most detections kept per frame.
    pub max_detections: usize,
    /// Detections whose mask has fewer pixels are dropped.
    pub min_mask_px: usize,
    /// Depth band (metres) around the box's median depth kept in the depth-refined mask.
    pub depth_band_m: f32,
    /// Whether crops are box crops (the paper's run script) or mask crops on black.
    pub embed_mask_crops: bool,
    /// Frames a map build perceives at once, each on its own thread with its own models (the
    /// networks' throughput on a few cores: two single-threaded CenterNet sessions beat one
    /// two-threaded); 0 and 1 = one perception thread beside fusion.
    pub workers: usize,
    /// ONNX Runtime intra-op threads per session; 0 = runtime default.
    pub intra_threads: usize,
    /// ONNX Runtime inter-op threads (parallel execution of independent graph nodes); 0 = sequential.
    pub inter_threads: usize,
    /// Whether idle ONNX Runtime pool threads spin before sleeping.
    pub ort_spinning: bool,
    /// ONNX Runtime graph optimisation level.
    pub graph_optimization: GraphOptimization,
    /// Execution provider asked for (`cpu`, `cuda`, `tensorrt`); the CPU when the library lacks it.
    pub execution_provider: ExecutionProviderKind,
    /// GPU index for the CUDA and TensorRT providers.
    pub device_id: i32,
    /// Only these labels are kept (empty = all); matched after lower-casing.
    pub keep_labels: Vec<String>,
    /// Tagger role.
    pub tagger: TaggerParams,
    /// Text-prompted detector role.
    pub grounding_dino: GroundingDinoParams,
    /// Closed-set detector role.
    pub centernet: CenternetParams,
    /// Segmenter role.
    pub sam: SamParams,
    /// CLIP image tower role.
    pub clip_image: ImageEmbedderParams,
    /// CLIP text tower role.
    pub clip_text: ClipTextParams,
    /// DINOv2 role.
    #[serde(deserialize_with = "dinov2_section")]
    pub dinov2: ImageEmbedderParams,
    /// MiniLM text role (used when no CLIP text tower is configured).
    pub minilm: MinilmParams,
    /// Folder that relative paths are resolved against (set by the loader, not the file).
    #[serde(skip)]
    pub base_dir: PathBuf,
}

// Each section's defaults are its documented values, so a section given with only some keys
// (say `tagger: {model_path: ...}`) keeps the others at their defaults, not at zero.
impl Default for TaggerParams {
    fn default() -> Self {
        Self {
            model_path: String::new(),
            tags_path: String::new(),
            input_size_px: 384,
            threshold: 0.68,
            drop_tags: Vec::new(),
            add_classes: Vec::new(),
        }
    }
}

impl Default for GroundingDinoParams {
    fn default() -> Self {
        Self {
            model_path: String::new(),
            tokenizer_path: String::new(),
            input_height_px: 800,
            input_width_px: 1200,
            max_text_len: 256,
        }
    }
}

impl Default for CenternetParams {
    fn default() -> Self {
        Self {
            // Installed: $O3DSIM_HOME/models/...; a source checkout falls back to ../shared/models.
            model_path: "$O3DSIM_HOME/models/centernet/centernet_mobilenetv3_coco80.onnx".into(),
            labels_path: "$O3DSIM_HOME/models/centernet/labels.txt".into(),
            input_size_px: 512,
            score_threshold: 0.25,
        }
    }
}

impl Default for SamParams {
    fn default() -> Self {
        Self { encoder_path: String::new(), decoder_path: String::new(), input_size_px: 1024 }
    }
}

impl Default for ImageEmbedderParams {
    /// The CLIP image tower's: 224 px crop of a 224 px resize.
    fn default() -> Self {
        Self { model_path: String::new(), input_size_px: 224, resize_px: 224 }
    }
}

impl ImageEmbedderParams {
    /// DINOv2's defaults: 224 px centre crop of a 256 px resize.
    fn dinov2() -> Self {
        Self { resize_px: 256, ..Self::default() }
    }
}

/// The `dinov2:` section, missing keys filled with DINOv2's defaults (not CLIP's).
fn dinov2_section<'de, D: serde::Deserializer<'de>>(d: D) -> std::result::Result<ImageEmbedderParams, D::Error> {
    #[derive(Deserialize)]
    #[serde(deny_unknown_fields)]
    struct Partial {
        model_path: Option<String>,
        input_size_px: Option<u32>,
        resize_px: Option<u32>,
    }
    let p = Partial::deserialize(d)?;
    let base = ImageEmbedderParams::dinov2();
    Ok(ImageEmbedderParams {
        model_path: p.model_path.unwrap_or(base.model_path),
        input_size_px: p.input_size_px.unwrap_or(base.input_size_px),
        resize_px: p.resize_px.unwrap_or(base.resize_px),
    })
}

impl Default for ClipTextParams {
    fn default() -> Self {
        Self { model_path: String::new(), context_length: 77 }
    }
}

impl Default for MinilmParams {
    fn default() -> Self {
        Self { model_dir: String::new(), enabled: true }
    }
}

impl Default for PerceptionParams {
    fn default() -> Self {
        Self {
            detector: DetectorKind::Centernet,
            box_threshold: 0.40,
            text_threshold: 0.32,
            nms_iou_threshold: 0.5,
            nms_class_agnostic: false,
            max_detections: 50,
            min_mask_px: 50,
            depth_band_m: 0.35,
            embed_mask_crops: false,
            workers: 1,
            intra_threads: 0,
            inter_threads: 0,
            ort_spinning: false,
            graph_optimization: GraphOptimization::All,
            execution_provider: ExecutionProviderKind::Cpu,
            device_id: 0,
            keep_labels: Vec::new(),
            tagger: TaggerParams::default(),
            grounding_dino: GroundingDinoParams::default(),
            centernet: CenternetParams::default(),
            sam: SamParams::default(),
            clip_image: ImageEmbedderParams::default(),
            clip_text: ClipTextParams::default(),
            dinov2: ImageEmbedderParams::dinov2(),
            minilm: MinilmParams::default(),
            base_dir: PathBuf::from("."),
        }
    }
}

#[derive(Deserialize)]
struct RosFile {
    perception: RosNode,
}

#[derive(Deserialize)]
struct RosNode {
    #[serde(rename = "ros__parameters")]
    ros_parameters: PerceptionParams,
}

impl PerceptionParams {
    /// The ONNX Runtime session options of every role.
    pub fn session_options(&self) -> SessionOptions {
        SessionOptions {
            intra_threads: self.intra_threads,
            inter_threads: self.inter_threads,
            spinning: self.ort_spinning,
            graph_optimization: self.graph_optimization,
            execution_provider: self.execution_provider,
            device_id: self.device_id,
        }
    }

    /// Parses ROS 2 parameter-file YAML; relative paths resolve against `base_dir`.
    pub fn from_yaml_str(text: &str, base_dir: &Path) -> std::result::Result<Self, serde_norway::Error> {
        let file: RosFile = serde_norway::from_str(text)?;
        let mut params = file.perception.ros_parameters;
        params.base_dir = base_dir.to_path_buf();
        Ok(params)
    }

    /// Reads a parameter file; relative paths resolve against the folder above the file's
    /// folder (the repository root for `params/perception.yaml`).
    pub fn from_yaml_file(path: &Path) -> Result<Self> {
        let text =
            std::fs::read_to_string(path).map_err(|source| PerceptionError::Io { path: path.to_path_buf(), source })?;
        let base = path.parent().and_then(Path::parent).map(Path::to_path_buf).unwrap_or_else(|| PathBuf::from("."));
        let base = if base.as_os_str().is_empty() { PathBuf::from(".") } else { base };
        Self::from_yaml_str(&text, &base)
            .map_err(|e| PerceptionError::Params { path: path.to_path_buf(), message: e.to_string() })
    }

    /// Resolves a configured path: `None` for an empty string (role off), `$O3DSIM_HOME/...`
    /// through [`crate::runtime::expand_home`], absolute paths as they are, relative ones
    /// against `base_dir`.
    pub fn resolve(&self, configured: &str) -> Option<PathBuf> {
        if configured.trim().is_empty() {
            return None;
        }
        if let Some(p) = crate::runtime::expand_home(configured) {
            return Some(p);
        }
        let p = Path::new(configured);
        Some(if p.is_absolute() { p.to_path_buf() } else { self.base_dir.join(p) })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn session_options_come_from_the_parameters() {
        let text = "perception:\n  ros__parameters:\n    intra_threads: 2\n    inter_threads: 1\n    ort_spinning: true\n    graph_optimization: basic\n    execution_provider: cuda\n    device_id: 1\n";
        let o = PerceptionParams::from_yaml_str(text, Path::new(".")).expect("params").session_options();
        assert_eq!((o.intra_threads, o.inter_threads, o.spinning, o.device_id), (2, 1, true, 1));
        assert_eq!(
            (o.graph_optimization, o.execution_provider),
            (GraphOptimization::Basic, ExecutionProviderKind::Cuda)
        );
        let o = PerceptionParams::default().session_options();
        assert_eq!(
            (o.execution_provider, o.graph_optimization, o.spinning),
            (ExecutionProviderKind::Cpu, GraphOptimization::All, false)
        );
        // The repository's parameter file sets them all, on the CPU.
        let repo = crate::runtime::repo_root().join("params/perception.yaml");
        let text = std::fs::read_to_string(&repo).expect("params/perception.yaml");
        let o = PerceptionParams::from_yaml_str(&text, Path::new(".")).expect("repo params").session_options();
        assert_eq!(o.execution_provider, ExecutionProviderKind::Cpu);
        let bad = "perception:\n  ros__parameters:\n    execution_provider: opencl\n";
        assert!(PerceptionParams::from_yaml_str(bad, Path::new(".")).is_err());
    }

    #[test]
    fn partial_sections_keep_their_defaults() {
        let text = "perception:\n  ros__parameters:\n    tagger: {model_path: ram.onnx}\n    grounding_dino: {model_path: gd.onnx}\n    dinov2: {model_path: dino.onnx}\n    clip_image: {model_path: clip.onnx}\n";
        let p = PerceptionParams::from_yaml_str(text, Path::new(".")).expect("params");
        assert_eq!((p.tagger.model_path.as_str(), p.tagger.threshold, p.tagger.input_size_px), ("ram.onnx", 0.68, 384));
        assert_eq!((p.grounding_dino.max_text_len, p.grounding_dino.input_width_px), (256, 1200));
        assert_eq!((p.dinov2.model_path.as_str(), p.dinov2.input_size_px, p.dinov2.resize_px), ("dino.onnx", 224, 256));
        assert_eq!((p.clip_image.input_size_px, p.clip_image.resize_px), (224, 224));
        let d = PerceptionParams::default();
        assert_eq!((d.dinov2.resize_px, d.centernet.input_size_px, d.minilm.enabled), (256, 512, true));
        // A misspelt key in the DINOv2 section is refused, not ignored.
        let bad = "perception:\n  ros__parameters:\n    dinov2: {resize: 256}\n";
        assert!(PerceptionParams::from_yaml_str(bad, Path::new(".")).is_err());
    }

    #[test]
    fn default_model_paths_live_in_the_data_folder_not_the_working_directory() {
        let d = PerceptionParams { base_dir: PathBuf::from("/somewhere/else"), ..PerceptionParams::default() };
        let model = d.resolve(&d.centernet.model_path).expect("a default detector model");
        assert!(!model.starts_with("/somewhere/else"), "{}", model.display());
        assert!(model.ends_with("models/centernet/centernet_mobilenetv3_coco80.onnx"), "{}", model.display());
        let labels = d.resolve(&d.centernet.labels_path).expect("default labels");
        assert!(labels.ends_with("models/centernet/labels.txt"), "{}", labels.display());
        // Other relative paths still resolve against the params file's base folder.
        assert_eq!(d.resolve("m.onnx"), Some(PathBuf::from("/somewhere/else/m.onnx")));
    }
}
