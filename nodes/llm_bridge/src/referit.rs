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
    ("ground", &["floor"]),
    ("table", &["table", "desk", "coffee table", "end table"]),
    ("bag", &["bag", "backpack", "messenger bag", "purse", "suitcase"]),
    ("backpack", &["backpack", "bag"]),
    ("radiator", &["radiator", "heater"]),
    ("armchair", &["armchair", "sofa chair", "chair"]),
    ("nightstand", &["nightstand", "end table", "dresser"]),
    ("end table", &["end table", "nightstand", "coffee table", "table"]),
    ("coffee table", &["coffee table", "end table", "table"]),
    ("clothes", &["clothes", "clothing", "jacket", "coat"]),
    ("jacket", &["jacket", "coat", "clothes", "clothing"]),
    ("coat", &["coat", "jacket", "clothes", "clothing"]),
    ("shirt", &["clothes", "clothing"]),
    ("mat", &["mat", "rug", "yoga mat"]),
    ("blanket", &["blanket", "comforter"]),
    ("comforter", &["blanket", "comforter"]),
    ("duvet", &["blanket", "comforter"]),
    ("stall", &["bathroom stall", "bathroom stall door"]),
    ("phone", &["telephone"]),
    ("curtain", &["curtain", "curtains", "shower curtain", "blinds"]),
    ("blinds", &["blinds", "curtain"]),
    ("railing", &["rail", "stair rail", "bar", "grab bar"]),
    ("rail", &["rail", "bar", "grab bar", "stair rail"]),
    ("bar", &["bar", "rail", "grab bar"]),
    ("bench", &["bench", "ottoman", "seat"]),
    ("ottoman", &["ottoman", "footrest", "stool", "bench"]),
    ("footstool", &["ottoman", "footrest", "stool"]),
    ("container", &["container", "box", "bin", "storage bin"]),
    ("crate", &["crate", "box"]),
    ("washer", &["washing machine", "washing machines"]),
    ("dryer", &["clothes dryers", "washing machine"]),
    ("artwork", &["picture", "poster"]),
    ("art", &["picture", "poster"]),
    ("sign", &["sign", "poster"]),
    ("outlet", &["power outlet"]),
    ("socket", &["power outlet"]),
    ("switch", &["light switch"]),
    ("mug", &["cup"]),
    ("soap", &["soap dispenser", "soap dish", "soap"]),
    ("paper towel", &["paper towel dispenser", "paper towel roll"]),
    ("vanity", &["bathroom vanity", "sink"]),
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

/// A scene label for a description that matches nothing, by the general fallbacks in order:
/// a kindred word ([`KINDRED`]), the first scene label the phrase mentions ("desk in a
/// cubicle" → "desk", "floral chair" → "chair"), a kindred word of one of its words, or a label
/// one letter away from one of its words (a typo: "toiletr" → "toilet").
fn repair_description(description: &str, objects: &[SceneObject], resolver: &Resolver) -> Option<String> {
    if let Some(label) = kindred_label(description, objects, resolver) {
        return Some(label);
    }
    let words = crate::parser::tokenize(description);
    // A label heads the phrase only where no noun follows it: "toilet" in "toilet paper" is a
    // modifier, "desk" in "desk in a cubicle" the head.
    let head = label_mentions(description, objects).into_iter().find(|(pos, label)| {
        let end = pos + normalize_phrase(label).split(' ').count();
        words.get(end).is_none_or(|w| FUNCTION_WORDS.contains(&w.as_str()) || !w.chars().all(char::is_alphanumeric))
    });
    if let Some((_, label)) = head {
        return Some(label);
    }
    if let Some(label) = words.iter().rev().find_map(|w| kindred_label(w, objects, resolver)) {
        return Some(label);
    }
    typo_label(&words, objects).or_else(|| compound_label(&words, objects))
}

/// The one-word scene label that ends a longer written-together word of the phrase
/// ("barstool" → "stool", "floorlamp" → "lamp"), the last such word first.
fn compound_label(words: &[String], objects: &[SceneObject]) -> Option<String> {
    words.iter().rev().find_map(|w| {
        objects
            .iter()
            .find(|o| {
                let l = normalize_phrase(&o.label);
                !l.contains(' ') && l.len() >= 4 && w.len() > l.len() + 2 && w.ends_with(&l)
            })
            .map(|o| o.label.clone())
    })
}

