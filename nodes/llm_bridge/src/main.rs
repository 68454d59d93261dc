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
//! `nav2_server_timeout_s` (5), `service_mapping` (`auto`), `map_frame` (`map`),
//! `robot_frame` (`base_link`), `start_pose` (`[x, y, yaw]`), `use_tf_start` (true),
//! `query_space` (`auto`: labels, then clip_query's MiniLM ranking against the map's text
//! embeddings; `labels`), `minilm_model_dir`.
//!
//! The map is the one map_server serves (`/o3dsim/map_snapshot`, followed without restart), or
//! `map_path` until one is served. Instances are resolved by the llm_bridge resolver on the
//! map's labels, text embeddings (clip_query's space rule) and boxes, and goals planned by
//! goal_planner's library; the command loop is `llm_bridge::CommandRunner`, Nav2 the kit's
//! `GoalSender`. Each step waits for Nav2's result before the next; a new command
//! cancels the running one; `exec.step_timeout_s` bounds each step. In `topic` mode a step
//! succeeds as soon as its goal is published.

use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use clip_query::models::TextModels;
use goal_planner::{GoalPlannerNodeParams, Grid};
use llm_bridge::{
    BridgeParams, CommandEngine, CommandRunner, GoalSource, NavError, NavGoal, NavOutcome, Navigator, StepContext,
    Viewpoint,
};
use o3dsim_kit::clock::Clock;
use o3dsim_kit::map_follow::MapFollower;
use o3dsim_kit::nav2::{GoalSender, Nav2Options, Nav2Outcome};
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::qos;
use o3dsim_kit::tf::{RobotPose, TfListener};
use o3dsim_msgs::snapshot::MapVersion;
use o3dsim_msgs::{CommandStatus, StringMsg};
use tracing::{info, warn};

/// The executor's navigator: the kit's Nav2 goal sender, the goal frame and the node's clock.
struct Nav2Navigator(GoalSender, String, Clock);

