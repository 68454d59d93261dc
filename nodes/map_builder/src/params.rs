//! Fusion parameters, with the paper's defaults, loadable from the ROS 2 params file
//! `params/map_builder.yaml` (`map_builder: ros__parameters: ...`).

use std::path::Path;

use serde::{Deserialize, Serialize};

/// How nearest-neighbour queries against instance clouds are answered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum NnBackend {
    /// The instance's own voxel hash: a few O(1) look-ups per point, nothing to rebuild.
    #[default]
    VoxelHash,
    /// A kiddo kd-tree per instance, built once and cached until the instance changes.
    KdTree,
    /// Exhaustive search over all points, rebuilt every query (what the paper's Python code does
    /// with `faiss.IndexFlatL2`); only for benchmarking against the reference.
    BruteForce,
}

/// Parameters of the online `map_builder` node itself (not of the fusion), which share the
/// `map_builder: ros__parameters:` block of `params/map_builder.yaml` with [`FusionParams`].
pub const NODE_PARAMS: &[&str] = &[
    "map_path",
    "maps_dir",
    "perception_params_file",
    "fusion_params_file",
    "iceoryx_service",
    "ground_truth",
    "save_every_frames",
    "publish_every_frames",
    "service_mapping",
    "label_wait_frames",
];

/// Every threshold of the 3D instance fusion; units are in the names.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct FusionParams {
    /// Voxel size of the instance clouds, m.
    pub voxel_size_m: f32,
    /// Depth below this is ignored, m.
    pub min_depth_m: f32,
    /// Depth above this is ignored, m.
    pub max_depth_m: f32,
    /// Detections with a smaller mask are ignored, pixels of a 640x480 image; other
    /// resolutions scale it by their pixel count ([`FusionParams::min_mask_area_for`]), so the
    /// same object at the same range passes or fails alike at any resolution.
    pub min_mask_area_px: usize,
    /// Mask pixels are sampled with the largest stride whose spacing at the mask's median depth
    /// stays within this fraction of a voxel (0 = every pixel, as the paper).
    pub mask_sample_spacing_frac: f32,
    /// Detections with a lower score are ignored.
    pub min_score: f32,
    /// A detector box lying at least this share inside a larger box of the same label in the same
    /// frame is a part of that object (box-in-box, which IoU-based NMS keeps) and is dropped;
    /// ground-truth detections are never dropped (0 = off; 0..1).
    pub part_box_containment_min: f32,
    /// Labels that are scene structure, not objects; their detections are dropped (case-insensitive).
    pub background_classes: Vec<String>,
    /// DBSCAN neighbourhood radius, m.
    pub dbscan_eps_m: f32,
    /// DBSCAN minimum neighbours (self included) for a core point.
    pub dbscan_min_points: usize,
    /// Detections with fewer points after DBSCAN are ignored.
    pub detection_min_points: usize,
    /// Neighbour radius of the volumetric overlap nnratio, m (the paper: the voxel size).
    pub delta_nn_m: f32,
    /// A detection joins its best instance when semantic + volumetric similarity exceeds this (0..2).
    pub match_threshold: f32,
    /// Reprojection guard of association: an instance whose visible points (projected into the
    /// detection's frame) lie at least this share inside another detection box of that frame,
    /// and less than this share inside the detection's own box, is another object and is not
    /// joined; this keeps touching same-label objects detected side by side apart (0 = off; 0..1).
    pub assoc_other_box_share_min: f32,
    /// With that guard: points of a detection lying within `delta_nn_m` of an instance it vetoed
    /// (another box's object, leaking into this box through a box mask) are dropped before
    /// association and fusion.
    pub assoc_trim_vetoed_points: bool,
    /// Box carving: after a frame is fused, an instance's points that the frame sees outside
    /// the box of its own detection (grown by this share of the box's size plus a pixel) and
    /// inside another detection's box are dropped: a neighbour's surface that a box mask took in
    /// from another view (touching desks, chairs pushed in side by side) (0 = off; 0..1).
    pub box_carve_margin_frac: f32,
    /// With box carving: a point seen inside its own detection's box is also dropped when it
    /// lies inside another detection's box of the frame whose instance holds a point within
    /// `delta_nn_m`: the seam two box masks both took (touching desks, a chair pushed under a
    /// table) is given to neither.
    pub box_carve_shared_points: bool,
    /// Merge and filter instances every this many frames (0 = only at the end).
    pub refine_every_frames: usize,
    /// Refinement merges two instances whose nnratio (either way) reaches this (0..1).
    pub merge_overlap_min: f32,
    /// ... and whose semantic similarity (1 + cos) / 2 reaches this (0.9 = cosine 0.8).
    pub merge_semantic_min: f32,
    /// Refinement never merges two instances detected in at least this many common frames: one
    /// detection fuses into one instance, so in such a frame they were two separate detections
    /// (two objects, e.g. touching desks) (0 = off), frames.
    pub merge_apart_codetected_frames: usize,
    /// Refinement also merges two same-label instances (semantic similarity at least
    /// `merge_semantic_min`, no overlap needed) when, in at least this many frames and in at
    /// least half the frames they were in view together, one of them lay inside the box of the
    /// detection that fused into the other (the one same-label box it lay in) while not detected
    /// itself: fragments of one object that box masks saw in parts (an office chair's base and
    /// its seat) (0 = off), frames.
    pub merge_fragments_min_box_frames: usize,
    /// ... and when they were detected in one frame in at most this share of the frames they
    /// were in view together (one object gets one box per frame; two touching objects two) (0..1).
    pub merge_fragments_max_codetected_share: f32,
    /// ... and when their boxes meet, each grown by this (parts of one object are near; a
    /// same-label object seen through the box, farther away, is not a part of it); also how far
    /// behind the detection's farthest point the lying-inside instance may be, m.
    pub merge_fragments_max_gap_m: f32,
    /// Instances with fewer points are dropped at refinement.
    pub obj_min_points: usize,
    /// Instances fused from fewer detections are dropped at refinement.
    pub obj_min_detections: u32,
    /// Instances detected in fewer than this share of the frames that had them in view (since
    /// their first detection) are dropped by the final refinement: a detector's consistent false
    /// positive is seen often and detected rarely (0 = off; 0..1).
    pub obj_min_detection_rate: f32,
    /// A point of an instance is in view in a frame when it projects into the image onto a
    /// measured depth within this of its own, m (a quarter of its points: the instance is in view).
    pub visibility_depth_tolerance_m: f32,
    /// Periodic refinement spares instances seen within this many frames (the final one spares none).
    pub filter_grace_frames: usize,
    /// Voxel size of the scene cloud kept for the occupancy grid, m.
    pub scene_voxel_size_m: f32,
    /// Scene cloud samples every n-th pixel in each direction (1 = all pixels).
    pub scene_pixel_stride: usize,
    /// Nearest-neighbour backend of nnratio (`voxel_hash`, `kd_tree`; `brute_force` only for benchmarks).
    pub nn_backend: NnBackend,
    /// Object points less than this above the estimated floor are dropped before voxelisation, m
    /// (box-and-depth masks hold the floor around an object's feet; 0 = keep them).
    pub floor_clearance_m: f32,
    /// The floor is the lowest 3 cm slab of the scene samples (map frame, z up) holding at least
    /// this share of them and lying below the camera (0..1).
    pub floor_min_share: f32,
    /// Cell size of the observed free space carved by the depth rays (the scene cloud's samples)
    /// for navigation, m (0 = not carved).
    pub free_space_resolution_m: f32,
    /// Lower edge of the height band above the estimated floor in which a ray counts as free
    /// space: ray parts below it (grazing the floor) do not, m.
    pub free_space_min_height_m: f32,
    /// Upper edge of that band, m. A ray passing h above the floor shows only that nothing
    /// taller than h stands in the cells it crosses: higher passes go over furniture whose top
    /// faces are sampled sparsely at grazing angles, and would carve those gaps free.
    pub free_space_max_height_m: f32,
    /// Largest side of the free-space grid, m: a frame that would stretch it further (a bad
    /// pose) is not carved.
    pub free_space_max_extent_m: f32,
    /// Keyframes: a frame is fused only when the camera moved at least this far since the last
    /// fused frame (or turned by `keyframe_min_rotation_deg`), m (0 = off: every frame).
    pub keyframe_min_translation_m: f32,
    /// Keyframes: ... or turned at least this much, degrees (0 = off).
    pub keyframe_min_rotation_deg: f32,
}

