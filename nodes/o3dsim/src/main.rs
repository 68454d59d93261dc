//! `o3dsim`: the offline CLI. Runs the same libraries as the ROS 2 nodes in one process, so every
//! stage can be run, tested and benchmarked without DDS.

mod cmd_bag;

use clap::Parser;

/// Open-set 3D semantic instance maps for language navigation (O3D-SIM), offline tools.
#[derive(Debug, Parser)]
#[command(name = "o3dsim", version, about)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Debug, clap::Subcommand)]
enum Cmd {
    /// rosbag2 MCAP bags: import datasets and recordings, show what a bag holds.
    #[command(subcommand)]
    Bag(cmd_bag::BagCmd),
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "info".into()))
        .with_writer(std::io::stderr)
        .init();
    let cli = Cli::parse();
    let result = match cli.cmd {
        Cmd::Bag(c) => cmd_bag::run(c),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
