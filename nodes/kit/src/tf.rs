//! A small TF buffer: static and time-stamped `parent_from_child` transforms, chained between
//! any two connected frames, with slerp/lerp interpolation between dynamic samples; the robot
//! pose of the goal-sending nodes, and the `/tf` + `/tf_static` listener that feeds it.

use std::collections::HashMap;

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use o3dsim_msgs::{TFMessage, TransformStamped};

/// Why a transform could not be looked up.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TfError {
    /// No chain of transforms links the two frames (yet).
    #[error("no TF chain from {target_frame} to {source_frame}")]
    Unconnected {
        /// Frame the result maps into.
        target_frame: String,
        /// Frame the result maps from.
        source_frame: String,
    },
    /// The stamp is newer than the latest sample of `child` by more than the tolerance: TF may
    /// still arrive.
    #[error("TF {child} not yet available at {stamp_ns} ns (latest {latest_ns} ns)")]
    NotYetAvailable {
        /// Child frame of the edge that lacks data.
        child: String,
        /// Stamp asked for, ns.
        stamp_ns: i64,
        /// Latest sample on that edge, ns.
        latest_ns: i64,
    },
    /// The stamp is older than the oldest sample kept for `child`.
    #[error("TF {child} at {stamp_ns} ns is older than the buffer (oldest {oldest_ns} ns)")]
    TooOld {
        /// Child frame of the edge.
        child: String,
        /// Stamp asked for, ns.
        stamp_ns: i64,
        /// Oldest sample on that edge, ns.
        oldest_ns: i64,
    },
}

/// One edge of the TF tree: the transform from `child` to its parent.
#[derive(Debug, Clone)]
enum Edge {
    /// A `/tf_static` transform, valid at every time.
    Static { parent: String, parent_from_child: Isometry3<f64> },
    /// `/tf` samples sorted by stamp.
    Dynamic { parent: String, samples: Vec<(i64, Isometry3<f64>)> },
}

impl Edge {
    fn parent(&self) -> &str {
        match self {
            Edge::Static { parent, .. } | Edge::Dynamic { parent, .. } => parent,
        }
    }
}

/// Outcome of inserting a TF message, for the caller's warning counters.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TfInsert {
    /// Transforms stored.
    pub accepted: usize,
    /// Transforms with a non-finite or zero quaternion/translation, skipped.
    pub invalid: usize,
    /// True when a dynamic stamp jumped back by more than the reset threshold and the dynamic
    /// buffer was cleared first (a bag loop).
    pub reset: bool,
}

/// Time-indexed TF tree (a minimal tf2 `BufferCore`).
#[derive(Debug, Clone)]
pub struct TfBuffer {
    edges: HashMap<String, Edge>,
    cache_ns: i64,
    tolerance_ns: i64,
    backwards_reset_ns: i64,
    latest_dynamic_ns: Option<i64>,
}

/// Converts a ROS transform into an isometry; `None` when it is not finite or the quaternion is
/// degenerate.
pub fn isometry_from_msg(t: &o3dsim_msgs::Transform) -> Option<Isometry3<f64>> {
    let (v, r) = (t.translation, t.rotation);
    let all = [v.x, v.y, v.z, r.x, r.y, r.z, r.w];
    if all.iter().any(|x| !x.is_finite()) {
        return None;
    }
    let q = Quaternion::new(r.w, r.x, r.y, r.z);
    if q.norm() < 1e-9 {
        return None;
    }
    Some(Isometry3::from_parts(Translation3::new(v.x, v.y, v.z), UnitQuaternion::from_quaternion(q)))
}

/// Converts an isometry into a ROS transform.
pub fn msg_from_isometry(iso: &Isometry3<f64>) -> o3dsim_msgs::Transform {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    o3dsim_msgs::Transform {
        translation: o3dsim_msgs::Vector3 { x: t.x, y: t.y, z: t.z },
        rotation: o3dsim_msgs::Quaternion { x: q.i, y: q.j, z: q.k, w: q.w },
    }
}

