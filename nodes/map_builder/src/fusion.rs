//! Incremental 3D instance fusion (O3D-SIM / ConceptGraphs): detections become 3D observations,
//! join the most similar instance (semantic + volumetric similarity) or start a new one; instances
//! are periodically merged and filtered.

use std::collections::BTreeMap;
use std::time::Instant;

use o3dsim_msgs::frame::PosedFrame;
use o3dsim_msgs::map::{
    Aabb3, CreationInfo, DetectionSource, Embedding, Map, MapHeader, MapInstance, SceneCloud, TrajectoryPose,
};
use perception::types::Detection;

use crate::geometry::{
    aabb_of, aabbs_overlap, backproject_uv, centroid_of, dbscan_largest_cluster_with, gravity_obb_of, nnratio,
    voxel_downsample, voxel_key, ColoredCloud, FreeSpaceCarver, PointIndex, VoxelAccum, VoxelGrid, VoxelMap,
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

use o3dsim_msgs::vector::{cosine, normalise};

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
    /// Frames that fused at least one detection into it.
    pub detected_frames: FrameSet,
    /// Frames that had it in view (detected or not; a superset of `detected_frames`).
    pub view_frames: FrameSet,
    index: Option<PointIndex>,
}

impl Clone for FusedInstance {
    /// A copy without the cached nearest-neighbour index (rebuilt on demand).
    fn clone(&self) -> Self {
        Self {
            id: self.id,
            grid: self.grid.clone(),
            aabb: self.aabb,
            label_histogram: self.label_histogram.clone(),
            embeddings: self.embeddings.clone(),
            sources: self.sources.clone(),
            last_seen_frame: self.last_seen_frame,
            detected_frames: self.detected_frames.clone(),
            view_frames: self.view_frames.clone(),
            index: None,
        }
    }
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

    /// Share of the frames that had it in view in which it was detected (1 when never in view).
    pub fn detection_rate(&self) -> f32 {
        match self.view_frames.len() {
            0 => 1.0,
            n => self.detected_frames.len() as f32 / n as f32,
        }
    }

    /// True when at least a quarter of (up to 64 evenly spread of) its points project into
    /// `frame` onto a measured depth within `tolerance_m` of their own: in view and unoccluded.
    pub fn in_view(&self, frame: &PosedFrame, camera_from_world: &nalgebra::Isometry3<f64>, tolerance_m: f32) -> bool {
        const SAMPLES: usize = 64;
        let pts = self.points_m();
        if pts.is_empty() {
            return false;
        }
        let intr = &frame.intrinsics;
        let (w, h) = (intr.width as usize, intr.height as usize);
        let step = pts.len().div_ceil(SAMPLES).max(1);
        let (mut tried, mut seen) = (0usize, 0usize);
        for p in pts.iter().step_by(step) {
            tried += 1;
            let c = camera_from_world * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            if c.z <= 1e-3 {
                continue;
            }
            let u = (intr.fx * c.x / c.z + intr.cx).round();
            let v = (intr.fy * c.y / c.z + intr.cy).round();
            if !(u >= 0.0 && v >= 0.0 && u < w as f64 && v < h as f64) {
                continue;
            }
            let Some(&z) = frame.depth_m.get(v as usize * w + u as usize) else { continue };
            if z.is_finite() && z > 0.0 && (z as f64 - c.z).abs() <= tolerance_m as f64 {
                seen += 1;
            }
        }
        4 * seen >= tried
    }

    /// [`FusedInstance::visible_pixels`] and how many points were tried: with 64 samples,
    /// [`FusedInstance::in_view`] is `4 * pixels >= tried` (and `tried > 0`).
    pub fn visible_pixels_tried(
        &self,
        frame: &PosedFrame,
        camera_from_world: &nalgebra::Isometry3<f64>,
        tolerance_m: f32,
        samples: usize,
    ) -> (Vec<[f32; 2]>, usize) {
        let n = self.points_m().len();
        let step = n.div_ceil(samples.max(1)).max(1);
        (self.visible_pixels(frame, camera_from_world, tolerance_m, samples), n.div_ceil(step))
    }

    /// Pixels `(u, v)` of (up to `samples` evenly spread of) its points that project into
    /// `frame` onto a measured depth within `tolerance_m` of their own (visible, unoccluded).
    pub fn visible_pixels(
        &self,
        frame: &PosedFrame,
        camera_from_world: &nalgebra::Isometry3<f64>,
        tolerance_m: f32,
        samples: usize,
    ) -> Vec<[f32; 2]> {
        let pts = self.points_m();
        let intr = &frame.intrinsics;
        let (w, h) = (intr.width as usize, intr.height as usize);
        let step = pts.len().div_ceil(samples.max(1)).max(1);
        let mut out = Vec::with_capacity(samples);
        for p in pts.iter().step_by(step) {
            let c = camera_from_world * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
            if c.z <= 1e-3 {
                continue;
            }
            let (u, v) = (intr.fx * c.x / c.z + intr.cx, intr.fy * c.y / c.z + intr.cy);
            let (ur, vr) = (u.round(), v.round());
            if !(ur >= 0.0 && vr >= 0.0 && ur < w as f64 && vr < h as f64) {
                continue;
            }
            let Some(&z) = frame.depth_m.get(vr as usize * w + ur as usize) else { continue };
            if z.is_finite() && z > 0.0 && (z as f64 - c.z).abs() <= tolerance_m as f64 {
                out.push([u as f32, v as f32]);
            }
        }
        out
    }

