//! An installed CLI finds its data through `O3DSIM_HOME`, not through the folder it was built
//! in: the binary is copied out of the source tree, run from a folder outside the repository
//! with `O3DSIM_HOME` laid out as an installation (`onnxruntime/`, `minilm/`, `models/`, links to
//! the fetched copies), and answers `o3dsim goal` in the text space (MiniLM) and `o3dsim
//! perceive` with the CenterNet model on ONNX Runtime. With an empty `O3DSIM_HOME` it fails and
//! names that folder, although the build folder's copies are still there.

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::*;

/// The fetched copy of a data item: `$<var>` if set, else `$O3DSIM_HOME/<rel>`, else the
/// source checkout's `.cache/<rel>` (where scripts/test.sh fetches them).
fn fetched(var: &str, rel: &str) -> PathBuf {
    let p = std::env::var_os(var)
        .filter(|v| !v.is_empty())
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("O3DSIM_HOME").filter(|v| !v.is_empty()).map(|h| PathBuf::from(h).join(rel)))
        .unwrap_or_else(|| repo_root().join(".cache").join(rel));
    assert!(p.exists(), "{} is missing: run scripts/fetch_onnxruntime.sh and scripts/fetch_minilm.sh", p.display());
    p.canonicalize().expect("canonical path")
}

/// An installation: the CLI copied into `<root>/bin`, an `O3DSIM_HOME` in `<root>/home` and a
/// working folder `<root>/work` with neither `params/` nor the repository around it.
struct Install {
    root: tempfile::TempDir,
}

impl Install {
    fn new() -> Install {
        let root = tempfile::tempdir().expect("tempdir");
        for d in ["bin", "home/onnxruntime", "home/models", "work"] {
            std::fs::create_dir_all(root.path().join(d)).expect("mkdir");
        }
        std::fs::copy(env!("CARGO_BIN_EXE_o3dsim"), root.path().join("bin/o3dsim")).expect("copy the CLI");
        let home = root.path().join("home");
        let link = |from: PathBuf, to: PathBuf| std::os::unix::fs::symlink(from, to);
        link(fetched("ORT_DYLIB_PATH", "onnxruntime/libonnxruntime.so"), home.join("onnxruntime/libonnxruntime.so"))
            .expect("link the runtime library");
        link(fetched("O3DSIM_MINILM_DIR", "minilm"), home.join("minilm")).expect("link MiniLM");
        link(shared_models("centernet"), home.join("models/centernet")).expect("link CenterNet");
        Install { root }
    }

    fn home(&self) -> PathBuf {
        self.root.path().join("home")
    }

    fn work(&self) -> PathBuf {
        self.root.path().join("work")
    }

    /// The copied CLI, run in `work/` with `O3DSIM_HOME=home` and none of the per-item
    /// variables (which would bypass it).
    fn o3dsim(&self, home: &Path, args: &[&str]) -> Output {
        Command::new(self.root.path().join("bin/o3dsim"))
            .args(args)
            .current_dir(self.work())
            .env("O3DSIM_HOME", home)
            .env("HOME", self.work())
            .env_remove("ORT_DYLIB_PATH")
            .env_remove("O3DSIM_MINILM_DIR")
            .env_remove("O3DSIM_CACHE")
            .env_remove("XDG_DATA_HOME")
            .env_remove("RUST_LOG")
            .output()
            .expect("run the copied o3dsim")
    }
}

/// `../shared/models/<name>`, failing loudly when absent.
fn shared_models(name: &str) -> PathBuf {
    let p = repo_root().join("../shared/models").join(name);
    assert!(p.is_dir(), "{} is missing: these tests need ../shared/models beside the repository", p.display());
    p.canonicalize().expect("canonical path")
}

/// A small room map (synthetic scene, ground-truth instances, MiniLM label embeddings), built
/// with the test build's CLI from the repository as usual.
fn small_map(dir: &Path) -> (PathBuf, PathBuf) {
    let scene = dir.join("scene");
    let s = scene.to_str().expect("utf-8 path");
    o3dsim_ok(&["synth", "--seed", "7", "--frames", "24", "--width", "160", "--height", "120", "-o", s]);
    let bag = scene.join("scene.mcap");
    let map = dir.join("room.o3dsim");
    o3dsim_ok(&["map", "build", bag.to_str().expect("path"), "-o", map.to_str().expect("path")]);
    (bag, map)
}

fn show(out: &Output) -> String {
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    format!("status {:?}\n--- stdout\n{stdout}\n--- stderr\n{stderr}", out.status)
}

#[test]
fn a_copied_cli_finds_its_data_in_o3dsim_home_and_only_there() {
    let install = Install::new();
    let (bag, map) = small_map(install.root.path());
    let home = install.home();
    let map_arg = map.to_str().expect("path");

    // "couch" is no label of the map: only the MiniLM text space (from O3DSIM_HOME) finds the sofa.
    // The demo scene's start pose (scene.json "start").
    let goal = ["goal", map_arg, "the couch", "--space", "text", "--json", "--start", "3.70,0.95,1.5708"];
    let out = install.o3dsim(&home, &goal);
    assert!(out.status.success(), "{}", show(&out));
    let json: serde_json::Value = serde_json::from_slice(&out.stdout).expect("goal --json output");
    assert_eq!(json["space"], "text", "{}", show(&out));
    let best = &json["queries"][0];
    assert_eq!(best["matched"], true, "{}", show(&out));
    assert_eq!(best["ranked"][0]["label"], "sofa", "{}", show(&out));
    assert!(json["plan"].is_object(), "no plan: {}", show(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&home.join("minilm").display().to_string()), "MiniLM not from O3DSIM_HOME: {stderr}");

    // perceive: the runtime library and the default CenterNet model, both from O3DSIM_HOME (the
    // params file sets no model path, so the compiled-in default is used).
    std::fs::create_dir_all(install.work().join("params")).expect("params dir");
    let params = "perception:\n  ros__parameters: {}\n";
    std::fs::write(install.work().join("params/perception.yaml"), params).expect("params");
    let out = install.o3dsim(&home, &["perceive", bag.to_str().expect("path"), "--frames", "0..1"]);
    assert!(out.status.success(), "{}", show(&out));
    assert!(String::from_utf8_lossy(&out.stdout).starts_with("frame 0: "), "{}", show(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    for file in ["onnxruntime/libonnxruntime.so", "models/centernet/centernet_mobilenetv3_coco80.onnx"] {
        assert!(stderr.contains(&home.join(file).display().to_string()), "{file} not from O3DSIM_HOME: {stderr}");
    }

    // An empty O3DSIM_HOME is reported, not bypassed: the build folder still has MiniLM (the
    // map above was built with it), but a set O3DSIM_HOME wins.
    let empty = install.root.path().join("empty_home");
    std::fs::create_dir_all(&empty).expect("mkdir");
    let out = install.o3dsim(&empty, &["goal", map_arg, "the couch", "--space", "text"]);
    assert!(!out.status.success(), "{}", show(&out));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains(&empty.join("minilm").display().to_string()), "error does not name O3DSIM_HOME: {stderr}");
}
