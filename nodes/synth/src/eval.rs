//! The evaluation harness: map build → command → goal for every query of a scene, scored
//! against the ground truth.
//!
//! - **Success** (VLMaps' definition): every step of the command produced a goal, the goal is
//!   reachable from the start in the true floor plan (robot radius inflated), and it lies within
//!   `success_radius_m` (1.0 m) of the target's 2D box.
//! - **Selection accuracy**: every step picked a map instance that matches the target object.
//! - **Mapping quality**: a map instance matches a truth object when at least half of its points
//!   lie in the object's box (grown by a few cm) and the labels agree (after synonyms);
//!   precision = matched instances / map instances, recall = truth objects matched / objects.
//!
//! The pipeline under test is anything implementing [`Pipeline`]; the CLI adapts the real
//! crates, [`crate::oracle`] provides a truth-reading reference.

use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet, HashMap};
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::floorplan::FloorPlan;
use crate::queries::{Query, QueryKind, QuerySet};
use crate::truth::{SceneTruth, Viewpoint};
use crate::SynthError;

/// Error type pipelines report; anything convertible (anyhow, thiserror types) fits.
pub type PipelineError = Box<dyn std::error::Error + Send + Sync>;

/// One instance of a built map, as the harness needs it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MapInstance {
    /// The map's instance id (what a command's outcome refers to).
    pub id: u32,
    /// Its label.
    pub label: String,
    /// Box lower corner, m.
    pub aabb_min: [f64; 3],
    /// Box upper corner, m.
    pub aabb_max: [f64; 3],
    /// Its points (map frame, m), possibly subsampled; empty when the map keeps none, in which
    /// case the box centre stands for them.
    #[serde(default, skip_serializing)]
    pub points_m: Vec<[f32; 3]>,
}

/// What a pipeline's map holds, for the mapping metrics.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MapSummary {
    /// Every instance.
    pub instances: Vec<MapInstance>,
}

/// The result of one step of a command.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct GoalOutcome {
    /// The map instance the step chose, if any.
    pub instance_id: Option<u32>,
    /// The navigation goal in the map frame, m, if one was produced.
    pub goal_xy_m: Option<[f64; 2]>,
    /// Goal heading, rad.
    pub goal_yaw_rad: Option<f64>,
    /// The planner's own verdict on reachability, when it gives one (reported, not scored).
    pub planner_reachable: Option<bool>,
    /// Free text (why no goal, clarification asked, ...).
    pub message: String,
}

/// Where the pipeline finds a scene.
#[derive(Debug, Clone, Copy)]
pub struct SceneInput<'a> {
    /// The scene folder.
    pub dir: &'a Path,
    /// Its bag.
    pub bag: &'a Path,
    /// Its truth (pipelines under test must only use `start`; the oracle reads more).
    pub truth: &'a SceneTruth,
}

/// A mapping + language-grounding + goal-planning pipeline under test.
pub trait Pipeline {
    /// The pipeline's own map type.
    type Map;
    /// Short name for the report.
    fn name(&self) -> String;
    /// Builds a map from the scene's bag.
    fn build(&self, scene: SceneInput<'_>) -> Result<Self::Map, PipelineError>;
    /// The map's instances for the mapping metrics.
    fn summarize(&self, map: &Self::Map) -> MapSummary;
    /// Runs one command from the start pose; one outcome per step it executed.
    fn command(&self, map: &Self::Map, text: &str, start: &Viewpoint) -> Result<Vec<GoalOutcome>, PipelineError>;
}

/// Thresholds of the scoring.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalConfig {
    /// A goal within this distance of the target's 2D box succeeds, m (VLMaps: 1.0).
    pub success_radius_m: f64,
    /// Robot radius for the reachability check, m.
    pub robot_radius_m: f64,
    /// Floor-plan cell size, m.
    pub grid_cell_m: f64,
    /// Tolerance around truth boxes when counting a map instance's points inside, m.
    pub box_margin_m: f64,
    /// Share of an instance's points that must lie in the truth box for a match.
    pub min_point_fraction: f64,
    /// An instance is *merged* when a second truth object holds at least this share of its
    /// points (points attributed to the nearest truth part within `box_margin_m`).
    #[serde(default = "default_merge_share")]
    pub merged_share_min: f64,
}

fn default_merge_share() -> f64 {
    0.2
}

impl Default for EvalConfig {
    fn default() -> Self {
        Self {
            success_radius_m: 1.0,
            robot_radius_m: 0.2,
            grid_cell_m: 0.05,
            box_margin_m: 0.05,
            min_point_fraction: 0.5,
            merged_share_min: default_merge_share(),
        }
    }
}

