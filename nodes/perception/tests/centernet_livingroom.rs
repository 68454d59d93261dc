//! The real CenterNet detector on the real living-room frames, through the whole pipeline
//! built from `params/perception.yaml` (CenterNet + depth-refined box masks + MiniLM).

mod common;

use std::path::{Path, PathBuf};

use perception::{Perceiver, PerceptionParams};

fn data_dir() -> PathBuf {
    let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/livingroom1");
    assert!(
        d.join("image").is_dir(),
        "test data folder {} is absent: this test needs ../shared/data/livingroom1 beside the repository",
        d.display()
    );
    d
}

fn load_depth_m(path: &Path) -> Option<Vec<f32>> {
    let img = image::open(path).ok()?.into_luma16();
    Some(img.pixels().map(|p| p.0[0] as f32 / 1000.0).collect())
}

#[test]
fn centernet_finds_chair_and_tv_in_livingroom1() {
    common::require_ort();
    common::require_minilm();
    let dir = data_dir();
    let params_path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../params/perception.yaml");
    let params = PerceptionParams::from_yaml_file(&params_path).expect("params");
    let perceiver = Perceiver::from_params(params).expect("pipeline from params/perception.yaml");
    let mut frames: Vec<PathBuf> = std::fs::read_dir(dir.join("image"))
        .expect("image dir")
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "jpg"))
        .collect();
    frames.sort();
    assert!(frames.len() > 100, "expected ~211 frames, found {}", frames.len());
    let frames: Vec<&PathBuf> = frames.iter().step_by(3).collect();
    let (mut with_chair, mut with_tv) = (0usize, 0usize);
    for f in &frames {
        let rgb = image::open(f).expect("jpg").into_rgb8();
        let (w, h) = rgb.dimensions();
        let depth = load_depth_m(&dir.join("depth").join(f.file_name().unwrap()).with_extension("png"));
        let dets = perceiver.perceive(rgb.as_raw(), w, h, depth.as_deref()).expect("perceive");
        for d in &dets {
            assert_eq!((d.mask.width, d.mask.height), (w, h));
            assert!(d.mask.count() > 0, "{}: empty mask for {}", f.display(), d.label);
            assert!(d.bbox_px[0] >= 0.0 && d.bbox_px[1] >= 0.0 && d.bbox_px[2] <= w as f32 && d.bbox_px[3] <= h as f32);
            // Mask pixels lie inside the box.
            for (i, on) in d.mask.bits.iter().enumerate() {
                if *on {
                    let (x, y) = ((i % w as usize) as f32, (i / w as usize) as f32);
                    assert!(
                        x + 1.0 >= d.bbox_px[0] && x <= d.bbox_px[2] && y + 1.0 >= d.bbox_px[1] && y <= d.bbox_px[3]
                    );
                }
            }
            let t = d.text.as_ref().expect("MiniLM label embedding");
            assert_eq!(t.len(), 384);
        }
        if dets.iter().any(|d| d.label == "chair") {
            with_chair += 1;
        }
        if dets.iter().any(|d| d.label == "tv") {
            with_tv += 1;
        }
    }
    let n = frames.len();
    eprintln!("chair in {with_chair}/{n} frames, tv in {with_tv}/{n}");
    assert!(with_chair * 2 > n, "chair in only {with_chair} of {n} frames");
    assert!(with_tv >= 2, "tv in only {with_tv} of {n} frames");
    assert!(with_tv * 2 < n, "tv in {with_tv} of {n} frames: it is on the wall in only some");
}
