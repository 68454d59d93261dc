//! QoS presets matching rclcpp's, and the QoS rosbag2 recorded for a topic.

use ros2_client::qos::QosProfile;
use ros2_client::qos::{Durability, History, Reliability, WhenFull};

/// rclcpp's default (`rclcpp::QoS(10)`): reliable, volatile, keep last 10.
pub fn reliable() -> QosProfile {
    QosProfile::publisher_default().history(History::KeepLast { depth: 10 })
}

/// rclcpp's `SensorDataQoS`: best effort, volatile, keep last 5.
pub fn sensor_data() -> QosProfile {
    QosProfile::subscription_default().history(History::KeepLast { depth: 5 })
}

/// Latched topics (`/tf_static`, maps): reliable, transient local, keep last 1.
pub fn latched() -> QosProfile {
    reliable().durability(Durability::TransientLocal).history(History::KeepLast { depth: 1 })
}

/// Reliable, keep last `depth` (for bursts such as a bag's images).
pub fn reliable_depth(depth: usize) -> QosProfile {
    QosProfile::publisher_default()
        .reliability(Reliability::Reliable { when_full: WhenFull::DEFAULT })
        .history(History::KeepLast { depth: depth.max(1) })
}

/// Reads rosbag2's `offered_qos_profiles` YAML (the first profile; rosbag2 enum numbers:
/// reliability 1 reliable / 2 best effort, durability 1 transient local / 2 volatile).
/// `None` when absent or unreadable.
pub fn from_offered_qos_yaml(yaml: &str) -> Option<QosProfile> {
    let v: serde_norway::Value = serde_norway::from_str(yaml).ok()?;
    let p = match &v {
        serde_norway::Value::Sequence(s) => s.first()?.clone(),
        other => other.clone(),
    };
    if !p.is_mapping() {
        return None;
    }
    let num = |k: &str| p.get(k).and_then(|x| x.as_i64().or_else(|| x.as_str().and_then(|s| name_to_num(k, s))));
    let depth = num("depth").filter(|d| *d > 0).unwrap_or(10) as usize;
    let mut q = reliable().history(History::KeepLast { depth });
    if num("history") == Some(2) {
        q = q.history(History::KeepAll);
    }
    if num("reliability") == Some(2) {
        q = q.reliability(Reliability::BestEffort);
    }
    if num("durability") == Some(1) {
        q = q.durability(Durability::TransientLocal);
    }
    Some(q)
}

/// Newer rosbag2 writes the policies as names.
fn name_to_num(key: &str, s: &str) -> Option<i64> {
    Some(match (key, s) {
        ("reliability", "reliable") | ("durability", "transient_local") | ("history", "keep_last") => 1,
        ("reliability", "best_effort") | ("durability", "volatile") | ("history", "keep_all") => 2,
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_and_recorded_qos() {
        assert!(matches!(sensor_data().reliability, Reliability::BestEffort));
        assert_eq!(latched().durability, Durability::TransientLocal);
        let y = "- history: 1\n  depth: 10\n  reliability: 1\n  durability: 1\n";
        let q = from_offered_qos_yaml(y).unwrap();
        assert_eq!(q.durability, Durability::TransientLocal);
        assert!(matches!(q.reliability, Reliability::Reliable { .. }));
        let q = from_offered_qos_yaml(
            "- history: keep_last\n  depth: 5\n  reliability: best_effort\n  durability: volatile\n",
        )
        .unwrap();
        assert_eq!(q.history, History::KeepLast { depth: 5 });
        assert!(matches!(q.reliability, Reliability::BestEffort));
        assert!(from_offered_qos_yaml("").is_none());
    }
}
