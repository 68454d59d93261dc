//! `nodes/o3dsim/launch/o3dsim.launch.py` (for users with ROS 2) does what its docstring says:
//! every node, a namespace, use_sim_time, a shared params file after each node's own, optional
//! live mapping and nav2_mode for the goal senders. ROS 2 is not installed here, so
//! `tests/python/check_launch_py.py` runs the file against recorders of `launch`/`launch_ros`.

mod common;

use std::process::Command;

#[test]
fn the_launch_file_declares_its_arguments_and_applies_them_to_every_node() {
    let root = common::repo_root();
    let out = Command::new("python3")
        .arg(root.join("tests/python/check_launch_py.py"))
        .output()
        .expect("python3 (installed by the test command)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "launch file check failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).expect("JSON of the node lists");
    assert_eq!(v["robot"].as_array().map(Vec::len), Some(6), "{v}");
}
