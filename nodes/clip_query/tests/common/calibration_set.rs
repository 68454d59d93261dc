//! The no-match calibration set (`tests/data/calibration.tsv`) and its label sets, shared by
//! clip_query's `calibration` test and llm_bridge's `places` test (included by `#[path]`).

#![allow(dead_code)]

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// Which half of the set a row belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Split {
    /// Rows the threshold was chosen on.
    Tune,
    /// Rows not looked at while choosing it.
    Held,
}

/// One calibration phrase.
#[derive(Debug, Clone)]
pub struct Row {
    /// Tune or held-back.
    pub split: Split,
    /// `synth`, `coco` or `referit`.
    pub label_set: String,
    /// `place`, `absent`, `synonym` or `paraphrase`.
    pub kind: String,
    /// The description.
    pub phrase: String,
    /// Acceptable labels; empty = no instance may match.
    pub expected: Vec<String>,
}

impl Row {
    /// Whether nothing may match.
    pub fn is_negative(&self) -> bool {
        self.expected.is_empty()
    }
}

/// The project root (two levels above this crate's manifest).
pub fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// The calibration rows, in file order.
pub fn rows() -> Vec<Row> {
    let path = root().join("nodes/clip_query/tests/data/calibration.tsv");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty() && !l.starts_with('#'))
        .map(|(n, l)| {
            let f: Vec<&str> = l.split('\t').collect();
            assert_eq!(f.len(), 5, "{}:{}: want 5 tab-separated fields: {l}", path.display(), n + 1);
            let split = match f[0] {
                "tune" => Split::Tune,
                "held" => Split::Held,
                other => panic!("{}:{}: split '{other}' is not tune/held", path.display(), n + 1),
            };
            let expected = if f[4] == "NONE" { Vec::new() } else { f[4].split('|').map(str::to_string).collect() };
            Row { split, label_set: f[1].into(), kind: f[2].into(), phrase: f[3].into(), expected }
        })
        .collect()
}

/// The labels of a label set: `synth` = every class the synthetic layout builds (read from
/// `nodes/synth/src/layout.rs`), `coco` = COCO-80 (`../shared/models/centernet/labels.txt`),
/// `referit` = every object label of the ReferIt3D development scenes (`../shared/data/referit3d`).
pub fn labels(set: &str) -> Vec<String> {
    let mut out = BTreeSet::new();
    match set {
        "synth" => {
            let path = root().join("nodes/synth/src/layout.rs");
            let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
            for part in text.split("b.begin(\"").skip(1) {
                if let Some(label) = part.split('"').next() {
                    out.insert(label.to_string());
                }
            }
        }
        "coco" => {
            let path = root().join("../shared/models/centernet/labels.txt");
            let text = std::fs::read_to_string(&path).unwrap_or_else(|e| {
                panic!("COCO labels missing: {} ({e}); shared/ must sit beside the project root", path.display())
            });
            out.extend(text.lines().map(str::trim).filter(|l| !l.is_empty()).map(str::to_string));
        }
        "referit" => {
            let dir = root().join("../shared/data/referit3d/scenes");
            let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| {
                panic!("ReferIt3D scenes missing: {} ({e}); shared/ must sit beside the project root", dir.display())
            });
            for entry in entries {
                let path = entry.expect("scene directory entry").path();
                if path.extension().and_then(|e| e.to_str()) != Some("json") {
                    continue;
                }
                let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
                let doc: serde_norway::Value =
                    serde_norway::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", path.display()));
                let objects = doc.get("objects").unwrap_or(&doc);
                for o in objects.as_sequence().map(Vec::as_slice).unwrap_or_default() {
                    if let Some(l) = o.get("label").and_then(|l| l.as_str()) {
                        out.insert(l.to_string());
                    }
                }
            }
        }
        other => panic!("unknown label set '{other}'"),
    }
    assert!(!out.is_empty(), "label set '{set}' is empty");
    out.into_iter().collect()
}
