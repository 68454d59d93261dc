//! `o3dsim map build --json` reports where each frame's time goes (issue 19): reading and
//! decoding, each perception role, fusion, and the rest, per frame and in total. Checked for
//! its accounting (the stages add up to the wall time), never for how fast they are.

mod common;

use common::*;
use serde_json::Value;

#[test]
fn map_build_json_reports_the_per_stage_frame_budget() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    let s = scene.to_str().expect("utf-8");
    o3dsim_ok(&["synth", "--seed", "7", "--frames", "12", "--width", "160", "--height", "120", "-o", s]);
    let bag = scene.join("scene.mcap");
    let map = dir.path().join("m.o3dsim");
    let out = o3dsim_ok(&["map", "build", bag.to_str().expect("utf-8"), "-o", map.to_str().expect("utf-8"), "--json"]);
    let v: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("map build --json ({e}):\n{out}"));
    assert_eq!(v["frames"], 12, "{out}");
    assert!(v["instances"].as_array().is_some_and(|a| !a.is_empty()), "{out}");
    let per_frame = v["stages_ms_per_frame"].as_object().expect("stages_ms_per_frame");
    let names: Vec<&str> = per_frame.keys().map(String::as_str).collect();
    for stage in ["read + decode", "perception", "fusion", "setup + other"] {
        assert!(names.contains(&stage), "no '{stage}' stage in {names:?}");
    }
    let ms: Vec<f64> = per_frame.values().map(|x| x.as_f64().expect("ms")).collect();
    assert!(ms.iter().all(|m| m.is_finite() && *m >= 0.0), "{per_frame:?}");
    // The workers' thread time per role. Ground-truth mode: no detector ran, the text role
    // (masks from ids + label embeddings) did, on one worker.
    let roles = v["perception_ms_per_frame"].as_object().expect("perception_ms_per_frame");
    for role in ["detector", "masks", "text", "other"] {
        assert!(roles.contains_key(role), "no '{role}' role in {roles:?}");
    }
    assert_eq!(roles["detector"], 0.0, "{out}");
    assert!(roles["text"].as_f64().unwrap_or(0.0) > 0.0, "{out}");
    assert_eq!(v["stages_ms_total"]["workers"], 1, "{out}");
    // The stages are the wall time, split.
    let total = &v["stages_ms_total"];
    let wall_ms = total["wall_ms"].as_f64().expect("wall_ms");
    let sum_ms: f64 = ms.iter().sum::<f64>() * 12.0;
    assert!((sum_ms - wall_ms).abs() <= 1e-6 * wall_ms.max(1.0) + 1e-3, "stages sum to {sum_ms} ms, wall {wall_ms} ms");
    assert!(total["fusion_ms"].as_f64().unwrap_or(0.0) > 0.0, "{out}");
    assert!(total["read_decode_ms"].as_f64().unwrap_or(0.0) > 0.0, "{out}");
}

#[test]
fn keyframes_skip_frames_whose_camera_barely_moved() {
    let dir = tempfile::tempdir().expect("tempdir");
    let scene = dir.path().join("scene");
    let s = scene.to_str().expect("utf-8");
    o3dsim_ok(&["synth", "--seed", "7", "--frames", "24", "--width", "160", "--height", "120", "-o", s]);
    let bag = scene.join("scene.mcap");
    let build = |params: &std::path::Path| -> Value {
        let map = dir.path().join("m.o3dsim");
        let out = o3dsim_ok(&[
            "map",
            "build",
            bag.to_str().expect("utf-8"),
            "-o",
            map.to_str().expect("utf-8"),
            "--params",
            params.to_str().expect("utf-8"),
            "--json",
        ]);
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("map build --json ({e}):\n{out}"))
    };
    let base = std::fs::read_to_string(repo_root().join("params/map_builder.yaml")).expect("params");
    let every = dir.path().join("every.yaml");
    std::fs::write(&every, &base).expect("write");
    let all = build(&every);
    assert_eq!((all["frames"].as_u64(), all["frames_skipped_not_keyframes"].as_u64()), (Some(24), Some(0)));
    // Keyframes 0.5 m / 30° apart: the orbit's small steps are skipped, the map keeps its objects.
    let sparse = dir.path().join("sparse.yaml");
    let text = base
        .replace("keyframe_min_translation_m: 0.0", "keyframe_min_translation_m: 0.5")
        .replace("keyframe_min_rotation_deg: 0.0", "keyframe_min_rotation_deg: 30.0");
    assert_ne!(text, base, "params/map_builder.yaml names the keyframe parameters");
    std::fs::write(&sparse, text).expect("write");
    let few = build(&sparse);
    let (fused, skipped) =
        (few["frames"].as_u64().unwrap_or(0), few["frames_skipped_not_keyframes"].as_u64().unwrap_or(0));
    assert_eq!(fused + skipped, 24, "{few}");
    assert!(skipped > 0 && fused >= 2, "{fused} fused, {skipped} skipped");
    let count = |v: &Value| v["instances"].as_array().map_or(0, Vec::len);
    println!(
        "keyframes 0.5 m / 30°: {fused} of 24 frames fused; {} instances vs {} from every frame",
        count(&few),
        count(&all)
    );
    let labels = |v: &Value| {
        let mut l: Vec<String> =
            v["instances"].as_array().map_or(Vec::new(), |a| a.iter().map(|i| i["label"].to_string()).collect());
        l.sort();
        l.dedup();
        l
    };
    assert_eq!(labels(&few), labels(&all), "the same kinds of objects mapped");
}