impl Default for FusionParams {
    fn default() -> Self {
        Self {
            voxel_size_m: 0.025,
            min_depth_m: 0.1,
            max_depth_m: 6.0,
            min_mask_area_px: 100,
            mask_sample_spacing_frac: 0.5,
            min_score: 0.0,
            part_box_containment_min: 0.6,
            background_classes: ["wall", "floor", "ceiling"].map(String::from).to_vec(),
            dbscan_eps_m: 0.075,
            dbscan_min_points: 10,
            detection_min_points: 16,
            delta_nn_m: 0.025,
            match_threshold: 1.2,
            assoc_other_box_share_min: 0.5,
            assoc_trim_vetoed_points: true,
            box_carve_margin_frac: 0.05,
            box_carve_shared_points: true,
            refine_every_frames: 25,
            merge_overlap_min: 0.7,
            merge_semantic_min: 0.9,
            merge_apart_codetected_frames: 0,
            merge_fragments_min_box_frames: 2,
            merge_fragments_max_codetected_share: 0.25,
            merge_fragments_max_gap_m: 0.15,
            obj_min_points: 50,
            obj_min_detections: 2,
            obj_min_detection_rate: 0.1,
            visibility_depth_tolerance_m: 0.05,
            filter_grace_frames: 25,
            scene_voxel_size_m: 0.05,
            scene_pixel_stride: 4,
            nn_backend: NnBackend::VoxelHash,
            floor_clearance_m: 0.025,
            floor_min_share: 0.05,
            free_space_resolution_m: 0.05,
            free_space_min_height_m: 0.05,
            free_space_max_height_m: 0.5,
            free_space_max_extent_m: 200.0,
            keyframe_min_translation_m: 0.0,
            keyframe_min_rotation_deg: 0.0,
        }
    }
}

