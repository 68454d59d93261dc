//! Incremental 3D instance fusion (O3D-SIM / ConceptGraphs): detections become 3D observations,
//! join the most similar instance (semantic + volumetric similarity) or start a new one; instances
//! are periodically merged and filtered.

use std::collections::BTreeMap;
use std::time::Instant;

use o3dsim_msgs::frame::PosedFrame;
use o3dsim_msgs::map::{Aabb3, CreationInfo, DetectionSource, Embedding, Map, MapHeader, MapInstance, SceneCloud};
use perception::types::Detection;

use crate::geometry::{
    aabb_of, aabbs_overlap, backproject_pixels, centroid_of, dbscan_largest_cluster_with, gravity_obb_of, nnratio, voxel_downsample,
    voxel_key, ColoredCloud, PointIndex, VoxelAccum, VoxelGrid, VoxelMap,
};
use crate::params::NnBackend;
use crate::params::{FusionParams, ParamsError};

/// Embedding spaces in order of preference for the semantic similarity.
pub const SPACES: [&str; 3] = ["dino", "clip", "text"];

/// Errors of the fusion.
#[derive(Debug, thiserror::Error)]
pub enum FusionError {
    /// The parameters are invalid.
    #[error(transparent)]
    Params(#[from] ParamsError),
    /// A frame's buffers do not match its intrinsics.
    #[error("frame {frame_index} (stamp {stamp_ns} ns): {reason}")]
    BadFrame {
        /// Index of the frame in the sequence.
        frame_index: usize,
        /// Its stamp.
        stamp_ns: i64,
        /// What does not match.
        reason: String,
    },
    /// The frame source failed.
    #[error("frame source failed: {0}")]
    Source(#[source] Box<dyn std::error::Error + Send + Sync>),
}

/// Per-space running mean of L2-normalised embeddings, with how many detections it averages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EmbeddingSet {
    /// `[dino, clip, text]`: (unit vector, detections averaged).
    pub spaces: [Option<(Vec<f32>, u32)>; 3],
}

fn normalise(v: &mut [f32]) {
    let n = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    if n > 0.0 && n.is_finite() {
        v.iter_mut().for_each(|x| *x /= n);
    }
}

fn cosine(a: &[f32], b: &[f32]) -> Option<f32> {
    if a.len() != b.len() || a.is_empty() {
        return None;
    }
    let dot: f32 = a.iter().zip(b).map(|(x, y)| x * y).sum();
    let na: f32 = a.iter().map(|x| x * x).sum::<f32>().sqrt();
    let nb: f32 = b.iter().map(|x| x * x).sum::<f32>().sqrt();
    (na > 0.0 && nb > 0.0).then(|| (dot / (na * nb)).clamp(-1.0, 1.0))
}

impl EmbeddingSet {
    /// The embeddings of one detection.
    pub fn from_detection(d: &Detection) -> Self {
        let one = |v: &Option<Vec<f32>>| {
            v.as_ref().filter(|v| !v.is_empty() && v.iter().all(|x| x.is_finite())).map(|v| {
                let mut v = v.clone();
                normalise(&mut v);
                (v, 1)
            })
        };
        Self { spaces: [one(&d.dino), one(&d.clip), one(&d.text)] }
    }

    /// Semantic similarity `(1 + cos) / 2` in the first space both sides have (DINO, then CLIP,
    /// then text); `None` when they share none.
    pub fn similarity(&self, other: &Self) -> Option<f32> {
        self.spaces.iter().zip(&other.spaces).find_map(|(a, b)| match (a, b) {
            (Some((a, _)), Some((b, _))) => cosine(a, b).map(|c| 0.5 * (1.0 + c)),
            _ => None,
        })
    }