/// Canonical class name for label agreement: lower case, synonyms folded.
pub fn canonical_label(label: &str) -> String {
    let l = label.trim().to_lowercase().replace(['_', '-'], " ");
    let folded = match l.as_str() {
        "couch" | "sofa chair" | "loveseat" => "sofa",
        "television" | "tv monitor" | "tvmonitor" | "monitor" | "tv screen" => "tv",
        "potted plant" | "pottedplant" | "houseplant" | "plant pot" => "plant",
        "bookshelf" | "bookcase" | "shelves" | "shelving" => "shelf",
        "dining table" | "diningtable" | "desk" => "table",
        "bedside table" | "night stand" | "nightstand" => "nightstand",
        "floor lamp" | "table lamp" | "desk lamp" => "lamp",
        "armchair" | "dining chair" | "office chair" => "chair",
        "tv stand" | "cupboard" | "dresser" => "cabinet",
        other => other,
    };
    folded.to_string()
}

/// How one map instance relates to the truth.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstanceMatch {
    /// Map instance id.
    pub map_id: u32,
    /// Its label.
    pub label: String,
    /// The truth object holding most of its points, if any.
    pub best_truth_id: Option<u32>,
    /// Share of its points inside that object's box.
    pub point_fraction: f64,
    /// Whether it counts as a match (enough points, labels agree, not merged).
    pub matched: bool,
    /// Truth objects holding at least `merged_share_min` of its points (by truth parts), most
    /// first; two or more = a merged instance (it then never counts as a match).
    #[serde(default)]
    pub covers: Vec<u32>,
}

/// Instance accuracy of one class (canonical label): truth side and map side.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelMapping {
    /// Truth objects of the class.
    pub truth_objects: usize,
    /// Of them, matched by at least one instance.
    pub recalled: usize,
    /// Of them, matched by two or more instances (split).
    pub split: usize,
    /// Map instances with the label.
    pub map_instances: usize,
    /// Of them, matched.
    pub matched: usize,
    /// Of them, covering two or more truth objects (merged).
    pub merged: usize,
}

impl LabelMapping {
    /// Adds another count in.
    pub fn add(&mut self, o: &LabelMapping) {
        self.truth_objects += o.truth_objects;
        self.recalled += o.recalled;
        self.split += o.split;
        self.map_instances += o.map_instances;
        self.matched += o.matched;
        self.merged += o.merged;
    }

    /// matched / map instances (1 when none).
    pub fn precision(&self) -> f64 {
        ratio(self.matched, self.map_instances, 1.0)
    }

    /// recalled / truth objects (1 when none).
    pub fn recall(&self) -> f64 {
        ratio(self.recalled, self.truth_objects, 1.0)
    }

    /// merged / map instances (0 when none).
    pub fn merged_rate(&self) -> f64 {
        ratio(self.merged, self.map_instances, 0.0)
    }

    /// split / truth objects (0 when none).
    pub fn split_rate(&self) -> f64 {
        ratio(self.split, self.truth_objects, 0.0)
    }
}

fn ratio(a: usize, b: usize, empty: f64) -> f64 {
    if b == 0 {
        empty
    } else {
        a as f64 / b as f64
    }
}

/// Instance precision and recall of a map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MappingReport {
    /// Instances in the map.
    pub num_map_instances: usize,
    /// Objects in the truth.
    pub num_truth_objects: usize,
    /// Map instances that match a truth object.
    pub matched_instances: usize,
    /// Truth objects matched by at least one instance.
    pub recalled_objects: usize,
    /// Matched instances beyond the first on the same object (over-segmentation).
    pub duplicates: usize,
    /// matched_instances / num_map_instances (1 for an empty map: nothing wrong in it).
    pub precision: f64,
    /// recalled_objects / num_truth_objects.
    pub recall: f64,
    /// Per instance.
    pub instances: Vec<InstanceMatch>,
    /// Truth objects no instance matched, as `id:label`.
    pub missed: Vec<String>,
    /// Instances covering two or more truth objects.
    #[serde(default)]
    pub merged_instances: usize,
    /// Truth objects matched by two or more instances.
    #[serde(default)]
    pub split_objects: usize,
    /// merged_instances / num_map_instances.
    #[serde(default)]
    pub merged_rate: f64,
    /// split_objects / num_truth_objects.
    #[serde(default)]
    pub split_rate: f64,
    /// Per canonical label.
    #[serde(default)]
    pub by_label: BTreeMap<String, LabelMapping>,
}

/// Truth objects holding at least `share_min` of `points` (each point given to the object with
/// the nearest part within `margin_m`; at most 2000 evenly spread points), most first. Empty when
/// the truth has no parts.
pub fn covered_objects(points: &[[f32; 3]], truth: &SceneTruth, margin_m: f64, share_min: f64) -> Vec<u32> {
    if points.is_empty() || truth.objects.iter().all(|o| o.parts.is_empty()) {
        return Vec::new();
    }
    let step = points.len().div_ceil(2000).max(1);
    let mut counts: BTreeMap<u32, usize> = BTreeMap::new();
    let mut n = 0usize;
    for p in points.iter().step_by(step) {
        n += 1;
        let q = [p[0] as f64, p[1] as f64, p[2] as f64];
        let mut best: Option<(f64, u32)> = None;
        for o in &truth.objects {
            if !o.contains_m(q, margin_m) {
                continue;
            }
            if let Some(d) = o.distance_to_parts_m(q) {
                if d <= margin_m && best.is_none_or(|(bd, _)| d < bd) {
                    best = Some((d, o.id));
                }
            }
        }
        if let Some((_, id)) = best {
            *counts.entry(id).or_insert(0) += 1;
        }
    }
    let mut out: Vec<(usize, u32)> =
        counts.into_iter().filter(|&(_, c)| c as f64 >= share_min * n as f64).map(|(id, c)| (c, id)).collect();
    out.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    out.into_iter().map(|(_, id)| id).collect()
}

