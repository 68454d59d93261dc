//! `o3dsim`: the CLI. Runs the same libraries as the ROS 2 nodes in one process, so every
//! stage can be run, tested and benchmarked without DDS.

mod cmd_bag;
mod cmd_build;
mod cmd_command;
mod cmd_eval;
mod cmd_goal;
mod cmd_ground;
mod cmd_launch;
mod cmd_map;
mod cmd_play;
mod cmd_synth;
mod out;
mod pipeline;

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
    /// rosbag2 MCAP bags: import datasets and recordings, show what a bag holds, replay on DDS.
    #[command(subcommand)]
    Bag(cmd_bag::BagCmd),
    /// O3D-SIM maps: build, inspect, render, export.
    #[command(subcommand)]
    Map(MapTop),
    /// Run the perception front end over a bag and print (or draw) what it finds per frame.
    Perceive(cmd_build::PerceiveArgs),
    /// Generate a synthetic furnished room with ground truth as a rosbag2 MCAP bag.
    Synth(cmd_synth::SynthArgs),
    /// Find the instance a phrase describes and plan a reachable goal next to it (offline).
    Goal(cmd_goal::GoalArgs),
    /// Resolve referring expressions against an object list (ReferIt3D scenes).
    Ground(cmd_ground::GroundArgs),
    /// Success rate of language navigation on synthetic scenes (map build → command → goal).
    Eval(cmd_eval::EvalArgs),
    /// Start the node suite as supervised processes (logs prefixed, crashed nodes restarted).
    Launch(cmd_launch::LaunchArgs),
    /// Send language commands to the running llm_bridge node over DDS and report each outcome.
    Command(cmd_command::CommandArgs),
}

#[derive(Debug, clap::Subcommand)]
enum MapTop {
    /// Build a map from a bag (perception + O3D-SIM fusion), offline.
    Build(cmd_build::BuildArgs),
    #[command(flatten)]
    Other(cmd_map::MapCmd),
}

fn main() -> std::process::ExitCode {
    // The nodes' filter: o3dsim at info, dependencies at warn, the DDS stack at error (RUST_LOG overrides).
    o3dsim_kit::logging::init("info");
    let cli = Cli::parse();
    // Commands that only read and write files: SIGINT/SIGTERM removes the temporary files of
    // unfinished atomic writes (a bag being imported, a map being saved) and exits. The DDS
    // commands (launch, command, bag play) install their own handlers for a clean stop.
    let dds = matches!(cli.cmd, Cmd::Launch(_) | Cmd::Command(_) | Cmd::Bag(cmd_bag::BagCmd::Play(_)));
    if !dds {
        let handler = ctrlc::set_handler(|| {
            let removed = o3dsim_msgs::files::remove_temp_files();
            eprintln!("interrupted: removed {removed} unfinished output file(s)");
            std::process::exit(130);
        });
        if let Err(e) = handler {
            eprintln!("warning: no interrupt handler ({e}); an interrupted write may leave a temporary file");
        }
    }
    let result = match cli.cmd {
        Cmd::Bag(c) => cmd_bag::run(c),
        Cmd::Map(MapTop::Build(a)) => cmd_build::run_build(a),
        Cmd::Map(MapTop::Other(c)) => cmd_map::run(c),
        Cmd::Perceive(a) => cmd_build::run_perceive(a),
        Cmd::Synth(a) => cmd_synth::run(a),
        Cmd::Goal(a) => cmd_goal::run(a),
        Cmd::Ground(a) => cmd_ground::run(a),
        Cmd::Launch(a) => cmd_launch::run(a),
        Cmd::Command(a) => cmd_command::run(a),
        Cmd::Eval(a) => cmd_eval::run(a),
    };
    match result {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
