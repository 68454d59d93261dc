//! Per-role timing of the perception pipeline at 640x480 over livingroom1 frames, with the
//! configuration of `params/perception.yaml` (CenterNet, depth-refined box masks, MiniLM).
//!
//! `cargo bench -p perception --bench perception` (env `O3DSIM_BENCH_FRAMES`, default 40;
//! `O3DSIM_BENCH_PARAMS`: another parameter file, to compare thread settings side by side).

use std::path::{Path, PathBuf};
use std::time::Instant;

use perception::{Perceiver, PerceptionParams, RoleTimings};

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let data = root.join("../shared/data/livingroom1");
    if !data.join("image").is_dir() {
        eprintln!("bench needs {} (absent)", data.display());
        std::process::exit(1);
    }
    let n: usize = std::env::var("O3DSIM_BENCH_FRAMES").ok().and_then(|v| v.parse().ok()).unwrap_or(40);
    let params = match PerceptionParams::from_yaml_file(
        &std::env::var_os("O3DSIM_BENCH_PARAMS").map_or_else(|| root.join("params/perception.yaml"), PathBuf::from),
    ) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    let t0 = Instant::now();
    let perceiver = match Perceiver::from_params(params) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(1);
        }
    };
    println!("load all roles: {:.0} ms", t0.elapsed().as_secs_f64() * 1000.0);
    let mut frames: Vec<PathBuf> = std::fs::read_dir(data.join("image"))
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    frames.sort();
    let step = (frames.len() / n.max(1)).max(1);
    let frames: Vec<PathBuf> = frames.into_iter().step_by(step).take(n).collect();
    let mut loaded = Vec::new();
    for f in &frames {
        let rgb = match image::open(f) {
            Ok(i) => i.into_rgb8(),
            Err(e) => {
                eprintln!("{}: {e}", f.display());
                std::process::exit(1);
            }
        };
        let depth_path = data.join("depth").join(f.file_name().unwrap_or_default()).with_extension("png");
        let depth: Option<Vec<f32>> =
            image::open(depth_path).ok().map(|d| d.into_luma16().pixels().map(|p| p.0[0] as f32 / 1000.0).collect());
        loaded.push((rgb, depth));
    }
    // Warm-up.
    if let Some((rgb, depth)) = loaded.first() {
        let _ = perceiver.perceive(rgb.as_raw(), rgb.width(), rgb.height(), depth.as_deref());
    }
    let mut sum = RoleTimings::default();
    let mut dets_total = 0usize;
    for (rgb, depth) in &loaded {
        match perceiver.perceive_timed(rgb.as_raw(), rgb.width(), rgb.height(), depth.as_deref()) {
            Ok((dets, t)) => {
                dets_total += dets.len();
                sum += t;
            }
            Err(e) => {
                eprintln!("perceive: {e}");
                std::process::exit(1);
            }
        }
    }
    let k = loaded.len().max(1) as f64;
    let (w, h) = loaded.first().map(|(i, _)| i.dimensions()).unwrap_or((0, 0));
    println!("frames: {} at {w}x{h}, detections/frame: {:.2}", loaded.len(), dets_total as f64 / k);
    println!("tagger      {:8.2} ms/frame (off unless configured)", sum.tagger_ms / k);
    println!("detector    {:8.2} ms/frame (CenterNet incl. resize + NMS)", sum.detector_ms / k);
    println!("segmenter   {:8.2} ms/frame (depth-refined box masks; SAM off)", sum.segmenter_ms / k);
    println!("clip_image  {:8.2} ms/frame (off unless configured)", sum.clip_image_ms / k);
    println!("dinov2      {:8.2} ms/frame (off unless configured)", sum.dinov2_ms / k);
    println!("text        {:8.2} ms/frame (MiniLM, label cache)", sum.text_ms / k);
    println!("total       {:8.2} ms/frame", sum.total_ms / k);

    // CenterNet input (512x512 NHWC f32), the former way (triangle resize to an RgbImage, then a
    // per-pixel copy) against the direct one-pass resize into the tensor, same frames back to back.
    let side = 512usize;
    let reps = loaded.len().max(1);
    let t0 = Instant::now();
    for (rgb, _) in &loaded {
        let resized = image::imageops::resize(rgb, side as u32, side as u32, image::imageops::FilterType::Triangle);
        let mut input = ndarray::Array4::<f32>::zeros((1, side, side, 3));
        for (x, y, p) in resized.enumerate_pixels() {
            for c in 0..3 {
                input[[0, y as usize, x as usize, c]] = f32::from(p.0[c]);
            }
        }
        std::hint::black_box(&input);
    }
    let before = t0.elapsed().as_secs_f64() * 1000.0 / reps as f64;
    let t0 = Instant::now();
    for (rgb, _) in &loaded {
        let mut input = vec![0f32; side * side * 3];
        let _ = perception::preprocess::resize_rgb8_to_hwc_f32(
            rgb.as_raw(),
            rgb.width() as usize,
            rgb.height() as usize,
            side,
            side,
            &mut input,
        );
        std::hint::black_box(&input);
    }
    let after = t0.elapsed().as_secs_f64() * 1000.0 / reps as f64;
    println!(
        "centernet input {before:8.2} ms/frame via RgbImage, {after:8.2} ms/frame direct (x{:.2})",
        before / after
    );

    // MiniLM uncached: one short query at a time, and a batch of 8.
    if let Some(enc) = perceiver.text_encoder() {
        let queries = [
            "a chair",
            "the television on the wall",
            "a vase on a low cabinet",
            "a sofa",
            "curtains",
            "a window",
            "a lamp",
            "a table",
        ];
        let reps = 20;
        let t0 = Instant::now();
        for i in 0..reps {
            let _ = enc.embed(&[queries[i % queries.len()]]);
        }
        println!("{} text   {:8.2} ms/query (single)", enc.space(), t0.elapsed().as_secs_f64() * 1000.0 / reps as f64);
        let t0 = Instant::now();
        for _ in 0..5 {
            let _ = enc.embed(&queries);
        }
        println!("{} text   {:8.2} ms/batch of 8", enc.space(), t0.elapsed().as_secs_f64() * 1000.0 / 5.0);
    }
}