/// Matches map instances to truth objects (see the module docs).
pub fn match_instances(map: &MapSummary, truth: &SceneTruth, cfg: &EvalConfig) -> MappingReport {
    let mut instances = Vec::new();
    for inst in &map.instances {
        let centre = [
            (inst.aabb_min[0] + inst.aabb_max[0]) * 0.5,
            (inst.aabb_min[1] + inst.aabb_max[1]) * 0.5,
            (inst.aabb_min[2] + inst.aabb_max[2]) * 0.5,
        ];
        // Fraction of points in each object's box; objects of the same class come first (a
        // bottle on a shelf lies inside the shelf's box too), then the larger fraction, then the
        // smaller box.
        let canon = canonical_label(&inst.label);
        let mut best: Option<(bool, f64, f64, u32)> = None;
        for o in &truth.objects {
            let frac = if inst.points_m.is_empty() {
                if o.contains_m(centre, cfg.box_margin_m) {
                    1.0
                } else {
                    0.0
                }
            } else {
                let inside = inst
                    .points_m
                    .iter()
                    .filter(|p| o.contains_m([p[0] as f64, p[1] as f64, p[2] as f64], cfg.box_margin_m))
                    .count();
                inside as f64 / inst.points_m.len() as f64
            };
            if frac <= 0.0 {
                continue;
            }
            let agrees = canonical_label(&o.label) == canon && frac >= cfg.min_point_fraction;
            let volume: f64 = (0..3).map(|k| (o.aabb_max[k] - o.aabb_min[k]).max(0.0)).product();
            let better = match best {
                None => true,
                Some((ba, bf, bv, _)) => (agrees, frac, -volume) > (ba, bf, -bv),
            };
            if better {
                best = Some((agrees, frac, volume, o.id));
            }
        }
        let (best_truth_id, point_fraction, labels_agree) = match best {
            Some((agrees, f, _, id)) => (Some(id), f, agrees),
            None => (None, 0.0, false),
        };
        let covers = covered_objects(&inst.points_m, truth, cfg.box_margin_m, cfg.merged_share_min);
        let matched = labels_agree && point_fraction >= cfg.min_point_fraction && covers.len() < 2;
        instances.push(InstanceMatch {
            map_id: inst.id,
            label: inst.label.clone(),
            best_truth_id,
            point_fraction,
            matched,
            covers,
        });
    }
    let matched_instances = instances.iter().filter(|m| m.matched).count();
    let recalled: BTreeSet<u32> = instances.iter().filter(|m| m.matched).filter_map(|m| m.best_truth_id).collect();
    let missed =
        truth.objects.iter().filter(|o| !recalled.contains(&o.id)).map(|o| format!("{}:{}", o.id, o.label)).collect();
    let n_map = map.instances.len();
    let n_truth = truth.objects.len();
    let mut hits: BTreeMap<u32, usize> = BTreeMap::new();
    for m in instances.iter().filter(|m| m.matched) {
        if let Some(t) = m.best_truth_id {
            *hits.entry(t).or_insert(0) += 1;
        }
    }
    let mut by_label: BTreeMap<String, LabelMapping> = BTreeMap::new();
    for o in &truth.objects {
        let e = by_label.entry(canonical_label(&o.label)).or_default();
        e.truth_objects += 1;
        let h = hits.get(&o.id).copied().unwrap_or(0);
        e.recalled += usize::from(h >= 1);
        e.split += usize::from(h >= 2);
    }
    for m in &instances {
        let e = by_label.entry(canonical_label(&m.label)).or_default();
        e.map_instances += 1;
        e.matched += usize::from(m.matched);
        e.merged += usize::from(m.covers.len() >= 2);
    }
    let merged_instances = instances.iter().filter(|m| m.covers.len() >= 2).count();
    let split_objects = hits.values().filter(|&&h| h >= 2).count();
    MappingReport {
        num_map_instances: n_map,
        num_truth_objects: n_truth,
        matched_instances,
        recalled_objects: recalled.len(),
        duplicates: matched_instances - recalled.len(),
        precision: if n_map == 0 { 1.0 } else { matched_instances as f64 / n_map as f64 },
        recall: if n_truth == 0 { 1.0 } else { recalled.len() as f64 / n_truth as f64 },
        instances,
        missed,
        merged_instances,
        split_objects,
        merged_rate: ratio(merged_instances, n_map, 0.0),
        split_rate: ratio(split_objects, n_truth, 0.0),
        by_label,
    }
}

