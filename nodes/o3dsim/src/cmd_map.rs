//! `o3dsim map ...`: inspect, render and export `.o3dsim` map files, and build a demo map from
//! the built-in synthetic scene.

use std::path::{Path, PathBuf};

use anyhow::Context;
use map_builder::FusionParams;
use o3dsim_msgs::frame::Intrinsics;
use o3dsim_msgs::map::{Map, ModelInfo};
use synth::fixture::BoxRoom;

/// Subcommands of `o3dsim map`.
#[derive(Debug, clap::Subcommand)]
pub enum MapCmd {
    /// Print the header and the instances of a map (`--json` for machine-readable output).
    Info {
        /// The `.o3dsim` map file.
        map: PathBuf,
        /// Print JSON: header fields plus `{"instances":[{"id","label","centroid","points","detections"}]}`.
        #[arg(long)]
        json: bool,
    },
    /// Render the top-down map picture (the same as `o3dsim goal --png`): the occupancy grid
    /// (observed free space, unknown, occupied, inflated), instances outlined with label and
    /// id, the sensor trajectory, a scale bar and a legend.
    Render {
        /// The `.o3dsim` map file.
        map: PathBuf,
        /// Output PNG.
        #[arg(short, long, default_value = "top.png")]
        output: PathBuf,
        /// Scale, pixels per metre (raised for small maps).
        #[arg(long, default_value_t = 100.0)]
        px_per_m: f32,
        /// goal_planner params YAML for the grid (default: params/goal_planner.yaml when present).
        #[arg(long)]
        planner_params: Option<PathBuf>,
    },
    /// Export PointCloud2 (scene, instances) and a MarkerArray (boxes, labels) to MCAP for Foxglove/RViz.
    Export {
        /// The `.o3dsim` map file.
        map: PathBuf,
        /// Output MCAP file.
        #[arg(short, long, default_value = "viz.mcap")]
        output: PathBuf,
    },
    /// Build a map of the built-in synthetic room (ray-cast RGB-D, ground-truth masks): a smoke
    /// test of the fusion without bags or networks.
    Synth {
        /// Output map file.
        #[arg(short, long, default_value = "synth.o3dsim")]
        output: PathBuf,
        /// Number of views on the orbit.
        #[arg(long, default_value_t = 48)]
        frames: usize,
        /// Furniture pieces (1..=10).
        #[arg(long, default_value_t = 10)]
        objects: usize,
        /// Image width (height is 3/4 of it), pixels.
        #[arg(long, default_value_t = 640)]
        width: u32,
        /// Fusion params YAML (`map_builder: ros__parameters:`); defaults when absent.
        #[arg(long)]
        params: Option<PathBuf>,
    },
}

/// Runs one `o3dsim map` subcommand.
pub fn run(cmd: MapCmd) -> anyhow::Result<()> {
    match cmd {
        MapCmd::Info { map, json } => info(&map, json),
        MapCmd::Render { map, output, px_per_m, planner_params } => render(&map, &output, px_per_m, &planner_params),
        MapCmd::Export { map, output } => export(&map, &output),
        MapCmd::Synth { output, frames, objects, width, params } => {
            synth(&output, frames, objects, width, params.as_deref())
        }
    }
}

fn load(path: &Path) -> anyhow::Result<Map> {
    Map::load(path).with_context(|| format!("cannot load map {}", path.display()))
}

