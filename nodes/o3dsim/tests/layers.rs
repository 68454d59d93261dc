//! The crate layering of ARCHITECTURE.md holds: no crate depends on one in its own or a higher
//! layer, and no node library depends on the ROS glue except through an optional feature (the
//! node binary's). Reads the table and `cargo metadata`, so a new back-edge fails here.

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

/// Node libraries that still need the kit without a feature, with the reason (ARCHITECTURE.md).
const KIT_EXCEPTIONS: &[(&str, &str)] =
    &[("rgbd_ingest", "its ingest node code lives in the library (the TF listener moved to the kit)")];
/// Crates that are ROS glue or binaries, allowed to depend on it.
const GLUE: &[&str] = &["o3dsim_kit", "ros2-client", "rustdds", "iceoryx2"];

fn layers() -> BTreeMap<String, u32> {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../ARCHITECTURE.md");
    let text = std::fs::read_to_string(&path).expect("ARCHITECTURE.md at the repository root");
    let mut out = BTreeMap::new();
    for line in text.lines() {
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        if cells.len() > 3 {
            if let (Ok(layer), Some(name)) =
                (cells[1].parse::<u32>(), cells[2].strip_prefix('`').and_then(|c| c.strip_suffix('`')))
            {
                out.insert(name.to_string(), layer);
            }
        }
    }
    out
}

#[test]
fn crates_depend_only_downwards_and_node_libraries_not_on_ros_glue() {
    let layers = layers();
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["metadata", "--format-version", "1", "--no-deps", "--offline"])
        .current_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("../.."))
        .output()
        .expect("cargo metadata");
    assert!(out.status.success(), "cargo metadata failed: {}", String::from_utf8_lossy(&out.stderr));
    let meta: serde_json::Value = serde_json::from_slice(&out.stdout).expect("metadata JSON");
    let packages = meta["packages"].as_array().expect("packages");
    let mut problems = Vec::new();
    for p in packages {
        let name = p["name"].as_str().unwrap_or_default();
        let Some(&layer) = layers.get(name) else {
            problems.push(format!("{name} is a workspace member missing from ARCHITECTURE.md's layer table"));
            continue;
        };
        let node_library = (2..=5).contains(&layer) && name != "synth";
        for d in p["dependencies"].as_array().into_iter().flatten() {
            let dep = d["name"].as_str().unwrap_or_default();
            let normal = d["kind"].is_null();
            let optional = d["optional"].as_bool().unwrap_or(false);
            if let Some(&dep_layer) = layers.get(dep) {
                if normal && dep_layer >= layer {
                    problems.push(format!("{name} (layer {layer}) depends on {dep} (layer {dep_layer})"));
                }
            }
            let excepted = KIT_EXCEPTIONS.iter().any(|(n, _)| *n == name);
            if node_library && normal && !optional && GLUE.contains(&dep) && !excepted {
                problems.push(format!("node library {name} depends on {dep} without a feature"));
            }
        }
    }
    assert!(layers.len() >= 12, "the layer table lists every crate: {layers:?}");
    assert!(problems.is_empty(), "layering broken:\n{}", problems.join("\n"));
}
