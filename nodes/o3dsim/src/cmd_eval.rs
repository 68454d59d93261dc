//! `o3dsim eval`: success rate of language navigation on synthetic scenes with exact ground
//! truth (map build → command → goal for every query), selection accuracy, map instance
//! precision/recall, and optionally ReferIt3D selection accuracy.
//!
//! The `full` pipeline is the real one, in process: `rgbd_ingest::frames_from_bag` →
//! perception in ground-truth or box mode (`map_builder::FramePerception`, the same perceive step
//! as `map build` and the online node, with one-hot label text) →
//! `map_builder::try_build_map` → `llm_bridge::run_command` (rule parser, resolver) with goals
//! from `goal_planner` on the map's occupancy grid. The `oracle` pipeline reads the truth and
//! must score 1.0: it checks the scenes and the scoring.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use goal_planner::{GoalPlannerNodeParams, Grid};
use llm_bridge::{
    AmbiguityPolicy, CancelToken, ExecConfig, NavError, NavGoal, NavOutcome, Navigator, Resolver, RuleParser,
    SceneObject, StatusEvent, StepContext, Viewpoint,
};
use map_builder::{FramePerception, FusionParams, LabelText, PerceptionChoice};
use o3dsim_kit::bag::BagReader;
use o3dsim_msgs::map::Map;
use synth::eval::{
    evaluate_scene, EvalConfig, EvalReport, GoalOutcome, MapInstance, MapSummary, Pipeline, PipelineError,
    ReferenceAccuracy, SceneInput,
};
use synth::oracle::OraclePipeline;

/// Which pipeline to evaluate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PipelineArg {
    /// The real mapping, grounding and goal planning crates (perception in ground-truth mode).
    Full,
    /// The truth-reading reference; must score 1.0.
    Oracle,
}

/// Where the full pipeline's detections come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PerceptionArg {
    /// Ground truth: the instance-id image's exact masks.
    Gt,
    /// A closed-set detector without SAM: the true boxes (optionally missed, jittered, noised)
    /// and masks from depth inside each box.
    Box,
}

/// The mask step of `--perception box`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum BoxMaskArg {
    /// The CenterNet path's step: one depth band around the box's median depth.
    Band,
    /// The depth-connected component of the box's object surface.
    Component,
}

/// How the resolver treats near-ties.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyArg {
    /// Always pick the best candidate.
    BestGuess,
    /// Ask back (counts as a failure here), as the robot does.
    Ask,
}

/// Arguments of `o3dsim eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// Scene folders (scene.mcap + scene.json + queries.json, as `o3dsim synth` writes them).
    /// With neither --scenes nor --seeds: the demo scene, generated on first use.
    #[arg(long, num_args = 1.., value_name = "DIR")]
    pub scenes: Vec<PathBuf>,
    /// Seeds to generate (cached as <cache>/seed_<N>) and evaluate, e.g. `--seeds 1,2,3`.
    #[arg(long, value_delimiter = ',')]
    pub seeds: Vec<u64>,
    /// Cache folder for --seeds scenes.
    #[arg(long, default_value = "bags/synth")]
    pub cache: PathBuf,
    /// Pipeline under test.
    #[arg(long, value_enum, default_value_t = PipelineArg::Full)]
    pub pipeline: PipelineArg,
    /// Print the JSON report on stdout instead of the table.
    #[arg(long)]
    pub json: bool,
    /// Also write the JSON report here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// ReferIt3D folder (sr3d_dev.csv, nr3d_dev.csv, scenes/): selection accuracy of the
    /// command parser and spatial primitives per reference type.
    #[arg(long, value_name = "DIR")]
    pub referit3d: Option<PathBuf>,
    /// Success radius around the target's 2D box, m (VLMaps: 1.0).
    #[arg(long, default_value_t = 1.0)]
    pub success_radius_m: f64,
    /// Fusion parameters (default: params/map_builder.yaml when present).
    #[arg(long)]
    pub fusion_params: Option<PathBuf>,
    /// Goal planner parameters (default: params/goal_planner.yaml when present).
    #[arg(long)]
    pub planner_params: Option<PathBuf>,
    /// Resolver tie policy.
    #[arg(long, value_enum, default_value_t = PolicyArg::BestGuess)]
    pub policy: PolicyArg,
    /// Smallest ground-truth mask that becomes a detection, pixels.
    #[arg(long, default_value_t = 50)]
    pub min_mask_px: usize,
    /// Perception of the full pipeline: exact masks (`gt`) or boxes + masks from depth (`box`).
    #[arg(long, value_enum, default_value_t = PerceptionArg::Gt)]
    pub perception: PerceptionArg,
    /// Furniture arrangement of --seeds scenes (clutter scenes are cached as clutter_seed_<N>).
    #[arg(long, value_enum, default_value_t = crate::cmd_synth::LayoutArg::Standard)]
    pub layout: crate::cmd_synth::LayoutArg,
    /// Box mode: probability that a visible object is missed in a frame.
    #[arg(long, default_value_t = 0.0)]
    pub box_miss_rate: f32,
    /// Box mode: standard deviation of each box edge's shift, share of the box size.
    #[arg(long, default_value_t = 0.0)]
    pub box_jitter_frac: f32,
    /// Box mode: scores are 1 - noise * uniform(0, 1).
    #[arg(long, default_value_t = 0.0)]
    pub box_score_noise: f32,
    /// Box mode: the mask step.
    #[arg(long, value_enum, default_value_t = BoxMaskArg::Component)]
    pub box_mask: BoxMaskArg,
    /// Box mode: depth band of `--box-mask band`, m (perception.yaml's depth_band_m).
    #[arg(long, default_value_t = 0.35)]
    pub box_band_m: f32,
    /// Box mode, `--box-mask component`: depth step that still joins neighbouring pixels at zero
    /// range, m.
    #[arg(long, default_value_t = 0.03)]
    pub box_edge_abs_m: f32,
    /// Box mode, `--box-mask component`: added per metre of range, m/m.
    #[arg(long, default_value_t = 0.03)]
    pub box_edge_rel: f32,
    /// Box mode: seed of the miss / jitter / score draws.
    #[arg(long, default_value_t = 0)]
    pub box_seed: u64,
}