/// Errors of loading or validating parameters.
#[derive(Debug, thiserror::Error)]
pub enum ParamsError {
    /// The params file could not be read.
    #[error("{path}: cannot read params: {source}")]
    Io {
        /// The file.
        path: String,
        /// Cause.
        #[source]
        source: std::io::Error,
    },
    /// The YAML does not parse or has a wrongly typed value.
    #[error("{path}: invalid params YAML: {reason}")]
    Yaml {
        /// The file (or `<string>`).
        path: String,
        /// Parser message.
        reason: String,
    },
    /// A value is out of its valid range.
    #[error("invalid parameter {name}: {reason}")]
    Invalid {
        /// Parameter name.
        name: &'static str,
        /// What is wrong.
        reason: String,
    },
}

impl FusionParams {
    /// The smallest mask kept in a `width` x `height` image: `min_mask_area_px` scaled from
    /// 640x480 by pixel count (at least 1 pixel when the parameter is on).
    pub fn min_mask_area_for(&self, width: u32, height: u32) -> usize {
        const REFERENCE_PX: f64 = 640.0 * 480.0;
        if self.min_mask_area_px == 0 {
            return 0;
        }
        let scaled = self.min_mask_area_px as f64 * (f64::from(width) * f64::from(height)) / REFERENCE_PX;
        (scaled.round() as usize).max(1)
    }

    /// Parses the `map_builder: ros__parameters:` block of a ROS 2 params YAML; missing keys keep
    /// their defaults, unknown keys are logged and ignored (the file may hold other nodes' keys).
    pub fn from_ros_yaml(text: &str, path_for_errors: &str) -> Result<Self, ParamsError> {
        let yaml_err = |reason: String| ParamsError::Yaml { path: path_for_errors.to_string(), reason };
        let root: serde_norway::Value = serde_norway::from_str(text).map_err(|e| yaml_err(e.to_string()))?;
        let block = root
            .get("map_builder")
            .and_then(|n| n.get("ros__parameters"))
            .cloned()
            .unwrap_or(serde_norway::Value::Mapping(Default::default()));
        Self::from_block(block, path_for_errors)
    }

