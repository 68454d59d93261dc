//! `goal_planner` node: a goal request (instance phrase or id) → a reachable Nav2 goal.
//!
//! | kind   | name                   | type                                    |
//! |--------|------------------------|-----------------------------------------|
//! | sub    | `/o3dsim/goal_request` | `std_msgs/msg/String`: a phrase ("the sofa"), or JSON `{"instance_id": 3, "kind": "go_near"}` (`kind` optional, default `go_to`; `go_to`, `go_near`, `left_of`, `right_of`, `in_front_of`, `behind`, `face`) |
//! | sub    | `/tf`, `/tf_static`    | `tf2_msgs/msg/TFMessage` (robot pose `map_frame` → `robot_frame`) |
//! | pub    | `/goal_pose`           | `geometry_msgs/msg/PoseStamped` (`nav2_mode` topic/both) |
//! | action | `navigate_to_pose`     | `nav2_msgs/action/NavigateToPose` client (`nav2_mode` action/both) |
//!
//! Parameters: `params/goal_planner.yaml` (`map_frame`, `robot_frame`, `use_tf_start`,
//! `start_pose`, `grid.*`, `planner.*`) plus `map_path` (the `.o3dsim` map), `nav2_mode`
//! (`topic` default | `action` | `both`), `nav2_distro` (`jazzy` default | `humble`: the result
//! layout), `nav2_action` (`navigate_to_pose`), `service_mapping` (`enhanced`), `minilm_model_dir`.
//! A phrase is ranked by clip_query in the map's `text` space with MiniLM when available,
//! else by label words. An unreachable target is logged and nothing is published.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clip_query::{EmbeddingSpace, Encoder, QueryParams};
use goal_planner::{GoalPlanner, GoalPlannerNodeParams, Grid, Pose2D, Target, TargetKind, TargetObject};
use o3dsim_kit::map_follow::MapFollower;
use o3dsim_kit::nav2::Nav2Client;
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::qos;
use o3dsim_msgs::map::Map;
use o3dsim_msgs::snapshot::MapVersion;
use o3dsim_msgs::{NavigateToPoseGoal, PoseStamped, StringMsg};
use rgbd_ingest::node::TfListener;
use rgbd_ingest::tf::RobotPose;
use ros2_client::action::{GoalId, GoalStatusEnum};
use ros2_client::RmwRequestId;
use tracing::{error, info, warn};

/// What a goal request asks for.
#[derive(Debug, serde::Deserialize)]
struct JsonRequest {
    /// The instance.
    instance_id: u32,
    /// The primitive (`go_to` when absent).
    #[serde(default)]
    kind: Option<String>,
}

/// One served map version with its planner and phrase ranking.
struct Planning {
    /// The served map's version.
    version: u64,
    /// The map.
    map: Arc<Map>,
    /// Grid + planner.
    planner: GoalPlanner,
    /// MiniLM for phrases (None: label words).
    encoder: Option<Encoder>,
    /// Query scoring.
    query_params: QueryParams,
}

impl Planning {
    /// Builds the grid, the planner and the phrase ranking of a map version; MiniLM is opened
    /// once (`minilm`) and shared by every version.
    fn new(
        v: &MapVersion,
        params: &GoalPlannerNodeParams,
        minilm_dir: &str,
        minilm: &mut Option<Arc<perception::text::MiniLmEncoder>>,
    ) -> anyhow::Result<Self> {
        let map = v.map.clone();
        let grid = Grid::from_map(&map, &params.grid).with_context(|| format!("occupancy grid of {}", v.source))?;
        info!(version = v.version, source = %v.source, instances = map.instances.len(), cells = ?(grid.width_cells(), grid.height_cells()), "grid built");
        let planner = GoalPlanner::new(grid, params.planner.clone()).context("planner parameters")?;
        let encoder = if clip_query::map_has_space(&map, EmbeddingSpace::Text) {
            let dir =
                if minilm_dir.is_empty() { perception::text::default_minilm_dir() } else { PathBuf::from(minilm_dir) };
            let opened = match minilm.clone() {
                Some(e) => Ok(e),
                None => perception::text::MiniLmEncoder::open(Path::new(&dir)).map(Arc::new),
            };
            match opened {
                Ok(e) => {
                    *minilm = Some(e.clone());
                    Some(Encoder(Box::new(e)))
                }
                Err(e) => {
                    warn!(error = %e, "MiniLM not available: phrases are matched by label words");
                    None
                }
            }
        } else {
            info!("the map has no text embeddings: phrases are matched by label words");
            None
        };
        Ok(Self { version: v.version, map, planner, encoder, query_params: QueryParams::default() })
    }

