//! The offline pipeline every CLI command shares: bag → synchronised posed frames → perception
//! (networks, or ground truth from a simulator's instance ids) → O3D-SIM fusion → map.
//! The online `map_builder` node runs the same libraries on iceoryx2 frames.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use map_builder::{FusionParams, FusionStats, Progress};
use o3dsim_kit::bag::BagReader;
use o3dsim_msgs::map::Map;
use o3dsim_msgs::LabelTable;
use perception::{DetectorKind, PerceptionParams, Perceiver};
use rgbd_ingest::SyncConfig;

/// Where the parameters live unless given: `<repo>/params/`, found from the working directory.
pub fn default_params_dir() -> PathBuf {
    PathBuf::from("params")
}

/// How to build a map from a bag.
#[derive(Debug, Clone)]
pub struct BuildConfig {
    /// `perception.yaml`.
    pub perception_params: PathBuf,
    /// `map_builder.yaml` (defaults when `None`).
    pub map_params: Option<PathBuf>,
    /// Use the bag's ground-truth instance ids instead of the detector; `None` = when present.
    pub ground_truth: Option<bool>,
    /// Fuse at most this many frames.
    pub max_frames: Option<usize>,
}

impl Default for BuildConfig {
    fn default() -> Self {
        Self { perception_params: default_params_dir().join("perception.yaml"), map_params: None, ground_truth: None, max_frames: None }
    }
}

/// The ground-truth label table of a bag (`/semantic/labels`), empty when absent.
pub fn label_table(bag: &BagReader) -> anyhow::Result<HashMap<u32, String>> {
    let mut out = HashMap::new();
    for (_, t) in bag.read_topic::<LabelTable>(o3dsim_kit::import::topics::LABELS)? {
        out.extend(t.ids.into_iter().zip(t.labels));
    }
    Ok(out)
}

/// Loads the perception front end; in ground-truth mode only its text encoder is loaded.
pub fn perceiver(path: &Path, ground_truth: bool) -> anyhow::Result<Perceiver> {
    let mut params = PerceptionParams::from_yaml_file(path).with_context(|| format!("reading {}", path.display()))?;
    if ground_truth {
        params.detector = DetectorKind::GroundTruth;
    }
    Perceiver::from_params(params).context("loading the perception models")
}

/// Builds a map from a bag; `progress` is called after each fused frame.
pub fn build_map_from_bag(bag_path: &Path, cfg: &BuildConfig, mut progress: impl FnMut(&Progress)) -> anyhow::Result<(Map, FusionStats)> {
    let bag = BagReader::open(bag_path)?;
    let labels = label_table(&bag)?;
    let ground_truth = cfg.ground_truth.unwrap_or(!labels.is_empty());
    if ground_truth && labels.is_empty() {
        anyhow::bail!("{}: ground-truth mode needs a /semantic/labels label table", bag_path.display());
    }
    let perceiver = perceiver(&cfg.perception_params, ground_truth)?;
    let params = match &cfg.map_params {
        Some(p) => FusionParams::load(p).with_context(|| format!("reading {}", p.display()))?,
        None => FusionParams::default(),
    };
    let mut failures = 0usize;
    let sync = SyncConfig::default();
    let mut frame_iter = rgbd_ingest::frames_from_bag(&bag, &sync);
    let frames = frame_iter.by_ref().take(cfg.max_frames.unwrap_or(usize::MAX));
    let perceive = |f: &o3dsim_msgs::frame::PosedFrame| {
        let (w, h) = (f.intrinsics.width, f.intrinsics.height);
        let result = match (&f.instance_ids, ground_truth) {
            (Some(ids), true) => perceiver.perceive_ground_truth(ids, w, h, &labels),
            (None, true) => Ok(Vec::new()),
            (_, false) => perceiver.perceive(&f.color_rgb8, w, h, Some(&f.depth_m)),
        };
        result.unwrap_or_else(|e| {
            failures += 1;
            tracing::warn!(stamp_ns = f.stamp_ns, "perception failed on a frame: {e}");
            Vec::new()
        })
    };
    let (mut map, stats) = map_builder::try_build_map(frames, perceive, &params, |p| progress(p)).with_context(|| format!("building a map from {}", bag_path.display()))?;
    if stats.frames == 0 {
        // An empty map with exit 0 would look like success: say what the bag lacks.
        let topics: Vec<String> = bag.info().map(|i| i.topics.into_iter().map(|t| t.name).collect()).unwrap_or_default();
        anyhow::bail!("{}: nothing to fuse: {}", bag_path.display(), rgbd_ingest::bag::no_frames_reason(frame_iter.stats(), &sync, &topics));
    }
    map.header.created.source = bag_path.display().to_string();
    map.header.created.tool = concat!("o3dsim ", env!("CARGO_PKG_VERSION")).into();
    let pp = perceiver.params();
    if !ground_truth {
        if let Some(p) = pp.resolve(&pp.centernet.model_path) {
            map.header.models.push(map_builder::model_info_from_file("detector", "centernet_mobilenetv3_coco80", &p).with_context(|| format!("hashing {}", p.display()))?);
        }
    }
    if let Some(enc) = perceiver.text_encoder() {
        map.header.models.push(o3dsim_msgs::map::ModelInfo { role: "text".into(), name: enc.space().to_string(), sha256: None });
    }
    map_builder::stamp_embedding_models(&mut map);
    if failures > 0 {
        tracing::warn!(failures, "frames whose perception failed were fused without detections");
    }
    Ok((map, stats))
}
