//! Language navigation queries with ground-truth targets, derived from a scene's geometry.
//!
//! A query is emitted only when its answer is unambiguous with a margin (the runner-up is clearly
//! worse), so any reasonable reading of the words picks the same object. Egocentric words
//! ("from the left") are measured from the robot's start pose with the convention of
//! `llm_bridge::scene::Viewpoint` (bearing positive to the left); ordinal queries are emitted only
//! when the order by bearing and the order by lateral offset agree.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::Path;

use crate::truth::{SceneTruth, TruthObject, Viewpoint};
use crate::SynthError;

/// What a query exercises (the breakdown rows of the report).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum QueryKind {
    /// "go to the sofa": a class with one instance.
    Plain,
    /// "go to the couch": a synonym of a one-instance class.
    Synonym,
    /// "the second chair from the left", from the start view.
    Ordinal,
    /// "the chair closest to the sofa".
    Closest,
    /// "the chair farthest from the bed".
    Farthest,
    /// "the chair between the table and the sofa".
    Between,
    /// "the lamp next to the sofa".
    NextTo,
    /// "the bottle on the table".
    On,
    /// "go to the sofa, then to the bed".
    MultiStep,
}

impl QueryKind {
    /// Name used in tables and JSON.
    pub fn name(self) -> &'static str {
        match self {
            QueryKind::Plain => "plain",
            QueryKind::Synonym => "synonym",
            QueryKind::Ordinal => "ordinal",
            QueryKind::Closest => "closest",
            QueryKind::Farthest => "farthest",
            QueryKind::Between => "between",
            QueryKind::NextTo => "next_to",
            QueryKind::On => "on",
            QueryKind::MultiStep => "multi_step",
        }
    }
}

/// One navigation goal of a query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QueryStep {
    /// The noun phrase of the step ("the second chair from the left").
    pub phrase: String,
    /// Class of the target.
    pub label: String,
    /// Acceptable targets (truth instance ids); one for every generated query.
    pub target_ids: Vec<u32>,
    /// Kind of the phrase itself (for multi-step queries: of this step).
    pub kind: QueryKind,
}

/// A command and its expected targets, step by step.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Query {
    /// Stable id within the scene (`q00`, `q01`, ...).
    pub id: String,
    /// The command text.
    pub text: String,
    /// What it exercises.
    pub kind: QueryKind,
    /// Goals in order.
    pub steps: Vec<QueryStep>,
}

/// Everything `queries.json` holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QuerySet {
    /// Scene name.
    pub scan_id: String,
    /// Generator seed.
    pub seed: u64,
    /// The viewpoint of egocentric words.
    pub start: Viewpoint,
    /// The queries.
    pub queries: Vec<Query>,
}

impl QuerySet {
    /// Reads `queries.json`.
    pub fn load(path: &Path) -> Result<Self, SynthError> {
        let text = std::fs::read_to_string(path).map_err(SynthError::io(path))?;
        serde_json::from_str(&text).map_err(SynthError::json(path))
    }

    /// Writes `queries.json`.
    pub fn save(&self, path: &Path) -> Result<(), SynthError> {
        let text = serde_json::to_string_pretty(self).map_err(SynthError::json(path))?;
        std::fs::write(path, text + "\n").map_err(SynthError::io(path))
    }
}

/// Synonyms the query set uses for one-instance classes.
pub const SYNONYMS: &[(&str, &str)] = &[
    ("sofa", "couch"),
    ("tv", "television"),
    ("table", "dining table"),
    ("shelf", "bookshelf"),
    ("plant", "potted plant"),
];

/// Position of a point in the start viewer's frame (x forward, y left), m.
pub fn viewer_xy(start: &Viewpoint, p: [f64; 3]) -> [f64; 2] {
    let dx = p[0] - start.position[0];
    let dy = p[1] - start.position[1];
    let (s, c) = start.yaw_rad.sin_cos();
    [c * dx + s * dy, -s * dx + c * dy]
}

/// Bearing of a point from the start, positive to the left, rad.
pub fn bearing_rad(start: &Viewpoint, p: [f64; 3]) -> f64 {
    let v = viewer_xy(start, p);
    v[1].atan2(v[0])
}