/// Interpolates between two poses: lerp of the translation, shortest-path slerp of the rotation.
pub fn interpolate(a: &Isometry3<f64>, b: &Isometry3<f64>, t: f64) -> Isometry3<f64> {
    let ta = a.translation.vector;
    let tb = b.translation.vector;
    let trans = ta + (tb - ta) * t;
    let qa = a.rotation;
    let mut qb = b.rotation;
    if qa.coords.dot(&qb.coords) < 0.0 {
        qb = UnitQuaternion::new_unchecked(-qb.into_inner());
    }
    let rot = qa.try_slerp(&qb, t, 1e-9).unwrap_or(if t < 0.5 { qa } else { qb });
    Isometry3::from_parts(Translation3::from(trans), rot)
}

impl TfBuffer {
    /// A buffer keeping `cache_ns` of dynamic history, accepting lookups up to `tolerance_ns`
    /// outside the sampled range (nearest sample), and clearing dynamic history when a stamp
    /// goes back by more than `backwards_reset_ns`.
    pub fn new(cache_ns: i64, tolerance_ns: i64, backwards_reset_ns: i64) -> Self {
        Self { edges: HashMap::new(), cache_ns, tolerance_ns, backwards_reset_ns, latest_dynamic_ns: None }
    }

    /// Drops every dynamic transform (static ones stay: they are valid at all times and a bag
    /// loop republishes them anyway).
    pub fn clear_dynamic(&mut self) {
        self.edges.retain(|_, e| matches!(e, Edge::Static { .. }));
        self.latest_dynamic_ns = None;
    }

    /// Drops dynamic samples stamped after `stamp_ns` (the rest of a previous bag pass, when
    /// the input jumped back in time).
    pub fn drop_dynamic_after(&mut self, stamp_ns: i64) {
        for e in self.edges.values_mut() {
            if let Edge::Dynamic { samples, .. } = e {
                samples.retain(|(s, _)| *s <= stamp_ns);
            }
        }
        self.edges.retain(|_, e| !matches!(e, Edge::Dynamic { samples, .. } if samples.is_empty()));
        self.latest_dynamic_ns = self
            .edges
            .values()
            .filter_map(|e| match e {
                Edge::Dynamic { samples, .. } => samples.last().map(|s| s.0),
                Edge::Static { .. } => None,
            })
            .max();
    }

    /// Number of edges (child frames) known.
    pub fn frame_count(&self) -> usize {
        self.edges.len()
    }

    /// Inserts a `/tf` (`is_static == false`) or `/tf_static` message.
    pub fn insert(&mut self, msg: &TFMessage, is_static: bool) -> TfInsert {
        let mut out = TfInsert::default();
        for t in &msg.transforms {
            if self.insert_one(t, is_static, &mut out) {
                out.accepted += 1;
            } else {
                out.invalid += 1;
            }
        }
        out
    }

    fn insert_one(&mut self, t: &TransformStamped, is_static: bool, out: &mut TfInsert) -> bool {
        let Some(iso) = isometry_from_msg(&t.transform) else { return false };
        let parent = t.header.frame_id.trim_start_matches('/').to_string();
        let child = t.child_frame_id.trim_start_matches('/').to_string();
        if parent.is_empty() || child.is_empty() || parent == child {
            return false;
        }
        if is_static {
            self.edges.insert(child, Edge::Static { parent, parent_from_child: iso });
            return true;
        }
        let stamp = t.header.stamp.as_nanos();
        if let Some(latest) = self.latest_dynamic_ns {
            if stamp < latest - self.backwards_reset_ns {
                self.clear_dynamic();
                out.reset = true;
            }
        }
        self.latest_dynamic_ns = Some(self.latest_dynamic_ns.map_or(stamp, |l| l.max(stamp)));
        let cache_ns = self.cache_ns;
        let edge =
            self.edges.entry(child).or_insert_with(|| Edge::Dynamic { parent: parent.clone(), samples: Vec::new() });
        match edge {
            Edge::Dynamic { parent: p, samples } => {
                if *p != parent {
                    // Re-parented frame: start its history over.
                    *p = parent;
                    samples.clear();
                }
                let pos = samples.partition_point(|(s, _)| *s <= stamp);
                if pos > 0 && samples[pos - 1].0 == stamp {
                    samples[pos - 1].1 = iso;
                } else {
                    samples.insert(pos, (stamp, iso));
                }
                let newest = samples.last().map_or(stamp, |s| s.0);
                let keep_from = samples.partition_point(|(s, _)| *s < newest - cache_ns);
                // Keep at least two samples so interpolation stays possible.
                let keep_from = keep_from.min(samples.len().saturating_sub(2));
                samples.drain(..keep_from);
            }
            Edge::Static { .. } => {
                // A frame published on /tf that is static already: the dynamic one wins.
                *edge = Edge::Dynamic { parent, samples: vec![(stamp, iso)] };
            }
        }
        true
    }