/// Prepositions, conjunctions, determiners and relative words: what may follow the head noun
/// of a noun phrase.
const FUNCTION_WORDS: &[&str] = &[
    "in", "on", "at", "of", "with", "and", "or", "near", "by", "to", "from", "under", "over", "next", "behind",
    "above", "below", "beside", "between", "that", "which", "who", "where", "is", "are", "the", "a", "an", "this",
    "its", "inside", "against", "across", "facing", "closest", "nearest", "farthest", "furthest", "for", "but", "not",
];

/// The scene label (of one word) within one edit of one of `words`, for words of at least
/// [`TYPO_MIN_LEN`] letters; the last such word wins (the head noun ends an English noun phrase).
fn typo_label(words: &[String], objects: &[SceneObject]) -> Option<String> {
    words.iter().rev().filter(|w| w.chars().count() >= TYPO_MIN_LEN).find_map(|w| {
        let w = normalize_phrase(w);
        objects
            .iter()
            .find(|o| {
                let l = normalize_phrase(&o.label);
                !l.contains(' ') && l != w && within_one_edit(&w, &l)
            })
            .map(|o| o.label.clone())
    })
}

/// Shortest word [`typo_label`] corrects: shorter words are too often other words.
const TYPO_MIN_LEN: usize = 5;

/// True when `a` becomes `b` by one inserted, deleted or substituted letter, or two swapped
/// neighbours.
fn within_one_edit(a: &str, b: &str) -> bool {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    if a.len().abs_diff(b.len()) > 1 {
        return false;
    }
    let prefix = a.iter().zip(&b).take_while(|(x, y)| x == y).count();
    let (ra, rb) = (&a[prefix..], &b[prefix..]);
    let suffix_eq = |x: &[char], y: &[char]| x == y;
    match ra.len().cmp(&rb.len()) {
        std::cmp::Ordering::Equal => {
            ra.is_empty()
                || suffix_eq(&ra[1..], &rb[1..])
                || (ra.len() >= 2 && ra[0] == rb[1] && ra[1] == rb[0] && suffix_eq(&ra[2..], &rb[2..]))
        }
        std::cmp::Ordering::Greater => suffix_eq(&ra[1..], rb),
        std::cmp::Ordering::Less => suffix_eq(ra, &rb[1..]),
    }
}

