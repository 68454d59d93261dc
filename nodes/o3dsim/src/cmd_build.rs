//! `o3dsim map build` and `o3dsim perceive`: the offline front half of O3D-SIM on a bag.

use std::path::PathBuf;

use anyhow::Context;
use o3dsim_kit::bag::BagReader;

use crate::pipeline::{self, BuildConfig};

/// Arguments of `o3dsim map build`.
#[derive(Debug, clap::Args)]
pub struct BuildArgs {
    /// rosbag2 MCAP bag with the Azure Kinect driver's topics.
    pub bag: PathBuf,
    /// Output map (written atomically).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Fusion parameters (`map_builder: ros__parameters:`).
    #[arg(long, default_value = "params/map_builder.yaml")]
    pub params: PathBuf,
    /// Perception parameters.
    #[arg(long, default_value = "params/perception.yaml")]
    pub perception: PathBuf,
    /// Use the bag's ground-truth instance ids (`/semantic/instance_ids`); default: when present.
    #[arg(long, conflicts_with = "detector")]
    pub ground_truth: bool,
    /// Run the configured detector even when ground truth is present.
    #[arg(long)]
    pub detector: bool,
    /// Fuse at most this many frames.
    #[arg(long)]
    pub max_frames: Option<usize>,
    /// Print one line of statistics per frame.
    #[arg(long)]
    pub verbose: bool,
    /// Print a JSON summary on stdout (instances, fusion statistics, the per-stage frame budget)
    /// instead of the text summary.
    #[arg(long)]
    pub json: bool,
}

