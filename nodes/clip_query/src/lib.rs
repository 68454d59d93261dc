//! clip_query: ranks the map's instances against a text query by cosine similarity.
//!
//! The query text is embedded in the space the map offers: the CLIP text tower against the
//! instances' fused CLIP *image* embeddings (`clip`), or else a text encoder (CLIP text or MiniLM,
//! the one that built the map) against the instances' *label* embeddings (`text`). Every instance
//! gets `score = cosine` and the list is sorted best first. A match needs the best cosine to reach
//! an ABSOLUTE threshold for that space, so "no instance matches 'unicorn'" is a valid answer
//! (the O3D-SIM reference code min-max normalises the scores, so something always wins; we don't).
//!
//! Lexical signal (documented, optional): when `lexical_bonus > 0`, an instance whose label words
//! all occur in the query gets `lexical_bonus` added to its *ranking* score only. It breaks near
//! ties ("chair" vs "armchair") but never decides `matched`, which uses the cosine alone.
//! [`rank_lexical`] is a separate, explicitly named label-word fallback for when no encoder is
//! available at all (space `lexical`); it is not used by [`query`].

#![warn(missing_docs)]

#[cfg(feature = "models")]
pub mod models;
pub mod places;

use std::fmt;
use std::str::FromStr;

use o3dsim_msgs::{Header, QueryResult};
use serde::{Deserialize, Serialize};
use thiserror::Error;
use tracing::{debug, warn};

/// The embedding space a query is scored in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EmbeddingSpace {
    /// CLIP text tower vs fused CLIP image embeddings of the instances.
    Clip,
    /// Text encoder vs label embeddings of the instances (the map's "text" space).
    Text,
    /// No embeddings: label-word overlap (fallback only, see [`rank_lexical`]).
    Lexical,
}

impl EmbeddingSpace {
    /// The name used in maps and in `QueryResult.embedding_space`.
    pub fn name(&self) -> &'static str {
        match self {
            Self::Clip => "clip",
            Self::Text => "text",
            Self::Lexical => "lexical",
        }
    }
}

impl fmt::Display for EmbeddingSpace {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for EmbeddingSpace {
    type Err = QueryError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "clip" => Ok(Self::Clip),
            "text" => Ok(Self::Text),
            "lexical" => Ok(Self::Lexical),
            _ => Err(QueryError::UnknownSpace(s.to_string())),
        }
    }
}

/// Why a query could not be answered (distinct from "answered: nothing matches").
#[derive(Debug, Error)]
pub enum QueryError {
    /// The query text is empty or whitespace.
    #[error("empty query")]
    EmptyQuery,
    /// The text encoder failed.
    #[error("text encoder failed: {0}")]
    Encoder(String),
    /// The encoder returned no or a degenerate (zero, NaN) vector.
    #[error("text encoder returned an unusable embedding: {0}")]
    BadQueryEmbedding(String),
    /// No instance has a usable embedding of the query's dimension in this space.
    #[error("no instance has a usable {space} embedding of dimension {dim} ({skipped} skipped)")]
    NoComparableEmbeddings {
        /// The space.
        space: EmbeddingSpace,
        /// Query embedding dimension.
        dim: usize,
        /// Instances skipped (missing, wrong dimension, zero or NaN).
        skipped: usize,
    },
    /// A space name other than clip/text/lexical.
    #[error("unknown embedding space '{0}'")]
    UnknownSpace(String),
}

