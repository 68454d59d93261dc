//! tracing setup shared by the nodes and the CLI.
//!
//! Without `RUST_LOG`, o3dsim's own crates log at the level the binary asks for (`info`) and
//! every dependency at `warn`, except RustDDS and ros2-client at `error`: at `warn` they report
//! routine things (`ROS_DISTRO is not set`, UDP message sizes) on every start. `RUST_LOG` replaces
//! the whole filter, e.g. `RUST_LOG=info` or `RUST_LOG=info,rustdds=debug` turns them back on.

use std::io::IsTerminal;

/// The tracing targets of o3dsim's own crates (library and binary names), which get the
/// binary's default level; everything else is a dependency.
pub const OWN_TARGETS: &[&str] = &[
    "o3dsim",
    "o3dsim_kit",
    "o3dsim_msgs",
    "o3dsim_fuzz",
    "rgbd_ingest",
    "perception",
    "map_builder",
    "map_server",
    "clip_query",
    "goal_planner",
    "llm_bridge",
    "synth",
];

/// Level of dependencies' logs by default.
pub const DEPENDENCY_LEVEL: &str = "warn";

/// Dependencies quieter than [`DEPENDENCY_LEVEL`] by default, with their level: the DDS stack,
/// whose warnings are about its own environment, not about o3dsim's work.
pub const QUIET_DEPENDENCIES: &[(&str, &str)] = &[("rustdds", "error"), ("ros2_client", "error")];

/// The filter directives used when `RUST_LOG` is unset. `default` is a level (`"info"`):
/// o3dsim's crates at that level, dependencies as described in the module docs. Anything else
/// (directives with `=` or `,`) is appended as given after the dependency levels.
pub fn default_directives(default: &str) -> String {
    let mut d = vec![DEPENDENCY_LEVEL.to_string()];
    if default.contains(['=', ',']) {
        d.extend(QUIET_DEPENDENCIES.iter().map(|(t, l)| format!("{t}={l}")));
        d.push(default.to_string());
    } else {
        d.extend(OWN_TARGETS.iter().map(|t| format!("{t}={default}")));
        d.extend(QUIET_DEPENDENCIES.iter().map(|(t, l)| format!("{t}={l}")));
    }
    d.join(",")
}

/// The filter: `RUST_LOG` when set and not empty, else [`default_directives`]`(default)`; an
/// unparsable `RUST_LOG` falls back to the default too (and says so on stderr).
pub fn filter(default: &str) -> tracing_subscriber::EnvFilter {
    let fallback = || tracing_subscriber::EnvFilter::new(default_directives(default));
    match std::env::var("RUST_LOG") {
        Ok(v) if !v.trim().is_empty() => tracing_subscriber::EnvFilter::try_new(&v).unwrap_or_else(|e| {
            eprintln!("warning: RUST_LOG={v:?} is not a log filter ({e}); using the default");
            fallback()
        }),
        _ => fallback(),
    }
}

/// Installs a stderr `tracing-subscriber` with [`filter`]`(default_filter)`, with colours only
/// on a terminal. Safe to call twice (the second call does nothing).
pub fn init(default_filter: &str) {
    let _ = tracing_subscriber::fmt()
        .with_env_filter(filter(default_filter))
        .with_ansi(std::io::stderr().is_terminal())
        .with_writer(std::io::stderr)
        .try_init();
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn own_crates_at_the_level_dependencies_quiet() {
        let d = default_directives("info");
        let parts: Vec<&str> = d.split(',').collect();
        assert_eq!(parts[0], "warn", "{d}");
        for t in ["o3dsim", "o3dsim_kit", "llm_bridge", "perception", "map_server"] {
            assert!(parts.contains(&format!("{t}=info").as_str()), "{t} missing in {d}");
        }
        assert!(parts.contains(&"rustdds=error") && parts.contains(&"ros2_client=error"), "{d}");
        // It parses as a filter.
        tracing_subscriber::EnvFilter::try_new(&d).expect("valid directives");
    }

    #[test]
    fn directive_defaults_are_kept_after_the_dependency_levels() {
        let d = default_directives("info,llm_bridge=debug");
        assert!(d.starts_with("warn,"), "{d}");
        assert!(d.ends_with(",info,llm_bridge=debug"), "{d}");
        tracing_subscriber::EnvFilter::try_new(&d).expect("valid directives");
    }
}
