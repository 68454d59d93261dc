//! Issue 13 across processes: a `/o3dsim/command` whose CDR string has no NUL terminator
//! ("hello" counted as 5 bytes) or a NUL inside ("go to the sofa\0\0") is not executed, cut or
//! dropped in silence: the bridge answers it with a REJECTED `CommandStatus`, and the next
//! well-formed command still runs. The bad bytes go out through a raw CDR writer, as a buggy or
//! hostile peer would send them.
//! Opens DDS: `../shared/tools/netns-lo cargo test -p llm_bridge --test dds_bad_command`.

#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use std::time::{Duration, Instant};

use dds_common::*;
use o3dsim_kit::raw::{RawCdr, RawWriter};
use o3dsim_msgs::{CommandStatus, StringMsg};

/// A little-endian CDR `std_msgs/String` body whose length prefix counts exactly `counted`.
fn raw_string(counted: &[u8]) -> RawCdr {
    let mut b = o3dsim_msgs::cdr::CDR_LE_HEADER.to_vec();
    b.extend_from_slice(&(counted.len() as u32).to_le_bytes());
    b.extend_from_slice(counted);
    RawCdr::from_encapsulated(&b).expect("little-endian CDR")
}

#[test]
fn undecodable_commands_are_rejected_with_a_status() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(8);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let args =
        node_args("llm_bridge", &map, &["nav2_mode:=topic", "use_tf_start:=false", "start_pose:=[3.0, 3.0, 0.0]"]);
    let mut bridge = spawn_node(env!("CARGO_BIN_EXE_llm_bridge"), "llm_bridge", domain, &args);
    let mut t = TestNode::new("bad_commander", domain);
    let status = t.sub::<CommandStatus>("/o3dsim/command_status", reliable());
    let raw = RawWriter::new(&t.context, "/o3dsim/command", "std_msgs/msg/String", &reliable()).expect("raw writer");
    let end = Instant::now() + Duration::from_secs(20);
    while raw.matched_subscriptions() == 0 && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(raw.matched_subscriptions() > 0, "llm_bridge never subscribed /o3dsim/command");
    std::thread::sleep(Duration::from_millis(500));

    // 1: an interior NUL (the old decoder executed "go to the sofa\0").
    raw.write(raw_string(b"go to the sofa\0\0")).expect("write");
    let s = until_final(&status, 1, Duration::from_secs(20));
    let last = s.last().unwrap_or_else(|| panic!("no status for command 1"));
    assert_eq!((s.len(), last.state), (1, CommandStatus::REJECTED), "{s:#?}");
    assert!(last.message.contains("does not decode") && last.message.contains("NUL"), "{}", last.message);

    // 2: no terminator (the old decoder accepted "hell").
    raw.write(raw_string(b"hello")).expect("write");
    let s = until_final(&status, 2, Duration::from_secs(20));
    let last = s.last().unwrap_or_else(|| panic!("no status for command 2"));
    assert_eq!((s.len(), last.state), (1, CommandStatus::REJECTED), "{s:#?}");
    assert!(last.message.contains("terminator"), "{}", last.message);

    // 3: the same command, well formed, still runs (topic mode: goal published, step done).
    let good = o3dsim_msgs::encode(&StringMsg { data: "go to the sofa".into() }).expect("encode");
    raw.write(RawCdr::from_encapsulated(&good).expect("CDR")).expect("write");
    let s = until_final(&status, 3, Duration::from_secs(20));
    assert_eq!(s.first().map(|s| s.command.as_str()), Some("go to the sofa"), "{s:#?}");
    assert_eq!(s.last().map(|s| s.state), Some(CommandStatus::SUCCEEDED), "{s:#?}");
    assert!(bridge.terminate(), "llm_bridge did not exit on SIGTERM");
}