fn dist_xy(a: [f64; 3], b: [f64; 3]) -> f64 {
    (a[0] - b[0]).hypot(a[1] - b[1])
}

/// Gap between two objects' 2D boxes, m (0 when they overlap).
pub fn box_gap_xy_m(a: &TruthObject, b: &TruthObject) -> f64 {
    let gx = (a.aabb_min[0] - b.aabb_max[0]).max(b.aabb_min[0] - a.aabb_max[0]).max(0.0);
    let gy = (a.aabb_min[1] - b.aabb_max[1]).max(b.aabb_min[1] - a.aabb_max[1]).max(0.0);
    gx.hypot(gy)
}

/// Whether `t` rests on `a`: its centre lies over `a`'s footprint and its bottom is within `a`'s
/// height range (on top, or on an inner board of a shelf).
pub fn is_on(t: &TruthObject, a: &TruthObject) -> bool {
    let c = t.center;
    let over = c[0] > a.aabb_min[0] && c[0] < a.aabb_max[0] && c[1] > a.aabb_min[1] && c[1] < a.aabb_max[1];
    let z = t.aabb_min[2];
    over && z > a.aabb_min[2] + 0.1 && z < a.aabb_max[2] + 0.03 && t.aabb_max[2] > a.aabb_min[2]
}

/// Distance from `p` to the segment `a`-`b` in the floor plane and the projection parameter.
fn segment_distance(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> (f64, f64) {
    let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
    let len2 = abx * abx + aby * aby;
    if len2 < 1e-12 {
        return (dist_xy(p, a), 0.0);
    }
    let s = ((p[0] - a[0]) * abx + (p[1] - a[1]) * aby) / len2;
    let sc = s.clamp(0.0, 1.0);
    let q = [a[0] + abx * sc, a[1] + aby * sc, 0.0];
    ((p[0] - q[0]).hypot(p[1] - q[1]), s)
}

fn ordinal_word(i: usize) -> &'static str {
    ["first", "second", "third", "fourth", "fifth"].get(i).copied().unwrap_or("next")
}

struct Candidate {
    phrase: String,
    label: String,
    target: u32,
    kind: QueryKind,
    /// How clear the answer is (larger = clearer), to choose among many.
    margin: f64,
}

