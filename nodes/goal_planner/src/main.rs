//! `goal_planner` node: a goal request (instance phrase or id) → a reachable Nav2 goal.
//!
//! | kind   | name                   | type                                    |
//! |--------|------------------------|-----------------------------------------|
//! | sub    | `/o3dsim/goal_request` | `std_msgs/msg/String`: a phrase ("the sofa"), or JSON `{"instance_id": 3, "kind": "go_near"}` (`kind` optional, default `go_to`; `go_to`, `go_near`, `go_left_of`, `go_right_of`, `go_in_front_of`, `go_behind`, `face`; the short `left_of` ... `behind` are read too) |
//! | sub    | `/tf`, `/tf_static`    | `tf2_msgs/msg/TFMessage` (robot pose `map_frame` → `robot_frame`) |
//! | pub    | `/goal_pose`           | `geometry_msgs/msg/PoseStamped` (`nav2_mode` topic/both) |
//! | action | `navigate_to_pose`     | `nav2_msgs/action/NavigateToPose` client (`nav2_mode` action/both) |
//!
//! Parameters: `params/goal_planner.yaml` (`map_frame`, `robot_frame`, `use_tf_start`,
//! `start_pose`, `grid.*`, `planner.*`, and `resolver.*` / `matcher.*`: phrase grounding, the
//! llm_bridge's values) plus `map_path` (the `.o3dsim` map), `nav2_mode`
//! (`topic` default | `action` | `both`), `nav2_distro` (`jazzy` default | `humble`: the result
//! layout), `nav2_action` (`navigate_to_pose`), `nav2_server_timeout_s` (10), `service_mapping` (`auto`),
//! `minilm_model_dir`.
//! A phrase is ranked by clip_query's engine (`clip_query::models`: the map's `text` space with
//! MiniLM when available, else label words). An unreachable target is logged and nothing is published.

use std::path::Path;
use std::time::Duration;

use anyhow::Context as _;
use clip_query::models::TextModels;
use goal_planner::{GoalPlanner, GoalPlannerNodeParams, Grid, MapGoals, PhraseParams, Pose2D};
use grounding::PhraseGrounder;
use o3dsim_kit::map_follow::MapFollower;
use o3dsim_kit::nav2::{GoalSender, Nav2Options, Nav2Outcome, PendingGoal};
use o3dsim_kit::node::NodeCtx;
use o3dsim_kit::qos;
use o3dsim_kit::tf::{RobotPose, TfListener};
use o3dsim_msgs::snapshot::MapVersion;
use o3dsim_msgs::StringMsg;
use tracing::{info, warn};

/// The node's typed parameters: the grid and planner's, and how phrases are grounded (the
/// same `resolver:` and `matcher:` values as the llm_bridge's).
#[derive(serde::Serialize, serde::Deserialize)]
struct NodeParams {
    #[serde(flatten)]
    node: GoalPlannerNodeParams,
    #[serde(flatten)]
    phrase: PhraseParams,
}

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, NodeParams { node: params, phrase }, _rest) =
        NodeCtx::from_env_typed::<NodeParams>("goal_planner", &[])?;
    let map_path: String = ctx.param("map_path", String::new())?;
    let mut models = TextModels::new("", &ctx.param("minilm_model_dir", String::new())?);
    let nav2 = Nav2Options::from_ctx(&ctx, "topic", 10.0)?;
    let mut planning_of = |v: &MapVersion| -> anyhow::Result<(u64, MapGoals)> {
        let grid = Grid::from_map(&v.map, &params.grid).with_context(|| format!("occupancy grid of {}", v.source))?;
        info!(version = v.version, source = %v.source, cells = ?(grid.width_cells(), grid.height_cells()), "grid built");
        let planner = GoalPlanner::new(grid, params.planner.clone()).context("planner parameters")?;
        let resolver = grounding::resolver_for(&v.map, &phrase.matcher, &phrase.resolver, "auto", &mut models)
            .map_err(anyhow::Error::msg)?;
        Ok((v.version, MapGoals::new((*v.map).clone(), planner, PhraseGrounder::new(resolver))))
    };
    // The served map (map_server's /o3dsim/map_snapshot), or map_path until one is served.
    let mut planning = match map_path.as_str() {
        "" => None,
        p => Some(planning_of(&o3dsim_kit::map_follow::version_from_file(Path::new(p)).context("map_path")?)?),
    };
    let mut follower = MapFollower::new(&mut ctx)?;
    if let Some((version, _)) = &planning {
        follower.set_version(*version);
    }
    let fixed_start = (!params.use_tf_start).then_some(params.start_pose);
    let mut robot = RobotPose::new(&params.map_frame, &params.robot_frame, fixed_start);
    let requests = ctx.subscription::<StringMsg>("/o3dsim/goal_request", qos::reliable())?;
    let tf = TfListener::new(&mut ctx)?;
    let sender = GoalSender::create(&mut ctx, &nav2)?;
    info!(mode = ?nav2.mode, "goal_planner ready on /o3dsim/goal_request");

    let mut active: Option<(PendingGoal, String)> = None;
    while !ctx.shutdown().requested() {
        tf.drain_into(&mut robot);
        if let Some(v) = follower.poll() {
            match planning_of(&v) {
                Ok(p) => planning = Some(p),
                Err(e) => warn!(version = v.version, "served map not usable ({e:#}); keeping the map in use"),
            }
        }
        match requests.take() {
            Ok(Some((msg, _))) => {
                let plan = match (robot.pose(), &planning) {
                    (Err(e), _) => Err(format!("robot pose unknown ({e}) (use_tf_start: false plans from start_pose)")),
                    (_, None) => Err("no map yet (map_server serves none; or give map_path)".into()),
                    (Ok([x, y, yaw]), Some((_, goals))) => goals.plan(&msg.data, Pose2D::new(x, y, yaw)),
                };
                match plan {
                    Err(why) => warn!(request = %msg.data, "no goal published: {why}"),
                    Ok(plan) => {
                        info!(request = %msg.data, instance = ?plan.instance_ids, kind = %plan.kind, x = plan.goal.x_m, y = plan.goal.y_m, yaw = plan.goal.yaw_rad, path_m = plan.path_length_m, "goal planned");
                        plan.warnings.iter().for_each(|w| warn!("{w}"));
                        match sender.send(plan.goal.to_pose_stamped(ctx.now_ns(), &params.map_frame)) {
                            Ok(pending) => active = pending.map(|g| (g, msg.data)),
                            Err(e) => warn!("goal not sent: {e}"),
                        }
                    }
                }
            }
            Ok(None) => {}
            Err(e) => warn!("goal request unreadable: {e:?}"),
        }
        if let Some((goal, what)) = active.as_mut() {
            if let Some(end) = sender.poll(goal) {
                match end {
                    Ok(Nav2Outcome::Succeeded) => info!(goal = %what, "Nav2 reached the goal"),
                    Ok(end) => warn!(goal = %what, "Nav2 did not reach the goal: {end:?}"),
                    Err(e) => warn!(goal = %what, "{e}"),
                }
                active = None;
            }
        }
        ctx.shutdown().sleep(Duration::from_millis(2));
    }
    info!("shutting down");
    Ok(())
}