    /// Box carving, step one: per point of the instance, whether it stays. A point `frame`
    /// sees (on measured depth within `tolerance_m`) goes when it lies outside every box in
    /// `own` (the boxes of this frame's detections fused into it, each grown by `margin_frac`
    /// of its size plus a pixel) and inside one of `others` (the boxes of other instances'
    /// detections): a box holds its object's whole visible extent, so such a point is a
    /// neighbour's, taken in through a box mask in another view. With `shared`, a seen point
    /// inside its own box also goes when it lies inside another box whose instance (in
    /// `shared`, with that box) holds a point within `delta_m`: the seam two box masks both
    /// took (touching desks, a chair pushed under a table) belongs to neither for sure.
    #[allow(clippy::too_many_arguments)]
    pub fn carve_keep(
        &self,
        frame: &PosedFrame,
        camera_from_world: &nalgebra::Isometry3<f64>,
        tolerance_m: f32,
        own: &[[f32; 4]],
        others: &[[f32; 4]],
        shared: &[(&FusedInstance, [f32; 4])],
        margin_frac: f32,
        delta_m: f32,
    ) -> Vec<bool> {
        let n = self.points_m().len();
        if own.is_empty() || others.is_empty() || margin_frac <= 0.0 {
            return vec![true; n];
        }
        let grown: Vec<[f32; 4]> = own
            .iter()
            .map(|b| {
                let (mx, my) = (margin_frac * (b[2] - b[0]) + 1.0, margin_frac * (b[3] - b[1]) + 1.0);
                [b[0] - mx, b[1] - my, b[2] + mx, b[3] + my]
            })
            .collect();
        let inside = |b: &[f32; 4], u: f32, v: f32| u >= b[0] && u <= b[2] && v >= b[1] && v <= b[3];
        let intr = &frame.intrinsics;
        let (w, h) = (intr.width as usize, intr.height as usize);
        self.points_m()
            .iter()
            .map(|p| {
                let c = camera_from_world * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64);
                if c.z <= 1e-3 {
                    return true;
                }
                let (u, v) = (intr.fx * c.x / c.z + intr.cx, intr.fy * c.y / c.z + intr.cy);
                let (ur, vr) = (u.round(), v.round());
                if !(ur >= 0.0 && vr >= 0.0 && ur < w as f64 && vr < h as f64) {
                    return true;
                }
                let visible = frame
                    .depth_m
                    .get(vr as usize * w + ur as usize)
                    .is_some_and(|&z| z.is_finite() && z > 0.0 && (z as f64 - c.z).abs() <= tolerance_m as f64);
                let (u, v) = (u as f32, v as f32);
                if !visible {
                    return true;
                }
                if grown.iter().any(|b| inside(b, u, v)) {
                    return !shared.iter().any(|(o, b)| inside(b, u, v) && o.grid.has_neighbour(p, delta_m));
                }
                !others.iter().any(|b| inside(b, u, v))
            })
            .collect()
    }

    /// Box carving, step two: keeps the points `keep` flags ([`Self::carve_keep`]), unless
    /// that drops half of them or more (the association, not the points, is wrong then).
    /// Returns how many voxels were dropped.
    pub fn carve(&mut self, keep: &[bool]) -> usize {
        let dropped = keep.iter().filter(|k| !**k).count();
        if dropped == 0 || 2 * dropped >= keep.len() {
            return 0;
        }
        let dropped = self.grid.retain(keep);
        self.aabb = aabb_of(self.points_m());
        self.index = None;
        dropped
    }

    /// The instance's points (voxel means).
    pub fn points_m(&self) -> &[[f32; 3]] {
        &self.grid.cloud().points_m
    }

    /// nnratio of `points` against this instance with the configured backend.
    pub fn nnratio_of(&mut self, points: &[[f32; 3]], params: &FusionParams) -> f32 {
        match params.nn_backend {
            NnBackend::VoxelHash if params.voxel_size_m == self.grid.voxel_size_m() => {
                self.grid.nnratio_of(points, params.delta_nn_m)
            }
            _ => {
                let index =
                    self.index.get_or_insert_with(|| PointIndex::build(&self.grid.cloud().points_m, params.nn_backend));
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
        self.detected_frames.insert(frame_index);
        self.view_frames.insert(frame_index);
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
        self.detected_frames.union_with(&other.detected_frames);
        self.view_frames.union_with(&other.view_frames);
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
    /// Dropped: a detector box inside a larger box of the same label (a part of that object).
    pub skipped_part: usize,
    /// Dropped: too few valid 3D points (after DBSCAN).
    pub skipped_points: usize,
    /// Observations merged into an instance.
    pub merged: usize,
    /// Instances started.
    pub created: usize,
    /// Instance pairs merged by refinement.
    pub refine_merges: usize,
    /// Voxels dropped by box carving (`box_carve_margin_frac`).
    pub box_carved_points: usize,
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
    /// Time carving the observed free space, ms.
    pub free_space_ms: f64,
    /// Frames whose rays were carved into the free space.
    pub free_space_frames: usize,
}

impl FusionStats {
    /// Total fusion time, ms.
    pub fn total_ms(&self) -> f64 {
        self.lift_ms + self.associate_ms + self.refine_ms + self.scene_ms + self.free_space_ms
    }
}

/// The incremental fusion state: feed frames with [`Fusion::add_frame`], then [`Fusion::finish`].
#[derive(Debug, Clone)]
pub struct Fusion {
    params: FusionParams,
    instances: Vec<FusedInstance>,
    next_id: u32,
    frame_index: usize,
    scene: VoxelMap<VoxelAccum>,
    /// One frame's scene samples per voxel (a buffer reused frame to frame).
    scene_frame: VoxelMap<VoxelAccum>,
    floor: FloorEstimate,
    floor_z_m: Option<f32>,
    /// Camera pose of every fused frame.
    trajectory: Vec<TrajectoryPose>,
    /// Ray-carved free space (`None` when `free_space_resolution_m` is 0).
    free_space: Option<FreeSpaceCarver>,
    stats: FusionStats,
    /// Per instance id pair (smaller first): frames in which one, undetected, lay inside the box
    /// of a same-label detection fused into the other (the fragment merge's evidence).
    box_mates: BTreeMap<(u32, u32), u32>,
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
        let free_space = (params.free_space_resolution_m > 0.0).then(|| {
            FreeSpaceCarver::new(
                params.free_space_resolution_m,
                params.free_space_min_height_m,
                params.free_space_max_height_m,
                params.free_space_max_extent_m,
            )
        });
        Ok(Self {
            params,
            instances: Vec::new(),
            next_id: 0,
            frame_index: 0,
            scene: VoxelMap::default(),
            scene_frame: VoxelMap::default(),
            floor: FloorEstimate::default(),
            floor_z_m: None,
            trajectory: Vec::new(),
            free_space,
            stats: FusionStats::default(),
            box_mates: BTreeMap::new(),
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

    /// The floor height in use (map frame, z up), once the scene shows a floor.
    pub fn floor_z_m(&self) -> Option<f32> {
        self.floor_z_m
    }

    /// The camera pose of every frame fused so far (the sensor trajectory, map frame).
    pub fn trajectory(&self) -> &[TrajectoryPose] {
        &self.trajectory
    }

    fn check_frame(&self, frame: &PosedFrame) -> Result<(), FusionError> {
        let n = frame.intrinsics.width as usize * frame.intrinsics.height as usize;
        let bad =
            |reason: String| FusionError::BadFrame { frame_index: self.frame_index, stamp_ns: frame.stamp_ns, reason };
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
        if det.mask.width != intr.width || det.mask.height != intr.height || det.mask.bits.len() != frame.depth_m.len()
        {
            tracing::warn!(
                frame = self.frame_index,
                detection_index,
                "mask size differs from the frame; detection dropped"
            );
            return Err(SkipReason::Mask);
        }
        if det.score < p.min_score {
            return Err(SkipReason::Mask);
        }
        let w = intr.width as usize;
        let extent = MaskExtent::of(&det.mask.bits, w);
        if extent.count < p.min_mask_area_for(intr.width, intr.height) {
            return Err(SkipReason::Mask);
        }
        if extent.count == 0 {
            return Err(SkipReason::Points);
        }
        let stride = self.mask_stride(frame, det, &extent);
        let bits = &det.mask.bits;
        // Every `stride`-th row and column of the image, as ever, but only inside the mask's
        // bounding rectangle (nothing is set outside it).
        let up_to = |a: usize| a.div_ceil(stride) * stride;
        let (rows, cols) = ((up_to(extent.rows.0), extent.rows.1), (up_to(extent.cols.0), extent.cols.1));
        let pixels = (rows.0..=rows.1)
            .step_by(stride)
            .flat_map(move |v| (cols.0..=cols.1).step_by(stride).map(move |u| (u, v)))
            .filter(|&(u, v)| bits.get(v * w + u).copied().unwrap_or(false));
        let mut raw = backproject_uv(
            pixels,
            intr,
            &frame.depth_m,
            &frame.color_rgb8,
            &frame.world_from_camera,
            p.min_depth_m,
            p.max_depth_m,
        );
        if let (Some(floor_z), true) = (self.floor_z_m, p.floor_clearance_m > 0.0) {
            drop_below(&mut raw, floor_z + p.floor_clearance_m);
        }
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
    fn mask_stride(&self, frame: &PosedFrame, det: &Detection, extent: &MaskExtent) -> usize {
        let p = &self.params;
        if p.mask_sample_spacing_frac <= 0.0 {
            return 1;
        }
        // Every 7th pixel of the image (row-major), from the mask's first row to its last.
        let w = frame.intrinsics.width as usize;
        let (first, end) = ((extent.rows.0 * w).div_ceil(7) * 7, ((extent.rows.1 + 1) * w).min(det.mask.bits.len()));
        let mut depths: Vec<f32> = (first..end)
            .step_by(7)
            .filter_map(|i| {
                let z = *frame.depth_m.get(i)?;
                (det.mask.bits[i] && crate::geometry::depth_valid(z, p.min_depth_m, p.max_depth_m)).then_some(z)
            })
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

    /// Best instance for `obs`: (index, aggregate similarity) above the match threshold, among
    /// those `vetoed` does not rule out.
    fn best_match(&mut self, obs: &Observation, vetoed: impl Fn(usize) -> bool) -> Option<(usize, f32)> {
        let Self { params: p, instances, stats, .. } = self;
        let mut best: Option<(usize, f32)> = None;
        for (i, inst) in instances.iter_mut().enumerate() {
            if !aabbs_overlap(&inst.aabb, &obs.aabb, 0.5 * p.delta_nn_m) || vetoed(i) {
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

        // The scene (and with it the floor estimate) first, so the floor of this very frame is
        // known before its detections are lifted.
        let t = Instant::now();
        let samples = self.accumulate_scene(frame);
        let camera = frame.world_from_camera.translation.vector;
        self.floor_z_m = self.floor.floor_z_m(self.params.floor_min_share, camera.z as f32);
        self.stats.scene_ms += ms_since(t);
        self.trajectory.push(trajectory_pose(fi, frame));

        // Free space: the rays from the camera to the same samples, in the robot's height band
        // above the floor just estimated (frames before a floor is seen are not carved).
        if let Some(carver) = self.free_space.as_mut() {
            let t = Instant::now();
            carver.carve([camera.x, camera.y, camera.z], &samples.points_m, self.floor_z_m);
            self.stats.free_space_frames = carver.frames_carved();
            self.stats.free_space_ms += ms_since(t);
        }
        drop(samples);

        let t = Instant::now();
        let mut observations: Vec<Observation> = Vec::with_capacity(detections.len());
        let parts = part_detections(detections, self.params.part_box_containment_min);
        for (k, det) in detections.iter().enumerate() {
            if parts[k] {
                self.stats.skipped_part += 1;
                continue;
            }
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
        let projections = self.box_guard_projections(frame, detections, &observations);
        let boxes: Vec<[f32; 4]> = observations
            .iter()
            .map(|o| detections.get(o.source.detection_index as usize).map(|d| d.bbox_px).unwrap_or([0.0; 4]))
            .collect();
        let share = self.params.assoc_other_box_share_min;
        let vetoes: Vec<Vec<usize>> = (0..observations.len())
            .map(|k| {
                (0..projections.len())
                    .filter(|&i| {
                        projections[i].as_deref().is_some_and(|px| projects_into_other_box(px, &boxes, k, share))
                    })
                    .collect()
            })
            .collect();
        if self.params.assoc_trim_vetoed_points {
            let (delta, min_points) = (self.params.delta_nn_m, self.params.detection_min_points);
            let mut kept = Vec::with_capacity(observations.len());
            for (obs, vetoed) in observations.into_iter().zip(vetoes.iter()) {
                let obs = self.trim_observation(obs, vetoed, delta);
                if obs.cloud.len() >= min_points {
                    kept.push((obs, vetoed.clone()));
                } else {
                    self.stats.skipped_points += 1;
                    report.observations -= 1;
                }
            }
            observations = Vec::with_capacity(kept.len());
            let mut vetoes_kept = Vec::with_capacity(kept.len());
            for (o, v) in kept {
                observations.push(o);
                vetoes_kept.push(v);
            }
            self.associate_with_vetoes(&observations, &vetoes_kept, n_before, &mut matches);
        } else {
            self.associate_with_vetoes(&observations, &vetoes, n_before, &mut matches);
        }
        // (instance id, detection box, label, farthest point's camera depth) of every
        // observation fused in this frame.
        let want_mates = self.params.merge_fragments_min_box_frames > 0;
        let camera_from_world = frame.world_from_camera.inverse();
        let mut fused: Vec<(u32, [f32; 4], String, f32)> = Vec::with_capacity(observations.len());
        // (instance index, detection box) of every observation fused, for box carving.
        let mut carve: Vec<(usize, [f32; 4])> = Vec::with_capacity(observations.len());
        for (obs, m) in observations.into_iter().zip(matches) {
            let bbox = detections.get(obs.source.detection_index as usize).map(|d| d.bbox_px);
            let label = obs.label.clone();
            let far_m = if want_mates { farthest_depth_m(&obs.cloud.points_m, &camera_from_world) } else { 0.0 };
            let (id, index) = match m {
                Some(i) => {
                    self.instances[i].absorb_observation(obs, fi, &self.params);
                    report.merged += 1;
                    (self.instances[i].id, i)
                }
                None => {
                    self.create_instance(obs, fi);
                    report.created += 1;
                    (self.next_id - 1, self.instances.len() - 1)
                }
            };
            if let Some(b) = bbox {
                fused.push((id, b, label, far_m));
                carve.push((index, b));
            }
        }
        if self.params.box_carve_margin_frac > 0.0 && carve.len() >= 2 {
            let p = &self.params;
            let (tol, margin, delta) = (p.visibility_depth_tolerance_m, p.box_carve_margin_frac, p.delta_nn_m);
            let mut indices: Vec<usize> = carve.iter().map(|c| c.0).collect();
            indices.sort_unstable();
            indices.dedup();
            let meets = |a: &[f32; 4], b: &[f32; 4]| a[0] < b[2] && b[0] < a[2] && a[1] < b[3] && b[1] < a[3];
            // Every instance's flags against the map as fused, then the drops.
            let keeps: Vec<(usize, Vec<bool>)> = indices
                .iter()
                .filter_map(|&i| {
                    let inst = self.instances.get(i)?;
                    let own: Vec<[f32; 4]> = carve.iter().filter(|c| c.0 == i).map(|c| c.1).collect();
                    let others: Vec<[f32; 4]> = carve.iter().filter(|c| c.0 != i).map(|c| c.1).collect();
                    // Only where another box meets its own (grown): a neighbour's surface lies
                    // next to the object, in the image too; elsewhere carving costs and finds
                    // nothing.
                    let grown = |b: &[f32; 4]| {
                        let (mx, my) = (margin * (b[2] - b[0]) + 1.0, margin * (b[3] - b[1]) + 1.0);
                        [b[0] - mx, b[1] - my, b[2] + mx, b[3] + my]
                    };
                    if !own.iter().any(|b| others.iter().any(|o| meets(&grown(b), o))) {
                        return None;
                    }
                    let shared: Vec<(&FusedInstance, [f32; 4])> = if p.box_carve_shared_points {
                        carve
                            .iter()
                            .filter(|c| c.0 != i && own.iter().any(|b| meets(b, &c.1)))
                            .filter_map(|c| {
                                let o = self.instances.get(c.0)?;
                                aabbs_overlap(&o.aabb, &inst.aabb, delta).then_some((o, c.1))
                            })
                            .collect()
                    } else {
                        Vec::new()
                    };
                    Some((i, inst.carve_keep(frame, &camera_from_world, tol, &own, &others, &shared, margin, delta)))
                })
                .collect();
            for (i, keep) in keeps {
                if let Some(inst) = self.instances.get_mut(i) {
                    self.stats.box_carved_points += inst.carve(&keep);
                }
            }
        }
        self.stats.merged += report.merged;
        self.stats.created += report.created;
        // Negative evidence: instances in view but not detected in this frame; and, for the
        // fragment merge, undetected instances lying inside a same-label box fused elsewhere.
        let tol = self.params.visibility_depth_tolerance_m;
        let want_mates = want_mates && !fused.is_empty();
        let gap_m = self.params.merge_fragments_max_gap_m;
        let Self { instances, box_mates, .. } = self;
        for inst in instances.iter_mut().filter(|i| !i.view_frames.contains(fi)) {
            if !want_mates {
                if inst.in_view(frame, &camera_from_world, tol) {
                    inst.view_frames.insert(fi);
                }
                continue;
            }
            let (pixels, tried) = inst.visible_pixels_tried(frame, &camera_from_world, tol, GUARD_SAMPLES);
            if tried > 0 && 4 * pixels.len() >= tried {
                inst.view_frames.insert(fi);
            }
            if pixels.len() < GUARD_MIN_VISIBLE {
                continue;
            }
            let label = inst.label();
            let w = frame.intrinsics.width as usize;
            // The one same-label box it lies in (none when it lies in two: ambiguous).
            let mut found: Option<u32> = None;
            let mut boxes_in = 0usize;
            for (id, b, _, far_m) in fused.iter().filter(|f| f.1 != [0.0; 4] && f.2 == label && f.0 != inst.id) {
                let mut depths: Vec<f32> = pixels
                    .iter()
                    .filter(|p| p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3])
                    .filter_map(|p| frame.depth_m.get(p[1].round() as usize * w + p[0].round() as usize).copied())
                    .collect();
                if (depths.len() as f32) < FRAGMENT_BOX_SHARE * pixels.len() as f32 {
                    continue;
                }
                // Not behind the detection's object (background seen around it in its box).
                let mid = depths.len() / 2;
                let (_, median_m, _) = depths.select_nth_unstable_by(mid, f32::total_cmp);
                boxes_in += 1;
                if *median_m <= far_m + gap_m {
                    found = Some(*id);
                }
            }
            if let (Some(id), 1) = (found, boxes_in) {
                *box_mates.entry((inst.id.min(id), inst.id.max(id))).or_insert(0) += 1;
            }
        }
        self.stats.associate_ms += ms_since(t);

        self.frame_index += 1;
        self.stats.frames += 1;
        if self.params.refine_every_frames > 0 && self.frame_index.is_multiple_of(self.params.refine_every_frames) {
            self.refine(false);
        }
        report.instances = self.instances.len();
        report.fusion_ms = ms_since(t_frame);
        tracing::debug!(?report, "frame fused");
        Ok(report)
    }

    /// Best existing instance (index below `n_before`) of every observation, skipping its vetoes.
    fn associate_with_vetoes(
        &mut self,
        observations: &[Observation],
        vetoes: &[Vec<usize>],
        n_before: usize,
        matches: &mut Vec<Option<usize>>,
    ) {
        for (k, obs) in observations.iter().enumerate() {
            let vetoed = |i: usize| vetoes.get(k).is_some_and(|v| v.contains(&i));
            matches.push(self.best_match(obs, vetoed).map(|(i, _)| i).filter(|&i| i < n_before));
        }
    }

    /// Drops the points of `obs` within `delta_m` of an instance in `vetoed` (another detection's
    /// object leaking into this detection's box), and refits its box.
    fn trim_observation(&self, mut obs: Observation, vetoed: &[usize], delta_m: f32) -> Observation {
        let others: Vec<&FusedInstance> = vetoed
            .iter()
            .filter_map(|&i| self.instances.get(i))
            .filter(|inst| aabbs_overlap(&inst.aabb, &obs.aabb, 0.5 * delta_m))
            .collect();
        if others.is_empty() {
            return obs;
        }
        let keep: Vec<usize> = (0..obs.cloud.len())
            .filter(|&n| !others.iter().any(|inst| inst.grid.has_neighbour(&obs.cloud.points_m[n], delta_m)))
            .collect();
        if keep.len() < obs.cloud.len() {
            obs.cloud = obs.cloud.select(&keep);
            obs.aabb = aabb_of(&obs.cloud.points_m);
        }
        obs
    }

    /// For the reprojection guard: per instance whose box meets an observation's, its visible
    /// pixels in `frame` (`None` elsewhere, and for all when the guard is off).
    fn box_guard_projections(
        &self,
        frame: &PosedFrame,
        detections: &[Detection],
        observations: &[Observation],
    ) -> Vec<Option<Vec<[f32; 2]>>> {
        let p = &self.params;
        if p.assoc_other_box_share_min <= 0.0 || observations.len() < 2 || detections.is_empty() {
            return Vec::new();
        }
        let camera_from_world = frame.world_from_camera.inverse();
        self.instances
            .iter()
            .map(|inst| {
                observations.iter().any(|o| aabbs_overlap(&inst.aabb, &o.aabb, 0.5 * p.delta_nn_m)).then(|| {
                    inst.visible_pixels(frame, &camera_from_world, p.visibility_depth_tolerance_m, GUARD_SAMPLES)
                })
            })
            .collect()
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
            detected_frames: FrameSet::single(frame_index),
            view_frames: FrameSet::single(frame_index),
            index: None,
        });
        self.next_id += 1;
    }

    /// Adds every `scene_pixel_stride`-th pixel of `frame` to the scene cloud and the floor
    /// estimate; returns those samples (map frame).
    fn accumulate_scene(&mut self, frame: &PosedFrame) -> ColoredCloud {
        let p = &self.params;
        let intr = &frame.intrinsics;
        let (w, h, s) = (intr.width as usize, intr.height as usize, p.scene_pixel_stride);
        let pixels = (0..h).step_by(s).flat_map(move |v| (0..w).step_by(s).map(move |u| (u, v)));
        let cloud = backproject_uv(
            pixels,
            intr,
            &frame.depth_m,
            &frame.color_rgb8,
            &frame.world_from_camera,
            p.min_depth_m,
            p.max_depth_m,
        );
        let inv = 1.0 / p.scene_voxel_size_m;
        // Neighbouring samples mostly share a voxel: runs along a row are summed without a
        // look-up, then the frame's voxels (a small map that stays in cache) once each into the
        // scene.
        let mut local = std::mem::take(&mut self.scene_frame);
        local.clear();
        let mut run: Option<(u64, VoxelAccum)> = None;
        for (pt, c) in cloud.points_m.iter().zip(&cloud.colors_rgb8) {
            let key = voxel_key(pt, inv);
            match &mut run {
                Some((k, acc)) if *k == key => acc.add(pt, c),
                _ => {
                    if let Some((k, acc)) = run.take() {
                        local.entry(k).or_default().merge(&acc);
                    }
                    let mut acc = VoxelAccum::default();
                    acc.add(pt, c);
                    run = Some((key, acc));
                }
            }
            self.floor.add(pt[2]);
        }
        if let Some((k, acc)) = run {
            local.entry(k).or_default().merge(&acc);
        }
        for (k, acc) in &local {
            self.scene.entry(*k).or_default().merge(acc);
        }
        self.scene_frame = local;
        cloud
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
                let fragments = fragments_of_one_object(&self.instances[i], &self.instances[j], &self.box_mates, &p);
                if !fragments && !aabbs_overlap(&self.instances[i].aabb, &self.instances[j].aabb, 0.5 * p.delta_nn_m) {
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
                if fragments {
                    let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                    if ri != rj {
                        parent[ri.max(rj)] = ri.min(rj);
                    }
                    continue;
                }
                if p.merge_apart_codetected_frames > 0
                    && self.instances[i].detected_frames.intersection_len(&self.instances[j].detected_frames)
                        >= p.merge_apart_codetected_frames
                {
                    continue;
                }
                let (a, b) = self.instances.split_at_mut(j);
                let (inst_i, inst_j) = (&mut a[i], &mut b[0]);
                let r_ji = inst_i.nnratio_of(inst_j.points_m(), &p);
                let overlap =
                    if r_ji >= p.merge_overlap_min { r_ji } else { r_ji.max(inst_j.nnratio_of(inst_i.points_m(), &p)) };
                if overlap >= p.merge_overlap_min {
                    let (ri, rj) = (root(&mut parent, i), root(&mut parent, j));
                    if ri != rj {
                        parent[ri.max(rj)] = ri.min(rj);
                    }
                }
            }
        }
        let mut merged: Vec<Option<FusedInstance>> =
            std::mem::take(&mut self.instances).into_iter().map(Some).collect();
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
                spared
                    || (inst.grid.len() >= p.obj_min_points
                        && inst.num_detections() >= p.obj_min_detections
                        && (!is_final || inst.detection_rate() >= p.obj_min_detection_rate))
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

    /// The map [`Fusion::finish`] would give now (final refinement on a copy), while building
    /// goes on: what a save request of the online node writes.
    pub fn finished_snapshot(&self) -> Map {
        self.clone().finish().0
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
                created_unix_s: std::time::SystemTime::now()
                    .duration_since(std::time::UNIX_EPOCH)
                    .map(|d| d.as_secs() as i64)
                    .unwrap_or(0),
                tool: format!("o3dsim map_builder {}", env!("CARGO_PKG_VERSION")),
                source: String::new(),
                frames: self.stats.frames as u64,
                detections: self.stats.detections as u64,
            },
            params: serde_json::to_value(&self.params).unwrap_or(serde_json::Value::Null),
            ..Default::default()
        };
        let free_space = self.free_space.as_ref().and_then(FreeSpaceCarver::to_grid);
        Map { header, instances, scene, trajectory: self.trajectory.clone(), free_space }
    }
}

/// The trajectory entry of frame `frame_index`: its camera pose in the map frame.
fn trajectory_pose(frame_index: usize, frame: &PosedFrame) -> TrajectoryPose {
    let t = frame.world_from_camera.translation.vector;
    let q = frame.world_from_camera.rotation.quaternion();
    TrajectoryPose {
        frame_index: frame_index as u32,
        stamp_ns: frame.stamp_ns,
        map_from_camera_translation_m: [t.x as f32, t.y as f32, t.z as f32],
        map_from_camera_rotation_xyzw: [q.i as f32, q.j as f32, q.k as f32, q.w as f32],
    }
}

fn box_area(b: &[f32; 4]) -> f32 {
    (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
}

/// Flags the detector detections whose box lies at least `containment_min` (intersection over its
/// own area) inside a strictly larger box of the same label: parts of that object, e.g. an
/// armrest reported as a second chair. Ground-truth detections are never flagged; 0 = off.
pub fn part_detections(detections: &[Detection], containment_min: f32) -> Vec<bool> {
    let mut flags = vec![false; detections.len()];
    if containment_min <= 0.0 {
        return flags;
    }
    for (i, small) in detections.iter().enumerate() {
        let area = box_area(&small.bbox_px);
        if small.gt_instance_id.is_some() || area <= 0.0 {
            continue;
        }
        let label = small.label.trim();
        flags[i] = detections.iter().enumerate().any(|(j, big)| {
            if j == i
                || big.gt_instance_id.is_some()
                || !big.label.trim().eq_ignore_ascii_case(label)
                || box_area(&big.bbox_px) <= area
            {
                return false;
            }
            let (a, b) = (&small.bbox_px, &big.bbox_px);
            let inter = [a[0].max(b[0]), a[1].max(b[1]), a[2].min(b[2]), a[3].min(b[3])];
            box_area(&inter) >= containment_min * area
        });
    }
    flags
}

/// Whether `a` and `b` are fragments of one object: their boxes meet when each is grown by
/// `merge_fragments_max_gap_m`, in enough frames one of them lay (its
/// visible points, mostly) inside the box of a same-label detection that fused into the other,
/// not farther than that detection's points plus the gap (not background around it), while it
/// was itself not detected (`box_mates`, by id pair; in at least half the frames they were in
/// view together: mostly seen as one object), and they were rarely detected in one frame (at
/// most `merge_fragments_max_codetected_share`
/// of the frames they were in view together: one object gets one box per frame, two touching
/// objects get two). The caller checks the labels.
fn fragments_of_one_object(
    a: &FusedInstance,
    b: &FusedInstance,
    box_mates: &BTreeMap<(u32, u32), u32>,
    p: &FusionParams,
) -> bool {
    if p.merge_fragments_min_box_frames == 0 || !aabbs_overlap(&a.aabb, &b.aabb, p.merge_fragments_max_gap_m) {
        return false;
    }
    let key = (a.id.min(b.id), a.id.max(b.id));
    let mates = box_mates.get(&key).copied().unwrap_or(0) as usize;
    let codetected = a.detected_frames.intersection_len(&b.detected_frames);
    let covisible = a.view_frames.intersection_len(&b.view_frames);
    mates >= p.merge_fragments_min_box_frames
        && 2 * mates >= covisible
        && codetected as f32 <= p.merge_fragments_max_codetected_share * covisible as f32
}

/// The largest camera-frame depth of `points_m` (map frame), m (0 when none is in front).
fn farthest_depth_m(points_m: &[[f32; 3]], camera_from_world: &nalgebra::Isometry3<f64>) -> f32 {
    points_m
        .iter()
        .map(|p| (camera_from_world * nalgebra::Point3::new(p[0] as f64, p[1] as f64, p[2] as f64)).z as f32)
        .fold(0.0, f32::max)
}

/// Points sampled per instance for the reprojection guard.
const GUARD_SAMPLES: usize = 64;

/// Share of an undetected instance's visible points inside a same-label detection's box that
/// counts as "lying inside" it, for the fragment merge (`merge_fragments_min_box_frames`).
const FRAGMENT_BOX_SHARE: f32 = 0.5;

/// Fewest visible points for the reprojection guard to decide anything.
const GUARD_MIN_VISIBLE: usize = 8;

/// The reprojection guard: true when at least `share_min` of `pixels` (an instance's visible
/// points in a frame) lie inside one of `boxes` other than `boxes[k]`, and less than that share
/// inside `boxes[k]`: the instance is another detection's object, not box `k`'s (0 = never).
pub fn projects_into_other_box(pixels: &[[f32; 2]], boxes: &[[f32; 4]], k: usize, share_min: f32) -> bool {
    if share_min <= 0.0 || pixels.len() < GUARD_MIN_VISIBLE || k >= boxes.len() {
        return false;
    }
    let inside =
        |b: &[f32; 4]| pixels.iter().filter(|p| p[0] >= b[0] && p[0] <= b[2] && p[1] >= b[1] && p[1] <= b[3]).count();
    let need = share_min * pixels.len() as f32;
    if inside(&boxes[k]) as f32 >= need {
        return false;
    }
    boxes.iter().enumerate().any(|(j, b)| j != k && inside(b) as f32 >= need)
}

/// A set of frame indices (a bitset).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct FrameSet {
    words: Vec<u64>,
    len: usize,
}

impl FrameSet {
    /// The set holding only `frame`.
    pub fn single(frame: usize) -> Self {
        let mut s = Self::default();
        s.insert(frame);
        s
    }

    /// Adds a frame.
    pub fn insert(&mut self, frame: usize) {
        let (w, b) = (frame / 64, frame % 64);
        if self.words.len() <= w {
            self.words.resize(w + 1, 0);
        }
        if self.words[w] & (1 << b) == 0 {
            self.words[w] |= 1 << b;
            self.len += 1;
        }
    }

    /// True when `frame` is in the set.
    pub fn contains(&self, frame: usize) -> bool {
        self.words.get(frame / 64).is_some_and(|w| w & (1 << (frame % 64)) != 0)
    }

    /// Adds every frame of `other`.
    pub fn union_with(&mut self, other: &FrameSet) {
        if self.words.len() < other.words.len() {
            self.words.resize(other.words.len(), 0);
        }
        for (a, b) in self.words.iter_mut().zip(&other.words) {
            *a |= b;
        }
        self.len = self.words.iter().map(|w| w.count_ones() as usize).sum();
    }

    /// Number of frames.
    pub fn len(&self) -> usize {
        self.len
    }

    /// Number of frames in both `self` and `other`.
    pub fn intersection_len(&self, other: &FrameSet) -> usize {
        self.words.iter().zip(&other.words).map(|(a, b)| (a & b).count_ones() as usize).sum()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }
}

/// Keeps the points of `cloud` at or above `z_min_m` (in order).
fn drop_below(cloud: &mut ColoredCloud, z_min_m: f32) {
    let mut kept = 0;
    for i in 0..cloud.points_m.len() {
        if cloud.points_m[i][2] >= z_min_m {
            cloud.points_m[kept] = cloud.points_m[i];
            cloud.colors_rgb8[kept] = cloud.colors_rgb8[i];
            kept += 1;
        }
    }
    cloud.points_m.truncate(kept);
    cloud.colors_rgb8.truncate(kept);
}

/// How many pixels of a mask are set and their bounding rectangle (inclusive rows and columns).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MaskExtent {
    /// Set pixels.
    pub count: usize,
    /// First and last row with a set pixel (`(0, 0)` when none).
    pub rows: (usize, usize),
    /// First and last column with a set pixel (`(0, 0)` when none).
    pub cols: (usize, usize),
}

impl MaskExtent {
    /// Scans a row-major mask of width `w` once (byte-wise sums, so the scan vectorises).
    pub fn of(bits: &[bool], w: usize) -> Self {
        let mut e = MaskExtent { count: 0, rows: (usize::MAX, 0), cols: (usize::MAX, 0) };
        if w == 0 {
            return MaskExtent { count: 0, rows: (0, 0), cols: (0, 0) };
        }
        for (v, row) in bits.chunks(w).enumerate() {
            let n: usize = row.chunks(255).map(|c| c.iter().fold(0u8, |a, &b| a.wrapping_add(b as u8)) as usize).sum();
            if n == 0 {
                continue;
            }
            e.count += n;
            e.rows = (e.rows.0.min(v), v);
            // Whole 32-pixel blocks first (a vectorised test), then the pixel within.
            let any = |c: &[bool]| c.iter().fold(0u8, |a, &b| a | b as u8) != 0;
            let first =
                row.chunks(32).position(any).and_then(|k| row[32 * k..].iter().position(|&b| b).map(|i| 32 * k + i));
            let last_block = row.chunks(32).rposition(any);
            let last = last_block
                .and_then(|k| row[32 * k..(32 * k + 32).min(row.len())].iter().rposition(|&b| b).map(|i| 32 * k + i));
            if let (Some(a), Some(b)) = (first, last) {
                e.cols = (e.cols.0.min(a), e.cols.1.max(b));
            }
        }
        if e.count == 0 {
            e.rows = (0, 0);
            e.cols = (0, 0);
        }
        e
    }
}

/// Height histogram (1 cm bins) of every scene sample so far, for the floor height: in a z-up
/// map the floor is the lowest horizontal surface that holds a large share of what the camera
/// sees; walls spread over many bins, clutter below the floor (noise, reflections) is sparse.
#[derive(Debug, Default, Clone)]
pub struct FloorEstimate {
    /// Bin `first_bin + i` (z in cm, floored) -> (samples, sum of z).
    bins: Vec<(u64, f64)>,
    first_bin: i64,
    total: u64,
}

impl FloorEstimate {
    /// Heights beyond this many metres from the first sample are ignored (a bad pose).
    const RANGE_M: f32 = 1000.0;

    /// Adds one scene sample's height, m.
    pub fn add(&mut self, z_m: f32) {
        if !z_m.is_finite() {
            return;
        }
        let bin = crate::geometry::floor_i64(z_m * 100.0);
        if self.bins.is_empty() {
            self.first_bin = bin;
        }
        if (bin - self.first_bin).unsigned_abs() > (Self::RANGE_M * 100.0) as u64 {
            return;
        }
        if bin < self.first_bin {
            let grow = (self.first_bin - bin) as usize;
            self.bins.splice(0..0, std::iter::repeat_n((0, 0.0), grow));
            self.first_bin = bin;
        }
        let i = (bin - self.first_bin) as usize;
        if i >= self.bins.len() {
            self.bins.resize(i + 1, (0, 0.0));
        }
        let b = &mut self.bins[i];
        b.0 += 1;
        b.1 += z_m as f64;
        self.total += 1;
    }

    /// Samples added.
    pub fn len(&self) -> u64 {
        self.total
    }

    /// True when no sample was added.
    pub fn is_empty(&self) -> bool {
        self.total == 0
    }

    /// The floor height: the mean height of the lowest 3 cm slab (three adjacent bins) holding
    /// at least `min_share` of all samples, centred on its fullest bin, below `camera_z_m`;
    /// `None` when no slab qualifies.
    pub fn floor_z_m(&self, min_share: f32, camera_z_m: f32) -> Option<f32> {
        if self.total == 0 {
            return None;
        }
        let get = |i: i64| if i < 0 { (0, 0.0) } else { self.bins.get(i as usize).copied().unwrap_or((0, 0.0)) };
        let need = (min_share as f64 * self.total as f64).ceil().max(1.0) as u64;
        for k in 0..self.bins.len() as i64 {
            if get(k).0 == 0 {
                continue;
            }
            if ((self.first_bin + k) as f32) / 100.0 >= camera_z_m {
                break;
            }
            // Slabs [k-1, k+1] centred on k; the first (lowest) whose centre is a local peak.
            let (a, b, c) = (get(k - 1), get(k), get(k + 1));
            if a.0 + b.0 + c.0 >= need && b.0 >= a.0 && b.0 >= c.0 {
                return Some(((a.1 + b.1 + c.1) / (a.0 + b.0 + c.0).max(1) as f64) as f32);
            }
        }
        None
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
    progress: G,
) -> Result<(Map, FusionStats), FusionError>
where
    E: Into<Box<dyn std::error::Error + Send + Sync>>,
    P: FnMut(&PosedFrame) -> Vec<Detection>,
    G: FnMut(&Progress),
{
    let perceived = frames.into_iter().map(|r| {
        r.map(|frame| {
            let detections = perceive(&frame);
            (frame, detections)
        })
    });
    try_build_map_perceived(perceived, params, progress)
}

/// Like [`try_build_map`] for frames perceived elsewhere (each with its detections, in frame
/// order): what a map build with perception on worker threads fuses
/// ([`crate::frontend::perceive_in_order`]).
pub fn try_build_map_perceived<E, G>(
    perceived: impl IntoIterator<Item = Result<(PosedFrame, Vec<Detection>), E>>,
    params: &FusionParams,
    mut progress: G,
) -> Result<(Map, FusionStats), FusionError>
where
    E: Into<Box<dyn std::error::Error + Send + Sync>>,
    G: FnMut(&Progress),
{
    let mut fusion = Fusion::new(params.clone())?;
    for item in perceived {
        let (frame, detections) = item.map_err(|e| FusionError::Source(e.into()))?;
        let report = fusion.add_frame(&frame, &detections)?;
        progress(&Progress { report, stats: fusion.stats().clone() });
    }
    Ok(fusion.finish())
}

#[cfg(test)]
mod tests {
    use super::*;
    use o3dsim_msgs::frame::Intrinsics;
    use perception::types::Mask;
    use synth::fixture::BoxRoom;

    fn intr() -> Intrinsics {
        Intrinsics { width: 160, height: 120, fx: 130.0, fy: 130.0, cx: 80.0, cy: 60.0 }
    }

    fn det(label: &str, bbox_px: [f32; 4], gt: Option<u32>) -> Detection {
        Detection {
            label: label.into(),
            score: 0.5,
            bbox_px,
            mask: Mask { width: 1, height: 1, bits: vec![true] },
            clip: None,
            dino: None,
            text: None,
            gt_instance_id: gt,
        }
    }

    #[test]
    fn part_boxes_inside_a_same_label_box_are_flagged() {
        let dets = [
            det("chair", [100.0, 100.0, 400.0, 300.0], None),
            det("chair", [110.0, 90.0, 200.0, 150.0], None), // 5/6 inside the big chair box: a part
            det("tv", [120.0, 120.0, 160.0, 160.0], None),   // inside, other label: kept
            det("chair", [380.0, 100.0, 480.0, 200.0], None), // 1/5 inside: kept
        ];
        assert_eq!(part_detections(&dets, 0.6), vec![false, true, false, false]);
        assert_eq!(part_detections(&dets, 0.0), vec![false; 4], "0 switches the rule off");
        let gt =
            [det("chair", [100.0, 100.0, 400.0, 300.0], Some(1)), det("chair", [110.0, 110.0, 200.0, 150.0], Some(2))];
        assert_eq!(part_detections(&gt, 0.6), vec![false, false], "ground truth is never a part");
    }

    #[test]
    fn reprojection_guard_vetoes_an_instance_seen_in_another_box() {
        // Ten visible points of an instance, all in the left box.
        let px: Vec<[f32; 2]> = (0..10).map(|i| [10.0 + i as f32, 20.0]).collect();
        let boxes = [[0.0, 0.0, 40.0, 40.0], [50.0, 0.0, 90.0, 40.0], [5.0, 10.0, 80.0, 30.0]];
        assert!(!projects_into_other_box(&px, &boxes, 0, 0.5), "its own box");
        assert!(projects_into_other_box(&px, &boxes, 1, 0.5), "another object's box");
        assert!(!projects_into_other_box(&px, &boxes, 2, 0.5), "a box holding it too (overlapping boxes)");
        assert!(!projects_into_other_box(&px, &boxes, 1, 0.0), "0 switches it off");
        assert!(!projects_into_other_box(&px[..3], &boxes, 1, 0.5), "too few visible points: no decision");
    }

    #[test]
    fn frame_set_counts_distinct_frames() {
        let mut a = FrameSet::single(3);
        a.insert(3);
        a.insert(200);
        assert_eq!(a.len(), 2);
        assert!(a.contains(200) && !a.contains(199) && !a.contains(100_000));
        let mut b = FrameSet::single(4);
        b.union_with(&a);
        assert_eq!(b.len(), 3);
        assert!(b.contains(3) && b.contains(4));
        assert_eq!(a.intersection_len(&b), 2);
        assert_eq!(FrameSet::single(5).intersection_len(&a), 0);
    }

    #[test]
    fn mask_extent_matches_a_plain_scan() {
        let (w, h) = (70usize, 9usize);
        let mut bits = vec![false; w * h];
        for &(u, v) in &[(3, 2), (66, 2), (40, 5), (33, 7)] {
            bits[v * w + u] = true;
        }
        let e = MaskExtent::of(&bits, w);
        assert_eq!((e.count, e.rows, e.cols), (4, (2, 7), (3, 66)));
        assert_eq!(MaskExtent::of(&vec![false; w * h], w).count, 0);
    }

    #[test]
    fn floor_is_the_lowest_large_slab_below_the_camera() {
        let mut f = FloorEstimate::default();
        assert_eq!(f.floor_z_m(0.05, 2.0), None);
        // A few noisy samples below the floor, a floor at 0.13 m, a wall from 0.1 to 2.5 m, a
        // table top at 0.75 m.
        for i in 0..30 {
            f.add(-0.4 + 0.01 * i as f32);
        }
        for i in 0..2000 {
            f.add(0.125 + 0.01 * ((i % 10) as f32 / 10.0));
        }
        for i in 0..2400 {
            f.add(0.1 + 2.4 * i as f32 / 2400.0);
        }
        for _ in 0..900 {
            f.add(0.752);
        }
        let z = f.floor_z_m(0.05, 1.3).expect("a floor");
        assert!((z - 0.13).abs() < 0.01, "floor at {z}");
        // A camera below every slab sees no floor; an impossible share finds none.
        assert_eq!(f.floor_z_m(0.05, -1.0), None);
        assert_eq!(f.floor_z_m(0.9, 1.3), None);
    }

    /// The box of `det`'s mask as a full box mask: what a detector without a segmenter gives.
    fn box_mask(d: &Detection, w: u32, h: u32) -> Detection {
        let mut out = d.clone();
        let [x0, y0, x1, y1] = d.bbox_px;
        out.mask.bits = (0..(w * h) as usize)
            .map(|i| {
                let (u, v) = ((i % w as usize) as f32, (i / w as usize) as f32);
                u >= x0 && u <= x1 && v >= y0 && v <= y1
            })
            .collect();
        out.gt_instance_id = None;
        out
    }

    #[test]
    fn floor_points_of_a_box_mask_are_dropped() {
        let scene = BoxRoom::living_room(3);
        let intr = intr();
        // From a corner: the whole table, and the floor around its feet, inside the image.
        let pose =
            synth::fixture::look_at(&nalgebra::Vector3::new(2.7, 2.2, 1.5), &nalgebra::Vector3::new(0.0, 0.0, 0.3));
        let frame = scene.render(&intr, &pose, 0, 0.0);
        let table = crate::FramePerception::exact_labels(scene.labels(), 200)
            .expect("no model")
            .perceive(&frame)
            .into_iter()
            .find(|d| d.label == "table")
            .expect("the table in view");
        let b = table.bbox_px;
        assert!(
            b[0] > 1.0 && b[1] > 1.0 && b[2] < intr.width as f32 - 2.0 && b[3] < intr.height as f32 - 2.0,
            "table cut off: {b:?}"
        );
        let boxed = box_mask(&table, intr.width, intr.height);
        let lowest = |params: FusionParams| {
            let mut f = Fusion::new(params).expect("params");
            f.add_frame(&frame, &[]).expect("frame");
            let obs = f.lift(&frame, &boxed, 0).expect("observation");
            (f.floor_z_m(), obs.cloud.points_m.iter().map(|p| p[2]).fold(f32::INFINITY, f32::min))
        };
        let (floor, low) = lowest(FusionParams { floor_clearance_m: 0.0, ..Default::default() });
        assert!(floor.is_some_and(|z| z.abs() < 0.01), "synthetic floor at z = 0, estimated {floor:?}");
        assert!(low < 0.02, "without clearance the box mask keeps floor points (lowest {low})");
        let (_, low) = lowest(FusionParams::default());
        assert!(low >= 0.025, "floor points kept: lowest {low}");
    }

    #[test]
    fn rarely_detected_instances_are_dropped_at_the_end() {
        let scene = BoxRoom::living_room(2); // sofa, table
        let intr = intr();
        // The table is detected in 2 of 12 frames, yet in view in (nearly) all of them.
        let run = |rate: f32| {
            let params = FusionParams { obj_min_detection_rate: rate, refine_every_frames: 0, ..Default::default() };
            let mut f = Fusion::new(params).expect("params");
            for (i, frame) in scene.frames(12, intr, 0.0).enumerate() {
                let dets: Vec<Detection> = crate::FramePerception::exact_labels(scene.labels(), 50)
                    .expect("no model")
                    .perceive(&frame)
                    .into_iter()
                    .filter(|d| d.label != "table" || i < 2)
                    .collect();
                f.add_frame(&frame, &dets).expect("frame");
            }
            let table_rate = f.instances().iter().find(|i| i.label() == "table").map(|i| i.detection_rate());
            let (map, _) = f.finish();
            (table_rate, map.instances.iter().map(|i| i.label.clone()).collect::<Vec<_>>())
        };
        let (rate, labels) = run(0.0);
        let rate = rate.expect("table instance");
        assert!(rate <= 0.25, "table detected in 2 frames of about 12 in view: rate {rate}");
        assert!(labels.contains(&"table".to_string()) && labels.contains(&"sofa".to_string()), "{labels:?}");
        let (_, labels) = run(0.3);
        assert!(!labels.contains(&"table".to_string()), "{labels:?}");
        assert!(labels.contains(&"sofa".to_string()), "the always-detected sofa stays: {labels:?}");
    }

    /// An instance of `label` with points on a 10 cm square at height `z_m`, detected in
    /// `detected` and in view in `viewed` (plus `detected`).
    fn instance(id: u32, z_m: f32, detected: &[usize], viewed: &[usize]) -> FusedInstance {
        let points_m: Vec<[f32; 3]> = (0..16).map(|k| [0.025 * (k % 4) as f32, 0.025 * (k / 4) as f32, z_m]).collect();
        let cloud = ColoredCloud { colors_rgb8: vec![[0; 3]; points_m.len()], points_m };
        let mut detected_frames = FrameSet::default();
        let mut view_frames = FrameSet::default();
        detected.iter().for_each(|&f| detected_frames.insert(f));
        detected.iter().chain(viewed).for_each(|&f| view_frames.insert(f));
        FusedInstance {
            id,
            aabb: aabb_of(&cloud.points_m),
            grid: VoxelGrid::from_cloud(&cloud, 0.025),
            label_histogram: BTreeMap::from([("chair".to_string(), detected.len() as u32)]),
            embeddings: EmbeddingSet::default(),
            sources: Vec::new(),
            last_seen_frame: 0,
            detected_frames,
            view_frames,
            index: None,
        }
    }

    #[test]
    fn fragments_merge_when_mostly_seen_in_one_box_near_and_rarely_detected_together() {
        let p = FusionParams::default();
        // A seat seen in frames 0..10, its base (10 cm below) detected only in 10 and 11.
        let seat = instance(1, 0.5, &(0..10).collect::<Vec<_>>(), &[10, 11]);
        let base = instance(2, 0.4, &[10, 11], &(0..10).collect::<Vec<_>>());
        let mates = |n: u32| BTreeMap::from([((1, 2), n)]);
        assert!(fragments_of_one_object(&seat, &base, &mates(8), &p));
        // Lying in the seat's box in too few of the 12 frames in view together: two objects.
        assert!(!fragments_of_one_object(&seat, &base, &mates(4), &p));
        // Detected side by side in most frames: two touching objects, whatever the boxes say.
        let other = instance(2, 0.4, &(0..8).collect::<Vec<_>>(), &[8, 9, 10, 11]);
        assert!(!fragments_of_one_object(&seat, &other, &mates(8), &p));
        // Boxes that do not meet when each is grown by merge_fragments_max_gap_m (0.4 m apart).
        let far = instance(2, 0.1, &[10, 11], &(0..10).collect::<Vec<_>>());
        assert!(!fragments_of_one_object(&seat, &far, &mates(8), &p));
        // Off.
        let off = FusionParams { merge_fragments_min_box_frames: 0, ..FusionParams::default() };
        assert!(!fragments_of_one_object(&seat, &base, &mates(8), &off));
    }

    #[test]
    fn finished_snapshot_is_the_final_map_and_leaves_the_fusion_going() {
        let scene = BoxRoom::living_room(3);
        let mut f = Fusion::new(FusionParams::default()).expect("params");
        for frame in scene.frames(6, intr(), 0.0) {
            let dets = crate::FramePerception::exact_labels(scene.labels(), 50).expect("no model").perceive(&frame);
            f.add_frame(&frame, &dets).expect("frame");
        }
        let snap = f.finished_snapshot();
        assert_eq!(f.stats().frames, 6, "the fusion itself is untouched");
        let (map, _) = f.finish();
        assert_eq!(snap.instances, map.instances);
        assert_eq!(snap.scene, map.scene);
        // The online node's saves carry the trajectory and the free space too.
        assert_eq!(snap.trajectory.len(), 6);
        assert_eq!(snap.trajectory, map.trajectory);
        assert!(snap.free_space.is_some());
        assert_eq!(snap.free_space, map.free_space);
    }
}