    /// Merges `other` in: per space, the mean weighted by detection counts, re-normalised.
    pub fn absorb(&mut self, other: &Self) {
        for (mine, theirs) in self.spaces.iter_mut().zip(&other.spaces) {
            match (mine.as_mut(), theirs) {
                (Some((a, na)), Some((b, nb))) if a.len() == b.len() => {
                    let (wa, wb) = (*na as f32, *nb as f32);
                    a.iter_mut().zip(b).for_each(|(x, y)| *x = *x * wa + *y * wb);
                    normalise(a);
                    *na += *nb;
                }
                (None, Some(t)) => *mine = Some(t.clone()),
                _ => {}
            }
        }
    }
}

/// A detection lifted to 3D, ready to be associated.
#[derive(Debug, Clone)]
pub struct Observation {
    /// Voxel-downsampled, DBSCAN-cleaned points in the world frame.
    pub cloud: ColoredCloud,
    /// Its axis-aligned box.
    pub aabb: Aabb3,
    /// Detector label (lower case).
    pub label: String,
    /// Its embeddings.
    pub embeddings: EmbeddingSet,
    /// Where it came from.
    pub source: DetectionSource,
}

/// An instance while the map is being built.
#[derive(Debug)]
pub struct FusedInstance {
    /// Instance id, unique over the run.
    pub id: u32,
    /// Voxel-downsampled points in the world frame (one per voxel, the mean of all fused points).
    pub grid: VoxelGrid,
    /// Axis-aligned box of everything fused (contains every voxel mean).
    pub aabb: Aabb3,
    /// Votes per label.
    pub label_histogram: BTreeMap<String, u32>,
    /// Running embedding means.
    pub embeddings: EmbeddingSet,
    /// Detections fused.
    pub sources: Vec<DetectionSource>,
    /// Index of the last frame that fused a detection into it.
    pub last_seen_frame: usize,
    index: Option<PointIndex>,
}

impl FusedInstance {
    /// The most voted label (ties: alphabetically first).
    pub fn label(&self) -> &str {
        let mut best: Option<(&String, u32)> = None;
        for (l, &n) in &self.label_histogram {
            if best.is_none_or(|(_, m)| n > m) {
                best = Some((l, n));
            }
        }
        best.map(|(l, _)| l.as_str()).unwrap_or("")
    }

    /// Detections fused into it.
    pub fn num_detections(&self) -> u32 {
        self.sources.len() as u32
    }

    /// The instance's points (voxel means).
    pub fn points_m(&self) -> &[[f32; 3]] {
        &self.grid.cloud().points_m
    }

    /// nnratio of `points` against this instance with the configured backend.
    pub fn nnratio_of(&mut self, points: &[[f32; 3]], params: &FusionParams) -> f32 {
        match params.nn_backend {
            NnBackend::VoxelHash if params.voxel_size_m == self.grid.voxel_size_m() => self.grid.nnratio_of(points, params.delta_nn_m),
            _ => {
                let index = self.index.get_or_insert_with(|| PointIndex::build(&self.grid.cloud().points_m, params.nn_backend));
                nnratio(points, index, params.delta_nn_m)
            }
        }
    }

    fn grow_aabb(&mut self, other: &Aabb3) {
        for k in 0..3 {
            self.aabb.min_m[k] = self.aabb.min_m[k].min(other.min_m[k]);
            self.aabb.max_m[k] = self.aabb.max_m[k].max(other.max_m[k]);
        }
        self.index = None;
    }

    fn absorb_observation(&mut self, obs: Observation, frame_index: usize, params: &FusionParams) {
        let _ = params;
        self.grid.extend(&obs.cloud);
        self.grow_aabb(&obs.aabb);
        *self.label_histogram.entry(obs.label).or_insert(0) += 1;
        self.embeddings.absorb(&obs.embeddings);
        self.sources.push(obs.source);
        self.last_seen_frame = self.last_seen_frame.max(frame_index);
    }

    fn absorb_instance(&mut self, other: FusedInstance) {
        self.grid.absorb(&other.grid);
        self.grow_aabb(&other.aabb);
        for (l, n) in other.label_histogram {
            *self.label_histogram.entry(l).or_insert(0) += n;
        }
        self.embeddings.absorb(&other.embeddings);
        self.sources.extend(other.sources);
        self.sources.sort_by_key(|s| (s.frame_index, s.detection_index));
        self.last_seen_frame = self.last_seen_frame.max(other.last_seen_frame);
    }