/// Score of one step of a query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepResult {
    /// Acceptable truth ids.
    pub expected_ids: Vec<u32>,
    /// Map instance the pipeline chose.
    pub selected_map_id: Option<u32>,
    /// The truth object that instance matches.
    pub selected_truth_id: Option<u32>,
    /// The goal.
    pub goal_xy_m: Option<[f64; 2]>,
    /// Whether the goal is reachable in the true floor plan.
    pub reachable: bool,
    /// Planner's own verdict, when given.
    pub planner_reachable: Option<bool>,
    /// Distance from the goal to the nearest expected target's 2D box, m.
    pub distance_to_target_m: Option<f64>,
    /// The right object was chosen.
    pub selection_correct: bool,
    /// Goal produced, reachable, close enough.
    pub success: bool,
}

/// Score of one query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QueryResult {
    /// Query id.
    pub id: String,
    /// Command text.
    pub text: String,
    /// Kind.
    pub kind: QueryKind,
    /// Every step succeeded (and the pipeline produced exactly the expected number).
    pub success: bool,
    /// Every step chose the right object.
    pub selection_correct: bool,
    /// Per step (as many as expected; missing outcomes score as failures).
    pub steps: Vec<StepResult>,
    /// Outcomes the pipeline returned.
    pub num_outcomes: usize,
    /// The pipeline's error or messages.
    pub message: String,
    /// Time the command took, s.
    pub seconds: f64,
}

/// Scores a query's outcomes. `instance_truth` maps map instance ids to the truth object they
/// match (matched instances only).
pub fn score_query(
    query: &Query,
    outcomes: Result<&[GoalOutcome], &str>,
    instance_truth: &HashMap<u32, u32>,
    truth: &SceneTruth,
    plan: &FloorPlan,
    cfg: &EvalConfig,
) -> QueryResult {
    let (outs, message): (&[GoalOutcome], String) = match outcomes {
        Ok(o) => (o, o.iter().map(|g| g.message.as_str()).filter(|m| !m.is_empty()).collect::<Vec<_>>().join("; ")),
        Err(e) => (&[], e.to_string()),
    };
    let steps: Vec<StepResult> = query
        .steps
        .iter()
        .enumerate()
        .map(|(i, step)| {
            let out = outs.get(i);
            let selected_map_id = out.and_then(|o| o.instance_id);
            let selected_truth_id = selected_map_id.and_then(|m| instance_truth.get(&m).copied());
            let selection_correct = selected_truth_id.is_some_and(|t| step.target_ids.contains(&t));
            let goal = out.and_then(|o| o.goal_xy_m).filter(|g| g.iter().all(|v| v.is_finite()));
            let reachable = goal.is_some_and(|g| plan.is_reachable(g));
            let distance_to_target_m = goal.and_then(|g| {
                step.target_ids
                    .iter()
                    .filter_map(|id| truth.object(*id))
                    .map(|o| o.distance_to_box_xy_m(g))
                    .min_by(|a, b| a.total_cmp(b))
            });
            let success = reachable && distance_to_target_m.is_some_and(|d| d <= cfg.success_radius_m);
            StepResult {
                expected_ids: step.target_ids.clone(),
                selected_map_id,
                selected_truth_id,
                goal_xy_m: goal,
                reachable,
                planner_reachable: out.and_then(|o| o.planner_reachable),
                distance_to_target_m,
                selection_correct,
                success,
            }
        })
        .collect();
    let exact = outs.len() == query.steps.len();
    QueryResult {
        id: query.id.clone(),
        text: query.text.clone(),
        kind: query.kind,
        success: exact && !steps.is_empty() && steps.iter().all(|s| s.success),
        selection_correct: exact && !steps.is_empty() && steps.iter().all(|s| s.selection_correct),
        steps,
        num_outcomes: outs.len(),
        message,
        seconds: 0.0,
    }
}

/// Counts for one group of queries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Rates {
    /// Queries.
    pub n: usize,
    /// Successful ones.
    pub successes: usize,
    /// Correctly selected ones.
    pub selections: usize,
    /// successes / n.
    pub success_rate: f64,
    /// selections / n.
    pub selection_accuracy: f64,
}

impl Rates {
    fn add(&mut self, success: bool, selection: bool) {
        self.n += 1;
        self.successes += success as usize;
        self.selections += selection as usize;
        self.success_rate = self.successes as f64 / self.n as f64;
        self.selection_accuracy = self.selections as f64 / self.n as f64;
    }

    fn merge(&mut self, o: &Rates) {
        self.n += o.n;
        self.successes += o.successes;
        self.selections += o.selections;
        if self.n > 0 {
            self.success_rate = self.successes as f64 / self.n as f64;
            self.selection_accuracy = self.selections as f64 / self.n as f64;
        }
    }
}

/// Results for one scene.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneReport {
    /// Scene name.
    pub scan_id: String,
    /// Scene folder.
    pub dir: PathBuf,
    /// Pipeline name.
    pub pipeline: String,
    /// All queries.
    pub overall: Rates,
    /// Per query kind.
    pub by_kind: BTreeMap<String, Rates>,
    /// Map quality.
    pub mapping: MappingReport,
    /// Map build time, s.
    pub build_seconds: f64,
    /// Mean time per command, s.
    pub mean_command_seconds: f64,
    /// Per query.
    pub queries: Vec<QueryResult>,
}

