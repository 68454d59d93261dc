//! Helpers for tests and benchmarks that open DDS.

/// Panics unless the process runs inside `shared/tools/netns-lo` (a private network namespace
/// with only loopback, which sets `O3DSIM_IN_NETNS=1`), so that no DDS multicast can leave the
/// machine. Call first in every test that opens a DDS participant; run such tests with
/// `../shared/tools/netns-lo cargo test ...`.
pub fn require_netns() {
    if let Err(why) = netns_check(std::env::var("O3DSIM_IN_NETNS").ok().as_deref()) {
        panic!("{why}");
    }
}

/// The check behind [`require_netns`], on the value of `O3DSIM_IN_NETNS`.
pub fn netns_check(value: Option<&str>) -> Result<(), &'static str> {
    match value {
        Some("1") => Ok(()),
        _ => Err("this test opens DDS and must run inside a loopback-only network namespace: \
                  run it as `../shared/tools/netns-lo cargo test ...` (O3DSIM_IN_NETNS=1 is not set)"),
    }
}

/// A DDS domain id for one test run (from `ROS_DOMAIN_ID`, else derived from the process id),
/// so that concurrent test binaries in one namespace do not hear each other.
pub fn test_domain_id() -> u16 {
    std::env::var("ROS_DOMAIN_ID").ok().and_then(|s| s.parse().ok()).unwrap_or((std::process::id() % 200) as u16 + 10)
}

/// A node process started by a test: killed when dropped, so a failing test leaves no node
/// behind.
pub struct ChildGuard {
    /// The process.
    pub child: std::process::Child,
    /// Its name, for messages.
    pub name: String,
}

impl ChildGuard {
    /// Starts `exe --ros-args ARGS` on `domain` from `cwd`, logs to the test's stderr.
    pub fn spawn(exe: &std::path::Path, name: &str, domain: u16, cwd: &std::path::Path, ros_args: &[String]) -> Self {
        let child = std::process::Command::new(exe)
            .current_dir(cwd)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "info,rustdds=warn,ros2_client=warn".into()))
            .arg("--ros-args")
            .args(ros_args)
            .spawn()
            .unwrap_or_else(|e| panic!("spawning {}: {e}", exe.display()));
        Self { child, name: name.to_string() }
    }

    /// Panics when the process has exited.
    pub fn assert_running(&mut self) {
        if let Ok(Some(status)) = self.child.try_wait() {
            panic!("{} exited: {status}", self.name);
        }
    }

    /// SIGTERM, then the exit status if it exits within `within`.
    pub fn terminate(&mut self, within: std::time::Duration) -> Option<std::process::ExitStatus> {
        let _ = std::process::Command::new("kill").arg("-TERM").arg(self.child.id().to_string()).status();
        let end = std::time::Instant::now() + within;
        while std::time::Instant::now() < end {
            if let Ok(Some(status)) = self.child.try_wait() {
                return Some(status);
            }
            std::thread::sleep(std::time::Duration::from_millis(50));
        }
        None
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

#[cfg(test)]
mod tests {
    #[test]
    fn netns_check_refuses_outside_the_namespace() {
        assert!(super::netns_check(None).is_err());
        assert!(super::netns_check(Some("0")).is_err());
        assert!(super::netns_check(Some("1")).is_ok());
    }
}