impl Navigator for Nav2Navigator {
    fn navigate(&mut self, goal: &NavGoal, ctx: &StepContext) -> Result<NavOutcome, NavError> {
        let p = goal.pose;
        info!(step = goal.step, x = p.x_m, y = p.y_m, yaw = p.yaw_rad, "goal sent");
        match self.0.drive(p.to_pose_stamped(self.2.now_ns(), &self.1), &|| ctx.should_stop()) {
            Ok(Nav2Outcome::Succeeded) => Ok(NavOutcome::Succeeded),
            Ok(Nav2Outcome::Canceled) => Ok(NavOutcome::Canceled),
            Ok(Nav2Outcome::Aborted(reason)) => Ok(NavOutcome::Aborted { reason }),
            Err(e) => Err(NavError(e)),
        }
    }
}

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, _rest) = NodeCtx::from_env("llm_bridge")?;
    let params = BridgeParams::from_ros_parameters(ctx.params().nested()).context("params/llm_bridge.yaml")?;
    let map_path: String = ctx.param("map_path", String::new())?;
    let goal_source: String = ctx.param("goal_source", "grid".to_string())?;
    let map_frame: String = ctx.param("map_frame", "map".to_string())?;
    let robot_frame: String = ctx.param("robot_frame", "base_link".to_string())?;
    let start_pose: Option<[f64; 3]> =
        (!ctx.param("use_tf_start", true)?).then(|| ctx.param("start_pose", [0.0; 3])).transpose()?;
    let query_space: String = ctx.param("query_space", "auto".to_string())?;
    let mut models = TextModels::new("", &ctx.param("minilm_model_dir", String::new())?);
    let nav2 = Nav2Options::from_ctx(&ctx, "action", 5.0)?;
    let backend = Arc::new(params.backend().context("llm_bridge backend")?);
    // One engine per map version: a command in flight keeps the one it started with.
    let mut engine_of = |v: &MapVersion| -> anyhow::Result<Arc<CommandEngine>> {
        let resolver =
            llm_bridge::resolver_for(&v.map, &params, &query_space, &mut models).map_err(anyhow::Error::msg)?;
        let goals = match goal_source.as_str() {
            "grid" => {
                let gp = GoalPlannerNodeParams::default();
                let grid =
                    Grid::from_map(&v.map, &gp.grid).with_context(|| format!("occupancy grid of {}", v.source))?;
                GoalSource::Grid(goal_planner::GoalPlanner::new(grid, gp.planner).context("goal planner")?)
            }
            "geometric" => GoalSource::Geometric,
            other => anyhow::bail!("goal_source {other:?} is not grid or geometric"),
        };
        info!(version = v.version, source = %v.source, goal_source = %goal_source, backend = ?params.backend, "map ready");
        let (geometric, exec) = (params.planner.clone(), params.exec.clone());
        Ok(Arc::new(CommandEngine::new(v.version, v.map.clone(), backend.clone(), resolver, goals, geometric, exec)))
    };
    let mut engine = match map_path.as_str() {
        "" => None,
        p => Some(engine_of(&o3dsim_kit::map_follow::version_from_file(p.as_ref()).context("map_path")?)?),
    };
    let mut follower = MapFollower::new(&mut ctx)?;
    if let Some(e) = &engine {
        follower.set_version(e.version);
    }
    let commands = ctx.subscription::<StringMsg>("/o3dsim/command", qos::reliable())?;
    let status_pub = ctx.publisher::<CommandStatus>("/o3dsim/command_status", qos::reliable())?;
    let tf = TfListener::new(&mut ctx)?;
    let navigator = Nav2Navigator(GoalSender::create(&mut ctx, &nav2)?, map_frame.clone(), ctx.clock());
    let clock = ctx.clock();
    let mut runner = CommandRunner::new(navigator, &map_frame, Arc::new(move || clock.now_ns()));
    let mut robot = RobotPose::new(&map_frame, &robot_frame, start_pose);
    info!(mode = ?nav2.mode, "llm_bridge ready on /o3dsim/command");
    let publish = |s: CommandStatus| {
        info!(command_id = s.command_id, state = s.state, step = s.step, "{}", s.message);
        if let Err(e) = status_pub.publish(s) {
            warn!("status not published: {e:?}");
        }
    };
    while !ctx.shutdown().requested() {
        tf.drain_into(&mut robot);
        // A newer served map replaces the engine between commands.
        if let Some(v) = follower.poll() {
            match engine_of(&v) {
                Ok(e) => engine = Some(e),
                Err(e) => warn!(version = v.version, "served map not usable ({e:#}); keeping the map in use"),
            }
        }
        match commands.take() {
            Ok(Some((msg, _))) => {
                let e =
                    engine.clone().ok_or_else(|| "no map yet: map_server serves none (or give map_path)".to_string());
                // Egocentric words and the start need the robot pose: never plan from a guess.
                let viewer = robot.pose().map(|[x, y, yaw]| Viewpoint { position: [x, y, 0.0], yaw_rad: yaw }).map_err(|e| {
                    format!("robot pose unknown ({e}): nothing sent; is TF {map_frame} -> {robot_frame} published? (use_tf_start: false uses start_pose)")
                });
                // Statuses of the command it cancels go out before the new one's.
                runner.take_statuses().into_iter().for_each(publish);
                runner.submit(msg.data, e, viewer);
            }
            Ok(None) => {}
            // A command that does not decode is answered, not dropped in silence (issue 13).
            Err(e) => runner.reject_unreadable(format!("{e}")),
        }
        let statuses = runner.take_statuses();
        if statuses.is_empty() {
            ctx.shutdown().sleep(Duration::from_millis(2));
        }
        statuses.into_iter().for_each(publish);
    }
    info!("shutting down");
    runner.shutdown().into_iter().for_each(publish);
    Ok(())
}
