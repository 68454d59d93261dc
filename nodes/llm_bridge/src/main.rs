//! `llm_bridge` node: spoken-style commands → typed programs → Nav2 goals, step by step.
//!
//! | kind   | name                      | type                                  |
//! |--------|---------------------------|---------------------------------------|
//! | sub    | `/o3dsim/command`         | `std_msgs/msg/String`, reliable (what `ros2 topic pub --once /o3dsim/command std_msgs/msg/String "{data: 'go to the sofa'}"` sends) |
//! | pub    | `/o3dsim/command_status`  | `o3dsim_msgs/msg/CommandStatus` (RECEIVED, PARSED, EXECUTING i/n, SUCCEEDED, FAILED, NEEDS_CLARIFICATION, CANCELED, REJECTED) |
//! | sub    | `/tf`, `/tf_static`       | robot pose `map` → `base_link` (else `start_pose`) |
//! | action | `navigate_to_pose`        | `nav2_msgs/action/NavigateToPose` client (`nav2_mode` action/both) |
//! | pub    | `/goal_pose`              | `geometry_msgs/msg/PoseStamped` (`nav2_mode` topic/both) |
//!
//! Parameters: `params/llm_bridge.yaml` (`backend`, `limits.*`, `llm.*`, `resolver.*`,
//! `matcher.*`, `planner.*`, `exec.*`) plus `map_path` (the `.o3dsim` map, loaded in-process),
//! `goal_source` (`grid` default: goal_planner's occupancy-grid planner with its default
//! `grid`/`planner` parameters; `geometric`: the library's obstacle-blind planner), `nav2_mode`
//! (`action` default | `topic` | `both`), `nav2_distro` (`jazzy` | `humble`), `nav2_action`,
//! `nav2_server_timeout_s` (5), `service_mapping` (`enhanced`), `map_frame` (`map`),
//! `robot_frame` (`base_link`), `start_pose` (`[x, y, yaw]`), `use_tf_start` (true),
//! `query_space` (`auto`: labels, then clip_query's MiniLM ranking against the map's text
//! embeddings; `labels`), `minilm_model_dir`.
//!
//! Instances are resolved in-process by the llm_bridge resolver on the map's labels, text
//! embeddings (clip_query library) and boxes, and goals planned in-process by goal_planner
//! (the clip_query and goal_planner nodes offer the same ranking and planning over DDS). Each step waits for Nav2's result before the next; a new command
//! cancels the running one; `exec.step_timeout_s` bounds each step. In `topic` mode a step
//! succeeds as soon as its goal is published.

use std::sync::mpsc;
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use clip_query::{EmbeddingSpace, Encoder, QueryParams};
use goal_planner::{GoalPlannerNodeParams, Grid, Pose2D};
use llm_bridge::{
    Backend, BridgeParams, CancelToken, ExecConfig, GeometricGoalPlanner, GridGoals, NavError, NavGoal, NavOutcome,
    Navigator, QueryMatcher, Resolver, SceneObject, StatusEvent, StepContext, Viewer,
};
use o3dsim_kit::map_follow::MapFollower;
use o3dsim_kit::nav2::Nav2Client;
use o3dsim_kit::node::{NodeCtx, Publisher};
use o3dsim_kit::qos;
use o3dsim_msgs::map::Map;
use o3dsim_msgs::snapshot::MapVersion;
use o3dsim_msgs::{CommandStatus, Header, NavigateToPoseGoal, PoseStamped, StringMsg};
use rgbd_ingest::node::TfListener;
use rgbd_ingest::tf::RobotPose;
use ros2_client::action::GoalStatusEnum;
use tracing::{debug, error, info, warn};