impl EvalArgs {
    /// The perception front end these arguments ask for (ground truth skips masks under
    /// `min_mask_px`, the perception parameter [`FullPipeline`] sets).
    pub fn perception_mode(&self) -> PerceptionChoice {
        match self.perception {
            PerceptionArg::Gt => PerceptionChoice::GroundTruth,
            PerceptionArg::Box => PerceptionChoice::Boxes(perception::BoxModeParams {
                min_visible_px: self.min_mask_px,
                miss_rate: self.box_miss_rate,
                jitter_frac: self.box_jitter_frac,
                score_noise: self.box_score_noise,
                mask: match self.box_mask {
                    BoxMaskArg::Band => perception::BoxMask::Band { band_m: self.box_band_m },
                    BoxMaskArg::Component => {
                        perception::BoxMask::Component { edge_abs_m: self.box_edge_abs_m, edge_rel: self.box_edge_rel }
                    }
                },
                seed: self.box_seed,
            }),
        }
    }
}

/// The real pipeline, in process.
pub struct FullPipeline {
    fusion: FusionParams,
    planner: GoalPlannerNodeParams,
    policy: AmbiguityPolicy,
    perception: PerceptionChoice,
    /// Smallest ground-truth mask that becomes a detection, pixels.
    min_mask_px: usize,
}

/// A built map with what commands need.
pub struct FullMap {
    map: Map,
    planner: Option<goal_planner::GoalPlanner>,
    objects: Vec<SceneObject>,
}

impl Pipeline for FullPipeline {
    type Map = FullMap;

    fn name(&self) -> String {
        match self.perception {
            PerceptionChoice::Boxes(_) => "full_box".into(),
            _ => "full".into(),
        }
    }

    fn build(&self, scene: SceneInput<'_>) -> Result<FullMap, PipelineError> {
        let reader = BagReader::open(scene.bag)?;
        // Exact closed-set labels: one-hot label text, so fusion is scored without a text model.
        let params = perception::PerceptionParams { min_mask_px: self.min_mask_px, ..Default::default() };
        let front = FramePerception::from_params(params, self.perception, LabelText::OneHot)?;
        let mut pool = map_builder::PerceptionPool::new(vec![front])?;
        let (map, stats, _) = crate::pipeline::build_map_from_reader(&reader, &mut pool, &self.fusion, None, |_| {})
            .map_err(|e| -> PipelineError { format!("{e:#}").into() })?;
        tracing::info!(instances = map.instances.len(), frames = stats.frames, "map built");
        let planner = match Grid::from_map(&map, &self.planner.grid)
            .and_then(|g| goal_planner::GoalPlanner::new(g, self.planner.planner.clone()))
        {
            Ok(p) => Some(p),
            Err(e) => {
                tracing::warn!(error = %e, "no occupancy grid from the map; goals fall back to geometry only");
                None
            }
        };
        let (objects, _) = llm_bridge::scene_objects(&map);
        Ok(FullMap { map, planner, objects })
    }

