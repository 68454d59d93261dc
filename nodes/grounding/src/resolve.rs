//! Resolving a [`Reference`] to one object instance of the scene: label matching, spatial
//! relations (Sr3D semantics) and egocentric ordinals.

use crate::matcher::{LabelMatcher, Matcher};
use crate::program::{OrdinalFrom, Reference, Relation};
use crate::scene::{SceneObject, Viewpoint};
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// The instance a reference resolved to, and a one-line human reason.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Resolved {
    /// Instance id in the scene.
    pub id: u32,
    /// Why this one ("chair #5: 2nd from the left of 3").
    pub why: String,
}

/// Why a reference did not resolve to exactly one instance.
#[derive(Debug, Clone, PartialEq, Error, Serialize, Deserialize)]
pub enum ResolveError {
    /// Nothing in the scene matches the description.
    #[error("no instance matches '{description}'")]
    NoMatch {
        /// The description as given.
        description: String,
    },
    /// Several instances fit equally well; the user must say which.
    #[error("which {description}? candidates: {}", format_candidates(.candidates))]
    Ambiguous {
        /// The description as given.
        description: String,
        /// (id, "label at (x, y)") of each candidate.
        candidates: Vec<(u32, String)>,
    },
    /// Instances match the description but none has the relation asked for.
    #[error("no {description} is {relation} the {anchor}")]
    RelationUnsatisfied {
        /// The target description.
        description: String,
        /// The relation name, in words.
        relation: String,
        /// The anchor description.
        anchor: String,
    },
    /// An ordinal that names no position among the matching instances: past their number, 0,
    /// negative or absurd ("the twentieth chair" of five). Answered with the count, never a
    /// clamped pick.
    #[error("{}", ordinal_question(.description, *.index, *.count, .candidates))]
    OrdinalOutOfRange {
        /// The description as given.
        description: String,
        /// The ordinal asked for (0 for one that names no position: "-3rd", "1e9th").
        index: u32,
        /// How many match.
        count: usize,
        /// (id, "label at (x, y)") of each matching instance.
        candidates: Vec<(u32, String)>,
    },
    /// Two references of one step ("between the chair and the chair") are the same instance.
    #[error("'{first}' and '{second}' are the same {label} (#{id}); which two things do you mean?")]
    SameInstanceTwice {
        /// The first description.
        first: String,
        /// The second description.
        second: String,
        /// The instance both resolved to.
        id: u32,
        /// Its label.
        label: String,
    },
}

impl ResolveError {
    /// True when the user can answer it (which one, which two): a robot asks back
    /// (NEEDS_CLARIFICATION) instead of failing.
    pub fn needs_clarification(&self) -> bool {
        matches!(self, Self::Ambiguous { .. } | Self::OrdinalOutOfRange { .. } | Self::SameInstanceTwice { .. })
    }

    /// The instances the user can choose from, when [`Self::needs_clarification`].
    pub fn candidates(&self) -> &[(u32, String)] {
        match self {
            Self::Ambiguous { candidates, .. } | Self::OrdinalOutOfRange { candidates, .. } => candidates,
            _ => &[],
        }
    }
}

/// "there are only 5 chairs (asked for number 20); which one? candidates: ...".
fn ordinal_question(description: &str, index: u32, count: usize, candidates: &[(u32, String)]) -> String {
    let asked = match index {
        0 => "that ordinal names no position".to_string(),
        n => format!("asked for number {n}"),
    };
    let what = match count {
        0 => format!("there is no {description}"),
        1 => format!("there is only 1 {description}"),
        n => format!("there are only {n} {}", plural(description)),
    };
    if candidates.is_empty() {
        format!("{what} ({asked})")
    } else {
        format!("{what} ({asked}); which one? candidates: {}", format_candidates(candidates))
    }
}

