//! tracing setup shared by the nodes and the CLI.

/// Installs a stderr `tracing-subscriber` filtered by `RUST_LOG` (else `default_filter`, e.g.
/// `"info"`). Safe to call twice (the second call does nothing).
pub fn init(default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default_filter));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