    fn summarize(&self, map: &FullMap) -> MapSummary {
        MapSummary {
            instances: map
                .map
                .instances
                .iter()
                .map(|i| MapInstance {
                    id: i.id,
                    label: i.label.clone(),
                    aabb_min: i.aabb.min_m.map(f64::from),
                    aabb_max: i.aabb.max_m.map(f64::from),
                    points_m: i.points_m.clone(),
                })
                .collect(),
        }
    }

    fn command(&self, map: &FullMap, text: &str, start: &Viewpoint) -> Result<Vec<GoalOutcome>, PipelineError> {
        let viewer = *start;
        let parser = RuleParser::default();
        let resolver = Resolver::with_policy(self.policy);
        let goals = llm_bridge::GridGoals {
            planner: map.planner.as_ref(),
            map: &map.map,
            geometric: llm_bridge::GeometricGoalPlanner::default(),
        };
        let mut nav = ArriveAtOnce;
        let mut outcomes: Vec<GoalOutcome> = Vec::new();
        let mut notes: Vec<String> = Vec::new();
        let mut on_event = |e: &StatusEvent| match e {
            StatusEvent::Executing { instances, goal, .. } => outcomes.push(GoalOutcome {
                instance_id: instances.first().map(|i| i.0),
                goal_xy_m: Some([goal.x_m, goal.y_m]),
                goal_yaw_rad: Some(goal.yaw_rad),
                planner_reachable: map.planner.as_ref().map(|_| true),
                message: String::new(),
            }),
            StatusEvent::NeedsClarification { question, .. } => notes.push(question.clone()),
            StatusEvent::Failed { reason, .. } => notes.push(reason.clone()),
            _ => {}
        };
        let cfg = ExecConfig { step_timeout_s: 5.0, update_viewer: true };
        let result = llm_bridge::run_command(
            text,
            &parser,
            &map.objects,
            &viewer,
            &resolver,
            &goals,
            &mut nav,
            &CancelToken::new(),
            &cfg,
            &mut on_event,
        );
        if let Some(last) = outcomes.last_mut() {
            last.message = notes.join("; ");
        }
        match result {
            Ok(_) => Ok(outcomes),
            Err(e) if outcomes.is_empty() => Err(e.into()),
            Err(e) => {
                tracing::debug!(error = %e, "command stopped after {} step(s)", outcomes.len());
                Ok(outcomes)
            }
        }
    }
}

/// A navigator that arrives instantly: the evaluation scores goals, not driving.
struct ArriveAtOnce;

impl Navigator for ArriveAtOnce {
    fn navigate(&mut self, _goal: &NavGoal, _ctx: &StepContext) -> Result<NavOutcome, NavError> {
        Ok(NavOutcome::Succeeded)
    }
}

fn read_optional(given: &Option<PathBuf>, default: &str) -> Result<Option<PathBuf>> {
    match given {
        Some(p) if !p.is_file() => bail!("{} does not exist", p.display()),
        Some(p) => Ok(Some(p.clone())),
        None => Ok(Path::new(default).is_file().then(|| PathBuf::from(default))),
    }
}

/// ReferIt3D selection accuracy of the rule parser + resolver, per reference type.
pub fn referit3d(dir: &Path) -> Result<Vec<ReferenceAccuracy>> {
    let scenes = dir.join("scenes");
    if !scenes.is_dir() {
        bail!("{}: no scenes/ folder (expected the ReferIt3D layout of ../shared/data/referit3d)", dir.display());
    }
    let parser = RuleParser::default();
    let resolver = Resolver::with_policy(AmbiguityPolicy::BestGuess);
    let source = llm_bridge::referit::SceneSource::Dir(scenes);
    let mut out = Vec::new();
    for name in ["sr3d_dev.csv", "nr3d_dev.csv"] {
        let csv = dir.join(name);
        if !csv.is_file() {
            continue;
        }
        let cases = llm_bridge::referit::load_cases(&csv).with_context(|| format!("reading {}", csv.display()))?;
        let (_, summary) = llm_bridge::referit::evaluate(&cases, &source, &parser, &resolver);
        let by_type =
            summary.groups.iter().map(|(g, (c, t))| (g.clone(), (*t, *c, *c as f64 / (*t).max(1) as f64))).collect();
        out.push(ReferenceAccuracy {
            name: name.trim_end_matches(".csv").to_string(),
            n: summary.overall.1,
            correct: summary.overall.0,
            accuracy: summary.accuracy(),
            by_type,
        });
    }
    if out.is_empty() {
        bail!("{}: neither sr3d_dev.csv nor nr3d_dev.csv", dir.display());
    }
    Ok(out)
}

