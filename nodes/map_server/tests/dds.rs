//! The map_server node across processes: late-joining subscribers get every latched topic (the
//! instances also as `vision_msgs/Detection3DArray` on `/o3dsim/detections`), and a
//! corrupt map reload is refused while the previous map keeps being served. The names are the
//! defaults (no `__node:=`): node `o3dsim_map_server`, grid on `/o3dsim/map`, so none of them
//! clashes with Nav2's `map_server` or a SLAM node's `/map`.
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds`.

#[path = "dds_common.rs"]
mod dds_common;

use std::time::{Duration, Instant};

use dds_common::*;
use o3dsim_msgs::srv::{LoadMapRequest, LoadMapResponse};
use o3dsim_msgs::{Detection3DArray, InstanceArray, Marker, MarkerArray, OccupancyGrid, PointCloud2};
use ros2_client::{Name, ServiceMapping, ServiceTypeName};

fn spawn_server(domain: u16, map: &std::path::Path, extra: &[&str]) -> ChildGuard {
    let mut args = vec![
        "--params-file".to_string(),
        repo_root().join("params/map_server.yaml").display().to_string(),
        "-p".into(),
        format!("map_path:={}", map.display()),
    ];
    args.extend(extra.iter().map(|a| a.to_string()));
    spawn_node(env!("CARGO_BIN_EXE_map_server"), "map_server", domain, &args)
}

/// Calls `/o3dsim_map_server/load_map`, the default node's service, spelled out here (not
/// derived from the crate's constants) so a changed default fails this test (resending until
/// answered: the first request may precede discovery).
fn load_map(t: &mut TestNode, path: &str) -> LoadMapResponse {
    let q = reliable();
    let client = t
        .node
        .create_client::<Ros<LoadMapRequest>, Ros<LoadMapResponse>>(
            ServiceMapping::Enhanced,
            &Name::parse("/o3dsim_map_server/load_map").expect("name"),
            &ServiceTypeName::new("o3dsim_msgs", "LoadMap"),
            q.clone(),
            q,
        )
        .expect("client");
    let end = Instant::now() + Duration::from_secs(15);
    while Instant::now() < end {
        let id = client.send_request(Ros(LoadMapRequest { path: path.into() })).expect("send");
        let sent = Instant::now();
        while sent.elapsed() < Duration::from_secs(1) {
            if let Ok(Some((rid, Ros(resp)))) = client.receive_response() {
                if rid == id {
                    return resp;
                }
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    panic!("no load_map response in 15 s");
}

#[test]
fn late_subscriber_gets_latched_topics() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(0);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut server = spawn_server(domain, &map, &[]);
    // Let the node start and publish before anyone subscribes.
    std::thread::sleep(Duration::from_millis(2500));
    let mut t = TestNode::new("late_listener", domain);
    let inst = t.sub::<InstanceArray>("/o3dsim/instances", latched());
    let markers = t.sub::<MarkerArray>("/o3dsim/instance_markers", latched());
    let cloud = t.sub::<PointCloud2>("/o3dsim/scene_cloud", latched());
    let grid = t.sub::<OccupancyGrid>("/o3dsim/map", latched());
    let detections = t.sub::<Detection3DArray>("/o3dsim/detections", latched());
    let to = Duration::from_secs(10);
    let i = wait_for(&inst, to, |_| true).expect("latched /o3dsim/instances");
    assert_eq!(i.instances.len(), 4);
    assert_eq!(i.header.frame_id, "map");
    assert_eq!(i.instances[2].label, "sofa");
    let m = wait_for(&markers, to, |_| true).expect("latched /o3dsim/instance_markers");
    assert_eq!(m.markers[0].action, Marker::DELETEALL);
    assert_eq!(m.markers.len(), 1 + 2 * 4);
    let c = wait_for(&cloud, to, |_| true).expect("latched /o3dsim/scene_cloud");
    assert!(c.width > 12_000, "cloud width {}", c.width);
    let g = wait_for(&grid, to, |_| true).expect("latched /o3dsim/map");
    assert_eq!(g.data.len(), (g.info.width * g.info.height) as usize);
    assert!(g.data.contains(&0) && g.data.contains(&100));
    let d = wait_for(&detections, to, |_| true).expect("latched /o3dsim/detections");
    assert_eq!(d.header.frame_id, "map");
    let ids: Vec<&str> = d.detections.iter().map(|x| x.id.as_str()).collect();
    assert_eq!(ids, ["1", "2", "3", "4"], "one detection per instance");
    let labels: Vec<&str> = d.detections.iter().map(|x| x.results[0].hypothesis.class_id.as_str()).collect();
    assert_eq!(labels, ["chair", "chair", "sofa", "table"]);
    let sofa = &d.detections[2];
    assert_eq!((sofa.results.len(), sofa.results[0].hypothesis.score), (1, 1.0));
    assert!((sofa.bbox.center.position.x - 4.5).abs() < 1e-6 && (sofa.bbox.size.x - 1.6).abs() < 1e-6);
    assert!(server.terminate(), "map_server did not exit on SIGTERM");
}

#[test]
fn corrupt_reload_keeps_previous_map() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(1);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut server = spawn_server(domain, &map, &[]);
    let mut t = TestNode::new("reload_client", domain);

    // A corrupt file (one flipped byte) is refused with the reason.
    let bad = dir.path().join("bad.o3dsim");
    let mut bytes = std::fs::read(&map).expect("read map");
    let n = bytes.len();
    bytes[n - 5] ^= 0xff;
    std::fs::write(&bad, &bytes).expect("write bad map");
    let r = load_map(&mut t, &bad.display().to_string());
    assert!(!r.success, "{r:?}");
    assert!(r.message.contains("corrupt") || r.message.contains("checksum"), "{}", r.message);
    assert!(r.message.contains("still serving"), "{}", r.message);
    // Not a map at all, and a missing file: refused too.
    std::fs::write(&bad, b"hello").expect("write junk");
    assert!(!load_map(&mut t, &bad.display().to_string()).success);
    assert!(!load_map(&mut t, "/nonexistent/x.o3dsim").success);

    // A late subscriber still gets the previous (4-instance) map.
    let inst = t.sub::<InstanceArray>("/o3dsim/instances", latched());
    let i = wait_for(&inst, Duration::from_secs(10), |_| true).expect("latched instances after failed reloads");
    assert_eq!(i.instances.len(), 4, "previous map still served");

    // A valid new map replaces it; an empty path reloads the current file.
    let small = write_map(dir.path(), "small.o3dsim", 2);
    let r = load_map(&mut t, &small.display().to_string());
    assert!(r.success, "{r:?}");
    let i = wait_for(&inst, Duration::from_secs(10), |m| m.instances.len() == 2).expect("new map published");
    assert_eq!(i.instances[1].label, "chair");
    let r = load_map(&mut t, "");
    assert!(r.success && r.message.contains("small.o3dsim"), "{r:?}");
    assert!(server.terminate(), "map_server did not exit on SIGTERM");
}

#[test]
fn grid_remaps_onto_map() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(2);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    // Where nothing else owns /map, a remapping puts the grid there; the parameters still come
    // from the params file (its entry is the default node name, so `__node:=` is not used here).
    let mut server = spawn_server(domain, &map, &["-r", "/o3dsim/map:=/map"]);
    let mut t = TestNode::new("remap_listener", domain);
    let grid = t.sub::<OccupancyGrid>("/map", latched());
    let g = wait_for(&grid, Duration::from_secs(10), |_| true).expect("latched grid remapped onto /map");
    assert_eq!(g.header.frame_id, "map");
    assert!(g.data.contains(&0) && g.data.contains(&100));
    // The service stays the node's.
    let r = load_map(&mut t, "");
    assert!(r.success && r.message.contains("room.o3dsim"), "{r:?}");
    assert!(server.terminate(), "map_server did not exit on SIGTERM");
}

/// The map server started with `ROS_AUTOMATIC_DISCOVERY_RANGE=range` (and `extra_env`).
fn spawn_server_with_range(domain: u16, map: &std::path::Path, range: &str) -> ChildGuard {
    let mut cmd = std::process::Command::new(env!("CARGO_BIN_EXE_map_server"));
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", range)
        .env_remove("ROS_LOCALHOST_ONLY")
        .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "info".into()))
        .args(["--ros-args", "-p", &format!("map_path:={}", map.display())]);
    ChildGuard(cmd.spawn().expect("spawning map_server"), "map_server")
}

/// `ROS_AUTOMATIC_DISCOVERY_RANGE` as the kit applies it (`o3dsim_kit::node::decide_discovery`):
/// with LOCALHOST the node is still found on this machine (here loopback is the only interface),
/// with OFF it announces nothing and advertises no address, so a default peer never gets its
/// latched map.
#[test]
fn discovery_range_localhost_is_found_here_and_off_is_not() {
    o3dsim_kit::testing::require_netns();
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);

    let domain_lo = domain(3);
    let mut server = spawn_server_with_range(domain_lo, &map, "LOCALHOST");
    let mut t = TestNode::new("range_listener", domain_lo);
    let inst = t.sub::<InstanceArray>("/o3dsim/instances", latched());
    let i = wait_for(&inst, Duration::from_secs(10), |_| true).expect("LOCALHOST node found on this machine");
    assert_eq!(i.instances.len(), 4);
    assert!(server.terminate(), "map_server did not exit on SIGTERM");

    let domain_off = domain(4);
    let mut hidden = spawn_server_with_range(domain_off, &map, "OFF");
    let mut t = TestNode::new("off_listener", domain_off);
    let inst = t.sub::<InstanceArray>("/o3dsim/instances", latched());
    assert!(wait_for(&inst, Duration::from_secs(8), |_| true).is_none(), "a node with discovery OFF was found");
    assert!(hidden.terminate(), "map_server did not exit on SIGTERM");
}