/// The instance resolver: labels, plus clip_query's text-embedding ranking (MiniLM against the
/// map's `text` embeddings) when `query_space` is `auto` and both are available.
fn resolver_for(
    map: &Map,
    params: &BridgeParams,
    query_space: &str,
    minilm_dir: &str,
    minilm: &mut Option<Arc<perception::text::MiniLmEncoder>>,
) -> anyhow::Result<Resolver> {
    match query_space {
        "labels" => return Ok(params.resolver()),
        "auto" => {}
        other => anyhow::bail!("query_space {other:?} is not auto or labels"),
    }
    let model = clip_query::map_model(map, EmbeddingSpace::Text).unwrap_or("").to_lowercase();
    if !clip_query::map_has_space(map, EmbeddingSpace::Text) || !(model.is_empty() || model.contains("minilm")) {
        info!(model = %model, "instances matched by label (the map has no MiniLM text embeddings)");
        return Ok(params.resolver());
    }
    let dir = if minilm_dir.is_empty() {
        perception::text::default_minilm_dir()
    } else {
        std::path::PathBuf::from(minilm_dir)
    };
    // The model is loaded once and shared by the resolvers of every map version.
    let opened = match minilm.clone() {
        Some(e) => Ok(e),
        None => perception::text::MiniLmEncoder::open(&dir).map(Arc::new),
    };
    match opened {
        Ok(e) => {
            *minilm = Some(e.clone());
            info!(dir = %dir.display(), "instances matched by label, then by MiniLM text query against the map");
            let matcher = QueryMatcher::new(
                params.matcher.clone(),
                Box::new(Encoder(Box::new(e))),
                map,
                EmbeddingSpace::Text,
                QueryParams::default(),
            );
            Ok(Resolver::new(Box::new(matcher), params.resolver.clone()))
        }
        Err(e) => {
            warn!(dir = %dir.display(), "MiniLM not loaded ({e}); instances matched by label only");
            Ok(params.resolver())
        }
    }
}

/// Everything a command needs that does not change during a command: one per map version (a
/// command in flight finishes on the version it started with).
struct Engine {
    /// The served map's version this engine answers on.
    version: u64,
    /// Command parser (rules / LLM), shared by every version.
    backend: Arc<Backend>,
    /// Instance resolver.
    resolver: Resolver,
    /// The map (instance footprints for the goal planner).
    map: Arc<Map>,
    /// The occupancy-grid planner (`goal_source: grid`); `None` plans geometrically.
    planner: Option<goal_planner::GoalPlanner>,
    /// The obstacle-blind planner (`goal_source: geometric`).
    geometric: GeometricGoalPlanner,
    /// The map's instances.
    objects: Vec<SceneObject>,
    /// Step timeout etc.
    exec: ExecConfig,
    /// Frame of the goals.
    map_frame: String,
}

/// The executor's navigator over Nav2: `/goal_pose` and/or the NavigateToPose action.
struct Nav2Navigator {
    /// `/goal_pose` publisher (topic/both modes).
    goal_pub: Option<Publisher<PoseStamped>>,
    /// Action client (action/both modes).
    action: Option<Nav2Client>,
    /// Goal frame.
    map_frame: String,
    /// How long to wait for the action server to answer a goal.
    server_timeout: Duration,
}

