//! map_server: the messages a loaded `.o3dsim` map is served as, and a reload-safe map state.
//!
//! From a [`Map`]: the scene cloud as `sensor_msgs/PointCloud2` (xyz + packed rgb, frame `map`),
//! a `visualization_msgs/MarkerArray` (a DELETEALL first, then per instance a box in a distinct
//! colour and a "chair #3" text label), the `o3dsim_msgs/InstanceArray`, the instances as a
//! `vision_msgs/Detection3DArray`, and the `nav_msgs/OccupancyGrid` built by goal_planner. [`MapState`] keeps serving the previous map
//! when a reload finds a corrupt file. No ROS I/O here; the node publishes what this builds.

#![warn(missing_docs)]

use std::path::{Path, PathBuf};
use std::sync::Arc;

use goal_planner::{Grid, GridParams, OccupancyLayer, PlanError};
use o3dsim_msgs::map::{Map, MapFileError, MapInstance};
use o3dsim_msgs::snapshot::{map_of, snapshot_of_bytes};
use o3dsim_msgs::MapSnapshot;
use o3dsim_msgs::{
    BoundingBox3D, ColorRGBA, Detection3D, Detection3DArray, Header, InstanceArray, Marker, MarkerArray,
    ObjectHypothesis, ObjectHypothesisWithPose, OccupancyGrid, Point, PointCloud2, Pose, PoseWithCovariance,
    Quaternion, Vector3,
};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use tracing::{info, warn};

/// The ROS node name the map server runs under unless `-r __node:=` renames it. Not `map_server`:
/// that is Nav2's map server, whose `/map_server/load_map` (`nav2_msgs/srv/LoadMap`) would clash
/// with ours (`o3dsim_msgs/srv/LoadMap`). Also the key of its entry in `params/map_server.yaml`.
pub const NODE_NAME: &str = "o3dsim_map_server";

/// Where the occupancy grid is published by default. Not `/map`, which SLAM or Nav2's map server
/// own on a robot; `-r /o3dsim/map:=/map` puts it there when nothing else publishes one.
pub const GRID_TOPIC: &str = "/o3dsim/map";

/// Where the instances are published as `vision_msgs/msg/Detection3DArray` (latched).
pub const DETECTIONS_TOPIC: &str = "/o3dsim/detections";

/// The reload service, relative to the node (`/o3dsim_map_server/load_map` by default).
pub const LOAD_MAP_SERVICE: &str = "~/load_map";

/// The parameters `ros2 param set` may change while the node runs (names or `prefix.*`): how the
/// served map is turned into messages. A change serves the current map again, rebuilt with them
/// ([`MapState::set_params`]). The others (`map_path`, `maps_dir`, `max_map_bytes`,
/// `service_mapping`) are read at start only and a set is refused.
pub const RUNTIME_PARAMS: &[&str] = &["frame_id", "publish_inflated_grid", "markers.*", "grid.*"];