/// English plural of a noun phrase's last word ("chair" -> "chairs", "box" -> "boxes",
/// "shelf unit" -> "shelf units"); already plural words stay.
pub fn plural(description: &str) -> String {
    let d = description.trim();
    let last = d.rsplit(' ').next().unwrap_or(d);
    let vowel_before_y = last.len() >= 2 && matches!(last.as_bytes()[last.len() - 2], b'a' | b'e' | b'i' | b'o' | b'u');
    if last.ends_with("ss") || ["x", "z", "ch", "sh"].iter().any(|e| last.ends_with(e)) {
        format!("{d}es")
    } else if last.ends_with('s') {
        d.to_string()
    } else if last.ends_with('y') && !vowel_before_y {
        format!("{}ies", &d[..d.len() - 1])
    } else {
        format!("{d}s")
    }
}

/// Most candidates an ordinal question lists (in the ordinal's order).
const MAX_LISTED_CANDIDATES: usize = 10;

fn format_candidates(candidates: &[(u32, String)]) -> String {
    candidates.iter().map(|(id, what)| format!("#{id} {what}")).collect::<Vec<_>>().join(", ")
}

/// What to do when several instances fit and nothing in the command tells them apart.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum AmbiguityPolicy {
    /// Answer [`ResolveError::Ambiguous`] naming the candidates (for a robot: ask, never guess).
    Ask,
    /// Pick the best-scoring candidate (for ReferIt3D evaluation, which always wants an answer).
    BestGuess,
}

/// How "left of / right of" is read for an anchor with an intrinsic front.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SideConvention {
    /// As seen by someone facing the anchor's front (Sr3D's "facing the front of X, ... left").
    ObserverFacingFront,
    /// The anchor's own left (as if sitting in the chair).
    AnchorIntrinsic,
}

/// Resolver tuning; from `params/llm_bridge.yaml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResolverConfig {
    /// Ask or guess on ties.
    pub policy: AmbiguityPolicy,
    /// With `Ask`, a runner-up whose cost is within this of the best makes the answer ambiguous.
    pub tie_margin_m: f64,
    /// Vertical slack between the target's bottom and the anchor's top for "on".
    pub support_gap_m: f64,
    /// Slack for "above"/"below": how far the target may reach into the anchor's height.
    pub vertical_slack_m: f64,
    /// "between": cost per metre the target's projection falls outside the segment.
    pub between_off_segment_weight: f64,
    /// Reading of left/right for anchors with a front.
    pub side_convention: SideConvention,
    /// left/right/front/behind hold within this angle of the side's direction, seen from the
    /// anchor's centre (π/2 = the whole half-plane).
    pub side_sector_half_angle_rad: f64,
    /// How closest/farthest measure distance.
    pub distance: DistanceMeasure,
    /// "below" needs only the centres ordered and the target's top under the anchor's top, not
    /// the target clear of the anchor's box: "the box under the table" holds (a table's box
    /// reaches the floor). "above" always needs the target's centre over the anchor's top.
    pub loose_vertical: bool,
}

/// Distance between two objects for closest/farthest.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DistanceMeasure {
    /// Between box centres.
    Center,
    /// Between the boxes (0 when they overlap), ties broken by centre distance.
    Box,
}

impl Default for ResolverConfig {
    fn default() -> Self {
        ResolverConfig {
            policy: AmbiguityPolicy::Ask,
            tie_margin_m: 0.15,
            support_gap_m: 0.25,
            vertical_slack_m: 0.1,
            between_off_segment_weight: 2.0,
            side_convention: SideConvention::ObserverFacingFront,
            side_sector_half_angle_rad: std::f64::consts::FRAC_PI_3,
            distance: DistanceMeasure::Box,
            loose_vertical: true,
        }
    }
}

/// Anything that turns a reference into an instance; the executor only sees this.
pub trait InstanceResolver {
    /// Resolve `reference` among `objects` as seen from `viewer`.
    fn resolve(
        &self,
        reference: &Reference,
        objects: &[SceneObject],
        viewer: &Viewpoint,
    ) -> Result<Resolved, ResolveError>;

    /// True when at least one instance matches the description (ignoring relations); lets the
    /// executor reject a command whose later step names an absent object before moving.
    fn has_match(&self, description: &str, objects: &[SceneObject]) -> bool;
}