    /// Parses the contents of a `ros__parameters:` block (a mapping; e.g. a node's merged
    /// parameters): missing keys keep their defaults, unknown keys other than [`NODE_PARAMS`]
    /// are logged and ignored.
    pub fn from_block(block: serde_norway::Value, path_for_errors: &str) -> Result<Self, ParamsError> {
        let yaml_err = |reason: String| ParamsError::Yaml { path: path_for_errors.to_string(), reason };
        if let (serde_norway::Value::Mapping(given), Ok(serde_norway::Value::Mapping(known))) =
            (&block, serde_norway::to_value(Self::default()))
        {
            for key in given.keys() {
                let node_key = key.as_str().is_some_and(|k| NODE_PARAMS.contains(&k));
                if !known.contains_key(key) && !node_key {
                    tracing::warn!(?key, file = path_for_errors, "unknown map_builder parameter ignored");
                }
            }
        }
        let params: Self = serde_norway::from_value(block).map_err(|e| yaml_err(e.to_string()))?;
        params.validate()?;
        Ok(params)
    }

    /// Reads and parses a ROS 2 params YAML file (see [`Self::from_ros_yaml`]).
    pub fn load(path: &Path) -> Result<Self, ParamsError> {
        let text = std::fs::read_to_string(path)
            .map_err(|source| ParamsError::Io { path: path.display().to_string(), source })?;
        Self::from_ros_yaml(&text, &path.display().to_string())
    }