    /// Semantic similarity to something with `embeddings` and `label`: embeddings when both have a
    /// common space, otherwise label equality (1 or 0).
    pub fn semantic_similarity(&self, embeddings: &EmbeddingSet, label: &str) -> f32 {
        self.embeddings.similarity(embeddings).unwrap_or(if self.label() == label { 1.0 } else { 0.0 })
    }
}

/// What happened to the detections of one frame.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameReport {
    /// Index of the frame.
    pub frame_index: usize,
    /// Detections given.
    pub detections: usize,
    /// Detections that became observations (survived the filters).
    pub observations: usize,
    /// Observations merged into an existing instance.
    pub merged: usize,
    /// Observations that started an instance.
    pub created: usize,
    /// Instances after this frame (after any refinement).
    pub instances: usize,
    /// Fusion time of the frame, ms.
    pub fusion_ms: f64,
}

/// Counters and timings over a whole run.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct FusionStats {
    /// Frames fused.
    pub frames: usize,
    /// Detections given.
    pub detections: usize,
    /// Dropped: background label.
    pub skipped_background: usize,
    /// Dropped: mask too small, wrong size or score too low.
    pub skipped_mask: usize,
    /// Dropped: too few valid 3D points (after DBSCAN).
    pub skipped_points: usize,
    /// Observations merged into an instance.
    pub merged: usize,
    /// Instances started.
    pub created: usize,
    /// Instance pairs merged by refinement.
    pub refine_merges: usize,
    /// Instances removed by the point / detection filters.
    pub filtered: usize,
    /// Pairs whose nnratio was computed (after the box prefilter).
    pub nn_pairs: usize,
    /// Time lifting detections to 3D (back-projection, voxels, DBSCAN), ms.
    pub lift_ms: f64,
    /// Part of `lift_ms` spent in DBSCAN, ms.
    pub dbscan_ms: f64,
    /// Points given to DBSCAN (after voxel downsampling), summed over detections.
    pub dbscan_points: usize,
    /// Time of association and merging, ms.
    pub associate_ms: f64,
    /// Time of refinement, ms.
    pub refine_ms: f64,
    /// Time accumulating the scene cloud, ms.
    pub scene_ms: f64,
}

impl FusionStats {
    /// Total fusion time, ms.
    pub fn total_ms(&self) -> f64 {
        self.lift_ms + self.associate_ms + self.refine_ms + self.scene_ms
    }
}

/// The incremental fusion state: feed frames with [`Fusion::add_frame`], then [`Fusion::finish`].
#[derive(Debug)]
pub struct Fusion {
    params: FusionParams,
    instances: Vec<FusedInstance>,
    next_id: u32,
    frame_index: usize,
    scene: VoxelMap<VoxelAccum>,
    stats: FusionStats,
    dbscan_ns: std::cell::Cell<u64>,
    dbscan_points: std::cell::Cell<usize>,
}

