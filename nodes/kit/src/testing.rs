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

#[cfg(test)]
mod tests {
    #[test]
    fn netns_check_refuses_outside_the_namespace() {
        assert!(super::netns_check(None).is_err());
        assert!(super::netns_check(Some("0")).is_err());
        assert!(super::netns_check(Some("1")).is_ok());
    }
}
