//! `clip_query` node: ranks the map's instances against a text, as a service and as a topic.
//!
//! | kind    | name                   | type                          |
//! |---------|------------------------|-------------------------------|
//! | service | `/o3dsim/query`        | `o3dsim_msgs/srv/Query` (text, top_k → ids, scores, labels, matched, message) |
//! | sub     | `/o3dsim/query`        | `std_msgs/msg/String` (the query text) |
//! | pub     | `/o3dsim/query_result` | `o3dsim_msgs/msg/QueryResult` |
//!
//! Parameters: `params/clip_query.yaml` (`embedding_space`, `clip_text_model_path`,
//! `minilm_model_dir`, thresholds, `max_results`) plus `map_path` (the `.o3dsim` file the map
//! server serves; read once at start) and `service_mapping` (`enhanced` default).
//! Text encoder: the CLIP text tower for the `clip` space, MiniLM (`minilm_model_dir`, else
//! `$O3DSIM_MINILM_DIR`, else `<repo>/.cache/minilm`) for the `text` space; with neither the
//! node falls back to the `lexical` label-word space and says so.
//!
//! `clip_query --ros-args --params-file params/clip_query.yaml -p map_path:=room.o3dsim`

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use clip_query::{ClipQueryNodeParams, EmbeddingSpace, Encoder, QueryError, QueryOutcome};
use o3dsim_kit::map_follow::MapFollower;
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::node::Ros;
use o3dsim_kit::qos;
use o3dsim_msgs::map::Map;
use o3dsim_msgs::snapshot::MapVersion;
use o3dsim_msgs::srv::{QueryRequest, QueryResponse};
use o3dsim_msgs::{Header, QueryResult, StringMsg};
use ros2_client::{Name, ServiceTypeName};
use tracing::{error, info, warn};

/// Text encoders opened once and shared by the engines of every map version.
#[derive(Default)]
struct EncoderCache {
    /// The CLIP text tower, once opened.
    clip: Option<Arc<perception::text::ClipTextEncoder>>,
    /// MiniLM, once opened.
    minilm: Option<Arc<perception::text::MiniLmEncoder>>,
}

/// The map, the space its queries are scored in, and the encoder for that space.
struct QueryEngine {
    /// The served map version.
    version: u64,
    /// The map.
    map: Arc<Map>,
    /// Space used for every query.
    space: EmbeddingSpace,
    /// Encoder of that space (None only for `lexical`).
    encoder: Option<Encoder>,
    /// Scoring parameters.
    params: ClipQueryNodeParams,
}

impl QueryEngine {
    /// Picks the space and encoder for a map version (configured, else automatic).
    fn new(v: &MapVersion, params: ClipQueryNodeParams, cache: &mut EncoderCache) -> anyhow::Result<Self> {
        let map = v.map.clone();
        let wanted = params.space().map_err(|e| anyhow::anyhow!("embedding_space: {e}"))?;
        let has_clip = clip_query::map_has_space(&map, EmbeddingSpace::Clip);
        let has_text = clip_query::map_has_space(&map, EmbeddingSpace::Text);
        let clip_cache = &mut cache.clip;
        let mut open_clip = || -> Option<Encoder> {
            if params.clip_text_model_path.is_empty() {
                return None;
            }
            if let Some(e) = clip_cache {
                return Some(Encoder(Box::new(e.clone())));
            }
            match perception::text::ClipTextEncoder::open(Path::new(&params.clip_text_model_path), 77, 1) {
                Ok(e) => {
                    let e = Arc::new(e);
                    *clip_cache = Some(e.clone());
                    Some(Encoder(Box::new(e)))
                }
                Err(e) => {
                    warn!(path = %params.clip_text_model_path, error = %e, "CLIP text tower not available");
                    None
                }
            }
        };
        let minilm_cache = &mut cache.minilm;
        let mut open_minilm = || -> Option<Encoder> {
            if let Some(e) = minilm_cache {
                return Some(Encoder(Box::new(e.clone())));
            }
            let dir = if params.minilm_model_dir.is_empty() {
                perception::text::default_minilm_dir()
            } else {
                PathBuf::from(&params.minilm_model_dir)
            };
            match perception::text::MiniLmEncoder::open(&dir) {
                Ok(e) => {
                    let e = Arc::new(e);
                    *minilm_cache = Some(e.clone());
                    Some(Encoder(Box::new(e)))
                }
                Err(e) => {
                    warn!(dir = %dir.display(), error = %e, "MiniLM text encoder not available");
                    None
                }
            }
        };
        let (space, encoder) = match wanted {
            Some(EmbeddingSpace::Lexical) => (EmbeddingSpace::Lexical, None),
            Some(EmbeddingSpace::Clip) => {
                (EmbeddingSpace::Clip, Some(open_clip().context("embedding_space clip needs clip_text_model_path")?))
            }
            Some(EmbeddingSpace::Text) => {
                (EmbeddingSpace::Text, Some(open_minilm().context("embedding_space text needs MiniLM")?))
            }
            None => {
                let clip = if has_clip { open_clip() } else { None };
                match clip {
                    Some(e) => (EmbeddingSpace::Clip, Some(e)),
                    None => {
                        match if has_text { open_minilm() } else { None } {
                            Some(e) => (EmbeddingSpace::Text, Some(e)),
                            None => {
                                warn!(has_clip, has_text, "no usable encoder for the map's embeddings: falling back to lexical label matching");
                                (EmbeddingSpace::Lexical, None)
                            }
                        }
                    }
                }
            }
        };
        info!(
            version = v.version,
            source = %v.source,
            instances = map.instances.len(),
            space = space.name(),
            map_model = clip_query::map_model(&map, space).unwrap_or("?"),
            "query engine ready"
        );
        Ok(Self { version: v.version, map, space, encoder, params })
    }

