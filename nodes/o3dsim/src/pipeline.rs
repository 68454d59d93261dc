//! The offline pipeline every CLI command shares: bag → synchronised posed frames → perception
//! (networks, or ground truth from a simulator's instance ids) → O3D-SIM fusion → map.
//! The online `map_builder` node runs the same libraries on iceoryx2 frames.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use anyhow::Context;
use map_builder::{FramePerception, LabelText, PerceptionChoice, PerceptionPool};
use map_builder::{FusionParams, FusionStats, Progress};
use o3dsim_kit::bag::BagReader;
use o3dsim_msgs::map::Map;
use o3dsim_msgs::LabelTable;
use perception::{Perceiver, PerceptionParams};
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
        Self {
            perception_params: default_params_dir().join("perception.yaml"),
            map_params: None,
            ground_truth: None,
            max_frames: None,
        }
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

/// The perception parameters in `path` (`perception.yaml`).
fn perception_params(path: &Path) -> anyhow::Result<PerceptionParams> {
    PerceptionParams::from_yaml_file(path).with_context(|| format!("reading {}", path.display()))
}

/// Loads the perception networks the parameters in `path` name (`o3dsim perceive`; a map build
/// loads them through [`FramePerception::from_params`], which skips them for ground truth).
pub fn perceiver(path: &Path) -> anyhow::Result<Perceiver> {
    Perceiver::from_params(perception_params(path)?).context("loading the perception models")
}

/// Where a map build's time went, summed over the fused frames (the frame budget). Perception
/// runs on worker threads beside fusion, so the budget has two views: the build's wall time
/// split by what its fusion thread did or waited for ([`StageTimes::per_frame_ms`]: they add up
/// to the wall time), and the workers' time per perception role
/// ([`StageTimes::perception_per_frame_ms`]: thread time, overlapping the rest).
#[derive(Debug, Clone, Copy, Default, serde::Serialize)]
pub struct StageTimes {
    /// Frames perceived and fused.
    pub frames: usize,
    /// Frames read but not fused: the camera had not moved enough since the last fused one
    /// (`keyframe_min_translation_m` / `keyframe_min_rotation_deg`).
    pub frames_skipped: usize,
    /// Perception worker threads (`workers` of perception.yaml; 1 in ground-truth mode).
    pub workers: usize,
    /// Waiting for the bag's reader: reading, decoding colour and depth, pairing and posing
    /// frames (prefetched on its own thread), ms.
    pub read_decode_ms: f64,
    /// Waiting for the perception workers (their time not hidden behind fusion and decoding), ms.
    pub perception_wait_ms: f64,
    /// The perception workers' thread time per role (detector mode; in ground-truth mode only
    /// `total_ms` and `text_ms`).
    pub perception: perception::RoleTimings,
    /// O3D-SIM fusion (lift + DBSCAN, association and merging, refinement, scene cloud, free space), ms.
    pub fusion_ms: f64,
    /// Wall time of the whole build, ms.
    pub wall_ms: f64,
}

impl StageTimes {
    /// The wall time per frame as `(stage, ms per frame)` rows, in pipeline order; they add up
    /// to the wall time per frame.
    pub fn per_frame_ms(&self) -> Vec<(&'static str, f64)> {
        let n = self.frames.max(1) as f64;
        let rows = [
            ("read + decode", self.read_decode_ms),
            ("perception", self.perception_wait_ms),
            ("fusion", self.fusion_ms),
            ("setup + other", (self.wall_ms - self.read_decode_ms - self.perception_wait_ms - self.fusion_ms).max(0.0)),
        ];
        rows.into_iter().map(|(k, v)| (k, v / n)).collect()
    }

    /// The perception workers' thread time per frame and role, `(role, ms per frame)`.
    pub fn perception_per_frame_ms(&self) -> Vec<(&'static str, f64)> {
        let n = self.frames.max(1) as f64;
        let p = &self.perception;
        let named = p.tagger_ms + p.detector_ms + p.segmenter_ms + p.clip_image_ms + p.dinov2_ms + p.text_ms;
        let rows = [
            ("tagger", p.tagger_ms),
            ("detector", p.detector_ms),
            ("masks", p.segmenter_ms),
            ("clip image", p.clip_image_ms),
            ("dinov2", p.dinov2_ms),
            ("text", p.text_ms),
            ("other", (p.total_ms - named).max(0.0)),
        ];
        rows.into_iter().map(|(k, v)| (k, v / n)).collect()
    }
}

/// An iterator adapter that adds the time spent in the inner `next` to a shared counter.
struct Timed<'a, I> {
    inner: I,
    ms: &'a std::cell::Cell<f64>,
}

impl<I: Iterator> Iterator for Timed<'_, I> {
    type Item = I::Item;
    fn next(&mut self) -> Option<I::Item> {
        let t0 = std::time::Instant::now();
        let item = self.inner.next();
        self.ms.set(self.ms.get() + t0.elapsed().as_secs_f64() * 1e3);
        item
    }
}

