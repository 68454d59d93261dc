//! ReferIt3D grounding (Sr3D / Nr3D): pick the referred object of an utterance with the same
//! parser, primitives and resolver as the robot, and score selection accuracy.

use crate::matcher::normalize_phrase;
use crate::parser::RuleParser;
use crate::program::Reference;
use crate::resolve::{AmbiguityPolicy, InstanceResolver, ResolveError, Resolver};
use crate::scene::{load_scene, Scene, SceneError, SceneObject, Viewpoint};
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

/// The held-back rows of a development CSV: 0-based data row index `% 5 == 4` (rows 4, 9, 14,
/// ...; 100 of Nr3D's 500). Chosen before any tuning; the rules are never tuned on these rows
/// and the failure printer (`tests/nr3d_failures.rs`) never shows them.
pub fn is_held_back(row: usize) -> bool {
    row % 5 == 4
}

/// Accuracy of the tuned rows and of the held-back rows ([`is_held_back`]) of one evaluation:
/// ((correct, total) tuned, (correct, total) held back).
pub fn split_accuracy(results: &[GroundingResult]) -> ((usize, usize), (usize, usize)) {
    let (mut tuned, mut held) = ((0, 0), (0, 0));
    for (row, r) in results.iter().enumerate() {
        let Some(ok) = r.correct else { continue };
        let part: &mut (usize, usize) = if is_held_back(row) { &mut held } else { &mut tuned };
        part.0 += usize::from(ok);
        part.1 += 1;
    }
    (tuned, held)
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

/// General indoor vocabulary for words that are not a scene's label: (word or phrase, labels
/// that stand for it, most specific first). Rooms stand for their fixtures ("the bathroom" →
/// the toilet, the bathtub, the sink).
const KINDRED: &[(&str, &[&str])] = &[
    ("copy machine", &["copier", "printer"]),
    ("photocopier", &["copier", "printer"]),
    ("printer", &["printer", "copier"]),
    ("laundry basket", &["laundry basket", "hamper", "basket"]),
    ("clothes basket", &["laundry basket", "hamper", "basket"]),
    ("basket", &["basket", "hamper", "laundry basket"]),
    ("flower", &["plant", "vase"]),
    ("houseplant", &["plant"]),
    ("wardrobe", &["wardrobe", "closet", "closet doors", "cabinet"]),
    ("closet", &["closet", "closet doors", "wardrobe"]),
    ("dresser", &["dresser", "cabinet", "nightstand"]),
    ("drawer", &["dresser", "file cabinet", "cabinet", "nightstand"]),
    ("bathroom", &["toilet", "bathtub", "shower", "sink", "bathroom vanity"]),
    ("washroom", &["toilet", "bathtub", "shower", "sink", "bathroom vanity"]),
    ("kitchen", &["kitchen cabinets", "kitchen cabinet", "refrigerator", "stove", "oven", "kitchen counter"]),
    ("bedroom", &["bed"]),
    ("computer", &["monitor", "computer tower", "laptop", "keyboard"]),
    ("screen", &["monitor", "tv"]),
    ("tv", &["tv", "monitor"]),
    ("bin", &["trash can", "recycling bin", "bin"]),
    ("garbage", &["trash can"]),
    ("trash", &["trash can", "recycling bin"]),
    ("entrance", &["door", "doorframe"]),
    ("doorway", &["doorframe", "door"]),
    ("exit", &["door"]),
    ("door", &["door", "doorframe"]),
    ("board", &["whiteboard", "board", "blackboard", "bulletin board"]),
    ("white board", &["whiteboard"]),
    ("chalkboard", &["blackboard", "board"]),
    ("countertop", &["counter", "kitchen counter"]),
    ("worktop", &["counter", "kitchen counter"]),
    ("counter", &["counter", "kitchen counter", "bathroom counter"]),
    ("rug", &["rug", "carpet", "mat"]),
    ("carpet", &["carpet", "rug", "mat"]),
    ("light", &["lamp", "light", "ceiling light"]),
    ("lamp", &["lamp", "light"]),
    ("shelving", &["shelf", "bookshelf", "shelves"]),
    ("bookcase", &["bookshelf", "shelf"]),
    ("heater", &["radiator", "heater"]),
    ("luggage", &["suitcase", "luggage"]),
    ("painting", &["picture", "poster"]),
    ("photo", &["picture", "poster"]),
    ("frame", &["picture", "poster"]),
    ("poster", &["poster", "picture"]),
    ("seat", &["chair", "stool"]),
    ("stool", &["stool", "chair"]),
    ("sofa", &["couch", "sofa"]),
    ("desk", &["desk", "table"]),
    ("sink", &["sink", "bathroom vanity"]),
    ("tub", &["bathtub"]),
    ("shower", &["shower", "shower curtain", "shower walls"]),
    ("fridge", &["refrigerator", "mini fridge"]),
    ("window", &["window", "windowsill", "blinds"]),
];

/// A scene label kindred to a description no label matches ("the copy machine" → "copier"):
/// [`KINDRED`] by the whole phrase, then by its last word.
fn kindred_label(description: &str, objects: &[SceneObject], resolver: &Resolver) -> Option<String> {
    let phrase = normalize_phrase(description);
    let last = phrase.rsplit(' ').next().unwrap_or(&phrase).to_string();
    for key in [phrase.as_str(), last.as_str()] {
        let key = normalize_phrase(key);
        if let Some((_, labels)) = KINDRED.iter().find(|(w, _)| normalize_phrase(w) == key) {
            if let Some(l) = labels.iter().find(|l| resolver.has_match(l, objects)) {
                return Some((*l).to_string());
            }
        }
    }
    None
}

/// "furthest from the others", "in front of all the other pillows": an anchor that is the
/// rest of the target's class names the target's description (the resolver never uses the
/// candidate itself as its own anchor).
fn others_mean_target(reference: &mut Reference) {
    let target = reference.description.clone();
    for rel in &mut reference.relations {
        for anchor in anchors_mut(rel) {
            let words: Vec<&str> = anchor.description.split(' ').collect();
            if !words.iter().any(|w| matches!(*w, "other" | "others" | "rest")) {
                continue;
            }
            let rest: Vec<&str> = words
                .iter()
                .copied()
                .filter(|w| !matches!(*w, "all" | "the" | "other" | "others" | "rest" | "of" | "ones" | "one"))
                .collect();
            anchor.description = if rest.is_empty() { target.clone() } else { rest.join(" ") };
        }
    }
}

/// Remove relations (at any depth) whose anchors match nothing in the scene.
fn prune_unmatched(reference: &mut Reference, resolver: &Resolver, objects: &[SceneObject]) {
    for rel in &mut reference.relations {
        for anchor in anchors_mut(rel) {
            if !resolver.has_match(&anchor.description, objects) {
                if let Some(label) = kindred_label(&anchor.description, objects, resolver) {
                    anchor.description = label;
                }
            }
        }
    }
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
        | R::Behind { anchor }
        | R::Facing { anchor } => vec![&mut **anchor],
    }
}