/// The built-in resolver: a [`Matcher`] for descriptions plus geometric relations.
pub struct Resolver {
    matcher: Box<dyn Matcher>,
    /// Tuning.
    pub config: ResolverConfig,
}

impl Default for Resolver {
    fn default() -> Self {
        Resolver::new(Box::new(LabelMatcher::default()), ResolverConfig::default())
    }
}

/// "facing": the anchor lies within 60° of the target's front direction.
const FACING_MIN_COS: f64 = 0.5;

/// Cost added for a relation that does not hold, so holding candidates always rank first.
const NOT_HOLDING_COST: f64 = 1000.0;

impl Resolver {
    /// A resolver with the given matcher and configuration.
    pub fn new(matcher: Box<dyn Matcher>, config: ResolverConfig) -> Self {
        Resolver { matcher, config }
    }

    /// The label-matching resolver with the given ambiguity policy and other defaults.
    pub fn with_policy(policy: AmbiguityPolicy) -> Self {
        Resolver::new(Box::new(LabelMatcher::default()), ResolverConfig { policy, ..ResolverConfig::default() })
    }

    /// Indices of the objects the description matches (best tier only).
    pub fn candidates(&self, description: &str, objects: &[SceneObject]) -> Vec<usize> {
        let scores = self.matcher.scores(description, objects);
        let best = scores.iter().cloned().fold(f32::NEG_INFINITY, f32::max);
        // Also catches NaN scores and an empty scene (best = -inf).
        if best.is_nan() || best < self.matcher.threshold() {
            return Vec::new();
        }
        let floor = (best - self.matcher.margin()).max(self.matcher.threshold());
        scores.iter().enumerate().filter(|(_, s)| **s >= floor).map(|(i, _)| i).collect()
    }

    /// Indices of the description's matches for which every relation of `reference` holds
    /// (its ordinal is not applied); empty when none does or an anchor matches nothing.
    pub fn satisfying(&self, reference: &Reference, objects: &[SceneObject], viewer: &Viewpoint) -> Vec<usize> {
        let mut anchor_sets = Vec::new();
        for relation in &reference.relations {
            let mut sets = Vec::new();
            for anchor in relation.anchors() {
                match self.anchor_set(anchor, objects, viewer) {
                    Ok(set) => sets.push(set),
                    Err(_) => return Vec::new(),
                }
            }
            anchor_sets.push(sets);
        }
        self.candidates(&reference.description, objects)
            .into_iter()
            .filter(|&i| {
                reference
                    .relations
                    .iter()
                    .zip(&anchor_sets)
                    .all(|(relation, sets)| self.relation_cost(relation, &objects[i], sets, objects, viewer).1)
            })
            .collect()
    }

    /// The anchor instances for a relation: all matches of a plain description, or the one
    /// instance a qualified anchor ("the second table") resolves to.
    fn anchor_set(
        &self,
        anchor: &Reference,
        objects: &[SceneObject],
        viewer: &Viewpoint,
    ) -> Result<Vec<usize>, ResolveError> {
        if anchor.ordinal.is_some() || !anchor.relations.is_empty() {
            let r = self.resolve(anchor, objects, viewer)?;
            return Ok(objects.iter().position(|o| o.id == r.id).into_iter().collect());
        }
        let set = self.candidates(&anchor.description, objects);
        if set.is_empty() {
            return Err(ResolveError::NoMatch { description: anchor.description.clone() });
        }
        Ok(set)
    }

