//! The clip_query node across processes: the `/o3dsim/query` service and the
//! `/o3dsim/query` → `/o3dsim/query_result` topic pair (the test map has no embeddings, so the
//! node ranks by label words and says so).
//! Opens DDS: `../shared/tools/netns-lo cargo test -p clip_query --test dds`.

#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use std::time::{Duration, Instant};

use dds_common::*;
use o3dsim_msgs::srv::{QueryRequest, QueryResponse};
use o3dsim_msgs::{QueryResult, StringMsg};
use ros2_client::{Name, ServiceMapping, ServiceTypeName};

#[test]
fn query_service_and_topic() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(6);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut node = spawn_node(
        env!("CARGO_BIN_EXE_clip_query"),
        "clip_query",
        domain,
        &[
            "--params-file".into(),
            repo_root().join("params/clip_query.yaml").display().to_string(),
            "-p".into(),
            format!("map_path:={}", map.display()),
        ],
    );
    let mut t = TestNode::new("query_client", domain);
    let q = reliable();
    let client = t
        .node
        .create_client::<Ros<QueryRequest>, Ros<QueryResponse>>(
            ServiceMapping::Enhanced,
            &Name::parse("/o3dsim/query").expect("name"),
            &ServiceTypeName::new("o3dsim_msgs", "Query"),
            q.clone(),
            q,
        )
        .expect("client");
    let call = |text: &str| -> QueryResponse {
        let end = Instant::now() + Duration::from_secs(20);
        while Instant::now() < end {
            let id = client.send_request(Ros(QueryRequest { text: text.into(), top_k: 2 })).expect("send");
            let sent = Instant::now();
            while sent.elapsed() < Duration::from_secs(1) {
                if let Ok(Some((rid, Ros(r)))) = client.receive_response() {
                    if rid == id {
                        return r;
                    }
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        panic!("no query response in 20 s");
    };
    let r = call("the big sofa");
    assert!(r.matched, "{r:?}");
    assert_eq!((r.ids[0], r.labels[0].as_str()), (3, "sofa"));
    assert_eq!(r.ids.len(), 2, "top_k");
    assert_eq!(r.ids.len(), r.scores.len());
    let r = call("a unicorn");
    assert!(!r.matched, "{r:?}");
    assert!(r.message.contains("no instance matches"), "{}", r.message);

    let results = t.sub::<QueryResult>("/o3dsim/query_result", reliable());
    let text = t.publisher::<StringMsg>("/o3dsim/query", reliable());
    assert!(t.wait_matched(&text, Duration::from_secs(20)));
    std::thread::sleep(Duration::from_millis(300));
    text.publish(StringMsg { data: "table".into() }).expect("publish");
    let m = wait_for(&results, Duration::from_secs(10), |_| true).expect("query_result");
    assert_eq!(m.query, "table");
    assert!(m.matched);
    assert_eq!(m.ids[0], 4);
    assert_eq!(m.embedding_space, "lexical");
    assert_eq!(m.header.frame_id, "map");
    assert!(node.terminate(), "clip_query did not exit on SIGTERM");
}