    fn edge_at(&self, child: &str, stamp_ns: i64, future_tolerance_ns: i64) -> Result<Isometry3<f64>, TfError> {
        match self.edges.get(child) {
            None => Err(TfError::Unconnected { target_frame: String::new(), source_frame: child.into() }),
            Some(Edge::Static { parent_from_child, .. }) => Ok(*parent_from_child),
            Some(Edge::Dynamic { samples, .. }) => {
                let (Some(first), Some(last)) = (samples.first(), samples.last()) else {
                    return Err(TfError::Unconnected { target_frame: String::new(), source_frame: child.into() });
                };
                if stamp_ns > last.0 {
                    return if stamp_ns - last.0 <= future_tolerance_ns {
                        Ok(last.1)
                    } else {
                        Err(TfError::NotYetAvailable { child: child.into(), stamp_ns, latest_ns: last.0 })
                    };
                }
                if stamp_ns < first.0 {
                    return if first.0 - stamp_ns <= self.tolerance_ns {
                        Ok(first.1)
                    } else {
                        Err(TfError::TooOld { child: child.into(), stamp_ns, oldest_ns: first.0 })
                    };
                }
                let pos = samples.partition_point(|(s, _)| *s < stamp_ns);
                let (s1, b) = samples[pos];
                if s1 == stamp_ns || pos == 0 {
                    return Ok(b);
                }
                let (s0, a) = samples[pos - 1];
                let t = (stamp_ns - s0) as f64 / (s1 - s0) as f64;
                Ok(interpolate(&a, &b, t))
            }
        }
    }

    /// Chain from `frame` up to its root: `[(frame, parent), ...]` child names in order.
    fn path_to_root(&self, frame: &str) -> Vec<String> {
        let mut path = vec![frame.to_string()];
        let mut cur = frame;
        while let Some(e) = self.edges.get(cur) {
            let p = e.parent();
            if path.iter().any(|f| f == p) || path.len() > 64 {
                break; // a cycle: stop
            }
            path.push(p.to_string());
            cur = p;
        }
        path
    }

    /// `target_from_source` at `stamp_ns`, through the frames' common ancestor; a stamp up to
    /// the tolerance outside an edge's samples uses the nearest sample.
    pub fn lookup(&self, target: &str, source: &str, stamp_ns: i64) -> Result<Isometry3<f64>, TfError> {
        self.lookup_with(target, source, stamp_ns, self.tolerance_ns)
    }

