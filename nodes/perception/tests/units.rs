//! Model-free parts: params, NMS, depth masks, ground truth, overlay, summaries.

use std::collections::HashMap;
use std::path::Path;

use perception::detector::{iou, nms, RawBox};
use perception::segmenter::depth_box_mask;
use perception::text::TextEncoder;
use perception::{
    detections_from_instance_ids, draw_overlay, summarize, DetectorKind, FrameSummary, PerceptionParams, RoleTimings,
};

#[test]
fn params_file_parses_with_paper_thresholds() {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params/perception.yaml");
    let p = PerceptionParams::from_yaml_file(&path).unwrap();
    assert_eq!(p.detector, DetectorKind::Centernet);
    assert!((p.box_threshold - 0.40).abs() < 1e-6);
    assert!((p.text_threshold - 0.32).abs() < 1e-6);
    assert!(!p.embed_mask_crops);
    let model = p.resolve(&p.centernet.model_path).unwrap();
    assert!(model.ends_with("../shared/models/centernet/centernet_mobilenetv3_coco80.onnx"), "{}", model.display());
    assert!(p.resolve(&p.sam.encoder_path).is_none());
}

#[test]
fn nms_keeps_best_per_label() {
    let b = |x: f32, s: f32, l: &str| RawBox { bbox_px: [x, 0.0, x + 10.0, 10.0], score: s, label: l.into() };
    let kept =
        nms(vec![b(0.0, 0.5, "chair"), b(1.0, 0.9, "chair"), b(1.0, 0.8, "tv"), b(50.0, 0.3, "chair")], 0.5, false, 10);
    assert_eq!(kept.len(), 3);
    assert_eq!(kept[0].score, 0.9);
    let agnostic = nms(vec![b(0.0, 0.5, "chair"), b(1.0, 0.9, "chair"), b(1.0, 0.8, "tv")], 0.5, true, 10);
    assert_eq!(agnostic.len(), 1);
    assert!((iou([0.0, 0.0, 10.0, 10.0], [5.0, 0.0, 15.0, 10.0]) - 1.0 / 3.0).abs() < 1e-6);
}

#[test]
fn depth_band_trims_background() {
    let (w, h) = (20u32, 10u32);
    let mut depth = vec![3.0f32; (w * h) as usize];
    for y in 2..8 {
        for x in 5..12 {
            depth[y * w as usize + x] = 1.0;
        }
    }
    depth[3 * w as usize + 6] = 0.0; // hole
    let m = depth_box_mask([4.0, 1.0, 13.0, 9.0], w, h, Some(&depth), 0.3);
    assert_eq!(m.count(), 6 * 7 - 1);
    let plain = depth_box_mask([4.0, 1.0, 13.0, 9.0], w, h, None, 0.3);
    assert_eq!(plain.count(), 9 * 8);
}

struct FakeText;
impl TextEncoder for FakeText {
    fn embed(&self, texts: &[&str]) -> perception::Result<Vec<Vec<f32>>> {
        Ok(texts.iter().map(|t| vec![t.len() as f32, 1.0]).collect())
    }
    fn space(&self) -> &str {
        "fake"
    }
}

#[test]
fn ground_truth_detections() {
    let (w, h) = (8u32, 4u32);
    let mut ids = vec![0u32; 32];
    for x in 1..4 {
        ids[w as usize + x] = 7; // 3 px
    }
    ids[0] = 9; // 1 px: too small
    for y in 2..4 {
        for x in 4..8 {
            ids[y * w as usize + x] = 3; // 8 px
        }
    }
    let labels: HashMap<u32, String> =
        [(7, "Chair".to_string()), (3, "tv".to_string()), (9, "vase".to_string())].into();
    let dets = detections_from_instance_ids(&ids, w, h, &labels, 2, Some(&FakeText)).unwrap();
    assert_eq!(dets.len(), 2);
    assert_eq!(dets[0].gt_instance_id, Some(3));
    assert_eq!(dets[0].bbox_px, [4.0, 2.0, 8.0, 4.0]);
    assert_eq!(dets[0].mask.count(), 8);
    assert_eq!(dets[1].label, "chair");
    assert_eq!(dets[1].bbox_px, [1.0, 1.0, 4.0, 2.0]);
    assert_eq!(dets[1].score, 1.0);
    assert_eq!(dets[1].text.as_deref(), Some(&[5.0f32, 1.0][..]));
    assert!(detections_from_instance_ids(&ids[1..], w, h, &labels, 2, None).is_err());
}

#[test]
fn overlay_and_summary() {
    let (w, h) = (16u32, 12u32);
    let rgb = vec![100u8; (w * h * 3) as usize];
    let mut bits = vec![false; (w * h) as usize];
    bits[5 * w as usize + 5] = true;
    let det = perception::Detection {
        label: "chair".into(),
        score: 0.5,
        bbox_px: [2.0, 2.0, 10.0, 9.0],
        mask: perception::Mask { width: w, height: h, bits },
        clip: None,
        dino: None,
        text: None,
        gt_instance_id: None,
    };
    let img = draw_overlay(&rgb, w, h, std::slice::from_ref(&det));
    assert_eq!(img.dimensions(), (w, h));
    assert_ne!(img.get_pixel(5, 5).0, [100, 100, 100]);
    assert_ne!(img.get_pixel(2, 2).0, [100, 100, 100]);
    assert_eq!(img.get_pixel(15, 11).0, [100, 100, 100]);
    let s = summarize(std::slice::from_ref(&det));
    assert_eq!(s[0].mask_px, 1);
    let json = serde_json::to_string(&FrameSummary::new(3, &[det], RoleTimings::default())).unwrap();
    assert!(json.contains("\"label\":\"chair\"") && json.contains("\"mask_px\":1"), "{json}");
}

#[test]
fn bad_buffers_are_errors() {
    assert!(perception::preprocess::rgb_image(&[0u8; 10], 4, 4).is_err());
}
