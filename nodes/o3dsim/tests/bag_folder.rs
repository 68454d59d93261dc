//! rosbag2 bag folders (`metadata.yaml` + split `.mcap` files) read as one bag by `bag info` and
//! `map build`, and their errors (missing file, non-mcap storage).

mod common;

use std::path::Path;

use common::{o3dsim_err, o3dsim_ok, python};
use serde_json::Value;

fn utf8(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

/// A 12-frame synthetic scene: the single file, and a folder of it split into `parts` files.
fn scene(dir: &Path, parts: usize, extra: &[&str]) -> (std::path::PathBuf, std::path::PathBuf) {
    let scene = dir.join("scene");
    if !scene.join("scene.mcap").exists() {
        o3dsim_ok(&["synth", "--seed", "7", "--frames", "12", "--width", "160", "--height", "120", "-o", utf8(&scene)]);
    }
    let bag = scene.join("scene.mcap");
    let folder = dir.join(format!("split{parts}{}", extra.join("")));
    let n = parts.to_string();
    let out = python("split_bag.py", &[&[utf8(&bag), utf8(&folder), "--parts", &n][..], extra].concat());
    let v: Value = serde_json::from_str(&out).expect("split_bag.py JSON");
    let per_file = v["per_file"].as_array().expect("per_file");
    assert_eq!(per_file.len(), parts, "{out}");
    assert!(per_file.iter().all(|c| c.as_u64().unwrap_or(0) > 0), "every file holds messages: {out}");
    (bag, folder)
}

fn topic_counts(info: &Value) -> Vec<(String, String, u64)> {
    info["topics"]
        .as_array()
        .expect("topics")
        .iter()
        .map(|t| {
            (
                t["name"].as_str().unwrap_or("").to_owned(),
                t["type"].as_str().unwrap_or("").to_owned(),
                t["count"].as_u64().unwrap_or(0),
            )
        })
        .collect()
}

fn labels(build: &Value) -> Vec<String> {
    let mut l: Vec<String> =
        build["instances"].as_array().expect("instances").iter().map(|i| i["label"].to_string()).collect();
    l.sort();
    l
}

#[test]
fn a_split_bag_folder_reads_as_the_single_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (bag, folder) = scene(dir.path(), 3, &[]);
    let single: Value = serde_json::from_str(&o3dsim_ok(&["bag", "info", utf8(&bag), "--json"])).expect("info JSON");
    let split: Value = serde_json::from_str(&o3dsim_ok(&["bag", "info", utf8(&folder), "--json"])).expect("info JSON");
    assert_eq!(topic_counts(&split), topic_counts(&single));
    assert!(!topic_counts(&single).is_empty());
    for k in ["message_count", "start_ns", "end_ns"] {
        assert_eq!(split[k], single[k], "{k}");
    }
    // The text form names the folder too.
    assert!(o3dsim_ok(&["bag", "info", utf8(&folder)]).contains("Topic information"));

    let build = |input: &Path, out: &str| -> Value {
        let map = dir.path().join(out);
        let text = o3dsim_ok(&["map", "build", utf8(input), "-o", utf8(&map), "--json"]);
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("map build --json ({e}):\n{text}"))
    };
    let one = build(&bag, "one.o3dsim");
    let many = build(&folder, "many.o3dsim");
    assert_eq!(many["frames"], one["frames"]);
    assert_eq!(one["frames"], 12);
    assert!(!labels(&one).is_empty());
    assert_eq!(labels(&many), labels(&one), "same instances (labels and counts)");

    // Files that overlap in time are merged by log time: the same map again.
    let (_, mixed) = scene(dir.path(), 2, &["--interleave"]);
    let mixed_info: Value =
        serde_json::from_str(&o3dsim_ok(&["bag", "info", utf8(&mixed), "--json"])).expect("info JSON");
    assert_eq!(topic_counts(&mixed_info), topic_counts(&single));
    let interleaved = build(&mixed, "mixed.o3dsim");
    assert_eq!(interleaved["frames"], one["frames"]);
    assert_eq!(labels(&interleaved), labels(&one), "overlapping files: same instances");

    // Without metadata.yaml, the .mcap files are read in name order.
    std::fs::remove_file(folder.join("metadata.yaml")).expect("rm metadata.yaml");
    let bare: Value = serde_json::from_str(&o3dsim_ok(&["bag", "info", utf8(&folder), "--json"])).expect("info JSON");
    assert_eq!(topic_counts(&bare), topic_counts(&single));
}

