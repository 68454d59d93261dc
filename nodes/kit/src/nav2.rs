//! How both goal-sending nodes (llm_bridge, goal_planner) hand a goal to Nav2: the
//! `navigate_to_pose` action client in Jazzy's or Humble's result layout (Jazzy added
//! `error_code`/`error_msg`), and [`GoalSender`], which publishes `/goal_pose` and/or drives the
//! action (resending unanswered goals, re-asking for a result, logging feedback), non-blocking
//! ([`GoalSender::poll`]) or blocking ([`GoalSender::drive`]).

use std::str::FromStr;
use std::time::{Duration, Instant};

use o3dsim_msgs::{
    NavigateToPoseFeedback, NavigateToPoseGoal, NavigateToPoseResult, NavigateToPoseResultHumble, PoseStamped,
};
use ros2_client::action::{ActionClient, ActionClientQosPolicies, GoalId, GoalStatusEnum};
use ros2_client::{ActionTypeName, Name, RmwRequestId, ServiceMapping};

use crate::node::{NodeCtx, NodeError, Publisher, Ros};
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

/// Where goals go: the `nav2_mode` parameter of both goal-sending nodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Nav2Mode {
    /// `/goal_pose` only (RViz's "2D Goal Pose" topic; Nav2's bt_navigator follows it).
    Topic,
    /// The `navigate_to_pose` action only (result and feedback known).
    Action,
    /// Both.
    Both,
}

impl FromStr for Nav2Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "topic" => Ok(Nav2Mode::Topic),
            "action" => Ok(Nav2Mode::Action),
            "both" => Ok(Nav2Mode::Both),
            other => Err(format!("nav2_mode {other:?} is not topic, action or both")),
        }
    }
}

/// The Nav2 parameters shared by the goal-sending nodes (`nav2_mode`, `nav2_distro`,
/// `nav2_action`, `nav2_server_timeout_s`).
#[derive(Debug, Clone)]
pub struct Nav2Options {
    /// Topic, action or both.
    pub mode: Nav2Mode,
    /// `jazzy` or `humble` (the action's result layout).
    pub distro: String,
    /// Action name, resolved in the node's namespace.
    pub action: String,
    /// How long an unanswered goal is resent before giving up.
    pub server_timeout: Duration,
}

impl Nav2Options {
    /// Reads the four parameters from `ctx` (`default_mode` and `default_timeout_s` differ per
    /// node) and checks them.
    pub fn from_ctx(ctx: &NodeCtx, default_mode: &str, default_timeout_s: f64) -> Result<Nav2Options, Nav2ParamError> {
        let bad = Nav2ParamError::Invalid;
        let mode: String = ctx.param("nav2_mode", default_mode.to_string())?;
        let timeout_s: f64 = ctx.param("nav2_server_timeout_s", default_timeout_s)?;
        if !(timeout_s.is_finite() && timeout_s > 0.0) {
            return Err(bad(format!("nav2_server_timeout_s must be > 0, not {timeout_s}")));
        }
        Ok(Nav2Options {
            mode: mode.parse().map_err(bad)?,
            distro: ctx.param("nav2_distro", "jazzy".to_string())?,
            action: ctx.param("nav2_action", "navigate_to_pose".to_string())?,
            server_timeout: Duration::from_secs_f64(timeout_s),
        })
    }
}

/// Why the Nav2 parameters were refused.
#[derive(Debug, thiserror::Error)]
pub enum Nav2ParamError {
    /// A parameter could not be read as its type.
    #[error(transparent)]
    Read(#[from] NodeError),
    /// A parameter has a value outside its range.
    #[error("{0}")]
    Invalid(String),
}

/// How a goal handed to Nav2 ended.
#[derive(Debug, Clone, PartialEq)]
pub enum Nav2Outcome {
    /// Reached (or, in topic mode, published).
    Succeeded,
    /// Cancelled by us.
    Canceled,
    /// Rejected or ended by Nav2 without success, with its reason.
    Aborted(String),
}

/// A goal sent to the action server that has not ended yet; advanced by [`GoalSender::poll`].
#[derive(Debug)]
pub struct PendingGoal {
    /// The goal (resent while unanswered: one sent before discovery finished is lost).
    goal: NavigateToPoseGoal,
    /// Its id.
    goal_id: GoalId,
    /// The goal request, until the response arrives.
    goal_req: Option<RmwRequestId>,
    /// The result request, once accepted.
    result_req: Option<RmwRequestId>,
    /// When the goal was first sent.
    first_sent: Instant,
    /// When the goal or the result request was last sent.
    sent: Instant,
    /// Result requests resent so far.
    result_retries: u32,
    /// Last feedback log line.
    last_feedback_log: Instant,
}

/// Hands goals to Nav2 as `nav2_mode` says: `/goal_pose`, the action, or both.
pub struct GoalSender {
    /// `/goal_pose` publisher (topic/both).
    goal_pub: Option<Publisher<PoseStamped>>,
    /// Action client (action/both).
    client: Option<Nav2Client>,
    /// See [`Nav2Options::server_timeout`].
    server_timeout: Duration,
}

impl GoalSender {
    /// Creates the publisher and/or action client `opts` asks for on `ctx`.
    pub fn create(ctx: &mut NodeCtx, opts: &Nav2Options) -> Result<GoalSender, NodeError> {
        let goal_pub = match opts.mode {
            Nav2Mode::Topic | Nav2Mode::Both => Some(ctx.publisher::<PoseStamped>("/goal_pose", qos::reliable())?),
            Nav2Mode::Action => None,
        };
        let client = match opts.mode {
            Nav2Mode::Action | Nav2Mode::Both => {
                let mapping = ctx.service_mapping()?;
                let c = Nav2Client::create(ctx, &opts.action, &opts.distro, mapping)?;
                tracing::info!(action = %ctx.resolve_topic(&opts.action), distro = %opts.distro, "NavigateToPose client ready");
                Some(c)
            }
            Nav2Mode::Topic => None,
        };
        Ok(GoalSender { goal_pub, client, server_timeout: opts.server_timeout })
    }