/// Something that embeds texts (CLIP text tower, MiniLM); implemented by the caller over the
/// perception crate's encoders. Vectors need not be normalised.
pub trait TextEmbedder {
    /// One embedding per text, in order.
    fn embed_texts(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, QueryError>;
}

/// A perception text encoder (MiniLM, the CLIP text tower) as a [`TextEmbedder`] (feature
/// `models`, which brings the perception crate).
#[cfg(feature = "models")]
pub struct Encoder(pub Box<dyn perception::text::TextEncoder>);

#[cfg(feature = "models")]
impl TextEmbedder for Encoder {
    fn embed_texts(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, QueryError> {
        self.0.embed(texts).map_err(|e| QueryError::Encoder(e.to_string()))
    }
}

/// One instance as the query sees it (borrowed from the map).
#[derive(Debug, Clone, Copy)]
pub struct Candidate<'a> {
    /// Instance id.
    pub id: u32,
    /// Label (most voted).
    pub label: &'a str,
    /// The instance's embedding in the query's space, if it has one.
    pub embedding: Option<&'a [f32]>,
}

/// Query parameters (the `ros__parameters` of `params/clip_query.yaml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct QueryParams {
    /// Minimum cosine for a match in the `clip` space (text vs image; CLIP ViT-B/32 matches
    /// typically score 0.25–0.33, unrelated text 0.12–0.22).
    pub clip_threshold: f32,
    /// Minimum cosine for a match in the `text` space (text vs label embedding). 0.57 for
    /// all-MiniLM-L6-v2: the tuning half of `tests/data/calibration.tsv` gets the fewest wrong
    /// answers there (docs/grounding_calibration.md has the sweep).
    pub text_threshold: f32,
    /// Minimum label-word overlap (0..1) for a match in the `lexical` fallback.
    pub lexical_threshold: f32,
    /// Ranking-only bonus for instances whose label words all occur in the query (0 = off).
    pub lexical_bonus: f32,
    /// Prompt for the CLIP text tower; `{}` is replaced by the query.
    pub clip_prompt_template: String,
    /// Entries kept in the ranked list (0 = all).
    pub max_results: usize,
    /// A query headed by a place or room-part noun ("the kitchen", "the corner of the room",
    /// [`places::PLACE_NOUNS`]) is compared only with instances whose label has that head noun,
    /// never matched to furniture by similarity (docs/grounding_calibration.md).
    pub places_by_label_only: bool,
}

impl Default for QueryParams {
    fn default() -> Self {
        Self {
            clip_threshold: 0.24,
            text_threshold: 0.57,
            lexical_threshold: 0.5,
            lexical_bonus: 0.02,
            clip_prompt_template: "a photo of a {}".into(),
            max_results: 10,
            places_by_label_only: true,
        }
    }
}

impl QueryParams {
    /// The absolute match threshold of a space.
    pub fn threshold(&self, space: EmbeddingSpace) -> f32 {
        match space {
            EmbeddingSpace::Clip => self.clip_threshold,
            EmbeddingSpace::Text => self.text_threshold,
            EmbeddingSpace::Lexical => self.lexical_threshold,
        }
    }
    /// The text fed to the encoder for `query` in `space` (the CLIP prompt template in `clip`).
    pub fn encoder_text(&self, query: &str, space: EmbeddingSpace) -> String {
        if space == EmbeddingSpace::Clip && self.clip_prompt_template.contains("{}") {
            self.clip_prompt_template.replacen("{}", query.trim(), 1)
        } else {
            query.trim().to_string()
        }
    }
}

/// Everything the clip_query node reads from `params/clip_query.yaml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ClipQueryNodeParams {
    /// `auto`, `clip`, `text` or `lexical`.
    pub embedding_space: String,
    /// CLIP text tower ONNX path (empty = none).
    pub clip_text_model_path: String,
    /// MiniLM folder (empty = perception's default).
    pub minilm_model_dir: String,
    /// Scoring parameters.
    #[serde(flatten)]
    pub query: QueryParams,
}

impl Default for ClipQueryNodeParams {
    fn default() -> Self {
        Self {
            embedding_space: "auto".into(),
            clip_text_model_path: String::new(),
            minilm_model_dir: String::new(),
            query: QueryParams::default(),
        }
    }
}