    /// Cost of candidate `t` for one relation (lower is better) and whether the relation holds.
    fn relation_cost(
        &self,
        relation: &Relation,
        t: &SceneObject,
        anchors: &[Vec<usize>],
        objects: &[SceneObject],
        viewer: &Viewpoint,
    ) -> (f64, bool) {
        let others = |set: &Vec<usize>| -> Vec<&SceneObject> {
            set.iter().map(|&i| &objects[i]).filter(|a| a.id != t.id).collect()
        };
        let first = anchors.first().map(others).unwrap_or_default();
        let min_over = |f: &dyn Fn(&SceneObject) -> (f64, bool)| -> (f64, bool) {
            first
                .iter()
                .map(|a| f(a))
                // Non-holding costs carry NOT_HOLDING_COST, so the cheapest prefers holding.
                .min_by(|x, y| x.0.partial_cmp(&y.0).unwrap_or(std::cmp::Ordering::Equal))
                .unwrap_or((NOT_HOLDING_COST, false))
        };
        let cfg = &self.config;
        match relation {
            Relation::Closest { .. } => min_over(&|a| (self.distance_m(t, a), true)),
            Relation::Farthest { .. } => {
                // Farthest from the nearest anchor instance.
                let d = first.iter().map(|a| self.distance_m(t, a)).fold(f64::INFINITY, f64::min);
                if d.is_finite() {
                    (-d, true)
                } else {
                    (NOT_HOLDING_COST, false)
                }
            }
            Relation::Between { .. } => {
                let second = anchors.get(1).map(others).unwrap_or_default();
                let mut best = (NOT_HOLDING_COST, false);
                for a in &first {
                    for b in &second {
                        if a.id == b.id {
                            continue;
                        }
                        let (perp, off) = segment_distance_xy(t.center, a.center, b.center);
                        let cost = perp + cfg.between_off_segment_weight * off;
                        if cost < best.0 {
                            best = (cost, true);
                        }
                    }
                }
                best
            }
            Relation::On { .. } => min_over(&|a| on_cost(t, a, cfg.support_gap_m)),
            Relation::Supporting { .. } => min_over(&|a| on_cost(a, t, cfg.support_gap_m)),
            Relation::Above { .. } => min_over(&|a| {
                let holds = t.center[2] > a.center[2]
                    && t.aabb_min[2] >= a.aabb_min[2] - cfg.vertical_slack_m
                    && t.center[2] > a.aabb_max[2] - cfg.vertical_slack_m;
                vertical_cost(t, a, holds)
            }),
            Relation::Below { .. } => min_over(&|a| {
                // "the box under the table": below the top, not necessarily below the box's
                // bottom (a table's box reaches the floor).
                let holds = t.center[2] < a.center[2]
                    && t.aabb_max[2] <= a.aabb_max[2] + cfg.vertical_slack_m
                    && (cfg.loose_vertical || t.center[2] < a.aabb_min[2] + cfg.vertical_slack_m);
                vertical_cost(t, a, holds)
            }),
            Relation::Facing { .. } => min_over(&|a| {
                let d = dist3(t.center, a.center);
                let to = [a.center[0] - t.center[0], a.center[1] - t.center[1]];
                let n = to[0].hypot(to[1]);
                match t.front_dir_xy() {
                    Some(front) if n > 1e-9 => {
                        let cos = dot2(front, to) / n;
                        let cost = 2.0 * (1.0 - cos) + 0.1 * d;
                        if cos > FACING_MIN_COS {
                            (cost, true)
                        } else {
                            (NOT_HOLDING_COST + cost, false)
                        }
                    }
                    _ => (NOT_HOLDING_COST + d, false),
                }
            }),
            Relation::LeftOf { .. }
            | Relation::RightOf { .. }
            | Relation::InFrontOf { .. }
            | Relation::Behind { .. } => min_over(&|a| {
                let (front, left) = anchor_frame(a, viewer, cfg.side_convention);
                let rel = [t.center[0] - a.center[0], t.center[1] - a.center[1]];
                let along = match relation {
                    Relation::LeftOf { .. } => dot2(rel, left),
                    Relation::RightOf { .. } => -dot2(rel, left),
                    Relation::InFrontOf { .. } => dot2(rel, front),
                    _ => -dot2(rel, front),
                };
                let d = dist3(t.center, a.center);
                let rel_n = rel[0].hypot(rel[1]);
                let inside = rel_n > 1e-9
                    && along / rel_n > cfg.side_sector_half_angle_rad.min(std::f64::consts::FRAC_PI_2).cos() - 1e-12;
                // Sr3D picks the most squarely placed candidate: rank by angle, then distance.
                let cos = if rel_n > 1e-9 { along / rel_n } else { 0.0 };
                let cost = 2.0 * (1.0 - cos) + 0.1 * d;
                if along > 0.0 && inside {
                    (cost, true)
                } else {
                    (NOT_HOLDING_COST + d, false)
                }
            }),
        }
    }