/// Why a map could not be (re)loaded; the previously served map stays in place.
#[derive(Debug, Error)]
pub enum MapServerError {
    /// The file is missing, truncated, corrupt or of an unsupported version.
    #[error(transparent)]
    MapFile(#[from] MapFileError),
    /// `reload` was called before any successful `load`, or the served map is a live one.
    #[error("no map file to reload (none loaded yet, or the served map came live from map_builder)")]
    NoMapLoaded,
    /// A requested file name was refused (outside the maps folder, not a regular file, too large).
    #[error(transparent)]
    Refused(#[from] o3dsim_msgs::files::FileError),
    /// A live map update did not check out (sha256 or map file validation).
    #[error(transparent)]
    Update(#[from] o3dsim_msgs::snapshot::SnapshotError),
}

impl MapServerError {
    /// The reason for a reply to a remote requester: no absolute paths, no file content.
    pub fn reply_reason(&self, name: &str) -> String {
        match self {
            MapServerError::MapFile(e) => e.reply_reason(name),
            MapServerError::NoMapLoaded => format!("{self}: name a map file"),
            MapServerError::Refused(e) => e.reply_reason(name),
            MapServerError::Update(e) => format!("live map update refused: {e}"),
        }
    }
}

/// The answer to a `~/load_map` request.
#[derive(Debug, Clone)]
pub struct LoadReply {
    /// The newly served map, when the load succeeded (the node publishes it).
    pub served: Option<Arc<ServedMap>>,
    /// Whether the load succeeded.
    pub success: bool,
    /// What happened, in terms of the requested name.
    pub message: String,
}

/// How markers look (part of `params/map_server.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MarkerParams {
    /// Draw boxes as CUBE markers (true) or LINE_LIST wireframes (false).
    pub solid_boxes: bool,
    /// Wireframe line width, m.
    pub line_width_m: f64,
    /// Height of the label text, m.
    pub text_height_m: f64,
    /// Label height above the box top, m.
    pub text_offset_m: f64,
    /// Box opacity, 0..1.
    pub box_alpha: f32,
}

impl Default for MarkerParams {
    fn default() -> Self {
        Self { solid_boxes: false, line_width_m: 0.02, text_height_m: 0.15, text_offset_m: 0.10, box_alpha: 0.9 }
    }
}

/// Everything the map server node is configured with (`params/map_server.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct MapServerParams {
    /// Map file loaded at start (empty = none).
    pub map_path: String,
    /// The only folder `~/load_map` requests may name files in (empty = the folder of
    /// `map_path`, or the working directory when that is empty too).
    pub maps_dir: String,
    /// Largest map file a load request reads, bytes.
    pub max_map_bytes: u64,
    /// Frame of every published message (REP 105 `map`, z up).
    pub frame_id: String,
    /// Publish the inflated grid (true) or the raw one Nav2 expects (false).
    pub publish_inflated_grid: bool,
    /// Marker appearance.
    pub markers: MarkerParams,
    /// Occupancy grid construction (shared with goal_planner).
    pub grid: GridParams,
}

impl Default for MapServerParams {
    fn default() -> Self {
        Self {
            map_path: String::new(),
            maps_dir: String::new(),
            max_map_bytes: o3dsim_msgs::map::MAX_MAP_FILE_BYTES,
            frame_id: "map".into(),
            publish_inflated_grid: false,
            markers: MarkerParams::default(),
            grid: GridParams::default(),
        }
    }
}

impl MapServerParams {
    /// Parses the `ros__parameters` of `node_name` from a ROS 2 params YAML (missing keys keep
    /// their defaults).
    pub fn from_ros_yaml(text: &str, node_name: &str) -> Result<Self, serde_norway::Error> {
        o3dsim_msgs::params::node_parameters(text, node_name)
    }
}

/// A distinct, stable colour per instance id: the one palette of the PNG renderer too
/// ([`o3dsim_msgs::viz::instance_rgba`]).
pub use o3dsim_msgs::viz::instance_rgba as instance_color;

/// The scene cloud as an XYZRGB `PointCloud2` (non-finite points dropped, so `is_dense` holds).
pub use o3dsim_msgs::viz::scene_cloud as scene_cloud_msg;

/// The eight corners of an instance's box: the OBB when it has an extent, else the AABB, m.
fn box_corners(inst: &MapInstance) -> Option<[[f64; 3]; 8]> {
    let o = &inst.obb;
    let use_obb = o.half_extents_m.iter().any(|h| *h > 0.0);
    let (fp, z0, z1) = if use_obb {
        let f = o.footprint_m();
        (f, o.center_m[2] - o.half_extents_m[2], o.center_m[2] + o.half_extents_m[2])
    } else {
        let (a, b) = (inst.aabb.min_m, inst.aabb.max_m);
        ([[a[0], a[1]], [b[0], a[1]], [b[0], b[1]], [a[0], b[1]]], a[2], b[2])
    };
    let mut out = [[0.0f64; 3]; 8];
    for (k, c) in fp.iter().enumerate() {
        out[k] = [f64::from(c[0]), f64::from(c[1]), f64::from(z0)];
        out[k + 4] = [f64::from(c[0]), f64::from(c[1]), f64::from(z1)];
    }
    out.iter().flatten().all(|v| v.is_finite()).then_some(out)
}

/// Instance markers: a DELETEALL marker first (clears stale ones from a previous map), then per
/// instance a box (ns `instance_boxes`, id = instance id) and a TEXT_VIEW_FACING label
/// "label #id" (ns `instance_labels`). `highlight` draws one instance thicker with a `>` mark.
/// Instances with non-finite geometry are skipped (logged).
pub fn instance_markers(
    instances: &[MapInstance],
    header: &Header,
    params: &MarkerParams,
    highlight: Option<u32>,
) -> MarkerArray {
    let mut markers = vec![Marker { header: header.clone(), action: Marker::DELETEALL, ..Marker::default() }];
    let mut skipped = 0usize;
    for inst in instances {
        let Some(corners) = box_corners(inst) else {
            skipped += 1;
            continue;
        };
        let hl = highlight == Some(inst.id);
        let color = instance_color(inst.id, params.box_alpha);
        let id = i32::try_from(inst.id).unwrap_or(i32::MAX);
        let mut bx = Marker {
            header: header.clone(),
            ns: "instance_boxes".into(),
            id,
            action: Marker::ADD,
            color,
            ..Marker::default()
        };
        if params.solid_boxes {
            let (c, s) = (&inst.obb.center_m, inst.obb.size_m());
            let size = if s.iter().any(|v| *v > 0.0) { s } else { inst.aabb.size_m() };
            let center = if s.iter().any(|v| *v > 0.0) { *c } else { inst.aabb.center_m() };
            bx.marker_type = Marker::CUBE;
            bx.pose = Pose {
                position: Point { x: f64::from(center[0]), y: f64::from(center[1]), z: f64::from(center[2]) },
                orientation: Quaternion::from_yaw(f64::from(inst.obb.yaw_rad)),
            };
            bx.scale = Vector3 {
                x: f64::from(size[0]).max(0.01),
                y: f64::from(size[1]).max(0.01),
                z: f64::from(size[2]).max(0.01),
            };
        } else {
            bx.marker_type = Marker::LINE_LIST;
            bx.scale = Vector3 { x: params.line_width_m * if hl { 3.0 } else { 1.0 }, y: 0.0, z: 0.0 };
            const EDGES: [(usize, usize); 12] =
                [(0, 1), (1, 2), (2, 3), (3, 0), (4, 5), (5, 6), (6, 7), (7, 4), (0, 4), (1, 5), (2, 6), (3, 7)];
            bx.points = EDGES
                .iter()
                .flat_map(|(a, b)| [corners[*a], corners[*b]])
                .map(|p| Point { x: p[0], y: p[1], z: p[2] })
                .collect();
        }
        let top = corners.iter().map(|c| c[2]).fold(f64::NEG_INFINITY, f64::max);
        let (cx, cy) = (
            corners[..4].iter().map(|c| c[0]).sum::<f64>() / 4.0,
            corners[..4].iter().map(|c| c[1]).sum::<f64>() / 4.0,
        );
        let label = Marker {
            header: header.clone(),
            ns: "instance_labels".into(),
            id,
            marker_type: Marker::TEXT_VIEW_FACING,
            action: Marker::ADD,
            pose: Pose {
                position: Point { x: cx, y: cy, z: top + params.text_offset_m },
                orientation: Quaternion::default(),
            },
            scale: Vector3 { x: 0.0, y: 0.0, z: params.text_height_m },
            color: ColorRGBA { a: 1.0, ..color },
            text: format!("{}{} #{}", if hl { "> " } else { "" }, inst.label, inst.id),
            ..Marker::default()
        };
        markers.push(bx);
        markers.push(label);
    }
    if skipped > 0 {
        warn!(skipped, "instances with non-finite boxes left out of the markers");
    }
    MarkerArray { markers }
}

/// The map's `InstanceArray` with `header`.
pub fn instance_array(map: &Map, header: Header) -> InstanceArray {
    InstanceArray { header, instances: map.instances.iter().map(MapInstance::to_ros).collect() }
}

/// The gravity-aligned box of an instance as a pose (centre, yaw about +z) and full side lengths,
/// m: the OBB when it has an extent, else the AABB (yaw 0). None when any of it is not finite.
fn instance_box(inst: &MapInstance) -> Option<BoundingBox3D> {
    let o = &inst.obb;
    let (center_m, size_m, yaw_rad) = if o.half_extents_m.iter().any(|h| *h > 0.0) {
        (o.center_m, o.size_m(), o.yaw_rad)
    } else {
        (inst.aabb.center_m(), inst.aabb.size_m(), 0.0)
    };
    let finite = center_m.iter().chain(size_m.iter()).all(|v| v.is_finite()) && yaw_rad.is_finite();
    finite.then(|| BoundingBox3D {
        center: Pose {
            position: Point { x: f64::from(center_m[0]), y: f64::from(center_m[1]), z: f64::from(center_m[2]) },
            orientation: Quaternion::from_yaw(f64::from(yaw_rad)),
        },
        size: Vector3 { x: f64::from(size_m[0]), y: f64::from(size_m[1]), z: f64::from(size_m[2]) },
    })
}

/// The instances as a `vision_msgs/Detection3DArray`: one detection per instance (id = instance
/// id, one hypothesis with class_id = label, score = label confidence, pose = box centre) with its
/// gravity-aligned box; every header is `header`. Instances with non-finite geometry are skipped
/// (logged).
pub fn instance_detections(instances: &[MapInstance], header: &Header) -> Detection3DArray {
    let mut skipped = 0usize;
    let detections = instances
        .iter()
        .filter_map(|inst| {
            let Some(bbox) = instance_box(inst) else {
                skipped += 1;
                return None;
            };
            let hypothesis = ObjectHypothesisWithPose {
                hypothesis: ObjectHypothesis {
                    class_id: inst.label.clone(),
                    score: f64::from(inst.label_confidence()),
                },
                pose: PoseWithCovariance { pose: bbox.center, ..PoseWithCovariance::default() },
            };
            Some(Detection3D { header: header.clone(), results: vec![hypothesis], bbox, id: inst.id.to_string() })
        })
        .collect();
    if skipped > 0 {
        warn!(skipped, "instances with non-finite boxes left out of the detections");
    }
    Detection3DArray { header: header.clone(), detections }
}

/// Builds the occupancy grid from the map's scene cloud, observed free space and trajectory
/// (see goal_planner's [`Grid::from_map`]), the grid the goal planner plans on.
pub fn build_grid(map: &Map, params: &GridParams) -> Result<Grid, PlanError> {
    Grid::from_map(map, params)
}

/// The messages of one loaded map, built once per load.
#[derive(Debug, Clone)]
pub struct MapMessages {
    /// Scene cloud.
    pub cloud: PointCloud2,
    /// Instance boxes and labels (DELETEALL first).
    pub markers: MarkerArray,
    /// Instance summaries.
    pub instances: InstanceArray,
    /// The instances as 3D detections (`/o3dsim/detections`, latched).
    pub detections: Detection3DArray,
    /// Occupancy grid, when the scene cloud allowed building one.
    pub grid: Option<OccupancyGrid>,
    /// The whole map with its version and sha256, for the nodes that follow the served map
    /// (`/o3dsim/map_snapshot`, latched).
    pub snapshot: MapSnapshot,
}

/// A successfully loaded map with its grid and messages.
#[derive(Debug, Clone)]
pub struct ServedMap {
    /// The file it came from (`map_builder` for a live map).
    pub path: PathBuf,
    /// The version it is served as (1 for the first map, +1 for each later one).
    pub version: u64,
    /// The map.
    pub map: Map,
    /// The occupancy grid (None when the scene cloud is empty or all NaN; see `grid_error`).
    pub grid: Option<Grid>,
    /// Why no grid could be built.
    pub grid_error: Option<String>,
    /// The messages to publish.
    pub messages: MapMessages,
}

impl ServedMap {
    /// Builds the grid and messages for `map` (encoded as `bytes`) as `version`, stamped
    /// `stamp_ns`. A grid failure is not fatal: the cloud, markers and instances are still served.
    pub fn build(
        path: PathBuf,
        map: Map,
        bytes: Vec<u8>,
        version: u64,
        params: &MapServerParams,
        stamp_ns: i64,
    ) -> Self {
        let header = Header::new(stamp_ns, params.frame_id.clone());
        let source =
            path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| path.display().to_string());
        let snapshot = snapshot_of_bytes(bytes, map.instances.len(), &params.frame_id, version, &source, stamp_ns);
        let (grid, grid_error) = match build_grid(&map, &params.grid) {
            Ok(g) => (Some(g), None),
            Err(e) => {
                warn!(path = %path.display(), error = %e, "no occupancy grid for this map");
                (None, Some(e.to_string()))
            }
        };
        let layer = if params.publish_inflated_grid { OccupancyLayer::Inflated } else { OccupancyLayer::Raw };
        let messages = MapMessages {
            cloud: scene_cloud_msg(&map, header.clone()),
            markers: instance_markers(&map.instances, &header, &params.markers, None),
            instances: instance_array(&map, header.clone()),
            detections: instance_detections(&map.instances, &header),
            grid: grid.as_ref().map(|g| g.to_occupancy_grid(header.clone(), layer)),
            snapshot,
        };
        Self { path, version, map, grid, grid_error, messages }
    }
}

