//! `o3dsim bag import|info`: datasets and recordings into rosbag2 MCAP, and what a bag holds.

use std::path::PathBuf;

use anyhow::Context;
use o3dsim_kit::bag::BagReader;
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
    /// Output bag (written atomically).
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
}

fn parse_intrinsics(s: &str) -> Result<[f64; 4], String> {
    let v: Vec<f64> = s.split(',').map(|x| x.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|e| format!("{s:?}: {e}"))?;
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
    // Refuse an output that is the recording itself, a device, a symlink or a folder up front.
    o3dsim_msgs::files::check_output(&a.output, &[&a.source])?;
    let opts = ImportOptions { intrinsics: a.intrinsics, depth_scale: a.depth_scale, raw_color: a.raw_color, max_frames: a.max_frames };
    let bar = indicatif::ProgressBar::new(0);
    bar.set_style(
        indicatif::ProgressStyle::with_template("{spinner} importing [{bar:40}] {pos}/{len} frames {per_sec} eta {eta}")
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
        a.output.display(),
        summary.frames,
        a.source.display(),
        summary.source,
        summary.messages,
        summary.size_bytes as f64 / (1024.0 * 1024.0),
        secs,
        summary.frames as f64 / secs.max(1e-9)
    );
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
    println!("Files:             {}", bag.display());
    println!("Bag size:          {:.1} MiB", info.size_bytes as f64 / (1024.0 * 1024.0));
    println!("Storage id:        mcap (profile {})", info.profile);
    println!("Duration:          {span_s:.3} s");
    println!("Start:             {} ns", info.start_ns);
    println!("End:               {} ns", info.end_ns);
    println!("Messages:          {}", info.message_count);
    println!("Topic information:");
    for t in &info.topics {
        println!("  Topic: {} | Type: {} | Count: {} | Rate: {:.2} Hz | Serialization Format: {}", t.name, t.type_name, t.count, t.rate_hz, t.serialization_format);
    }
    Ok(())
}
