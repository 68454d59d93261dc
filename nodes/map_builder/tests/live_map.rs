//! One map owner with live updates (issue 14), over DDS with the real nodes and no restart:
//! `o3dsim bag play` → `rgbd_ingest` → iceoryx2 → `map_builder` (hands its map over every few
//! frames on /o3dsim/map_update) → `map_server` (serves each as a new version on
//! /o3dsim/map_snapshot) → `llm_bridge` (follows the served map between commands).
//! A command for an object the camera sees only late in the bag is answered "no instance
//! matches" while it is unmapped, and succeeds once it is mapped.
//! Opens DDS: `../shared/tools/netns-lo cargo test -p map_builder --features cli --test live_map`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::params::RosArgs;
use o3dsim_kit::testing::ChildGuard;
use o3dsim_msgs::map::Map;
use o3dsim_msgs::{CommandStatus, StringMsg};

/// Frames of the synthetic bag (5 Hz).
const FRAMES: usize = 40;
/// Frames after which an object counts as "seen late" (mapped only after this prefix).
const EARLY_FRAMES: usize = 12;

fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().expect("repository root")
}

fn workspace_bin(name: &str) -> PathBuf {
    let p = Path::new(env!("CARGO_BIN_EXE_map_builder")).with_file_name(name);
    assert!(
        p.is_file(),
        "{} is missing: build the workspace binaries first (`cargo build --workspace --bins`)",
        p.display()
    );
    p
}

fn o3dsim(args: &[&str]) {
    let out =
        Command::new(workspace_bin("o3dsim")).current_dir(repo_root()).args(args).output().expect("running o3dsim");
    assert!(out.status.success(), "o3dsim {args:?} failed:\n{}", String::from_utf8_lossy(&out.stderr));
}

/// Labels of the instances of a map, with their counts.
fn label_counts(map: &Map) -> BTreeMap<String, usize> {
    let mut out = BTreeMap::new();
    for i in &map.instances {
        *out.entry(i.label.clone()).or_insert(0) += 1;
    }
    out
}