    /// The instance id and primitive a request names.
    fn resolve(&self, request: &str) -> Result<(u32, TargetKind), String> {
        let request = request.trim();
        if request.starts_with('{') {
            let r: JsonRequest = serde_json::from_str(request).map_err(|e| format!("bad JSON goal request: {e}"))?;
            let kind = match r.kind.as_deref() {
                None => TargetKind::GoTo,
                Some(k) => k.parse::<TargetKind>().map_err(|e| e.to_string())?,
            };
            return Ok((r.instance_id, kind));
        }
        let space = if self.encoder.is_some() { EmbeddingSpace::Text } else { EmbeddingSpace::Lexical };
        let cands = clip_query::candidates(&self.map, space);
        let outcome = match &self.encoder {
            Some(e) => clip_query::query(request, space, e, &cands, &self.query_params).map_err(|e| e.to_string())?,
            None => clip_query::rank_lexical(request, &cands, &self.query_params),
        };
        info!(query = request, "{}", outcome.message);
        outcome.best().map(|b| (b.id, TargetKind::GoTo)).ok_or(outcome.message)
    }

    /// Plans a goal for `request` from `start`.
    fn plan(&self, request: &str, start: Pose2D) -> Result<goal_planner::GoalPlan, String> {
        let (id, kind) = self.resolve(request)?;
        let inst = self.map.instance(id).ok_or_else(|| format!("the map has no instance #{id}"))?;
        if kind == TargetKind::GoBetween {
            return Err("go_between needs two instances; use the llm_bridge node".into());
        }
        let target = Target::new(kind, &[TargetObject::from_instance(inst)]).map_err(|e| e.to_string())?;
        self.planner.plan(Some(start), &target).map_err(|e| format!("{} #{}: {e}", inst.label, inst.id))
    }
}