fn ms_since(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Fusion {
    /// A new empty fusion with validated `params`.
    pub fn new(params: FusionParams) -> Result<Self, FusionError> {
        params.validate()?;
        Ok(Self {
            params,
            instances: Vec::new(),
            next_id: 0,
            frame_index: 0,
            scene: VoxelMap::default(),
            stats: FusionStats::default(),
            dbscan_ns: std::cell::Cell::new(0),
            dbscan_points: std::cell::Cell::new(0),
        })
    }

    /// The parameters in use.
    pub fn params(&self) -> &FusionParams {
        &self.params
    }

    /// The current instances.
    pub fn instances(&self) -> &[FusedInstance] {
        &self.instances
    }

    /// Counters so far.
    pub fn stats(&self) -> &FusionStats {
        &self.stats
    }

    fn check_frame(&self, frame: &PosedFrame) -> Result<(), FusionError> {
        let n = frame.intrinsics.width as usize * frame.intrinsics.height as usize;
        let bad = |reason: String| FusionError::BadFrame { frame_index: self.frame_index, stamp_ns: frame.stamp_ns, reason };
        if frame.depth_m.len() != n {
            return Err(bad(format!("depth has {} values, intrinsics say {n}", frame.depth_m.len())));
        }
        if frame.color_rgb8.len() != 3 * n {
            return Err(bad(format!("colour has {} bytes, intrinsics say {}", frame.color_rgb8.len(), 3 * n)));
        }
        Ok(())
    }

    /// Lifts one detection of `frame` to a 3D observation, or says why it was dropped.
    pub fn lift(&self, frame: &PosedFrame, det: &Detection, detection_index: usize) -> Result<Observation, SkipReason> {
        let p = &self.params;
        if p.is_background(&det.label) {
            return Err(SkipReason::Background);
        }
        let intr = &frame.intrinsics;
        if det.mask.width != intr.width || det.mask.height != intr.height || det.mask.bits.len() != frame.depth_m.len() {
            tracing::warn!(frame = self.frame_index, detection_index, "mask size differs from the frame; detection dropped");
            return Err(SkipReason::Mask);
        }
        if det.score < p.min_score || det.mask.count() < p.min_mask_area_px {
            return Err(SkipReason::Mask);
        }
        let stride = self.mask_stride(frame, det);
        let (w, h) = (intr.width as usize, intr.height as usize);
        let bits = &det.mask.bits;
        let pixels = (0..h).step_by(stride).flat_map(move |v| (0..w).step_by(stride).map(move |u| v * w + u)).filter(|&i| bits[i]);
        let raw = backproject_pixels(pixels, intr, &frame.depth_m, &frame.color_rgb8, &frame.world_from_camera, p.min_depth_m, p.max_depth_m);
        let down = voxel_downsample(&raw, p.voxel_size_m);
        if down.len() < p.detection_min_points {
            return Err(SkipReason::Points);
        }
        self.dbscan_points.set(self.dbscan_points.get() + down.len());
        let t = Instant::now();
        let keep = dbscan_largest_cluster_with(&down.points_m, p.dbscan_eps_m, p.dbscan_min_points, p.nn_backend);
        self.dbscan_ns.set(self.dbscan_ns.get() + t.elapsed().as_nanos() as u64);
        if keep.len() < p.detection_min_points {
            return Err(SkipReason::Points);
        }
        let cloud = down.select(&keep);
        Ok(Observation {
            aabb: aabb_of(&cloud.points_m),
            cloud,
            label: det.label.trim().to_lowercase(),
            embeddings: EmbeddingSet::from_detection(det),
            source: DetectionSource {
                frame_index: self.frame_index as u32,
                stamp_ns: frame.stamp_ns,
                detection_index: detection_index as u32,
                score: det.score,
            },
        })
    }

    /// Pixel stride for back-projecting a mask: the largest that keeps the pixel spacing at the
    /// mask's median depth within `mask_sample_spacing_frac` voxels (1 when that is 0). The
    /// voxel grid averages the samples anyway, so sampling denser only costs time.
    fn mask_stride(&self, frame: &PosedFrame, det: &Detection) -> usize {
        let p = &self.params;
        if p.mask_sample_spacing_frac <= 0.0 {
            return 1;
        }
        let mut depths: Vec<f32> = det
            .mask
            .bits
            .iter()
            .zip(&frame.depth_m)
            .step_by(7)
            .filter(|(b, z)| **b && crate::geometry::depth_valid(**z, p.min_depth_m, p.max_depth_m))
            .map(|(_, z)| *z)
            .collect();
        if depths.is_empty() {
            return 1;
        }
        let mid = depths.len() / 2;
        let (_, z_med, _) = depths.select_nth_unstable_by(mid, f32::total_cmp);
        let f = frame.intrinsics.fx.min(frame.intrinsics.fy).max(1.0) as f32;
        let pixel_m = *z_med / f;
        ((p.mask_sample_spacing_frac * p.voxel_size_m / pixel_m).floor() as usize).clamp(1, 8)
    }

    /// Best instance for `obs`: (index, aggregate similarity) above the match threshold.
    fn best_match(&mut self, obs: &Observation) -> Option<(usize, f32)> {
        let Self { params: p, instances, stats, .. } = self;
        let mut best: Option<(usize, f32)> = None;
        for (i, inst) in instances.iter_mut().enumerate() {
            if !aabbs_overlap(&inst.aabb, &obs.aabb, 0.5 * p.delta_nn_m) {
                continue;
            }
            stats.nn_pairs += 1;
            let volumetric = inst.nnratio_of(&obs.cloud.points_m, p);
            let semantic = inst.semantic_similarity(&obs.embeddings, &obs.label);
            let sim = volumetric + semantic;
            if sim > p.match_threshold && best.is_none_or(|(_, b)| sim > b) {
                best = Some((i, sim));
            }
        }
        best
    }

    /// Fuses one frame and its detections (from any perception front end).
    pub fn add_frame(&mut self, frame: &PosedFrame, detections: &[Detection]) -> Result<FrameReport, FusionError> {
        let t_frame = Instant::now();
        self.check_frame(frame)?;
        if self.params.nn_backend == NnBackend::BruteForce {
            // The reference rebuilds its flat indices from all points every frame.
            self.instances.iter_mut().for_each(|i| i.index = None);
        }
        let fi = self.frame_index;
        let mut report = FrameReport { frame_index: fi, detections: detections.len(), ..Default::default() };
        self.stats.detections += detections.len();

        let t = Instant::now();
        let mut observations = Vec::with_capacity(detections.len());
        for (k, det) in detections.iter().enumerate() {
            match self.lift(frame, det, k) {
                Ok(o) => observations.push(o),
                Err(SkipReason::Background) => self.stats.skipped_background += 1,
                Err(SkipReason::Mask) => self.stats.skipped_mask += 1,
                Err(SkipReason::Points) => self.stats.skipped_points += 1,
            }
        }
        report.observations = observations.len();
        self.stats.lift_ms += ms_since(t);
        self.stats.dbscan_ms = self.dbscan_ns.get() as f64 / 1e6;
        self.stats.dbscan_points = self.dbscan_points.get();

        // Association against the map as it was before this frame (as the paper's code does),
        // then merging. Unlike the reference, several observations may join one instance: each
        // is merged in turn, none overwrites another.
        let t = Instant::now();
        let n_before = self.instances.len();
        let mut matches = Vec::with_capacity(observations.len());
        for obs in &observations {
            matches.push(self.best_match(obs).map(|(i, _)| i).filter(|&i| i < n_before));
        }
        for (obs, m) in observations.into_iter().zip(matches) {
            match m {
                Some(i) => {
                    self.instances[i].absorb_observation(obs, fi, &self.params);
                    report.merged += 1;
                }
                None => {
                    self.create_instance(obs, fi);
                    report.created += 1;
                }
            }
        }
        self.stats.merged += report.merged;
        self.stats.created += report.created;
        self.stats.associate_ms += ms_since(t);

        let t = Instant::now();
        self.accumulate_scene(frame);
        self.stats.scene_ms += ms_since(t);

        self.frame_index += 1;
        self.stats.frames += 1;
        if self.params.refine_every_frames > 0 && self.frame_index % self.params.refine_every_frames == 0 {
            self.refine(false);
        }
        report.instances = self.instances.len();
        report.fusion_ms = ms_since(t_frame);
        tracing::debug!(?report, "frame fused");
        Ok(report)
    }

    fn create_instance(&mut self, obs: Observation, frame_index: usize) {
        let mut label_histogram = BTreeMap::new();
        label_histogram.insert(obs.label, 1);
        self.instances.push(FusedInstance {
            id: self.next_id,
            aabb: obs.aabb,
            grid: VoxelGrid::from_cloud(&obs.cloud, self.params.voxel_size_m),
            label_histogram,
            embeddings: obs.embeddings,
            sources: vec![obs.source],
            last_seen_frame: frame_index,
            index: None,
        });
        self.next_id += 1;
    }

    fn accumulate_scene(&mut self, frame: &PosedFrame) {
        let p = &self.params;
        let intr = &frame.intrinsics;
        let (w, h, s) = (intr.width as usize, intr.height as usize, p.scene_pixel_stride);
        let pixels = (0..h).step_by(s).flat_map(move |v| (0..w).step_by(s).map(move |u| v * w + u));
        let cloud = backproject_pixels(pixels, intr, &frame.depth_m, &frame.color_rgb8, &frame.world_from_camera, p.min_depth_m, p.max_depth_m);
        let inv = 1.0 / p.scene_voxel_size_m;
        for (pt, c) in cloud.points_m.iter().zip(&cloud.colors_rgb8) {
            self.scene.entry(voxel_key(pt, inv)).or_default().add(pt, c);
        }
    }

    /// Merges overlapping, semantically similar instances, then drops weak ones. With
    /// `is_final == false` instances seen in the last `filter_grace_frames` frames are spared
    /// the filters (they may still grow).
    pub fn refine(&mut self, is_final: bool) {
        let t = Instant::now();
        let p = self.params.clone();
        let n = self.instances.len();
        // Overlap matrix over box-overlapping pairs, nnratio both ways.
        let mut parent: Vec<usize> = (0..n).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for i in 0..n {
            for j in (i + 1)..n {
                if !aabbs_overlap(&self.instances[i].aabb, &self.instances[j].aabb, 0.5 * p.delta_nn_m) {
                    continue;
                }
                self.stats.nn_pairs += 1;
                let semantic = {
                    let (a, b) = (&self.instances[i], &self.instances[j]);
                    a.semantic_similarity(&b.embeddings, b.label())
                };
                if semantic < p.merge_semantic_min {
                    continue;
                }
                let (a, b) = self.instances.split_at_mut(j);
                let (inst_i, inst_j) = (&mut a[i], &mut b[0]);
                let r_ji = inst_i.nnratio_of(inst_j.points_m(), &p);
                let overlap = if r_ji >= p.merge_overlap_min { r_ji } else { r_ji.max(inst_j.nnratio_of(inst_i.points_m(), &p)) };
                if overlap >= p.merge_overlap_min {
                    let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                    if ri != rj {
                        parent[ri.max(rj)] = ri.min(rj);
                    }
                }
            }
        }
        let mut merged: Vec<Option<FusedInstance>> = std::mem::take(&mut self.instances).into_iter().map(Some).collect();
        for j in 0..n {
            let r = root(&mut parent, j);
            if r != j {
                if let Some(src) = merged[j].take() {
                    if let Some(dst) = merged[r].as_mut() {
                        tracing::debug!(into = dst.id, from = src.id, "refinement merge");
                        dst.absorb_instance(src);
                        self.stats.refine_merges += 1;
                    }
                }
            }
        }
        let frame_now = self.frame_index;
        let before = merged.iter().flatten().count();
        self.instances = merged
            .into_iter()
            .flatten()
            .filter(|inst| {
                let spared = !is_final && frame_now.saturating_sub(inst.last_seen_frame + 1) < p.filter_grace_frames;
                spared || (inst.grid.len() >= p.obj_min_points && inst.num_detections() >= p.obj_min_detections)
            })
            .collect();
        self.stats.filtered += before - self.instances.len();
        self.stats.refine_ms += ms_since(t);
    }

    /// Runs the final refinement and produces the map (header filled with the params and
    /// creation info; the caller adds models and source) and the run's counters.
    pub fn finish(mut self) -> (Map, FusionStats) {
        self.refine(true);
        let map = self.snapshot();
        (map, self.stats)
    }

    /// The map as it stands now, without the final refinement (e.g. to publish while building).
    pub fn snapshot(&self) -> Map {
        let instances = self.instances.iter().map(to_map_instance).collect();
        let mut keys: Vec<_> = self.scene.keys().copied().collect();
        keys.sort_unstable();
        let mut scene = SceneCloud {
            voxel_size_m: self.params.scene_voxel_size_m,
            points_m: Vec::with_capacity(keys.len()),
            colors_rgb8: Vec::with_capacity(keys.len()),
        };
        for k in keys {
            if let Some(acc) = self.scene.get(&k) {
                let (pt, c) = acc.mean();
                scene.points_m.push(pt);
                scene.colors_rgb8.push(c);
            }
        }
        let header = MapHeader {
            voxel_size_m: self.params.voxel_size_m,
            created: CreationInfo {
                created_unix_s: std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs() as i64).unwrap_or(0),
                tool: format!("o3dsim map_builder {}", env!("CARGO_PKG_VERSION")),
                source: String::new(),
                frames: self.stats.frames as u64,
                detections: self.stats.detections as u64,
            },
            params: serde_json::to_value(&self.params).unwrap_or(serde_json::Value::Null),
            ..Default::default()
        };
        Map { header, instances, scene }
    }
}