#[test]
fn a_late_object_is_unmatched_early_and_reached_once_mapped_without_restarts() {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id();
    std::env::set_var("ROS_DOMAIN_ID", domain.to_string());
    let root = repo_root();
    let dir = tempfile::tempdir().expect("tempdir");
    let params = root.join("params/map_builder.yaml");
    let perception = root.join("params/perception.yaml");

    // A scene and a label mapped (once) from the whole bag but absent from its first frames.
    let mut chosen = None;
    for seed in [3u64, 5, 7, 11, 13] {
        let scene = dir.path().join(format!("scene{seed}"));
        o3dsim(&[
            "synth",
            "--seed",
            &seed.to_string(),
            "--frames",
            &FRAMES.to_string(),
            "-o",
            &scene.display().to_string(),
        ]);
        let bag = scene.join("scene.mcap");
        let build = |frames: usize, out: &Path| {
            o3dsim(&[
                "map",
                "build",
                &bag.display().to_string(),
                "-o",
                &out.display().to_string(),
                "--params",
                &params.display().to_string(),
                "--perception",
                &perception.display().to_string(),
                "--ground-truth",
                "--max-frames",
                &frames.to_string(),
            ]);
            Map::load(out).expect("offline map")
        };
        let full = label_counts(&build(FRAMES, &dir.path().join("full.o3dsim")));
        let early = label_counts(&build(EARLY_FRAMES, &dir.path().join("early.o3dsim")));
        if let Some((label, _)) =
            full.iter().find(|(l, n)| **n == 1 && !early.contains_key(*l) && l.chars().all(|c| c.is_ascii_alphabetic()))
        {
            chosen = Some((bag, label.clone()));
            break;
        }
    }
    let (bag, label) = chosen.expect("a synthetic scene with an object seen only late");
    let command = format!("go to the {label}");

    let service = format!("o3dsim/test_live_{}", std::process::id());
    let maps_dir = dir.path().join("maps");
    std::fs::create_dir(&maps_dir).expect("maps dir");
    let p = |k: &str, v: &str| ["-p".to_string(), format!("{k}:={v}")];
    let mut nodes = [
        ChildGuard::spawn(
            &workspace_bin("map_server"),
            "map_server",
            domain,
            &root,
            &p("maps_dir", &maps_dir.display().to_string()),
        ),
        ChildGuard::spawn(
            &workspace_bin("llm_bridge"),
            "llm_bridge",
            domain,
            &root,
            &[
                vec!["--params-file".to_string(), root.join("params/llm_bridge.yaml").display().to_string()],
                p("nav2_mode", "topic").to_vec(),
                p("use_tf_start", "false").to_vec(),
                p("query_space", "labels").to_vec(),
                // This test is about following the map; goals on the partial map's grid would
                // depend on where the camera has been so far.
                p("goal_source", "geometric").to_vec(),
            ]
            .concat(),
        ),
        ChildGuard::spawn(
            &workspace_bin("map_builder"),
            "map_builder",
            domain,
            &root,
            &[
                vec!["--params-file".to_string(), params.display().to_string()],
                p("map_path", &maps_dir.join("live.o3dsim").display().to_string()).to_vec(),
                p("ground_truth", "true").to_vec(),
                p("iceoryx_service", &service).to_vec(),
                p("perception_params_file", &perception.display().to_string()).to_vec(),
                p("save_every_frames", "0").to_vec(),
                p("publish_every_frames", "2").to_vec(),
            ]
            .concat(),
        ),
        ChildGuard::spawn(
            &workspace_bin("rgbd_ingest"),
            "rgbd_ingest",
            domain,
            &root,
            &[
                vec!["--params-file".to_string(), root.join("params/rgbd_ingest.yaml").display().to_string()],
                p("iceoryx_service", &service).to_vec(),
            ]
            .concat(),
        ),
    ];

    let mut ctx = NodeCtx::new("live_map_test", RosArgs::default()).expect("test node");
    let commands =
        ctx.publisher::<StringMsg>("/o3dsim/command", o3dsim_kit::qos::reliable()).expect("command publisher");
    let statuses = ctx
        .subscription::<CommandStatus>("/o3dsim/command_status", o3dsim_kit::qos::reliable())
        .expect("status subscription");

    // Before any frame: the bridge has no map, or a map without the object. Give discovery and
    // model loading time, then play the bag slowly in another process while commanding.
    std::thread::sleep(Duration::from_secs(3));
    let mut player = Command::new(workspace_bin("o3dsim"))
        .current_dir(&root)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .args([
            "bag",
            "play",
            &bag.display().to_string(),
            "--rate",
            "0.5",
            "--delay-s",
            "2",
            "--wait-subscribers-s",
            "30",
        ])
        .spawn()
        .expect("bag play");
    let mut outcomes: Vec<(u8, String)> = Vec::new();
    let end = Instant::now() + Duration::from_secs(150);
    let mut last_sent = Instant::now() - Duration::from_secs(10);
    let mut succeeded = false;
    while Instant::now() < end && !succeeded {
        if last_sent.elapsed() > Duration::from_millis(700) {
            commands.publish(StringMsg { data: command.clone() }).expect("publish command");
            last_sent = Instant::now();
        }
        while let Ok(Some((s, _))) = statuses.take() {
            if [CommandStatus::FAILED, CommandStatus::SUCCEEDED, CommandStatus::NEEDS_CLARIFICATION].contains(&s.state)
            {
                succeeded |= s.state == CommandStatus::SUCCEEDED;
                outcomes.push((s.state, s.message.clone()));
            }
        }
        for n in nodes.iter_mut() {
            n.assert_running();
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let _ = player.kill();
    let _ = player.wait();
    let unmatched = format!("no instance matches '{label}'");
    let first_unmatched = outcomes.iter().position(|(st, m)| *st == CommandStatus::FAILED && m.contains(&unmatched));
    let first_success = outcomes.iter().position(|(st, _)| *st == CommandStatus::SUCCEEDED);
    assert!(first_unmatched.is_some(), "never answered '{unmatched}' before the object was mapped: {outcomes:?}");
    assert!(first_success.is_some(), "'{command}' never succeeded once the object was mapped: {outcomes:?}");
    assert!(first_unmatched < first_success, "{outcomes:?}");
    // No node was restarted: every process is the one started above.
    for n in nodes.iter_mut() {
        n.assert_running();
    }
    for n in nodes.iter_mut().rev() {
        assert!(n.terminate(Duration::from_secs(20)).is_some(), "{} did not stop on SIGTERM", n.name);
    }
}