    /// Like [`lookup`](Self::lookup) but with its own tolerance for stamps newer than the
    /// latest sample (0: wait for TF rather than reuse an older pose).
    pub fn lookup_with(
        &self,
        target: &str,
        source: &str,
        stamp_ns: i64,
        future_tolerance_ns: i64,
    ) -> Result<Isometry3<f64>, TfError> {
        let target = target.trim_start_matches('/');
        let source = source.trim_start_matches('/');
        if target == source {
            return Ok(Isometry3::identity());
        }
        let up_s = self.path_to_root(source);
        let up_t = self.path_to_root(target);
        let Some((i_s, i_t)) =
            up_s.iter().enumerate().find_map(|(i, f)| up_t.iter().position(|g| g == f).map(|j| (i, j)))
        else {
            return Err(TfError::Unconnected { target_frame: target.into(), source_frame: source.into() });
        };
        // ancestor_from_source
        let mut anc_from_source = Isometry3::identity();
        for child in up_s.iter().take(i_s) {
            anc_from_source = self.edge_at(child, stamp_ns, future_tolerance_ns)? * anc_from_source;
        }
        let mut anc_from_target = Isometry3::identity();
        for child in up_t.iter().take(i_t) {
            anc_from_target = self.edge_at(child, stamp_ns, future_tolerance_ns)? * anc_from_target;
        }
        Ok(anc_from_target.inverse() * anc_from_source)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use o3dsim_msgs::{Header, Transform, Vector3};

    fn ts(parent: &str, child: &str, stamp_ns: i64, x: f64, yaw: f64) -> TransformStamped {
        TransformStamped {
            header: Header::new(stamp_ns, parent),
            child_frame_id: child.into(),
            transform: Transform {
                translation: Vector3 { x, y: 0.0, z: 0.0 },
                rotation: o3dsim_msgs::Quaternion::from_yaw(yaw),
            },
        }
    }

    #[test]
    fn chains_static_and_interpolates_dynamic() {
        let mut tf = TfBuffer::new(10_000_000_000, 0, 1_000_000_000);
        tf.insert(&TFMessage { transforms: vec![ts("base", "cam", 0, 0.5, 0.0)] }, true);
        tf.insert(&TFMessage { transforms: vec![ts("map", "base", 100, 0.0, 0.0)] }, false);
        tf.insert(&TFMessage { transforms: vec![ts("map", "base", 200, 1.0, std::f64::consts::FRAC_PI_2)] }, false);
        let w = tf.lookup("map", "cam", 150).unwrap();
        let yaw = std::f64::consts::FRAC_PI_4;
        // base at x=0.5, yawed 45 degrees; cam 0.5 along base's x.
        assert!((w.translation.x - (0.5 + 0.5 * yaw.cos())).abs() < 1e-9, "{w}");
        assert!((w.translation.y - 0.5 * yaw.sin()).abs() < 1e-9);
        assert!((w.rotation.angle() - yaw).abs() < 1e-9);
        // inverse direction
        let c = tf.lookup("cam", "map", 150).unwrap();
        assert!((c * w).translation.vector.norm() < 1e-9);
        assert!(matches!(tf.lookup("map", "cam", 300), Err(TfError::NotYetAvailable { .. })));
        assert!(matches!(tf.lookup("map", "cam", 50), Err(TfError::TooOld { .. })));
        assert!(matches!(tf.lookup("map", "other", 150), Err(TfError::Unconnected { .. })));
    }

    #[test]
    fn backwards_jump_resets_dynamic_only() {
        let mut tf = TfBuffer::new(10_000_000_000, 0, 1_000_000_000);
        tf.insert(&TFMessage { transforms: vec![ts("base", "cam", 0, 0.5, 0.0)] }, true);
        tf.insert(&TFMessage { transforms: vec![ts("map", "base", 5_000_000_000, 0.0, 0.0)] }, false);
        let r = tf.insert(&TFMessage { transforms: vec![ts("map", "base", 0, 2.0, 0.0)] }, false);
        assert!(r.reset);
        assert!((tf.lookup("map", "cam", 0).unwrap().translation.x - 2.5).abs() < 1e-9);
    }

    #[test]
    fn invalid_transforms_are_skipped() {
        let mut tf = TfBuffer::new(1, 0, 1);
        let mut bad = ts("map", "cam", 0, f64::NAN, 0.0);
        let r = tf.insert(&TFMessage { transforms: vec![bad.clone()] }, false);
        assert_eq!((r.accepted, r.invalid), (0, 1));
        bad.transform.translation.x = 0.0;
        bad.transform.rotation = o3dsim_msgs::Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 };
        assert_eq!(tf.insert(&TFMessage { transforms: vec![bad] }, false).invalid, 1);
    }
}

/// The robot's planar pose (`x_m`, `y_m`, `yaw_rad`) in the map: from TF `map_frame` →
/// `robot_frame` at the newest dynamic stamp seen, or a fixed start pose when TF is not used.
/// With TF enabled and no chain yet, the pose is unknown and callers must not plan from a guess.
#[derive(Debug)]
pub struct RobotPose {
    /// Static and dynamic transforms.
    tf: TfBuffer,
    /// Newest dynamic stamp seen, ns (lookups are made there).
    latest_ns: Option<i64>,
    /// Frame of the pose (REP 105 `map`).
    map_frame: String,
    /// The robot's body frame (REP 105 `base_link`).
    robot_frame: String,
    /// `Some` = use this `[x_m, y_m, yaw_rad]` instead of TF.
    fixed: Option<[f64; 3]>,
}