/// The `info --json` document of a map.
pub fn info_json(map: &Map) -> serde_json::Value {
    let h = &map.header;
    serde_json::json!({
        "format_version": format!("{}.{}", h.format_major, h.format_minor),
        "frame_id": h.frame_id,
        "up_axis": h.up_axis,
        "voxel_size_m": h.voxel_size_m,
        "models": h.models,
        "created": h.created,
        "scene_points": map.scene.points_m.len(),
        "scene_voxel_size_m": map.scene.voxel_size_m,
        "trajectory_poses": map.trajectory.len(),
        "last_pose": map.trajectory.last().map(|p| serde_json::json!({
            "xy_m": p.xy_m(), "z_m": p.map_from_camera_translation_m[2], "heading_yaw_rad": p.heading_yaw_rad(),
        })),
        "free_space": map.free_space.as_ref().map(|f| serde_json::json!({
            "resolution_m": f.resolution_m,
            "width_cells": f.width_cells,
            "height_cells": f.height_cells,
            "origin_xy_m": f.origin_xy_m,
            "floor_z_m": f.floor_z_m,
            "band_m": [f.band_min_height_m, f.band_max_height_m],
            "free_cells": f.free_frames.iter().filter(|n| **n > 0).count(),
            "hit_cells": f.hit_frames.iter().filter(|n| **n > 0).count(),
        })),
        "embedding_spaces": map.embedding_spaces(),
        "instances": map.instances.iter().map(|i| serde_json::json!({
            "id": i.id,
            "label": i.label,
            "label_confidence": i.label_confidence(),
            "centroid": i.centroid_m,
            "points": i.points_m.len(),
            "detections": i.num_detections,
            "aabb_min": i.aabb.min_m,
            "aabb_max": i.aabb.max_m,
            "obb_center": i.obb.center_m,
            "obb_size": i.obb.size_m(),
            "obb_yaw_rad": i.obb.yaw_rad,
        })).collect::<Vec<_>>(),
    })
}

fn info(path: &Path, json: bool) -> anyhow::Result<()> {
    let map = load(path)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&info_json(&map))?);
        return Ok(());
    }
    let h = &map.header;
    println!("{}: o3dsim map format {}.{}", path.display(), h.format_major, h.format_minor);
    println!(
        "  frame {} (up {}), voxel {} m, scene cloud {} points at {} m",
        h.frame_id,
        h.up_axis,
        h.voxel_size_m,
        map.scene.points_m.len(),
        map.scene.voxel_size_m
    );
    println!(
        "  created by {} at unix {} from {:?}: {} frames, {} detections",
        h.created.tool, h.created.created_unix_s, h.created.source, h.created.frames, h.created.detections
    );
    for m in &h.models {
        println!("  model {:<9} {} sha256 {}", m.role, m.name, m.sha256.as_deref().unwrap_or("-"));
    }
    println!("  {} instances; embedding spaces {:?}", map.instances.len(), map.embedding_spaces());
    println!(
        "  {:>4}  {:<16} {:>5} {:>7} {:>5}  {:>24}  {:>18}",
        "id", "label", "conf", "points", "dets", "centroid m", "obb size m"
    );
    for i in &map.instances {
        let c = i.centroid_m;
        let s = i.obb.size_m();
        println!(
            "  {:>4}  {:<16} {:>5.2} {:>7} {:>5}  {:>7.2} {:>7.2} {:>7.2}  {:>5.2} {:>5.2} {:>5.2}",
            i.id,
            i.label,
            i.label_confidence(),
            i.points_m.len(),
            i.num_detections,
            c[0],
            c[1],
            c[2],
            s[0],
            s[1],
            s[2]
        );
    }
    Ok(())
}

