//! Every latched topic of the map_server node read by an independent peer: the Cyclone DDS
//! subscriber `tests/dds/topic_subscriber.py` (PyPI `cyclonedds`, types written from the ROS 2
//! .msg definitions and `msgs/ros/o3dsim_msgs/msg/*.msg`, transient-local readers as RViz and Nav2
//! use them). Its decoded field values are checked against the map file the node serves:
//! `/o3dsim/map_snapshot` (sha256 of the bytes received = the field = the file's), `/o3dsim/instances`
//! (ids, labels, boxes), `/o3dsim/detections` (one per instance, box centre = the instance's),
//! `/o3dsim/instance_markers` (DELETEALL, then a box and a label per instance, frame `map`),
//! `/o3dsim/scene_cloud` (x, y, z, rgb fields, every point and colour of the scene) and
//! `/o3dsim/map` (the grid goal_planner builds from the same map with its parameters). After a
//! `~/load_map` (called by the Cyclone service client) a late-joining peer gets only the new map.
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds_cyclone_subscribers`.

#[path = "cyclone_client/mod.rs"]
mod cyclone_client;
#[path = "cyclone_peer/mod.rs"]
mod cyclone_peer;
#[path = "dds_common.rs"]
mod dds_common;

use std::collections::BTreeMap;
use std::path::Path;

use dds_common::*;
use goal_planner::{Grid, GridParams, OccupancyLayer};
use o3dsim_msgs::map::Map;
use o3dsim_msgs::snapshot::sha256_hex;
use o3dsim_msgs::Header;
use serde_json::Value;

/// The map_server topics with their ROS types, all latched.
const TOPICS: [(&str, &str); 6] = [
    ("/o3dsim/map_snapshot", "o3dsim_msgs/msg/MapSnapshot"),
    ("/o3dsim/instances", "o3dsim_msgs/msg/InstanceArray"),
    ("/o3dsim/detections", "vision_msgs/msg/Detection3DArray"),
    ("/o3dsim/instance_markers", "visualization_msgs/msg/MarkerArray"),
    ("/o3dsim/scene_cloud", "sensor_msgs/msg/PointCloud2"),
    ("/o3dsim/map", "nav_msgs/msg/OccupancyGrid"),
];

/// Runs `tests/dds/topic_subscriber.py` on `domain` with a latched reader per topic of
/// [`TOPICS`]; the first message of each, by topic. Panics (with the script's output) when the
/// script fails, e.g. a topic without a matching writer or message before the timeout.
fn subscribe_all(domain: u16, timeout_s: u32) -> BTreeMap<String, Value> {
    let mut args = vec!["--timeout-s".to_string(), timeout_s.to_string()];
    for (topic, ty) in TOPICS {
        args.extend(["--sub".to_string(), format!("{topic}={ty}:latched")]);
    }
    let mut got = BTreeMap::new();
    for h in cyclone_peer::run("topic_subscriber.py", domain, &args) {
        let ty = TOPICS.iter().find(|(t, _)| *t == h.topic).map(|(_, ty)| *ty);
        assert_eq!(Some(h.ty.as_str()), ty, "{}", h.topic);
        got.insert(h.topic, h.msg);
    }
    for (topic, _) in TOPICS {
        assert!(got.contains_key(topic), "no message on {topic}");
    }
    got
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {v}"))
}

fn int(v: &Value, what: &str) -> i64 {
    v.as_i64().unwrap_or_else(|| panic!("{what}: not an integer: {v}"))
}

fn text<'a>(v: &'a Value, what: &str) -> &'a str {
    v.as_str().unwrap_or_else(|| panic!("{what}: not a string: {v}"))
}

fn items<'a>(v: &'a Value, what: &str) -> &'a Vec<Value> {
    v.as_array().unwrap_or_else(|| panic!("{what}: not an array: {v}"))
}

/// `[x, y, z]` of a geometry_msgs Point/Vector3 object.
fn xyz(v: &Value, what: &str) -> [f64; 3] {
    ["x", "y", "z"].map(|k| num(&v[k], &format!("{what}.{k}")))
}

/// A float32 (or a float64 carrying an f32 of the map) as f32: serde_json parses decimals to
/// within an ulp of f64, so values are compared at the precision they were made with.
fn single(v: &Value, what: &str) -> f32 {
    num(v, what) as f32
}

/// `[x, y, z]` at f32 precision (see [`single`]).
fn xyz32(v: &Value, what: &str) -> [f32; 3] {
    xyz(v, what).map(|c| c as f32)
}

/// Equal to within a few f64 ulps (values computed in f64 on one side, parsed from text on the other).
fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(b.abs()).max(1.0)
}

/// The grid goal_planner plans on for `map`: its own parameters (`params/goal_planner.yaml`).
fn goal_planner_grid(map: &Map) -> Grid {
    let text = std::fs::read_to_string(repo_root().join("params/goal_planner.yaml")).expect("params/goal_planner.yaml");
    let doc: serde_norway::Value = serde_norway::from_str(&text).expect("goal_planner.yaml parses");
    let grid = doc["goal_planner"]["ros__parameters"]["grid"].clone();
    let params: GridParams = serde_norway::from_value(grid).expect("goal_planner grid parameters");
    Grid::from_map(map, &params).expect("a grid for the test map")
}

/// Checks every decoded message against the served map file `path` (served as `version`).
fn check_served(got: &BTreeMap<String, Value>, path: &Path, version: u64) {
    let bytes = std::fs::read(path).expect("reading the served map file");
    let map = Map::load(path).expect("loading the served map file");
    let n = map.instances.len();

    // One header for every message of a version: frame `map`, a wall-clock stamp.
    let header = &got["/o3dsim/map_snapshot"]["header"];
    assert_eq!(text(&header["frame_id"], "frame_id"), "map");
    assert!(int(&header["stamp"]["sec"], "stamp.sec") > 1_600_000_000, "{header}");
    for (topic, m) in got.iter().filter(|(t, _)| t.as_str() != "/o3dsim/instance_markers") {
        assert_eq!(&m["header"], header, "{topic}: header differs from the snapshot's");
    }

    // MapSnapshot: the file's bytes, their hash in the field and as received.
    let s = &got["/o3dsim/map_snapshot"];
    assert_eq!(s["version"].as_u64(), Some(version), "snapshot version");
    assert_eq!(text(&s["source"], "source"), path.file_name().expect("file name").to_string_lossy());
    assert_eq!(int(&s["num_instances"], "num_instances"), n as i64);
    let file_sha = sha256_hex(&bytes);
    assert_eq!(int(&s["data"]["len"], "data.len"), bytes.len() as i64, "snapshot data length");
    assert_eq!(text(&s["data"]["sha256"], "sha256 of data"), file_sha, "sha256 of the bytes received");
    assert_eq!(text(&s["sha256"], "sha256"), file_sha, "the snapshot's sha256 field");

    // InstanceArray: every instance of the file, in order.
    let inst = items(&got["/o3dsim/instances"]["instances"], "instances");
    assert_eq!(inst.len(), n, "instance count");
    for (m, w) in map.instances.iter().zip(inst) {
        let id = m.id;
        assert_eq!(int(&w["id"], "id"), i64::from(id));
        assert_eq!(text(&w["label"], "label"), m.label, "instance {id}");
        assert_eq!(single(&w["label_confidence"], "label_confidence"), m.label_confidence(), "instance {id}");
        assert_eq!(xyz32(&w["centroid"], "centroid"), m.centroid_m, "instance {id}");
        assert_eq!(xyz32(&w["aabb_min"], "aabb_min"), m.aabb.min_m, "instance {id}");
        assert_eq!(xyz32(&w["aabb_max"], "aabb_max"), m.aabb.max_m, "instance {id}");
        assert_eq!(xyz32(&w["obb_pose"]["position"], "obb_pose"), m.obb.center_m, "instance {id}");
        assert_eq!(xyz32(&w["obb_size"], "obb_size"), m.obb.size_m(), "instance {id}");
        let q = &w["obb_pose"]["orientation"];
        assert_eq!(num(&q["w"], "obb qw"), 1.0, "instance {id}: yaw 0 in the test map");
        assert_eq!(int(&w["num_points"], "num_points"), m.points_m.len() as i64, "instance {id}");
        assert_eq!(int(&w["num_detections"], "num_detections"), i64::from(m.num_detections), "instance {id}");
    }

    // Detection3DArray: one per instance, id, class and box centre the instance's.
    let det = items(&got["/o3dsim/detections"]["detections"], "detections");
    assert_eq!(det.len(), n, "detection count");
    for (m, d) in map.instances.iter().zip(det) {
        let id = m.id;
        assert_eq!(text(&d["id"], "detection id"), id.to_string());
        assert_eq!(&d["header"], header, "detection {id} header");
        let res = items(&d["results"], "results");
        assert_eq!(res.len(), 1, "detection {id}: one hypothesis");
        assert_eq!(text(&res[0]["hypothesis"]["class_id"], "class_id"), m.label, "detection {id}");
        assert_eq!(single(&res[0]["hypothesis"]["score"], "score"), m.label_confidence(), "detection {id}");
        let centre = xyz32(&d["bbox"]["center"]["position"], "bbox centre");
        assert_eq!(centre, m.obb.center_m, "detection {id}: box centre = the instance's");
        assert_eq!(xyz32(&res[0]["pose"]["pose"]["position"], "hypothesis pose"), centre, "detection {id}");
        assert_eq!(xyz32(&d["bbox"]["size"], "bbox size"), m.obb.size_m(), "detection {id}");
        assert_eq!(items(&res[0]["pose"]["covariance"], "covariance").len(), 36, "detection {id}");
    }

    // MarkerArray: DELETEALL first, then a wireframe box and a label per instance, frame `map`.
    let mk = items(&got["/o3dsim/instance_markers"]["markers"], "markers");
    assert_eq!(mk.len(), 1 + 2 * n, "marker count");
    for (i, m) in mk.iter().enumerate() {
        assert_eq!(text(&m["header"]["frame_id"], "marker frame_id"), "map", "marker {i}");
        assert_eq!(&m["header"], header, "marker {i}: header differs from the snapshot's");
    }
    assert_eq!(int(&mk[0]["action"], "action"), 3, "first marker is DELETEALL");
    for (k, m) in map.instances.iter().enumerate() {
        let (bx, label) = (&mk[1 + 2 * k], &mk[2 + 2 * k]);
        let id = i64::from(m.id);
        assert_eq!((text(&bx["ns"], "ns"), int(&bx["id"], "id")), ("instance_boxes", id));
        assert_eq!((int(&bx["type"], "type"), int(&bx["action"], "action")), (5, 0), "LINE_LIST ADD");
        let pts = items(&bx["points"], "box points");
        assert_eq!(pts.len(), 24, "instance {id}: 12 edges");
        for (p, v) in pts.iter().map(|p| xyz(p, "box point")).zip(std::iter::repeat(m)) {
            for a in 0..3 {
                let (lo, hi) = (f64::from(v.aabb.min_m[a]), f64::from(v.aabb.max_m[a]));
                assert!(p[a] >= lo - 1e-6 && p[a] <= hi + 1e-6, "instance {id}: corner {p:?} outside its box");
            }
        }
        assert_eq!((text(&label["ns"], "ns"), int(&label["id"], "id")), ("instance_labels", id));
        assert_eq!(int(&label["type"], "type"), 9, "TEXT_VIEW_FACING");
        assert_eq!(text(&label["text"], "text"), format!("{} #{}", m.label, m.id));
        let top = f64::from(m.aabb.max_m[2]);
        assert!(num(&label["pose"]["position"]["z"], "label z") > top, "instance {id}: label above the box");
    }

    // PointCloud2: x, y, z, rgb as FLOAT32 at 0, 4, 8, 12; every scene point and colour.
    let c = &got["/o3dsim/scene_cloud"];
    let fields: Vec<(String, i64, i64, i64)> = items(&c["fields"], "fields")
        .iter()
        .map(|f| {
            let name = text(&f["name"], "field name").to_string();
            (name, int(&f["offset"], "offset"), int(&f["datatype"], "datatype"), int(&f["count"], "count"))
        })
        .collect();
    let want: Vec<(String, i64, i64, i64)> =
        [("x", 0), ("y", 4), ("z", 8), ("rgb", 12)].iter().map(|(n, o)| (n.to_string(), *o, 7, 1)).collect();
    assert_eq!(fields, want, "PointCloud2 fields");
    let (width, step) = (int(&c["width"], "width"), int(&c["point_step"], "point_step"));
    assert_eq!(int(&c["height"], "height"), 1);
    assert_eq!(width, map.scene.points_m.len() as i64, "one cloud point per scene point");
    assert_eq!(step, 16);
    assert_eq!(int(&c["row_step"], "row_step"), width * step);
    assert_eq!(int(&c["data"]["len"], "data.len"), width * step, "width x point_step = data length");
    assert_eq!(c["is_bigendian"].as_bool(), Some(false));
    assert_eq!(c["is_dense"].as_bool(), Some(true));
    let points = items(&c["points"], "decoded points");
    let rgb = items(&c["rgb"], "decoded colours");
    assert_eq!((points.len(), rgb.len()), (map.scene.points_m.len(), map.scene.colors_rgb8.len()));
    for (i, ((p, col), (mp, mc))) in
        points.iter().zip(rgb).zip(map.scene.points_m.iter().zip(&map.scene.colors_rgb8)).enumerate()
    {
        let p: Vec<f32> = items(p, "point").iter().map(|v| single(v, "coordinate")).collect();
        assert_eq!(p, mp.to_vec(), "cloud point {i}");
        let col: Vec<i64> = items(col, "colour").iter().map(|v| int(v, "channel")).collect();
        assert_eq!(col, mc.iter().map(|v| i64::from(*v)).collect::<Vec<_>>(), "cloud colour {i}");
    }

    // OccupancyGrid: the grid goal_planner builds from this map, -1/0/100.
    let g = &got["/o3dsim/map"];
    let want = goal_planner_grid(&map).to_occupancy_grid(Header::new(0, "map"), OccupancyLayer::Raw);
    let info = &g["info"];
    assert_eq!(single(&info["resolution"], "resolution"), want.info.resolution, "grid resolution");
    assert_eq!(int(&info["width"], "width"), i64::from(want.info.width), "grid width");
    assert_eq!(int(&info["height"], "height"), i64::from(want.info.height), "grid height");
    let o = &want.info.origin.position;
    let origin = xyz(&info["origin"]["position"], "origin");
    assert!(
        origin.iter().zip([o.x, o.y, o.z]).all(|(a, b)| close(*a, b)),
        "grid origin {origin:?}, goal_planner's {o:?}"
    );
    assert_eq!(num(&info["origin"]["orientation"]["w"], "origin qw"), 1.0);
    assert_eq!(&info["map_load_time"], &header["stamp"], "map_load_time = the header stamp");
    let cells = i64::from(want.info.width) * i64::from(want.info.height);
    assert_eq!(int(&g["data"]["len"], "grid data len"), cells, "width x height cells");
    let counts = g["data"]["counts"].as_object().expect("cell counts");
    assert!(counts.keys().all(|k| ["-1", "0", "100"].contains(&k.as_str())), "cell values {counts:?}");
    assert!(counts.get("100").and_then(Value::as_i64).unwrap_or(0) > 0, "furniture occupies cells: {counts:?}");
    assert!(counts.get("0").and_then(Value::as_i64).unwrap_or(0) > 0, "the floor is free: {counts:?}");
    let want_bytes: Vec<u8> = want.data.iter().map(|v| *v as u8).collect();
    assert_eq!(text(&g["data"]["sha256"], "grid sha256"), sha256_hex(&want_bytes), "grid cells = goal_planner's");
    // The room (0..6 m x 0..5 m) lies inside the grid.
    let res = f64::from(want.info.resolution);
    assert!(o.x <= 0.0 && o.y <= 0.0, "origin {o:?}");
    assert!(o.x + res * f64::from(want.info.width) >= 6.0 && o.y + res * f64::from(want.info.height) >= 5.0);
}

#[test]
fn cyclone_subscriber_reads_every_map_server_topic_and_the_next_map() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(15);
    let dir = tempfile::tempdir().expect("tempdir");
    let room = write_map(dir.path(), "room.o3dsim", 4);
    let small = write_map(dir.path(), "small.o3dsim", 2);
    let mut server =
        spawn_node(env!("CARGO_BIN_EXE_map_server"), "map_server", domain, &cyclone_map_args("map_server", &room));

    let got = subscribe_all(domain, 60);
    check_served(&got, &room, 1);

    // A new map: a peer joining afterwards gets it alone (keep last 1), every topic renewed.
    let r = cyclone_client::call(domain, 40, &["load_map", "small.o3dsim"]);
    assert!(cyclone_client::flag(&r, "success"), "{r}");
    let got = subscribe_all(domain, 60);
    check_served(&got, &small, 2);
    assert!(server.terminate(), "map_server did not exit on SIGTERM");
}