    fn distance_m(&self, t: &SceneObject, a: &SceneObject) -> f64 {
        match self.config.distance {
            DistanceMeasure::Center => dist3(t.center, a.center),
            DistanceMeasure::Box => box_gap_m(t, a) + 1e-3 * dist3(t.center, a.center),
        }
    }

    fn describe(o: &SceneObject) -> String {
        format!("{} at ({:.2}, {:.2})", o.label, o.center[0], o.center[1])
    }

    fn ambiguous(reference: &Reference, objects: &[SceneObject], set: &[usize]) -> ResolveError {
        ResolveError::Ambiguous {
            description: reference.description.clone(),
            candidates: set.iter().map(|&i| (objects[i].id, Self::describe(&objects[i]))).collect(),
        }
    }
}

impl InstanceResolver for Resolver {
    fn resolve(
        &self,
        reference: &Reference,
        objects: &[SceneObject],
        viewer: &Viewpoint,
    ) -> Result<Resolved, ResolveError> {
        let cands = self.candidates(&reference.description, objects);
        if cands.is_empty() {
            return Err(ResolveError::NoMatch { description: reference.description.clone() });
        }
        let guess = self.config.policy == AmbiguityPolicy::BestGuess;

        // Relations: a cost per candidate, and which candidates satisfy all of them.
        let mut pool = cands.clone();
        let mut costs = vec![0.0f64; objects.len()];
        let mut why_rel = String::new();
        if !reference.relations.is_empty() {
            let mut holding: Vec<usize> = Vec::new();
            let mut first_failed: Option<&Relation> = None;
            let mut anchor_sets = Vec::new();
            for relation in &reference.relations {
                let mut sets = Vec::new();
                for anchor in relation.anchors() {
                    sets.push(self.anchor_set(anchor, objects, viewer)?);
                }
                anchor_sets.push(sets);
            }
            for &i in &cands {
                let mut all_hold = true;
                for (relation, sets) in reference.relations.iter().zip(&anchor_sets) {
                    let (c, holds) = self.relation_cost(relation, &objects[i], sets, objects, viewer);
                    costs[i] += c;
                    if !holds {
                        all_hold = false;
                    }
                }
                if all_hold {
                    holding.push(i);
                }
            }
            if holding.is_empty() {
                // Name the first relation no candidate satisfies.
                for (relation, sets) in reference.relations.iter().zip(&anchor_sets) {
                    let any = cands.iter().any(|&i| self.relation_cost(relation, &objects[i], sets, objects, viewer).1);
                    if !any {
                        first_failed = Some(relation);
                        break;
                    }
                }
                if !guess {
                    let relation = first_failed.unwrap_or(&reference.relations[0]);
                    return Err(ResolveError::RelationUnsatisfied {
                        description: reference.description.clone(),
                        relation: relation_words(relation).to_string(),
                        anchor: relation
                            .anchors()
                            .iter()
                            .map(|a| a.description.as_str())
                            .collect::<Vec<_>>()
                            .join(" and the "),
                    });
                }
            } else {
                pool = holding;
            }
            why_rel = reference
                .relations
                .iter()
                .map(|r| {
                    let names: Vec<&str> = r.anchors().iter().map(|a| a.description.as_str()).collect();
                    format!("{} {}", relation_words(r), names.join(" and "))
                })
                .collect::<Vec<_>>()
                .join(", ");
        }

        // Ordinal: sort the pool in the viewer frame and take the n-th.
        if let Some(ordinal) = reference.ordinal {
            let mut keyed: Vec<(f64, usize)> = pool
                .iter()
                .map(|&i| {
                    let c = objects[i].center;
                    let key = match ordinal.from {
                        OrdinalFrom::Left => -viewer.bearing_rad(c),
                        OrdinalFrom::Right => viewer.bearing_rad(c),
                        OrdinalFrom::Nearest => dist3(c, viewer.position),
                        OrdinalFrom::Farthest => -dist3(c, viewer.position),
                        OrdinalFrom::Largest => -volume_m3(&objects[i]),
                        OrdinalFrom::Smallest => volume_m3(&objects[i]),
                        OrdinalFrom::Tallest => -objects[i].size_m()[2],
                        OrdinalFrom::Shortest => objects[i].size_m()[2],
                        OrdinalFrom::Highest => -c[2],
                        OrdinalFrom::Lowest => c[2],
                    };
                    (key, i)
                })
                .collect();
            keyed.sort_by(|a, b| a.0.partial_cmp(&b.0).unwrap_or(std::cmp::Ordering::Equal));
            let n = ordinal.index as usize;
            let Some(&(_, pick)) = keyed.get(n.wrapping_sub(1)) else {
                let mut by_order: Vec<usize> = keyed.iter().map(|(_, i)| *i).collect();
                by_order.truncate(MAX_LISTED_CANDIDATES);
                return Err(ResolveError::OrdinalOutOfRange {
                    description: reference.description.clone(),
                    index: ordinal.index,
                    count: keyed.len(),
                    candidates: by_order.iter().map(|&i| (objects[i].id, Self::describe(&objects[i]))).collect(),
                });
            };
            let from = match ordinal.from {
                OrdinalFrom::Left => "from the left",
                OrdinalFrom::Right => "from the right",
                OrdinalFrom::Nearest => "nearest first",
                OrdinalFrom::Farthest => "farthest first",
                OrdinalFrom::Largest => "largest first",
                OrdinalFrom::Smallest => "smallest first",
                OrdinalFrom::Tallest => "tallest first",
                OrdinalFrom::Shortest => "shortest first",
                OrdinalFrom::Highest => "highest first",
                OrdinalFrom::Lowest => "lowest first",
            };
            let o = &objects[pick];
            let mut why = format!("{} #{}: number {} {} of {} matching", o.label, o.id, n, from, keyed.len());
            if !why_rel.is_empty() {
                why.push_str(&format!(" ({why_rel})"));
            }
            return Ok(Resolved { id: o.id, why });
        }

        if pool.len() == 1 {
            let o = &objects[pool[0]];
            let why = if why_rel.is_empty() {
                format!("{} #{}: the only match for '{}'", o.label, o.id, reference.description)
            } else {
                format!("{} #{}: the only one {}", o.label, o.id, why_rel)
            };
            return Ok(Resolved { id: o.id, why });
        }

        if reference.relations.is_empty() {
            if guess {
                // Deterministic guess: the best match score, then the lowest id.
                let scores = self.matcher.scores(&reference.description, objects);
                let pick = pool
                    .iter()
                    .copied()
                    .max_by(|&a, &b| {
                        scores[a]
                            .partial_cmp(&scores[b])
                            .unwrap_or(std::cmp::Ordering::Equal)
                            .then(objects[b].id.cmp(&objects[a].id))
                    })
                    .unwrap_or(pool[0]);
                let o = &objects[pick];
                return Ok(Resolved {
                    id: o.id,
                    why: format!("{} #{}: a guess among {} matches", o.label, o.id, pool.len()),
                });
            }
            return Err(Self::ambiguous(reference, objects, &pool));
        }

        // Several satisfy the relations: the lowest cost wins unless it is a near tie.
        let mut ranked: Vec<usize> = pool.clone();
        ranked.sort_by(|&a, &b| {
            costs[a].partial_cmp(&costs[b]).unwrap_or(std::cmp::Ordering::Equal).then(objects[a].id.cmp(&objects[b].id))
        });
        let best = ranked[0];
        if !guess {
            let ties: Vec<usize> =
                ranked.iter().copied().filter(|&i| costs[i] - costs[best] <= self.config.tie_margin_m).collect();
            if ties.len() > 1 {
                return Err(Self::ambiguous(reference, objects, &ties));
            }
        }
        let o = &objects[best];
        Ok(Resolved {
            id: o.id,
            why: format!("{} #{}: best of {} for {} (cost {:.2})", o.label, o.id, pool.len(), why_rel, costs[best]),
        })
    }

