//! `o3dsim launch [params/robot.yaml]`: the node suite as separate supervised processes.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use o3dsim_kit::launch::{supervise, LaunchFile};

/// Arguments of `o3dsim launch`.
#[derive(Debug, clap::Args)]
pub struct LaunchArgs {
    /// Launch file with an `o3dsim_launch:` section.
    #[arg(default_value = "params/robot.yaml")]
    pub file: PathBuf,
    /// Stop after this many seconds (0 = until Ctrl-C).
    #[arg(long, default_value_t = 0.0)]
    pub duration_s: f64,
}

/// Starts the nodes, prefixes their logs, restarts crashed ones, stops all on Ctrl-C/SIGTERM.
pub fn run(args: LaunchArgs) -> anyhow::Result<()> {
    let lf = LaunchFile::load(&args.file)?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
    if args.duration_s > 0.0 {
        let s = stop.clone();
        let d = std::time::Duration::from_secs_f64(args.duration_s);
        std::thread::spawn(move || {
            std::thread::sleep(d);
            s.store(true, Ordering::SeqCst);
        });
    }
    let beside = std::env::current_exe().ok().and_then(|p| p.parent().map(|d| d.to_owned()));
    let width = lf.nodes.iter().map(|n| n.name.len()).max().unwrap_or(8);
    let log = Arc::new(move |node: &str, line: &str| println!("[{node:>width$}] {line}"));
    let reports = supervise(&lf, beside.as_deref(), stop, log)?;
    for r in reports {
        println!("[launch] {}: started {} time(s), exits {:?}{}", r.name, r.starts, r.exits, if r.abandoned { ", abandoned" } else { "" });
    }
    Ok(())
}