/// Builds the query set of a scene. Deterministic in the truth (templates are drawn from a
/// ChaCha stream of the scene seed).
pub fn generate_queries(truth: &SceneTruth) -> QuerySet {
    let mut by_label: BTreeMap<&str, Vec<&TruthObject>> = BTreeMap::new();
    for o in &truth.objects {
        by_label.entry(o.label.as_str()).or_default().push(o);
    }
    let unique: Vec<&TruthObject> = by_label.values().filter(|v| v.len() == 1).map(|v| v[0]).collect();
    let multi: Vec<(&str, &Vec<&TruthObject>)> =
        by_label.iter().filter(|(_, v)| v.len() > 1).map(|(k, v)| (*k, v)).collect();
    let start = truth.start;
    let mut c: Vec<Candidate> = Vec::new();

    for o in &unique {
        c.push(Candidate {
            phrase: format!("the {}", o.label),
            label: o.label.clone(),
            target: o.id,
            kind: QueryKind::Plain,
            margin: 1.0,
        });
        if let Some((_, syn)) = SYNONYMS.iter().find(|(l, s)| *l == o.label && s != l) {
            c.push(Candidate {
                phrase: format!("the {syn}"),
                label: o.label.clone(),
                target: o.id,
                kind: QueryKind::Synonym,
                margin: 1.0,
            });
        }
    }

    for (label, objs) in &multi {
        // Ordinals: every instance in front (within ±80°), orders by bearing and by lateral
        // offset agree, neighbours at least 4° and 0.3 m apart.
        let mut v: Vec<(f64, f64, u32)> =
            objs.iter().map(|o| (bearing_rad(&start, o.center), viewer_xy(&start, o.center)[1], o.id)).collect();
        let in_front = v.iter().all(|(b, _, _)| b.abs() < 80f64.to_radians());
        v.sort_by(|a, b| b.0.total_cmp(&a.0)); // leftmost (largest bearing) first
        let lateral_agrees = v.windows(2).all(|p| p[0].1 > p[1].1 + 0.3 && p[0].0 > p[1].0 + 4f64.to_radians());
        if in_front && lateral_agrees {
            let n = v.len();
            for i in 0..n.min(3) {
                let phrase = if i == 0 {
                    format!("the leftmost {label}")
                } else {
                    format!("the {} {label} from the left", ordinal_word(i))
                };
                c.push(Candidate {
                    phrase,
                    label: label.to_string(),
                    target: v[i].2,
                    kind: QueryKind::Ordinal,
                    margin: 1.0 - 0.1 * i as f64,
                });
            }
            for i in 0..n.min(2) {
                let phrase = if i == 0 {
                    format!("the rightmost {label}")
                } else {
                    format!("the {} {label} from the right", ordinal_word(i))
                };
                c.push(Candidate {
                    phrase,
                    label: label.to_string(),
                    target: v[n - 1 - i].2,
                    kind: QueryKind::Ordinal,
                    margin: 0.9 - 0.1 * i as f64,
                });
            }
        }

        for a in &unique {
            // Closest / farthest by centre distance in the floor plane.
            let mut d: Vec<(f64, u32)> = objs.iter().map(|o| (dist_xy(o.center, a.center), o.id)).collect();
            d.sort_by(|x, y| x.0.total_cmp(&y.0));
            if let [first, second, ..] = d.as_slice() {
                if second.0 - first.0 >= 0.5 && second.0 >= 1.3 * first.0 {
                    c.push(Candidate {
                        phrase: format!("the {label} closest to the {}", a.label),
                        label: label.to_string(),
                        target: first.1,
                        kind: QueryKind::Closest,
                        margin: second.0 - first.0,
                    });
                }
            }
            if let [.., second, last] = d.as_slice() {
                if last.0 - second.0 >= 0.5 && last.0 >= 1.2 * second.0 {
                    c.push(Candidate {
                        phrase: format!("the {label} farthest from the {}", a.label),
                        label: label.to_string(),
                        target: last.1,
                        kind: QueryKind::Farthest,
                        margin: last.0 - second.0,
                    });
                }
            }
            // Next to: one instance within 0.5 m of the anchor's box, every other beyond 1 m.
            let mut g: Vec<(f64, u32)> = objs.iter().map(|o| (box_gap_xy_m(o, a), o.id)).collect();
            g.sort_by(|x, y| x.0.total_cmp(&y.0));
            if let [first, second, ..] = g.as_slice() {
                if first.0 <= 0.5 && second.0 >= 1.0 && !objs.iter().any(|o| o.id == first.1 && is_on(o, a)) {
                    c.push(Candidate {
                        phrase: format!("the {label} next to the {}", a.label),
                        label: label.to_string(),
                        target: first.1,
                        kind: QueryKind::NextTo,
                        margin: second.0 - first.0,
                    });
                }
            }
        }

        // On: exactly one instance rests on an object of some class; the anchor class may have
        // several instances as long as the pair is unique.
        for (alabel, anchors) in &by_label {
            if alabel == label {
                continue;
            }
            let on: Vec<u32> = objs.iter().filter(|o| anchors.iter().any(|a| is_on(o, a))).map(|o| o.id).collect();
            if let [only] = on.as_slice() {
                c.push(Candidate {
                    phrase: format!("the {label} on the {alabel}"),
                    label: label.to_string(),
                    target: *only,
                    kind: QueryKind::On,
                    margin: 1.0,
                });
            }
        }

        // Between two one-instance anchors.
        for (i, a) in unique.iter().enumerate() {
            for b in unique.iter().skip(i + 1) {
                let mut s: Vec<(f64, u32)> = objs
                    .iter()
                    .map(|o| {
                        let (dist, t) = segment_distance(o.center, a.center, b.center);
                        let inside = (0.15..=0.85).contains(&t);
                        (if inside { dist } else { f64::INFINITY }, o.id)
                    })
                    .collect();
                s.sort_by(|x, y| x.0.total_cmp(&y.0));
                let seg_len = dist_xy(a.center, b.center);
                if let [first, second, ..] = s.as_slice() {
                    if first.0 <= 0.5 && first.0 <= 0.25 * seg_len && second.0 >= first.0 + 0.6 {
                        c.push(Candidate {
                            phrase: format!("the {label} between the {} and the {}", b.label, a.label),
                            label: label.to_string(),
                            target: first.1,
                            kind: QueryKind::Between,
                            margin: (second.0 - first.0).min(10.0),
                        });
                    }
                }
            }
        }
    }

    // Keep at most four per relation kind, the clearest first; plain, synonym, ordinal all.
    let mut per_kind: BTreeMap<QueryKind, Vec<Candidate>> = BTreeMap::new();
    for cand in c {
        per_kind.entry(cand.kind).or_default().push(cand);
    }
    let mut singles: Vec<Candidate> = Vec::new();
    for (kind, mut v) in per_kind {
        let cap = match kind {
            QueryKind::Plain | QueryKind::Synonym | QueryKind::Ordinal => usize::MAX,
            _ => 4,
        };
        v.sort_by(|a, b| b.margin.total_cmp(&a.margin).then(a.phrase.cmp(&b.phrase)));
        v.truncate(cap);
        singles.extend(v);
    }

    let mut rng = ChaCha8Rng::seed_from_u64(truth.seed);
    rng.set_stream(2);
    let verbs = ["go to", "navigate to", "take me to", "drive to", "move to"];
    let mut queries = Vec::new();
    for s in &singles {
        let verb = verbs[rng.random_range(0..verbs.len())];
        queries.push(Query {
            id: String::new(),
            text: format!("{verb} {}", s.phrase),
            kind: s.kind,
            steps: vec![QueryStep {
                phrase: s.phrase.clone(),
                label: s.label.clone(),
                target_ids: vec![s.target],
                kind: s.kind,
            }],
        });
    }

    // Multi-step: three commands chaining two or three distinct targets.
    if singles.len() >= 3 {
        let plain: Vec<usize> = (0..singles.len()).filter(|&i| singles[i].kind == QueryKind::Plain).collect();
        let other: Vec<usize> = (0..singles.len()).filter(|&i| singles[i].kind != QueryKind::Plain).collect();
        let mut combos: Vec<Vec<usize>> = Vec::new();
        if plain.len() >= 2 {
            let a = plain[rng.random_range(0..plain.len())];
            let b = plain.iter().copied().find(|&p| p != a && singles[p].target != singles[a].target);
            if let Some(b) = b {
                combos.push(vec![a, b]);
            }
        }
        for n_steps in [2usize, 3] {
            let mut pick = Vec::new();
            for _ in 0..20 {
                if pick.len() == n_steps {
                    break;
                }
                let pool = if pick.len() % 2 == 0 && !other.is_empty() { &other } else { &plain };
                if pool.is_empty() {
                    break;
                }
                let i = pool[rng.random_range(0..pool.len())];
                let last_target = pick.last().map(|&j: &usize| singles[j].target);
                // Egocentric words after the first step would depend on where the robot stopped;
                // the truth is measured from the start, so ordinals only lead.
                let egocentric_later = !pick.is_empty() && singles[i].kind == QueryKind::Ordinal;
                if !pick.contains(&i) && last_target != Some(singles[i].target) && !egocentric_later {
                    pick.push(i);
                }
            }
            if pick.len() == n_steps {
                combos.push(pick);
            }
        }
        for combo in combos {
            let phrases: Vec<&str> = combo.iter().map(|&i| singles[i].phrase.as_str()).collect();
            let text = match phrases.as_slice() {
                [a, b] => format!("go to {a}, then to {b}"),
                [a, b, c3] => format!("first go to {a}, then to {b}, and finally to {c3}"),
                _ => continue,
            };
            let steps = combo
                .iter()
                .map(|&i| QueryStep {
                    phrase: singles[i].phrase.clone(),
                    label: singles[i].label.clone(),
                    target_ids: vec![singles[i].target],
                    kind: singles[i].kind,
                })
                .collect();
            queries.push(Query { id: String::new(), text, kind: QueryKind::MultiStep, steps });
        }
    }
    for (i, q) in queries.iter_mut().enumerate() {
        q.id = format!("q{i:02}");
    }
    QuerySet { scan_id: truth.scan_id.clone(), seed: truth.seed, start, queries }
}
