//! The names the map server runs under cannot clash with Nav2 or SLAM on a robot, and every
//! launch file that starts it finds its parameters: node `o3dsim_map_server` (Nav2's map server
//! is `map_server`, with its own `/map_server/load_map`), grid on `/o3dsim/map` (SLAM and Nav2's
//! map server own `/map`). No DDS here.

use std::path::{Path, PathBuf};

use o3dsim_kit::launch::LaunchFile;
use o3dsim_kit::params::{resolve_name, Params};

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

#[test]
fn default_names_are_not_nav2_or_slam_names() {
    assert_eq!(map_server::NODE_NAME, "o3dsim_map_server");
    assert_eq!(map_server::GRID_TOPIC, "/o3dsim/map");
    assert_eq!(map_server::DETECTIONS_TOPIC, "/o3dsim/detections");
    assert_eq!(resolve_name(map_server::LOAD_MAP_SERVICE, "/", map_server::NODE_NAME), "/o3dsim_map_server/load_map");
    for taken in ["/map", "/map_server/load_map", "/map_server/map"] {
        assert_ne!(resolve_name(map_server::GRID_TOPIC, "/", map_server::NODE_NAME), taken);
        assert_ne!(resolve_name(map_server::LOAD_MAP_SERVICE, "/", map_server::NODE_NAME), taken);
    }
}

/// Every node of a launch file gets parameters from its params file under its (launched) name,
/// and the map server is launched as [`map_server::NODE_NAME`].
fn check_launch_file(path: &Path) {
    let lf = LaunchFile::load(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut servers = 0;
    for spec in &lf.nodes {
        if spec.executable == "map_server" {
            servers += 1;
            assert_eq!(spec.name, map_server::NODE_NAME, "{}: map_server launched under another name", path.display());
        }
        let Some(file) = &spec.params_file else { continue };
        let text = std::fs::read_to_string(file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        let mut p = Params::default();
        p.merge_yaml(&text, "/", &spec.name).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
        assert!(
            p.iter().next().is_some(),
            "{}: node {} finds no parameters under its name in {}",
            path.display(),
            spec.name,
            file.display()
        );
    }
    assert_eq!(servers, 1, "{}: one map_server", path.display());
}

#[test]
fn launch_files_start_the_map_server_under_its_name_with_its_parameters() {
    for f in ["params/demo.yaml", "params/robot.yaml"] {
        check_launch_file(&repo_root().join(f));
    }
    // The ROS 2 launch file names the node the same way (its NODES table: executable, node
    // name, ...; run against recorders of launch_ros by nodes/o3dsim/tests/launch_py.rs).
    let py =
        std::fs::read_to_string(repo_root().join("nodes/o3dsim/launch/o3dsim.launch.py")).expect("o3dsim.launch.py");
    assert!(py.contains(&format!("(\"map_server\", \"{}\",", map_server::NODE_NAME)), "o3dsim.launch.py");
}
