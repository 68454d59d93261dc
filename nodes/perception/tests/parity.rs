//! Parity of every ONNX role against reference outputs of tiny randomly initialised models
//! exported by `scripts/export_tiny_models.py` (relative error <= 1e-4).

mod common;

use common::*;
use ndarray::Array2;
use perception::detector::{gdino_text_masks, GroundingDino};
use perception::embed::{ClipImageEmbedder, Dinov2Embedder};
use perception::segmenter::SamSegmenter;
use perception::tagger::{filter_tags, RamTagger};
use perception::text::{ClipTextEncoder, ClipTokenizer, TextEncoder};

const TOL: f32 = 1e-4;

#[test]
fn clip_vision_matches_reference() {
    require_ort();
    let r = read_ref("tiny_clip_vision");
    let (shape, want) = read_output(&r, "image_embeds");
    let model = ClipImageEmbedder::open(&models_dir().join("tiny_clip_vision.onnx"), 224, 224, 1).unwrap();
    let got: Vec<f32> = model.embed_tensor(pattern4([2, 3, 32, 32])).unwrap().concat();
    let err = rel_err(&got, &normalise_rows(&want, shape[1]));
    assert!(err <= TOL, "CLIP vision relative error {err}");
}

#[test]
fn clip_vision_embeds_real_crops() {
    require_ort();
    let model = ClipImageEmbedder::open(&models_dir().join("tiny_clip_vision.onnx"), 224, 224, 1).unwrap();
    let crop = image::RgbImage::from_fn(50, 30, |x, y| image::Rgb([x as u8 * 5, y as u8 * 8, 100]));
    let e = perception::embed::ImageEmbedder::embed_crops(&model, &[crop.clone(), crop]).unwrap();
    assert_eq!(e.len(), 2);
    let n: f32 = e[0].iter().map(|x| x * x).sum::<f32>().sqrt();
    assert!((n - 1.0).abs() < 1e-5);
    assert_eq!(model.prepare(&[image::RgbImage::new(50, 30)]).shape(), &[1, 3, 32, 32]);
}

#[test]
fn clip_text_matches_reference() {
    require_ort();
    let r = read_ref("tiny_clip_text");
    let (_, want) = read_output(&r, "text_embeds_normalised");
    let sentences: Vec<String> =
        r["inputs"]["sentences"].as_array().unwrap().iter().map(|s| s.as_str().unwrap().to_string()).collect();
    let ref_ids: Vec<Vec<i64>> = serde_json::from_value(r["inputs"]["input_ids"].clone()).unwrap();
    let tok = ClipTokenizer::new();
    for (s, ids) in sentences.iter().zip(&ref_ids) {
        assert_eq!(&tok.encode_padded(s, 77).0, ids, "ids of {s:?}");
    }
    let model = ClipTextEncoder::open(&models_dir().join("tiny_clip_text.onnx"), 77, 1).unwrap();
    let refs: Vec<&str> = sentences.iter().map(String::as_str).collect();
    let got = model.embed(&refs).unwrap().concat();
    let err = rel_err(&got, &want);
    assert!(err <= TOL, "CLIP text relative error {err}");
    assert_eq!(model.space(), "clip");
}

#[test]
fn clip_tokenizer_matches_transformers() {
    let p = models_dir().join("clip_tokenizer_reference.json");
    let r: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
    let strings = r["strings"].as_array().unwrap();
    let ids = r["ids"].as_array().unwrap();
    let tok = ClipTokenizer::new();
    let mut failures = Vec::new();
    for (s, want) in strings.iter().zip(ids) {
        let s = s.as_str().unwrap();
        let want: Vec<u32> = serde_json::from_value(want.clone()).unwrap();
        let got = tok.encode(s);
        if got != want {
            failures.push(format!("{s:?}: got {got:?}, want {want:?}"));
        }
    }
    assert!(failures.is_empty(), "CLIP BPE mismatches:\n{}", failures.join("\n"));
}

