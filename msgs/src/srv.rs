//! Request/response types of the o3dsim_msgs services (`msgs/ros/o3dsim_msgs/srv/*.srv`), in
//! field order, as plain serde types (CDR-encoded by ros2-client like the messages).
//!
//! DDS type names (ros2-client `ServiceTypeName::new("o3dsim_msgs", "Query")`):
//! `o3dsim_msgs::srv::dds_::Query_Request_` / `..._Response_`.

use serde::{Deserialize, Serialize};

/// ROS package of these services.
pub const PACKAGE: &str = "o3dsim_msgs";

/// `o3dsim_msgs/srv/Query` request: rank the map's instances against a text.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct QueryRequest {
    /// The query text ("the red chair").
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub text: String,
    /// Longest ranked list wanted (0 = the node's `max_results`).
    pub top_k: u32,
}

/// `o3dsim_msgs/srv/Query` response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct QueryResponse {
    /// Ranked instance ids, best first.
    pub ids: Vec<u32>,
    /// Their scores.
    pub scores: Vec<f32>,
    /// Their labels.
    #[serde(deserialize_with = "crate::cdr::ros_strings")]
    pub labels: Vec<String>,
    /// False when nothing passed the absolute threshold (or the query failed).
    pub matched: bool,
    /// Explanation or error.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub message: String,
}

/// `o3dsim_msgs/srv/LoadMap` request: load (or, when `path` is empty, reload) a map file.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadMapRequest {
    /// Map file; empty = reload the current one.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub path: String,
}

/// `o3dsim_msgs/srv/LoadMap` response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LoadMapResponse {
    /// True when the new map is now served; false keeps the previous map.
    pub success: bool,
    /// What happened.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub message: String,
}

/// `o3dsim_msgs/srv/SaveMap` request.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SaveMapRequest {
    /// Target file; empty = the node's path parameter.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub path: String,
}

/// `o3dsim_msgs/srv/SaveMap` response.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SaveMapResponse {
    /// True when written.
    pub success: bool,
    /// What happened.
    #[serde(deserialize_with = "crate::cdr::ros_string")]
    pub message: String,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cdr_round_trip() {
        let r = QueryResponse {
            ids: vec![3, 1],
            scores: vec![0.9, 0.2],
            labels: vec!["chair".into(), "sofa".into()],
            matched: true,
            message: "ok".into(),
        };
        let b = crate::cdr::encode(&r).unwrap();
        assert_eq!(crate::cdr::decode::<QueryResponse>(&b).unwrap(), r);
        let q = LoadMapRequest { path: String::new() };
        assert_eq!(crate::cdr::decode::<LoadMapRequest>(&crate::cdr::encode(&q).unwrap()).unwrap(), q);
    }
}
