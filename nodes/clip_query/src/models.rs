//! The one rule every query side (the clip_query, goal_planner and llm_bridge nodes) uses to
//! pick the embedding space of a map and its text encoder, with the encoders opened once and
//! shared by the engines of every served map version (feature `models`).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use o3dsim_msgs::map::Map;
use perception::text::{ClipTextEncoder, MiniLmEncoder};
use tracing::{info, warn};

use crate::{map_has_space, map_model, EmbeddingSpace, Encoder, QueryError};

/// CLIP's text context length (tokens).
const CLIP_CONTEXT_TOKENS: usize = 77;

/// Text encoders opened on first use and shared (by `Arc`) by every map version's engine.
pub struct TextModels {
    /// CLIP text tower ONNX path (empty: none).
    clip_text_model_path: String,
    /// MiniLM folder (empty: perception's default).
    minilm_model_dir: String,
    /// The tower, once opened.
    clip: Option<Arc<ClipTextEncoder>>,
    /// MiniLM, once opened.
    minilm: Option<Arc<MiniLmEncoder>>,
    /// An encoder that failed to open is not retried for every map version.
    failed: [bool; 2],
}

impl TextModels {
    /// Encoders from these parameters (`clip_text_model_path`, `minilm_model_dir`); nothing is
    /// opened yet.
    pub fn new(clip_text_model_path: &str, minilm_model_dir: &str) -> TextModels {
        TextModels {
            clip_text_model_path: clip_text_model_path.to_string(),
            minilm_model_dir: minilm_model_dir.to_string(),
            clip: None,
            minilm: None,
            failed: [false; 2],
        }
    }

    /// The CLIP text tower, when a path is configured and it opens.
    pub fn clip(&mut self) -> Option<Encoder> {
        if let Some(e) = &self.clip {
            return Some(Encoder(Box::new(e.clone())));
        }
        if self.clip_text_model_path.is_empty() || self.failed[0] {
            return None;
        }
        match ClipTextEncoder::open(Path::new(&self.clip_text_model_path), CLIP_CONTEXT_TOKENS, 1) {
            Ok(e) => {
                let e = Arc::new(e);
                self.clip = Some(e.clone());
                Some(Encoder(Box::new(e)))
            }
            Err(e) => {
                warn!(path = %self.clip_text_model_path, error = %e, "CLIP text tower not available");
                self.failed[0] = true;
                None
            }
        }
    }

    /// MiniLM (the configured folder, else `$O3DSIM_MINILM_DIR`, else `<repo>/.cache/minilm`).
    pub fn minilm(&mut self) -> Option<Encoder> {
        if let Some(e) = &self.minilm {
            return Some(Encoder(Box::new(e.clone())));
        }
        if self.failed[1] {
            return None;
        }
        let dir = if self.minilm_model_dir.is_empty() {
            perception::text::default_minilm_dir()
        } else {
            PathBuf::from(&self.minilm_model_dir)
        };
        match MiniLmEncoder::open(&dir) {
            Ok(e) => {
                let e = Arc::new(e);
                self.minilm = Some(e.clone());
                Some(Encoder(Box::new(e)))
            }
            Err(e) => {
                warn!(dir = %dir.display(), error = %e, "MiniLM text encoder not available");
                self.failed[1] = true;
                None
            }
        }
    }

