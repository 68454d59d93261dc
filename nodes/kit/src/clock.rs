//! ROS time for a node, as rclcpp keeps it: the wall clock, or — while the node's
//! `use_sim_time` parameter is true — the newest `rosgraph_msgs/Clock` on `/clock` (what
//! `o3dsim bag play --clock` and simulators publish). Before the first `/clock` message sim time
//! is 0, and a warning says so once.
//!
//! ros2-client has a sim-time clock of its own (`Node::time_now`), but its spinner subscribes to
//! `/clock` as `builtin_interfaces/msg/Time`, a type name no ROS 2 publisher offers, so Fast DDS
//! and Cyclone DDS publishers of `rosgraph_msgs/msg/Clock` never match it. This one subscribes
//! with the ROS type.

use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};
use std::sync::{Arc, Mutex};

use crate::play::Clock as ClockMsg;

/// `/clock`, the topic simulated time comes on.
pub const CLOCK_TOPIC: &str = "/clock";

/// No `/clock` message yet.
const NONE_YET: i64 = i64::MIN;

/// A node's clock; clones share the same state. Hold it no longer than the node that made it
/// (it owns a DDS reader of that node's participant).
#[derive(Clone)]
pub struct Clock {
    inner: Arc<Inner>,
}

struct Inner {
    use_sim_time: AtomicBool,
    latest_sim_ns: AtomicI64,
    warned_no_clock: AtomicBool,
    sub: Option<Mutex<ros2_client::Subscription<ClockMsg>>>,
}

impl std::fmt::Debug for Clock {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Clock")
            .field("use_sim_time", &self.use_sim_time())
            .field("latest_sim_ns", &self.latest_sim_ns())
            .finish()
    }
}

/// Nanoseconds since the epoch of a `builtin_interfaces/Time`.
pub fn time_ns(t: &o3dsim_msgs::Time) -> i64 {
    i64::from(t.sec) * 1_000_000_000 + i64::from(t.nanosec)
}

/// What [`Clock::now_ns`] returns: wall time unless `use_sim_time`; then the newest `/clock`
/// time, or 0 when none came yet (the bool: "warn, no clock yet").
pub fn pick_now_ns(use_sim_time: bool, latest_sim_ns: Option<i64>, wall_ns: i64) -> (i64, bool) {
    match (use_sim_time, latest_sim_ns) {
        (false, _) => (wall_ns, false),
        (true, Some(t)) => (t, false),
        (true, None) => (0, true),
    }
}

impl Clock {
    /// The wall clock only (no `/clock` reader; `use_sim_time` set later gives 0 forever).
    pub fn wall() -> Clock {
        Clock::from_parts(false, None)
    }

    /// A clock reading `/clock` from `sub`, in sim time from the start when `use_sim_time`.
    pub fn with_subscription(sub: ros2_client::Subscription<ClockMsg>, use_sim_time: bool) -> Clock {
        Clock::from_parts(use_sim_time, Some(sub))
    }

    fn from_parts(use_sim_time: bool, sub: Option<ros2_client::Subscription<ClockMsg>>) -> Clock {
        Clock {
            inner: Arc::new(Inner {
                use_sim_time: AtomicBool::new(use_sim_time),
                latest_sim_ns: AtomicI64::new(NONE_YET),
                warned_no_clock: AtomicBool::new(false),
                sub: sub.map(Mutex::new),
            }),
        }
    }

    /// Whether the clock gives sim time.
    pub fn use_sim_time(&self) -> bool {
        self.inner.use_sim_time.load(Ordering::SeqCst)
    }

    /// Switches between sim and wall time (the node's `use_sim_time` parameter changed).
    pub fn set_use_sim_time(&self, on: bool) {
        if self.inner.use_sim_time.swap(on, Ordering::SeqCst) != on {
            tracing::info!(use_sim_time = on, "clock source changed");
            if on && self.inner.sub.is_none() {
                tracing::warn!(
                    "use_sim_time switched on at run time, but /clock is read only when the node starts with \
                     use_sim_time:=true: time stays 0 until a restart"
                );
            }
        }
    }

    /// Takes every `/clock` message waiting and keeps the newest; returns it (ns).
    pub fn latest_sim_ns(&self) -> Option<i64> {
        if let Some(sub) = &self.inner.sub {
            if let Ok(sub) = sub.lock() {
                loop {
                    match sub.take() {
                        Ok(Some((msg, _))) => self.inner.latest_sim_ns.store(time_ns(&msg.clock), Ordering::SeqCst),
                        Ok(None) => break,
                        Err(e) => {
                            tracing::debug!("/clock message unreadable: {e:?}");
                            break;
                        }
                    }
                }
            }
        }
        Some(self.inner.latest_sim_ns.load(Ordering::SeqCst)).filter(|t| *t != NONE_YET)
    }

    /// Now, in nanoseconds since the epoch: sim time while `use_sim_time` (0 before the first
    /// `/clock` message, with one warning), else the wall clock. Use it for header stamps, TF
    /// lookups and timeouts measured in ROS time.
    pub fn now_ns(&self) -> i64 {
        let use_sim = self.use_sim_time();
        let latest = if use_sim { self.latest_sim_ns() } else { None };
        let (ns, warn) = pick_now_ns(use_sim, latest, crate::frames::wall_ns());
        if warn && !self.inner.warned_no_clock.swap(true, Ordering::SeqCst) {
            tracing::warn!("use_sim_time is true but no message on {CLOCK_TOPIC} yet: time is 0 until one comes");
        }
        ns
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sim_time_when_asked_zero_before_the_first_clock_wall_otherwise() {
        assert_eq!(pick_now_ns(false, Some(5), 99), (99, false));
        assert_eq!(pick_now_ns(false, None, 99), (99, false));
        assert_eq!(pick_now_ns(true, Some(5), 99), (5, false));
        assert_eq!(pick_now_ns(true, None, 99), (0, true));
        assert_eq!(time_ns(&o3dsim_msgs::Time { sec: 1234, nanosec: 500_000_000 }), 1_234_500_000_000);
        assert_eq!(time_ns(&o3dsim_msgs::Time { sec: -1, nanosec: 0 }), -1_000_000_000);
    }

    #[test]
    fn a_wall_clock_follows_the_wall_and_switches() {
        let c = Clock::wall();
        let before = crate::frames::wall_ns();
        let now = c.now_ns();
        assert!(now >= before && now <= crate::frames::wall_ns());
        c.set_use_sim_time(true);
        assert!(c.use_sim_time() && c.clone().use_sim_time());
        assert_eq!(c.now_ns(), 0, "no /clock reader: sim time stays 0");
        assert_eq!(c.latest_sim_ns(), None);
    }
}
