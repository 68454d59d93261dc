//! The one vocabulary of goals: what a language primitive asks the robot to do with an object
//! ([`GoalKind`]) and the planar pose it ends in ([`Pose2D`]). The command language
//! (llm_bridge), the goal planner, the CLI and the evaluation all use these two types.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};
use thiserror::Error;

use crate::{Header, Point, Pose, PoseStamped, Quaternion};

/// The primitives that end in a goal pose. Their names are the typed program's `op` names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GoalKind {
    /// Reachable cell nearest the object (at a standoff from its footprint), facing it.
    GoTo,
    /// As `go_to` with a looser standoff.
    GoNear,
    /// Reachable cell nearest the midpoint of two objects.
    GoBetween,
    /// Offset to the object's left as seen from the robot, facing the object.
    #[serde(alias = "left_of")]
    GoLeftOf,
    /// Offset to the object's right as seen from the robot, facing the object.
    #[serde(alias = "right_of")]
    GoRightOf,
    /// Offset towards the robot (the side the robot sees, or the object's own front), facing it.
    #[serde(alias = "in_front_of")]
    GoInFrontOf,
    /// Offset away from the robot (the far side), facing the object.
    #[serde(alias = "behind")]
    GoBehind,
    /// Stay and rotate towards the object.
    Face,
}

/// A goal kind name that is none of [`GoalKind::ALL`].
#[derive(Debug, Clone, PartialEq, Eq, Error)]
#[error("unknown goal kind '{0}' (one of go_to, go_near, go_between, go_left_of, go_right_of, go_in_front_of, go_behind, face)")]
pub struct UnknownGoalKind(pub String);

impl GoalKind {
    /// Every kind, in declaration order.
    pub const ALL: [GoalKind; 8] = [
        Self::GoTo,
        Self::GoNear,
        Self::GoBetween,
        Self::GoLeftOf,
        Self::GoRightOf,
        Self::GoInFrontOf,
        Self::GoBehind,
        Self::Face,
    ];

    /// The snake_case name used in programs, requests and parameters.
    pub fn name(&self) -> &'static str {
        match self {
            Self::GoTo => "go_to",
            Self::GoNear => "go_near",
            Self::GoBetween => "go_between",
            Self::GoLeftOf => "go_left_of",
            Self::GoRightOf => "go_right_of",
            Self::GoInFrontOf => "go_in_front_of",
            Self::GoBehind => "go_behind",
            Self::Face => "face",
        }
    }

    /// Objects the kind needs (2 for `go_between`, else 1).
    pub fn arity(&self) -> usize {
        if *self == Self::GoBetween {
            2
        } else {
            1
        }
    }
}

impl fmt::Display for GoalKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for GoalKind {
    type Err = UnknownGoalKind;
    /// The [`GoalKind::name`], or the short form without `go_` of the side kinds (`left_of`,
    /// `right_of`, `in_front_of`, `behind`) that earlier goal requests used.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let s = s.trim();
        let short = match s {
            "left_of" => Some(Self::GoLeftOf),
            "right_of" => Some(Self::GoRightOf),
            "in_front_of" => Some(Self::GoInFrontOf),
            "behind" => Some(Self::GoBehind),
            _ => None,
        };
        short.or_else(|| Self::ALL.into_iter().find(|k| k.name() == s)).ok_or_else(|| UnknownGoalKind(s.to_string()))
    }
}

/// A planar pose in the `map` frame (REP 103: metres, yaw counter-clockwise from +x).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose2D {
    /// x, m.
    pub x_m: f64,
    /// y, m.
    pub y_m: f64,
    /// Heading about +z, rad.
    pub yaw_rad: f64,
}

impl Pose2D {
    /// A pose from its parts.
    pub fn new(x_m: f64, y_m: f64, yaw_rad: f64) -> Self {
        Self { x_m, y_m, yaw_rad }
    }

