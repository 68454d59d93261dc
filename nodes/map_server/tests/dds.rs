//! The map_server node across processes: late-joining subscribers get every latched topic, and a
//! corrupt map reload is refused while the previous map keeps being served.
//! Opens DDS: `../shared/tools/netns-lo cargo test -p map_server --test dds`.

#[path = "dds_common.rs"]
mod dds_common;

use std::time::{Duration, Instant};

use dds_common::*;
use o3dsim_msgs::srv::{LoadMapRequest, LoadMapResponse};
use o3dsim_msgs::{InstanceArray, Marker, MarkerArray, OccupancyGrid, PointCloud2};
use ros2_client::{Name, ServiceMapping, ServiceTypeName};

fn spawn_server(domain: u16, map: &std::path::Path) -> ChildGuard {
    spawn_node(
        env!("CARGO_BIN_EXE_map_server"),
        "map_server",
        domain,
        &[
            "--params-file".into(),
            repo_root().join("params/map_server.yaml").display().to_string(),
            "-p".into(),
            format!("map_path:={}", map.display()),
        ],
    )
}

/// Calls `/map_server/load_map` (resending until answered: the first request may precede
/// discovery).
fn load_map(t: &mut TestNode, path: &str) -> LoadMapResponse {
    let q = reliable();
    let client = t
        .node
        .create_client::<Ros<LoadMapRequest>, Ros<LoadMapResponse>>(
            ServiceMapping::Enhanced,
            &Name::parse("/map_server/load_map").expect("name"),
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
    let mut server = spawn_server(domain, &map);
    // Let the node start and publish before anyone subscribes.
    std::thread::sleep(Duration::from_millis(2500));
    let mut t = TestNode::new("late_listener", domain);
    let inst = t.sub::<InstanceArray>("/o3dsim/instances", latched());
    let markers = t.sub::<MarkerArray>("/o3dsim/instance_markers", latched());
    let cloud = t.sub::<PointCloud2>("/o3dsim/scene_cloud", latched());
    let grid = t.sub::<OccupancyGrid>("/map", latched());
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
    let g = wait_for(&grid, to, |_| true).expect("latched /map");
    assert_eq!(g.data.len(), (g.info.width * g.info.height) as usize);
    assert!(g.data.contains(&0) && g.data.contains(&100));
    assert!(server.terminate(), "map_server did not exit on SIGTERM");
}

#[test]
fn corrupt_reload_keeps_previous_map() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(1);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut server = spawn_server(domain, &map);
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
