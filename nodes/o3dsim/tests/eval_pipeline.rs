//! The headline figure has a test: `o3dsim eval` on the full pipeline (synthetic scenes of seeds 1
//! and 2: map build in ground-truth perception mode, command parsing, grounding, goal planning)
//! with floors a little below what it measures. When the measurement moves up, move the floors
//! up with it (the printed report says where they are).

mod common;

use common::*;
use serde_json::Value;

#[test]
fn full_pipeline_on_two_seeds_stays_at_its_measured_success() {
    let cache = tempfile::tempdir().expect("tempdir");
    let out = o3dsim_ok(&["eval", "--seeds", "1,2", "--cache", cache.path().to_str().expect("utf-8"), "--json"]);
    let report: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("eval JSON ({e}):\n{out}"));
    let overall = &report["overall"];
    let n = overall["n"].as_u64().expect("n");
    let successes = overall["successes"].as_u64().expect("successes");
    let selections = overall["selections"].as_u64().expect("selections");
    let precision = report["mean_precision"].as_f64().expect("mean_precision");
    let recall = report["mean_recall"].as_f64().expect("mean_recall");
    println!(
        "eval seeds 1,2: {successes}/{n} successes, {selections}/{n} selections, instance precision {precision:.3}, \
         recall {recall:.3}"
    );
    // Measured (2026-12-17): 72/85 successes (0.847), 75/85 selections (0.882), precision 1.000,
    // recall 0.944. Floors: two answers, or 0.02, below.
    assert_eq!(n, 85, "the query sets of seeds 1 and 2 changed");
    assert!(successes >= 70, "success fell to {successes}/{n}");
    assert!(selections >= 73, "selection fell to {selections}/{n}");
    assert!(precision >= 0.98, "instance precision fell to {precision:.3}");
    assert!(recall >= 0.92, "instance recall fell to {recall:.3}");
    // Per scene too: neither seed carries the other.
    for scene in report["scenes"].as_array().expect("scenes") {
        let rate = scene["overall"]["success_rate"].as_f64().expect("success_rate");
        assert!(rate >= 0.78, "{}: success {rate:.3}", scene["dir"]);
    }
}
