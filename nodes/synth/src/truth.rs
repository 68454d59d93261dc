//! The ground truth of a generated scene as stored in `scene.json`.
//!
//! The object list uses the field names of the ReferIt3D scene files (`id`, `label`, `center`,
//! `aabb_min`, `aabb_max`, `front_point`, `yaw_rad`), so `llm_bridge::scene::load_scene` reads a
//! `scene.json` as it is, and `start` has the fields of its `Viewpoint`.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::layout::{Doorway, Layout};
use crate::SynthError;

/// One furniture object of the truth (map frame, z up, metres).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthObject {
    /// Instance id, as in the `/semantic/instance_ids` image and the label table.
    pub id: u32,
    /// Class label.
    pub label: String,
    /// Centre of the axis-aligned box, m.
    pub center: [f64; 3],
    /// Same as `center` (the objects are solid primitives), under the name the brief uses.
    pub centroid: [f64; 3],
    /// Lower corner of the axis-aligned box, m.
    pub aabb_min: [f64; 3],
    /// Upper corner of the axis-aligned box, m.
    pub aabb_max: [f64; 3],
    /// Heading of the intrinsic front, rad, for objects that have one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub yaw_rad: Option<f64>,
    /// A point on the front face (box centre pushed to the box edge along the front), m.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub front_point: Option<[f64; 3]>,
    /// The solids it is made of, as oriented boxes (cylinders and balls by their bounding box),
    /// so a point can be told apart between touching objects whose axis-aligned boxes overlap.
    /// Empty in scenes written before parts were stored.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub parts: Vec<TruthPart>,
}

/// One solid of a truth object: an oriented box (yaw about z only), map frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TruthPart {
    /// Centre, m.
    pub center_m: [f64; 3],
    /// Rotation about z, rad.
    pub yaw_rad: f64,
    /// Half side lengths along the part's own x, y, z, m.
    pub half_m: [f64; 3],
}

impl TruthPart {
    /// The part of a layout primitive (its bounding box in its own frame).
    pub fn of(part: &crate::layout::Part) -> Self {
        let half_m = match part.shape {
            crate::layout::Shape::Box { half_m } => half_m,
            crate::layout::Shape::Cylinder { radius_m, half_height_m } => [radius_m, radius_m, half_height_m],
            crate::layout::Shape::Ball { radius_m } => [radius_m; 3],
        };
        Self { center_m: part.center_m, yaw_rad: part.yaw_rad, half_m }
    }

    /// Euclidean distance from `p` to the solid, m (0 inside).
    pub fn distance_m(&self, p: [f64; 3]) -> f64 {
        let d = [p[0] - self.center_m[0], p[1] - self.center_m[1], p[2] - self.center_m[2]];
        let (s, c) = self.yaw_rad.sin_cos();
        let local = [c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]];
        let out: f64 = (0..3).map(|k| (local[k].abs() - self.half_m[k]).max(0.0).powi(2)).sum();
        out.sqrt()
    }
}

impl TruthObject {
    /// Distance in the floor plane from `xy` to the object's 2D box, m (0 inside).
    pub fn distance_to_box_xy_m(&self, xy: [f64; 2]) -> f64 {
        let dx = (self.aabb_min[0] - xy[0]).max(xy[0] - self.aabb_max[0]).max(0.0);
        let dy = (self.aabb_min[1] - xy[1]).max(xy[1] - self.aabb_max[1]).max(0.0);
        dx.hypot(dy)
    }

    /// Whether `p` lies in the box grown by `margin_m` on every side.
    pub fn contains_m(&self, p: [f64; 3], margin_m: f64) -> bool {
        (0..3).all(|k| p[k] >= self.aabb_min[k] - margin_m && p[k] <= self.aabb_max[k] + margin_m)
    }

    /// Distance from `p` to the nearest of its parts, m (0 inside; `None` without parts).
    pub fn distance_to_parts_m(&self, p: [f64; 3]) -> Option<f64> {
        self.parts.iter().map(|q| q.distance_m(p)).min_by(f64::total_cmp)
    }
}