/// The map being served. `load`/`reload` replace it only on success, so a corrupt new file
/// leaves the previous map in service (the error is returned for the node to log/report).
#[derive(Debug, Clone, Default)]
pub struct MapState {
    params: MapServerParams,
    path: Option<PathBuf>,
    current: Option<Arc<ServedMap>>,
    version: u64,
}

impl MapState {
    /// An empty state with `params`.
    pub fn new(params: MapServerParams) -> Self {
        Self { params, path: None, current: None, version: 0 }
    }
    /// The parameters.
    pub fn params(&self) -> &MapServerParams {
        &self.params
    }
    /// The map in service, if any.
    pub fn current(&self) -> Option<&Arc<ServedMap>> {
        self.current.as_ref()
    }
    /// Loads `path` (remembered for `reload` once it is served). On error the previous map
    /// stays in service and `reload` still means the served map.
    pub fn load(&mut self, path: &Path, stamp_ns: i64) -> Result<Arc<ServedMap>, MapServerError> {
        let bytes = o3dsim_msgs::files::read_regular(path, self.params.max_map_bytes).map_err(MapFileError::from);
        let (map, bytes) = match bytes.and_then(|b| Map::from_bytes(&b, path).map(|m| (m, b))) {
            Ok(m) => m,
            Err(e) => {
                if self.current.is_some() {
                    warn!(path = %path.display(), error = %e, "map reload failed; keeping the previous map");
                }
                return Err(e.into());
            }
        };
        self.version += 1;
        let served = Arc::new(ServedMap::build(path.to_path_buf(), map, bytes, self.version, &self.params, stamp_ns));
        info!(
            path = %path.display(),
            instances = served.map.instances.len(),
            scene_points = served.map.scene.points_m.len(),
            "map loaded"
        );
        self.path = Some(path.to_path_buf());
        self.current = Some(served.clone());
        Ok(served)
    }