/// Scores a list of query results into rates, overall and by kind.
pub fn summarize_results(results: &[QueryResult]) -> (Rates, BTreeMap<String, Rates>) {
    let mut overall = Rates::default();
    let mut by_kind: BTreeMap<String, Rates> = BTreeMap::new();
    for r in results {
        overall.add(r.success, r.selection_correct);
        by_kind.entry(r.kind.name().to_string()).or_default().add(r.success, r.selection_correct);
    }
    (overall, by_kind)
}

/// Runs the pipeline on the scene in `dir` (`scene.mcap`, `scene.json`, `queries.json`) and
/// scores every query. A failed build stops the scene; a failed command fails that query only.
pub fn evaluate_scene<P: Pipeline>(pipeline: &P, dir: &Path, cfg: &EvalConfig) -> Result<SceneReport, SynthError> {
    let truth = SceneTruth::load(&dir.join("scene.json"))?;
    let queries = QuerySet::load(&dir.join("queries.json"))?;
    let bag = dir.join("scene.mcap");
    let t0 = Instant::now();
    let map = pipeline
        .build(SceneInput { dir, bag: &bag, truth: &truth })
        .map_err(|e| SynthError::Pipeline { stage: "build", detail: e.to_string() })?;
    let build_seconds = t0.elapsed().as_secs_f64();
    let summary = pipeline.summarize(&map);
    let mapping = match_instances(&summary, &truth, cfg);
    let instance_truth: HashMap<u32, u32> =
        mapping.instances.iter().filter(|m| m.matched).filter_map(|m| m.best_truth_id.map(|t| (m.map_id, t))).collect();
    let plan = FloorPlan::new(&truth, cfg.grid_cell_m, cfg.robot_radius_m);
    let mut results = Vec::new();
    for q in &queries.queries {
        let t = Instant::now();
        let out = pipeline.command(&map, &q.text, &truth.start);
        let seconds = t.elapsed().as_secs_f64();
        let mut r = match &out {
            Ok(o) => score_query(q, Ok(o.as_slice()), &instance_truth, &truth, &plan, cfg),
            Err(e) => score_query(q, Err(&e.to_string()), &instance_truth, &truth, &plan, cfg),
        };
        r.seconds = seconds;
        tracing::debug!(id = %r.id, text = %r.text, success = r.success, selection = r.selection_correct, "query scored");
        results.push(r);
    }
    let (overall, by_kind) = summarize_results(&results);
    let mean_command_seconds =
        if results.is_empty() { 0.0 } else { results.iter().map(|r| r.seconds).sum::<f64>() / results.len() as f64 };
    Ok(SceneReport {
        scan_id: truth.scan_id.clone(),
        dir: dir.to_owned(),
        pipeline: pipeline.name(),
        overall,
        by_kind,
        mapping,
        build_seconds,
        mean_command_seconds,
        queries: results,
    })
}

/// Selection accuracy on an external benchmark (ReferIt3D), per reference type.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ReferenceAccuracy {
    /// Benchmark / split name.
    pub name: String,
    /// Utterances tried.
    pub n: usize,
    /// Correct selections.
    pub correct: usize,
    /// correct / n.
    pub accuracy: f64,
    /// Per reference type: (n, correct, accuracy).
    pub by_type: BTreeMap<String, (usize, usize, f64)>,
}

/// The whole evaluation.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// Per scene.
    pub scenes: Vec<SceneReport>,
    /// All scenes together.
    pub overall: Rates,
    /// All scenes together, by kind.
    pub by_kind: BTreeMap<String, Rates>,
    /// Mean instance precision over scenes.
    pub mean_precision: f64,
    /// Mean instance recall over scenes.
    pub mean_recall: f64,
    /// ReferIt3D selection accuracy, when asked for.
    pub referit3d: Vec<ReferenceAccuracy>,
    /// Instance accuracy over all scenes pooled (counts summed, then rates).
    #[serde(default)]
    pub instances: InstanceAccuracy,
}

/// Pooled instance accuracy: precision, recall, merged and split rates, overall and per label.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct InstanceAccuracy {
    /// Matched instances / map instances.
    pub precision: f64,
    /// Recalled objects / truth objects.
    pub recall: f64,
    /// Merged instances / map instances.
    pub merged_rate: f64,
    /// Split objects / truth objects.
    pub split_rate: f64,
    /// All labels' counts summed.
    pub totals: LabelMapping,
    /// Per canonical label: counts and the same four rates.
    pub by_label: BTreeMap<String, LabelRates>,
}

/// One label's counts and rates.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LabelRates {
    /// The counts.
    #[serde(flatten)]
    pub counts: LabelMapping,
    /// matched / map instances.
    pub precision: f64,
    /// recalled / truth objects.
    pub recall: f64,
    /// merged / map instances.
    pub merged_rate: f64,
    /// split / truth objects.
    pub split_rate: f64,
}