impl Navigator for Nav2Navigator {
    fn navigate(&mut self, goal: &NavGoal, ctx: &StepContext) -> Result<NavOutcome, NavError> {
        let p = Pose2D::new(goal.pose.x_m, goal.pose.y_m, goal.pose.yaw_rad);
        let pose = p.to_pose_stamped(o3dsim_kit::frames::wall_ns(), &self.map_frame);
        if let Some(publ) = &self.goal_pub {
            publ.publish(pose.clone()).map_err(|e| NavError(format!("/goal_pose not published: {e:?}")))?;
            info!(step = goal.step, x = p.x_m, y = p.y_m, yaw = p.yaw_rad, "goal published on /goal_pose");
        }
        let Some(client) = &self.action else {
            return Ok(NavOutcome::Succeeded);
        };
        let nav_goal = NavigateToPoseGoal { pose, behavior_tree: String::new() };
        // Send (and resend while unanswered: a goal sent before discovery finished is lost).
        let first_sent = Instant::now();
        let goal_id = 'accepted: loop {
            let (req, goal_id) =
                client.send_goal(nav_goal.clone()).map_err(|e| NavError(format!("goal not sent: {e}")))?;
            let sent = Instant::now();
            while sent.elapsed() < Duration::from_secs(1) {
                if ctx.should_stop() {
                    client.cancel(goal_id);
                    return Ok(NavOutcome::Canceled);
                }
                match client.goal_response(req) {
                    Some(true) => break 'accepted goal_id,
                    Some(false) => return Ok(NavOutcome::Aborted { reason: "Nav2 rejected the goal".into() }),
                    None => std::thread::sleep(Duration::from_millis(2)),
                }
            }
            if first_sent.elapsed() >= self.server_timeout {
                return Err(NavError(format!(
                    "no NavigateToPose server answered in {:.1} s",
                    self.server_timeout.as_secs_f64()
                )));
            }
            debug!("no goal response yet; resending");
        };
        info!(step = goal.step, "Nav2 accepted the goal");
        let mut result_req = client.request_result(goal_id).map_err(|e| NavError(format!("result request: {e}")))?;
        let mut asked = Instant::now();
        let mut retries = 0;
        let mut last_log = Instant::now();
        loop {
            if ctx.should_stop() {
                client.cancel(goal_id);
                info!(step = goal.step, "goal cancelled");
                return Ok(NavOutcome::Canceled);
            }
            if let Some(f) = client.feedback(goal_id) {
                if last_log.elapsed() > Duration::from_secs(1) {
                    info!(
                        step = goal.step,
                        distance_remaining_m = f.distance_remaining,
                        recoveries = f.number_of_recoveries,
                        "Nav2 feedback"
                    );
                    last_log = Instant::now();
                }
            }
            match client.result(result_req) {
                Some((GoalStatusEnum::Succeeded, _)) => return Ok(NavOutcome::Succeeded),
                Some((status, why)) => {
                    return Ok(NavOutcome::Aborted {
                        reason: format!(
                            "Nav2 ended the goal {status:?}{}",
                            if why.is_empty() { String::new() } else { format!(": {why}") }
                        ),
                    })
                }
                None if retries < 3 && asked.elapsed() > Duration::from_secs(2) => {
                    // The first request may have gone out before the result server matched.
                    if let Ok(r) = client.request_result(goal_id) {
                        result_req = r;
                    }
                    asked = Instant::now();
                    retries += 1;
                }
                None => std::thread::sleep(Duration::from_millis(2)),
            }
        }
    }
}

/// Builds one `CommandStatus` per executor event, remembering the program and step count.
struct StatusBuilder {
    /// Command number.
    command_id: u64,
    /// Command text.
    command: String,
    /// Program JSON, once parsed.
    program: String,
    /// Steps, once parsed.
    num_steps: u32,
    /// Goal frame.
    map_frame: String,
}

