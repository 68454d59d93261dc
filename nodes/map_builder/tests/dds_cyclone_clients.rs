//! The map_builder node's `~/save_map` service (`/map_builder/save_map`,
//! `o3dsim_msgs/srv/SaveMap`) in the cyclone mapping (`service_mapping:=cyclone`), called by an
//! independent peer: the Cyclone DDS client `tests/dds/service_client.py` (PyPI `cyclonedds`,
//! types written from SaveMap.srv, rmw_cyclonedds_cpp's request/reply header). The node runs in
//! ground-truth mode with no frames (nothing plays): it serves as soon as it runs, and a save
//! writes the empty map. A name inside the maps folder is saved; a path outside it is refused,
//! nothing is written there, and the reply does not show the server's folder.
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds_cyclone_clients`.

#[path = "../../map_server/tests/cyclone_client/mod.rs"]
mod cyclone_client;

use std::path::{Path, PathBuf};
use std::time::Duration;

use cyclone_client::{call, flag, text};
use o3dsim_kit::testing::ChildGuard;
use o3dsim_msgs::map::Map;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().expect("repository root")
}

#[test]
fn cyclone_client_save_map_inside_and_outside_the_maps_folder() {
    o3dsim_kit::testing::require_netns();
    // As map_server/tests/dds_common.rs `domain(14)`: distinct from the other crates' tests.
    let base = o3dsim_kit::testing::test_domain_id();
    let domain = 10 + (base.saturating_sub(10) + 14 * 7) % 220;
    let root = repo_root();
    let dir = tempfile::tempdir().expect("tempdir");
    let map_path = dir.path().join("final.o3dsim");
    let mut builder = ChildGuard::spawn(
        Path::new(env!("CARGO_BIN_EXE_map_builder")),
        "map_builder",
        domain,
        &root,
        &[
            "--params-file".into(),
            root.join("params/map_builder.yaml").display().to_string(),
            "-p".into(),
            format!("map_path:={}", map_path.display()),
            "-p".into(),
            "ground_truth:=true".into(),
            "-p".into(),
            format!("iceoryx_service:=o3dsim/test_cyclone_save_{}", std::process::id()),
            "-p".into(),
            format!("perception_params_file:={}", root.join("params/perception.yaml").display()),
            "-p".into(),
            "save_every_frames:=0".into(),
            "-p".into(),
            "service_mapping:=cyclone".into(),
        ],
    );

    // Inside the maps folder (the folder of map_path), by relative name: the empty map written.
    // The first call also waits for the node to start serving (models load first).
    let r = call(domain, 90, &["save_map", "probe.o3dsim"]);
    eprintln!("save_map probe.o3dsim: {r}");
    builder.assert_running();
    assert_eq!((text(&r, "srv"), text(&r, "service")), ("SaveMap".to_string(), "/map_builder/save_map".to_string()));
    assert!(flag(&r, "success"), "{r}");
    assert_eq!(text(&r, "message"), "saved 'probe.o3dsim' (0 instances, 0 frames)", "{r}");
    let probe = Map::load(dir.path().join("probe.o3dsim")).expect("probe map");
    assert_eq!((probe.instances.len(), probe.header.created.frames), (0, 0));

    // Outside the folder: refused, nothing created, the server's folder not in the reply.
    let elsewhere = tempfile::tempdir().expect("tempdir");
    let outside = elsewhere.path().join("new.o3dsim");
    let r = call(domain, 20, &["save_map", &outside.display().to_string()]);
    eprintln!("save_map {}: {r}", outside.display());
    assert!(!flag(&r, "success"), "{r}");
    let m = text(&r, "message");
    assert!(m.contains("outside the maps folder"), "{m}");
    let maps_root = dir.path().canonicalize().expect("canonical maps folder").display().to_string();
    assert!(!m.contains(&maps_root) && !m.contains(&dir.path().display().to_string()), "{m}");
    assert!(!m.contains(".o3dsim-"), "no temporary name in the reply: {m}");
    assert!(!outside.exists(), "a refused save wrote {}", outside.display());

    // An empty path saves to map_path.
    let r = call(domain, 20, &["save_map", ""]);
    assert!(flag(&r, "success") && text(&r, "message").starts_with("saved 'final.o3dsim'"), "{r}");
    assert!(map_path.is_file());
    let status = builder.terminate(Duration::from_secs(30)).expect("map_builder did not exit on SIGTERM");
    assert!(status.success(), "map_builder exit status {status}");
}