impl LabelRates {
    /// Rates of `counts`.
    pub fn of(counts: LabelMapping) -> Self {
        Self {
            precision: counts.precision(),
            recall: counts.recall(),
            merged_rate: counts.merged_rate(),
            split_rate: counts.split_rate(),
            counts,
        }
    }
}

impl InstanceAccuracy {
    /// Pools the mapping reports of several scenes.
    pub fn pool<'a>(reports: impl IntoIterator<Item = &'a MappingReport>) -> Self {
        let mut totals = LabelMapping::default();
        let mut by: BTreeMap<String, LabelMapping> = BTreeMap::new();
        for r in reports {
            for (l, c) in &r.by_label {
                by.entry(l.clone()).or_default().add(c);
                totals.add(c);
            }
        }
        Self {
            precision: totals.precision(),
            recall: totals.recall(),
            merged_rate: totals.merged_rate(),
            split_rate: totals.split_rate(),
            totals,
            by_label: by.into_iter().map(|(l, c)| (l, LabelRates::of(c))).collect(),
        }
    }

    /// A plain-text table, one row per label and a total row.
    pub fn table(&self) -> String {
        let mut s = format!(
            "{:<12} {:>5} {:>5} {:>6} {:>6} {:>7} {:>6}\n",
            "label", "truth", "map", "prec", "recall", "merged", "split"
        );
        let row = |s: &mut String, l: &str, c: &LabelMapping| {
            s.push_str(&format!(
                "{:<12} {:>5} {:>5} {:>6.3} {:>6.3} {:>7.3} {:>6.3}\n",
                l,
                c.truth_objects,
                c.map_instances,
                c.precision(),
                c.recall(),
                c.merged_rate(),
                c.split_rate()
            ));
        };
        for (l, r) in &self.by_label {
            row(&mut s, l, &r.counts);
        }
        row(&mut s, "ALL", &self.totals);
        s
    }
}

impl EvalReport {
    /// Combines scene reports.
    pub fn from_scenes(scenes: Vec<SceneReport>) -> Self {
        let mut overall = Rates::default();
        let mut by_kind: BTreeMap<String, Rates> = BTreeMap::new();
        for s in &scenes {
            overall.merge(&s.overall);
            for (k, r) in &s.by_kind {
                by_kind.entry(k.clone()).or_default().merge(r);
            }
        }
        let n = scenes.len().max(1) as f64;
        let mean_precision = scenes.iter().map(|s| s.mapping.precision).sum::<f64>() / n;
        let mean_recall = scenes.iter().map(|s| s.mapping.recall).sum::<f64>() / n;
        let instances = InstanceAccuracy::pool(scenes.iter().map(|s| &s.mapping));
        Self { scenes, overall, by_kind, mean_precision, mean_recall, referit3d: Vec::new(), instances }
    }