#[test]
fn dinov2_matches_reference() {
    require_ort();
    let r = read_ref("tiny_dinov2");
    let (shape, pooled) = read_output(&r, "pooler_output");
    let (hshape, hidden) = read_output(&r, "last_hidden_state");
    let model = Dinov2Embedder::open(&models_dir().join("tiny_dinov2.onnx"), 256, 224, 1).unwrap();
    let got = model.embed_tensor(pattern4([1, 3, 32, 32])).unwrap().concat();
    let err = rel_err(&got, &normalise_rows(&pooled, shape[1]));
    assert!(err <= TOL, "DINOv2 relative error {err}");
    // The CLS row of last_hidden_state is the same vector.
    let cls = &hidden[..hshape[2]];
    assert!(rel_err(&got, &normalise_rows(cls, hshape[2])) <= TOL);
}

#[test]
fn sam_encoder_and_decoder_match_reference() {
    require_ort();
    let sam = SamSegmenter::open(
        &models_dir().join("tiny_sam_encoder.onnx"),
        &models_dir().join("tiny_sam_decoder.onnx"),
        1024,
        1,
    )
    .unwrap();
    assert_eq!(sam.input_size_px(), 256);
    let r = read_ref("tiny_sam_encoder");
    let (eshape, want) = read_output(&r, "image_embeddings");
    let emb = sam.encode_tensor(pattern4([1, 3, 256, 256])).unwrap();
    assert_eq!(emb.shape(), eshape.as_slice());
    let err = rel_err(emb.as_slice().unwrap(), &want);
    assert!(err <= TOL, "SAM encoder relative error {err}");

    let r = read_ref("tiny_sam_decoder");
    let (_, masks) = read_output(&r, "masks");
    let emb_ref = ndarray::ArrayD::from_shape_vec(eshape, want).unwrap();
    let logits = sam.decode_box(&emb_ref, [10.0, 12.0, 50.0, 40.0], 80, 60).unwrap();
    assert_eq!(logits.shape(), &[60, 80]);
    let err = rel_err(logits.as_slice().unwrap(), &masks);
    assert!(err <= TOL, "SAM decoder relative error {err}");

    // Whole role on an image: one full-size mask per box.
    let img = image::RgbImage::from_fn(80, 60, |x, y| image::Rgb([x as u8 * 3, y as u8 * 4, 50]));
    let out =
        perception::segmenter::Segmenter::segment(&sam, &img, &[[10.0, 12.0, 50.0, 40.0], [0.0, 0.0, 80.0, 60.0]])
            .unwrap();
    assert_eq!(out.len(), 2);
    assert!(out.iter().all(|m| m.width == 80 && m.height == 60 && m.bits.len() == 4800));
}

#[test]
fn ram_tagger_matches_reference_and_filters() {
    require_ort();
    let r = read_ref("tiny_ram");
    let (_, want) = read_output(&r, "tag_logits");
    let tagger =
        RamTagger::open(&models_dir().join("tiny_ram.onnx"), &models_dir().join("tiny_ram_tags.txt"), 384, 0.0, 1)
            .unwrap();
    let got = tagger.logits(pattern4([1, 3, 64, 64])).unwrap();
    let err = rel_err(&got, &want);
    assert!(err <= TOL, "tagger relative error {err}");
    // Threshold 0 keeps every tag; the filter then drops wall/floor/ceiling/office and adds classes.
    let tags: Vec<String> = tagger.tags_from_logits(&got).into_iter().map(|(t, _)| t).collect();
    assert_eq!(tags.len(), 8);
    let kept = filter_tags(&tags, &["lamp".to_string()], &["vase".to_string(), "Chair".to_string()]);
    for gone in ["wall", "floor", "ceiling", "office", "lamp"] {
        assert!(!kept.contains(&gone.to_string()), "{gone} kept: {kept:?}");
    }
    for present in ["chair", "television", "sofa", "vase"] {
        assert!(kept.contains(&present.to_string()), "{present} missing: {kept:?}");
    }
    assert_eq!(kept.iter().filter(|t| *t == "chair").count(), 1);
}

