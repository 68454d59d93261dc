//! Box-mode perception on a cluttered synthetic room (issue 15): the true 2D boxes and labels,
//! masks from depth inside each box as a detector without SAM makes them, then the real fusion.
//! Floors a little below what it measures; when the measurement moves up, move them up too.
//! What it measures is also the README's clutter figure.

mod common;
mod figures;

use common::*;
use serde_json::Value;

#[test]
fn box_mode_on_one_clutter_seed_keeps_its_instance_accuracy() {
    let cache = tempfile::tempdir().expect("tempdir");
    let out = o3dsim_ok(&[
        "eval",
        "--seeds",
        "101",
        "--layout",
        "clutter",
        "--perception",
        "box",
        "--cache",
        cache.path().to_str().expect("utf-8"),
        "--json",
    ]);
    let report: Value = serde_json::from_str(&out).unwrap_or_else(|e| panic!("eval JSON ({e}):\n{out}"));
    let acc = &report["instances"];
    let get = |k: &str| acc[k].as_f64().unwrap_or_else(|| panic!("instances.{k} in {acc}"));
    let (precision, recall, merged, split) = (get("precision"), get("recall"), get("merged_rate"), get("split_rate"));
    eprintln!(
        "clutter seed 101, box mode: precision {precision:.3} recall {recall:.3} merged {merged:.3} split {split:.3}"
    );
    // Measured (2026-12-17, component masks, params/map_builder.yaml): precision 0.759, recall
    // 0.700, merged 0.138, split 0.033; with the reprojection guard of association
    // (assoc_other_box_share_min 0.5): 0.793 / 0.733 / 0.103 / 0.033; later 0.818 / 0.867 /
    // 0.091 / 0.033. With the floor set aside and touching objects split between their boxes in
    // the mask step, leaked points trimmed (assoc_trim_vetoed_points) and fragments of one object
    // merged in refinement (merge_fragments_*) (2026-12-18): 0.871 / 0.867 / 0.097 / 0.033; on
    // the ten tuning seeds 101-105 and 111-115 together 0.903 / 0.931 / 0.063 / 0.010. With box
    // carving (box_carve_margin_frac, box_carve_shared_points) (2026-12-18): 0.935 / 0.933 /
    // 0.032 / 0.033; the ten tuning seeds 0.931 / 0.961 / 0.035 / 0.010. Floors a little below
    // (the targets are not met yet: 0.95 / 0.90 / 0.02 / 0.05).
    const PRECISION_FLOOR: f64 = 0.90;
    const RECALL_FLOOR: f64 = 0.90;
    const MERGED_CEILING: f64 = 0.07;
    const SPLIT_CEILING: f64 = 0.06;
    assert!(precision >= PRECISION_FLOOR, "precision fell to {precision:.3}");
    assert!(recall >= RECALL_FLOOR, "recall fell to {recall:.3}");
    assert!(merged <= MERGED_CEILING, "merged rose to {merged:.3}");
    assert!(split <= SPLIT_CEILING, "split rose to {split:.3}");
    // The floors hold; the README says what was measured.
    figures::check_all(&[
        ("clutter.precision", format!("{precision:.3}")),
        ("clutter.recall", format!("{recall:.3}")),
        ("clutter.merged", format!("{merged:.3}")),
        ("clutter.split", format!("{split:.3}")),
    ]);
}
