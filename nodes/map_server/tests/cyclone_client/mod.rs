//! Runs the independent Cyclone DDS service client `tests/dds/service_client.py` (PyPI
//! `cyclonedds`, types written from the .srv definitions, rmw_cyclonedds_cpp's request/reply
//! header) and returns its one-line JSON reply. Shared by the `dds_cyclone_clients` tests of
//! map_server, clip_query and map_builder with
//! `#[path = "../../map_server/tests/cyclone_client/mod.rs"] mod cyclone_client;`.
//! Call only from tests that first called `require_netns()` (the script refuses otherwise).
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::Command;

/// `tests/dds/service_client.py` of this repository.
pub fn script() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/dds/service_client.py")
}

/// `service_client.py --domain DOMAIN --timeout-s TIMEOUT ARGS...`: the reply's JSON object.
/// Panics (with the script's stderr) when it exits non-zero, i.e. no reply in time.
pub fn call(domain: u16, timeout_s: u32, args: &[&str]) -> serde_json::Value {
    let out = Command::new("python3")
        .arg(script())
        .args(["--domain", &domain.to_string(), "--timeout-s", &timeout_s.to_string()])
        .args(args)
        .output()
        .expect("python3 tests/dds/service_client.py (pip install cyclonedds)");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "service_client.py {args:?} failed ({}):\n{stdout}\n{stderr}", out.status);
    let line = stdout.lines().last().unwrap_or_else(|| panic!("service_client.py {args:?} printed nothing"));
    serde_json::from_str(line).unwrap_or_else(|e| panic!("service_client.py line {line:?}: {e}"))
}

/// A string field of a reply.
pub fn text(v: &serde_json::Value, key: &str) -> String {
    v[key].as_str().unwrap_or_else(|| panic!("{key} in {v}")).to_string()
}

/// A bool field of a reply.
pub fn flag(v: &serde_json::Value, key: &str) -> bool {
    v[key].as_bool().unwrap_or_else(|| panic!("{key} in {v}"))
}
