//! Places and room parts never match furniture (issue 18, "honest answers"): "the kitchen",
//! "the ceiling", "the room" are no instance of a furnished map, whatever the text model says.
//!
//! The first test needs no model (a toy encoder that puts "kitchen" on the cabinet); the others
//! run the real all-MiniLM-L6-v2 (`O3DSIM_MINILM_DIR`) through [`QueryMatcher`] — label matching
//! first, then clip_query's text query with its default threshold and place rule — over
//! clip_query's calibration set (`nodes/clip_query/tests/data/calibration.tsv`).

#![cfg(feature = "node")]

#[path = "../../clip_query/tests/common/calibration_set.rs"]
mod calibration_set;

use std::collections::BTreeMap;
use std::sync::Arc;

use calibration_set::{labels, rows, Split};
use clip_query::{EmbeddingSpace, Encoder, QueryError, QueryParams, TextEmbedder};
use llm_bridge::{LabelMatcher, Matcher, QueryMatcher, SceneObject};
use o3dsim_msgs::map::{Aabb3, Embedding, Map, MapInstance, Obb3};

/// A map with one instance per label (ids from 1), each with `embedding(label)` in the text
/// space, and the matching scene objects.
fn scene(labels: &[String], embed: &dyn Fn(&[&str]) -> Vec<Vec<f32>>) -> (Map, Vec<SceneObject>) {
    let texts: Vec<&str> = labels.iter().map(String::as_str).collect();
    let vectors = embed(&texts);
    let mut map = Map::default();
    let mut objects = Vec::new();
    for (k, (label, v)) in labels.iter().zip(vectors).enumerate() {
        let id = k as u32 + 1;
        let x_m = 1.5 * k as f32;
        let aabb = Aabb3 { min_m: [x_m, 0.0, 0.0], max_m: [x_m + 0.5, 0.5, 0.8] };
        map.instances.push(MapInstance {
            id,
            label: label.clone(),
            label_histogram: BTreeMap::from([(label.clone(), 3)]),
            num_detections: 3,
            points_m: Vec::new(),
            colors_rgb8: Vec::new(),
            centroid_m: aabb.center_m(),
            aabb,
            obb: Obb3::default(),
            embeddings: BTreeMap::from([(
                "text".to_string(),
                Embedding { model: "all-MiniLM-L6-v2".into(), vector: v },
            )]),
            sources: Vec::new(),
        });
        let c = aabb.center_m().map(f64::from);
        objects.push(SceneObject {
            id,
            label: label.clone(),
            center: c,
            aabb_min: aabb.min_m.map(f64::from),
            aabb_max: aabb.max_m.map(f64::from),
            front_point: None,
            yaw_rad: None,
        });
    }
    (map, objects)
}

/// The label of the best-scoring object when it reaches the matcher's threshold.
fn answer<'a>(m: &dyn Matcher, description: &str, objects: &'a [SceneObject]) -> Option<&'a str> {
    let s = m.scores(description, objects);
    let (k, best) = s.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1))?;
    (*best >= m.threshold()).then(|| objects[k].label.as_str())
}