/// Run `o3dsim eval`.
pub fn run(args: EvalArgs) -> Result<()> {
    let mut dirs: Vec<PathBuf> = args.scenes.clone();
    let layout: synth::layout::LayoutStyle = args.layout.into();
    for seed in &args.seeds {
        let dir = match layout {
            synth::layout::LayoutStyle::Standard => args.cache.join(format!("seed_{seed}")),
            synth::layout::LayoutStyle::Clutter => args.cache.join(format!("clutter_seed_{seed}")),
        };
        let synth_cfg = synth::SynthConfig { layout, ..synth::SynthConfig::default() };
        synth::demo::ensure_scene(&dir, *seed, &synth_cfg).with_context(|| format!("generating seed {seed}"))?;
        dirs.push(dir);
    }
    if dirs.is_empty() {
        let demo = synth::demo::default_demo_dir();
        let bag =
            synth::ensure_demo(&demo).with_context(|| format!("preparing the demo scene in {}", demo.display()))?;
        dirs.push(bag.parent().map(Path::to_path_buf).unwrap_or(demo));
    }
    let cfg = EvalConfig { success_radius_m: args.success_radius_m, ..EvalConfig::default() };
    let mut scenes = Vec::new();
    for dir in &dirs {
        tracing::info!(scene = %dir.display(), pipeline = ?args.pipeline, "evaluating");
        let report = match args.pipeline {
            PipelineArg::Oracle => evaluate_scene(&OraclePipeline::default(), dir, &cfg)?,
            PipelineArg::Full => {
                let fusion = match read_optional(&args.fusion_params, "params/map_builder.yaml")? {
                    Some(p) => FusionParams::load(&p).with_context(|| format!("fusion params {}", p.display()))?,
                    None => FusionParams::default(),
                };
                let planner = match read_optional(&args.planner_params, "params/goal_planner.yaml")? {
                    Some(p) => {
                        let text = std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
                        GoalPlannerNodeParams::from_ros_yaml(&text, "goal_planner").context("goal_planner params")?
                    }
                    None => GoalPlannerNodeParams::default(),
                };
                let policy = match args.policy {
                    PolicyArg::BestGuess => AmbiguityPolicy::BestGuess,
                    PolicyArg::Ask => AmbiguityPolicy::Ask,
                };
                let p = FullPipeline {
                    fusion,
                    planner,
                    policy,
                    perception: args.perception_mode(),
                    min_mask_px: args.min_mask_px,
                };
                evaluate_scene(&p, dir, &cfg)?
            }
        };
        scenes.push(report);
    }
    let mut report = EvalReport::from_scenes(scenes);
    if let Some(dir) = &args.referit3d {
        report.referit3d = referit3d(dir)?;
    }
    if let Some(path) = &args.report {
        let text = serde_json::to_string_pretty(&report)?;
        crate::out::save_text(path, &(text + "\n"))?;
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
        for s in &report.scenes {
            let failed: Vec<&synth::eval::QueryResult> = s.queries.iter().filter(|q| !q.success).collect();
            if !failed.is_empty() {
                println!("\n{}: {} failed:", s.scan_id, failed.len());
                for q in failed {
                    let picks: Vec<String> = q
                        .steps
                        .iter()
                        .map(|st| {
                            format!(
                                "want {:?} got {:?} ({}), d={}",
                                st.expected_ids,
                                st.selected_truth_id,
                                if st.reachable { "reachable" } else { "unreachable" },
                                st.distance_to_target_m.map_or("-".into(), |d| format!("{d:.2} m"))
                            )
                        })
                        .collect();
                    println!("  {} [{}] {}: {}  {}", q.id, q.kind.name(), q.text, picks.join(" | "), q.message);
                }
            }
            if !s.mapping.missed.is_empty() {
                println!("{}: objects not in the map: {}", s.scan_id, s.mapping.missed.join(", "));
            }
        }
    }
    Ok(())
}
