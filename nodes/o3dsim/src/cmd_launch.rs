//! `o3dsim launch [params/robot.yaml]`: the node suite as separate supervised processes.
//!
//! One launch per launch file at a time (a lock in [`o3dsim_kit::launch::runtime_dir`]); the
//! nodes die with the launcher, even when it is killed with SIGKILL; a node that exhausts
//! `max_restarts` stops the launch with a non-zero exit unless it says `on_exhausted: continue`.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::Context;
use o3dsim_kit::launch::{supervise, LaunchError, LaunchFile, LaunchLock, NodeReport};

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

fn print_reports(reports: &[NodeReport]) {
    for r in reports {
        let abandoned = if r.abandoned { ", abandoned" } else { "" };
        println!("[launch] {}: started {} time(s), exits {:?}{abandoned}", r.name, r.starts, r.exits);
    }
}

/// Starts the nodes, prefixes their logs, restarts crashed ones, stops all on Ctrl-C/SIGTERM.
pub fn run(args: LaunchArgs) -> anyhow::Result<()> {
    anyhow::ensure!(
        args.duration_s.is_finite() && args.duration_s >= 0.0,
        "--duration-s must be a finite number of seconds >= 0, got {}",
        args.duration_s
    );
    let lf = LaunchFile::load(&args.file)?;
    let _lock = LaunchLock::acquire(&args.file)?;
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    ctrlc::set_handler(move || s.store(true, Ordering::SeqCst)).context("installing the Ctrl-C handler")?;
    if args.duration_s > 0.0 {
        let s = stop.clone();
        let d = std::time::Duration::try_from_secs_f64(args.duration_s).unwrap_or(std::time::Duration::MAX);
        std::thread::spawn(move || {
            std::thread::sleep(d);
            s.store(true, Ordering::SeqCst);
        });
    }
    let beside = std::env::current_exe().ok().and_then(|p| p.parent().map(|d| d.to_owned()));
    let width = lf.nodes.iter().map(|n| n.name.len()).max().unwrap_or(8);
    let log = Arc::new(move |node: &str, line: &str| println!("[{node:>width$}] {line}"));
    // On this (the main) thread: each node's parent-death signal is tied to the thread that
    // started it.
    match supervise(&lf, beside.as_deref(), stop, log) {
        Ok(reports) => {
            print_reports(&reports);
            Ok(())
        }
        Err(LaunchError::Exhausted { node, exits, max_restarts, last, reports }) => {
            print_reports(&reports);
            Err(LaunchError::Exhausted { node, exits, max_restarts, last, reports: Vec::new() }.into())
        }
        Err(e) => Err(e.into()),
    }
}