/// A goal sent to Nav2 that has not ended yet.
struct ActiveGoal {
    /// Goal id.
    goal_id: GoalId,
    /// Goal request id, until the response arrives.
    goal_req: Option<RmwRequestId>,
    /// Result request id, once accepted.
    result_req: Option<RmwRequestId>,
    /// When the goal (or result request) was sent.
    sent: Instant,
    /// Last feedback log.
    last_feedback_log: Instant,
    /// What it was for.
    what: String,
}

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, _rest) = NodeCtx::from_env("goal_planner")?;
    let params: GoalPlannerNodeParams =
        serde_yaml::from_value(ctx.params().nested()).context("goal_planner parameters (params/goal_planner.yaml)")?;
    let map_path: String = ctx.param("map_path", String::new())?;
    let nav2_mode: String = ctx.param("nav2_mode", "topic".to_string())?;
    let nav2_distro: String = ctx.param("nav2_distro", "jazzy".to_string())?;
    let nav2_action: String = ctx.param("nav2_action", "navigate_to_pose".to_string())?;
    let minilm_dir: String = ctx.param("minilm_model_dir", String::new())?;
    let mapping = ctx.service_mapping()?;
    let (use_topic, use_action) = match nav2_mode.as_str() {
        "topic" => (true, false),
        "action" => (false, true),
        "both" => (true, true),
        other => anyhow::bail!("nav2_mode {other:?} is not topic, action or both"),
    };
    // The served map (map_server's /o3dsim/map_snapshot), or a file given in map_path until
    // map_server serves one.
    let mut minilm = None;
    let mut planning: Option<Planning> = None;
    if !map_path.is_empty() {
        let v = o3dsim_kit::map_follow::version_from_file(Path::new(&map_path))
            .with_context(|| format!("loading map {map_path}"))?;
        planning = Some(Planning::new(&v, &params, &minilm_dir, &mut minilm)?);
    }
    let mut follower = MapFollower::new(&mut ctx)?;
    if let Some(p) = &planning {
        follower.set_version(p.version);
    }

    let mut robot =
        RobotPose::new(&params.map_frame, &params.robot_frame, (!params.use_tf_start).then_some(params.start_pose));
    let requests = ctx.subscription::<StringMsg>("/o3dsim/goal_request", qos::reliable())?;
    let tf = TfListener::new(&mut ctx)?;
    let goal_pub = if use_topic { Some(ctx.publisher::<PoseStamped>("/goal_pose", qos::reliable())?) } else { None };
    let nav2 = if use_action {
        let client =
            Nav2Client::create(&mut ctx, &nav2_action, &nav2_distro, mapping).context("NavigateToPose client")?;
        info!(action = %ctx.resolve_topic(&nav2_action), distro = %nav2_distro, "NavigateToPose client ready");
        Some(client)
    } else {
        None
    };
    info!(mode = %nav2_mode, "goal_planner ready on /o3dsim/goal_request");

    let mut active: Option<ActiveGoal> = None;
    while !ctx.shutdown().requested() {
        let mut idle = true;
        tf.drain_into(&mut robot);
        if let Some(v) = follower.poll() {
            match Planning::new(&v, &params, &minilm_dir, &mut minilm) {
                Ok(p) => planning = Some(p),
                Err(e) => warn!(version = v.version, "served map not usable ({e:#}); keeping the map in use"),
            }
        }
        match requests.take() {
            Ok(Some((msg, _))) => {
                idle = false;
                let start = match robot.pose() {
                    Ok([x, y, yaw]) => Pose2D::new(x, y, yaw),
                    Err(e) => {
                        warn!(request = %msg.data, "robot pose unknown ({e}): no goal published (use_tf_start: false plans from start_pose)");
                        continue;
                    }
                };
                let Some(planning) = &planning else {
                    warn!(request = %msg.data, "no goal published: no map yet (map_server serves none; or give map_path)");
                    continue;
                };
                match planning.plan(&msg.data, start) {
                    Err(why) => warn!(request = %msg.data, "no goal published: {why}"),
                    Ok(plan) => {
                        let pose = plan.goal.to_pose_stamped(o3dsim_kit::frames::wall_ns(), &params.map_frame);
                        info!(
                            request = %msg.data,
                            instance = ?plan.instance_ids,
                            kind = %plan.kind,
                            x = plan.goal.x_m,
                            y = plan.goal.y_m,
                            yaw = plan.goal.yaw_rad,
                            path_m = plan.path_length_m,
                            "goal planned"
                        );
                        for w in &plan.warnings {
                            warn!("{w}");
                        }
                        if let Some(p) = &goal_pub {
                            if let Err(e) = p.publish(pose.clone()) {
                                error!("/goal_pose not published: {e:?}");
                            }
                        }
                        if let Some(c) = &nav2 {
                            match c.send_goal(NavigateToPoseGoal { pose, behavior_tree: String::new() }) {
                                Ok((req, goal_id)) => {
                                    active = Some(ActiveGoal {
                                        goal_id,
                                        goal_req: Some(req),
                                        result_req: None,
                                        sent: Instant::now(),
                                        last_feedback_log: Instant::now(),
                                        what: msg.data.clone(),
                                    })
                                }
                                Err(e) => error!("NavigateToPose goal not sent: {e}"),
                            }
                        }
                    }
                }
            }
            Ok(None) => {}
            Err(e) => warn!("goal request unreadable: {e:?}"),
        }
        if let (Some(c), Some(a)) = (&nav2, active.as_mut()) {
            let mut done = false;
            if let Some(req) = a.goal_req {
                match c.goal_response(req) {
                    Some(true) => {
                        info!(goal = %a.what, "Nav2 accepted the goal");
                        a.goal_req = None;
                        a.result_req = c.request_result(a.goal_id).map_err(|e| warn!("result request: {e}")).ok();
                        a.sent = Instant::now();
                    }
                    Some(false) => {
                        warn!(goal = %a.what, "Nav2 rejected the goal");
                        done = true;
                    }
                    None if a.sent.elapsed() > Duration::from_secs(10) => {
                        warn!(goal = %a.what, "no answer from the NavigateToPose server in 10 s");
                        done = true;
                    }
                    None => {}
                }
            } else {
                if let Some(f) = c.feedback(a.goal_id) {
                    if a.last_feedback_log.elapsed() > Duration::from_secs(1) {
                        info!(
                            distance_remaining_m = f.distance_remaining,
                            recoveries = f.number_of_recoveries,
                            "Nav2 feedback"
                        );
                        a.last_feedback_log = Instant::now();
                    }
                }
                match a.result_req.and_then(|r| c.result(r)) {
                    Some((GoalStatusEnum::Succeeded, _)) => {
                        info!(goal = %a.what, "Nav2 reached the goal");
                        done = true;
                    }
                    Some((status, why)) => {
                        warn!(goal = %a.what, ?status, "Nav2 did not reach the goal: {why}");
                        done = true;
                    }
                    None if a.sent.elapsed() > Duration::from_secs(2) => {
                        // The result request may have been sent before the server's reader matched.
                        a.result_req = c.request_result(a.goal_id).ok();
                        a.sent = Instant::now();
                    }
                    None => {}
                }
            }
            if done {
                active = None;
            }
        }
        if idle {
            ctx.shutdown().sleep(Duration::from_millis(2));
        }
    }
    info!("shutting down");
    Ok(())
}
