//! Helpers shared by the CLI's integration tests.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// The repository root.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..").canonicalize().expect("repo root")
}

/// `../shared/data/<rel>`, failing loudly when the shared data is absent.
pub fn shared_data(rel: &str) -> PathBuf {
    let p = repo_root().join("../shared/data").join(rel);
    assert!(
        p.exists(),
        "shared test data {} is missing: these tests need ../shared/data beside the repository",
        p.display()
    );
    p
}

/// Runs the `o3dsim` binary built for this test run, from the repo root (where its default
/// `params/` paths point, as for a user).
pub fn o3dsim(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_o3dsim")).args(args).current_dir(repo_root()).output().expect("run o3dsim")
}

/// Runs `o3dsim`, asserting success; returns stdout.
pub fn o3dsim_ok(args: &[&str]) -> String {
    let out = o3dsim(args);
    assert!(
        out.status.success(),
        "o3dsim {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Runs `o3dsim`, asserting failure; returns stderr.
pub fn o3dsim_err(args: &[&str]) -> String {
    let out = o3dsim(args);
    assert!(
        !out.status.success(),
        "o3dsim {args:?} succeeded but should have failed:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Runs a Python checker from tests/python, asserting success; returns stdout.
pub fn python(script: &str, args: &[&str]) -> String {
    let path = repo_root().join("tests/python").join(script);
    let out = Command::new("python3")
        .arg(&path)
        .args(args)
        .output()
        .expect("python3 must be installed (scripts/test.sh installs the peers)");
    assert!(
        out.status.success(),
        "{script} {args:?} failed:\n{}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}