impl ClipQueryNodeParams {
    /// Parses the `ros__parameters` of `node_name` from a ROS 2 params YAML (missing keys keep
    /// their defaults).
    pub fn from_ros_yaml(text: &str, node_name: &str) -> Result<Self, serde_norway::Error> {
        o3dsim_msgs::params::node_parameters(text, node_name)
    }
    /// The configured space, `None` for `auto`.
    pub fn space(&self) -> Result<Option<EmbeddingSpace>, QueryError> {
        if self.embedding_space == "auto" {
            Ok(None)
        } else {
            self.embedding_space.parse().map(Some)
        }
    }
}

/// One ranked instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RankedInstance {
    /// Instance id.
    pub id: u32,
    /// Label.
    pub label: String,
    /// Ranking score: cosine (or overlap) plus the lexical bonus.
    pub score: f32,
    /// Cosine similarity (overlap in the lexical space); this alone decides matching.
    pub similarity: f32,
    /// Whether all label words occur in the query.
    pub lexical_hit: bool,
}

/// The answer to a query: the ranked list and whether the best one passed the threshold.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QueryOutcome {
    /// The query text.
    pub query: String,
    /// The space it was scored in.
    pub space: EmbeddingSpace,
    /// The absolute threshold applied.
    pub threshold: f32,
    /// Instances best first (at most `max_results`).
    pub ranked: Vec<RankedInstance>,
    /// True when the best instance's similarity reached the threshold.
    pub matched: bool,
    /// Explanation for logs and the user.
    pub message: String,
    /// Instances without a usable embedding in this space.
    pub skipped: usize,
}

impl QueryOutcome {
    /// The chosen instance, only when matched.
    pub fn best(&self) -> Option<&RankedInstance> {
        if self.matched {
            self.ranked.first()
        } else {
            None
        }
    }
    /// Every ranked instance that passed the threshold (several = possibly ambiguous).
    pub fn matches(&self) -> impl Iterator<Item = &RankedInstance> {
        let t = self.threshold;
        self.ranked.iter().filter(move |r| r.similarity >= t)
    }
    /// As an `o3dsim_msgs/QueryResult`.
    pub fn to_msg(&self, header: Header) -> QueryResult {
        QueryResult {
            header,
            query: self.query.clone(),
            embedding_space: self.space.name().to_string(),
            ids: self.ranked.iter().map(|r| r.id).collect(),
            scores: self.ranked.iter().map(|r| r.score).collect(),
            labels: self.ranked.iter().map(|r| r.label.clone()).collect(),
            matched: self.matched,
            message: self.message.clone(),
        }
    }
}

/// Lower-case alphanumeric words with a trailing plural "s" dropped ("Chairs" → "chair").
pub fn words(text: &str) -> Vec<String> {
    text.split(|c: char| !c.is_alphanumeric())
        .filter(|w| !w.is_empty())
        .map(|w| {
            let w = w.to_lowercase();
            match w.strip_suffix('s') {
                Some(stem) if stem.len() >= 3 && !stem.ends_with('s') => stem.to_string(),
                _ => w,
            }
        })
        .collect()
}

fn lexical_hit(query_words: &[String], label: &str) -> bool {
    let lw = words(label);
    !lw.is_empty() && lw.iter().all(|w| query_words.contains(w))
}