    /// Checks value ranges (positive sizes, ordered depth range, thresholds in range).
    pub fn validate(&self) -> Result<(), ParamsError> {
        let bad = |name, reason: &str| Err(ParamsError::Invalid { name, reason: reason.to_string() });
        let positive = |v: f32| v.is_finite() && v > 0.0;
        if !positive(self.voxel_size_m) {
            return bad("voxel_size_m", "must be > 0");
        }
        if !positive(self.scene_voxel_size_m) {
            return bad("scene_voxel_size_m", "must be > 0");
        }
        if !positive(self.dbscan_eps_m) {
            return bad("dbscan_eps_m", "must be > 0");
        }
        if !positive(self.delta_nn_m) {
            return bad("delta_nn_m", "must be > 0");
        }
        if !(self.min_depth_m >= 0.0 && self.max_depth_m > self.min_depth_m) {
            return bad("max_depth_m", "need 0 <= min_depth_m < max_depth_m");
        }
        if !(0.0..=2.0).contains(&self.match_threshold) {
            return bad("match_threshold", "must be in 0..2 (semantic + volumetric)");
        }
        if !(0.0..=1.0).contains(&self.assoc_other_box_share_min) {
            return bad("assoc_other_box_share_min", "must be in 0..1");
        }
        if !(0.0..=1.0).contains(&self.box_carve_margin_frac) {
            return bad("box_carve_margin_frac", "must be in 0..1");
        }
        if !(0.0..=1.0).contains(&self.merge_overlap_min) {
            return bad("merge_overlap_min", "must be in 0..1");
        }
        if !(self.merge_fragments_max_gap_m.is_finite() && self.merge_fragments_max_gap_m >= 0.0) {
            return bad("merge_fragments_max_gap_m", "must be >= 0");
        }
        if !(0.0..=1.0).contains(&self.merge_fragments_max_codetected_share) {
            return bad("merge_fragments_max_codetected_share", "must be in 0..1");
        }
        if !(0.0..=1.0).contains(&self.merge_semantic_min) {
            return bad("merge_semantic_min", "must be in 0..1");
        }
        if !(0.0..=1.0).contains(&self.mask_sample_spacing_frac) {
            return bad("mask_sample_spacing_frac", "must be in 0..1");
        }
        if !(0.0..=1.0).contains(&self.part_box_containment_min) {
            return bad("part_box_containment_min", "must be in 0..1");
        }
        if !(0.0..=1.0).contains(&self.obj_min_detection_rate) {
            return bad("obj_min_detection_rate", "must be in 0..1");
        }
        if !positive(self.visibility_depth_tolerance_m) {
            return bad("visibility_depth_tolerance_m", "must be > 0");
        }
        if !(self.floor_clearance_m.is_finite() && self.floor_clearance_m >= 0.0) {
            return bad("floor_clearance_m", "must be >= 0");
        }
        if !(self.floor_min_share > 0.0 && self.floor_min_share <= 1.0) {
            return bad("floor_min_share", "must be in (0, 1]");
        }
        if !(self.free_space_resolution_m.is_finite() && self.free_space_resolution_m >= 0.0) {
            return bad("free_space_resolution_m", "must be >= 0 (0 = off)");
        }
        if !(self.free_space_min_height_m.is_finite() && self.free_space_max_height_m > self.free_space_min_height_m) {
            return bad("free_space_max_height_m", "need free_space_min_height_m < free_space_max_height_m");
        }
        for (name, v) in [
            ("keyframe_min_translation_m", self.keyframe_min_translation_m),
            ("keyframe_min_rotation_deg", self.keyframe_min_rotation_deg),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, "must be >= 0 (0 = off)");
            }
        }
        if !(self.free_space_max_extent_m.is_finite() && self.free_space_max_extent_m >= self.free_space_resolution_m) {
            return bad("free_space_max_extent_m", "must be finite and at least free_space_resolution_m");
        }
        if self.scene_pixel_stride == 0 {
            return bad("scene_pixel_stride", "must be >= 1");
        }
        if self.dbscan_min_points == 0 {
            return bad("dbscan_min_points", "must be >= 1");
        }
        Ok(())
    }

    /// True when `label` is one of the background classes.
    pub fn is_background(&self, label: &str) -> bool {
        self.background_classes.iter().any(|b| b.eq_ignore_ascii_case(label.trim()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mask_area_gate_scales_with_the_image() {
        let p = FusionParams::default();
        assert_eq!(p.min_mask_area_for(640, 480), 100);
        assert_eq!(p.min_mask_area_for(320, 240), 25);
        assert_eq!(p.min_mask_area_for(1280, 720), 300);
        assert_eq!(p.min_mask_area_for(4, 4), 1, "on stays on");
        let off = FusionParams { min_mask_area_px: 0, ..p };
        assert_eq!(off.min_mask_area_for(1280, 720), 0);
    }

    #[test]
    fn shipped_params_file_matches_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params/map_builder.yaml");
        let loaded = FusionParams::load(&path).unwrap();
        assert_eq!(loaded, FusionParams::default());
    }

    #[test]
    fn shipped_params_file_lists_every_node_key_and_nothing_unknown() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params/map_builder.yaml");
        let root: serde_norway::Value = serde_norway::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        let block = root["map_builder"]["ros__parameters"].as_mapping().unwrap().clone();
        let serde_norway::Value::Mapping(fusion) = serde_norway::to_value(FusionParams::default()).unwrap() else {
            panic!("not a mapping")
        };
        for key in block.keys() {
            let k = key.as_str().unwrap();
            assert!(
                fusion.contains_key(key) || NODE_PARAMS.contains(&k),
                "{k} is neither a fusion nor a node parameter"
            );
        }
        for k in NODE_PARAMS {
            assert!(block.contains_key(*k), "node parameter {k} missing from params/map_builder.yaml");
        }
        for key in fusion.keys() {
            assert!(block.contains_key(key), "fusion parameter {key:?} missing from params/map_builder.yaml");
        }
        // The node's block parses as the fusion's (node keys are not fusion parameters).
        assert_eq!(
            FusionParams::from_block(serde_norway::Value::Mapping(block), "x").unwrap(),
            FusionParams::default()
        );
    }

    #[test]
    fn partial_yaml_keeps_defaults_and_validates() {
        let p = FusionParams::from_ros_yaml("map_builder:\n  ros__parameters:\n    voxel_size_m: 0.05\n", "x").unwrap();
        assert_eq!(p.voxel_size_m, 0.05);
        assert_eq!(p.dbscan_min_points, 10);
        let err =
            FusionParams::from_ros_yaml("map_builder:\n  ros__parameters:\n    max_depth_m: 0.0\n", "x").unwrap_err();
        assert!(matches!(err, ParamsError::Invalid { name: "max_depth_m", .. }));
        assert!(FusionParams::from_ros_yaml("map_builder: [", "x").is_err());
    }
}
