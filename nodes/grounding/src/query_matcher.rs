//! Instance matching through the clip_query library: the label matcher first, then the text
//! query's embedding similarity against the map's instance embeddings, so a description no
//! label names ("the thing to sit on") can still match, with clip_query's absolute threshold
//! (a description that matches nothing stays unmatched: "no instance matches 'unicorn'").
//! Places and room parts ("the kitchen", "the corner of the room") never reach furniture this
//! way: clip_query's place rule compares them only with instances labelled so (a "wall"
//! instance answers "the wall"); see docs/grounding_calibration.md.

use std::collections::HashMap;

use clip_query::{Candidate, EmbeddingSpace, QueryParams, TextEmbedder};
use tracing::warn;

use crate::matcher::{LabelMatcher, Matcher};
use crate::scene::SceneObject;

/// Label matching plus clip_query ranking in one embedding space.
pub struct QueryMatcher {
    /// The deterministic label matcher (exact names, plurals, synonyms win).
    labels: LabelMatcher,
    /// The text encoder of `space` (MiniLM for `text`, the CLIP text tower for `clip`).
    embedder: Box<dyn TextEmbedder + Send + Sync>,
    /// Instance id → its embedding in `space`, copied from the map.
    embeddings: HashMap<u32, Vec<f32>>,
    /// The space the embeddings live in.
    space: EmbeddingSpace,
    /// Thresholds and prompt.
    params: QueryParams,
}

impl QueryMatcher {
    /// A matcher over `map`'s `space` embeddings.
    pub fn new(
        labels: LabelMatcher,
        embedder: Box<dyn TextEmbedder + Send + Sync>,
        map: &o3dsim_msgs::map::Map,
        space: EmbeddingSpace,
        params: QueryParams,
    ) -> QueryMatcher {
        let embeddings =
            map.instances.iter().filter_map(|i| i.embedding(space.name()).map(|e| (i.id, e.to_vec()))).collect();
        QueryMatcher { labels, embedder, embeddings, space, params }
    }

    /// An embedding match on the label matcher's scale: just above its threshold at the
    /// query threshold, below a label ending the phrase (0.9) at cosine 1, so labels decide
    /// whenever they match.
    fn embedding_score(&self, similarity: f32, threshold: f32) -> f32 {
        let t = self.labels.threshold;
        let span = (1.0 - threshold).max(1e-6);
        t + 0.05 + 0.3 * ((similarity - threshold) / span).clamp(0.0, 1.0)
    }
}

impl Matcher for QueryMatcher {
    fn scores(&self, description: &str, objects: &[SceneObject]) -> Vec<f32> {
        let mut scores = self.labels.scores(description, objects);
        if scores.iter().any(|s| *s >= self.labels.threshold) {
            return scores;
        }
        let candidates: Vec<Candidate<'_>> = objects
            .iter()
            .map(|o| Candidate { id: o.id, label: &o.label, embedding: self.embeddings.get(&o.id).map(Vec::as_slice) })
            .collect();
        match clip_query::query(description, self.space, self.embedder.as_ref(), &candidates, &self.params) {
            Ok(outcome) => {
                for r in outcome.ranked.iter().filter(|r| r.similarity >= outcome.threshold) {
                    if let Some(k) = objects.iter().position(|o| o.id == r.id) {
                        scores[k] = scores[k].max(self.embedding_score(r.similarity, outcome.threshold));
                    }
                }
            }
            Err(e) => warn!(description, "text query failed, labels only: {e}"),
        }
        scores
    }

    fn threshold(&self) -> f32 {
        self.labels.threshold
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clip_query::QueryError;

    /// A toy encoder: "seat"/"sit" near "chair", everything else orthogonal.
    struct Toy;
    impl TextEmbedder for Toy {
        fn embed_texts(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, QueryError> {
            Ok(texts
                .iter()
                .map(|t| {
                    if t.contains("chair") || t.contains("sit") {
                        vec![1.0, 0.1, 0.0]
                    } else if t.contains("sofa") {
                        vec![0.0, 1.0, 0.0]
                    } else {
                        vec![0.0, 0.0, 1.0]
                    }
                })
                .collect())
        }
    }

    fn object(id: u32, label: &str) -> SceneObject {
        SceneObject {
            id,
            label: label.into(),
            center: [0.0; 3],
            aabb_min: [0.0; 3],
            aabb_max: [1.0; 3],
            front_point: None,
            yaw_rad: None,
        }
    }

    fn matcher(objects: &[(u32, &str, Vec<f32>)]) -> QueryMatcher {
        let embeddings = objects.iter().map(|(id, _, e)| (*id, e.clone())).collect();
        QueryMatcher {
            labels: LabelMatcher::default(),
            embedder: Box::new(Toy),
            embeddings,
            space: EmbeddingSpace::Text,
            params: QueryParams::default(),
        }
    }

    #[test]
    fn labels_decide_then_embeddings_then_nothing() {
        let m = matcher(&[(1, "chair", vec![1.0, 0.0, 0.0]), (2, "sofa", vec![0.0, 1.0, 0.0])]);
        let objs = [object(1, "chair"), object(2, "sofa")];
        // A label match is the label matcher's answer, untouched.
        assert_eq!(m.scores("sofa", &objs), LabelMatcher::default().scores("sofa", &objs));
        // No label names "something to sit on": the embedding match picks the chair, above the threshold.
        let s = m.scores("something to sit on", &objs);
        assert!(s[0] >= m.threshold() && s[1] < m.threshold(), "{s:?}");
        // Nothing close: still no match (absolute threshold, no min-max normalisation).
        let s = m.scores("unicorn", &objs);
        assert!(s.iter().all(|v| *v < m.threshold()), "{s:?}");
    }
}
