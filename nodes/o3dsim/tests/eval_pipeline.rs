//! The headline figure has a test: `o3dsim eval` on the full pipeline (synthetic scenes of seeds 1
//! and 2: map build in ground-truth perception mode, command parsing, grounding, goal planning)
//! with floors a little below what it measures. When the measurement moves up, move the floors
//! up with it (the printed report says where they are). Both tests also check the README's
//! figures of what they measure (`tests/figures/mod.rs`).

mod common;
mod figures;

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
    // Measured (2026-12-17, session 6, after the resolution-scaled mask gate and the round-robot
    // floor plan): 85/85 successes, 85/85 selections, precision 1.000, recall 1.000 (before:
    // 74/85, 77/85, recall 0.944). Floors: two answers, or 0.02, below the measurement.
    assert_eq!(n, 85, "the query sets of seeds 1 and 2 changed");
    assert!(successes >= 83, "success fell to {successes}/{n}");
    assert!(selections >= 83, "selection fell to {selections}/{n}");
    assert!(precision >= 0.98, "instance precision fell to {precision:.3}");
    assert!(recall >= 0.98, "instance recall fell to {recall:.3}");
    // Per scene too: neither seed carries the other.
    for scene in report["scenes"].as_array().expect("scenes") {
        let rate = scene["overall"]["success_rate"].as_f64().expect("success_rate");
        assert!(rate >= 0.95, "{}: success {rate:.3}", scene["dir"]);
    }
    // The floors hold; the README says what was measured.
    figures::check_all(&[
        ("eval.seeds.queries", n.to_string()),
        ("eval.seeds.success", figures::rate(successes, n)),
        ("eval.seeds.selection", figures::rate(selections, n)),
        ("eval.seeds.precision", format!("{precision:.3}")),
        ("eval.seeds.recall", format!("{recall:.3}")),
    ]);
}

/// `o3dsim eval` with no scenes named: the demo room (seed 7, generated here in a temporary
/// folder), the figures the README quotes for it. Floors as for the seeds: two answers below
/// the measurement.
#[test]
fn demo_room_eval_is_what_the_readme_says() {
    let demo = tempfile::tempdir().expect("tempdir");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_o3dsim"))
        .args(["eval", "--json"])
        .env("O3DSIM_DEMO_DIR", demo.path())
        .current_dir(repo_root())
        .output()
        .expect("run o3dsim eval");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(out.status.success(), "o3dsim eval failed:\n{stdout}\n{}", String::from_utf8_lossy(&out.stderr));
    let report: Value = serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("eval JSON ({e}):\n{stdout}"));
    let count = |v: &Value, k: &str| v[k].as_u64().unwrap_or_else(|| panic!("{k} in {v}"));
    let overall = &report["overall"];
    let (n, successes, selections) = (count(overall, "n"), count(overall, "successes"), count(overall, "selections"));
    let totals = &report["instances"]["totals"];
    let precision = report["mean_precision"].as_f64().expect("mean_precision");
    let recall = report["mean_recall"].as_f64().expect("mean_recall");
    println!("eval demo: {successes}/{n} successes, {selections}/{n} selections, precision {precision:.3}, recall {recall:.3}, {totals}");
    // Measured (2026-12-17, session 6): 43/43 successes and selections, precision and recall
    // 1.000 (before: 36/43, 39/43, recall 0.944). Floors one answer below.
    assert_eq!(n, 43, "the demo room's query set changed");
    assert!(successes >= 42 && selections >= 42, "demo eval fell to {successes} / {selections} of {n}");
    assert!(precision >= 0.98 && recall >= 0.98, "demo instance precision {precision:.3}, recall {recall:.3}");
    // The floors hold; the README says what was measured.
    figures::check_all(&[
        ("eval.demo.queries", n.to_string()),
        ("eval.demo.success", figures::rate(successes, n)),
        ("eval.demo.selection", figures::rate(selections, n)),
        ("eval.demo.precision", format!("{precision:.3}")),
        ("eval.demo.recall", format!("{recall:.3}")),
        ("eval.demo.objects", count(totals, "truth_objects").to_string()),
        ("eval.demo.instances", count(totals, "map_instances").to_string()),
    ]);
}
