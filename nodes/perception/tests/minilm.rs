//! all-MiniLM-L6-v2 in candle against sentence-transformers-style reference embeddings.

mod common;

use o3dsim_msgs::vector::cosine;
use perception::text::{MiniLmEncoder, TextEncoder};

#[test]
fn minilm_matches_reference_and_ranks_sensibly() {
    let dir = common::require_minilm();
    let enc = MiniLmEncoder::open(&dir).expect("MiniLM");
    assert_eq!(enc.space(), "minilm");
    let p = common::models_dir().join("minilm_reference.json");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let sentences: Vec<String> = serde_json::from_value(r["sentences"].clone()).unwrap();
    let want: Vec<Vec<f32>> = serde_json::from_value(r["embeddings"].clone()).unwrap();
    let refs: Vec<&str> = sentences.iter().map(String::as_str).collect();
    let got = enc.embed(&refs).unwrap();
    assert_eq!(got.len(), want.len());
    for (g, w) in got.iter().zip(&want) {
        assert_eq!(g.len(), 384);
        let err = g.iter().zip(w).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(err <= 1e-4, "MiniLM max abs error {err}");
    }
    // One at a time equals batched (padding does not leak into the mean).
    let single = enc.embed(&[refs[0]]).unwrap();
    assert!(single[0].iter().zip(&got[0]).all(|(a, b)| (a - b).abs() < 1e-5));

    let e = enc.embed(&["a chair", "a seat", "a refrigerator"]).unwrap();
    let cos = |a: &[f32], b: &[f32]| cosine(a, b).expect("embeddings of one length");
    let (near, far) = (cos(&e[0], &e[1]), cos(&e[0], &e[2]));
    assert!(near > far, "cos(chair, seat) = {near} <= cos(chair, refrigerator) = {far}");
    assert!(enc.embed(&[]).unwrap().is_empty());
}