    /// Serves a map handed over by the online map_builder (`/o3dsim/map_update`) as the next
    /// version, after checking its sha256 and decoding it fully; on error the previous map stays.
    /// A later empty-name reload then has no file to reread and says so.
    pub fn serve_update(&mut self, update: &MapSnapshot, stamp_ns: i64) -> Result<Arc<ServedMap>, MapServerError> {
        let version = map_of(update)?;
        let map = Arc::try_unwrap(version.map).unwrap_or_else(|shared| (*shared).clone());
        self.version += 1;
        let source = if update.source.is_empty() { "map_builder" } else { update.source.as_str() };
        let served = Arc::new(ServedMap::build(
            PathBuf::from(source),
            map,
            update.data.clone(),
            self.version,
            &self.params,
            stamp_ns,
        ));
        info!(version = self.version, instances = served.map.instances.len(), source, "live map update served");
        self.path = None;
        self.current = Some(served.clone());
        Ok(served)
    }

    /// Serves a DDS `load_map` request: an empty name reloads the served map, any other name
    /// must name a regular file inside `maps` ([`MapsDir::resolve`](o3dsim_msgs::files::MapsDir::resolve)).
    /// The reply names files relative to the maps folder and never quotes file content.
    pub fn handle_request(&mut self, maps: &o3dsim_msgs::files::MapsDir, name: &str, stamp_ns: i64) -> LoadReply {
        let shown = if name.is_empty() {
            self.path.as_deref().map(|p| maps.display_name(p)).unwrap_or_default()
        } else {
            name.to_string()
        };
        let result = if name.is_empty() {
            self.reload(stamp_ns)
        } else {
            maps.resolve(name).map_err(MapServerError::from).and_then(|p| self.load(&p, stamp_ns))
        };
        match result {
            Ok(served) => LoadReply {
                message: format!(
                    "loaded '{shown}' ({} instances, {} scene points)",
                    served.map.instances.len(),
                    served.map.scene.points_m.len()
                ),
                served: Some(served),
                success: true,
            },
            Err(e) => {
                let kept = self
                    .current()
                    .map(|c| format!("; still serving '{}'", maps.display_name(&c.path)))
                    .unwrap_or_default();
                warn!(request = %name, error = %e, "load_map refused{kept}");
                LoadReply { served: None, success: false, message: format!("{}{kept}", e.reply_reason(&shown)) }
            }
        }
    }