    /// Answers one query; `top_k` > 0 shortens the ranked list.
    fn query(&self, text: &str, top_k: u32) -> Result<QueryOutcome, QueryError> {
        let mut p = self.params.query.clone();
        if top_k > 0 {
            p.max_results = top_k as usize;
        }
        let cands = clip_query::candidates(&self.map, self.space);
        match &self.encoder {
            Some(enc) => clip_query::query(text, self.space, enc, &cands, &p),
            None => {
                if text.trim().is_empty() {
                    return Err(QueryError::EmptyQuery);
                }
                Ok(clip_query::rank_lexical(text, &cands, &p))
            }
        }
    }
}

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, _rest) = NodeCtx::from_env("clip_query")?;
    let params: ClipQueryNodeParams =
        serde_yaml::from_value(ctx.params().nested()).context("clip_query parameters (params/clip_query.yaml)")?;
    let map_path: String = ctx.param("map_path", String::new())?;
    let frame_id: String = ctx.param("frame_id", "map".to_string())?;
    let mapping = ctx.service_mapping()?;
    // The served map (map_server's /o3dsim/map_snapshot), or a file given in map_path until
    // map_server serves one.
    let mut cache = EncoderCache::default();
    let mut engine: Option<QueryEngine> = None;
    if !map_path.is_empty() {
        let v = o3dsim_kit::map_follow::version_from_file(Path::new(&map_path))
            .with_context(|| format!("loading map {map_path}"))?;
        engine = Some(QueryEngine::new(&v, params.clone(), &mut cache)?);
    }
    let mut follower = MapFollower::new(&mut ctx)?;
    if let Some(e) = &engine {
        follower.set_version(e.version);
    }
    let no_map = || QueryError::Encoder("no map yet: map_server serves none (or give map_path)".into());

    let text_sub = ctx.subscription::<StringMsg>("/o3dsim/query", qos::reliable())?;
    let result_pub = ctx.publisher::<QueryResult>("/o3dsim/query_result", qos::reliable())?;
    let service_name = ctx.resolve_topic("/o3dsim/query");
    let name = Name::parse(&service_name).map_err(|e| anyhow::anyhow!("service name {service_name}: {e:?}"))?;
    let server = ctx
        .ros_node()
        .create_server::<Ros<QueryRequest>, Ros<QueryResponse>>(
            mapping,
            &name,
            &ServiceTypeName::new("o3dsim_msgs", "Query"),
            qos::reliable(),
            qos::reliable(),
        )
        .map_err(|e| anyhow::anyhow!("creating service {service_name}: {e:?}"))?;
    info!(service = %service_name, "query service and topic ready");

    while !ctx.shutdown().requested() {
        let mut idle = true;
        if let Some(v) = follower.poll() {
            match QueryEngine::new(&v, params.clone(), &mut cache) {
                Ok(e) => engine = Some(e),
                Err(e) => warn!(version = v.version, "served map not usable ({e:#}); keeping the map in use"),
            }
        }
        match server.receive_request() {
            Ok(Some((id, Ros(req)))) => {
                idle = false;
                let resp = match engine.as_ref().ok_or_else(no_map).and_then(|e| e.query(&req.text, req.top_k)) {
                    Ok(o) => {
                        info!(query = %req.text, matched = o.matched, "{}", o.message);
                        QueryResponse {
                            ids: o.ranked.iter().map(|r| r.id).collect(),
                            scores: o.ranked.iter().map(|r| r.score).collect(),
                            labels: o.ranked.iter().map(|r| r.label.clone()).collect(),
                            matched: o.matched,
                            message: o.message,
                        }
                    }
                    Err(e) => {
                        warn!(query = %req.text, error = %e, "query failed");
                        QueryResponse { matched: false, message: e.to_string(), ..QueryResponse::default() }
                    }
                };
                if let Err(e) = server.send_response(id, Ros(resp)) {
                    warn!("query response not sent: {e:?}");
                }
            }
            Ok(None) => {}
            Err(e) => warn!("query request unreadable: {e:?}"),
        }
        match text_sub.take() {
            Ok(Some((msg, _))) => {
                idle = false;
                let header = Header::new(o3dsim_kit::frames::wall_ns(), frame_id.clone());
                let result = match engine.as_ref().ok_or_else(no_map).and_then(|e| e.query(&msg.data, 0)) {
                    Ok(o) => {
                        info!(query = %msg.data, matched = o.matched, "{}", o.message);
                        o.to_msg(header)
                    }
                    Err(e) => {
                        warn!(query = %msg.data, error = %e, "query failed");
                        QueryResult {
                            header,
                            query: msg.data.clone(),
                            embedding_space: engine.as_ref().map(|e| e.space.name().to_string()).unwrap_or_default(),
                            matched: false,
                            message: e.to_string(),
                            ..QueryResult::default()
                        }
                    }
                };
                if let Err(e) = result_pub.publish(result) {
                    error!("query_result not published: {e:?}");
                }
            }
            Ok(None) => {}
            Err(e) => warn!("query text unreadable: {e:?}"),
        }
        if idle {
            ctx.shutdown().sleep(Duration::from_millis(2));
        }
    }
    info!("shutting down");
    Ok(())
}
