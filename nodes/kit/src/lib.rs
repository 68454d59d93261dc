//! o3dsim's node kit: what every node and the CLI share — rosbag2 MCAP I/O, and (see the other
//! modules) the ROS 2 node context, parameters, QoS presets and the iceoryx2 frame channel.

pub mod bag;
pub mod clock;
pub mod frames;
pub mod import;
pub mod launch;
pub mod logging;
pub mod map_follow;
pub mod nav2;
pub mod node;
pub mod params;
pub mod play;
pub mod qos;
pub mod raw;
pub mod serve;
pub mod testing;
pub mod tf;
