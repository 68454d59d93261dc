//! The llm_bridge node's `/o3dsim/command` and `/o3dsim/command_status` with an independent
//! peer on the other end: the Cyclone DDS client `tests/dds/command_client.py` (PyPI
//! `cyclonedds`, std_msgs/String and o3dsim_msgs/CommandStatus written from the .msg files) sends
//! each command once the previous one is final and reads every status and every goal on
//! `/goal_pose` (the bridge in `nav2_mode:=topic`). Every field it decoded is checked: the state
//! sequence of each command, command ids and texts, program and step counts, the chosen instance,
//! the goal pose (frame `map`, a unit quaternion, the pose published on `/goal_pose`), non-zero
//! stamps, and the message of each outcome (SUCCEEDED, NEEDS_CLARIFICATION, FAILED, REJECTED).
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds_cyclone_status`.

#[path = "../../map_server/tests/cyclone_peer/mod.rs"]
mod cyclone_peer;
#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use dds_common::*;
use o3dsim_msgs::CommandStatus;
use serde_json::Value;

/// The commands, in order, with the final state and the instances of their goal steps.
const COMMANDS: [(&str, u8, &[i64]); 5] = [
    ("go to the sofa", CommandStatus::SUCCEEDED, &[3]),
    ("go to the table, then go to the sofa", CommandStatus::SUCCEEDED, &[4, 3]),
    ("go to the chair", CommandStatus::NEEDS_CLARIFICATION, &[]),
    ("go to the unicorn", CommandStatus::FAILED, &[]),
    ("make me a sandwich", CommandStatus::REJECTED, &[]),
];

fn int(v: &Value, what: &str) -> i64 {
    v.as_i64().unwrap_or_else(|| panic!("{what}: not an integer: {v}"))
}

fn num(v: &Value, what: &str) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{what}: not a number: {v}"))
}

fn text<'a>(v: &'a Value, what: &str) -> &'a str {
    v.as_str().unwrap_or_else(|| panic!("{what}: not a string: {v}"))
}

/// A std_msgs/Header: frame `map` and a wall-clock stamp.
fn check_header(h: &Value, what: &str) {
    assert_eq!(text(&h["frame_id"], "frame_id"), "map", "{what}: {h}");
    assert!(int(&h["stamp"]["sec"], "stamp.sec") > 1_600_000_000, "{what}: stamp {h}");
    assert!((0..1_000_000_000).contains(&int(&h["stamp"]["nanosec"], "stamp.nanosec")), "{what}: {h}");
}

/// x, y, z and the orientation of a geometry_msgs/Pose.
fn pose(p: &Value, what: &str) -> [f64; 7] {
    let (pos, q) = (&p["position"], &p["orientation"]);
    [
        num(&pos["x"], what),
        num(&pos["y"], what),
        num(&pos["z"], what),
        num(&q["x"], what),
        num(&q["y"], what),
        num(&q["z"], what),
        num(&q["w"], what),
    ]
}

#[test]
fn cyclone_client_commands_and_reads_every_status_field() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(16);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut bridge = spawn_node(
        env!("CARGO_BIN_EXE_llm_bridge"),
        "llm_bridge",
        domain,
        &node_args("llm_bridge", &map, &["nav2_mode:=topic", "use_tf_start:=false", "start_pose:=[3.0, 3.0, 0.0]"]),
    );
    let mut args: Vec<String> = ["--timeout-s", "60", "--goal-topic", "/goal_pose"].map(String::from).to_vec();
    args.extend(COMMANDS.iter().map(|(c, _, _)| c.to_string()));
    let heard = cyclone_peer::run("command_client.py", domain, &args);
    assert!(bridge.terminate(), "llm_bridge did not exit on SIGTERM");

    let statuses: Vec<&Value> = heard.iter().filter(|h| h.topic == "/o3dsim/command_status").map(|h| &h.msg).collect();
    let goals: Vec<&Value> = heard.iter().filter(|h| h.topic == "/goal_pose").map(|h| &h.msg).collect();
    assert!(heard.iter().all(|h| match h.topic.as_str() {
        "/o3dsim/command_status" => h.ty == "o3dsim_msgs/msg/CommandStatus",
        _ => h.ty == "geometry_msgs/msg/PoseStamped",
    }));

    // Every status: a header in `map` with a wall-clock stamp; stamps never go back.
    let mut last_stamp = 0i64;
    for s in &statuses {
        check_header(&s["header"], "status header");
        let st = int(&s["header"]["stamp"]["sec"], "sec") * 1_000_000_000 + int(&s["header"]["stamp"]["nanosec"], "ns");
        assert!(st >= last_stamp, "status stamps went back: {s}");
        last_stamp = st;
    }

    // Per command: its id (1, 2, ... in order), its text, RECEIVED first, its final state last.
    let mut goal_steps = Vec::new();
    for (k, (command, final_state, instances)) in COMMANDS.iter().enumerate() {
        let id = k as i64 + 1;
        let mine: Vec<&Value> =
            statuses.iter().copied().filter(|s| int(&s["command_id"], "command_id") == id).collect();
        let states: Vec<i64> = mine.iter().map(|s| int(&s["state"], "state")).collect();
        assert!(mine.iter().all(|s| text(&s["command"], "command") == *command), "{command}: {mine:#?}");
        assert_eq!(states.first(), Some(&i64::from(CommandStatus::RECEIVED)), "{command}: {states:?}");
        assert_eq!(states.last(), Some(&i64::from(*final_state)), "{command}: {states:?}");
        if *final_state == CommandStatus::SUCCEEDED {
            // RECEIVED, PARSED, per step EXECUTING with its goal then EXECUTING "reached", SUCCEEDED.
            let mut want = vec![CommandStatus::RECEIVED, CommandStatus::PARSED];
            for _ in *instances {
                want.extend([CommandStatus::EXECUTING, CommandStatus::EXECUTING]);
            }
            want.push(CommandStatus::SUCCEEDED);
            assert_eq!(states, want.iter().map(|s| i64::from(*s)).collect::<Vec<_>>(), "{command}");
        }
        let finals = states.iter().filter(|s| **s >= i64::from(CommandStatus::SUCCEEDED)).count();
        assert_eq!(finals, 1, "{command}: one final state, {states:?}");
        let last = mine.last().expect("statuses");
        let message = text(&last["message"], "message");
        if *final_state == CommandStatus::REJECTED {
            // Not understood: no program, no steps, nothing chosen.
            assert!(!states.contains(&i64::from(CommandStatus::PARSED)), "{command}: {states:?}");
            assert_eq!(text(&last["program"], "program"), "", "{command}");
            assert!(message.starts_with("could not understand"), "{command}: {message}");
        } else {
            let parsed = mine.iter().find(|s| int(&s["state"], "state") == i64::from(CommandStatus::PARSED));
            let parsed = parsed.unwrap_or_else(|| panic!("{command}: no PARSED status: {states:?}"));
            let program: Value = serde_json::from_str(text(&parsed["program"], "program")).expect("program is JSON");
            let steps = program.as_array().unwrap_or_else(|| panic!("{command}: program {program}")).len();
            assert!(text(&parsed["program"], "program").contains("go_to"), "{command}: {program}");
            assert_eq!(int(&parsed["num_steps"], "num_steps"), steps as i64, "{command}");
            // RECEIVED precedes the program (0 steps); every later status has its step count.
            assert_eq!(int(&mine[0]["num_steps"], "num_steps"), 0, "{command}");
            assert!(
                mine[1..].iter().all(|s| int(&s["num_steps"], "num_steps") == steps as i64),
                "{command}: {mine:#?}"
            );
        }
        // Steps with a goal: the chosen instance, its label, a goal in `map` with a unit quaternion.
        let exec: Vec<&Value> = mine
            .iter()
            .copied()
            .filter(|s| {
                int(&s["state"], "state") == i64::from(CommandStatus::EXECUTING) && int(&s["instance_id"], "id") >= 0
            })
            .collect();
        let chosen: Vec<i64> = exec.iter().map(|s| int(&s["instance_id"], "instance_id")).collect();
        assert_eq!(chosen, instances.to_vec(), "{command}: instances of the goal steps");
        for (n, s) in exec.iter().enumerate() {
            assert_eq!(int(&s["step"], "step"), n as i64 + 1, "{command}");
            let label = text(&s["instance_label"], "instance_label");
            assert_eq!(label, if chosen[n] == 3 { "sofa" } else { "table" }, "{command}");
            check_header(&s["goal"]["header"], "goal header");
            let p = pose(&s["goal"]["pose"], "goal pose");
            let norm = p[3..].iter().map(|c| c * c).sum::<f64>().sqrt();
            assert!((norm - 1.0).abs() < 1e-9, "{command}: quaternion {p:?}");
            assert!(
                (0.0..=6.0).contains(&p[0]) && (0.0..=5.0).contains(&p[1]),
                "{command}: goal {p:?} outside the room"
            );
            if chosen[n] == 3 {
                assert!(p[0] > 3.0, "{command}: goal near the sofa at (4.5, 1): {p:?}");
            }
            assert!(text(&s["message"], "message").contains(&format!("{label} #{}", chosen[n])), "{command}: {s}");
            goal_steps.push(p);
        }
        // Statuses without a chosen instance say so (-1).
        for s in mine.iter().filter(|s| int(&s["state"], "state") != i64::from(CommandStatus::EXECUTING)) {
            assert_eq!(int(&s["instance_id"], "instance_id"), -1, "{command}: {s}");
        }
        match *final_state {
            CommandStatus::SUCCEEDED => assert_eq!(message, format!("all {} step(s) done", instances.len())),
            CommandStatus::NEEDS_CLARIFICATION => {
                assert!(message.contains("#1") && message.contains("#2"), "{command}: {message}")
            }
            CommandStatus::FAILED => assert!(message.contains("no instance matches 'unicorn'"), "{command}: {message}"),
            _ => {}
        }
    }
    assert!(statuses.iter().all(|s| (1..=5).contains(&int(&s["command_id"], "command_id"))), "{statuses:#?}");

    // /goal_pose: exactly the goals of the steps, in order, as the statuses report them.
    assert_eq!(goals.len(), goal_steps.len(), "one /goal_pose per goal step: {goals:#?}");
    for (g, want) in goals.iter().zip(&goal_steps) {
        check_header(&g["header"], "/goal_pose header");
        let got = pose(&g["pose"], "/goal_pose");
        assert!(got.iter().zip(want).all(|(a, b)| (a - b).abs() < 1e-9), "/goal_pose {got:?}, status goal {want:?}");
    }
}