    /// Publishes `pose` on `/goal_pose` (topic/both) and sends it to the action server
    /// (action/both): `None` when there is no action to follow (the goal is done once published).
    pub fn send(&self, pose: PoseStamped) -> Result<Option<PendingGoal>, String> {
        if let Some(p) = &self.goal_pub {
            p.publish(pose.clone()).map_err(|e| format!("/goal_pose not published: {e:?}"))?;
        }
        let Some(client) = &self.client else {
            return Ok(None);
        };
        let goal = NavigateToPoseGoal { pose, behavior_tree: String::new() };
        let (req, goal_id) = client.send_goal(goal.clone()).map_err(|e| format!("goal not sent: {e}"))?;
        let now = Instant::now();
        Ok(Some(PendingGoal {
            goal,
            goal_id,
            goal_req: Some(req),
            result_req: None,
            first_sent: now,
            sent: now,
            result_retries: 0,
            last_feedback_log: now,
        }))
    }

    /// Advances `g` without blocking: `None` while it runs, else how it ended (`Err` when no
    /// server answered within the timeout).
    pub fn poll(&self, g: &mut PendingGoal) -> Option<Result<Nav2Outcome, String>> {
        let client = self.client.as_ref()?;
        if let Some(req) = g.goal_req {
            match client.goal_response(req) {
                Some(true) => {
                    tracing::info!("Nav2 accepted the goal");
                    g.goal_req = None;
                    g.result_req =
                        client.request_result(g.goal_id).map_err(|e| tracing::warn!("result request: {e}")).ok();
                    g.sent = Instant::now();
                }
                Some(false) => return Some(Ok(Nav2Outcome::Aborted("Nav2 rejected the goal".into()))),
                None if g.first_sent.elapsed() >= self.server_timeout => {
                    client.cancel(g.goal_id);
                    return Some(Err(format!(
                        "no NavigateToPose server answered in {:.1} s",
                        self.server_timeout.as_secs_f64()
                    )));
                }
                None if g.sent.elapsed() >= Duration::from_secs(1) => {
                    tracing::debug!("no goal response yet; resending");
                    match client.send_goal(g.goal.clone()) {
                        Ok((req, id)) => {
                            g.goal_req = Some(req);
                            g.goal_id = id;
                        }
                        Err(e) => return Some(Err(format!("goal not sent: {e}"))),
                    }
                    g.sent = Instant::now();
                }
                None => {}
            }
            return None;
        }
        if let Some(f) = client.feedback(g.goal_id) {
            if g.last_feedback_log.elapsed() > Duration::from_secs(1) {
                tracing::info!(
                    distance_remaining_m = f.distance_remaining,
                    recoveries = f.number_of_recoveries,
                    "Nav2 feedback"
                );
                g.last_feedback_log = Instant::now();
            }
        }
        match g.result_req.and_then(|r| client.result(r)) {
            Some((GoalStatusEnum::Succeeded, _)) => Some(Ok(Nav2Outcome::Succeeded)),
            Some((status, why)) => Some(Ok(Nav2Outcome::Aborted(format!(
                "Nav2 ended the goal {status:?}{}",
                if why.is_empty() { String::new() } else { format!(": {why}") }
            )))),
            None if g.result_retries < 3 && g.sent.elapsed() > Duration::from_secs(2) => {
                // The first request may have gone out before the result server matched.
                if let Ok(r) = client.request_result(g.goal_id) {
                    g.result_req = Some(r);
                }
                g.sent = Instant::now();
                g.result_retries += 1;
                None
            }
            None => None,
        }
    }

    /// Asks Nav2 to cancel `g`.
    pub fn cancel(&self, g: &PendingGoal) {
        if let Some(c) = &self.client {
            c.cancel(g.goal_id);
        }
    }

    /// Sends `pose` and waits until Nav2 ends it, or cancels it when `should_stop` turns true.
    pub fn drive(&self, pose: PoseStamped, should_stop: &dyn Fn() -> bool) -> Result<Nav2Outcome, String> {
        let Some(mut g) = self.send(pose)? else {
            return Ok(Nav2Outcome::Succeeded);
        };
        loop {
            if should_stop() {
                self.cancel(&g);
                return Ok(Nav2Outcome::Canceled);
            }
            if let Some(end) = self.poll(&mut g) {
                return end;
            }
            std::thread::sleep(Duration::from_millis(2));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nav2_mode_parses_the_three_modes_and_names_a_bad_one() {
        assert_eq!("topic".parse::<Nav2Mode>(), Ok(Nav2Mode::Topic));
        assert_eq!("action".parse::<Nav2Mode>(), Ok(Nav2Mode::Action));
        assert_eq!("both".parse::<Nav2Mode>(), Ok(Nav2Mode::Both));
        let e = "nav2".parse::<Nav2Mode>().unwrap_err();
        assert!(e.contains("\"nav2\"") && e.contains("topic, action or both"), "{e}");
    }
}