    /// Replaces the parameters (a runtime change of [`RUNTIME_PARAMS`]) and serves the current
    /// map again as the next version, its grid and messages rebuilt with them and stamped
    /// `stamp_ns`; `None` when no map is served yet (the next one uses them).
    pub fn set_params(&mut self, params: MapServerParams, stamp_ns: i64) -> Option<Arc<ServedMap>> {
        self.params = params;
        let current = self.current.clone()?;
        self.version += 1;
        let served = Arc::new(ServedMap::build(
            current.path.clone(),
            current.map.clone(),
            current.messages.snapshot.data.clone(),
            self.version,
            &self.params,
            stamp_ns,
        ));
        info!(version = self.version, "map served again with changed parameters");
        self.current = Some(served.clone());
        Some(served)
    }

    /// Reloads the path of the map being served.
    pub fn reload(&mut self, stamp_ns: i64) -> Result<Arc<ServedMap>, MapServerError> {
        let path = self.path.clone().ok_or(MapServerError::NoMapLoaded)?;
        self.load(&path, stamp_ns)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use o3dsim_msgs::map::{Aabb3, Obb3, SceneCloud};

    fn inst(id: u32, label: &str, c: [f32; 3]) -> MapInstance {
        MapInstance {
            id,
            label: label.into(),
            label_histogram: [(label.to_string(), 3)].into_iter().collect(),
            num_detections: 3,
            points_m: vec![c],
            colors_rgb8: vec![[255, 0, 0]],
            centroid_m: c,
            aabb: Aabb3 { min_m: [c[0] - 0.2, c[1] - 0.2, 0.0], max_m: [c[0] + 0.2, c[1] + 0.2, 0.8] },
            obb: Obb3 { center_m: [c[0], c[1], 0.4], half_extents_m: [0.2, 0.3, 0.4], yaw_rad: 0.3 },
            embeddings: Default::default(),
            sources: Vec::new(),
        }
    }

    fn toy_map() -> Map {
        let mut scene = SceneCloud { voxel_size_m: 0.05, ..SceneCloud::default() };
        for i in 0..40 {
            for j in 0..40 {
                scene.points_m.push([i as f32 * 0.05, j as f32 * 0.05, 0.0]);
                scene.colors_rgb8.push([100, 100, 100]);
            }
        }
        scene.points_m.push([f32::NAN, 0.0, 0.0]);
        scene.colors_rgb8.push([0, 0, 0]);
        Map {
            instances: vec![inst(3, "chair", [1.0, 1.0, 0.4]), inst(5, "table", [0.5, 1.5, 0.4])],
            scene,
            ..Map::default()
        }
    }

    #[test]
    fn markers_start_with_deleteall_then_box_and_label() {
        let m = toy_map();
        let h = Header::new(7, "map");
        let a = instance_markers(&m.instances, &h, &MarkerParams::default(), Some(5));
        assert_eq!(a.markers[0].action, Marker::DELETEALL);
        assert_eq!(a.markers.len(), 1 + 2 * 2);
        let bx = &a.markers[1];
        assert_eq!((bx.marker_type, bx.ns.as_str(), bx.id), (Marker::LINE_LIST, "instance_boxes", 3));
        assert_eq!(bx.points.len(), 24);
        assert_eq!(bx.header.frame_id, "map");
        let label = &a.markers[2];
        assert_eq!(label.marker_type, Marker::TEXT_VIEW_FACING);
        assert_eq!(label.text, "chair #3");
        assert!((label.pose.position.z - 0.9).abs() < 1e-6);
        assert_eq!(a.markers[4].text, "> table #5");
        assert_ne!(a.markers[1].color, a.markers[3].color, "distinct colours");
        let solid =
            instance_markers(&m.instances, &h, &MarkerParams { solid_boxes: true, ..MarkerParams::default() }, None);
        assert_eq!(solid.markers[1].marker_type, Marker::CUBE);
        assert!((solid.markers[1].scale.y - 0.6).abs() < 1e-6);
    }

    #[test]
    fn detections_carry_id_label_score_and_box_and_skip_nan() {
        let mut m = toy_map();
        m.instances[1].label_histogram.insert("desk".into(), 1);
        let mut bad = inst(9, "lamp", [2.0, 2.0, 0.4]);
        bad.obb.center_m[1] = f32::NAN;
        m.instances.push(bad);
        let h = Header::new(7, "map");
        let d = instance_detections(&m.instances, &h);
        assert_eq!(d.header, h);
        assert_eq!(d.detections.len(), 2, "the NaN instance is skipped");
        let chair = &d.detections[0];
        assert_eq!((chair.id.as_str(), chair.header.frame_id.as_str()), ("3", "map"));
        assert_eq!(chair.results.len(), 1);
        assert_eq!(chair.results[0].hypothesis.class_id, "chair");
        assert!((chair.results[0].hypothesis.score - 1.0).abs() < 1e-9);
        let b = &chair.bbox;
        assert_eq!((b.center.position.x, b.center.position.y), (1.0, 1.0));
        assert!((b.center.position.z - 0.4).abs() < 1e-6);
        assert_eq!(b.center.orientation, Quaternion::from_yaw(f64::from(0.3f32)));
        assert!((b.size.x - 0.4).abs() < 1e-6 && (b.size.y - 0.6).abs() < 1e-6 && (b.size.z - 0.8).abs() < 1e-6);
        assert_eq!(chair.results[0].pose.pose, b.center, "the hypothesis pose is the box centre");
        let table = &d.detections[1];
        assert_eq!((table.id.as_str(), table.results[0].hypothesis.class_id.as_str()), ("5", "table"));
        assert!((table.results[0].hypothesis.score - 0.75).abs() < 1e-6, "3 of 4 votes");
        // No OBB extent: the AABB, unrotated.
        let mut flat = inst(4, "rug", [0.0, 0.0, 0.0]);
        flat.obb.half_extents_m = [0.0; 3];
        let d = instance_detections(&[flat], &h);
        assert_eq!(d.detections[0].bbox.center.orientation, Quaternion::default());
        assert!((d.detections[0].bbox.size.x - 0.4).abs() < 1e-6);
    }

    #[test]
    fn served_messages() {
        let s = ServedMap::build("x.o3dsim".into(), toy_map(), Vec::new(), 1, &MapServerParams::default(), 9);
        assert_eq!(s.messages.cloud.width, 1600, "NaN point dropped");
        assert_eq!(s.messages.cloud.header.frame_id, "map");
        assert_eq!(s.messages.cloud.point_step, 16);
        assert_eq!(s.messages.instances.instances.len(), 2);
        assert_eq!(s.messages.instances.instances[0].label, "chair");
        assert_eq!(s.messages.detections.detections.len(), 2);
        assert_eq!(s.messages.detections.header.frame_id, "map");
        let g = s.messages.grid.as_ref().unwrap();
        assert_eq!(g.data.len(), (g.info.width * g.info.height) as usize);
        assert!(g.data.contains(&0) && g.data.contains(&-1));
        let empty = ServedMap::build("e".into(), Map::default(), Vec::new(), 1, &MapServerParams::default(), 0);
        assert!(empty.grid.is_none() && empty.grid_error.is_some());
        assert_eq!(empty.messages.markers.markers.len(), 1);
    }

    #[test]
    fn reload_keeps_previous_map_when_file_is_corrupt() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("room.o3dsim");
        toy_map().save_atomic(&path).unwrap();
        let mut state = MapState::new(MapServerParams::default());
        assert!(matches!(state.reload(0), Err(MapServerError::NoMapLoaded)));
        state.load(&path, 1).unwrap();
        let mut bytes = std::fs::read(&path).unwrap();
        let n = bytes.len();
        bytes[n - 3] ^= 0xff;
        std::fs::write(&path, &bytes).unwrap();
        let err = state.reload(2).unwrap_err();
        assert!(err.to_string().contains("checksum") || err.to_string().contains("corrupt"), "{err}");
        let cur = state.current().unwrap();
        assert_eq!(cur.map.instances.len(), 2, "previous map still served");
        std::fs::write(&path, b"junk").unwrap();
        assert!(state.reload(3).is_err());
        assert_eq!(state.current().unwrap().map.instances.len(), 2);
        let mut m = toy_map();
        m.instances.pop();
        m.save_atomic(&path).unwrap();
        state.reload(4).unwrap();
        assert_eq!(state.current().unwrap().map.instances.len(), 1);
    }

