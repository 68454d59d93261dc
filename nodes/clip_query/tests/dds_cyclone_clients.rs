//! The clip_query node's `/o3dsim/query` service (`o3dsim_msgs/srv/Query`) in the cyclone
//! mapping (`service_mapping:=cyclone`), called by an independent peer: the Cyclone DDS client
//! `tests/dds/service_client.py` (PyPI `cyclonedds`, types written from Query.srv,
//! rmw_cyclonedds_cpp's request/reply header). "the sofa" ranks the sofa first; "unicorn"
//! matches nothing (the test map has no embeddings: label words rank).
//! Opens DDS: `../shared/tools/netns-lo cargo test --workspace --exclude o3dsim_fuzz --test dds_cyclone_clients`.

#[path = "../../map_server/tests/cyclone_client/mod.rs"]
mod cyclone_client;
#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use cyclone_client::{call, flag, text};
use dds_common::*;

#[test]
fn cyclone_client_query_sofa_and_unicorn() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(13);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut node =
        spawn_node(env!("CARGO_BIN_EXE_clip_query"), "clip_query", domain, &cyclone_map_args("clip_query", &map));

    let r = call(domain, 40, &["query", "the sofa", "--top-k", "2"]);
    eprintln!("query 'the sofa': {r}");
    assert_eq!((text(&r, "srv"), text(&r, "service")), ("Query".to_string(), "/o3dsim/query".to_string()));
    assert!(flag(&r, "matched"), "{r}");
    let ids: Vec<u64> = r["ids"].as_array().expect("ids").iter().map(|v| v.as_u64().expect("uint32 id")).collect();
    let labels: Vec<&str> =
        r["labels"].as_array().expect("labels").iter().map(|v| v.as_str().expect("label")).collect();
    let scores: Vec<f64> = r["scores"].as_array().expect("scores").iter().map(|v| v.as_f64().expect("score")).collect();
    assert_eq!((ids[0], labels[0]), (3, "sofa"), "{r}");
    assert_eq!((ids.len(), labels.len(), scores.len()), (2, 2, 2), "top_k 2: {r}");
    assert!(scores[0] >= scores[1], "best first: {r}");
    assert!(text(&r, "message").contains("sofa #3"), "{r}");

    let r = call(domain, 20, &["query", "unicorn"]);
    eprintln!("query 'unicorn': {r}");
    assert!(!flag(&r, "matched"), "{r}");
    assert!(text(&r, "message").contains("no instance matches 'unicorn'"), "{r}");
    assert!(node.terminate(), "clip_query did not exit on SIGTERM");
}