impl StatusBuilder {
    /// The status message of one event.
    fn build(&mut self, ev: &StatusEvent) -> CommandStatus {
        let mut s = CommandStatus {
            header: Header::new(o3dsim_kit::frames::wall_ns(), self.map_frame.clone()),
            command_id: self.command_id,
            command: self.command.clone(),
            instance_id: -1,
            num_steps: self.num_steps,
            ..CommandStatus::default()
        };
        match ev {
            StatusEvent::Received { .. } => {
                s.state = CommandStatus::RECEIVED;
                s.message = "command received".into();
            }
            StatusEvent::Parsed { program } => {
                self.program = serde_json::to_string(program).unwrap_or_default();
                self.num_steps = program.len() as u32;
                s.num_steps = self.num_steps;
                s.state = CommandStatus::PARSED;
                s.message = format!("{} step(s)", program.len());
            }
            StatusEvent::Executing { step, of, op, instances, why, goal } => {
                s.state = CommandStatus::EXECUTING;
                s.step = *step as u32;
                s.num_steps = *of as u32;
                if let Some((id, label)) = instances.first() {
                    s.instance_id = i64::from(*id);
                    s.instance_label = label.clone();
                }
                s.goal = Pose2D::new(goal.x_m, goal.y_m, goal.yaw_rad)
                    .to_pose_stamped(s.header.stamp.as_nanos(), &self.map_frame);
                let objs: Vec<String> = instances.iter().map(|(id, l)| format!("{l} #{id}")).collect();
                s.message = format!(
                    "step {step}/{of}: {op:?} {} -> goal ({:.2}, {:.2}, yaw {:.2}); {}",
                    objs.join(" and "),
                    goal.x_m,
                    goal.y_m,
                    goal.yaw_rad,
                    why.join("; ")
                );
            }
            StatusEvent::StepSucceeded { step, of } => {
                s.state = CommandStatus::EXECUTING;
                s.step = *step as u32;
                s.num_steps = *of as u32;
                s.message = format!("step {step}/{of} reached");
            }
            StatusEvent::Succeeded { steps } => {
                s.state = CommandStatus::SUCCEEDED;
                s.step = *steps as u32;
                s.message = format!("all {steps} step(s) done");
            }
            StatusEvent::Failed { step: None, reason } => {
                s.state = CommandStatus::REJECTED;
                s.message = reason.clone();
            }
            StatusEvent::Failed { step: Some(k), reason } => {
                s.state = CommandStatus::FAILED;
                s.step = *k as u32;
                s.message = reason.clone();
            }
            StatusEvent::NeedsClarification { step, question, .. } => {
                s.state = CommandStatus::NEEDS_CLARIFICATION;
                s.step = *step as u32;
                s.message = question.clone();
            }
            StatusEvent::Canceled { step } => {
                s.state = CommandStatus::CANCELED;
                s.step = *step as u32;
                s.message = "cancelled by a newer command".into();
            }
        }
        s.program = self.program.clone();
        s
    }
}

/// A command being executed on its worker thread.
struct Running {
    /// Its cancel flag.
    cancel: CancelToken,
    /// The worker; gives the navigator back.
    handle: JoinHandle<Nav2Navigator>,
}

/// Cancels `running` (if any) and takes the navigator back.
fn stop(running: Option<Running>, nav: &mut Option<Nav2Navigator>) {
    if let Some(r) = running {
        r.cancel.cancel();
        match r.handle.join() {
            Ok(n) => *nav = Some(n),
            Err(_) => error!("command worker panicked; the navigator is lost"),
        }
    }
}