    /// The planar part of a 3D pose (yaw of the quaternion; e.g. from TF map→base_link).
    pub fn from_pose(pose: &Pose) -> Self {
        let q = pose.orientation;
        let yaw_rad = (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z));
        Self { x_m: pose.position.x, y_m: pose.position.y, yaw_rad }
    }

    /// As a 3D pose at z = 0.
    pub fn to_pose(&self) -> Pose {
        Pose { position: Point { x: self.x_m, y: self.y_m, z: 0.0 }, orientation: Quaternion::from_yaw(self.yaw_rad) }
    }

    /// As a `PoseStamped` in `frame_id` (normally `map`), e.g. the Nav2 goal.
    pub fn to_pose_stamped(&self, stamp_ns: i64, frame_id: &str) -> PoseStamped {
        PoseStamped { header: Header::new(stamp_ns, frame_id), pose: self.to_pose() }
    }

    /// Whether every part is finite (a pose from bad input is not).
    pub fn is_finite(&self) -> bool {
        self.x_m.is_finite() && self.y_m.is_finite() && self.yaw_rad.is_finite()
    }
}

/// Where egocentric words ("leftmost", "second from the left") are measured from: the robot's
/// (or a listener's) position in the map frame and heading. Its frame has x forward, y left.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Viewpoint {
    /// Position in the map frame (floor x, y and the eye height), m.
    pub position: [f64; 3],
    /// Heading about +z, rad; the viewer looks along +x of its frame, its left is +y.
    pub yaw_rad: f64,
}

impl Viewpoint {
    /// A point in the viewer frame (x forward, y left), xy only, m.
    pub fn to_viewer_xy(&self, p: [f64; 3]) -> [f64; 2] {
        let dx = p[0] - self.position[0];
        let dy = p[1] - self.position[1];
        let (s, c) = self.yaw_rad.sin_cos();
        [c * dx + s * dy, -s * dx + c * dy]
    }

    /// Bearing of a point from the viewer, positive to the left, in (-π, π].
    pub fn bearing_rad(&self, p: [f64; 3]) -> f64 {
        let v = self.to_viewer_xy(p);
        v[1].atan2(v[0])
    }

    /// A viewer at the mean of `points` looking along +x; the ReferIt3D default, where no robot
    /// pose is given.
    pub fn at_centroid(points: &[[f64; 3]]) -> Viewpoint {
        let n = points.len().max(1) as f64;
        let mut c = [0.0; 3];
        for p in points {
            for (ck, pk) in c.iter_mut().zip(p) {
                *ck += pk / n;
            }
        }
        Viewpoint { position: c, yaw_rad: 0.0 }
    }

    /// A viewer on the floor at planar pose `p` (the robot's pose as every query side uses it).
    pub fn at_floor(p: Pose2D) -> Viewpoint {
        Viewpoint { position: [p.x_m, p.y_m, 0.0], yaw_rad: p.yaw_rad }
    }

    /// The planar pose of the viewer.
    pub fn pose_2d(&self) -> Pose2D {
        Pose2D::new(self.position[0], self.position[1], self.yaw_rad)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_short_side_names_are_read() {
        for k in GoalKind::ALL {
            assert_eq!(k.name().parse::<GoalKind>(), Ok(k));
            let json = serde_json::to_string(&k).unwrap();
            assert_eq!(json, format!("\"{}\"", k.name()));
            assert_eq!(serde_json::from_str::<GoalKind>(&json).unwrap(), k);
        }
        for (short, k) in [
            ("left_of", GoalKind::GoLeftOf),
            ("right_of", GoalKind::GoRightOf),
            ("in_front_of", GoalKind::GoInFrontOf),
            ("behind", GoalKind::GoBehind),
        ] {
            assert_eq!(short.parse::<GoalKind>(), Ok(k));
            assert_eq!(serde_json::from_str::<GoalKind>(&format!("\"{short}\"")).unwrap(), k);
        }
        for bad in ["to", "near", "between", "fly", "", "GO_TO"] {
            assert!(bad.parse::<GoalKind>().is_err(), "{bad}");
        }
        assert!(UnknownGoalKind("fly".into()).to_string().contains("go_behind"));
    }

    #[test]
    fn planar_pose_keeps_its_yaw() {
        let p = Pose2D::new(1.0, -2.0, 0.7);
        let back = Pose2D::from_pose(&p.to_pose());
        assert!((back.yaw_rad - 0.7).abs() < 1e-9 && back.x_m == 1.0 && back.y_m == -2.0);
        assert!(!Pose2D::new(f64::NAN, 0.0, 0.0).is_finite());
    }
}
