//! The online map builder without ROS: perception + fusion of posed frames as they arrive, the
//! ground-truth mode's wait for the label table, keyframe selection, and saves of "what the
//! final map would be now" confined to the maps folder. The `map_builder` node feeds it from
//! iceoryx2 and its topics and services.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};

use crate::{
    FramePerception, Fusion, FusionError, FusionParams, FusionStats, KeyframeSelector, PerceptionPool, PoolError,
};
use o3dsim_msgs::files::MapsDir;
use o3dsim_msgs::frame::PosedFrame;
use o3dsim_msgs::map::{Map, MapFileError};
use o3dsim_msgs::srv::SaveMapResponse;

/// Why the online builder could not start.
#[derive(Debug, thiserror::Error)]
pub enum OnlineError {
    /// The fusion parameters are invalid.
    #[error(transparent)]
    Fusion(#[from] FusionError),
    /// No perception worker could be started.
    #[error(transparent)]
    Workers(#[from] PoolError),
}

/// The online node's own parameters (`params/map_builder.yaml`; the fusion's are
/// [`FusionParams`], in the same block).
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct OnlineParams {
    /// Where the map is written (final save, periodic saves, empty save requests).
    pub map_path: PathBuf,
    /// The only folder save requests may name files in ("" = the folder of `map_path`).
    pub maps_dir: String,
    /// Perception parameters (`perception: ros__parameters:`).
    pub perception_params_file: PathBuf,
    /// A separate fusion parameter file; empty = the node's own parameters.
    pub fusion_params_file: String,
    /// Detections from the frames' instance ids and `/semantic/labels` instead of the networks.
    pub ground_truth: bool,
    /// Save every this many fused frames (0 = never).
    pub save_every_frames: u64,
    /// Hand the map to map_server (`/o3dsim/map_update`) every this many fused frames (0 = only
    /// on save requests and at the end).
    pub publish_every_frames: u64,
    /// Ground-truth mode: frames held (oldest dropped beyond this) until the label table arrives.
    pub label_wait_frames: usize,
}

impl Default for OnlineParams {
    fn default() -> Self {
        OnlineParams {
            map_path: PathBuf::from("map.o3dsim"),
            maps_dir: String::new(),
            perception_params_file: PathBuf::from("params/perception.yaml"),
            fusion_params_file: String::new(),
            ground_truth: false,
            save_every_frames: 100,
            publish_every_frames: 10,
            label_wait_frames: 300,
        }
    }
}

/// Perception + fusion of frames as they come (see the module doc). Frames are perceived on
/// the pool's worker threads while this one fuses the frames before them.
pub struct OnlineBuilder {
    /// The perceive step (networks or ground truth) on worker threads, and its label table.
    perception: PerceptionPool,
    /// The map being built.
    fusion: Fusion,
    /// Ground-truth frames waiting for the label table.
    pending: VecDeque<PosedFrame>,
    /// Most frames held while waiting (oldest dropped beyond).
    label_wait_frames: usize,
    /// Frames fused so far.
    fused: u64,
    /// Frames fused before the last take (what [`OnlineBuilder::due`] compares with).
    fused_before_take: u64,
    /// Frames whose camera barely moved since the last fused one are skipped.
    keyframes: KeyframeSelector,
}

impl OnlineBuilder {
    /// A builder with one perception worker per element of `perceptions` and the fusion of
    /// `params`; when the perception needs ground-truth labels, frames are held (at most
    /// `label_wait_frames`) until [`OnlineBuilder::add_labels`] gives them.
    pub fn new(
        perceptions: Vec<FramePerception>,
        params: FusionParams,
        label_wait_frames: usize,
    ) -> Result<OnlineBuilder, OnlineError> {
        let keyframes = KeyframeSelector::from_params(&params);
        Ok(OnlineBuilder {
            perception: PerceptionPool::new(perceptions)?,
            fusion: Fusion::new(params)?,
            pending: VecDeque::new(),
            label_wait_frames,
            fused: 0,
            fused_before_take: 0,
            keyframes,
        })
    }

    /// Frames fused so far.
    pub fn fused(&self) -> u64 {
        self.fused
    }

    /// Frames held for the label table.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Adds ground-truth labels (a `/semantic/labels` table) and fuses the frames held for them.
    pub fn add_labels(&mut self, ids: Vec<u32>, labels: Vec<String>) {
        tracing::info!(labels = ids.len(), "label table received");
        self.perception.add_labels(ids, labels);
        if self.perception.has_labels() {
            self.flush_pending();
        }
    }

    /// Hands one frame to the perception workers (a keyframe only), waiting while they hold
    /// two frames each, and fuses every frame they have finished.
    fn fuse(&mut self, f: PosedFrame) {
        if !self.keyframes.keep(&f.world_from_camera) {
            tracing::debug!(stamp_ns = f.stamp_ns, skipped = self.keyframes.skipped(), "not a keyframe");
            return;
        }
        if !self.perception.has_room() {
            self.fuse_perceived(true, 1);
        }
        if let Err(e) = self.perception.submit(f) {
            tracing::error!("frame not perceived: {e}");
        }
        self.fuse_perceived(false, usize::MAX);
    }

    /// Fuses up to `most` perceived frames, in order; `wait`: waits for each (a perception
    /// failure fuses a frame without detections, as the offline build).
    fn fuse_perceived(&mut self, wait: bool, most: usize) {
        for _ in 0..most {
            let (f, dets) = match self.perception.collect(wait) {
                Ok(Some(done)) => done,
                Ok(None) => return,
                Err(e) => {
                    tracing::error!("{e}");
                    return;
                }
            };
            match self.fusion.add_frame(&f, &dets) {
                Ok(r) => tracing::debug!(
                    frame = r.frame_index,
                    detections = r.detections,
                    instances = r.instances,
                    ms = r.fusion_ms,
                    "fused"
                ),
                Err(e) => tracing::warn!("frame not fused: {e}"),
            }
            self.fused += 1;
        }
    }

    /// Takes a received frame: fused now, or held while ground truth waits for its labels.
    /// Returns whether the count of fused frames moved.
    pub fn take(&mut self, f: PosedFrame) -> bool {
        let before = self.fused;
        self.fused_before_take = before;
        if self.perception.waits_for_labels() {
            if self.pending.len() >= self.label_wait_frames.max(1) {
                tracing::warn!(
                    stamp_ns = self.pending.front().map(|p| p.stamp_ns),
                    "no /semantic/labels yet: oldest held frame dropped"
                );
                self.pending.pop_front();
            }
            self.pending.push_back(f);
            return false;
        }
        self.flush_pending();
        self.fuse(f);
        self.fused > before
    }

    /// Whether the frames fused by the last [`OnlineBuilder::take`] or [`OnlineBuilder::poll`] reached a multiple of
    /// `every` (0: never); a take may fuse several frames the workers finished at once.
    pub fn due(&self, every: u64) -> bool {
        every > 0 && self.fused / every > self.fused_before_take / every
    }

    /// Fuses the held frames (once labels are known, or at shutdown).
    pub fn flush_pending(&mut self) {
        if self.pending.is_empty() {
            return;
        }
        if self.perception.waits_for_labels() {
            tracing::warn!(frames = self.pending.len(), "fusing frames without a ground-truth label table");
        }
        while let Some(f) = self.pending.pop_front() {
            self.fuse(f);
        }
    }

    /// Fuses the frames the workers have finished since (without waiting for the others): what
    /// the node does while no frame arrives. Returns whether the count of fused frames moved.
    pub fn poll(&mut self) -> bool {
        let before = self.fused;
        self.fused_before_take = before;
        self.fuse_perceived(false, usize::MAX);
        self.fused > before
    }

    /// Fuses every frame the workers still hold (waiting for them): at shutdown, before a save.
    pub fn drain(&mut self) {
        self.fuse_perceived(true, usize::MAX);
    }

    /// What the final map would be if the run stopped now (refined on a copy), of the frames
    /// fused so far (not the few still with the perception workers).
    pub fn snapshot(&self) -> Map {
        self.fusion.finished_snapshot()
    }

    /// Writes [`OnlineBuilder::snapshot`] to the file a save request names (empty = `default`;
    /// anything else must lie inside `maps`); the reply names the file as requested and never
    /// the folder layout or temporary names. The previous file stays on any failure.
    pub fn save(&self, maps: &MapsDir, requested: &str, default: &Path) -> SaveMapResponse {
        let requested = requested.trim();
        let shown = if requested.is_empty() { maps.display_name(default) } else { requested.to_string() };
        let path = if requested.is_empty() { Ok(default.to_path_buf()) } else { maps.resolve(requested) };
        let map = self.snapshot();
        match path.map_err(MapFileError::from).and_then(|p| map.save_atomic(&p)) {
            Ok(()) => {
                tracing::info!(path = %shown, instances = map.instances.len(), frames = self.fused, "map saved");
                SaveMapResponse {
                    success: true,
                    message: format!("saved '{shown}' ({} instances, {} frames)", map.instances.len(), self.fused),
                }
            }
            Err(e) => {
                tracing::error!("saving the map refused or failed (previous file kept): {e}");
                SaveMapResponse { success: false, message: e.reply_reason(&shown) }
            }
        }
    }

    /// Fuses what is still held or being perceived and runs the final refinement.
    pub fn finish(mut self) -> (Map, FusionStats) {
        self.flush_pending();
        self.drain();
        self.fusion.finish()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{LabelText, PerceptionChoice};
    use o3dsim_msgs::frame::Intrinsics;
    use synth::fixture::BoxRoom;

    fn intr() -> Intrinsics {
        Intrinsics { width: 160, height: 120, fx: 130.0, fy: 130.0, cx: 80.0, cy: 60.0 }
    }

    fn labels_and_sizes(m: &Map) -> Vec<(String, usize)> {
        let mut v: Vec<(String, usize)> = m.instances.iter().map(|i| (i.label.clone(), i.points_m.len())).collect();
        v.sort();
        v
    }

    #[test]
    fn frames_perceived_on_two_workers_make_the_map_one_perceive_step_makes() {
        let scene = BoxRoom::living_room(4);
        let frames: Vec<PosedFrame> = scene.frames(12, intr(), 0.0).collect();
        let params = FusionParams::default();
        let mut one = FramePerception::exact_labels(scene.labels(), 50).expect("no model");
        let (offline, _) =
            crate::build_map(frames.iter().cloned(), |f| one.perceive(f), &params, |_| {}).expect("offline map");
        let workers = (0..2).map(|_| FramePerception::exact_labels(scene.labels(), 50).expect("no model")).collect();
        let mut online = OnlineBuilder::new(workers, params, 10).expect("builder");
        let mut saw_due = 0;
        for f in frames {
            if online.take(f) && online.due(4) {
                saw_due += 1;
            }
        }
        while online.poll() || online.fused() < 12 {
            if online.due(4) {
                saw_due += 1;
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert_eq!(online.fused(), 12, "every frame fused once");
        assert_eq!(saw_due, 3, "every 4th fused frame is due once, though a take may fuse several");
        let (map, stats) = online.finish();
        assert_eq!(stats.frames, 12);
        assert_eq!(labels_and_sizes(&map), labels_and_sizes(&offline), "same instances as one perceive step");
    }

    #[test]
    fn ground_truth_frames_wait_for_the_label_table_then_fuse_in_order() {
        let scene = BoxRoom::living_room(3);
        let params = perception::PerceptionParams { min_mask_px: 50, ..Default::default() };
        let workers =
            FramePerception::workers(&params, PerceptionChoice::GroundTruth, LabelText::OneHot, 2).expect("no model");
        assert_eq!(workers.len(), 1, "ground truth perceives on one worker");
        let mut online = OnlineBuilder::new(workers, FusionParams::default(), 3).expect("builder");
        for f in scene.frames(5, intr(), 0.0) {
            assert!(!online.take(f), "nothing fused before the labels");
        }
        assert_eq!(online.pending(), 3, "the oldest frames beyond label_wait_frames are dropped");
        let (ids, labels): (Vec<u32>, Vec<String>) = scene.labels().into_iter().unzip();
        online.add_labels(ids, labels);
        online.drain();
        assert_eq!((online.pending(), online.fused()), (0, 3));
        let (map, _) = online.finish();
        assert!(!map.instances.is_empty(), "the held frames were perceived with the labels");
    }
}