    /// The space and encoder for `map`: the configured space (`wanted`; an error when its
    /// encoder is missing), else `clip` when the map holds CLIP embeddings and the tower opens,
    /// else `text` when the map holds text embeddings made by MiniLM (or by an unnamed model)
    /// and MiniLM opens, else `lexical` (label words), said in the log.
    pub fn choose(
        &mut self,
        map: &Map,
        wanted: Option<EmbeddingSpace>,
    ) -> Result<(EmbeddingSpace, Option<Encoder>), QueryError> {
        let missing =
            |what: &str| QueryError::Encoder(format!("embedding_space {what} but {what}'s encoder is not available"));
        match wanted {
            Some(EmbeddingSpace::Lexical) => return Ok((EmbeddingSpace::Lexical, None)),
            Some(EmbeddingSpace::Clip) => {
                return Ok((EmbeddingSpace::Clip, Some(self.clip().ok_or_else(|| missing("clip"))?)))
            }
            Some(EmbeddingSpace::Text) => {
                return Ok((EmbeddingSpace::Text, Some(self.minilm().ok_or_else(|| missing("text"))?)))
            }
            None => {}
        }
        if map_has_space(map, EmbeddingSpace::Clip) {
            if let Some(e) = self.clip() {
                return Ok((EmbeddingSpace::Clip, Some(e)));
            }
        }
        let text_model = map_model(map, EmbeddingSpace::Text).unwrap_or("").to_lowercase();
        if map_has_space(map, EmbeddingSpace::Text) {
            if text_model.is_empty() || text_model.contains("minilm") {
                if let Some(e) = self.minilm() {
                    return Ok((EmbeddingSpace::Text, Some(e)));
                }
            } else {
                info!(model = %text_model, "the map's text embeddings are not MiniLM's");
            }
        }
        info!("no usable encoder for the map's embeddings: instances matched by label words");
        Ok((EmbeddingSpace::Lexical, None))
    }
}

/// One served map version ready for queries: the map, the space its queries are scored in and
/// that space's encoder.
pub struct MapQueryEngine {
    /// The served map's version.
    pub version: u64,
    /// The map.
    pub map: Arc<Map>,
    /// Space of every query.
    pub space: EmbeddingSpace,
    /// Its encoder (`None` only for `lexical`).
    encoder: Option<Encoder>,
    /// Scoring parameters.
    params: crate::QueryParams,
}

impl MapQueryEngine {
    /// The engine of map `version`, its space chosen by [`TextModels::choose`].
    pub fn new(
        version: u64,
        map: Arc<Map>,
        wanted: Option<EmbeddingSpace>,
        models: &mut TextModels,
        params: crate::QueryParams,
    ) -> Result<MapQueryEngine, QueryError> {
        let (space, encoder) = models.choose(&map, wanted)?;
        info!(
            version,
            instances = map.instances.len(),
            space = space.name(),
            map_model = map_model(&map, space).unwrap_or("?"),
            "query engine ready"
        );
        Ok(MapQueryEngine { version, map, space, encoder, params })
    }

    /// Ranks the map's instances against `text`; `top_k` > 0 shortens the list.
    pub fn query(&self, text: &str, top_k: u32) -> Result<crate::QueryOutcome, QueryError> {
        let mut p = self.params.clone();
        if top_k > 0 {
            p.max_results = top_k as usize;
        }
        let cands = crate::candidates(&self.map, self.space);
        match &self.encoder {
            Some(enc) => crate::query(text, self.space, enc, &cands, &p),
            None => {
                if text.trim().is_empty() {
                    return Err(QueryError::EmptyQuery);
                }
                Ok(crate::rank_lexical(text, &cands, &p))
            }
        }
    }
}

/// The `/o3dsim/query` service reply of a query's outcome (an error is a reply with
/// `matched: false` and the reason).
pub fn query_response(outcome: Result<crate::QueryOutcome, QueryError>) -> o3dsim_msgs::srv::QueryResponse {
    match outcome {
        Ok(o) => o3dsim_msgs::srv::QueryResponse {
            ids: o.ranked.iter().map(|r| r.id).collect(),
            scores: o.ranked.iter().map(|r| r.score).collect(),
            labels: o.ranked.iter().map(|r| r.label.clone()).collect(),
            matched: o.matched,
            message: o.message,
        },
        Err(e) => o3dsim_msgs::srv::QueryResponse { matched: false, message: e.to_string(), ..Default::default() },
    }
}

/// The `/o3dsim/query_result` message of a query's outcome (an error is a result with
/// `matched: false` and the reason; `space` names the engine's space when there is one).
pub fn query_result(
    text: &str,
    outcome: Result<crate::QueryOutcome, QueryError>,
    header: o3dsim_msgs::Header,
    space: Option<EmbeddingSpace>,
) -> o3dsim_msgs::QueryResult {
    match outcome {
        Ok(o) => o.to_msg(header),
        Err(e) => o3dsim_msgs::QueryResult {
            header,
            query: text.to_string(),
            embedding_space: space.map(|s| s.name().to_string()).unwrap_or_default(),
            matched: false,
            message: e.to_string(),
            ..Default::default()
        },
    }
}