/// Builds a map from a bag; `progress` is called after each fused frame. Also says where the
/// time went ([`StageTimes`]).
pub fn build_map_from_bag(
    bag_path: &Path,
    cfg: &BuildConfig,
    progress: impl FnMut(&Progress),
) -> anyhow::Result<(Map, FusionStats, StageTimes)> {
    let wall = std::time::Instant::now();
    let bag = BagReader::open(bag_path)?;
    let labels = label_table(&bag)?;
    let ground_truth = cfg.ground_truth.unwrap_or(!labels.is_empty());
    let choice = if ground_truth { PerceptionChoice::GroundTruth } else { PerceptionChoice::Networks };
    let pparams = perception_params(&cfg.perception_params)?;
    let mut perceptions = FramePerception::workers(&pparams, choice, LabelText::Encoder, pparams.workers)
        .context("loading the perception models")?;
    if ground_truth {
        let (ids, names): (Vec<u32>, Vec<String>) = labels.into_iter().unzip();
        for p in &mut perceptions {
            p.add_labels(ids.clone(), names.clone());
        }
    }
    // The map header names the models the workers run (all alike).
    let mut models = Vec::new();
    let pp = perceptions[0].perceiver().params();
    if !ground_truth {
        if let Some(p) = pp.resolve(&pp.centernet.model_path) {
            models.push(
                map_builder::model_info_from_file("detector", "centernet_mobilenetv3_coco80", &p)
                    .with_context(|| format!("hashing {}", p.display()))?,
            );
        }
    }
    if let Some(enc) = perceptions[0].perceiver().text_encoder() {
        models.push(o3dsim_msgs::map::ModelInfo { role: "text".into(), name: enc.space().to_string(), sha256: None });
    }
    let params = match &cfg.map_params {
        Some(p) => FusionParams::load(p).with_context(|| format!("reading {}", p.display()))?,
        None => FusionParams::default(),
    };
    let mut pool = PerceptionPool::new(perceptions).context("starting the perception workers")?;
    let (mut map, stats, mut times) = build_map_from_reader(&bag, &mut pool, &params, cfg.max_frames, progress)?;
    map.header.created.source = bag_path.display().to_string();
    map.header.created.tool = concat!("o3dsim ", env!("CARGO_PKG_VERSION")).into();
    map.header.models.extend(models);
    map_builder::stamp_embedding_models(&mut map);
    times.wall_ms = wall.elapsed().as_secs_f64() * 1e3;
    Ok((map, stats, times))
}

/// The one bag → map front end: the bag's label table into `pool` (unless it has one), its
/// posed frames (keyframes only, at most `max_frames`) perceived on the pool's workers and
/// fused here, in order. The CLI's `map build` and `o3dsim eval` both call it; the online node
/// runs the same [`PerceptionPool`] on frames from iceoryx2. Fails when nothing could be fused,
/// naming what the bag lacks.
pub fn build_map_from_reader(
    bag: &BagReader,
    pool: &mut PerceptionPool,
    params: &FusionParams,
    max_frames: Option<usize>,
    mut progress: impl FnMut(&Progress),
) -> anyhow::Result<(Map, FusionStats, StageTimes)> {
    let wall = std::time::Instant::now();
    let bag_path = bag.path();
    if pool.waits_for_labels() {
        let (ids, names): (Vec<u32>, Vec<String>) = label_table(bag)?.into_iter().unzip();
        pool.add_labels(ids, names);
    }
    if pool.waits_for_labels() {
        anyhow::bail!("{}: ground-truth mode needs a /semantic/labels label table", bag_path.display());
    }
    let sync = SyncConfig::default();
    // Read and decode up to two frames ahead on a worker thread while this one perceives and
    // fuses (bounded queue: memory stays flat).
    let mut frame_iter = rgbd_ingest::frames_from_bag_prefetched(bag, &sync, 2);
    let read_ms = std::cell::Cell::new(0.0);
    let mut keyframes = map_builder::KeyframeSelector::from_params(params);
    let keyframe_filter = |r: &Result<o3dsim_msgs::frame::PosedFrame, _>| match r {
        Ok(f) => keyframes.keep(&f.world_from_camera),
        Err(_) => true,
    };
    let frames = Timed {
        inner: frame_iter.by_ref().filter(keyframe_filter).take(max_frames.unwrap_or(usize::MAX)),
        ms: &read_ms,
    };
    // Perception on the pool's worker threads, fusion here, in frame order.
    let perceived_ms = std::cell::Cell::new(0.0);
    let perceived = Timed { inner: pool.perceive_in_order(frames), ms: &perceived_ms };
    let (map, stats) = map_builder::try_build_map_perceived(perceived, params, |p| progress(p))
        .with_context(|| format!("building a map from {}", bag_path.display()))?;
    if stats.frames == 0 {
        // An empty map with exit 0 would look like success: say what the bag lacks.
        let topics: Vec<String> =
            bag.info().map(|i| i.topics.into_iter().map(|t| t.name).collect()).unwrap_or_default();
        anyhow::bail!(
            "{}: nothing to fuse: {}",
            bag_path.display(),
            rgbd_ingest::bag::no_frames_reason(frame_iter.stats(), &sync, &topics)
        );
    }
    if pool.failures() > 0 {
        tracing::warn!(failures = pool.failures(), "frames whose perception failed were fused without detections");
    }
    let times = StageTimes {
        frames: stats.frames,
        frames_skipped: keyframes.skipped(),
        workers: pool.workers(),
        read_decode_ms: read_ms.get(),
        // The source is read inside the perceived stream's `next`: the rest is waiting on workers.
        perception_wait_ms: (perceived_ms.get() - read_ms.get()).max(0.0),
        perception: pool.timings(),
        fusion_ms: stats.total_ms(),
        wall_ms: wall.elapsed().as_secs_f64() * 1e3,
    };
    Ok((map, stats, times))
}
