//! The Nav2 `navigate_to_pose` action client both goal-sending nodes use, in Jazzy's or
//! Humble's result layout (Jazzy added `error_code`/`error_msg`).

use o3dsim_msgs::{NavigateToPoseFeedback, NavigateToPoseGoal, NavigateToPoseResult, NavigateToPoseResultHumble};
use ros2_client::action::{ActionClient, ActionClientQosPolicies, GoalId, GoalStatusEnum};
use ros2_client::{ActionTypeName, Name, RmwRequestId, ServiceMapping};

use crate::node::{NodeCtx, NodeError, Ros};
use crate::qos;

/// A NavigateToPose client in the configured distro's result layout.
pub enum Nav2Client {
    /// Jazzy and later: result with error code and message.
    Jazzy(ActionClient<Ros<NavigateToPoseGoal>, Ros<NavigateToPoseResult>, Ros<NavigateToPoseFeedback>>),
    /// Humble: empty result.
    Humble(ActionClient<Ros<NavigateToPoseGoal>, Ros<NavigateToPoseResultHumble>, Ros<NavigateToPoseFeedback>>),
}

impl Nav2Client {
    /// Sends a goal (request id, goal id).
    pub fn send_goal(&self, goal: NavigateToPoseGoal) -> Result<(RmwRequestId, GoalId), String> {
        let r = match self {
            Self::Jazzy(c) => c.send_goal(Ros(goal)),
            Self::Humble(c) => c.send_goal(Ros(goal)),
        };
        r.map_err(|e| format!("{e:?}"))
    }
    /// The goal response, when it arrived: accepted or not.
    pub fn goal_response(&self, req: RmwRequestId) -> Option<bool> {
        let r = match self {
            Self::Jazzy(c) => c.receive_goal_response(req),
            Self::Humble(c) => c.receive_goal_response(req),
        };
        r.ok().flatten().map(|r| r.accepted)
    }
    /// Asks for the result of `goal`.
    pub fn request_result(&self, goal: GoalId) -> Result<RmwRequestId, String> {
        let r = match self {
            Self::Jazzy(c) => c.request_result(goal),
            Self::Humble(c) => c.request_result(goal),
        };
        r.map_err(|e| format!("{e:?}"))
    }
    /// The result, when it arrived: final status and error text.
    pub fn result(&self, req: RmwRequestId) -> Option<(GoalStatusEnum, String)> {
        match self {
            Self::Jazzy(c) => c.receive_result(req).ok().flatten().map(|(s, Ros(r))| {
                (s, if r.error_code == 0 { r.error_msg } else { format!("error {}: {}", r.error_code, r.error_msg) })
            }),
            Self::Humble(c) => c.receive_result(req).ok().flatten().map(|(s, _)| (s, String::new())),
        }
    }
    /// The newest feedback of `goal`, if any arrived.
    pub fn feedback(&self, goal: GoalId) -> Option<NavigateToPoseFeedback> {
        let mut last = None;
        for _ in 0..100 {
            let r = match self {
                Self::Jazzy(c) => c.receive_feedback(goal),
                Self::Humble(c) => c.receive_feedback(goal),
            };
            match r {
                Ok(Some(Ros(f))) => last = Some(f),
                _ => break,
            }
        }
        last
    }
    /// Asks Nav2 to cancel `goal`.
    pub fn cancel(&self, goal: GoalId) {
        let r = match self {
            Self::Jazzy(c) => c.cancel_goal(goal).map(|_| ()),
            Self::Humble(c) => c.cancel_goal(goal).map(|_| ()),
        };
        if let Err(e) = r {
            tracing::warn!("cancel request not sent: {e:?}");
        }
    }
}

impl Nav2Client {
    /// A client of the NavigateToPose action `action` (resolved in the node's namespace) with
    /// the result layout of `distro` (`jazzy` or `humble`), QoS as Nav2's clients use.
    pub fn create(
        ctx: &mut NodeCtx,
        action: &str,
        distro: &str,
        mapping: ServiceMapping,
    ) -> Result<Nav2Client, NodeError> {
        let action_name = ctx.resolve_topic(action);
        let name = Name::parse(&action_name)
            .map_err(|e| NodeError::Name { name: action_name.clone(), why: format!("{e:?}") })?;
        let service_qos = qos::reliable().history(ros2_client::qos::History::KeepLast { depth: 1 });
        let policies = ActionClientQosPolicies {
            goal_service: service_qos.clone(),
            result_service: service_qos.clone(),
            cancel_service: service_qos.clone(),
            feedback_subscription: service_qos,
            status_subscription: qos::latched(),
        };
        let ty = ActionTypeName::new("nav2_msgs", "NavigateToPose");
        let node = ctx.ros_node();
        let dds =
            |e: ros2_client::CreateError| NodeError::Dds { what: "NavigateToPose client", message: format!("{e:?}") };
        match distro {
            "jazzy" => Ok(Nav2Client::Jazzy(node.create_action_client(mapping, &name, &ty, policies).map_err(dds)?)),
            "humble" => Ok(Nav2Client::Humble(node.create_action_client(mapping, &name, &ty, policies).map_err(dds)?)),
            other => Err(NodeError::Nav2Distro(other.to_string())),
        }
    }
}
