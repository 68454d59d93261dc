//! `o3dsim bag play`: republish a bag on DDS (raw CDR, recorded types, stamps and QoS).

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Context as _;
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::params::RosArgs;
use o3dsim_kit::play::{play, PlayOptions};

/// Arguments of `o3dsim bag play`.
#[derive(Debug, clap::Args)]
pub struct PlayArgs {
    /// The rosbag2 MCAP file.
    pub bag: PathBuf,
    /// Speed factor (1 = recorded pace, 0 = as fast as possible).
    #[arg(long, default_value_t = 1.0)]
    pub rate: f64,
    /// Start over at the end until Ctrl-C.
    #[arg(long = "loop")]
    pub loop_playback: bool,
    /// Only these topics (default: all).
    #[arg(long, num_args = 1..)]
    pub topics: Vec<String>,
    /// Publish rosgraph_msgs/Clock on /clock (bag time), for use_sim_time nodes.
    #[arg(long)]
    pub clock: bool,
    /// /clock rate, Hz.
    #[arg(long, default_value_t = 40.0)]
    pub clock_hz: f64,
    /// Seconds to wait after creating the writers, for DDS discovery.
    #[arg(long, default_value_t = 1.0)]
    pub delay_s: f64,
    /// Wait up to this many seconds for every topic to have a subscriber before playing.
    #[arg(long, default_value_t = 0.0)]
    pub wait_subscribers_s: f64,
}

/// Plays the bag until its end (or Ctrl-C with `--loop`); DDS domain from `ROS_DOMAIN_ID`.
pub fn run(args: PlayArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.rate.is_finite() && args.rate >= 0.0, "--rate must be >= 0");
    let mut ctx = NodeCtx::new("o3dsim_bag_player", RosArgs::default()).context("starting the DDS participant")?;
    let opts = PlayOptions {
        rate: args.rate,
        loop_playback: args.loop_playback,
        topics: args.topics.clone(),
        clock: args.clock,
        clock_hz: args.clock_hz,
        wait_for_subscribers: Duration::from_secs_f64(args.wait_subscribers_s.max(0.0)),
        start_delay: Duration::from_secs_f64(args.delay_s.max(0.0)),
    };
    let shutdown = ctx.shutdown().clone();
    let stats =
        play(&mut ctx, &args.bag, &opts, &shutdown).with_context(|| format!("playing {}", args.bag.display()))?;
    println!(
        "played {}: {} messages published, {} skipped, {} passes, {} clock messages",
        args.bag.display(),
        stats.published,
        stats.skipped,
        stats.passes,
        stats.clock_messages
    );
    Ok(())
}