#[test]
fn folder_errors_name_the_missing_file_and_the_storage() {
    let dir = tempfile::tempdir().expect("tempdir");
    let (_, missing) = scene(dir.path(), 2, &["--missing"]);
    let name = format!("{}_2.mcap", missing.file_name().and_then(|n| n.to_str()).expect("name"));
    let out = dir.path().join("x.o3dsim");
    let runs: [Vec<&str>; 2] =
        [vec!["bag", "info", utf8(&missing)], vec!["map", "build", utf8(&missing), "-o", utf8(&out)]];
    for args in runs {
        let err = o3dsim_err(&args);
        assert!(err.contains(&name) && err.contains("does not exist"), "{args:?}: {err}");
    }
    assert!(!out.exists(), "no map written");
    let (_, sqlite) = scene(dir.path(), 2, &["--storage", "sqlite3"]);
    let err = o3dsim_err(&["bag", "info", utf8(&sqlite)]);
    assert!(err.contains("sqlite3") && err.contains("mcap"), "{err}");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    let err = o3dsim_err(&["bag", "info", utf8(&empty)]);
    assert!(err.contains("metadata.yaml"), "{err}");
}

#[test]
fn bag_import_writes_a_rosbag2_folder_that_rosbags_reads_by_its_metadata() {
    let dir = tempfile::tempdir().expect("tempdir");
    let data = common::repo_root().join("../shared/data/livingroom1");
    let folder = dir.path().join("living");
    o3dsim_ok(&["bag", "import", utf8(&data), "-o", utf8(&folder), "--max-frames", "4"]);
    assert!(folder.join("living_0.mcap").is_file() && folder.join("metadata.yaml").is_file());
    let ours: Value =
        serde_json::from_str(&o3dsim_ok(&["bag", "info", utf8(&folder), "--json"])).expect("bag info JSON");
    let theirs: Value =
        serde_json::from_str(&python("check_bag_folder.py", &[utf8(&folder)])).expect("check_bag_folder JSON");
    assert_eq!(theirs["message_count"], ours["message_count"], "{theirs}");
    assert_eq!(theirs["decoded"], ours["message_count"], "rosbags decodes every message: {theirs}");
    for (name, ty, count) in topic_counts(&ours) {
        assert_eq!(theirs["topics"][&name]["type"], ty.as_str(), "{name}: {theirs}");
        assert_eq!(theirs["topics"][&name]["count"], count, "{name}: {theirs}");
        assert_eq!(theirs["topics"][&name]["durability"].as_array().map(Vec::len), Some(1), "{name}: recorded QoS");
    }
    assert_eq!(theirs["topics"]["/rgb/camera_info"]["count"], 4);
    // A second import into the same folder is refused and the first bag is kept.
    let e = o3dsim_err(&["bag", "import", utf8(&data), "-o", utf8(&folder), "--max-frames", "2"]);
    assert!(e.contains("already exists"), "{e}");
    assert!(folder.join("living_0.mcap").is_file());
    // A failed import leaves no half-made folder.
    let bad = dir.path().join("bad");
    let e = o3dsim_err(&["bag", "import", utf8(&dir.path().join("nothing_here")), "-o", utf8(&bad)]);
    assert!(e.contains("no such file"), "{e}");
    assert!(!bad.exists(), "the folder of a failed import is removed");
}
