//! The map_server node's `~/load_map` service (`/o3dsim_map_server/load_map`,
//! `o3dsim_msgs/srv/LoadMap`) in the cyclone mapping (`service_mapping:=cyclone`), called by an
//! independent peer: the Cyclone DDS client `tests/dds/service_client.py` (PyPI `cyclonedds`,
//! types written from LoadMap.srv, rmw_cyclonedds_cpp's request/reply header). A map inside
//! the maps folder loads; a file outside it, or a name with `..`, is refused with a reason that
//! does not show the server's folder, and the previous map stays served.
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds_cyclone_clients`.

#[path = "cyclone_client/mod.rs"]
mod cyclone_client;
#[path = "dds_common.rs"]
mod dds_common;

use std::time::Duration;

use cyclone_client::{call, flag, text};
use dds_common::*;
use o3dsim_msgs::InstanceArray;

#[test]
fn cyclone_client_load_map_inside_and_outside_the_maps_folder() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(12);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    write_map(dir.path(), "small.o3dsim", 2);
    let elsewhere = tempfile::tempdir().expect("tempdir");
    let outside = write_map(elsewhere.path(), "outside.o3dsim", 3);
    let maps_root = dir.path().canonicalize().expect("canonical maps folder");
    let mut server =
        spawn_node(env!("CARGO_BIN_EXE_map_server"), "map_server", domain, &cyclone_map_args("map_server", &map));

    // A valid map inside the maps folder (the folder of map_path), by its relative name.
    let r = call(domain, 40, &["load_map", "small.o3dsim"]);
    eprintln!("load_map small.o3dsim: {r}");
    assert_eq!(text(&r, "srv"), "LoadMap");
    assert_eq!(text(&r, "service"), "/o3dsim_map_server/load_map");
    assert!(flag(&r, "success"), "{r}");
    let m = text(&r, "message");
    assert!(m.contains("'small.o3dsim'") && m.contains("2 instances"), "{m}");
    // The map served is the new one.
    let mut t = TestNode::new("cyclone_load_listener", domain);
    let inst = t.sub::<InstanceArray>("/o3dsim/instances", latched());
    let i = wait_for(&inst, Duration::from_secs(10), |m| m.instances.len() == 2).expect("small.o3dsim served");
    assert_eq!(i.instances[1].label, "chair");

    // A valid map outside the folder, by absolute path, and a name climbing out with '..':
    // refused, the reason given, the server's folder not shown, the previous map kept.
    let escaped = format!("../{}/outside.o3dsim", elsewhere.path().file_name().unwrap().to_string_lossy());
    for (name, reason) in [(outside.display().to_string(), "outside the maps folder"), (escaped, "'..' is not allowed")]
    {
        let r = call(domain, 20, &["load_map", &name]);
        eprintln!("load_map {name}: {r}");
        assert!(!flag(&r, "success"), "{name}: {r}");
        let m = text(&r, "message");
        assert!(m.contains(reason), "{name}: {m}");
        assert!(m.contains("still serving 'small.o3dsim'"), "{name}: {m}");
        let root = maps_root.display().to_string();
        assert!(!m.contains(&root), "{name}: the reply shows the maps folder {root}: {m}");
        assert!(!m.contains(&dir.path().display().to_string()), "{name}: {m}");
    }

    // An empty path reloads the served file.
    let r = call(domain, 20, &["load_map", ""]);
    assert!(flag(&r, "success") && text(&r, "message").contains("'small.o3dsim'"), "{r}");
    assert!(server.terminate(), "map_server did not exit on SIGTERM");
}
