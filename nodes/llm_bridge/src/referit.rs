//! ReferIt3D grounding (Sr3D / Nr3D): pick the referred object of an utterance with the same
//! parser, primitives and resolver as the robot, and score selection accuracy.

use crate::matcher::normalize_phrase;
use crate::parser::RuleParser;
use crate::program::Reference;
use crate::resolve::{AmbiguityPolicy, InstanceResolver, ResolveError, Resolver};
use crate::scene::{load_scene, Scene, SceneError, SceneObject, Viewer};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use thiserror::Error;

/// One utterance to ground.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundingCase {
    /// The CSV's `stimulus_id`, else the row index.
    pub stimulus_id: String,
    /// Scene id (`scan_id` column), empty when not given.
    pub scan_id: String,
    /// The correct object, when known.
    pub target_id: Option<u32>,
    /// The referring expression.
    pub utterance: String,
    /// Groups the accuracy is reported for: Sr3D's `reference_type`, or for Nr3D
    /// `easy`/`hard` (≤ 2 same-class objects or more) and `view_dep`/`view_indep`.
    pub groups: Vec<String>,
}

/// Why a grounding input could not be read.
#[derive(Debug, Error)]
pub enum GroundError {
    /// The CSV could not be read or parsed.
    #[error("cannot read {path}: {detail}")]
    Csv {
        /// The file.
        path: String,
        /// What went wrong.
        detail: String,
    },
    /// A required column is absent.
    #[error("{path} has no '{column}' column")]
    MissingColumn {
        /// The file.
        path: String,
        /// The column.
        column: String,
    },
    /// A scene file could not be loaded.
    #[error(transparent)]
    Scene(#[from] SceneError),
}

/// Words that make a Nr3D utterance view-dependent (ReferIt3D's split).
const VIEW_WORDS: &[&str] =
    &["facing", "looking", "front", "behind", "back", "right", "left", "leftmost", "rightmost", "across"];

/// Read a Sr3D/Nr3D CSV: needs `utterance`; uses `scan_id`, `target_id`, `stimulus_id`,
/// `reference_type` when present.
pub fn load_cases(path: &Path) -> Result<Vec<GroundingCase>, GroundError> {
    let shown = path.display().to_string();
    let csv_err = |e: csv::Error| GroundError::Csv { path: shown.clone(), detail: e.to_string() };
    let mut reader = csv::Reader::from_path(path).map_err(csv_err)?;
    let headers = reader.headers().map_err(csv_err)?.clone();
    let col = |name: &str| headers.iter().position(|h| h.trim() == name);
    let utterance_col = col("utterance")
        .ok_or_else(|| GroundError::MissingColumn { path: shown.clone(), column: "utterance".into() })?;
    let (scan_col, target_col, stim_col, type_col) =
        (col("scan_id"), col("target_id"), col("stimulus_id"), col("reference_type"));
    let mut cases = Vec::new();
    for (row, record) in reader.records().enumerate() {
        let record = record.map_err(csv_err)?;
        let get = |c: Option<usize>| c.and_then(|c| record.get(c)).map(str::trim);
        let utterance = get(Some(utterance_col)).unwrap_or("").to_string();
        let stimulus_id = get(stim_col).filter(|s| !s.is_empty()).map(str::to_owned).unwrap_or_else(|| row.to_string());
        let groups = match get(type_col).filter(|s| !s.is_empty()) {
            Some(t) => vec![t.to_string()],
            None => {
                // Nr3D stimulus ids: scene-class-N-target-distractors...; N same-class objects.
                let n: Option<usize> =
                    stimulus_id.rsplit('-').collect::<Vec<_>>().iter().rev().nth(2).and_then(|s| s.parse().ok());
                let words: Vec<String> = crate::parser::tokenize(&utterance);
                let view = words.iter().any(|w| VIEW_WORDS.contains(&w.as_str()));
                let mut g = Vec::new();
                if let Some(n) = n {
                    g.push(if n <= 2 { "easy" } else { "hard" }.to_string());
                }
                g.push(if view { "view_dep" } else { "view_indep" }.to_string());
                g
            }
        };
        cases.push(GroundingCase {
            stimulus_id,
            scan_id: get(scan_col).unwrap_or("").to_string(),
            target_id: get(target_col).and_then(|s| s.parse().ok()),
            utterance,
            groups,
        });
    }
    Ok(cases)
}

/// How one grounding ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GroundStatus {
    /// An instance was picked.
    Ok,
    /// The utterance could not be parsed.
    ParseError,
    /// No instance matches the target description.
    NoMatch,
    /// Several fit equally (only with the `ask` policy).
    Ambiguous,
    /// The relation holds for no candidate (only with the `ask` policy).
    Unsatisfied,
    /// The scene could not be loaded.
    SceneError,
}

