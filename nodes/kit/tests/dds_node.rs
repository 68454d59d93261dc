//! NodeCtx publish/subscribe with remapping, namespaces and latched QoS, and raw CDR writers.
//! Opens DDS: run under `../shared/tools/netns-lo cargo test -p o3dsim_kit`.

use std::time::{Duration, Instant};

use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::params::RosArgs;
use o3dsim_kit::qos;
use o3dsim_kit::raw::{RawCdr, RawWriter};
use o3dsim_msgs::{Header, StringMsg, TFMessage, TransformStamped};

fn args(s: &str) -> RosArgs {
    RosArgs::parse(s.split_whitespace().map(String::from)).unwrap().0
}

fn wait_take<T: 'static + serde::de::DeserializeOwned>(
    sub: &o3dsim_kit::node::Subscription<T>,
    timeout: Duration,
) -> Option<T> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Ok(Some((m, _))) = sub.take() {
            return Some(m);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    None
}

#[test]
fn pubsub_remap_latched_and_raw() {
    o3dsim_kit::testing::require_netns();
    std::env::set_var("ROS_DOMAIN_ID", o3dsim_kit::testing::test_domain_id().to_string());

    // Latched: published before the subscriber exists, still received.
    let mut talker =
        NodeCtx::new("talker", args("x --ros-args -r __ns:=/robot -r chatter:=/remapped/chatter -p k:=3")).unwrap();
    assert_eq!(talker.namespace(), "/robot");
    assert_eq!(talker.resolve_topic("chatter"), "/remapped/chatter");
    assert_eq!(talker.resolve_topic("status"), "/robot/status");
    assert_eq!(talker.param("k", 0i64).unwrap(), 3);
    let latched = talker.publisher::<TFMessage>("/tf_static", qos::latched()).unwrap();
    let tf = TFMessage {
        transforms: vec![TransformStamped {
            header: Header::new(5, "base_link"),
            child_frame_id: "cam".into(),
            ..Default::default()
        }],
    };
    latched.publish(tf.clone()).unwrap();
    let chatter = talker.publisher::<StringMsg>("chatter", qos::reliable()).unwrap();

    let mut listener = NodeCtx::new("listener", RosArgs::default()).unwrap();
    let sub_static = listener.subscription::<TFMessage>("/tf_static", qos::latched()).unwrap();
    let sub_chat = listener.subscription::<StringMsg>("/remapped/chatter", qos::reliable()).unwrap();
    assert_eq!(wait_take(&sub_static, Duration::from_secs(10)), Some(tf), "latched /tf_static not delivered");

    let end = Instant::now() + Duration::from_secs(10);
    let mut got = None;
    while got.is_none() && Instant::now() < end {
        chatter.publish(StringMsg { data: "hi".into() }).unwrap();
        got = wait_take(&sub_chat, Duration::from_millis(200));
    }
    assert_eq!(got.map(|m| m.data).as_deref(), Some("hi"));

    // Raw CDR pass-through reaches a typed subscriber.
    let raw = RawWriter::new(talker.context(), "/raw_chatter", "std_msgs/msg/String", &qos::reliable()).unwrap();
    let sub_raw = listener.subscription::<StringMsg>("/raw_chatter", qos::reliable()).unwrap();
    let bytes = o3dsim_msgs::encode(&StringMsg { data: "raw hello".into() }).unwrap();
    let end = Instant::now() + Duration::from_secs(10);
    let mut got = None;
    while got.is_none() && Instant::now() < end {
        raw.write(RawCdr::from_encapsulated(&bytes).unwrap()).unwrap();
        got = wait_take(&sub_raw, Duration::from_millis(200));
    }
    assert_eq!(got.map(|m| m.data).as_deref(), Some("raw hello"));
}