/// The robot's start: where egocentric words ("from the left") are measured from.
pub use o3dsim_msgs::goal::Viewpoint;

/// Everything `scene.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneTruth {
    /// Scene name (`synth_seed<N>`), the `scan_id` of ReferIt3D-style loaders.
    pub scan_id: String,
    /// Generator seed.
    pub seed: u64,
    /// World frame of every coordinate (`map`).
    pub frame_id: String,
    /// Inner room bounds in the floor plane, m: `[[x_min, y_min], [x_max, y_max]]`.
    pub room_xy_m: [[f64; 2]; 2],
    /// Floor-to-ceiling height, m.
    pub wall_height_m: f64,
    /// Wall openings.
    pub doorways: Vec<Doorway>,
    /// Robot start.
    pub start: Viewpoint,
    /// Floor footprints of every obstacle (walls and furniture), for reachability checks.
    pub obstacles_xy_m: Vec<[[f64; 2]; 2]>,
    /// Furniture objects.
    pub objects: Vec<TruthObject>,
    /// Frames in the bag.
    pub num_frames: u32,
    /// Image size, pixels.
    pub image_size: [u32; 2],
}

impl SceneTruth {
    /// Derives the truth from a layout (boxes from the parts, fronts from the headings).
    pub fn from_layout(layout: &Layout, camera_height_m: f64, num_frames: u32, image_size: [u32; 2]) -> Self {
        let objects = layout
            .objects
            .iter()
            .map(|o| {
                let (lo, hi) = layout.object_aabb_m(o);
                let c = [(lo[0] + hi[0]) * 0.5, (lo[1] + hi[1]) * 0.5, (lo[2] + hi[2]) * 0.5];
                let front_point = o.front_yaw_rad.map(|yaw| {
                    // Walk from the centre along the heading to the box boundary.
                    let (s, co) = yaw.sin_cos();
                    let hx = (hi[0] - lo[0]) * 0.5;
                    let hy = (hi[1] - lo[1]) * 0.5;
                    let tx = if co.abs() > 1e-9 { hx / co.abs() } else { f64::INFINITY };
                    let ty = if s.abs() > 1e-9 { hy / s.abs() } else { f64::INFINITY };
                    let t = tx.min(ty);
                    [c[0] + co * t, c[1] + s * t, c[2]]
                });
                TruthObject {
                    id: o.id,
                    label: o.label.clone(),
                    center: c,
                    centroid: c,
                    aabb_min: lo,
                    aabb_max: hi,
                    yaw_rad: o.front_yaw_rad,
                    front_point,
                    parts: o.parts.iter().filter_map(|&i| layout.parts.get(i)).map(TruthPart::of).collect(),
                }
            })
            .collect();
        let [w, d] = layout.room_size_m;
        let [sx, sy, syaw] = layout.start_xy_yaw;
        Self {
            scan_id: format!("synth_seed{}", layout.seed),
            seed: layout.seed,
            frame_id: "map".into(),
            room_xy_m: [[0.0, 0.0], [w, d]],
            wall_height_m: layout.wall_height_m,
            doorways: layout.doorways.clone(),
            start: Viewpoint { position: [sx, sy, camera_height_m], yaw_rad: syaw },
            obstacles_xy_m: layout.obstacles_xy_m(),
            objects,
            num_frames,
            image_size,
        }
    }

    /// The object with instance id `id`.
    pub fn object(&self, id: u32) -> Option<&TruthObject> {
        self.objects.iter().find(|o| o.id == id)
    }

    /// Reads `scene.json`.
    pub fn load(path: &Path) -> Result<Self, SynthError> {
        let text = std::fs::read_to_string(path).map_err(SynthError::io(path))?;
        serde_json::from_str(&text).map_err(SynthError::json(path))
    }

    /// Writes `scene.json` (pretty, stable field order).
    pub fn save(&self, path: &Path) -> Result<(), SynthError> {
        let text = serde_json::to_string_pretty(self).map_err(SynthError::json(path))?;
        std::fs::write(path, text + "\n").map_err(SynthError::io(path))
    }
}
