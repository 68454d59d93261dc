//! The README's demo path across processes: `o3dsim launch` starts the real query-side nodes
//! (o3dsim_map_server, clip_query, llm_bridge) on a map built from a synthetic room, `o3dsim command`
//! sends spoken-style commands over DDS and reports what the bridge did and which goals it heard
//! on `/goal_pose`; Ctrl-C on the launcher stops every node.
//! Opens DDS: `../shared/tools/netns-lo cargo test -p o3dsim --test launch_dds`.

mod common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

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
fn launched_nodes_answer_commands_over_dds() {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id().to_string();
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    o3dsim_ok(&["synth", "--seed", "7", "-o", scene.to_str().expect("utf-8 path")]);
    let map = dir.path().join("room.o3dsim");
    o3dsim_ok(&["map", "build", scene.join("scene.mcap").to_str().expect("path"), "-o", map.to_str().expect("path")]);

    // The demo's launch file, pointed at this map (relative *_path parameters resolve against
    // the launch file, and the params files are the repo's).
    let params = repo_root().join("params");
    let launch = dir.path().join("launch.yaml");
    let text = std::fs::read_to_string(params.join("demo.yaml")).expect("params/demo.yaml");
    let text = text.replace("../bags/demo/demo.o3dsim", "room.o3dsim");
    let text = text.replace("params_file: ", &format!("params_file: {}/", params.display()));
    std::fs::write(&launch, text).expect("write launch file");

    let mut launcher = Child(
        Command::new(env!("CARGO_BIN_EXE_o3dsim"))
            .args(["launch", launch.to_str().expect("path")])
            .env("ROS_DOMAIN_ID", &domain)
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("o3dsim launch"),
    );
    let stdout = launcher.0.stdout.take().expect("launcher stdout");
    let lines =
        std::thread::spawn(move || BufReader::new(stdout).lines().map_while(Result::ok).collect::<Vec<String>>());

    let png = dir.path().join("goals.png");
    let out = Command::new(env!("CARGO_BIN_EXE_o3dsim"))
        .args([
            "command",
            "--map",
            map.to_str().expect("path"),
            "--png",
            png.to_str().expect("path"),
            "--wait-bridge-s",
            "60",
        ])
        .args(["go to the sofa", "stop between the bed and the tv", "go to the unicorn", "go to the chair"])
        .env("ROS_DOMAIN_ID", &domain)
        .output()
        .expect("o3dsim command");
    let report = String::from_utf8_lossy(&out.stdout).into_owned();
    assert!(out.status.success(), "o3dsim command failed:\n{report}\n{}", String::from_utf8_lossy(&out.stderr));

    // One block per command, in order.
    let blocks: Vec<&str> = report.split("command: ").skip(1).collect();
    assert_eq!(blocks.len(), 4, "{report}");
    assert!(
        blocks[0].contains("sofa #") && blocks[0].contains("=> SUCCEEDED (1 goal(s) on /goal_pose)"),
        "{}",
        blocks[0]
    );
    assert!(
        blocks[1].contains("GoBetween bed #")
            && blocks[1].contains("tv #")
            && blocks[1].contains("=> SUCCEEDED (1 goal(s)"),
        "{}",
        blocks[1]
    );
    assert!(
        blocks[2].contains("no instance matches 'unicorn'") && blocks[2].contains("=> FAILED (0 goal(s)"),
        "{}",
        blocks[2]
    );
    assert!(
        blocks[3].contains("which chair? candidates") && blocks[3].contains("=> NEEDS_CLARIFICATION (0 goal(s)"),
        "{}",
        blocks[3]
    );
    // The goal heard on /goal_pose is the one the bridge reported, in the map frame.
    let heard = blocks[0].lines().find(|l| l.contains("/goal_pose")).expect("a /goal_pose line");
    assert!(heard.ends_with("in map"), "{heard}");
    assert!(report.contains("goals drawn:") && png.is_file(), "{report}");

    // Ctrl-C stops the launcher and, with it, every node.
    let t0 = Instant::now();
    let sent = Command::new("kill").args(["-INT", &launcher.0.id().to_string()]).status().expect("kill(1)");
    assert!(sent.success(), "SIGINT to the launcher");
    let status = loop {
        if let Some(s) = launcher.0.try_wait().expect("wait") {
            break s;
        }
        assert!(t0.elapsed() < Duration::from_secs(20), "launcher did not stop on SIGINT");
        std::thread::sleep(Duration::from_millis(50));
    };
    assert!(status.success(), "launcher exit {status:?}");
    let lines = lines.join().expect("launcher log");
    for node in ["o3dsim_map_server", "clip_query", "llm_bridge"] {
        let summary = lines
            .iter()
            .find(|l| l.starts_with(&format!("[launch] {node}:")))
            .unwrap_or_else(|| panic!("no summary for {node}: {lines:#?}"));
        assert!(summary.contains("started 1 time(s)"), "{node} restarted or never started: {summary}");
    }
    // Prefixes are right-aligned to the longest node name (`o3dsim_map_server`).
    let bridge_prefixed = |l: &str| l.strip_prefix('[').is_some_and(|r| r.trim_start().starts_with("llm_bridge]"));
    assert!(
        lines.iter().any(|l| bridge_prefixed(l) && l.contains("ready on /o3dsim/command")),
        "bridge log not prefixed"
    );
}