    fn has_match(&self, description: &str, objects: &[SceneObject]) -> bool {
        !self.candidates(description, objects).is_empty()
    }
}

/// The relation in words, for messages.
pub fn relation_words(relation: &Relation) -> &'static str {
    match relation {
        Relation::Closest { .. } => "closest to",
        Relation::Farthest { .. } => "farthest from",
        Relation::Between { .. } => "between",
        Relation::On { .. } => "on",
        Relation::Above { .. } => "above",
        Relation::Below { .. } => "below",
        Relation::Supporting { .. } => "supporting",
        Relation::LeftOf { .. } => "left of",
        Relation::RightOf { .. } => "right of",
        Relation::InFrontOf { .. } => "in front of",
        Relation::Behind { .. } => "behind",
        Relation::Facing { .. } => "facing",
    }
}

/// The anchor's (front, left) unit xy directions: from its front point when it has one, else
/// egocentric (front = towards the viewer, left = the viewer's left).
pub fn anchor_frame(a: &SceneObject, viewer: &Viewpoint, convention: SideConvention) -> ([f64; 2], [f64; 2]) {
    if let Some(d) = a.front_dir_xy() {
        let left = match convention {
            // Someone facing the front looks along -d; their left is -d turned +90°.
            SideConvention::ObserverFacingFront => [d[1], -d[0]],
            SideConvention::AnchorIntrinsic => [-d[1], d[0]],
        };
        return (d, left);
    }
    let mut fwd = [a.center[0] - viewer.position[0], a.center[1] - viewer.position[1]];
    let n = fwd[0].hypot(fwd[1]);
    if n > 1e-6 {
        fwd = [fwd[0] / n, fwd[1] / n];
    } else {
        let (s, c) = viewer.yaw_rad.sin_cos();
        fwd = [c, s];
    }
    ([-fwd[0], -fwd[1]], [-fwd[1], fwd[0]])
}