/// Remove relations (at any depth) whose anchors match nothing in the scene, after trying to
/// repair them ([`repair_description`]).
fn prune_unmatched(reference: &mut Reference, resolver: &Resolver, objects: &[SceneObject]) {
    for rel in &mut reference.relations {
        for anchor in anchors_mut(rel) {
            if !resolver.has_match(&anchor.description, objects) {
                if let Some(label) = repair_description(&anchor.description, objects, resolver) {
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
    let mut spoken: Vec<String> = crate::parser::tokenize(&reference.description);
    if let Some(cut) = cut_after_first_label(&reference.description, objects) {
        // Words after the noun the strict reading took for part of its name ("door in the
        // bathroom"): the lenient reading, which reads them as modifiers, when it names a class.
        match parser.parse_reference_lenient_with_view(utterance) {
            Ok((r, view))
                if resolver.has_match(&r.description, objects) && r.relations.len() > reference.relations.len() =>
            {
                spoken = crate::parser::tokenize(&r.description);
                reference = r;
                facing = view.or(facing);
            }
            _ => reference.description = cut,
        }
    }
    if !resolver.has_match(&reference.description, objects) {
        if let Some(label) = kindred_label(&reference.description, objects, resolver) {
            reference.description = label;
        }
    }
    if !resolver.has_match(&reference.description, objects) {
        if let Some(label) = repair_description(&reference.description, objects, resolver) {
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
    merge_later_sentences(&mut reference, utterance, objects, parser, resolver);
    if let Some(deictic) = deictic_target(utterance, &reference, objects, resolver) {
        reference = deictic;
    }
    others_mean_target(&mut reference);
    let room_middle = take_room_middle(&mut reference, resolver, objects);
    prune_unmatched(&mut reference, resolver, objects);
    lift_surface_relations(&mut reference, resolver, objects, viewer, parser.limits.max_relations);
    let words = crate::parser::tokenize(utterance);
    if said_isolated(&words) && reference.relations.len() < parser.limits.max_relations {
        // "the table by itself", "the box on its own": farthest from the rest of its class.
        let rest = Box::new(Reference::plain(reference.description.clone()));
        reference.relations.push(crate::program::Relation::Farthest { anchor: rest });
    }
    // What the speaker faces is repaired as anchors are ("facing the kitchen" → its cabinets).
    if let Some(view) = facing.as_mut() {
        if !resolver.has_match(&view.description, objects) {
            if let Some(label) = repair_description(&view.description, objects, resolver) {
                view.description = label;
            }
        }
        prune_unmatched(view, resolver, objects);
    }
    let viewer = speaker_view(&reference, facing.as_ref(), objects, viewer, resolver);
    let stacked = said_stack(&words, objects, resolver).then(|| stack_pool(&mut reference, &words, objects, resolver));
    let objects: &[SceneObject] = match &stacked {
        Some(Some(StackPick::Pool(pool))) => pool,
        Some(Some(StackPick::Middle(id))) => {
            return (Some(*id), GroundStatus::Ok, format!("#{id}: the middle one of the stack"));
        }
        _ => objects,
    };
    if let Some(found) = middle_one(&reference, &spoken, &words, objects, resolver) {
        return found;
    }
    let mut kept = colour_filter(&reference, &spoken, objects, colors, resolver);
    // "next to the brown table": colour and shape words of an anchor of another class keep the
    // anchor instances that fit them.
    for rel in &reference.relations {
        for anchor in rel.anchors() {
            let same_class = normalize_phrase(&anchor.description) == normalize_phrase(&reference.description);
            if same_class || !anchor.relations.is_empty() {
                continue;
            }
            let pool = kept.as_deref().unwrap_or(objects);
            let words = crate::parser::tokenize(&anchor.description);
            if let Some(fit) = colour_filter(anchor, &words, pool, colors, resolver) {
                kept = Some(fit);
            }
        }
    }
    if words.iter().any(|w| w == "corner" || w == "corners") && !resolver.has_match("corner", objects) {
        let pool = kept.as_deref().unwrap_or(objects);
        if let Some(near) = corner_filter(&reference, pool, resolver) {
            kept = Some(near);
        }
    }
    if room_middle {
        let pool = kept.as_deref().unwrap_or(objects);
        let plain = reference.relations.is_empty() && reference.ordinal.is_none();
        if let Some(near) = room_middle_filter(&reference, pool, resolver, plain) {
            kept = Some(near);
        }
    }
    if reference.relations.is_empty() {
        let pool = kept.as_deref().unwrap_or(objects);
        if let Some(id) = two_axis_pick(&reference, &words, pool, &viewer, resolver) {
            return (Some(id), GroundStatus::Ok, format!("#{id}: by side and depth in the speaker's view"));
        }
    }
    // "on the opposite side of the sink" is read as "on" an anchor "opposite side of the sink":
    // relations whose anchor names a side are the opposite reading's, not relations.
    let mut across = reference.clone();
    across.relations.retain(|r| {
        !r.anchors().iter().any(|a| {
            let d = normalize_phrase(&a.description);
            d.contains("opposite") || d.contains("side") || d.contains("across")
        })
    });
    if across.relations.is_empty() && reference.ordinal.is_none() {
        let pool = kept.as_deref().unwrap_or(objects);
        if let Some(id) = opposite_pick(&across, utterance, pool, resolver) {
            return (Some(id), GroundStatus::Ok, format!("#{id}: across the room from the anchor"));
        }
    }
    if reference.relations.is_empty() && reference.ordinal.is_none() {
        // Nothing understood tells the instances apart, but the utterance names other objects:
        // a landmark a speaker names is one the target is near.
        // Not one the words put at a distance ("farthest from", "away from", "across from").
        let target = normalize_phrase(&reference.description);
        let tokens = crate::parser::tokenize(utterance);
        let distant = |pos: usize| {
            tokens[pos.saturating_sub(3)..pos].iter().any(|w| {
                matches!(
                    w.as_str(),
                    "far" | "farthest" | "furthest" | "farther" | "further" | "away" | "opposite" | "across"
                )
            })
        };
        let landmark = label_mentions(utterance, objects).into_iter().find_map(|(pos, l)| {
            let n = normalize_phrase(&l);
            let fits = n != target && !n.ends_with(&target) && !target.ends_with(&n) && !SURFACES.contains(&n.as_str());
            (fits && !distant(pos)).then_some(l)
        });
        if let Some(l) = landmark {
            reference.relations.push(crate::program::Relation::Closest { anchor: Box::new(Reference::plain(l)) });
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

/// "the door across from the bed", "the door on the opposite side of the sink", "the towel
/// opposite the toilet": the candidate on the other side of the room's centre from the first
/// scene object named after "across / opposite / other side"; the most nearly opposite one
/// (by the angle at the room's centre). `None` without such words, anchor or candidates.
fn opposite_pick(reference: &Reference, utterance: &str, objects: &[SceneObject], resolver: &Resolver) -> Option<u32> {
    let tokens = crate::parser::tokenize(utterance);
    let at = tokens.iter().enumerate().position(|(k, w)| {
        w == "across" || w == "opposite" || (w == "other" && tokens.get(k + 1).is_some_and(|n| n == "side"))
    })?;
    let target = normalize_phrase(&reference.description);
    // The words after it, without "from" ("across from the bed" names the bed, not a view).
    let tail: Vec<&str> =
        tokens[at + 1..].iter().take(OPPOSITE_REACH).map(String::as_str).filter(|w| *w != "from").collect();
    let (_, anchor) =
        label_mentions(&tail.join(" "), objects).into_iter().find(|(_, l)| normalize_phrase(l) != target)?;
    let pool = resolver.candidates(&reference.description, objects);
    let anchors = resolver.candidates(&anchor, objects);
    if pool.len() < 2 || anchors.is_empty() {
        return None;
    }
    let c = room_centre_xy(objects)?;
    let n = anchors.len() as f64;
    let a = anchors.iter().fold([0.0, 0.0], |s, &i| [s[0] + objects[i].center[0] / n, s[1] + objects[i].center[1] / n]);
    let (ax, ay) = (a[0] - c[0], a[1] - c[1]);
    let cos = |i: usize| {
        let (tx, ty) = (objects[i].center[0] - c[0], objects[i].center[1] - c[1]);
        (tx * ax + ty * ay) / (tx.hypot(ty) * ax.hypot(ay)).max(1e-9)
    };
    let best =
        pool.iter().copied().min_by(|&x, &y| cos(x).partial_cmp(&cos(y)).unwrap_or(std::cmp::Ordering::Equal))?;
    Some(objects[best].id)
}

/// Most words between "across / opposite / other" and the anchor it names ("on the other side
/// of the room from the door").
const OPPOSITE_REACH: usize = 8;

/// Least spread of the candidates' heights for "upper / lower" to mean height rather than
/// depth in the view.
const VERTICAL_SPREAD_M: f64 = 0.3;

/// "the back right chair", "the chair in the lower left corner", "back pillow on the right":
/// a side word (left / right) with a depth word near it (back / rear / front; upper / lower,
/// which mean height when the candidates' heights differ, else far / near in the picture the
/// speaker sees). The pick is the candidate furthest along both axes (each scaled to the
/// candidates' spread); `None` without both words or with fewer than two candidates.
fn two_axis_pick(
    reference: &Reference,
    words: &[String],
    objects: &[SceneObject],
    viewer: &Viewpoint,
    resolver: &Resolver,
) -> Option<u32> {
    let side_at = words.iter().rposition(|w| matches!(w.as_str(), "left" | "right" | "leftmost" | "rightmost"))?;
    let side = if words[side_at].starts_with("left") { 1.0 } else { -1.0 };
    let near_side = |k: usize| k.abs_diff(side_at) <= 4;
    let depth_at = words.iter().enumerate().position(|(k, w)| {
        let next = words.get(k + 1).map(String::as_str);
        let prev = k.checked_sub(1).map(|p| words[p].as_str());
        near_side(k)
            && matches!(w.as_str(), "back" | "rear" | "front" | "upper" | "lower")
            && !matches!(next, Some("of" | "to" | "wall"))
            && prev != Some("in")
    })?;
    let pool = resolver.candidates(&reference.description, objects);
    if pool.len() < 2 {
        return None;
    }
    let far = if matches!(words[depth_at].as_str(), "back" | "rear" | "upper") { 1.0 } else { -1.0 };
    let heights: Vec<f64> = pool.iter().map(|&i| objects[i].center[2]).collect();
    let spread = |v: &[f64]| {
        v.iter().cloned().fold(f64::NEG_INFINITY, f64::max) - v.iter().cloned().fold(f64::INFINITY, f64::min)
    };
    let vertical = matches!(words[depth_at].as_str(), "upper" | "lower") && spread(&heights) > VERTICAL_SPREAD_M;
    let view: Vec<[f64; 2]> = pool.iter().map(|&i| viewer.to_viewer_xy(objects[i].center)).collect();
    let lateral: Vec<f64> = view.iter().map(|v| v[1]).collect();
    let depth: Vec<f64> = if vertical { heights } else { view.iter().map(|v| v[0]).collect() };
    let (sl, sd) = (spread(&lateral).max(1e-6), spread(&depth).max(1e-6));
    let score = |k: usize| side * lateral[k] / sl + far * depth[k] / sd;
    let best = (0..pool.len()).max_by(|&a, &b| score(a).partial_cmp(&score(b)).unwrap_or(std::cmp::Ordering::Equal))?;
    Some(objects[pool[best]].id)
}

/// "the box on top of the stack", "the bottom pillow of the pile": a stack named where no
/// object is labelled one.
fn said_stack(words: &[String], objects: &[SceneObject], resolver: &Resolver) -> bool {
    words.iter().any(|w| matches!(w.as_str(), "stack" | "stacks" | "pile" | "piles" | "pyramid" | "stacked"))
        && !resolver.has_match("stack", objects)
        && !resolver.has_match("pile", objects)
}

/// What a stack reading picks.
enum StackPick {
    /// The scene without the target-class instances that are not in a stack.
    Pool(Vec<SceneObject>),
    /// "the middle box in the stack": the instance in the middle by height.
    Middle(u32),
}

/// Most plan gap between two instances of one stack.
const STACK_GAP_M: f64 = 0.05;

/// The target-class instances resting on or under another one (footprints touching, heights
/// apart) form the stack. "top / upper / highest" and "bottom / lower / lowest" order it by
/// height (set as the ordinal when none is given), "middle" picks the middle one; `None` with
/// fewer than two stacked instances.
fn stack_pool(
    reference: &mut Reference,
    words: &[String],
    objects: &[SceneObject],
    resolver: &Resolver,
) -> Option<StackPick> {
    let pool = resolver.candidates(&reference.description, objects);
    let stacked: Vec<usize> = pool
        .iter()
        .copied()
        .filter(|&i| {
            pool.iter().any(|&j| {
                let (a, b) = (&objects[i], &objects[j]);
                j != i
                    && crate::resolve::dist3([a.center[0], a.center[1], 0.0], [b.center[0], b.center[1], 0.0])
                        < 0.5 * (a.size_m()[0].max(a.size_m()[1]) + b.size_m()[0].max(b.size_m()[1])) + STACK_GAP_M
                    && (a.center[2] - b.center[2]).abs() > 0.5 * a.size_m()[2].min(b.size_m()[2])
            })
        })
        .collect();
    if stacked.len() < 2 {
        return None;
    }
    let has = |ws: &[&str]| words.iter().any(|w| ws.contains(&w.as_str()));
    if reference.ordinal.is_none() && reference.relations.is_empty() {
        if has(&["middle", "center", "centre"]) {
            let mut by_height = stacked.clone();
            by_height.sort_by(|&a, &b| {
                objects[a].center[2].partial_cmp(&objects[b].center[2]).unwrap_or(std::cmp::Ordering::Equal)
            });
            return Some(StackPick::Middle(objects[by_height[by_height.len() / 2]].id));
        }
        let from = if has(&["top", "upper", "highest", "topmost"]) {
            Some(crate::program::OrdinalFrom::Highest)
        } else if has(&["bottom", "lower", "lowest", "bottommost"]) {
            Some(crate::program::OrdinalFrom::Lowest)
        } else {
            None
        };
        reference.ordinal = from.map(|from| crate::program::Ordinal { index: 1, from });
    }
    Some(StackPick::Pool(
        objects
            .iter()
            .enumerate()
            .filter(|(i, _)| !pool.contains(i) || stacked.contains(i))
            .map(|(_, o)| o.clone())
            .collect(),
    ))
}

/// "Dark chair. The one most in the middle of the room.": a later sentence about the target
/// (its description the target's, or no scene object: "the one", "it") adds its relations
/// (within the limit) and, when the target has none, its ordinal.
fn merge_later_sentences(
    reference: &mut Reference,
    utterance: &str,
    objects: &[SceneObject],
    parser: &RuleParser,
    resolver: &Resolver,
) {
    let tokens = crate::parser::tokenize(utterance);
    let target = normalize_phrase(&reference.description);
    for sentence in tokens.split(|w| matches!(w.as_str(), "." | "!" | "?")).skip(1).filter(|s| !s.is_empty()) {
        // "the one", "it": the target.
        let text: Vec<&str> = sentence
            .iter()
            .map(|w| if matches!(w.as_str(), "one" | "it") { reference.description.as_str() } else { w })
            .collect();
        let Ok(r) = parser.parse_reference_lenient(&text.join(" ")) else { continue };
        if normalize_phrase(&r.description) != target && resolver.has_match(&r.description, objects) {
            continue;
        }
        if reference.ordinal.is_none() {
            reference.ordinal = r.ordinal;
        }
        for rel in r.relations {
            if reference.relations.len() < parser.limits.max_relations {
                reference.relations.push(rel);
            }
        }
    }
}

/// "There is a table in front of this armchair", "a plant on the table by this armchair": the
/// demonstrative "this" marks the referred object inside the sentence. When "this" (not the
/// sentence's first word) is followed by a scene label other than the parsed target's, of
/// several instances, that label is the target, related to the parsed phrase by the inverse
/// relation ("X on this Y": Y supports X; "X under this Y": Y is above X; other relations:
/// Y is near X).
fn deictic_target(
    utterance: &str,
    reference: &Reference,
    objects: &[SceneObject],
    resolver: &Resolver,
) -> Option<Reference> {
    use crate::program::Relation as R;
    let tokens = crate::parser::tokenize(utterance);
    let this = tokens
        .iter()
        .enumerate()
        .skip(1)
        .find(|(k, w)| *w == "this" && !matches!(tokens[k - 1].as_str(), "." | "!" | "?"))?
        .0;
    let (_, label) = label_mentions(utterance, objects).into_iter().find(|(pos, _)| *pos > this && *pos <= this + 3)?;
    if normalize_phrase(&label) == normalize_phrase(&reference.description)
        || resolver.candidates(&label, objects).len() < 2
        || !resolver.has_match(&reference.description, objects)
    {
        return None;
    }
    let names = |r: &Reference| normalize_phrase(&r.description) == normalize_phrase(&label);
    let mut rest = reference.clone();
    let k = rest.relations.iter().position(|r| r.anchors().iter().any(|a| names(a)));
    let inverse = k.map(|k| rest.relations.remove(k));
    let anchor = Box::new(rest);
    let relation = match inverse {
        Some(R::On { .. }) => R::Supporting { anchor },
        Some(R::Supporting { .. }) => R::On { anchor },
        Some(R::Above { .. }) => R::Below { anchor },
        Some(R::Below { .. }) => R::Above { anchor },
        Some(R::Farthest { .. }) => R::Farthest { anchor },
        _ => R::Closest { anchor },
    };
    Some(Reference { description: label, ordinal: None, relations: vec![relation] })
}

/// Room surfaces: a relation after one of these ("the box on the floor under the tv") says
/// where the target is, not which floor.
const SURFACES: &[&str] = &["floor", "ground", "ceiling", "wall", "room"];

/// "the box on the floor under the tv", "the roll on the wall next to the toilet": the parser
/// attaches the second relation to the nearest noun, but a relation on an anchor that it
/// cannot select among (one instance, or a room surface) describes the target. Such anchors'
/// relations move up to the target (within the relation limit) where some instance of the
/// target has them ("the desk under the clock on the wall" keeps "on the wall" on the clock).
fn lift_surface_relations(
    reference: &mut Reference,
    resolver: &Resolver,
    objects: &[SceneObject],
    viewer: &Viewpoint,
    max: usize,
) {
    let holds_for_target = |rel: &crate::program::Relation| {
        let probe =
            Reference { description: reference.description.clone(), ordinal: None, relations: vec![rel.clone()] };
        !resolver.satisfying(&probe, objects, viewer).is_empty()
    };
    let mut lifted = Vec::new();
    let mut lift = |anchor: &mut Reference| {
        let (keep, up): (Vec<_>, Vec<_>) =
            std::mem::take(&mut anchor.relations).into_iter().partition(|r| !holds_for_target(r));
        anchor.relations = keep;
        lifted.extend(up);
    };
    for rel in &mut reference.relations {
        if matches!(rel, crate::program::Relation::Between { .. }) {
            continue;
        }
        for anchor in anchors_mut(rel) {
            if anchor.relations.is_empty() || anchor.ordinal.is_some() {
                continue;
            }
            let d = normalize_phrase(&anchor.description);
            let surface = SURFACES.iter().any(|s| d == *s || d.ends_with(&format!(" {s}")));
            if surface || resolver.candidates(&anchor.description, objects).len() < 2 {
                lift(anchor);
            }
        }
    }
    for rel in lifted {
        if reference.relations.len() < max {
            reference.relations.push(rel);
        }
    }
}

/// "the chair in the middle of the room": the parser reads "in the middle of" as "between";
/// with the room itself (not an object of the scene) as both ends it means "nearest the room's
/// centre". Removes those relations and says whether there was one.
fn take_room_middle(reference: &mut Reference, resolver: &Resolver, objects: &[SceneObject]) -> bool {
    use crate::program::Relation as R;
    let is_room = |r: &Reference| {
        let d = normalize_phrase(&r.description);
        (d == "room" || d.ends_with(" room")) && !resolver.has_match(&r.description, objects)
    };
    let before = reference.relations.len();
    reference.relations.retain(|rel| !matches!(rel, R::Between { a, b } if is_room(a) && is_room(b)));
    reference.relations.len() < before
}

/// Plan centre of the room: the middle of the box around all objects.
fn room_centre_xy(objects: &[SceneObject]) -> Option<[f64; 2]> {
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for o in objects {
        for k in 0..2 {
            lo[k] = lo[k].min(o.aabb_min[k]);
            hi[k] = hi[k].max(o.aabb_max[k]);
        }
    }
    (lo[0].is_finite() && hi[0].is_finite()).then(|| [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0])
}

/// Instances within this of the one nearest the room's centre count as "in the middle".
const ROOM_MIDDLE_MARGIN_M: f64 = 0.75;

/// The objects without the target-class instances clearly farther from the room's centre than
/// the nearest one (all but the nearest when `only_nearest`: nothing else tells them apart).
fn room_middle_filter(
    reference: &Reference,
    objects: &[SceneObject],
    resolver: &Resolver,
    only_nearest: bool,
) -> Option<Vec<SceneObject>> {
    let pool = resolver.candidates(&reference.description, objects);
    let centre = room_centre_xy(objects)?;
    let d = |o: &SceneObject| (o.center[0] - centre[0]).hypot(o.center[1] - centre[1]);
    let best = pool.iter().map(|&i| d(&objects[i])).fold(f64::INFINITY, f64::min);
    if pool.len() < 2 || !best.is_finite() {
        return None;
    }
    let margin = if only_nearest { 0.0 } else { ROOM_MIDDLE_MARGIN_M };
    let drop: Vec<usize> = pool.iter().copied().filter(|&i| d(&objects[i]) > best + margin).collect();
    Some(objects.iter().enumerate().filter(|(i, _)| !drop.contains(i)).map(|(_, o)| o.clone()).collect())
}

/// "by itself", "on its own", "alone", "isolated", "apart from the others": the target stands
/// apart from the rest of its class.
fn said_isolated(words: &[String]) -> bool {
    let w: Vec<&str> = words.iter().map(String::as_str).collect();
    w.iter().any(|x| matches!(*x, "alone" | "isolated" | "solitary" | "lone"))
        || w.windows(2).any(|p| matches!(p, ["by", "itself"] | ["by", "themselves"] | ["apart", "from"]))
        || w.windows(3).any(|p| matches!(p, ["on", "its", "own"] | ["on", "their", "own"]))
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
/// sentence end, "but" or "and"), and that phrase. A negated possession ("does not have a lamp
/// on it", "without a plant on it", "doesn't have ...") gives the phrase as "with ..."; a
/// negated verb ("does not lead into the bathroom") gives the words after "not"; modal
/// negations ("could not", "can't") are left alone.
fn split_negation(utterance: &str) -> (String, Option<String>) {
    let tokens = crate::parser::tokenize(utterance);
    let Some(k) = tokens
        .iter()
        .position(|w| matches!(w.as_str(), "not" | "isnt" | "arent" | "without" | "doesnt" | "dont" | "didnt"))
    else {
        return (utterance.to_string(), None);
    };
    let prev = k.checked_sub(1).map(|p| tokens[p].as_str());
    if tokens[k] == "not" && matches!(prev, Some("could" | "can" | "will" | "would")) {
        return (utterance.to_string(), None);
    }
    // "does not" / "doesn't": the auxiliary goes with the negation.
    let aux = tokens[k] == "not" && matches!(prev, Some("does" | "do" | "did"));
    let verbal = aux || matches!(tokens[k].as_str(), "doesnt" | "dont" | "didnt");
    let mut from = k + 1;
    let possession = if tokens[k] == "without" {
        true
    } else if verbal && matches!(tokens.get(from).map(String::as_str), Some("have" | "has" | "hold" | "contain")) {
        from += 1;
        true
    } else {
        false
    };
    let end = tokens[from..]
        .iter()
        .position(|w| matches!(w.as_str(), "," | "." | ";" | "!" | "?" | "but" | "and"))
        .map_or(tokens.len(), |e| from + e);
    if end == from {
        return (utterance.to_string(), None);
    }
    let said = tokens[from..end].join(" ");
    let phrase = if possession { format!("with {said}") } else { said };
    let start = if aux { k - 1 } else { k };
    let rest: Vec<&str> = tokens[..start].iter().chain(&tokens[end..]).map(String::as_str).collect();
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
    // "alongside the toilet, not over it": "it" is the kept phrase's (last) anchor; in "with a
    // lamp next to it" it is the target itself and stays.
    let last_anchor = reference.relations.last().and_then(|r| r.anchors().first().map(|a| a.description.clone()));
    let phrase = match last_anchor {
        Some(anchor) if !phrase.starts_with("with ") => crate::parser::tokenize(phrase)
            .into_iter()
            .map(|w| if matches!(w.as_str(), "it" | "them") { format!("the {anchor}") } else { w })
            .collect::<Vec<_>>()
            .join(" "),
        _ => phrase.to_string(),
    };
    let phrase = phrase.as_str();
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
/// nearest the centre (in plan) of the three or more that match; of two, the one nearer the
/// room's centre.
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
    if pool.len() < 2 {
        return None;
    }
    let n = pool.len() as f64;
    // Of three or more, the middle one among them; of two, neither is between the other: the
    // one nearer the middle of the room.
    let (cx, cy) = if pool.len() >= 3 {
        pool.iter().fold((0.0, 0.0), |(x, y), &i| (x + objects[i].center[0] / n, y + objects[i].center[1] / n))
    } else {
        let c = room_centre_xy(objects)?;
        (c[0], c[1])
    };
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
