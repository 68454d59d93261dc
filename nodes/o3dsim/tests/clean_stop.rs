//! A clean stop is quiet: the demo's query-side nodes (o3dsim_map_server, clip_query, llm_bridge),
//! started by `o3dsim launch` and stopped with Ctrl-C, log no ERROR line at the default log
//! level (ros2-client's `Cannot notify spin task to stop` and RustDDS's `Cannot remove Writer`
//! came from the order in which a node's parts were dropped, see `o3dsim_kit::node::NodeCtx`).
//! Opens DDS: `../shared/tools/netns-lo cargo test -p o3dsim --test clean_stop`.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

use common::*;

/// A process killed when dropped (so a failing test leaves no node behind).
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

#[test]
fn launched_nodes_stop_on_sigint_without_error_lines() {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id().to_string();
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    let small = ["--frames", "24", "--width", "160", "--height", "120"];
    o3dsim_ok(&[&["synth", "--seed", "7", "-o", scene.to_str().expect("path")][..], &small[..]].concat());
    let map = dir.path().join("room.o3dsim");
    o3dsim_ok(&["map", "build", scene.join("scene.mcap").to_str().expect("path"), "-o", map.to_str().expect("path")]);

    let params = repo_root().join("params");
    let text = std::fs::read_to_string(params.join("demo.yaml")).expect("params/demo.yaml");
    let text = text.replace("../bags/demo/demo.o3dsim", "room.o3dsim");
    let text = text.replace("params_file: ", &format!("params_file: {}/", params.display()));
    let launch = dir.path().join("launch.yaml");
    std::fs::write(&launch, text).expect("write launch file");

    let mut launcher = Child(
        Command::new(env!("CARGO_BIN_EXE_o3dsim"))
            .args(["launch", launch.to_str().expect("path")])
            .env("ROS_DOMAIN_ID", &domain)
            .env_remove("RUST_LOG")
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("o3dsim launch"),
    );
    let (tx, rx) = mpsc::channel::<String>();
    for stream in [
        Box::new(launcher.0.stdout.take().expect("stdout")) as Box<dyn std::io::Read + Send>,
        Box::new(launcher.0.stderr.take().expect("stderr")),
    ] {
        let tx = tx.clone();
        std::thread::spawn(move || BufReader::new(stream).lines().map_while(Result::ok).for_each(|l| drop(tx.send(l))));
    }
    drop(tx);

    // Every node up: the bridge ready for commands, the query service up, the map published.
    let ready = ["ready on /o3dsim/command", "query service and topic ready", "map published"];
    let mut lines = Vec::new();
    while !ready.iter().all(|r| lines.iter().any(|l: &String| l.contains(r))) {
        match rx.recv_timeout(Duration::from_secs(120)) {
            Ok(l) => lines.push(l),
            Err(e) => panic!("nodes not ready ({e}):\n{}", lines.join("\n")),
        }
    }
    let sent = Command::new("kill").args(["-INT", &launcher.0.id().to_string()]).status().expect("kill(1)");
    assert!(sent.success(), "SIGINT to the launcher");
    lines.extend(rx.iter());
    let status = launcher.0.wait().expect("launcher exit");
    let log = lines.join("\n");
    assert!(status.success(), "launcher exit {status:?}:\n{log}");
    for node in ["o3dsim_map_server", "clip_query", "llm_bridge"] {
        let stopping = format!("node stopping node={node}");
        // The launcher right-aligns the prefixes to the longest name: `[   clip_query]`.
        let prefixed = |l: &str| l.strip_prefix('[').is_some_and(|r| r.trim_start().starts_with(&format!("{node}]")));
        let stopped = lines.iter().any(|l| prefixed(l) && l.contains(&stopping));
        assert!(stopped, "{node} did not stop cleanly:\n{log}");
    }
    let errors: Vec<&String> = lines.iter().filter(|l| l.contains(" ERROR ") || l.contains("Cannot ")).collect();
    assert!(errors.is_empty(), "ERROR lines on a clean stop:\n{errors:#?}\n--- full log\n{log}");
}
