//! The README's figures, read by the tests that measure them: a deterministic figure is written
//! in README.md as `<!-- figure: KEY -->VALUE` (the comment does not render), and the test that
//! measures it calls [`check_all`] with what it measured, formatted as the README prints it, so
//! a README that drifts from the measurement fails that test. `tests/readme_figures.rs` (o3dsim)
//! checks that every tag has such a test and every figure row a source that exists. Included by
//! tests of other crates with `#[path = "../../o3dsim/tests/figures/mod.rs"] mod figures;`.
#![allow(dead_code)]

use std::path::{Path, PathBuf};

/// The repository root: the nearest folder above this crate holding `README.md` and `nodes/`.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .ancestors()
        .find(|d| d.join("README.md").is_file() && d.join("nodes").is_dir())
        .expect("the repository root (README.md beside nodes/) above this crate")
        .to_path_buf()
}

/// README.md's text.
pub fn readme() -> String {
    let p = repo_root().join("README.md");
    std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

const OPEN: &str = "<!-- figure: ";

/// The VALUE at the start of `rest` (just after a tag): it runs to the next space or one of
/// `;()<|`, without a trailing `,` or `.` (sentence punctuation).
fn value_at(rest: &str) -> &str {
    let stop = rest.find(|c: char| c.is_whitespace() || ";()<|".contains(c)).unwrap_or(rest.len());
    rest[..stop].trim_end_matches([',', '.'])
}

/// Every `<!-- figure: KEY -->VALUE` of `text`, in order ([`value_at`]). The key `KEY` itself is
/// the placeholder of the README's explanation, not a tag.
pub fn tags(text: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut rest = text;
    while let Some(i) = rest.find(OPEN) {
        rest = &rest[i + OPEN.len()..];
        let Some(end) = rest.find("-->") else {
            panic!("README: unterminated figure tag before {:?}", &rest[..rest.len().min(40)]);
        };
        let key = rest[..end].trim().to_string();
        rest = &rest[end + 3..];
        if key == "KEY" {
            continue;
        }
        out.push((key, value_at(rest).to_string()));
    }
    out
}

/// The README's value of figure `key` (tagged at least once; every tag of it the same value).
pub fn figure(key: &str) -> String {
    let all: Vec<String> = tags(&readme()).into_iter().filter(|(k, _)| k == key).map(|(_, v)| v).collect();
    assert!(!all.is_empty(), "README: figure '{key}' is not tagged (`<!-- figure: {key} -->VALUE`)");
    assert!(all.iter().all(|v| *v == all[0]), "README: figure '{key}' is tagged with different values {all:?}");
    all[0].clone()
}

/// Rewrites every tag of `key` in README.md to `value` (`O3DSIM_UPDATE_README=1`).
fn rewrite(key: &str, value: &str) {
    let p = repo_root().join("README.md");
    let text = readme();
    let open = format!("{OPEN}{key} -->");
    let mut out = String::with_capacity(text.len());
    let mut rest = text.as_str();
    while let Some(i) = rest.find(&open) {
        out.push_str(&rest[..i + open.len()]);
        rest = &rest[i + open.len()..];
        let old = value_at(rest);
        out.push_str(value);
        rest = &rest[old.len()..];
    }
    out.push_str(rest);
    std::fs::write(&p, out).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
}

/// Asserts the README prints each `(key, measured)` as measured (all mismatches reported at
/// once) and prints the measurements. With `O3DSIM_UPDATE_README=1` the README's tags are
/// rewritten to the measurement instead (run the figure tests with `--test-threads=1` then).
pub fn check_all(measured: &[(&str, String)]) {
    if std::env::var("O3DSIM_UPDATE_README").is_ok_and(|v| v == "1") {
        for (key, value) in measured {
            rewrite(key, value);
        }
    }
    let mut wrong = Vec::new();
    for (key, value) in measured {
        let written = figure(key);
        println!("figure {key}: measured {value}, README {written}");
        if &written != value {
            wrong.push(format!("{key}: README says {written}, measured {value}"));
        }
    }
    assert!(
        wrong.is_empty(),
        "README.md figures differ from the measurement (update the README):\n{}",
        wrong.join("\n")
    );
}

/// `n / d` with three decimals, as the README prints rates.
pub fn rate(n: u64, d: u64) -> String {
    format!("{:.3}", n as f64 / d.max(1) as f64)
}
