//! `o3dsim-fuzz`: runs the fuzz targets and prints, per target, the inputs run, the inputs
//! accepted, the crashes and the slowest input; exits 1 when any target crashed, ran an input
//! for more than 2 s or refused one of its valid seeds.
//!
//! ```text
//! cargo run -p o3dsim_fuzz -- --target all --iterations 1000000
//! cargo run -p o3dsim_fuzz -- --target map --replay /tmp/o3dsim-fuzz/crash-map-seed1-iter123.input
//! ```

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use clap::Parser;

/// Coverage-free mutation fuzzing of o3dsim's parsers (see docs/fuzzing.md).
#[derive(Parser, Debug)]
#[command(name = "o3dsim-fuzz", version)]
struct Cli {
    /// Target to run (`all` for every one in turn); `--list` shows them.
    #[arg(long, default_value = "all")]
    target: String,
    /// Inputs per target, seeds included.
    #[arg(long, default_value_t = 100_000)]
    iterations: u64,
    /// Seed of the input streams; the same seed gives the same inputs.
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Folder for crash inputs and the running-input files.
    #[arg(long, default_value = "target/o3dsim-fuzz")]
    out: PathBuf,
    /// An input slower than this fails the run, s.
    #[arg(long, default_value_t = 2.0)]
    slow_after_s: f64,
    /// An input slower than this is a hang: the process aborts, s.
    #[arg(long, default_value_t = 60.0)]
    hang_after_s: f64,
    /// Largest single allocation, MiB; larger requests are refused and count as crashes.
    #[arg(long, default_value_t = 1024)]
    max_alloc_mib: usize,
    /// Run one saved input against `--target` instead of fuzzing.
    #[arg(long)]
    replay: Option<PathBuf>,
    /// Write input ITERATION of `--target` for `--seed` to the output folder instead of fuzzing
    /// (any input is rebuilt from target, seed and iteration).
    #[arg(long, value_name = "ITERATION")]
    input_of: Option<u64>,
    /// List the targets and exit.
    #[arg(long)]
    list: bool,
}

fn seconds(name: &str, s: f64) -> Result<std::time::Duration> {
    std::time::Duration::try_from_secs_f64(s).with_context(|| format!("--{name} {s} is not a duration in seconds"))
}

fn main() -> Result<()> {
    let cli = Cli::parse();
    if cli.list {
        for t in o3dsim_fuzz::TARGETS {
            println!("{:<17} {}", t.name, t.about);
        }
        return Ok(());
    }
    let bytes = cli.max_alloc_mib.checked_mul(1 << 20).context("--max-alloc-mib is too large")?;
    o3dsim_fuzz::alloc::set_max_alloc_bytes(bytes);
    if let Some(path) = &cli.replay {
        let input = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let (accepted, crash) = o3dsim_fuzz::replay(&cli.target, &input)?;
        match crash {
            None => {
                println!("{}: {} bytes {}", cli.target, input.len(), if accepted { "accepted" } else { "refused" })
            }
            Some(kind) => bail!("{}: {} bytes CRASH: {kind:?}", cli.target, input.len()),
        }
        return Ok(());
    }
    if let Some(iteration) = cli.input_of {
        let target = o3dsim_fuzz::runner::find(&cli.target)?;
        let corpus = (target.seeds)()?;
        let input = o3dsim_fuzz::input_for(target, &corpus, cli.seed, iteration);
        std::fs::create_dir_all(&cli.out).with_context(|| format!("creating {}", cli.out.display()))?;
        let path = cli.out.join(format!("input-{}-seed{}-iter{iteration}.input", target.name, cli.seed));
        std::fs::write(&path, &input).with_context(|| format!("writing {}", path.display()))?;
        println!("{} ({} bytes)", path.display(), input.len());
        return Ok(());
    }
    let names: Vec<&str> = if cli.target == "all" { o3dsim_fuzz::target_names() } else { vec![cli.target.as_str()] };
    let cfg = o3dsim_fuzz::RunConfig {
        iterations: cli.iterations,
        seed: cli.seed,
        out_dir: cli.out.clone(),
        slow_after: seconds("slow-after-s", cli.slow_after_s)?,
        hang_after: seconds("hang-after-s", cli.hang_after_s)?,
        max_saved_crashes: 20,
    };
    let mut failed = Vec::new();
    for name in names {
        let report = o3dsim_fuzz::run(name, &cfg)?;
        println!("{}", if report.passed() { report.summary() } else { report.details() });
        if !report.passed() {
            failed.push(name);
        }
    }
    if !failed.is_empty() {
        bail!("fuzz targets failed: {} (inputs saved under {})", failed.join(", "), cli.out.display());
    }
    Ok(())
}
