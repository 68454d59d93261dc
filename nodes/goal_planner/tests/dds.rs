//! The goal_planner node across processes: a goal request in, and an independent Cyclone DDS
//! peer (`tests/dds/goal_listener.py`, PyPI `cyclonedds`) receives the `/goal_pose`
//! PoseStamped in `map` next to the requested instance; requests naming nothing publish nothing.
//! Opens DDS: `../shared/tools/netns-lo cargo test -p goal_planner --test dds`.

#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use dds_common::*;
use o3dsim_msgs::StringMsg;

/// Distance from (x, y) to the axis-aligned footprint of instance `id` of the test map.
fn dist_to_box(id: u32, x: f64, y: f64) -> f64 {
    let m = test_map(4);
    let i = m.instance(id).expect("instance");
    let dx = (f64::from(i.aabb.min_m[0]) - x).max(x - f64::from(i.aabb.max_m[0])).max(0.0);
    let dy = (f64::from(i.aabb.min_m[1]) - y).max(y - f64::from(i.aabb.max_m[1])).max(0.0);
    dx.hypot(dy)
}

#[test]
fn cyclone_peer_receives_goal_pose() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(2);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut node = spawn_node(
        env!("CARGO_BIN_EXE_goal_planner"),
        "goal_planner",
        domain,
        &[
            "--params-file".into(),
            repo_root().join("params/goal_planner.yaml").display().to_string(),
            "-p".into(),
            format!("map_path:={}", map.display()),
            "-p".into(),
            "use_tf_start:=false".into(),
            "-p".into(),
            "start_pose:=[3.0, 3.0, 0.0]".into(),
            "-p".into(),
            "nav2_mode:=topic".into(),
        ],
    );
    let peer = Command::new("python3")
        .arg(repo_root().join("tests/dds/goal_listener.py"))
        .args(["--domain", &domain.to_string(), "--count", "2", "--timeout-s", "40"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 tests/dds/goal_listener.py (pip install cyclonedds)");
    let mut peer = ChildGuard(peer, "goal_listener");
    let stdout = peer.0.stdout.take().expect("peer stdout");
    let (tx, rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });
    let first = rx.recv_timeout(Duration::from_secs(30)).expect("goal_listener matched the node's /goal_pose writer");
    assert_eq!(first, "MATCHED");

    let mut t = TestNode::new("goal_requester", domain);
    let req = t.publisher::<StringMsg>("/o3dsim/goal_request", reliable());
    assert!(t.wait_matched(&req, Duration::from_secs(20)), "goal_planner never subscribed /o3dsim/goal_request");
    std::thread::sleep(Duration::from_millis(300));
    // Names nothing: no goal.
    req.publish(StringMsg { data: r#"{"instance_id": 99}"#.into() }).expect("publish");
    req.publish(StringMsg { data: "a unicorn".into() }).expect("publish");
    std::thread::sleep(Duration::from_millis(300));
    req.publish(StringMsg { data: "go to the sofa".into() }).expect("publish");
    std::thread::sleep(Duration::from_millis(300));
    req.publish(StringMsg { data: r#"{"instance_id": 4, "kind": "go_near"}"#.into() }).expect("publish");

    let mut goals = Vec::new();
    while goals.len() < 2 {
        let line = rx.recv_timeout(Duration::from_secs(20)).expect("goal_pose at the Cyclone peer");
        let v: serde_json::Value = serde_json::from_str(&line).unwrap_or_else(|e| panic!("peer line {line:?}: {e}"));
        goals.push(v);
    }
    for (g, id) in goals.iter().zip([3u32, 4]) {
        assert_eq!(g["frame_id"], "map", "{g}");
        let (x, y, z) = (g["x"].as_f64().expect("x"), g["y"].as_f64().expect("y"), g["z"].as_f64().expect("z"));
        let d = dist_to_box(id, x, y);
        assert!(d > 0.05 && d < 1.3, "goal ({x:.2}, {y:.2}) is {d:.2} m from instance {id}");
        assert!(z.abs() < 1e-9);
        let n = ["qx", "qy", "qz", "qw"].iter().map(|k| g[*k].as_f64().expect("q").powi(2)).sum::<f64>();
        assert!((n - 1.0).abs() < 1e-6, "unit quaternion");
        assert!(g["stamp_ns"].as_i64().expect("stamp") > 1_600_000_000_000_000_000);
    }
    let status = peer.0.wait().expect("peer exit");
    assert!(status.success(), "goal_listener.py failed: {status}");
    assert!(node.terminate(), "goal_planner did not exit on SIGTERM");
}