/// Ground one utterance. With the `best_guess` policy (the benchmark): strict parse, else
/// lenient; description fallback to the first scene label mentioned; relations with absent
/// anchors dropped. With `ask` (robot semantics) only the strict parser and no fallbacks, so an
/// utterance that is not understood is reported, not guessed.
pub fn ground_utterance(
    utterance: &str,
    objects: &[SceneObject],
    viewer: &Viewpoint,
    parser: &RuleParser,
    resolver: &Resolver,
) -> (Option<u32>, GroundStatus, String) {
    ground_with_colors(utterance, objects, &HashMap::new(), viewer, parser, resolver)
}

/// As [`ground_utterance`], with the objects' average colours (by id, 0–255 RGB): with the
/// `best_guess` policy, colour words of the target ("the white chair") keep the instances of
/// the class whose colour fits best.
pub fn ground_with_colors(
    utterance: &str,
    objects: &[SceneObject],
    colors: &HashMap<u32, [f64; 3]>,
    viewer: &Viewpoint,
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
    // "the picture not above the counter", "not the soap near the sink, it is ...": the
    // negated phrase is read on its own and its pick excluded below.
    let (kept_text, negated) = split_negation(utterance);
    let utterance = kept_text.as_str();
    let reference = match parser.parse(utterance) {
        Ok(program) => program.first().and_then(|s| s.references().first().map(|r| (*r).clone())),
        Err(_) => None,
    };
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
    let spoken: Vec<String> = crate::parser::tokenize(&reference.description);
    if let Some(cut) = cut_after_first_label(&reference.description, objects) {
        reference.description = cut;
    }
    if !resolver.has_match(&reference.description, objects) {
        if let Some(label) = kindred_label(&reference.description, objects, resolver) {
            reference.description = label;
        }
    }
    if !resolver.has_match(&reference.description, objects) {
        if let Some(label) = first_label_mention(utterance, objects) {
            reference.description = label;
        }
    }
    if let Some(label) = label_variant_with_distractors(&reference.description, objects, resolver) {
        reference.description = label;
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
    others_mean_target(&mut reference);
    prune_unmatched(&mut reference, resolver, objects);
    let viewer = speaker_view(&reference, facing.as_ref(), objects, viewer, resolver);
    let words = crate::parser::tokenize(utterance);
    if let Some(found) = middle_one(&reference, &spoken, &words, objects, resolver) {
        return found;
    }
    let mut kept = colour_filter(&reference, &spoken, objects, colors, resolver);
    if words.iter().any(|w| w == "corner" || w == "corners") && !resolver.has_match("corner", objects) {
        let pool = kept.as_deref().unwrap_or(objects);
        if let Some(near) = corner_filter(&reference, pool, resolver) {
            kept = Some(near);
        }
    }
    if let Some(phrase) = negated {
        let pool = kept.as_deref().unwrap_or(objects);
        if let Some(id) = negated_pick(&phrase, &reference, pool, &viewer, parser, resolver) {
            kept = Some(pool.iter().filter(|o| o.id != id).cloned().collect());
        }
    }
    resolve_status(resolver.resolve(&reference, kept.as_deref().unwrap_or(objects), &viewer))
}

/// Instances within this of the one nearest a room corner count as "in the corner".
const CORNER_MARGIN_M: f64 = 0.75;

/// "the chair in the corner", "the box closest to the corner" where no object is labelled a
/// corner: the objects without the target-class instances clearly farther from a corner of the
/// room (the plan box of all objects) than the nearest one.
fn corner_filter(reference: &Reference, objects: &[SceneObject], resolver: &Resolver) -> Option<Vec<SceneObject>> {
    let pool = resolver.candidates(&reference.description, objects);
    if pool.len() < 2 {
        return None;
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for o in objects {
        for k in 0..2 {
            lo[k] = lo[k].min(o.aabb_min[k]);
            hi[k] = hi[k].max(o.aabb_max[k]);
        }
    }
    let corners = [[lo[0], lo[1]], [lo[0], hi[1]], [hi[0], lo[1]], [hi[0], hi[1]]];
    let d = |o: &SceneObject| {
        corners.iter().map(|c| (o.center[0] - c[0]).hypot(o.center[1] - c[1])).fold(f64::INFINITY, f64::min)
    };
    let best = pool.iter().map(|&i| d(&objects[i])).fold(f64::INFINITY, f64::min);
    if !best.is_finite() {
        return None;
    }
    let drop: Vec<usize> = pool.iter().copied().filter(|&i| d(&objects[i]) > best + CORNER_MARGIN_M).collect();
    if drop.is_empty() {
        return None;
    }
    Some(objects.iter().enumerate().filter(|(i, _)| !drop.contains(i)).map(|(_, o)| o.clone()).collect())
}

/// The utterance without its first negated phrase ("not" / "isn't" up to the next comma,
/// sentence end, "but" or "and"), and that phrase. "does not have ..." (a missing part) is
/// left alone.
fn split_negation(utterance: &str) -> (String, Option<String>) {
    let tokens = crate::parser::tokenize(utterance);
    let Some(k) = tokens.iter().position(|w| matches!(w.as_str(), "not" | "isnt" | "arent")) else {
        return (utterance.to_string(), None);
    };
    if k > 0 && matches!(tokens[k - 1].as_str(), "does" | "do" | "did" | "could" | "can" | "will" | "would") {
        return (utterance.to_string(), None);
    }
    let end = tokens[k + 1..]
        .iter()
        .position(|w| matches!(w.as_str(), "," | "." | ";" | "!" | "?" | "but" | "and"))
        .map_or(tokens.len(), |e| k + 1 + e);
    if end == k + 1 {
        return (utterance.to_string(), None);
    }
    let phrase = tokens[k + 1..end].join(" ");
    let rest: Vec<&str> = tokens[..k].iter().chain(&tokens[end..]).map(String::as_str).collect();
    (rest.join(" "), Some(phrase))
}

/// The instance a negated phrase names among the target's class: "above the counter" is read
/// as the target description with that relation, "the soap near the sink" on its own. `None`
/// when it does not resolve, names another class, or would leave fewer than one candidate.
fn negated_pick(
    phrase: &str,
    reference: &Reference,
    objects: &[SceneObject],
    viewer: &Viewpoint,
    parser: &RuleParser,
    resolver: &Resolver,
) -> Option<u32> {
    let pool = resolver.candidates(&reference.description, objects);
    if pool.len() < 2 {
        return None;
    }
    let probe = parser.parse_reference_lenient(&format!("thing {phrase}")).ok()?;
    let mut negated = if probe.description == "thing" && !probe.relations.is_empty() {
        Reference { description: reference.description.clone(), ordinal: None, relations: probe.relations }
    } else {
        let r = parser.parse_reference_lenient(phrase).ok()?;
        if r.relations.is_empty() && r.ordinal.is_none() {
            return None;
        }
        r
    };
    prune_unmatched(&mut negated, resolver, objects);
    if negated.relations.is_empty() && negated.ordinal.is_none() {
        return None;
    }
    let picked = resolver.resolve(&negated, objects, viewer).ok()?;
    pool.iter().any(|&i| objects[i].id == picked.id).then_some(picked.id)
}

/// "desk chair pulled up to the desk" read as one noun phrase: the description cut after the
/// first scene label it mentions ("desk chair"), when words follow it.
fn cut_after_first_label(description: &str, objects: &[SceneObject]) -> Option<String> {
    let tokens = crate::parser::tokenize(description);
    let (pos, label) = label_mentions(description, objects).into_iter().next()?;
    let end = pos + normalize_phrase(&label).split(' ').count();
    // "desk chair": the last word heads a label ("office chair"), so it is one compound noun.
    let last = normalize_phrase(tokens.last()?);
    let heads_label = objects.iter().any(|o| normalize_phrase(&o.label).rsplit(' ').next() == Some(last.as_str()));
    (end < tokens.len() && !heads_label).then(|| tokens[..end].join(" "))
}

/// ReferIt3D targets have same-class distractors: when a description picks fewer than two
/// instances, the scene label of the same normalised phrase ("books" / "book", "cabinet" /
/// "cabinets") with the most instances, if it has several.
fn label_variant_with_distractors(description: &str, objects: &[SceneObject], resolver: &Resolver) -> Option<String> {
    if resolver.candidates(description, objects).len() >= 2 {
        return None;
    }
    let d = normalize_phrase(description);
    let mut counts: BTreeMap<&str, usize> = BTreeMap::new();
    for o in objects.iter().filter(|o| normalize_phrase(&o.label) == d) {
        *counts.entry(o.label.as_str()).or_default() += 1;
    }
    let (label, n) = counts.into_iter().max_by_key(|(_, n)| *n)?;
    (n >= 2).then(|| label.to_string())
}

/// "the middle window", "the one in the middle": with no ordinal or relation, the instance
/// nearest the centre (in plan) of the three or more that match.
fn middle_one(
    reference: &Reference,
    spoken: &[String],
    words: &[String],
    objects: &[SceneObject],
    resolver: &Resolver,
) -> Option<(Option<u32>, GroundStatus, String)> {
    const MIDDLE: &[&str] = &["middle", "center", "centre", "central"];
    let in_description = spoken.iter().any(|w| MIDDLE.contains(&w.as_str()));
    let said = words.windows(2).any(|w| MIDDLE.contains(&w[0].as_str()) && w[1] != "of")
        || words.last().is_some_and(|w| MIDDLE.contains(&w.as_str()));
    if !(in_description || said) || reference.ordinal.is_some() || !reference.relations.is_empty() {
        return None;
    }
    let description: String =
        reference.description.split(' ').filter(|w| !MIDDLE.contains(w)).collect::<Vec<_>>().join(" ");
    let pool = resolver.candidates(&description, objects);
    if pool.len() < 3 {
        return None;
    }
    let n = pool.len() as f64;
    let (cx, cy) =
        pool.iter().fold((0.0, 0.0), |(x, y), &i| (x + objects[i].center[0] / n, y + objects[i].center[1] / n));
    let d = |i: usize| (objects[i].center[0] - cx).hypot(objects[i].center[1] - cy);
    let pick = pool.iter().copied().min_by(|&a, &b| d(a).partial_cmp(&d(b)).unwrap_or(std::cmp::Ordering::Equal))?;
    let o = &objects[pick];
    Some((Some(o.id), GroundStatus::Ok, format!("{} #{}: the middle one of {}", o.label, o.id, pool.len())))
}

/// How well an average colour (0–255 RGB) fits a colour word; `None` for other words.
fn colour_fit(word: &str, rgb: [f64; 3]) -> Option<f64> {
    let [r, g, b] = rgb.map(|v| (v / 255.0).clamp(0.0, 1.0));
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let (v, s) = (max, if max > 1e-9 { (max - min) / max } else { 0.0 });
    let hue = if max - min < 1e-9 {
        0.0
    } else if max == r {
        60.0 * (((g - b) / (max - min)).rem_euclid(6.0))
    } else if max == g {
        60.0 * ((b - r) / (max - min) + 2.0)
    } else {
        60.0 * ((r - g) / (max - min) + 4.0)
    };
    let hue_fit = |target: f64| s * (hue - target).to_radians().cos();
    Some(match word {
        "white" | "cream" | "ivory" => v - s,
        "light" | "pale" | "bright" => v,
        "black" | "dark" => -v,
        "gray" | "grey" | "silver" => -s - (v - 0.5).abs(),
        "brown" | "wooden" | "wood" | "tan" | "beige" | "burgundy" | "maroon" => hue_fit(30.0) - (v - 0.4).abs(),
        "red" => hue_fit(0.0),
        "orange" => hue_fit(30.0),
        "yellow" | "gold" | "golden" => hue_fit(55.0),
        "green" => hue_fit(120.0),
        "blue" | "navy" | "teal" => hue_fit(220.0),
        "purple" | "violet" => hue_fit(280.0),
        "pink" => hue_fit(330.0),
        _ => return None,
    })
}

/// How well an object's footprint fits a shape word ("round", "square": as wide as deep;
/// "rectangular", "long": one side much longer); `None` for other words.
fn shape_fit(word: &str, o: &SceneObject) -> Option<f64> {
    let size = o.size_m();
    let (a, b) = (size[0].min(size[1]), size[0].max(size[1]));
    let ratio = if b > 1e-9 { a / b } else { 1.0 };
    Some(match word {
        "round" | "circular" | "square" | "squared" => ratio,
        "rectangular" | "rectangle" | "long" | "oblong" | "narrow" => 1.0 - ratio,
        _ => return None,
    })
}

/// Scores within this of the best colour (or shape) fit count as the same colour.
const COLOUR_MARGIN: f64 = 0.1;

/// The objects without the target-class instances whose colour (or, with no colour word, whose
/// footprint shape) fits the description's adjective clearly worse than the best-fitting one;
/// `None` when no such word or no colours.
fn colour_filter(
    reference: &Reference,
    spoken: &[String],
    objects: &[SceneObject],
    colors: &HashMap<u32, [f64; 3]>,
    resolver: &Resolver,
) -> Option<Vec<SceneObject>> {
    let pool = resolver.candidates(&reference.description, objects);
    if pool.len() < 2 || reference.ordinal.is_some() {
        return None;
    }
    // Adjectives only: "light" in "the light by the bed" is the object.
    let adjectives = &spoken[..spoken.len().saturating_sub(1)];
    let fits: Vec<(usize, f64)> = if let Some(word) = adjectives.iter().find(|w| colour_fit(w, [0.0; 3]).is_some()) {
        pool.iter()
            .filter_map(|&i| colors.get(&objects[i].id).and_then(|c| colour_fit(word, *c)).map(|f| (i, f)))
            .collect()
    } else {
        let word = adjectives.iter().find(|w| shape_fit(w, &objects[pool[0]]).is_some())?;
        pool.iter().filter_map(|&i| shape_fit(word, &objects[i]).map(|f| (i, f))).collect()
    };
    if fits.len() < pool.len() {
        return None;
    }
    let best = fits.iter().map(|(_, f)| *f).fold(f64::NEG_INFINITY, f64::max);
    let drop: Vec<usize> = fits.iter().filter(|(_, f)| *f < best - COLOUR_MARGIN).map(|(i, _)| *i).collect();
    if drop.is_empty() {
        return None;
    }
    Some(objects.iter().enumerate().filter(|(i, _)| !drop.contains(i)).map(|(_, o)| o.clone()).collect())
}

/// How far behind the looked-at point the speaker is put, so that the resolver's bearings
/// order objects by their sideways offset across the line of sight (a picture of the room, not
/// a fan of angles around a point among the objects).
const SPEAKER_BACKOFF_M: f64 = 50.0;

/// Where the speaker of a referring expression looks from. The speaker stands in the room and
/// looks at the objects of the target class: from the given viewer's position towards their
/// centre; "facing the window, ..." looks from their centre towards the window instead. The
/// returned viewer stands [`SPEAKER_BACKOFF_M`] behind the looked-at objects along that line,
/// so "left / right / leftmost" compare sideways offsets across the line of sight.
fn speaker_view(
    reference: &Reference,
    facing: Option<&Reference>,
    objects: &[SceneObject],
    viewer: &Viewpoint,
    resolver: &Resolver,
) -> Viewpoint {
    let targets = resolver.candidates(&reference.description, objects);
    if targets.is_empty() {
        return *viewer;
    }
    let n = targets.len() as f64;
    let mut centre = [0.0f64; 3];
    for &i in &targets {
        for k in 0..3 {
            centre[k] += objects[i].center[k] / n;
        }
    }
    // What the speaker faces: all instances of a plain description (their centre), or the one a
    // qualified description resolves to; the target class itself means "facing them".
    let faced: Vec<usize> = match facing {
        Some(view) if view.ordinal.is_none() && view.relations.is_empty() => {
            resolver.candidates(&view.description, objects)
        }
        Some(view) => resolver
            .resolve(view, objects, viewer)
            .ok()
            .and_then(|seen| objects.iter().position(|o| o.id == seen.id))
            .into_iter()
            .collect(),
        None => Vec::new(),
    };
    let faced_centre = if faced.is_empty() || faced.iter().any(|i| targets.contains(i)) {
        centre
    } else {
        let m = faced.len() as f64;
        let mut c = [0.0f64; 3];
        for &i in &faced {
            for k in 0..3 {
                c[k] += objects[i].center[k] / m;
            }
        }
        c
    };
    let room = viewer.position;
    let from = if (faced_centre[0] - room[0]).hypot(faced_centre[1] - room[1]) > 0.5 { room } else { centre };
    let to = faced_centre;
    let (dx, dy) = (to[0] - from[0], to[1] - from[1]);
    let len = dx.hypot(dy);
    if len < 1e-6 || !len.is_finite() {
        return *viewer;
    }
    let (ux, uy) = (dx / len, dy / len);
    Viewpoint {
        position: [centre[0] - ux * SPEAKER_BACKOFF_M, centre[1] - uy * SPEAKER_BACKOFF_M, viewer.position[2]],
        yaw_rad: uy.atan2(ux),
    }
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
                let viewer = crate::viewer_at_centroid(&scene.objects);
                ground_with_colors(&case.utterance, &scene.objects, &scene.colors, &viewer, parser, resolver)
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
