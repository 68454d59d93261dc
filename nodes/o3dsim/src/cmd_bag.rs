//! `o3dsim bag import|info`: datasets and recordings into rosbag2 MCAP, and what a bag holds.

use std::path::PathBuf;

use anyhow::Context;
use o3dsim_kit::bag::BagReader;
use o3dsim_kit::import::pose::PoseSource;
use o3dsim_kit::import::{self, ImportOptions};

/// `o3dsim bag ...`
#[derive(Debug, clap::Subcommand)]
pub enum BagCmd {
    /// Converts a dataset folder (Redwood/Open3D, TUM RGB-D) or an Azure Kinect .mkv into a
    /// rosbag2 MCAP bag with the Azure Kinect ROS driver's topics.
    Import(ImportArgs),
    /// Republishes a bag on DDS with its original types, stamps and QoS (like `ros2 bag play`).
    Play(crate::cmd_play::PlayArgs),
    /// Topics, types, counts, rates and time span of a bag (like `ros2 bag info`).
    Info {
        /// The bag.
        bag: PathBuf,
        /// Print JSON: {"topics":[{"name","type","count"}],"start_ns","end_ns"}.
        #[arg(long)]
        json: bool,
    },
}

/// Arguments of `o3dsim bag import`.
#[derive(Debug, clap::Args)]
pub struct ImportArgs {
    /// Dataset folder or `.mkv` recording.
    pub source: PathBuf,
    /// Output bag (written atomically): a `.mcap` file, or any other name for a rosbag2 folder
    /// (`NAME/NAME_0.mcap` and `NAME/metadata.yaml`, as `ros2 bag record -o NAME` writes; the
    /// folder must not exist yet).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Override intrinsics: fx,fy,cx,cy in pixels.
    #[arg(long, value_parser = parse_intrinsics)]
    pub intrinsics: Option<[f64; 4]>,
    /// Override raw depth units per metre (1000 = mm; TUM uses 5000).
    #[arg(long)]
    pub depth_scale: Option<f64>,
    /// Store decoded rgb8 on /rgb/image_raw instead of passing JPEG/PNG through on /rgb/image_raw/compressed.
    #[arg(long)]
    pub raw_color: bool,
    /// Import at most this many frames.
    #[arg(long)]
    pub max_frames: Option<usize>,
    /// A fixed camera: the pose of camera_base in map as x,y,z,roll,pitch,yaw (metres, radians;
    /// REP 103 camera_base: x forward, y left, z up; 0,0,1,0,0,0 = 1 m above the map origin
    /// looking along +x). Written as /tf_static map → camera_base, above the camera's own tree
    /// (camera_base → depth_camera_link → rgb_camera_link for an .mkv).
    #[arg(long, value_parser = parse_static_pose, allow_hyphen_values = true, value_name = "X,Y,Z,ROLL,PITCH,YAW")]
    #[arg(conflicts_with_all = ["trajectory", "tf_from"])]
    pub static_pose: Option<[f64; 6]>,
    /// Poses of camera_base in map from a file: TUM (`t tx ty tz qx qy qz qw`, matched to the
    /// frame stamps within --max-time-diff-s, interpolated between neighbours) or Redwood .log
    /// (4x4 camera-to-map matrices, pose i for frame i). Written as /tf map → camera_base.
    #[arg(long, value_name = "FILE", conflicts_with = "tf_from")]
    pub trajectory: Option<PathBuf>,
    /// Take /tf and /tf_static from another rosbag2 recording of the same run (an .mcap or a
    /// rosbag2 folder; e.g. a robot's odometry or SLAM), copied over the frames' time span;
    /// its tree must hold camera_base below map, with a sample within --max-time-diff-s of
    /// every frame.
    #[arg(long, value_name = "BAG")]
    pub tf_from: Option<PathBuf>,
    /// Largest difference between a frame stamp and the pose matched to it, s (TUM's
    /// associate.py: 0.02).
    #[arg(long, default_value_t = o3dsim_kit::import::pose::DEFAULT_MAX_TIME_DIFF_S)]
    pub max_time_diff_s: f64,
    /// Leave out frames that have no pose within --max-time-diff-s (default: an error naming
    /// the frame).
    #[arg(long)]
    pub skip_unposed: bool,
    /// Added to every frame stamp, s: puts a recording on the clock of its trajectory or TF bag
    /// (an .mkv's stamps start at 0 at the start of the recording).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub time_offset_s: f64,
}

fn parse_static_pose(s: &str) -> Result<[f64; 6], String> {
    let parsed: Result<Vec<f64>, _> = s.split(',').map(|x| x.trim().parse::<f64>()).collect();
    let v = parsed.map_err(|e| format!("{s:?}: {e}"))?;
    match <[f64; 6]>::try_from(v) {
        Ok(p) if p.iter().all(|x| x.is_finite()) => Ok(p),
        _ => Err(format!("{s:?}: expected six finite numbers x,y,z,roll,pitch,yaw (m, rad)")),
    }
}

fn parse_intrinsics(s: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> =
        s.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|e| format!("{s:?}: {e}"))?;
    match v.as_slice() {
        [fx, fy, cx, cy] if v.iter().all(|x| x.is_finite()) && *fx > 0.0 && *fy > 0.0 => Ok([*fx, *fy, *cx, *cy]),
        _ => Err(format!("{s:?}: expected fx,fy,cx,cy with positive focal lengths")),
    }
}

/// Runs a `bag` subcommand.
pub fn run(cmd: BagCmd) -> anyhow::Result<()> {
    match cmd {
        BagCmd::Import(a) => run_import(a),
        BagCmd::Play(a) => crate::cmd_play::run(a),
        BagCmd::Info { bag, json } => run_info(&bag, json),
    }
}

