//! A small, coverage-free mutation fuzzer on stable Rust for o3dsim's parsers of untrusted
//! input: rosbag2 MCAP bags, `.o3dsim` map files, CDR messages from DDS, PNG/JPEG and raw
//! images, language commands, LLM programs, launch and params YAML (issue 13).
//!
//! Each target ([`targets::TARGETS`]) starts from a corpus built from the project's own writers
//! and files ([`corpus`]), runs every seed unmutated, then mutated inputs ([`mutate`]) drawn
//! from a ChaCha8 stream per iteration, so any input is rebuilt from (target, seed, iteration).
//! Every input runs under `catch_unwind`; a panic, an allocation above 1 GiB ([`alloc`]), an
//! input slower than 2 s or a hang is reported with the input saved. See `docs/fuzzing.md`.

#![warn(missing_docs)]

pub mod alloc;
pub mod corpus;
pub mod mutate;
pub mod runner;
pub mod structured;
pub mod targets;

pub use runner::{input_for, replay, run, Crash, CrashKind, FuzzError, Report, RunConfig};
pub use targets::{Target, TARGETS};

/// Fuzzes the target called `name` with `iterations` inputs (seeds included) from `seed`, with
/// the default limits and output folder ([`runner::default_out_dir`]).
pub fn run_target(name: &str, iterations: u64, seed: u64) -> Result<Report, FuzzError> {
    run(name, &RunConfig::new(iterations, seed))
}

/// Names of every target, in `--target all` order.
pub fn target_names() -> Vec<&'static str> {
    TARGETS.iter().map(|t| t.name).collect()
}