/// Puts "kitchen", "room" and "ceiling" on the cabinet's axis, the way a text model might.
struct Toy;
impl TextEmbedder for Toy {
    fn embed_texts(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, QueryError> {
        Ok(texts
            .iter()
            .map(|t| {
                let t = t.to_lowercase();
                if ["cabinet", "kitchen", "room", "ceiling", "wall"].iter().any(|w| t.contains(w)) {
                    vec![1.0, 0.0, 0.0]
                } else if t.contains("sit") || t.contains("chair") {
                    vec![0.0, 1.0, 0.0]
                } else {
                    vec![0.0, 0.0, 1.0]
                }
            })
            .collect())
    }
}

#[test]
fn places_never_match_furniture_even_when_the_encoder_says_so() {
    let toy = |t: &[&str]| Toy.embed_texts(t).expect("toy");
    let furniture: Vec<String> = ["cabinet", "chair", "nightstand"].map(String::from).to_vec();
    let (map, objects) = scene(&furniture, &toy);
    let m =
        QueryMatcher::new(LabelMatcher::default(), Box::new(Toy), &map, EmbeddingSpace::Text, QueryParams::default());
    for place in [
        "the kitchen",
        "the room",
        "the ceiling",
        "the living room",
        "the corner of the room",
        "the kitchen area",
        "walls",
    ] {
        assert_eq!(answer(&m, place, &objects), None, "'{place}' matched furniture");
    }
    // Descriptions of things still go through the embeddings (and labels).
    assert_eq!(answer(&m, "something to sit on", &objects), Some("chair"));
    assert_eq!(answer(&m, "the kitchen cabinet", &objects), Some("cabinet"));
    // A map that really has a wall answers "the wall", by label and by the place rule's own path.
    let with_wall: Vec<String> = ["cabinet", "chair", "wall"].map(String::from).to_vec();
    let (map, objects) = scene(&with_wall, &toy);
    let m =
        QueryMatcher::new(LabelMatcher::default(), Box::new(Toy), &map, EmbeddingSpace::Text, QueryParams::default());
    assert_eq!(answer(&m, "the wall", &objects), Some("wall"));
    assert_eq!(answer(&m, "the walls", &objects), Some("wall"));
    assert_eq!(answer(&m, "the kitchen", &objects), None);
}

fn minilm() -> Arc<perception::text::MiniLmEncoder> {
    let dir = perception::text::default_minilm_dir();
    let e = perception::text::MiniLmEncoder::open(&dir).unwrap_or_else(|e| {
        panic!(
            "MiniLM not usable in {} ({e}): run `bash scripts/fetch_minilm.sh` or set O3DSIM_MINILM_DIR",
            dir.display()
        )
    });
    Arc::new(e)
}

/// A label set as a map with real MiniLM label embeddings, and its matcher.
fn minilm_scene(model: &Arc<perception::text::MiniLmEncoder>, set: &str) -> (QueryMatcher, Vec<SceneObject>) {
    let enc = Encoder(Box::new(model.clone()));
    let embed = |t: &[&str]| enc.embed_texts(t).expect("MiniLM");
    let (map, objects) = scene(&labels(set), &embed);
    let m = QueryMatcher::new(
        LabelMatcher::default(),
        Box::new(Encoder(Box::new(model.clone()))),
        &map,
        EmbeddingSpace::Text,
        QueryParams::default(),
    );
    (m, objects)
}

#[test]
fn minilm_issue_examples_are_no_match() {
    let model = minilm();
    let (m, objects) = minilm_scene(&model, "synth");
    // The measured failures of issue 18: cabinet at 0.563, nightstand for the ceiling and the room.
    for place in [
        "the kitchen",
        "the ceiling",
        "the room",
        "the floor",
        "the wall",
        "the bathroom",
        "the hallway",
        "the corridor",
        "the bedroom",
        "the living room",
        "the corner",
    ] {
        assert_eq!(answer(&m, place, &objects), None, "'{place}' matched furniture of the synthetic scene");
    }
    for (d, want) in [
        ("the couch", "sofa"),
        ("something to sit on", "chair"),
        ("the television", "tv"),
        ("the floor lamp", "lamp"),
        ("the kitchen cabinet", "cabinet"),
    ] {
        assert_eq!(answer(&m, d, &objects), Some(want), "'{d}'");
    }
    // ScanNet scenes do have walls, floors and ceilings: those instances answer.
    let (m, objects) = minilm_scene(&model, "referit");
    for (d, want) in [
        ("the wall", Some("wall")),
        ("the floor", Some("floor")),
        ("the ceiling", Some("ceiling")),
        ("the kitchen", None),
        ("the room", None),
    ] {
        assert_eq!(answer(&m, d, &objects), want, "'{d}' among the ReferIt3D labels");
    }
}

#[test]
fn minilm_calibration_set_through_the_bridge() {
    let model = minilm();
    let rows = rows();
    let mut matchers: BTreeMap<String, (QueryMatcher, Vec<SceneObject>)> = BTreeMap::new();
    // (wrong, total) per split for place negatives, all negatives, positives.
    let mut tally: BTreeMap<Split, [(usize, usize); 3]> = BTreeMap::new();
    let mut place_wrong = Vec::new();
    for row in &rows {
        if !matchers.contains_key(&row.label_set) {
            matchers.insert(row.label_set.clone(), minilm_scene(&model, &row.label_set));
        }
        let (m, objects) = &matchers[&row.label_set];
        let pick = answer(m, &row.phrase, objects);
        let bad = match pick {
            None => !row.is_negative(),
            Some(l) => !row.expected.iter().any(|e| e == l),
        };
        let t = tally.entry(row.split).or_default();
        let slots: &[usize] = match (row.is_negative(), row.kind.as_str()) {
            (true, "place") => &[0, 1],
            (true, _) => &[1],
            (false, _) => &[2],
        };
        for &s in slots {
            t[s].0 += bad as usize;
            t[s].1 += 1;
        }
        if bad {
            println!(
                "  {:?} {} {} '{}' -> {}",
                row.split,
                row.label_set,
                row.kind,
                row.phrase,
                pick.unwrap_or("no match")
            );
            if row.kind == "place" {
                place_wrong.push(row.phrase.clone());
            }
        }
    }
    let pct = |v: (usize, usize)| if v.1 == 0 { 0.0 } else { 100.0 * v.0 as f64 / v.1 as f64 };
    for (split, t) in &tally {
        println!(
            "bridge (labels, then MiniLM at {:.2} with the place rule), {split:?}: place FM {}/{}, negatives FM {:.1}%, positives missed {:.1}%",
            QueryParams::default().text_threshold,
            t[0].0,
            t[0].1,
            pct(t[1]),
            pct(t[2])
        );
        assert!(pct(t[1]) <= 8.0, "{split:?}: false-match rate on negatives {:.1}% > 8%", pct(t[1]));
        assert!(pct(t[2]) <= 22.0, "{split:?}: miss rate on positives {:.1}% > 22%", pct(t[2]));
    }
    assert!(place_wrong.is_empty(), "places answered wrongly: {place_wrong:?}");
}