/// Why a detection was not fused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkipReason {
    /// Its label is a background class.
    Background,
    /// Mask too small, of the wrong size, or score too low.
    Mask,
    /// Too few valid 3D points.
    Points,
}

/// Converts a working instance into the map file's instance (boxes, centroid, embeddings).
pub fn to_map_instance(inst: &FusedInstance) -> MapInstance {
    let mut embeddings = BTreeMap::new();
    for (name, space) in SPACES.iter().zip(&inst.embeddings.spaces) {
        if let Some((v, _)) = space {
            embeddings.insert(name.to_string(), Embedding { model: String::new(), vector: v.clone() });
        }
    }
    MapInstance {
        id: inst.id,
        label: inst.label().to_string(),
        label_histogram: inst.label_histogram.clone(),
        num_detections: inst.num_detections(),
        centroid_m: centroid_of(inst.points_m()),
        aabb: aabb_of(inst.points_m()),
        obb: gravity_obb_of(inst.points_m()),
        points_m: inst.points_m().to_vec(),
        colors_rgb8: inst.grid.cloud().colors_rgb8.clone(),
        embeddings,
        sources: inst.sources.clone(),
    }
}

/// Progress of [`build_map`], given to its callback after every frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Progress {
    /// The frame just fused.
    pub report: FrameReport,
    /// Counters so far.
    pub stats: FusionStats,
}

