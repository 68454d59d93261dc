//! `o3dsim goal <map> "<phrase>"`: offline language goal. Loads an `.o3dsim` map, ranks its
//! instances against the phrase (clip_query), builds the occupancy grid and plans a reachable
//! goal next to the best match (goal_planner), prints instance, score, goal pose and path
//! length, and optionally draws the map picture (`--png`: grid, instances, trajectory, path,
//! start and goal; the same renderer as `o3dsim map render`) or exports the grid as a Nav2
//! map_server YAML+PGM pair (`--export-grid`). The start defaults to the map's last trajectory
//! pose (where the robot stood when recording ended). No ROS needed.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use clip_query::{ClipQueryNodeParams, EmbeddingSpace, Encoder, QueryOutcome};
use goal_planner::{
    GoalKind, GoalPlan, GoalPlanner, GoalPlannerNodeParams, Grid, MapPicture, OccupancyLayer, PictureOptions, Pose2D,
    RenderMark, Target, TargetObject,
};
use o3dsim_msgs::map::Map;

/// Arguments of `o3dsim goal`.
#[derive(Debug, clap::Args)]
pub struct GoalArgs {
    /// The `.o3dsim` map file.
    pub map: PathBuf,
    /// What to go to, e.g. "the sofa".
    pub phrase: String,
    /// Primitive: go_to, go_near, go_between, go_left_of, go_right_of, go_in_front_of, go_behind, face
    /// (`left_of`, `right_of`, `in_front_of`, `behind` are read too).
    #[arg(long, default_value = "go_to")]
    pub kind: String,
    /// Second object phrase (go_between only), e.g. --and "the tv".
    #[arg(long = "and")]
    pub and_phrase: Option<String>,
    /// Robot start "x,y,yaw" in map (m, m, rad); default: the map's last trajectory pose (the
    /// camera's position and heading), else start_pose of the goal_planner params.
    #[arg(long, allow_hyphen_values = true)]
    pub start: Option<String>,
    /// Print one JSON object instead of text.
    #[arg(long)]
    pub json: bool,
    /// Draw the map picture (grid, instances, trajectory, path, start, goal, legend) into this PNG.
    #[arg(long)]
    pub png: Option<PathBuf>,
    /// Pixels per grid cell in the PNG (raised for small maps).
    #[arg(long, default_value_t = 4)]
    pub png_scale: u32,
    /// Write the raw grid as a Nav2 map_server pair: this YAML plus a PGM next to it.
    #[arg(long)]
    pub export_grid: Option<PathBuf>,
    /// Embedding space: auto, clip, text or lexical (overrides clip_query params).
    #[arg(long)]
    pub space: Option<String>,
    /// CLIP text tower ONNX (overrides clip_query params' clip_text_model_path).
    #[arg(long)]
    pub clip_text_model: Option<PathBuf>,
    /// MiniLM model folder (overrides clip_query params' minilm_model_dir).
    #[arg(long)]
    pub minilm_dir: Option<PathBuf>,
    /// Absolute match threshold for the chosen space (overrides the params).
    #[arg(long)]
    pub threshold: Option<f32>,
    /// goal_planner params YAML (default: params/goal_planner.yaml when present).
    #[arg(long)]
    pub planner_params: Option<PathBuf>,
    /// clip_query params YAML (default: params/clip_query.yaml when present).
    #[arg(long)]
    pub query_params: Option<PathBuf>,
}

/// Reads a ROS params file given explicitly (must exist) or at its default path (optional).
pub(crate) fn read_params(given: &Option<PathBuf>, default: &str) -> Result<Option<String>> {
    match given {
        Some(p) => Ok(Some(std::fs::read_to_string(p).with_context(|| format!("reading {}", p.display()))?)),
        None if Path::new(default).is_file() => {
            Ok(Some(std::fs::read_to_string(default).with_context(|| format!("reading {default}"))?))
        }
        None => Ok(None),
    }
}

fn parse_start(s: &str) -> Result<Pose2D> {
    let v: Vec<f64> = s
        .split(',')
        .map(|t| t.trim().parse::<f64>().with_context(|| format!("--start: '{t}' is not a number")))
        .collect::<Result<_>>()?;
    match v.as_slice() {
        [x, y] => Ok(Pose2D::new(*x, *y, 0.0)),
        [x, y, yaw] => Ok(Pose2D::new(*x, *y, *yaw)),
        _ => bail!("--start wants x,y[,yaw], got '{s}'"),
    }
}

fn run_query(
    phrase: &str,
    map: &Map,
    space: EmbeddingSpace,
    enc: &Option<Encoder>,
    params: &clip_query::QueryParams,
) -> Result<QueryOutcome> {
    let cands = clip_query::candidates(map, space);
    Ok(match enc {
        Some(e) => clip_query::query(phrase, space, e, &cands, params)?,
        None => clip_query::rank_lexical(phrase, &cands, params),
    })
}

