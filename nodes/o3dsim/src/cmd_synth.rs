//! `o3dsim synth`: generate a synthetic furnished room with ground truth (bag + scene.json +
//! queries.json).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use synth::SynthConfig;

/// Arguments of `o3dsim synth`.
#[derive(Debug, clap::Args)]
pub struct SynthArgs {
    /// Scene seed (same seed, same bytes).
    #[arg(long, default_value_t = synth::DEMO_SEED)]
    pub seed: u64,
    /// Output folder (created): scene.mcap, scene.json, queries.json.
    #[arg(short = 'o', long = "out")]
    pub out: PathBuf,
    /// Generation settings (YAML with the fields of `synth::SynthConfig`, e.g. params/synth.yaml).
    #[arg(long)]
    pub params: Option<PathBuf>,
    /// Image width, pixels (overrides the params).
    #[arg(long)]
    pub width: Option<u32>,
    /// Image height, pixels.
    #[arg(long)]
    pub height: Option<u32>,
    /// Number of frames.
    #[arg(long)]
    pub frames: Option<u32>,
    /// Render on one thread (same output, for timing comparisons).
    #[arg(long)]
    pub serial: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
    /// Furniture arrangement (overrides the params): `standard` or `clutter`.
    #[arg(long, value_enum)]
    pub layout: Option<LayoutArg>,
}

/// Furniture arrangement of a generated scene (`synth::layout::LayoutStyle`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LayoutArg {
    /// The default scenes (sofa, dining table with four chairs, bed, shelves).
    Standard,
    /// Dining set with 4–8 chairs pushed in, sofa with armchairs, desks, full shelves.
    Clutter,
}

impl From<LayoutArg> for synth::layout::LayoutStyle {
    fn from(a: LayoutArg) -> Self {
        match a {
            LayoutArg::Standard => synth::layout::LayoutStyle::Standard,
            LayoutArg::Clutter => synth::layout::LayoutStyle::Clutter,
        }
    }
}

/// Reads a [`SynthConfig`] from YAML, accepting the plain fields or a ROS-style
/// `synth: ros__parameters:` wrapper.
pub fn load_config(path: &std::path::Path) -> Result<SynthConfig> {
    let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let value: serde_norway::Value =
        serde_norway::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
    let inner = value.get("synth").and_then(|v| v.get("ros__parameters")).cloned().unwrap_or(value);
    let cfg: SynthConfig =
        serde_norway::from_value(inner).with_context(|| format!("{}: not a synth configuration", path.display()))?;
    cfg.validate()?;
    Ok(cfg)
}

/// Run `o3dsim synth`.
pub fn run(args: SynthArgs) -> Result<()> {
    let mut cfg = match &args.params {
        Some(p) => load_config(p)?,
        None => SynthConfig::default(),
    };
    if let Some(w) = args.width {
        cfg.width = w;
    }
    if let Some(h) = args.height {
        cfg.height = h;
    }
    if let Some(n) = args.frames {
        cfg.num_frames = n;
    }
    cfg.parallel = !args.serial;
    if let Some(l) = args.layout {
        cfg.layout = l.into();
    }
    cfg.validate()?;
    let bar = ProgressBar::new(u64::from(cfg.num_frames));
    bar.set_style(
        ProgressStyle::with_template("{spinner} rendering [{bar:30}] {pos}/{len} frames {elapsed} (eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    let t0 = Instant::now();
    let out = synth::generate_scene(args.seed, &cfg, &args.out, |done, _| bar.set_position(u64::from(done)))
        .with_context(|| format!("generating seed {} into {}", args.seed, args.out.display()))?;
    bar.finish_and_clear();
    let seconds = t0.elapsed().as_secs_f64();
    let mut kinds: std::collections::BTreeMap<&str, usize> = std::collections::BTreeMap::new();
    for q in &out.queries.queries {
        *kinds.entry(q.kind.name()).or_default() += 1;
    }
    if args.json {
        let j = serde_json::json!({
            "seed": args.seed,
            "dir": out.dir.display().to_string(),
            "bag": out.bag_path.display().to_string(),
            "bag_bytes": out.bag_bytes,
            "frames": out.num_frames,
            "image_size": [cfg.width, cfg.height],
            "objects": out.truth.objects.len(),
            "queries": out.queries.queries.len(),
            "queries_by_kind": kinds,
            "frames_sha256": out.frames_sha256,
            "seconds": seconds,
        });
        println!("{}", serde_json::to_string_pretty(&j)?);
    } else {
        println!(
            "wrote {}: {} frames {}x{}, {:.1} MB, {} objects, {} queries ({}) in {:.1} s",
            out.dir.display(),
            out.num_frames,
            cfg.width,
            cfg.height,
            out.bag_bytes as f64 / 1e6,
            out.truth.objects.len(),
            out.queries.queries.len(),
            kinds.iter().map(|(k, n)| format!("{k} {n}")).collect::<Vec<_>>().join(", "),
            seconds
        );
        println!("frames sha256 {}", out.frames_sha256);
    }
    Ok(())
}
