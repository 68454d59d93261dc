//! `clip_query` node: ranks the map's instances against a text, as a service and as a topic.
//!
//! | kind    | name                   | type                          |
//! |---------|------------------------|-------------------------------|
//! | service | `/o3dsim/query`        | `o3dsim_msgs/srv/Query` (text, top_k → ids, scores, labels, matched, message) |
//! | sub     | `/o3dsim/query`        | `std_msgs/msg/String` (the query text) |
//! | pub     | `/o3dsim/query_result` | `o3dsim_msgs/msg/QueryResult` |
//!
//! Parameters: `params/clip_query.yaml` (`embedding_space`, `clip_text_model_path`,
//! `minilm_model_dir`, thresholds, `max_results`) plus `map_path` (read at start, until
//! map_server serves a map on `/o3dsim/map_snapshot`, which the node then follows) and
//! `service_mapping` (`auto`).
//! Space and encoder: `clip_query::models::TextModels::choose` (the CLIP text tower for `clip`,
//! MiniLM for `text`, else the `lexical` label-word space, said in the log).
//!
//! `clip_query --ros-args --params-file params/clip_query.yaml -p map_path:=room.o3dsim`

use std::path::Path;
use std::time::Duration;

use anyhow::Context as _;
use clip_query::models::{query_response, query_result, MapQueryEngine, TextModels};
use clip_query::{ClipQueryNodeParams, QueryError};
use o3dsim_kit::map_follow::MapFollower;
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::qos;
use o3dsim_kit::serve::Service;
use o3dsim_msgs::snapshot::MapVersion;
use o3dsim_msgs::srv::{QueryRequest, QueryResponse};
use o3dsim_msgs::{Header, QueryResult, StringMsg};
use tracing::{info, warn};

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, params, _rest) = NodeCtx::from_env_typed::<ClipQueryNodeParams>("clip_query", &[])?;
    let map_path: String = ctx.param("map_path", String::new())?;
    let frame_id: String = ctx.param("frame_id", "map".to_string())?;
    let wanted = params.space().map_err(|e| anyhow::anyhow!("embedding_space: {e}"))?;
    let mut models = TextModels::new(&params.clip_text_model_path, &params.minilm_model_dir);
    let mut engine_of = |v: &MapVersion| {
        info!(version = v.version, source = %v.source, "map version");
        MapQueryEngine::new(v.version, v.map.clone(), wanted, &mut models, params.query.clone())
    };
    // The served map (map_server's /o3dsim/map_snapshot), or map_path until one is served.
    let mut engine = match map_path.as_str() {
        "" => None,
        p => Some(engine_of(&o3dsim_kit::map_follow::version_from_file(Path::new(p)).context("map_path")?)?),
    };
    let mut follower = MapFollower::new(&mut ctx)?;
    if let Some(e) = &engine {
        follower.set_version(e.version);
    }
    let text_sub = ctx.subscription::<StringMsg>("/o3dsim/query", qos::reliable())?;
    let result_pub = ctx.publisher::<QueryResult>("/o3dsim/query_result", qos::reliable())?;
    let service = Service::<QueryRequest, QueryResponse>::create(&mut ctx, "/o3dsim/query", "o3dsim_msgs", "Query")?;
    info!(service = %service.name(), "query service and topic ready");
    while !ctx.shutdown().requested() {
        if let Some(v) = follower.poll() {
            match engine_of(&v) {
                Ok(e) => engine = Some(e),
                Err(e) => warn!(version = v.version, "served map not usable ({e:#}); keeping the map in use"),
            }
        }
        let answer = |text: &str, top_k: u32| {
            let no_map = || QueryError::Encoder("no map yet: map_server serves none (or give map_path)".into());
            let outcome = engine.as_ref().ok_or_else(no_map).and_then(|e| e.query(text, top_k));
            match &outcome {
                Ok(o) => info!(query = %text, matched = o.matched, "{}", o.message),
                Err(e) => warn!(query = %text, error = %e, "query failed"),
            }
            outcome
        };
        let mut busy = service.serve(|req| query_response(answer(&req.text, req.top_k))) > 0;
        match text_sub.take() {
            Ok(Some((msg, _))) => {
                busy = true;
                let header = Header::new(ctx.now_ns(), frame_id.clone());
                let result = query_result(&msg.data, answer(&msg.data, 0), header, engine.as_ref().map(|e| e.space));
                if let Err(e) = result_pub.publish(result) {
                    warn!("query_result not published: {e:?}");
                }
            }
            Ok(None) => {}
            Err(e) => warn!("query text unreadable: {e:?}"),
        }
        if !busy {
            ctx.shutdown().sleep(Duration::from_millis(2));
        }
    }
    info!("shutting down");
    Ok(())
}