/// Builds and saves a map, printing a summary.
pub fn run_build(a: BuildArgs) -> anyhow::Result<()> {
    // Refuse a target that is the bag itself, a device, a symlink or a folder before any work.
    o3dsim_msgs::files::check_output(&a.output, &[&a.bag])?;
    let cfg = BuildConfig {
        perception_params: a.perception.clone(),
        map_params: Some(a.params.clone()),
        ground_truth: if a.ground_truth {
            Some(true)
        } else if a.detector {
            Some(false)
        } else {
            None
        },
        max_frames: a.max_frames,
    };
    let bar = indicatif::ProgressBar::new_spinner();
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} fusing frame {pos} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
    );
    let t0 = std::time::Instant::now();
    let (map, stats, times) = pipeline::build_map_from_bag(&a.bag, &cfg, |p| {
        let r = &p.report;
        bar.set_position(r.frame_index as u64 + 1);
        bar.set_message(format!("({} instances)", r.instances));
        if a.verbose {
            bar.println(format!(
                "frame {:4}: {} detections, {} lifted, {} merged, {} new, {} instances, {:.1} ms",
                r.frame_index, r.detections, r.observations, r.merged, r.created, r.instances, r.fusion_ms
            ));
        }
    })?;
    bar.finish_and_clear();
    map.save_atomic_checked(&a.output, &[&a.bag]).with_context(|| format!("saving {}", a.output.display()))?;
    let size = std::fs::metadata(&a.output).map(|m| m.len()).unwrap_or(0);
    let budget = times.per_frame_ms();
    let roles = times.perception_per_frame_ms();
    if a.json {
        let summary = serde_json::json!({
            "map": a.output.display().to_string(),
            "bytes": size,
            "frames": stats.frames,
            "frames_skipped_not_keyframes": times.frames_skipped,
            "detections": stats.detections,
            "instances": map.instances.iter().map(|i| serde_json::json!({
                "id": i.id, "label": i.label, "points": i.points_m.len(), "detections": i.num_detections,
                "centroid": i.centroid_m,
            })).collect::<Vec<_>>(),
            "wall_s": t0.elapsed().as_secs_f64(),
            "ms_per_frame": times.wall_ms / stats.frames.max(1) as f64,
            "stages_ms_per_frame": budget.iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
            "perception_ms_per_frame": roles.iter().map(|(k, v)| (k.to_string(), serde_json::json!(v))).collect::<serde_json::Map<_, _>>(),
            "stages_ms_total": times,
            "fusion": {
                "lift_ms": stats.lift_ms, "dbscan_ms": stats.dbscan_ms, "associate_ms": stats.associate_ms,
                "refine_ms": stats.refine_ms, "scene_ms": stats.scene_ms, "free_space_ms": stats.free_space_ms,
                "merged": stats.merged, "created": stats.created, "refine_merges": stats.refine_merges, "filtered": stats.filtered,
            },
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!(
        "{}: {} instances from {} frames ({} detections) in {:.1} s; fusion {:.1} ms/frame; {:.1} MiB",
        a.output.display(),
        map.instances.len(),
        stats.frames,
        stats.detections,
        t0.elapsed().as_secs_f64(),
        stats.total_ms() / stats.frames.max(1) as f64,
        size as f64 / (1024.0 * 1024.0)
    );
    for inst in &map.instances {
        let c = inst.centroid_m;
        println!(
            "  #{:<3} {:<16} {:>6} points {:>4} detections  at ({:.2}, {:.2}, {:.2})",
            inst.id,
            inst.label,
            inst.points_m.len(),
            inst.num_detections,
            c[0],
            c[1],
            c[2]
        );
    }
    let total: f64 = budget.iter().map(|(_, v)| v).sum();
    let rows: Vec<String> = budget.iter().filter(|(_, v)| *v >= 0.05).map(|(k, v)| format!("{k} {v:.1}")).collect();
    println!("frame budget {total:.1} ms/frame: {}", rows.join(", "));
    let roles: Vec<String> = roles.iter().filter(|(_, v)| *v >= 0.05).map(|(k, v)| format!("{k} {v:.1}")).collect();
    println!("perception on {} worker thread(s), ms/frame of thread time: {}", times.workers, roles.join(", "));
    if times.frames_skipped > 0 {
        println!("{} frames skipped: the camera moved less than the keyframe thresholds", times.frames_skipped);
    }
    Ok(())
}

/// Arguments of `o3dsim perceive`.
#[derive(Debug, clap::Args)]
pub struct PerceiveArgs {
    /// The bag.
    pub bag: PathBuf,
    /// Frame range `a..b` (end exclusive).
    #[arg(long, value_parser = parse_range)]
    pub frames: Option<(usize, usize)>,
    /// Perception parameters.
    #[arg(long, default_value = "params/perception.yaml")]
    pub perception: PathBuf,
    /// Print JSON lines, one per frame.
    #[arg(long)]
    pub json: bool,
    /// Write PNGs with boxes and masks drawn into this folder.
    #[arg(long)]
    pub overlay: Option<PathBuf>,
}

fn parse_range(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s.split_once("..").ok_or_else(|| format!("{s:?}: expected a..b"))?;
    let a: usize = if a.is_empty() { 0 } else { a.parse().map_err(|e| format!("{s:?}: {e}"))? };
    let b: usize = if b.is_empty() { usize::MAX } else { b.parse().map_err(|e| format!("{s:?}: {e}"))? };
    if b <= a {
        return Err(format!("{s:?}: empty range"));
    }
    Ok((a, b))
}

/// Runs the configured perception roles over the bag's frames and prints what they found.
/// Perception needs no pose: frames without TF to `map` are perceived too, and said so once.
pub fn run_perceive(a: PerceiveArgs) -> anyhow::Result<()> {
    let bag = BagReader::open(&a.bag)?;
    let perceiver = pipeline::perceiver(&a.perception)?;
    let (start, end) = a.frames.unwrap_or((0, usize::MAX));
    if let Some(dir) = &a.overlay {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    let sync = rgbd_ingest::SyncConfig { require_pose: false, ..Default::default() };
    let mut told_unposed = false;
    for (i, frame) in rgbd_ingest::frames_from_bag(&bag, &sync).enumerate().skip(start).take(end - start) {
        let f = frame?;
        // The synchroniser expresses a frame without a pose in its own camera frame.
        let posed = f.world_frame_id == sync.world_frame;
        if !posed && !told_unposed {
            told_unposed = true;
            eprintln!(
                "note: {}: no camera pose (no TF {} → {}): perceiving without poses; `o3dsim map build` needs them \
                 ({})",
                a.bag.display(),
                sync.world_frame,
                f.camera_frame_id,
                rgbd_ingest::bag::POSE_HINT
            );
        }
        let (w, h) = (f.intrinsics.width, f.intrinsics.height);
        let (dets, timings) = perceiver.perceive_timed(&f.color_rgb8, w, h, Some(&f.depth_m))?;
        let summary = perception::FrameSummary::new(i, &dets, timings);
        if a.json {
            let mut line = serde_json::to_value(&summary)?;
            if let Some(obj) = line.as_object_mut() {
                obj.insert("stamp_ns".into(), f.stamp_ns.into());
                obj.insert("posed".into(), posed.into());
            }
            println!("{}", serde_json::to_string(&line)?);
        } else {
            println!("frame {i}: {} detections ({:.1} ms)", dets.len(), summary.timings.total_ms);
            for d in &summary.detections {
                println!(
                    "  {:<14} {:.2}  box [{:.0}, {:.0}, {:.0}, {:.0}]  mask {} px",
                    d.label, d.score, d.bbox_px[0], d.bbox_px[1], d.bbox_px[2], d.bbox_px[3], d.mask_px
                );
            }
        }
        if let Some(dir) = &a.overlay {
            let path = dir.join(format!("{i:05}.png"));
            crate::out::save_image(&perception::draw_overlay(&f.color_rgb8, w, h, &dets), &path)?;
        }
    }
    Ok(())
}