    #[test]
    fn changed_parameters_serve_the_current_map_again_built_with_them() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("room.o3dsim");
        toy_map().save_atomic(&path).unwrap();
        let mut state = MapState::new(MapServerParams::default());
        let p = MapServerParams { frame_id: "world".into(), ..MapServerParams::default() };
        assert!(state.set_params(p.clone(), 1).is_none(), "nothing served yet");
        assert_eq!(state.params().frame_id, "world");
        let first = state.load(&path, 2).unwrap();
        let mut p2 = p;
        p2.frame_id = "odom".into();
        p2.grid.resolution_m = 0.1;
        let again = state.set_params(p2, 3).unwrap();
        assert_eq!(again.version, first.version + 1);
        assert_eq!(again.messages.instances.header.frame_id, "odom");
        assert_eq!(again.messages.instances.header.stamp, o3dsim_msgs::Time { sec: 0, nanosec: 3 });
        let res = |s: &ServedMap| s.messages.grid.as_ref().map(|g| g.info.resolution);
        assert_eq!((res(&first), res(&again)), (Some(0.05), Some(0.1)));
        assert_eq!(again.messages.snapshot.data, first.messages.snapshot.data, "the same map");
        assert_eq!(state.reload(4).unwrap().messages.instances.header.frame_id, "odom", "reload keeps them");
    }

    #[test]
    fn load_requests_stay_inside_the_maps_folder_and_leak_nothing() {
        let outer = tempfile::tempdir().unwrap();
        let maps_path = outer.path().join("maps");
        std::fs::create_dir(&maps_path).unwrap();
        let good = maps_path.join("room.o3dsim");
        toy_map().save_atomic(&good).unwrap();
        let secret = outer.path().join("secret.o3dsim");
        std::fs::write(&secret, b"TOP-SECRET-BYTES").unwrap();
        std::fs::set_permissions(&secret, std::os::unix::fs::PermissionsExt::from_mode(0o600)).unwrap();
        std::fs::write(maps_path.join("junk.o3dsim"), b"TOP-SECRET-BYTES").unwrap();
        assert!(std::process::Command::new("mkfifo").arg(maps_path.join("fifo.o3dsim")).status().unwrap().success());
        let maps = o3dsim_msgs::files::MapsDir::new(&maps_path).unwrap();
        let mut state = MapState::new(MapServerParams { max_map_bytes: 1 << 20, ..MapServerParams::default() });
        assert!(state.handle_request(&maps, "room.o3dsim", 1).success);
        let outer_s = outer.path().to_str().unwrap();
        for bad in
            [secret.to_str().unwrap(), "../secret.o3dsim", "/dev/zero", "junk.o3dsim", "fifo.o3dsim", "none.o3dsim"]
        {
            let r = state.handle_request(&maps, bad, 2);
            assert!(!r.success, "{bad}");
            assert!(!r.message.contains("TOP-SECRET") && !r.message.contains("54 4f 50"), "{bad}: {}", r.message);
            assert!(!r.message.contains(&format!("{outer_s}/maps")), "{bad} leaks the layout: {}", r.message);
            assert!(r.message.contains("still serving 'room.o3dsim'"), "{}", r.message);
        }
        // After failed loads an empty request reloads the served map, not the last failed name.
        let mut m = toy_map();
        m.instances.pop();
        m.save_atomic(&good).unwrap();
        let r = state.handle_request(&maps, "", 3);
        assert!(r.success, "{}", r.message);
        assert_eq!(state.current().unwrap().map.instances.len(), 1);
        // Too large for the cap.
        let big = maps_path.join("big.o3dsim");
        std::fs::write(&big, vec![0u8; 2 << 20]).unwrap();
        let r = state.handle_request(&maps, "big.o3dsim", 4);
        assert!(!r.success && r.message.contains("larger than"), "{}", r.message);
    }

    #[test]
    fn every_served_map_is_a_new_version_and_live_updates_are_checked() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("room.o3dsim");
        toy_map().save_atomic(&path).unwrap();
        let mut state = MapState::new(MapServerParams::default());
        let first = state.load(&path, 1).unwrap();
        assert_eq!((first.version, first.messages.snapshot.version), (1, 1));
        assert_eq!(first.messages.snapshot.data, std::fs::read(&path).unwrap(), "the snapshot is the file");
        let mut live = toy_map();
        live.instances.pop();
        let update = o3dsim_msgs::snapshot::snapshot_of(&live, 0, "map_builder", 2).unwrap();
        let second = state.serve_update(&update, 3).unwrap();
        assert_eq!((second.version, second.map.instances.len()), (2, 1));
        let mut forged = update.clone();
        forged.data[40] ^= 0xff;
        assert!(matches!(state.serve_update(&forged, 4), Err(MapServerError::Update(_))));
        assert_eq!(state.current().unwrap().version, 2, "a bad update keeps the served map");
        assert!(state.reload(5).is_err(), "a live map has no file to reload");
        assert_eq!(state.load(&path, 6).unwrap().version, 3);
    }

    #[test]
    fn params_yaml_matches_defaults() {
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/map_server.yaml")).unwrap();
        assert_eq!(MapServerParams::from_ros_yaml(&text, NODE_NAME).unwrap(), MapServerParams::default());
        // The file's entry is the node's (an entry under another name would be ignored, and this
        // comparison with the defaults would pass without reading anything).
        let doc: serde_norway::Value = serde_norway::from_str(&text).unwrap();
        let entry = doc.get(NODE_NAME).and_then(|n| n.get("ros__parameters")).expect("an o3dsim_map_server entry");
        assert!(entry.get("grid").is_some() && entry.get("markers").is_some(), "{entry:?}");
        assert!(doc.get("map_server").is_none(), "Nav2's node name: its entry would not apply to ours");
    }

    #[test]
    fn colours_are_distinct() {
        let cs: Vec<ColorRGBA> = (0..8).map(|i| instance_color(i, 1.0)).collect();
        for i in 0..8 {
            for j in i + 1..8 {
                let d = (cs[i].r - cs[j].r).abs() + (cs[i].g - cs[j].g).abs() + (cs[i].b - cs[j].b).abs();
                assert!(d > 0.1, "{i} vs {j}");
            }
        }
    }
}