#[test]
fn grounding_dino_matches_reference() {
    require_ort();
    let minilm = require_minilm();
    let r = read_ref("tiny_grounding_dino");
    let gd = GroundingDino::open(
        &models_dir().join("tiny_grounding_dino.onnx"),
        &minilm.join("tokenizer.json"),
        (800, 1200),
        256,
        0.4,
        0.32,
        1,
    )
    .unwrap();
    // Our prompt tokenisation gives the ids the export used.
    let prompt = gd.tokenize_prompt(&["chair".to_string(), "TV".to_string()]).unwrap();
    let ref_ids: Vec<Vec<i64>> = serde_json::from_value(r["inputs"]["input_ids"].clone()).unwrap();
    assert_eq!(prompt.input_ids, ref_ids[0]);
    assert_eq!(prompt.spans.iter().map(|s| s.0.as_str()).collect::<Vec<_>>(), ["chair", "tv"]);
    // Masks and position ids computed outside the graph equal GroundingDINO's.
    let (mask, pos) = gdino_text_masks(&prompt.input_ids);
    let ref_pos: Vec<Vec<i64>> = serde_json::from_value(r["inputs"]["position_ids"].clone()).unwrap();
    let ref_mask: Vec<Vec<Vec<i64>>> = serde_json::from_value(r["inputs"]["text_token_mask"].clone()).unwrap();
    assert_eq!(pos, ref_pos[0]);
    let l = pos.len();
    let want_mask = Array2::from_shape_fn((l, l), |(i, j)| ref_mask[0][i][j] != 0);
    assert_eq!(mask, want_mask);
    // Graph outputs.
    let (lshape, logits) = read_output(&r, "logits");
    let (_, boxes) = read_output(&r, "boxes");
    let (got_logits, got_boxes) = gd.run_raw(pattern4([1, 3, 64, 64]), &prompt).unwrap();
    let q = lshape[1];
    let want_logits: Vec<f32> = (0..q).flat_map(|i| logits[i * lshape[2]..i * lshape[2] + l].to_vec()).collect();
    let err = rel_err(got_logits.as_slice().unwrap(), &want_logits);
    assert!(err <= TOL, "Grounding DINO logits relative error {err}");
    let err = rel_err(got_boxes.as_slice().unwrap(), &boxes);
    assert!(err <= TOL, "Grounding DINO boxes relative error {err}");
    // Phrase extraction from token spans.
    let mut scores = vec![0.0f32; l];
    scores[1] = 0.9; // "chair"
    assert_eq!(gd.phrase_for(&prompt, &scores), "chair");
    let mut scores = vec![0.0f32; l];
    scores[3] = 0.2; // below the text threshold: best token's phrase
    assert_eq!(gd.phrase_for(&prompt, &scores), "tv");
    // Whole role on an image runs and returns boxes inside it.
    let img = image::RgbImage::from_fn(120, 90, |x, y| image::Rgb([x as u8, y as u8, 128]));
    let dets = perception::detector::Detector::detect(&gd, &img, &["chair".into(), "tv".into()]).unwrap();
    for d in dets {
        assert!(d.bbox_px[0] >= 0.0 && d.bbox_px[2] <= 120.0 && d.bbox_px[3] <= 90.0);
        assert!(
            d.label == "chair" || d.label == "tv" || d.label.contains("chair") || d.label.contains("tv"),
            "{}",
            d.label
        );
    }
}

#[test]
fn wrong_model_for_role_is_a_clear_error() {
    require_ort();
    // A SAM decoder is not a CLIP image tower.
    let err = ClipImageEmbedder::open(&models_dir().join("tiny_sam_decoder.onnx"), 224, 224, 1).unwrap_err();
    let msg = err.to_string();
    assert!(msg.contains("pixel_values") && msg.contains("tiny_sam_decoder.onnx"), "{msg}");
    // A missing file names its path.
    let err = ClipImageEmbedder::open(&models_dir().join("nope.onnx"), 224, 224, 1).unwrap_err();
    assert!(matches!(err, perception::PerceptionError::ModelMissing { .. }), "{err}");
    assert!(err.to_string().contains("nope.onnx"));
}
