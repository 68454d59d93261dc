//! Stand-alone `o3dsim map ...` for developing `nodes/o3dsim/src/cmd_map.rs` without the whole
//! CLI: `cargo run -p map_builder --features cli --example map_cli -- info room.o3dsim`.

#[path = "../../o3dsim/src/cmd_map.rs"]
mod cmd_map;

use clap::Parser;

/// `o3dsim map` subcommands.
#[derive(Debug, Parser)]
struct Cli {
    #[command(subcommand)]
    cmd: cmd_map::MapCmd,
}

fn main() -> std::process::ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| "warn".into()))
        .with_writer(std::io::stderr)
        .init();
    match cmd_map::run(Cli::parse().cmd) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