    /// A plain-text table: one row per scene, per kind, and ReferIt3D rows.
    pub fn table(&self) -> String {
        let mut s = String::new();
        s.push_str(&format!(
            "{:<22} {:<10} {:>4} {:>8} {:>9} {:>6} {:>6} {:>8}\n",
            "scene", "pipeline", "n", "success", "selection", "prec", "recall", "build_s"
        ));
        for sc in &self.scenes {
            s.push_str(&format!(
                "{:<22} {:<10} {:>4} {:>8.3} {:>9.3} {:>6.3} {:>6.3} {:>8.2}\n",
                sc.scan_id,
                sc.pipeline,
                sc.overall.n,
                sc.overall.success_rate,
                sc.overall.selection_accuracy,
                sc.mapping.precision,
                sc.mapping.recall,
                sc.build_seconds
            ));
        }
        s.push_str(&format!(
            "{:<22} {:<10} {:>4} {:>8.3} {:>9.3} {:>6.3} {:>6.3}\n",
            "ALL",
            "",
            self.overall.n,
            self.overall.success_rate,
            self.overall.selection_accuracy,
            self.mean_precision,
            self.mean_recall
        ));
        s.push_str("\ninstances (all scenes pooled):\n");
        s.push_str(&self.instances.table());
        s.push_str("\nby query kind:\n");
        s.push_str(&format!("{:<12} {:>4} {:>8} {:>9}\n", "kind", "n", "success", "selection"));
        for (k, r) in &self.by_kind {
            s.push_str(&format!("{:<12} {:>4} {:>8.3} {:>9.3}\n", k, r.n, r.success_rate, r.selection_accuracy));
        }
        for r in &self.referit3d {
            s.push_str(&format!("\n{}: selection accuracy {:.3} ({}/{})\n", r.name, r.accuracy, r.correct, r.n));
            for (t, (n, c, a)) in &r.by_type {
                s.push_str(&format!("  {:<16} {:>4} {:>6.3} ({c})\n", t, n, a));
            }
        }
        s.push_str("\npaper (Matterport3D, not comparable): O3D-SIM 0.82/0.84, SI Maps 0.72/0.74, VLMaps 0.40/0.46\n");
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::queries::QueryStep;
    use crate::truth::TruthObject;

    fn obj(id: u32, label: &str, lo: [f64; 3], hi: [f64; 3]) -> TruthObject {
        let c = [(lo[0] + hi[0]) / 2.0, (lo[1] + hi[1]) / 2.0, (lo[2] + hi[2]) / 2.0];
        TruthObject {
            id,
            label: label.into(),
            center: c,
            centroid: c,
            aabb_min: lo,
            aabb_max: hi,
            yaw_rad: None,
            front_point: None,
            parts: Vec::new(),
        }
    }

    fn truth() -> SceneTruth {
        SceneTruth {
            scan_id: "t".into(),
            seed: 0,
            frame_id: "map".into(),
            room_xy_m: [[0.0, 0.0], [6.0, 5.0]],
            wall_height_m: 2.5,
            doorways: vec![],
            start: Viewpoint { position: [1.0, 1.0, 1.2], yaw_rad: 0.0 },
            obstacles_xy_m: vec![
                [[2.0, 2.0], [2.5, 2.5]],
                [[4.0, 3.0], [5.0, 4.0]],
                // walls
                [[-0.1, -0.1], [6.1, 0.0]],
                [[-0.1, 5.0], [6.1, 5.1]],
                [[-0.1, 0.0], [0.0, 5.0]],
                [[6.0, 0.0], [6.1, 5.0]],
            ],
            objects: vec![
                obj(1, "chair", [2.0, 2.0, 0.0], [2.5, 2.5, 0.9]),
                obj(2, "sofa", [4.0, 3.0, 0.0], [5.0, 4.0, 0.8]),
            ],
            num_frames: 1,
            image_size: [1, 1],
        }
    }

    fn query(steps: &[u32]) -> Query {
        Query {
            id: "q".into(),
            text: "go".into(),
            kind: if steps.len() > 1 { QueryKind::MultiStep } else { QueryKind::Plain },
            steps: steps
                .iter()
                .map(|&t| QueryStep {
                    phrase: "x".into(),
                    label: "x".into(),
                    target_ids: vec![t],
                    kind: QueryKind::Plain,
                })
                .collect(),
        }
    }

    fn goal(instance: u32, xy: [f64; 2]) -> GoalOutcome {
        GoalOutcome { instance_id: Some(instance), goal_xy_m: Some(xy), ..Default::default() }
    }

    fn setup() -> (SceneTruth, FloorPlan, HashMap<u32, u32>, EvalConfig) {
        let t = truth();
        let cfg = EvalConfig::default();
        let plan = FloorPlan::new(&t, cfg.grid_cell_m, cfg.robot_radius_m);
        // Map instance 10 is the chair, 20 the sofa.
        (t, plan, HashMap::from([(10, 1), (20, 2)]), cfg)
    }

    #[test]
    fn success_needs_goal_near_target_and_reachable() {
        let (t, plan, m, cfg) = setup();
        let q = query(&[1]);
        let ok = score_query(&q, Ok(&[goal(10, [1.6, 2.2])]), &m, &t, &plan, &cfg);
        assert!(ok.success && ok.selection_correct, "{ok:?}");
        // 1.5 m from the box: right object, too far.
        let far = score_query(&q, Ok(&[goal(10, [0.5, 2.2])]), &m, &t, &plan, &cfg);
        assert!(!far.success && far.selection_correct);
        assert!((far.steps[0].distance_to_target_m.unwrap_or(0.0) - 1.5).abs() < 1e-9);
        // Inside the obstacle: close but not reachable.
        let blocked = score_query(&q, Ok(&[goal(10, [2.2, 2.2])]), &m, &t, &plan, &cfg);
        assert!(!blocked.steps[0].reachable && !blocked.success);
        // Outside the room: unreachable.
        let outside = score_query(&q, Ok(&[goal(10, [-3.0, 2.2])]), &m, &t, &plan, &cfg);
        assert!(!outside.success);
    }

    #[test]
    fn wrong_object_near_target_still_succeeds_but_selection_fails() {
        let (t, plan, m, cfg) = setup();
        let q = query(&[1]);
        let r = score_query(&q, Ok(&[goal(20, [1.6, 2.2])]), &m, &t, &plan, &cfg);
        assert!(r.success && !r.selection_correct);
        let unmatched = score_query(&q, Ok(&[goal(99, [3.5, 3.5])]), &m, &t, &plan, &cfg);
        assert!(!unmatched.selection_correct && unmatched.steps[0].selected_truth_id.is_none());
    }

    #[test]
    fn missing_or_extra_steps_and_errors_fail() {
        let (t, plan, m, cfg) = setup();
        let q = query(&[1, 2]);
        let good = [goal(10, [1.6, 2.2]), goal(20, [3.5, 3.5])];
        assert!(score_query(&q, Ok(&good), &m, &t, &plan, &cfg).success);
        let short = score_query(&q, Ok(&good[..1]), &m, &t, &plan, &cfg);
        assert!(!short.success && short.steps[0].success && !short.steps[1].success);
        let extra = [good[0].clone(), good[1].clone(), good[1].clone()];
        assert!(!score_query(&q, Ok(&extra), &m, &t, &plan, &cfg).success);
        let err = score_query(&q, Err("parse failed"), &m, &t, &plan, &cfg);
        assert!(!err.success && err.message == "parse failed");
        let no_goal =
            GoalOutcome { instance_id: Some(10), message: "needs clarification".into(), ..Default::default() };
        let r = score_query(&query(&[1]), Ok(&[no_goal]), &m, &t, &plan, &cfg);
        assert!(!r.success && r.selection_correct && r.message.contains("clarification"));
        let nan = score_query(&query(&[1]), Ok(&[goal(10, [f64::NAN, 2.0])]), &m, &t, &plan, &cfg);
        assert!(!nan.success && nan.steps[0].goal_xy_m.is_none());
    }

    #[test]
    fn instance_matching_precision_recall() {
        let t = truth();
        let cfg = EvalConfig::default();
        let pts = |c: [f32; 3], n: usize| (0..n).map(|i| [c[0] + 0.01 * i as f32, c[1], c[2]]).collect::<Vec<_>>();
        let inst = |id, label: &str, points| MapInstance {
            id,
            label: label.into(),
            aabb_min: [0.0; 3],
            aabb_max: [0.0; 3],
            points_m: points,
        };
        let map = MapSummary {
            instances: vec![
                inst(10, "chair", pts([2.1, 2.2, 0.5], 10)),
                inst(11, "armchair", pts([2.1, 2.3, 0.5], 10)), // duplicate, synonym label
                inst(20, "table", pts([4.5, 3.5, 0.4], 10)),    // right place, wrong label
                inst(30, "sofa", pts([3.0, 1.0, 0.4], 10)),     // nowhere
            ],
        };
        let r = match_instances(&map, &t, &cfg);
        assert_eq!(r.matched_instances, 2);
        assert_eq!(r.recalled_objects, 1);
        assert_eq!(r.duplicates, 1);
        assert!((r.precision - 0.5).abs() < 1e-9);
        assert!((r.recall - 0.5).abs() < 1e-9);
        assert_eq!(r.missed, vec!["2:sofa".to_string()]);
        // Half in, half out: exactly the threshold counts.
        let mut half = pts([4.5, 3.5, 0.4], 5);
        half.extend(pts([0.5, 0.5, 0.4], 5));
        let r = match_instances(&MapSummary { instances: vec![inst(1, "couch", half)] }, &t, &cfg);
        assert!(r.instances[0].matched);
        let empty = match_instances(&MapSummary::default(), &t, &cfg);
        assert_eq!((empty.precision, empty.recall), (1.0, 0.0));
    }

    #[test]
    fn nested_boxes_match_the_object_of_the_same_class() {
        let mut t = truth();
        t.objects =
            vec![obj(1, "shelf", [0.0, 0.0, 0.0], [1.0, 0.4, 1.8]), obj(2, "bottle", [0.4, 0.1, 0.9], [0.5, 0.2, 1.2])];
        let pts: Vec<[f32; 3]> = (0..10).map(|i| [0.45, 0.15, 0.95 + 0.02 * i as f32]).collect();
        let inst = |id, label: &str| MapInstance {
            id,
            label: label.into(),
            aabb_min: [0.0; 3],
            aabb_max: [0.0; 3],
            points_m: pts.clone(),
        };
        let map = MapSummary { instances: vec![inst(7, "bottle"), inst(8, "shelf"), inst(9, "plant")] };
        let r = match_instances(&map, &t, &EvalConfig::default());
        assert_eq!((r.instances[0].best_truth_id, r.instances[0].matched), (Some(2), true));
        assert_eq!((r.instances[1].best_truth_id, r.instances[1].matched), (Some(1), true));
        // No label agrees: the smaller box is reported, unmatched.
        assert_eq!((r.instances[2].best_truth_id, r.instances[2].matched), (Some(2), false));
    }

    #[test]
    fn rates_by_kind_and_report_table() {
        let (t, plan, m, cfg) = setup();
        let a = score_query(&query(&[1]), Ok(&[goal(10, [1.6, 2.2])]), &m, &t, &plan, &cfg);
        let b = score_query(&query(&[1, 2]), Ok(&[goal(10, [1.6, 2.2])]), &m, &t, &plan, &cfg);
        let (overall, by_kind) = summarize_results(&[a, b]);
        assert_eq!((overall.n, overall.successes), (2, 1));
        assert!((overall.success_rate - 0.5).abs() < 1e-9);
        assert_eq!(by_kind["plain"].successes, 1);
        assert_eq!(by_kind["multi_step"].successes, 0);
        let scene = SceneReport {
            scan_id: "t".into(),
            dir: PathBuf::from("."),
            pipeline: "test".into(),
            overall,
            by_kind,
            mapping: match_instances(&MapSummary::default(), &t, &cfg),
            build_seconds: 0.0,
            mean_command_seconds: 0.0,
            queries: vec![],
        };
        let report = EvalReport::from_scenes(vec![scene.clone(), scene]);
        assert_eq!(report.overall.n, 4);
        assert!(report.table().contains("multi_step"));
        let json = serde_json::to_string(&report).unwrap_or_default();
        assert!(json.contains("\"success_rate\":0.5"));
    }
}