/// A FAILED status for a command that could not start (no map, no robot pose).
fn failed_status(command_id: u64, command: &str, why: String, map_frame: &str) -> CommandStatus {
    CommandStatus {
        header: Header::new(o3dsim_kit::frames::wall_ns(), map_frame.to_string()),
        command_id,
        command: command.to_string(),
        state: CommandStatus::FAILED,
        instance_id: -1,
        message: why,
        ..CommandStatus::default()
    }
}

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, _rest) = NodeCtx::from_env("llm_bridge")?;
    let params = BridgeParams::from_ros_parameters(ctx.params().nested())
        .context("llm_bridge parameters (params/llm_bridge.yaml)")?;
    let map_path: String = ctx.param("map_path", String::new())?;
    let goal_source: String = ctx.param("goal_source", "grid".to_string())?;
    let nav2_mode: String = ctx.param("nav2_mode", "action".to_string())?;
    let nav2_distro: String = ctx.param("nav2_distro", "jazzy".to_string())?;
    let nav2_action: String = ctx.param("nav2_action", "navigate_to_pose".to_string())?;
    let server_timeout_s: f64 = ctx.param("nav2_server_timeout_s", 5.0)?;
    let map_frame: String = ctx.param("map_frame", "map".to_string())?;
    let robot_frame: String = ctx.param("robot_frame", "base_link".to_string())?;
    let start_pose: [f64; 3] = ctx.param("start_pose", [0.0; 3])?;
    let use_tf: bool = ctx.param("use_tf_start", true)?;
    let query_space: String = ctx.param("query_space", "auto".to_string())?;
    let minilm_dir: String = ctx.param("minilm_model_dir", String::new())?;
    let mapping = ctx.service_mapping()?;
    let (use_topic, use_action) = match nav2_mode.as_str() {
        "topic" => (true, false),
        "action" => (false, true),
        "both" => (true, true),
        other => anyhow::bail!("nav2_mode {other:?} is not topic, action or both"),
    };
    anyhow::ensure!(server_timeout_s.is_finite() && server_timeout_s > 0.0, "nav2_server_timeout_s must be > 0");

    let backend = Arc::new(params.backend().context("llm_bridge backend")?);
    let mut minilm = None;
    // One engine per map version: the served map (map_server's /o3dsim/map_snapshot), or a file
    // given in map_path until map_server serves one.
    let mut build_engine = |v: &MapVersion| -> anyhow::Result<Engine> {
        let map = v.map.clone();
        let resolver = resolver_for(&map, &params, &query_space, &minilm_dir, &mut minilm)?;
        let (objects, skipped) = llm_bridge::scene_objects(&map);
        if skipped > 0 {
            warn!(skipped, "instances with non-finite boxes left out");
        }
        let planner = match goal_source.as_str() {
            "grid" => {
                let gp = GoalPlannerNodeParams::default();
                let grid = Grid::from_map(&map, &gp.grid).with_context(|| format!("occupancy grid of {}", v.source))?;
                Some(goal_planner::GoalPlanner::new(grid, gp.planner).context("goal planner")?)
            }
            "geometric" => None,
            other => anyhow::bail!("goal_source {other:?} is not grid or geometric"),
        };
        info!(version = v.version, source = %v.source, objects = objects.len(), goal_source = %goal_source, backend = ?params.backend, "map ready");
        Ok(Engine {
            version: v.version,
            backend: backend.clone(),
            resolver,
            map,
            planner,
            geometric: params.planner.clone(),
            objects,
            exec: params.exec.clone(),
            map_frame: map_frame.clone(),
        })
    };
    let mut engine: Option<Arc<Engine>> = None;
    if !map_path.is_empty() {
        let v = o3dsim_kit::map_follow::version_from_file(std::path::Path::new(&map_path))
            .with_context(|| format!("loading map {map_path}"))?;
        engine = Some(Arc::new(build_engine(&v)?));
    }
    let mut follower = MapFollower::new(&mut ctx)?;
    if let Some(e) = &engine {
        follower.set_version(e.version);
    }

    let commands = ctx.subscription::<StringMsg>("/o3dsim/command", qos::reliable())?;
    let status_pub = ctx.publisher::<CommandStatus>("/o3dsim/command_status", qos::reliable())?;
    let tf = TfListener::new(&mut ctx)?;
    let goal_pub = if use_topic { Some(ctx.publisher::<PoseStamped>("/goal_pose", qos::reliable())?) } else { None };
    let action = if use_action {
        let client =
            Nav2Client::create(&mut ctx, &nav2_action, &nav2_distro, mapping).context("NavigateToPose client")?;
        info!(action = %ctx.resolve_topic(&nav2_action), distro = %nav2_distro, "NavigateToPose client ready");
        Some(client)
    } else {
        None
    };
    let mut nav = Some(Nav2Navigator {
        goal_pub,
        action,
        map_frame: map_frame.clone(),
        server_timeout: Duration::from_secs_f64(server_timeout_s),
    });
    let mut robot = RobotPose::new(&map_frame, &robot_frame, (!use_tf).then_some(start_pose));
    info!(mode = %nav2_mode, "llm_bridge ready on /o3dsim/command");

    let (status_tx, status_rx) = mpsc::channel::<CommandStatus>();
    let mut running: Option<Running> = None;
    let mut next_id: u64 = 1;
    while !ctx.shutdown().requested() {
        let mut idle = true;
        tf.drain_into(&mut robot);
        // A newer served map replaces the engine between commands.
        if let Some(v) = follower.poll() {
            match build_engine(&v) {
                Ok(e) => engine = Some(Arc::new(e)),
                Err(e) => warn!(version = v.version, "served map not usable ({e:#}); keeping the map in use"),
            }
        }
        match commands.take() {
            Ok(Some((msg, _))) => {
                idle = false;
                let command_id = next_id;
                next_id += 1;
                info!(command_id, text = %msg.data, "command");
                stop(running.take(), &mut nav);
                // Statuses of the cancelled command go out before the new one's.
                while let Ok(s) = status_rx.try_recv() {
                    if let Err(e) = status_pub.publish(s) {
                        warn!("status not published: {e:?}");
                    }
                }
                let Some(engine) = engine.clone() else {
                    let why = "no map yet: map_server serves none (or give map_path)";
                    warn!(command_id, "{why}");
                    if let Err(e) = status_pub.publish(failed_status(command_id, &msg.data, why.into(), &map_frame)) {
                        warn!("status not published: {e:?}");
                    }
                    continue;
                };
                // Egocentric words and the BFS start need the robot pose: never plan from a guess.
                let viewer = match robot.pose() {
                    Ok([x, y, yaw]) => Viewer { position: [x, y, 0.0], yaw_rad: yaw },
                    Err(e) => {
                        let why = format!("robot pose unknown ({e}): nothing sent; is TF {map_frame} -> {robot_frame} published? (use_tf_start: false uses start_pose)");
                        warn!(command_id, "{why}");
                        if let Err(e) = status_pub.publish(failed_status(command_id, &msg.data, why, &map_frame)) {
                            warn!("status not published: {e:?}");
                        }
                        continue;
                    }
                };
                match nav.take() {
                    None => error!("no navigator (lost to a panic); command ignored"),
                    Some(mut navigator) => {
                        let cancel = CancelToken::new();
                        let engine = engine.clone();
                        let tx = status_tx.clone();
                        let c = cancel.clone();
                        let text = msg.data;
                        let spawned =
                            std::thread::Builder::new().name(format!("command-{command_id}")).spawn(move || {
                                let mut sb = StatusBuilder {
                                    command_id,
                                    command: text.clone(),
                                    program: String::new(),
                                    num_steps: 0,
                                    map_frame: engine.map_frame.clone(),
                                };
                                let goals = GridGoals {
                                    planner: engine.planner.as_ref(),
                                    map: &engine.map,
                                    geometric: engine.geometric.clone(),
                                };
                                let r = llm_bridge::run_command(
                                    &text,
                                    &*engine.backend,
                                    &engine.objects,
                                    &viewer,
                                    &engine.resolver,
                                    &goals,
                                    &mut navigator,
                                    &c,
                                    &engine.exec,
                                    &mut |ev| {
                                        let _ = tx.send(sb.build(ev));
                                    },
                                );
                                match r {
                                    Ok(rep) => info!(command_id, steps = rep.steps_done, "command succeeded"),
                                    Err(e) => info!(command_id, "command ended: {e}"),
                                }
                                navigator
                            });
                        match spawned {
                            Ok(handle) => running = Some(Running { cancel, handle }),
                            Err(e) => error!("cannot start the command thread: {e}"),
                        }
                    }
                }
            }
            Ok(None) => {}
            Err(e) => {
                // Issue 13: a command that does not decode (a string without its terminator or
                // with a NUL inside) is answered, not dropped in silence.
                warn!(command_id = next_id, "command unreadable: {e:?}");
                let s = CommandStatus {
                    header: Header::new(o3dsim_kit::frames::wall_ns(), map_frame.clone()),
                    command_id: next_id,
                    state: CommandStatus::REJECTED,
                    instance_id: -1,
                    message: format!("command message does not decode: {e}"),
                    ..CommandStatus::default()
                };
                next_id += 1;
                if let Err(e) = status_pub.publish(s) {
                    warn!("status not published: {e:?}");
                }
            }
        }
        while let Ok(s) = status_rx.try_recv() {
            idle = false;
            info!(command_id = s.command_id, state = s.state, step = s.step, "{}", s.message);
            if let Err(e) = status_pub.publish(s) {
                warn!("status not published: {e:?}");
            }
        }
        if running.as_ref().is_some_and(|r| r.handle.is_finished()) {
            stop(running.take(), &mut nav);
        }
        if idle {
            ctx.shutdown().sleep(Duration::from_millis(2));
        }
    }
    info!("shutting down");
    stop(running.take(), &mut nav);
    while let Ok(s) = status_rx.try_recv() {
        let _ = status_pub.publish(s);
    }
    Ok(())
}
