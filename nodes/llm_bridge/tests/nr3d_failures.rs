//! Development aid: print the Nr3D dev failures of the *tuned* rows only (the held-back rows,
//! [`llm_bridge::referit::is_held_back`], are never printed), grouped by kind.
//! Run: `cargo test -p llm_bridge --test nr3d_failures -- --ignored --nocapture`.

use llm_bridge::referit::{evaluate, is_held_back, load_cases, SceneSource};
use llm_bridge::{load_scene, AmbiguityPolicy, Resolver, RuleParser};
use std::collections::BTreeMap;
use std::path::PathBuf;

/// The failure kinds of issue 18, by the words the utterance uses (first kind that applies).
fn kind(utterance: &str) -> &'static str {
    let words = llm_bridge::parser::tokenize(utterance);
    let has = |ws: &[&str]| words.iter().any(|w| ws.contains(&w.as_str()));
    if has(&["not", "isnt", "arent", "without", "doesnt", "dont", "nt"]) {
        "negation"
    } else if has(&["facing", "looking", "face", "behind", "front", "back"]) {
        "view-facing"
    } else if has(&["left", "right", "leftmost", "rightmost"]) {
        "left-right"
    } else if has(&["door", "window", "entrance", "doorway"]) {
        "door-window"
    } else if has(&["two", "three", "four", "pair", "group", "set", "both", "middle", "center", "centre"]) {
        "counting-middle"
    } else if has(&[
        "white", "black", "brown", "red", "blue", "green", "grey", "gray", "yellow", "dark", "light", "wooden", "wood",
        "silver", "beige", "orange", "pink", "purple", "tan",
    ]) {
        "colour"
    } else if has(&[
        "big", "bigger", "biggest", "large", "larger", "largest", "small", "smaller", "smallest", "tall", "taller",
        "tallest", "short", "shorter", "long", "longer", "wide", "wider", "little",
    ]) {
        "size"
    } else if has(&["sit", "use", "used", "put", "sleep", "wash", "open"]) {
        "function"
    } else if has(&["closest", "nearest", "closer", "next", "near", "beside", "by", "farthest", "far", "furthest"]) {
        "closest-farthest"
    } else {
        "other"
    }
}

#[test]
#[ignore = "development aid: prints the tuned rows' failures"]
fn print_tuned_failures() {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/referit3d"));
    let cases = load_cases(&dir.join("nr3d_dev.csv")).expect("nr3d csv");
    let mut resolver = Resolver::with_policy(AmbiguityPolicy::BestGuess);
    if std::env::var("NR3D_CENTER").is_ok() {
        resolver.config.distance = llm_bridge::resolve::DistanceMeasure::Center;
    }
    if let Ok(a) = std::env::var("NR3D_SECTOR") {
        resolver.config.side_sector_half_angle_rad = a.parse().unwrap_or(1.0);
    }
    let (results, _) = evaluate(&cases, &SceneSource::Dir(dir.join("scenes")), &RuleParser::default(), &resolver);
    let mut by_kind: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
    let only = std::env::var("NR3D_KIND").ok();
    for (row, (case, result)) in cases.iter().zip(&results).enumerate() {
        if is_held_back(row) {
            continue;
        }
        let k = kind(&case.utterance);
        let e = by_kind.entry(k).or_default();
        e.1 += 1;
        if result.correct == Some(true) {
            e.0 += 1;
            println!("[ok] row {row}: {}", result.detail);
            continue;
        }
        if only.as_deref().is_some_and(|o| o != k) {
            continue;
        }
        let scene = load_scene(&dir.join("scenes").join(format!("{}.json", case.scan_id))).expect("scene");
        let label = |id: Option<u32>| {
            id.and_then(|id| scene.objects.iter().find(|o| o.id == id)).map(|o| o.label.clone()).unwrap_or_default()
        };
        let parsed = RuleParser::default().parse_reference_lenient(&case.utterance);
        println!(
            "[{k}] row {row} {}: {:?}\n   true #{:?} {} | got #{:?} {} ({:?}) {}\n   parse {:?}",
            case.scan_id,
            case.utterance,
            case.target_id,
            label(case.target_id),
            result.predicted_id,
            label(result.predicted_id),
            result.status,
            result.detail,
            parsed.map(|r| serde_json::to_string(&r).unwrap_or_default()),
        );
    }
    for (k, (c, n)) in &by_kind {
        println!("kind {k}: {c}/{n} correct");
    }
}

#[test]
#[ignore = "development aid: prints the Sr3D failures"]
fn print_sr3d_failures() {
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/referit3d"));
    let cases = load_cases(&dir.join("sr3d_dev.csv")).expect("sr3d csv");
    let resolver = Resolver::with_policy(AmbiguityPolicy::BestGuess);
    let (results, _) = evaluate(&cases, &SceneSource::Dir(dir.join("scenes")), &RuleParser::default(), &resolver);
    for (row, (case, result)) in cases.iter().zip(&results).enumerate() {
        if result.correct != Some(true) {
            println!(
                "[sr3d] row {row}: {:?} true #{:?} got #{:?} {}",
                case.utterance, case.target_id, result.predicted_id, result.detail
            );
        }
    }
}

#[test]
#[ignore = "development aid: grounds NR3D_ROW's utterance of the tuned rows"]
fn ground_one_row() {
    let Some(row) = std::env::var("NR3D_ROW").ok().and_then(|r| r.parse::<usize>().ok()) else { return };
    assert!(!is_held_back(row), "held-back rows are not looked at");
    let dir = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/referit3d"));
    let cases = load_cases(&dir.join("nr3d_dev.csv")).expect("nr3d csv");
    let case = &cases[row];
    let scene = load_scene(&dir.join("scenes").join(format!("{}.json", case.scan_id))).expect("scene");
    let resolver = Resolver::with_policy(AmbiguityPolicy::BestGuess);
    let viewer = llm_bridge::viewer_at_centroid(&scene.objects);
    let out = llm_bridge::referit::ground_with_colors(
        &case.utterance,
        &scene.objects,
        &scene.colors,
        &viewer,
        &RuleParser::default(),
        &resolver,
    );
    println!("{:?} -> {:?} (true {:?})", case.utterance, out, case.target_id);
    for o in &scene.objects {
        println!("  #{} {} {:?} {:?}", o.id, o.label, o.center, scene.colors.get(&o.id));
    }
}