impl RobotPose {
    /// A pose source: TF between the frames when `fixed` is `None`, else the fixed pose.
    pub fn new(map_frame: &str, robot_frame: &str, fixed: Option<[f64; 3]>) -> RobotPose {
        RobotPose {
            tf: TfBuffer::new(10_000_000_000, 1_000_000_000, 1_000_000_000),
            latest_ns: None,
            map_frame: map_frame.to_string(),
            robot_frame: robot_frame.to_string(),
            fixed,
        }
    }

    /// Adds one `/tf` (`is_static` false) or `/tf_static` message.
    pub fn insert(&mut self, msg: &TFMessage, is_static: bool) {
        self.tf.insert(msg, is_static);
        if !is_static {
            let newest = msg.transforms.iter().map(|t| t.header.stamp.as_nanos()).max();
            self.latest_ns = self.latest_ns.max(newest);
        }
    }

    /// `[x_m, y_m, yaw_rad]` now, or why it is unknown.
    pub fn pose(&self) -> Result<[f64; 3], TfError> {
        if let Some(p) = self.fixed {
            return Ok(p);
        }
        let iso = self.tf.lookup(&self.map_frame, &self.robot_frame, self.latest_ns.unwrap_or(0))?;
        let t = iso.translation.vector;
        let (_, _, yaw) = iso.rotation.euler_angles();
        Ok([t.x, t.y, yaw])
    }
}

/// `/tf` and `/tf_static` subscriptions (tf2's QoS: reliable, and transient-local for the
/// static ones) that feed a [`RobotPose`]; shared by the goal-sending nodes.
pub struct TfListener {
    /// `/tf`.
    dynamic: crate::node::Subscription<TFMessage>,
    /// `/tf_static`.
    fixed: crate::node::Subscription<TFMessage>,
}

impl TfListener {
    /// Subscribes both topics on `ctx`.
    pub fn new(ctx: &mut crate::node::NodeCtx) -> Result<TfListener, crate::node::NodeError> {
        Ok(TfListener {
            dynamic: ctx.subscription::<TFMessage>("/tf", crate::qos::reliable_depth(100))?,
            fixed: ctx.subscription::<TFMessage>(
                "/tf_static",
                crate::qos::latched().history(ros2_client::qos::History::KeepLast { depth: 100 }),
            )?,
        })
    }

    /// Moves every transform received so far into `pose` (static ones first).
    pub fn drain_into(&self, pose: &mut RobotPose) {
        while let Ok(Some((m, _))) = self.fixed.take() {
            pose.insert(&m, true);
        }
        while let Ok(Some((m, _))) = self.dynamic.take() {
            pose.insert(&m, false);
        }
    }
}

#[cfg(test)]
mod robot_pose_tests {
    use super::*;
    use o3dsim_msgs::{Header, Quaternion as QuatMsg, Time, Transform, Vector3};

    #[test]
    fn unknown_until_tf_then_tracks_it() {
        let mut r = RobotPose::new("map", "base_link", None);
        assert!(r.pose().is_err(), "no TF yet: the pose is unknown, not a default");
        let (s, c) = (0.25f64.sin(), 0.25f64.cos()); // yaw 0.5 rad
        let t = TransformStamped {
            header: Header { stamp: Time::from_nanos(1_000_000_000), frame_id: "map".into() },
            child_frame_id: "base_link".into(),
            transform: Transform {
                translation: Vector3 { x: 1.5, y: -2.0, z: 0.0 },
                rotation: QuatMsg { x: 0.0, y: 0.0, z: s, w: c },
            },
        };
        r.insert(&TFMessage { transforms: vec![t] }, false);
        let p = r.pose().expect("pose from TF");
        assert!((p[0] - 1.5).abs() < 1e-9 && (p[1] + 2.0).abs() < 1e-9 && (p[2] - 0.5).abs() < 1e-9, "{p:?}");
        let fixed = RobotPose::new("map", "base_link", Some([3.0, 4.0, 1.0]));
        assert_eq!(fixed.pose().expect("fixed"), [3.0, 4.0, 1.0]);
    }
}