/// The answer for one utterance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GroundingResult {
    /// As in the case.
    pub stimulus_id: String,
    /// The picked instance.
    pub predicted_id: Option<u32>,
    /// How it ended.
    pub status: GroundStatus,
    /// `predicted_id == target_id`, when the target is known.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub correct: Option<bool>,
    /// The resolver's reason or the error message.
    pub detail: String,
}

/// The earliest scene label mentioned in the utterance (longest first at a position): the
/// target class when the parsed description names nothing in the scene.
pub fn first_label_mention(utterance: &str, objects: &[SceneObject]) -> Option<String> {
    label_mentions(utterance, objects).into_iter().next().map(|(_, l)| l)
}

/// Scene labels mentioned in the utterance, in order, with their token positions (in
/// [`crate::parser::tokenize`] tokens); mentions right after "facing / from / towards (the)"
/// are skipped, as those name the viewpoint rather than the target.
pub fn label_mentions(utterance: &str, objects: &[SceneObject]) -> Vec<(usize, String)> {
    let words: Vec<String> = crate::parser::tokenize(utterance).iter().map(|w| normalize_phrase(w)).collect();
    let mut labels: Vec<(Vec<String>, String)> = objects
        .iter()
        .map(|o| {
            let n = normalize_phrase(&o.label);
            (n.split(' ').map(str::to_owned).collect::<Vec<String>>(), o.label.clone())
        })
        .filter(|(w, _)| !w.is_empty() && !w[0].is_empty())
        .collect();
    labels.sort_by_key(|(w, _)| std::cmp::Reverse(w.len()));
    labels.dedup();
    let skip_after = ["facing", "from", "toward", "towards"];
    let mut out = Vec::new();
    let mut i = 0;
    while i < words.len() {
        let viewpoint = i >= 1 && skip_after.contains(&words[i - 1].as_str())
            || i >= 2 && skip_after.contains(&words[i - 2].as_str()) && words[i - 1].is_empty();
        let hit = labels.iter().find(|(lw, _)| words.len() >= i + lw.len() && words[i..i + lw.len()] == lw[..]);
        match hit {
            Some((lw, label)) => {
                if !viewpoint {
                    out.push((i, label.clone()));
                }
                i += lw.len();
            }
            None => i += 1,
        }
    }
    out
}

/// Remove relations (at any depth) whose anchors match nothing in the scene.
fn prune_unmatched(reference: &mut Reference, resolver: &Resolver, objects: &[SceneObject]) {
    reference.relations.retain(|rel| rel.anchors().iter().all(|a| resolver.has_match(&a.description, objects)));
    for rel in &mut reference.relations {
        for anchor in anchors_mut(rel) {
            prune_unmatched(anchor, resolver, objects);
        }
    }
}

fn anchors_mut(rel: &mut crate::program::Relation) -> Vec<&mut Reference> {
    use crate::program::Relation as R;
    match rel {
        R::Between { a, b } => vec![&mut **a, &mut **b],
        R::Closest { anchor }
        | R::Farthest { anchor }
        | R::On { anchor }
        | R::Above { anchor }
        | R::Below { anchor }
        | R::Supporting { anchor }
        | R::LeftOf { anchor }
        | R::RightOf { anchor }
        | R::InFrontOf { anchor }
        | R::Behind { anchor } => vec![&mut **anchor],
    }
}

/// Ground one utterance. With the `best_guess` policy (the benchmark): strict parse, else
/// lenient; description fallback to the first scene label mentioned; relations with absent
/// anchors dropped. With `ask` (robot semantics) only the strict parser and no fallbacks, so an
/// utterance that is not understood is reported, not guessed.
pub fn ground_utterance(
    utterance: &str,
    objects: &[SceneObject],
    viewer: &Viewer,
    parser: &RuleParser,
    resolver: &Resolver,
) -> (Option<u32>, GroundStatus, String) {
    let reference = match parser.parse(utterance) {
        Ok(program) => program.first().and_then(|s| s.references().first().map(|r| (*r).clone())),
        Err(_) => None,
    };
    let guess = resolver.config.policy == AmbiguityPolicy::BestGuess;
    if !guess {
        return match reference {
            None => match parser.parse(utterance) {
                Err(e) => (None, GroundStatus::ParseError, e.to_string()),
                Ok(_) => (None, GroundStatus::ParseError, "no reference in the command".into()),
            },
            Some(r) => resolve_status(resolver.resolve(&r, objects, viewer)),
        };
    }
    // What the speaker faces, if said ("facing the window, ..."), from the lenient reading.
    let mut facing: Option<Reference> =
        parser.parse_reference_lenient_with_view(utterance).ok().and_then(|(_, view)| view);
    let mut reference = match reference {
        Some(r) => r,
        None => match parser.parse_reference_lenient_with_view(utterance) {
            Ok((r, view)) => {
                facing = view;
                r
            }
            Err(e) => match first_label_mention(utterance, objects) {
                Some(label) => Reference::plain(label),
                None => return (None, GroundStatus::ParseError, e.to_string()),
            },
        },
    };
    if !resolver.has_match(&reference.description, objects) {
        if let Some(label) = first_label_mention(utterance, objects) {
            reference.description = label;
        }
    }
    // ReferIt3D targets always have same-class distractors: when the parsed target has fewer
    // than two instances, re-read the utterance from the first class mentioned that has several.
    if resolver.candidates(&reference.description, objects).len() < 2 {
        let tokens = crate::parser::tokenize(utterance);
        let plural = label_mentions(utterance, objects)
            .into_iter()
            .find(|(_, label)| resolver.candidates(label, objects).len() >= 2);
        if let Some((pos, label)) = plural {
            let tail = tokens[pos..].join(" ");
            reference = match parser.parse_reference_lenient(&tail) {
                Ok(r) if resolver.candidates(&r.description, objects).len() >= 2 => r,
                _ => Reference::plain(label),
            };
        }
    }
    prune_unmatched(&mut reference, resolver, objects);
    // "facing the window, ...": egocentric words are meant as seen looking at the window.
    let mut viewer = *viewer;
    if let Some(view) = facing {
        if let Ok(seen) = resolver.resolve(&view, objects, &viewer) {
            if let Some(o) = objects.iter().find(|o| o.id == seen.id) {
                let dy = o.center[1] - viewer.position[1];
                let dx = o.center[0] - viewer.position[0];
                if dx.hypot(dy) > 1e-6 {
                    viewer.yaw_rad = dy.atan2(dx);
                }
            }
        }
    }
    resolve_status(resolver.resolve(&reference, objects, &viewer))
}