/// Euclidean distance in 3D.
pub fn dist3(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn dot2(a: [f64; 2], b: [f64; 2]) -> f64 {
    a[0] * b[0] + a[1] * b[1]
}

/// (distance from p to the line ab, how far p's projection falls outside the segment), in xy.
fn segment_distance_xy(p: [f64; 3], a: [f64; 3], b: [f64; 3]) -> (f64, f64) {
    let ab = [b[0] - a[0], b[1] - a[1]];
    let ap = [p[0] - a[0], p[1] - a[1]];
    let len2 = dot2(ab, ab);
    if len2 < 1e-12 {
        return (ap[0].hypot(ap[1]), 0.0);
    }
    let len = len2.sqrt();
    let s = dot2(ap, ab) / len2;
    let perp = (ap[0] * ab[1] - ap[1] * ab[0]).abs() / len;
    let off = if s < 0.0 {
        -s * len
    } else if s > 1.0 {
        (s - 1.0) * len
    } else {
        0.0
    };
    (perp, off)
}

/// Gap between the xy footprints of two boxes (0 when they overlap).
fn xy_gap_m(a: &SceneObject, b: &SceneObject) -> f64 {
    let gx = (a.aabb_min[0] - b.aabb_max[0]).max(b.aabb_min[0] - a.aabb_max[0]).max(0.0);
    let gy = (a.aabb_min[1] - b.aabb_max[1]).max(b.aabb_min[1] - a.aabb_max[1]).max(0.0);
    gx.hypot(gy)
}

/// Thinnest plan extent below which a tall box is a vertical surface (a wall, a door).
const SURFACE_MAX_THICKNESS_M: f64 = 0.35;
/// Least height of a vertical surface.
const SURFACE_MIN_HEIGHT_M: f64 = 1.0;
/// Most gap between a thing and the vertical surface it is "on" (a picture on the wall).
const SURFACE_CONTACT_M: f64 = 0.15;

/// True for a thin, tall box: a wall, a door, a whiteboard.
fn is_vertical_surface(s: &SceneObject) -> bool {
    let size = s.size_m();
    size[0].min(size[1]) < SURFACE_MAX_THICKNESS_M && size[2] > SURFACE_MIN_HEIGHT_M
}

/// Cost of "t rests on s": footprints touch and t's bottom is near s's top. On a vertical
/// surface ("the picture on the wall") it means touching its face, within its height.
fn on_cost(t: &SceneObject, s: &SceneObject, support_gap_m: f64) -> (f64, bool) {
    if is_vertical_surface(s) && !is_vertical_surface(t) && t.center[2] > s.aabb_min[2] && t.center[2] < s.aabb_max[2] {
        let gap = box_gap_m(t, s);
        let cost = gap + 1e-3 * dist3(t.center, s.center);
        return if gap <= SURFACE_CONTACT_M { (cost, true) } else { (NOT_HOLDING_COST + cost, false) };
    }
    let gap_xy = xy_gap_m(t, s);
    let gap_z = t.aabb_min[2] - s.aabb_max[2];
    let holds = gap_xy <= 0.05 && gap_z.abs() <= support_gap_m && t.center[2] > s.center[2];
    let cost = gap_xy + gap_z.abs();
    if holds {
        (cost, true)
    } else {
        (NOT_HOLDING_COST + cost, false)
    }
}

/// Cost for above/below: footprint gap first, then centre offset in xy.
fn vertical_cost(t: &SceneObject, a: &SceneObject, holds: bool) -> (f64, bool) {
    let cxy = (t.center[0] - a.center[0]).hypot(t.center[1] - a.center[1]);
    let cost = xy_gap_m(t, a) + 0.1 * cxy;
    if holds {
        (cost, true)
    } else {
        (NOT_HOLDING_COST + cost, false)
    }
}

fn volume_m3(o: &SceneObject) -> f64 {
    let s = o.size_m();
    s[0] * s[1] * s[2]
}

/// Gap between two boxes in 3D (0 when they overlap).
fn box_gap_m(a: &SceneObject, b: &SceneObject) -> f64 {
    let mut g2 = 0.0;
    for k in 0..3 {
        let g = (a.aabb_min[k] - b.aabb_max[k]).max(b.aabb_min[k] - a.aabb_max[k]).max(0.0);
        g2 += g * g;
    }
    g2.sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obj(id: u32, label: &str, center: [f64; 3], size: [f64; 3]) -> SceneObject {
        SceneObject::axis_aligned(id, label, center, size)
    }

    #[test]
    fn satisfying_keeps_the_instances_that_have_every_relation() {
        let objects = vec![
            obj(1, "cup", [0.0, 0.0, 0.85], [0.1, 0.1, 0.1]),
            obj(2, "cup", [3.0, 0.0, 0.05], [0.1, 0.1, 0.1]),
            obj(3, "table", [0.0, 0.0, 0.4], [1.0, 1.0, 0.8]),
        ];
        let viewer = Viewpoint::at_centroid(&objects.iter().map(|o| o.center).collect::<Vec<_>>());
        let resolver = Resolver::default();
        let on = Reference {
            description: "cup".into(),
            ordinal: None,
            relations: vec![Relation::On { anchor: Box::new(Reference::plain("table")) }],
        };
        assert_eq!(resolver.satisfying(&on, &objects, &viewer), vec![0]);
        let absent = Reference {
            description: "cup".into(),
            ordinal: None,
            relations: vec![Relation::On { anchor: Box::new(Reference::plain("unicorn")) }],
        };
        assert!(resolver.satisfying(&absent, &objects, &viewer).is_empty());
    }
}