/// Builds a map from posed frames: `perceive` gives each frame's detections (any front end:
/// networks, ground truth, a cache), `progress` is called after every frame.
pub fn build_map<P, G>(
    frames: impl IntoIterator<Item = PosedFrame>,
    perceive: P,
    params: &FusionParams,
    progress: G,
) -> Result<(Map, FusionStats), FusionError>
where
    P: FnMut(&PosedFrame) -> Vec<Detection>,
    G: FnMut(&Progress),
{
    try_build_map(frames.into_iter().map(Ok::<_, std::convert::Infallible>), perceive, params, progress)
}

/// Like [`build_map`] for a fallible frame source (e.g. a bag reader; any error type including
/// `anyhow::Error`): the first source error stops the build with [`FusionError::Source`].
pub fn try_build_map<E, P, G>(
    frames: impl IntoIterator<Item = Result<PosedFrame, E>>,
    mut perceive: P,
    params: &FusionParams,
    mut progress: G,
) -> Result<(Map, FusionStats), FusionError>
where
    E: Into<Box<dyn std::error::Error + Send + Sync>>,
    P: FnMut(&PosedFrame) -> Vec<Detection>,
    G: FnMut(&Progress),
{
    let mut fusion = Fusion::new(params.clone())?;
    for frame in frames {
        let frame = frame.map_err(|e| FusionError::Source(e.into()))?;
        let detections = perceive(&frame);
        let report = fusion.add_frame(&frame, &detections)?;
        progress(&Progress { report, stats: fusion.stats().clone() });
    }
    Ok(fusion.finish())
}