/// Runs `o3dsim goal`.
/// The map's instances as marks for the top-down picture: centroid, in the instance's colour
/// (the one the map server's markers use).
pub(crate) fn instance_marks(map: &Map) -> Vec<RenderMark> {
    map.instances
        .iter()
        .map(|i| {
            let c = map_server::instance_color(i.id, 1.0);
            RenderMark {
                xy_m: [f64::from(i.centroid_m[0]), f64::from(i.centroid_m[1])],
                rgb: [c.r, c.g, c.b].map(|v| (v * 255.0) as u8),
            }
        })
        .collect()
}

pub fn run(args: GoalArgs) -> Result<()> {
    let map = Map::load(&args.map).with_context(|| format!("loading map {}", args.map.display()))?;
    let kind: GoalKind = args.kind.parse()?;
    let planner_text = read_params(&args.planner_params, "params/goal_planner.yaml")?;
    let phrase = match &planner_text {
        Some(t) => goal_planner::PhraseParams::from_ros_yaml(t, "goal_planner").context("goal_planner params")?,
        None => goal_planner::PhraseParams::default(),
    };
    let gp = match planner_text {
        Some(t) => GoalPlannerNodeParams::from_ros_yaml(&t, "goal_planner").context("goal_planner params")?,
        None => GoalPlannerNodeParams::default(),
    };
    let mut qp = match read_params(&args.query_params, "params/clip_query.yaml")? {
        Some(t) => ClipQueryNodeParams::from_ros_yaml(&t, "clip_query").context("clip_query params")?,
        None => ClipQueryNodeParams::default(),
    };
    if let Some(s) = &args.space {
        qp.embedding_space = s.clone();
    }
    let clip_path = args
        .clip_text_model
        .clone()
        .or_else(|| (!qp.clip_text_model_path.is_empty()).then(|| PathBuf::from(&qp.clip_text_model_path)));
    let minilm_dir = args
        .minilm_dir
        .clone()
        .or_else(|| (!qp.minilm_model_dir.is_empty()).then(|| PathBuf::from(&qp.minilm_model_dir)));
    let mut warnings = Vec::new();
    // The one space and encoder rule of every query side (clip_query::models).
    let path_str = |p: &Option<PathBuf>| p.as_ref().map(|p| p.display().to_string()).unwrap_or_default();
    let mut models = clip_query::models::TextModels::new(&path_str(&clip_path), &path_str(&minilm_dir));
    let (space, encoder) = models.choose(&map, qp.space()?)?;
    if encoder.is_none() {
        warnings.push("no text encoder fits the map: the lexical label match (no synonyms)".into());
    }
    if let Some(t) = args.threshold {
        match space {
            EmbeddingSpace::Clip => qp.query.clip_threshold = t,
            EmbeddingSpace::Text => qp.query.text_threshold = t,
            EmbeddingSpace::Lexical => qp.query.lexical_threshold = t,
        }
    }

    let mut phrases = vec![args.phrase.as_str()];
    if kind == GoalKind::GoBetween {
        phrases.push(args.and_phrase.as_deref().context("go_between needs --and \"<second object>\"")?);
    }
    let outcomes: Vec<QueryOutcome> =
        phrases.iter().map(|p| run_query(p, &map, space, &encoder, &qp.query)).collect::<Result<_>>()?;

    let grid = Grid::from_map(&map, &gp.grid).context("building the occupancy grid")?;
    if let Some(y) = &args.export_grid {
        let f = goal_planner::write_map_server_files(&grid, y, OccupancyLayer::Raw)?;
        warnings.push(format!("grid exported to {} + {}", f.yaml_path.display(), f.pgm_path.display()));
    }
    let (start, start_source) = match (&args.start, map.trajectory.last()) {
        (Some(s), _) => (parse_start(s)?, "--start"),
        (None, Some(last)) => {
            let xy = last.xy_m();
            (Pose2D::new(xy[0], xy[1], last.heading_yaw_rad()), "the map's last trajectory pose")
        }
        (None, None) => {
            let p = gp.start_pose;
            (Pose2D::new(p[0], p[1], p[2]), "start_pose of the goal_planner params (the map has no trajectory)")
        }
    };
    let planner = GoalPlanner::new(grid, gp.planner.clone())?;

    // The instance of each phrase: the one parser and resolver of every query side (the same
    // instance the llm_bridge and the goal_planner node pick for these words); the ranking
    // above is shown for its scores.
    let resolver = grounding::resolver_for(&map, &phrase.matcher, &phrase.resolver, "auto", &mut models)
        .map_err(anyhow::Error::msg)?;
    let grounder = grounding::PhraseGrounder::new(resolver);
    let (objects, _) = grounding::scene_objects(&map);
    let viewer = grounding::Viewpoint::at_floor(start);
    let chosen: Result<Vec<&o3dsim_msgs::map::MapInstance>, String> = phrases
        .iter()
        .map(|p| {
            let r = grounder.ground(p, &objects, &viewer).map_err(|e| e.to_string())?;
            map.instance(r.id).ok_or_else(|| format!("the map has no instance #{}", r.id))
        })
        .collect();
    let plan: Option<Result<GoalPlan, goal_planner::PlanError>> = chosen.as_ref().ok().map(|insts| {
        let objs: Vec<TargetObject<'_>> = insts.iter().map(|i| TargetObject::from_instance(i)).collect();
        Target::new(kind, &objs).and_then(|t| planner.plan(Some(start), &t))
    });
    let no_match = chosen.as_ref().err().cloned().unwrap_or_default();

    if let Some(png) = &args.png {
        let ok_plan = plan.as_ref().and_then(|p| p.as_ref().ok());
        let outcome = match &plan {
            Some(Ok(p)) => format!("goal ({:.2}, {:.2}), path {:.2} m", p.goal.x_m, p.goal.y_m, p.path_length_m),
            Some(Err(e)) => format!("no goal: {e}"),
            None => "no instance matches".to_string(),
        };
        let title = [
            args.map.file_name().map_or(args.map.display().to_string(), |n| n.to_string_lossy().into_owned()),
            format!("{} \"{}\"", kind, phrases.join("\" + \"")),
            outcome,
        ];
        let picture = MapPicture { map: Some(&map), plan: ok_plan, start: Some(start), title: &title };
        let opts = PictureOptions { pixels_per_cell: args.png_scale, ..PictureOptions::default() };
        crate::out::save_image(&goal_planner::render_map(planner.grid(), &picture, &opts), png)?;
    }

    let g = planner.grid();
    if args.json {
        let plan_json = match &plan {
            Some(Ok(p)) => serde_json::to_value(p)?,
            _ => serde_json::Value::Null,
        };
        let error = match &plan {
            None => Some(no_match.clone()),
            Some(Err(e)) => Some(e.to_string()),
            Some(Ok(_)) => None,
        };
        let out = serde_json::json!({
            "map": args.map.display().to_string(),
            "start": start,
            "start_source": start_source,
            "space": space.name(),
            "queries": outcomes,
            "plan": plan_json,
            "grid": { "width_cells": g.width_cells(), "height_cells": g.height_cells(), "resolution_m": g.resolution_m(),
                      "origin_xy_m": g.origin_xy_m(), "floor_z_m": g.floor_z_m(), "stats": g.stats() },
            "warnings": warnings,
            "error": error,
        });
        println!("{}", serde_json::to_string_pretty(&out)?);
    } else {
        println!(
            "map: {} ({} instances, spaces: {:?}); grid {}x{} cells at {} m, floor z {:.2} m",
            args.map.display(),
            map.instances.len(),
            map.embedding_spaces(),
            g.width_cells(),
            g.height_cells(),
            g.resolution_m(),
            g.floor_z_m()
        );
        for w in &warnings {
            println!("warning: {w}");
        }
        for o in &outcomes {
            println!("query: {}", o.message);
            let top: Vec<String> =
                o.ranked.iter().take(5).map(|r| format!("{} #{} {:.3}", r.label, r.id, r.score)).collect();
            println!("  ranked ({} space, threshold {:.3}): {}", o.space, o.threshold, top.join(", "));
        }
        println!("start: x={:.2} y={:.2} yaw={:.2} rad ({start_source})", start.x_m, start.y_m, start.yaw_rad);
        if let Some(Ok(p)) = &plan {
            let names: Vec<String> = p
                .instance_ids
                .iter()
                .map(|id| map.instance(*id).map_or(format!("#{id}"), |i| format!("{} #{}", i.label, i.id)))
                .collect();
            // The text score of the instance the resolver picked (its rank may not be first:
            // ordinals and relations choose among the matches).
            let score = outcomes
                .first()
                .and_then(|o| o.ranked.iter().find(|r| p.instance_ids.first() == Some(&r.id)))
                .map_or(0.0, |r| r.score);
            println!("instance: {} (score {score:.3})", names.join(" and "));
            println!(
                "goal ({}): x={:.3} y={:.3} yaw={:.3} rad ({:.1} deg) in map; {:.2} m from the object",
                p.kind,
                p.goal.x_m,
                p.goal.y_m,
                p.goal.yaw_rad,
                p.goal.yaw_rad.to_degrees(),
                p.goal_to_footprint_m
            );
            println!(
                "path: {:.2} m along {} cells (8-connected, sqrt(2) per diagonal step)",
                p.path_length_m,
                p.path_cells.len()
            );
            for w in &p.warnings {
                println!("warning: {w}");
            }
        }
        if let Some(png) = &args.png {
            println!("png: {}", png.display());
        }
    }
    match plan {
        None => bail!("{no_match}"),
        Some(Err(e)) => Err(e).context("no goal published"),
        Some(Ok(_)) => Ok(()),
    }
}
