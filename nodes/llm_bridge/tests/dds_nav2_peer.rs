//! The llm_bridge node against an independent Nav2 `navigate_to_pose` action server: the
//! Cyclone DDS peer `tests/dds/nav2_action_server.py` (PyPI `cyclonedds`, types written from the
//! ROS 2 interface definitions, rmw_cyclonedds_cpp's request/reply header). The bridge runs with
//! `nav2_mode:=action`, `service_mapping:=cyclone` and `nav2_distro` jazzy or humble; the peer
//! answers in that distro's NavigateToPose result layout. A command becomes exactly one goal at
//! the pose the bridge reports on `/o3dsim/command_status`, and the command SUCCEEDS once the peer
//! answers get_result with STATUS_SUCCEEDED.
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds_nav2_peer`.

#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::sync::mpsc;
use std::time::{Duration, Instant};

use dds_common::*;
use o3dsim_msgs::{CommandStatus, StringMsg};

/// Yaw of a quaternion (rotation about z).
fn yaw(q: &o3dsim_msgs::Quaternion) -> f64 {
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

fn run(layout: &str, offset: u16) {
    o3dsim_kit::testing::require_netns();
    let domain = domain(offset);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);

    let peer = Command::new("python3")
        .arg(repo_root().join("tests/dds/nav2_action_server.py"))
        .args(["--domain", &domain.to_string(), "--result-layout", layout, "--count", "1", "--timeout-s", "60"])
        .stdout(Stdio::piped())
        .spawn()
        .expect("python3 tests/dds/nav2_action_server.py (pip install cyclonedds)");
    let mut peer = ChildGuard(peer, "nav2_action_server");
    let stdout = peer.0.stdout.take().expect("peer stdout");
    let (tx, rx) = mpsc::channel::<String>();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            let _ = tx.send(line);
        }
    });

    let mut bridge = spawn_node(
        env!("CARGO_BIN_EXE_llm_bridge"),
        "llm_bridge",
        domain,
        &node_args(
            "llm_bridge",
            &map,
            &[
                "nav2_mode:=action",
                "service_mapping:=cyclone",
                &format!("nav2_distro:={layout}"),
                "use_tf_start:=false",
                "start_pose:=[3.0, 3.0, 0.0]",
                "exec.step_timeout_s:=10.0",
            ],
        ),
    );
    let first = rx
        .recv_timeout(Duration::from_secs(30))
        .expect("nav2_action_server matched the bridge's send_goal and get_result clients");
    assert_eq!(first, "MATCHED");

    let mut t = TestNode::new("commander", domain);
    let status = t.sub::<CommandStatus>("/o3dsim/command_status", reliable());
    let cmd = t.publisher::<StringMsg>("/o3dsim/command", reliable());
    assert!(t.wait_matched(&cmd, Duration::from_secs(20)), "llm_bridge never subscribed /o3dsim/command");
    std::thread::sleep(Duration::from_millis(500));
    cmd.publish(StringMsg { data: "go to the sofa".into() }).expect("publish");

    // The command's statuses until a final state.
    let end = Instant::now() + Duration::from_secs(30);
    let mut seen = Vec::new();
    while Instant::now() < end {
        let Some(s) = wait_for(&status, end.saturating_duration_since(Instant::now()), |s| s.command_id == 1) else {
            break;
        };
        let done = ![CommandStatus::RECEIVED, CommandStatus::PARSED, CommandStatus::EXECUTING].contains(&s.state);
        seen.push(s);
        if done {
            break;
        }
    }
    let states: Vec<u8> = seen.iter().map(|s| s.state).collect();
    assert_eq!(states.last(), Some(&CommandStatus::SUCCEEDED), "{layout}: {seen:#?}");
    let exec = seen.iter().find(|s| s.state == CommandStatus::EXECUTING).expect("EXECUTING status");
    assert_eq!((exec.instance_id, exec.instance_label.as_str()), (3, "sofa"));

    // The peer: exactly one goal, at the pose the bridge reports, then one SUCCEEDED result.
    let status_code = peer.0.wait().expect("peer exit");
    let lines: Vec<serde_json::Value> =
        rx.try_iter().map(|l| serde_json::from_str(&l).unwrap_or_else(|e| panic!("peer line {l:?}: {e}"))).collect();
    eprintln!("{layout}: peer said {lines:?}");
    assert!(status_code.success(), "nav2_action_server.py failed ({status_code}); lines {lines:?}");
    let goals: Vec<&serde_json::Value> = lines.iter().filter(|v| v["event"] == "goal").collect();
    assert_eq!(goals.len(), 1, "exactly one goal at the peer: {lines:?}");
    let g = goals[0];
    let want = &exec.goal;
    assert_eq!(g["frame_id"], "map", "{g}");
    assert_eq!(want.header.frame_id, "map");
    let f = |k: &str| g[k].as_f64().unwrap_or_else(|| panic!("{k} in {g}"));
    assert!((f("x") - want.pose.position.x).abs() < 1e-6, "x: peer {g}, bridge {want:?}");
    assert!((f("y") - want.pose.position.y).abs() < 1e-6, "y: peer {g}, bridge {want:?}");
    assert!((f("z") - want.pose.position.z).abs() < 1e-6, "z: peer {g}, bridge {want:?}");
    assert!((f("yaw") - yaw(&want.pose.orientation)).abs() < 1e-6, "yaw: peer {g}, bridge {want:?}");
    assert!(f("x") > 3.0, "goal near the sofa: {g}");
    let results: Vec<&serde_json::Value> = lines.iter().filter(|v| v["event"] == "result").collect();
    assert_eq!(results.len(), 1, "{lines:?}");
    assert_eq!(results[0]["status"], 4, "{lines:?}");
    assert_eq!(results[0]["layout"], layout);
    assert_eq!(results[0]["goal_id"], g["goal_id"]);
    assert!(bridge.terminate(), "llm_bridge did not exit on SIGTERM");
}

#[test]
fn cyclone_nav2_peer_jazzy_result() {
    run("jazzy", 10);
}

#[test]
fn cyclone_nav2_peer_humble_result() {
    run("humble", 11);
}
