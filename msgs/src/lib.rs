//! ROS 2 message types (Jazzy field order) and o3dsim's own interfaces, as plain serde types.
//!
//! The same types are used on DDS (ros2-client) and in rosbag2 MCAP files, encoded as CDR
//! (`cdr` module). Each type knows its ROS name and full message definition ([`RosMessage`]), so
//! bag writers can emit `ros2msg` schemas that Foxglove and `ros2 bag` decode.

pub mod cdr;
pub mod files;
pub mod frame;
pub mod goal;
pub mod map;
pub mod params;
pub mod ros;
pub mod snapshot;
pub mod srv;
pub mod vector;
pub mod viz;

pub use cdr::{decode, encode, CdrError};
pub use ros::*;

/// A ROS 2 message type: its fully qualified name and its full `ros2msg` definition text.
pub trait RosMessage: serde::Serialize + serde::de::DeserializeOwned {
    /// Fully qualified type, e.g. `sensor_msgs/msg/Image`.
    const TYPE_NAME: &'static str;
    /// Definition text with every nested type appended, as rosbag2 stores it in MCAP schemas.
    const DEFINITION: &'static str;
}