fn render(path: &Path, output: &Path, px_per_m: f32, planner_params: &Option<PathBuf>) -> anyhow::Result<()> {
    let map = load(path)?;
    let gp = match crate::cmd_goal::read_params(planner_params, "params/goal_planner.yaml")? {
        Some(t) => {
            goal_planner::GoalPlannerNodeParams::from_ros_yaml(&t, "goal_planner").context("goal_planner params")?
        }
        None => goal_planner::GoalPlannerNodeParams::default(),
    };
    let grid = goal_planner::Grid::from_map(&map, &gp.grid).context("building the occupancy grid")?;
    let s = grid.stats();
    let name = path.file_name().map_or(path.display().to_string(), |n| n.to_string_lossy().into_owned());
    let title = [
        name,
        format!("{} instances, {} poses", map.instances.len(), map.trajectory.len()),
        format!("{} free / {} unknown cells", s.cells_free, s.cells_unknown),
    ];
    let last = map.trajectory.last().map(|p| {
        let xy = p.xy_m();
        goal_planner::Pose2D::new(xy[0], xy[1], p.heading_yaw_rad())
    });
    let picture = goal_planner::MapPicture { map: Some(&map), start: last, title: &title, ..Default::default() };
    let pixels_per_cell = (f64::from(px_per_m) * grid.resolution_m()).round().max(1.0) as u32;
    let opts = goal_planner::PictureOptions { pixels_per_cell, ..Default::default() };
    let img = goal_planner::render_map(&grid, &picture, &opts);
    crate::out::save_image(&img, output)?;
    println!(
        "wrote {} ({}x{} px, {} instances, grid {}x{} cells: {} free, {} unknown, {} occupied)",
        output.display(),
        img.width(),
        img.height(),
        map.instances.len(),
        grid.width_cells(),
        grid.height_cells(),
        s.cells_free,
        s.cells_unknown,
        s.cells_occupied
    );
    Ok(())
}

fn export(path: &Path, output: &Path) -> anyhow::Result<()> {
    use o3dsim_kit::bag::BagWriter;
    let map = load(path)?;
    let stamp_ns = map.header.created.created_unix_s.saturating_mul(1_000_000_000).max(0);
    let log_ns = stamp_ns as u64;
    let mut bag = BagWriter::create(output).with_context(|| format!("cannot create {}", output.display()))?;
    // The same clouds and markers map_server publishes.
    let header = o3dsim_msgs::Header::new(stamp_ns, map.header.frame_id.clone());
    let markers = map_server::instance_markers(&map.instances, &header, &map_server::MarkerParams::default(), None);
    bag.write("/o3dsim/scene_cloud", log_ns, &o3dsim_msgs::viz::scene_cloud(&map, header.clone()))?;
    bag.write("/o3dsim/instance_cloud", log_ns, &o3dsim_msgs::viz::instances_cloud(&map, header.clone(), false))?;
    bag.write("/o3dsim/instance_markers", log_ns, &markers)?;
    bag.write(map_server::DETECTIONS_TOPIC, log_ns, &map_server::instance_detections(&map.instances, &header))?;
    bag.write("/o3dsim/instances", log_ns, &map.to_ros_instances(stamp_ns))?;
    bag.finish()?;
    println!(
        "wrote {}: /o3dsim/scene_cloud, /o3dsim/instance_cloud, /o3dsim/instance_markers, /o3dsim/detections, /o3dsim/instances (frame {})",
        output.display(),
        map.header.frame_id
    );
    Ok(())
}

fn synth(output: &Path, frames: usize, objects: usize, width: u32, params: Option<&Path>) -> anyhow::Result<()> {
    let params = match params {
        Some(p) => FusionParams::load(p)?,
        None => FusionParams::default(),
    };
    let height = width * 3 / 4;
    let f = 0.82 * width as f64;
    let intr = Intrinsics { width, height, fx: f, fy: f, cx: width as f64 / 2.0, cy: height as f64 / 2.0 };
    let scene = BoxRoom::living_room(objects);
    let mut perception = map_builder::FramePerception::exact_labels(scene.labels(), 100)?;
    let (mut map, stats) = map_builder::build_map(
        scene.frames(frames, intr, 0.003),
        |fr| perception.perceive(fr),
        &params,
        |p| {
            tracing::info!(frame = p.report.frame_index, instances = p.report.instances, "fused");
        },
    )?;
    map.header.created.source = format!("synthetic living room, {} objects, {frames} views", scene.objects().count());
    map.header.models = vec![ModelInfo { role: "text".into(), name: "one-hot-labels".into(), sha256: None }];
    map_builder::stamp_embedding_models(&mut map);
    map.save_atomic(output)?;
    println!(
        "wrote {}: {} instances from {} detections in {} frames ({:.2} ms/frame fusion)",
        output.display(),
        map.instances.len(),
        stats.detections,
        stats.frames,
        stats.total_ms() / stats.frames.max(1) as f64
    );
    Ok(())
}