fn resolve_status(result: Result<crate::resolve::Resolved, ResolveError>) -> (Option<u32>, GroundStatus, String) {
    match result {
        Ok(r) => (Some(r.id), GroundStatus::Ok, r.why),
        Err(e) => {
            let status = match e {
                ResolveError::NoMatch { .. } => GroundStatus::NoMatch,
                ResolveError::Ambiguous { .. } => GroundStatus::Ambiguous,
                ResolveError::RelationUnsatisfied { .. }
                | ResolveError::OrdinalOutOfRange { .. }
                | ResolveError::SameInstanceTwice { .. } => GroundStatus::Unsatisfied,
            };
            (None, status, e.to_string())
        }
    }
}

/// Correct / total per group, and overall.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    /// Group → (correct, total).
    pub groups: BTreeMap<String, (usize, usize)>,
    /// All cases with a known target: (correct, total).
    pub overall: (usize, usize),
}

impl Summary {
    /// Overall accuracy in [0, 1] (0 when empty).
    pub fn accuracy(&self) -> f64 {
        ratio(self.overall)
    }
    /// Accuracy of one group, when present.
    pub fn group_accuracy(&self, group: &str) -> Option<f64> {
        self.groups.get(group).map(|g| ratio(*g))
    }
}

fn ratio((c, t): (usize, usize)) -> f64 {
    if t == 0 {
        0.0
    } else {
        c as f64 / t as f64
    }
}

/// Where the scenes come from: one scene for all rows, or `<dir>/<scan_id>.json`.
pub enum SceneSource {
    /// Every case uses this scene.
    Single(Scene),
    /// Scenes loaded by scan id from this folder, cached.
    Dir(PathBuf),
}

/// Ground every case and tally accuracy per group.
pub fn evaluate(
    cases: &[GroundingCase],
    source: &SceneSource,
    parser: &RuleParser,
    resolver: &Resolver,
) -> (Vec<GroundingResult>, Summary) {
    let mut cache: HashMap<String, Result<Scene, String>> = HashMap::new();
    let mut results = Vec::with_capacity(cases.len());
    let mut summary = Summary::default();
    for case in cases {
        let scene: Result<&Scene, String> = match source {
            SceneSource::Single(s) => Ok(s),
            SceneSource::Dir(dir) => cache
                .entry(case.scan_id.clone())
                .or_insert_with(|| load_scene(&dir.join(format!("{}.json", case.scan_id))).map_err(|e| e.to_string()))
                .as_ref()
                .map_err(Clone::clone),
        };
        let (predicted_id, status, detail) = match scene {
            Ok(scene) => {
                let viewer = Viewer::at_centroid(&scene.objects);
                ground_utterance(&case.utterance, &scene.objects, &viewer, parser, resolver)
            }
            Err(e) => (None, GroundStatus::SceneError, e),
        };
        let correct = case.target_id.map(|t| predicted_id == Some(t));
        if let Some(ok) = correct {
            let add = |e: &mut (usize, usize)| {
                e.0 += usize::from(ok);
                e.1 += 1;
            };
            add(&mut summary.overall);
            for g in &case.groups {
                add(summary.groups.entry(g.clone()).or_default());
            }
        }
        results.push(GroundingResult { stimulus_id: case.stimulus_id.clone(), predicted_id, status, correct, detail });
    }
    (results, summary)
}
