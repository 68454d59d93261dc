//! tracing setup shared by the nodes and the CLI.

/// Installs a stderr `tracing-subscriber` filtered by `RUST_LOG` (else `default_filter`, e.g.
/// `"info"`, with RustDDS and ros2-client at `warn`: they are chatty at `info`). Safe to call
/// twice (the second call does nothing).
pub fn init(default_filter: &str) {
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(format!("{default_filter},rustdds=warn,ros2_client=warn")));
    let _ = tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).try_init();
}