fn run_import(a: ImportArgs) -> anyhow::Result<()> {
    // A name without `.mcap` that is not already a file (or a device, FIFO, link: refused by
    // the file path's checks) is a new bag folder.
    let is_mcap = a.output.extension().is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    let taken_by_other = std::fs::symlink_metadata(&a.output).is_ok_and(|m| !m.is_dir());
    if is_mcap || taken_by_other {
        return import_to(a, None);
    }
    // A rosbag2 folder: the bag inside, then metadata.yaml from the bag's own summary; a
    // failed import removes the folder it made (it did not exist before).
    let dir = a.output.clone();
    let name = dir.file_name().map(|n| n.to_string_lossy().into_owned()).filter(|n| !n.is_empty() && n != "..");
    let Some(name) = name else { anyhow::bail!("{}: not a name for a bag folder", dir.display()) };
    if dir.exists() {
        anyhow::bail!("{}: already exists (a new bag folder is written, as ros2 bag record does)", dir.display());
    }
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    let file_name = format!("{name}_0.mcap");
    let written = import_to(ImportArgs { output: dir.join(&file_name), ..a }, Some(&dir))
        .and_then(|()| Ok(o3dsim_kit::bag::write_metadata(&dir, &file_name)?));
    if written.is_err() {
        let _ = std::fs::remove_dir_all(&dir);
    }
    written
}

/// Imports into the `.mcap` file `a.output` (`folder`: the bag folder it belongs to, for the
/// summary line).
fn import_to(a: ImportArgs, folder: Option<&std::path::Path>) -> anyhow::Result<()> {
    // Refuse an output that is the recording itself, a device, a symlink or a folder up front.
    let mut inputs = vec![a.source.as_path()];
    inputs.extend(a.trajectory.as_deref());
    inputs.extend(a.tf_from.as_deref());
    o3dsim_msgs::files::check_output(&a.output, &inputs)?;
    let pose = match (a.static_pose, &a.trajectory, &a.tf_from) {
        (Some(p), _, _) => PoseSource::static_from_xyz_rpy(p)?,
        (_, Some(file), _) => PoseSource::Trajectory(file.clone()),
        (_, _, Some(bag)) => PoseSource::TfFrom(bag.clone()),
        _ => PoseSource::Recorded,
    };
    if !(a.time_offset_s.is_finite() && a.time_offset_s.abs() < 9.2e9) {
        anyhow::bail!("--time-offset-s {}: need a finite number of seconds within ±9.2e9", a.time_offset_s);
    }
    let is_mkv = a.source.extension().is_some_and(|e| e.eq_ignore_ascii_case("mkv"));
    let unposed_mkv = pose == PoseSource::Recorded && is_mkv;
    let opts = ImportOptions {
        intrinsics: a.intrinsics,
        depth_scale: a.depth_scale,
        raw_color: a.raw_color,
        max_frames: a.max_frames,
        pose,
        max_time_diff_s: a.max_time_diff_s,
        skip_unposed: a.skip_unposed,
        time_offset_ns: (a.time_offset_s * 1e9).round() as i64,
    };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} importing [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let t0 = std::time::Instant::now();
    let summary = import::import(&a.source, &a.output, &opts, &mut |done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .with_context(|| format!("importing {}", a.source.display()))?;
    bar.finish_and_clear();
    let secs = t0.elapsed().as_secs_f64();
    println!(
        "{}: {} frames from {} ({}), {} messages, {:.1} MiB, {:.1} s ({:.1} frames/s)",
        folder.unwrap_or(&a.output).display(),
        summary.frames,
        a.source.display(),
        summary.source,
        summary.messages,
        summary.size_bytes as f64 / (1024.0 * 1024.0),
        secs,
        summary.frames as f64 / secs.max(1e-9)
    );
    if summary.skipped_unposed > 0 {
        println!("  {} frames left out: no pose within {} s", summary.skipped_unposed, a.max_time_diff_s);
    }
    if unposed_mkv {
        println!(
            "  no camera pose (an .mkv has none): `o3dsim perceive` works on this bag; `o3dsim map build` needs a \
             pose: import again with --static-pose, --trajectory or --tf-from"
        );
    }
    Ok(())
}

fn run_info(bag: &std::path::Path, json: bool) -> anyhow::Result<()> {
    let reader = BagReader::open(bag)?;
    let info = reader.info()?;
    if json {
        println!("{}", serde_json::to_string_pretty(&info)?);
        return Ok(());
    }
    let span_s = info.end_ns.saturating_sub(info.start_ns) as f64 * 1e-9;
    // A folder lists each of its files, as `ros2 bag info` does.
    let files: Vec<String> = reader.files().map(|p| p.display().to_string()).collect();
    println!("Files:             {}", files.join("\n                   "));
    println!("Bag size:          {:.1} MiB", info.size_bytes as f64 / (1024.0 * 1024.0));
    println!("Storage id:        mcap (profile {})", info.profile);
    println!("Duration:          {span_s:.3} s");
    println!("Start:             {} ns", info.start_ns);
    println!("End:               {} ns", info.end_ns);
    println!("Messages:          {}", info.message_count);
    println!("Topic information:");
    for t in &info.topics {
        println!(
            "  Topic: {} | Type: {} | Count: {} | Rate: {:.2} Hz | Serialization Format: {}",
            t.name, t.type_name, t.count, t.rate_hz, t.serialization_format
        );
    }
    Ok(())
}