/// Embeds `text` with `encoder` (prompted for `clip`) and ranks `candidates` in `space`.
pub fn query(
    text: &str,
    space: EmbeddingSpace,
    encoder: &dyn TextEmbedder,
    candidates: &[Candidate<'_>],
    params: &QueryParams,
) -> Result<QueryOutcome, QueryError> {
    if text.trim().is_empty() {
        return Err(QueryError::EmptyQuery);
    }
    if space == EmbeddingSpace::Lexical {
        return Ok(rank_lexical(text, candidates, params));
    }
    if let Some((place, kept)) = place_filter(text, candidates, params) {
        if kept.is_empty() && !candidates.is_empty() {
            // Nothing could answer: no need to run the encoder.
            return Ok(no_place_instance(text, space, params.threshold(space), place));
        }
    }
    let prompt = params.encoder_text(text, space);
    let mut out = encoder.embed_texts(&[prompt.as_str()])?;
    let q = out.pop().ok_or_else(|| QueryError::BadQueryEmbedding("no vector returned".into()))?;
    rank(text, &q, space, candidates, params)
}

/// Ranks `candidates` by cosine with an already computed query embedding.
pub fn rank(
    text: &str,
    query_embedding: &[f32],
    space: EmbeddingSpace,
    candidates: &[Candidate<'_>],
    params: &QueryParams,
) -> Result<QueryOutcome, QueryError> {
    let threshold = params.threshold(space);
    if candidates.is_empty() {
        return Ok(no_instances(text, space, threshold));
    }
    let place_only = place_filter(text, candidates, params);
    let candidates = match &place_only {
        Some((place, c)) if c.is_empty() => return Ok(no_place_instance(text, space, threshold, place)),
        Some((_, c)) => c.as_slice(),
        None => candidates,
    };
    let q = o3dsim_msgs::vector::unit(query_embedding).ok_or_else(|| {
        QueryError::BadQueryEmbedding(format!("zero or non-finite vector of dimension {}", query_embedding.len()))
    })?;
    let qw = words(text);
    let mut skipped = 0usize;
    let mut ranked = Vec::with_capacity(candidates.len());
    for c in candidates {
        let Some(e) = c.embedding.filter(|e| e.len() == q.len()) else {
            skipped += 1;
            continue;
        };
        let (mut dot, mut nn) = (0f32, 0f32);
        for (a, b) in q.iter().zip(e) {
            dot += a * b;
            nn += b * b;
        }
        if !(nn.is_finite() && nn > 1e-24 && dot.is_finite()) {
            skipped += 1;
            continue;
        }
        let similarity = dot / nn.sqrt();
        let hit = lexical_hit(&qw, c.label);
        let score = similarity + if hit { params.lexical_bonus } else { 0.0 };
        ranked.push(RankedInstance { id: c.id, label: c.label.to_string(), score, similarity, lexical_hit: hit });
    }
    if ranked.is_empty() {
        return Err(QueryError::NoComparableEmbeddings { space, dim: q.len(), skipped });
    }
    if skipped > 0 {
        warn!(skipped, space = space.name(), "instances without a usable embedding were skipped");
    }
    Ok(finish(text, space, threshold, ranked, skipped, params.max_results))
}

/// Fallback without any encoder: similarity = share of the label's words found in the query
/// (space `lexical`, threshold `lexical_threshold`). Only for when no model is available; it
/// cannot match synonyms ("couch" vs "sofa").
pub fn rank_lexical(text: &str, candidates: &[Candidate<'_>], params: &QueryParams) -> QueryOutcome {
    let space = EmbeddingSpace::Lexical;
    let threshold = params.threshold(space);
    if candidates.is_empty() {
        return no_instances(text, space, threshold);
    }
    let place_only = place_filter(text, candidates, params);
    let candidates = match &place_only {
        Some((place, c)) if c.is_empty() => return no_place_instance(text, space, threshold, place),
        Some((_, c)) => c.as_slice(),
        None => candidates,
    };
    let qw = words(text);
    let ranked = candidates
        .iter()
        .map(|c| {
            let lw = words(c.label);
            let found = lw.iter().filter(|w| qw.contains(w)).count();
            let similarity = if lw.is_empty() { 0.0 } else { found as f32 / lw.len() as f32 };
            RankedInstance {
                id: c.id,
                label: c.label.to_string(),
                score: similarity,
                similarity,
                lexical_hit: found == lw.len() && found > 0,
            }
        })
        .collect();
    finish(text, space, threshold, ranked, 0, params.max_results)
}

/// For a place-headed query (with `places_by_label_only`): the place noun and the candidates
/// labelled with it; `None` for any other query.
fn place_filter<'a>(
    text: &str,
    candidates: &[Candidate<'a>],
    params: &QueryParams,
) -> Option<(&'static str, Vec<Candidate<'a>>)> {
    if !params.places_by_label_only {
        return None;
    }
    let place = places::place_head(text)?;
    let kept: Vec<Candidate<'a>> =
        candidates.iter().copied().filter(|c| places::label_is_place(c.label, place)).collect();
    debug!(place, kept = kept.len(), "place query: only instances labelled with the place are compared");
    Some((place, kept))
}

fn no_place_instance(text: &str, space: EmbeddingSpace, threshold: f32, place: &str) -> QueryOutcome {
    QueryOutcome {
        query: text.to_string(),
        space,
        threshold,
        ranked: Vec::new(),
        matched: false,
        message: format!(
            "no instance matches '{text}': '{place}' names a place or room part and no instance is labelled as one"
        ),
        skipped: 0,
    }
}

fn no_instances(text: &str, space: EmbeddingSpace, threshold: f32) -> QueryOutcome {
    QueryOutcome {
        query: text.to_string(),
        space,
        threshold,
        ranked: Vec::new(),
        matched: false,
        message: format!("no instance matches '{text}': the map has no instances"),
        skipped: 0,
    }
}

fn finish(
    text: &str,
    space: EmbeddingSpace,
    threshold: f32,
    mut ranked: Vec<RankedInstance>,
    skipped: usize,
    max_results: usize,
) -> QueryOutcome {
    ranked
        .sort_by(|a, b| b.score.total_cmp(&a.score).then(b.similarity.total_cmp(&a.similarity)).then(a.id.cmp(&b.id)));
    // Matching uses the cosine alone: the best-scoring entry may not be the most similar one
    // when the lexical bonus reorders near ties, so test the maximum similarity.
    let best_sim = ranked.iter().map(|r| r.similarity).fold(f32::NEG_INFINITY, f32::max);
    let matched = best_sim >= threshold;
    if matched {
        // Put a passing entry first (the bonus only reorders among passing or near entries).
        if let Some(pos) = ranked.iter().position(|r| r.similarity >= threshold) {
            let r = ranked.remove(pos);
            ranked.insert(0, r);
        }
    }
    let message = match ranked.first() {
        Some(b) if matched => {
            let n = ranked.iter().filter(|r| r.similarity >= threshold).count();
            format!(
                "'{text}' -> {} #{} ({space} similarity {:.3} >= {threshold:.3}){}",
                b.label,
                b.id,
                b.similarity,
                if n > 1 { format!("; {} instances pass the threshold", n) } else { String::new() }
            )
        }
        Some(b) => format!(
            "no instance matches '{text}': best is {} #{} with {space} similarity {:.3} < threshold {threshold:.3}",
            b.label, b.id, b.similarity
        ),
        None => format!("no instance matches '{text}'"),
    };
    debug!(%message, "query ranked");
    if max_results > 0 {
        ranked.truncate(max_results);
    }
    QueryOutcome { query: text.to_string(), space, threshold, ranked, matched, message, skipped }
}

/// The query view of a map's instances in `space` (embedding `None` where an instance has none).
pub fn candidates(map: &o3dsim_msgs::map::Map, space: EmbeddingSpace) -> Vec<Candidate<'_>> {
    map.instances
        .iter()
        .map(|i| Candidate { id: i.id, label: &i.label, embedding: i.embedding(space.name()) })
        .collect()
}

/// The model that filled `space` in the map (from the header), so a caller can check that its
/// query encoder matches (e.g. `ViT-B-32` for `clip`, `all-MiniLM-L6-v2` for `text`).
pub fn map_model(map: &o3dsim_msgs::map::Map, space: EmbeddingSpace) -> Option<&str> {
    map.header.models.iter().find(|m| m.role == space.name()).map(|m| m.name.as_str())
}

/// Whether any instance of the map has an embedding in `space`.
pub fn map_has_space(map: &o3dsim_msgs::map::Map, space: EmbeddingSpace) -> bool {
    map.instances.iter().any(|i| i.embedding(space.name()).is_some())
}

/// [`query`] over a map's instances.
pub fn query_map(
    text: &str,
    map: &o3dsim_msgs::map::Map,
    space: EmbeddingSpace,
    encoder: &dyn TextEmbedder,
    params: &QueryParams,
) -> Result<QueryOutcome, QueryError> {
    query(text, space, encoder, &candidates(map, space), params)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Toy;
    impl TextEmbedder for Toy {
        fn embed_texts(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, QueryError> {
            Ok(texts
                .iter()
                .map(|t| {
                    if t.contains("chair") {
                        vec![1.0, 0.1, 0.0, 0.0]
                    } else if t.contains("sofa") || t.contains("couch") {
                        vec![0.0, 1.0, 0.1, 0.0]
                    } else if t.contains("unicorn") {
                        vec![0.05, 0.05, 0.0, 1.0]
                    } else {
                        vec![0.0, 0.0, 1.0, 0.0]
                    }
                })
                .collect())
        }
    }

    const CHAIR: [f32; 4] = [0.9, 0.2, 0.0, 0.0];
    const SOFA: [f32; 4] = [0.1, 0.95, 0.1, 0.0];
    const TABLE: [f32; 4] = [0.0, 0.1, 1.0, 0.0];

    fn cands() -> Vec<Candidate<'static>> {
        vec![
            Candidate { id: 1, label: "table", embedding: Some(&TABLE) },
            Candidate { id: 3, label: "chair", embedding: Some(&CHAIR) },
            Candidate { id: 7, label: "sofa", embedding: Some(&SOFA) },
            Candidate { id: 9, label: "lamp", embedding: None },
        ]
    }

    #[test]
    fn ranks_and_matches_above_threshold() {
        let p = QueryParams { text_threshold: 0.5, ..QueryParams::default() };
        let o = query("go to the couch", EmbeddingSpace::Text, &Toy, &cands(), &p).unwrap();
        assert!(o.matched, "{}", o.message);
        assert_eq!(o.best().unwrap().id, 7);
        assert_eq!(o.ranked.len(), 3);
        assert_eq!(o.skipped, 1);
        assert!(o.ranked.windows(2).all(|w| w[0].score >= w[1].score));
        let msg = o.to_msg(Header::new(5, "map"));
        assert_eq!(msg.ids[0], 7);
        assert_eq!(msg.embedding_space, "text");
        assert!(msg.matched);
        assert_eq!(msg.ids.len(), msg.scores.len());
        assert_eq!(msg.labels[0], "sofa");
    }

    #[test]
    fn unicorn_matches_nothing() {
        let p = QueryParams { text_threshold: 0.5, ..QueryParams::default() };
        let o = query("unicorn", EmbeddingSpace::Text, &Toy, &cands(), &p).unwrap();
        assert!(!o.matched);
        assert!(o.best().is_none());
        assert!(!o.ranked.is_empty(), "the ranked list is still reported");
        assert!(o.ranked[0].similarity < 0.5);
        assert!(o.message.contains("no instance matches 'unicorn'"), "{}", o.message);
        assert!(!o.to_msg(Header::default()).matched);
    }

    #[test]
    fn clip_prompt_and_threshold() {
        let p = QueryParams::default();
        assert_eq!(p.encoder_text("chair", EmbeddingSpace::Clip), "a photo of a chair");
        assert_eq!(p.encoder_text("chair", EmbeddingSpace::Text), "chair");
        let o = query("chair", EmbeddingSpace::Clip, &Toy, &cands(), &p).unwrap();
        assert!(o.matched);
        assert_eq!(o.best().unwrap().id, 3);
        assert_eq!(o.threshold, p.clip_threshold);
    }

    #[test]
    fn lexical_bonus_never_decides_match() {
        // Cosine just below the threshold; the label word is in the query.
        let e = [0.45f32, 0.893, 0.0, 0.0];
        let c = [Candidate { id: 2, label: "chair", embedding: Some(&e) }];
        let p = QueryParams { text_threshold: 0.46, lexical_bonus: 0.1, ..QueryParams::default() };
        let o = rank("chair", &[1.0, 0.0, 0.0, 0.0], EmbeddingSpace::Text, &c, &p).unwrap();
        assert!(o.ranked[0].lexical_hit);
        assert!(o.ranked[0].score > 0.46);
        assert!(!o.matched);
    }

    #[test]
    fn errors_and_empty_map() {
        let p = QueryParams::default();
        assert!(matches!(query("  ", EmbeddingSpace::Text, &Toy, &cands(), &p), Err(QueryError::EmptyQuery)));
        assert!(matches!(
            rank("x", &[0.0, 0.0], EmbeddingSpace::Text, &cands(), &p),
            Err(QueryError::BadQueryEmbedding(_))
        ));
        assert!(matches!(
            rank("x", &[1.0, 0.0], EmbeddingSpace::Text, &cands(), &p),
            Err(QueryError::NoComparableEmbeddings { skipped: 4, .. })
        ));
        let o = rank("x", &[1.0, 0.0], EmbeddingSpace::Text, &[], &p).unwrap();
        assert!(!o.matched && o.ranked.is_empty());
    }

    #[test]
    fn lexical_fallback() {
        let p = QueryParams::default();
        let o = rank_lexical("the Chairs please", &cands(), &p);
        assert!(o.matched);
        assert_eq!(o.best().unwrap().id, 3);
        assert_eq!(o.space, EmbeddingSpace::Lexical);
        assert!(!rank_lexical("unicorn", &cands(), &p).matched);
        assert_eq!(words("Glass-Doors"), vec!["glass", "door"]);
    }

    #[test]
    fn places_match_only_instances_labelled_with_them() {
        // The toy encoder puts "kitchen" on the table axis: cosine 1 with the table, yet no match.
        let p = QueryParams { text_threshold: 0.5, ..QueryParams::default() };
        let o = query("the kitchen", EmbeddingSpace::Text, &Toy, &cands(), &p).unwrap();
        assert!(!o.matched && o.ranked.is_empty(), "{}", o.message);
        assert!(o.message.contains("names a place"), "{}", o.message);
        let o = rank("the corner of the room", &TABLE, EmbeddingSpace::Text, &cands(), &p).unwrap();
        assert!(!o.matched, "{}", o.message);
        assert!(
            !rank_lexical("the kitchen", &[Candidate { id: 1, label: "kitchen cabinet", embedding: None }], &p).matched
        );
        // Without the guard the similarity alone decides (and picks the table).
        let open = QueryParams { places_by_label_only: false, ..p.clone() };
        assert!(query("the kitchen", EmbeddingSpace::Text, &Toy, &cands(), &open).unwrap().matched);
        // An instance that really is the place still answers, by its embedding.
        let wall = [0.0f32, 0.0, 1.0, 0.0];
        let mut c = cands();
        c.push(Candidate { id: 11, label: "shower wall", embedding: Some(&wall) });
        let o = query("the walls", EmbeddingSpace::Text, &Toy, &c, &p).unwrap();
        assert!(o.matched, "{}", o.message);
        assert_eq!(o.ranked.iter().map(|r| r.id).collect::<Vec<_>>(), vec![11]);
        // Furniture named after a place is furniture: "floor lamp" is a lamp.
        assert!(query("the floor lamp", EmbeddingSpace::Text, &Toy, &c, &p).unwrap().ranked.len() > 1);
    }

    #[test]
    fn params_yaml_matches_defaults() {
        let text =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../../params/clip_query.yaml")).unwrap();
        let p = ClipQueryNodeParams::from_ros_yaml(&text, "clip_query").unwrap();
        assert_eq!(p, ClipQueryNodeParams::default());
        assert_eq!(p.space().unwrap(), None);
    }

    #[test]
    fn space_names_parse() {
        assert_eq!("clip".parse::<EmbeddingSpace>().unwrap(), EmbeddingSpace::Clip);
    }
}
