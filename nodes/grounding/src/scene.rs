//! The scene the resolver works on: object instances with boxes, and the viewer (robot) pose.

use serde::{Deserialize, Serialize};
use std::path::Path;

use o3dsim_msgs::map::{Map, MapInstance};
use thiserror::Error;

/// One object instance of the map (z up, metres, map frame).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneObject {
    /// Instance id, unique within the scene.
    pub id: u32,
    /// Class label ("chair", "kitchen cabinets").
    pub label: String,
    /// Box centre.
    pub center: [f64; 3],
    /// Axis-aligned box, lower corner.
    pub aabb_min: [f64; 3],
    /// Axis-aligned box, upper corner.
    pub aabb_max: [f64; 3],
    /// A point on the object's front face, for objects with an intrinsic front (chairs, sofas).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub front_point: Option<[f64; 3]>,
    /// Heading of the oriented box about z, when known.
    #[serde(default, skip_serializing_if = "Option::is_none", alias = "obb_yaw_rad")]
    pub yaw_rad: Option<f64>,
}

impl SceneObject {
    /// An object of `label` whose axis-aligned box has `center` and `size` (m), without a front.
    pub fn axis_aligned(id: u32, label: &str, center: [f64; 3], size: [f64; 3]) -> Self {
        let half = size.map(|s| s / 2.0);
        SceneObject {
            id,
            label: label.to_string(),
            center,
            aabb_min: [center[0] - half[0], center[1] - half[1], center[2] - half[2]],
            aabb_max: [center[0] + half[0], center[1] + half[1], center[2] + half[2]],
            front_point: None,
            yaw_rad: None,
        }
    }

    /// Unit xy vector of the intrinsic front (centre → front point), when the object has one.
    pub fn front_dir_xy(&self) -> Option<[f64; 2]> {
        let f = self.front_point?;
        let d = [f[0] - self.center[0], f[1] - self.center[1]];
        let n = d[0].hypot(d[1]);
        if n > 1e-6 && n.is_finite() {
            Some([d[0] / n, d[1] / n])
        } else {
            None
        }
    }

    /// Box extent along each axis.
    pub fn size_m(&self) -> [f64; 3] {
        [self.aabb_max[0] - self.aabb_min[0], self.aabb_max[1] - self.aabb_min[1], self.aabb_max[2] - self.aabb_min[2]]
    }

    /// True when every coordinate is finite and the box is not inverted.
    pub fn is_valid(&self) -> bool {
        let all = self.center.iter().chain(&self.aabb_min).chain(&self.aabb_max).all(|v| v.is_finite());
        all && (0..3).all(|k| self.aabb_min[k] <= self.aabb_max[k])
    }
}

/// The pose egocentric words are measured from (the workspace's one viewpoint type).
pub use o3dsim_msgs::goal::Viewpoint;

/// A viewer standing at the centroid of the objects looking along +x; the ReferIt3D default,
/// where no robot pose is given.
pub fn viewer_at_centroid(objects: &[SceneObject]) -> Viewpoint {
    let centres: Vec<[f64; 3]> = objects.iter().map(|o| o.center).collect();
    Viewpoint::at_centroid(&centres)
}

/// Why a scene file could not be read.
#[derive(Debug, Error)]
pub enum SceneError {
    /// The file could not be opened or read.
    #[error("cannot read scene {path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The cause.
        #[source]
        source: std::io::Error,
    },
    /// The file is not a scene in the expected format.
    #[error("bad scene {path}: {detail}")]
    Format {
        /// The file.
        path: String,
        /// What is wrong.
        detail: String,
    },
}

#[derive(Deserialize)]
struct SceneFile {
    #[serde(default)]
    scan_id: Option<String>,
    objects: Vec<SceneObject>,
}

/// The optional average colour of a scene file's object (ReferIt3D `avg_rgb`).
#[derive(Deserialize)]
struct ColorEntry {
    id: u32,
    #[serde(default)]
    avg_rgb: Option<[f64; 3]>,
}

#[derive(Deserialize)]
struct ColorFile {
    objects: Vec<ColorEntry>,
}

/// A loaded scene: its id (ReferIt3D `scan_id`) and objects.
#[derive(Debug, Clone)]
pub struct Scene {
    /// The scan id from the file, or the file stem.
    pub scan_id: String,
    /// All object instances.
    pub objects: Vec<SceneObject>,
    /// Average colour (0–255 RGB) by instance id, for the objects whose file gives one.
    pub colors: std::collections::HashMap<u32, [f64; 3]>,
}

/// Load a ReferIt3D-style scene (`{"scan_id":..,"objects":[{id,label,center,aabb_min,aabb_max,
/// front_point?,obb_yaw_rad?}]}`); objects with non-finite or inverted boxes are rejected.
pub fn load_scene(path: &Path) -> Result<Scene, SceneError> {
    let shown = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|source| SceneError::Io { path: shown.clone(), source })?;
    let file: SceneFile =
        serde_json::from_str(&text).map_err(|e| SceneError::Format { path: shown.clone(), detail: e.to_string() })?;
    if let Some(bad) = file.objects.iter().find(|o| !o.is_valid()) {
        return Err(SceneError::Format {
            path: shown,
            detail: format!("object #{} has a non-finite or inverted box", bad.id),
        });
    }
    let scan_id =
        file.scan_id.unwrap_or_else(|| path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default());
    // Colours are optional extras: a file without them (or with odd ones) still loads.
    let colors = serde_json::from_str::<ColorFile>(&text)
        .map(|c| {
            c.objects
                .into_iter()
                .filter_map(|e| e.avg_rgb.filter(|rgb| rgb.iter().all(|v| v.is_finite())).map(|rgb| (e.id, rgb)))
                .collect()
        })
        .unwrap_or_default();
    Ok(Scene { scan_id, objects: file.objects, colors })
}

/// A map instance as the resolver's scene object: its box, centre and (when it has an oriented
/// box) yaw; map instances have no intrinsic front.
pub fn scene_object(i: &MapInstance) -> SceneObject {
    let f = |v: [f32; 3]| v.map(f64::from);
    let has_obb = i.obb.half_extents_m.iter().any(|h| *h > 0.0);
    SceneObject {
        id: i.id,
        label: i.label.clone(),
        center: f(i.aabb.center_m()),
        aabb_min: f(i.aabb.min_m),
        aabb_max: f(i.aabb.max_m),
        front_point: None,
        yaw_rad: has_obb.then_some(f64::from(i.obb.yaw_rad)),
    }
}

/// The map's instances with finite, non-inverted boxes (the rest cannot be reasoned about) and
/// how many were left out.
pub fn scene_objects(map: &Map) -> (Vec<SceneObject>, usize) {
    let objects: Vec<SceneObject> = map.instances.iter().map(scene_object).filter(SceneObject::is_valid).collect();
    let skipped = map.instances.len() - objects.len();
    (objects, skipped)
}
