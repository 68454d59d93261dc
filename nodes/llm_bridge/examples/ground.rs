//! `o3dsim ground` without the rest of the CLI: compiles and runs `nodes/o3dsim/src/cmd_ground.rs`
//! against this crate, so the subcommand is built and usable before (and besides) its wiring.
//!
//! `cargo run --release -p llm_bridge --example ground -- --scenes ../shared/data/referit3d/scenes --csv ../shared/data/referit3d/sr3d_dev.csv --json`

#[path = "../../o3dsim/src/cmd_ground.rs"]
mod cmd_ground;

use clap::Parser;

#[derive(Parser)]
#[command(name = "ground", about = "Ground ReferIt3D utterances (same as `o3dsim ground`)")]
struct Cli {
    #[command(flatten)]
    args: cmd_ground::GroundArgs,
}

fn main() -> anyhow::Result<()> {
    cmd_ground::run(Cli::parse().args)
}
