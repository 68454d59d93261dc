//! `o3dsim command "<text>"...`: a DDS client of the running `llm_bridge` node, like
//! `ros2 topic pub --once /o3dsim/command std_msgs/msg/String "{data: ...}"` but it waits for
//! each command's outcome on `/o3dsim/command_status`, prints the chosen instance and the goal,
//! listens to `/goal_pose` as Nav2 would, and can draw every goal received on the map.
//! Domain from `ROS_DOMAIN_ID`; run it (and the nodes) under `../shared/tools/netns-lo` here.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use anyhow::{bail, Context as _};
use goal_planner::{GoalPlannerNodeParams, Grid};
use o3dsim_kit::node::{NodeCtx, Subscription};
use o3dsim_kit::params::RosArgs;
use o3dsim_kit::qos;
use o3dsim_msgs::map::Map;
use o3dsim_msgs::{CommandStatus, PoseStamped, StringMsg};

/// Arguments of `o3dsim command`.
#[derive(Debug, clap::Args)]
pub struct CommandArgs {
    /// Commands, sent one after the other; each waits for its final status.
    #[arg(required = true)]
    pub commands: Vec<String>,
    /// Seconds to wait for one command's final status.
    #[arg(long, default_value_t = 30.0)]
    pub timeout_s: f64,
    /// Seconds to wait for the llm_bridge node to subscribe `/o3dsim/command`.
    #[arg(long, default_value_t = 30.0)]
    pub wait_bridge_s: f64,
    /// The map the nodes serve: with `--png`, draws the goals on its occupancy grid.
    #[arg(long)]
    pub map: Option<PathBuf>,
    /// Top-down PNG with every goal received on `/goal_pose`, numbered in order.
    #[arg(long, requires = "map")]
    pub png: Option<PathBuf>,
    /// Pixels per grid cell in the PNG.
    #[arg(long, default_value_t = 4)]
    pub png_scale: u32,
}

/// A final command state: nothing more will be reported for the command.
fn is_final(state: u8) -> bool {
    ![CommandStatus::RECEIVED, CommandStatus::PARSED, CommandStatus::EXECUTING].contains(&state)
}

/// Name of a `CommandStatus` state.
fn state_name(state: u8) -> &'static str {
    match state {
        CommandStatus::RECEIVED => "RECEIVED",
        CommandStatus::PARSED => "PARSED",
        CommandStatus::EXECUTING => "EXECUTING",
        CommandStatus::SUCCEEDED => "SUCCEEDED",
        CommandStatus::FAILED => "FAILED",
        CommandStatus::NEEDS_CLARIFICATION => "NEEDS_CLARIFICATION",
        CommandStatus::CANCELED => "CANCELED",
        CommandStatus::REJECTED => "REJECTED",
        _ => "UNKNOWN",
    }
}

/// Planar heading of a pose's quaternion, rad.
fn yaw_rad(p: &PoseStamped) -> f64 {
    let q = &p.pose.orientation;
    (2.0 * (q.w * q.z + q.x * q.y)).atan2(1.0 - 2.0 * (q.y * q.y + q.z * q.z))
}

/// One command's outcome as the commander saw it.
struct Outcome {
    /// The final state.
    state: u8,
    /// Goals received on `/goal_pose` while the command ran.
    goals: Vec<PoseStamped>,
}

/// Sends `text` and follows its statuses to the final one (or the timeout).
fn follow(
    text: &str,
    publ: &o3dsim_kit::node::Publisher<StringMsg>,
    status: &Subscription<CommandStatus>,
    goal_sub: &Subscription<PoseStamped>,
    timeout: Duration,
) -> anyhow::Result<Option<Outcome>> {
    publ.publish(StringMsg { data: text.to_string() })
        .map_err(|e| anyhow::anyhow!("publishing /o3dsim/command: {e:?}"))?;
    let end = Instant::now() + timeout;
    let mut id: Option<u64> = None;
    let mut goals = Vec::new();
    while Instant::now() < end {
        let mut idle = true;
        while let Ok(Some((g, _))) = goal_sub.take() {
            idle = false;
            println!(
                "   /goal_pose  x={:.2} y={:.2} yaw={:.2} rad in {}",
                g.pose.position.x,
                g.pose.position.y,
                yaw_rad(&g),
                g.header.frame_id
            );
            goals.push(g);
        }
        while let Ok(Some((s, _))) = status.take() {
            idle = false;
            // The bridge numbers commands itself: ours is the newest one with our text.
            if s.command == text && s.state == CommandStatus::RECEIVED {
                id = Some(s.command_id);
            }
            if id != Some(s.command_id) {
                continue;
            }
            match s.state {
                CommandStatus::RECEIVED => {}
                CommandStatus::PARSED => println!("   parsed: {}", s.program),
                // The bridge's own words: primitive, every instance chosen, the goal and why.
                CommandStatus::EXECUTING if s.instance_id >= 0 => println!("   {}", s.message),
                _ => println!("   {}: {}", state_name(s.state), s.message),
            }
            if is_final(s.state) {
                // Goals published just before the final status may still be in flight.
                let grace = Instant::now() + Duration::from_millis(200);
                while Instant::now() < grace {
                    while let Ok(Some((g, _))) = goal_sub.take() {
                        println!(
                            "   /goal_pose  x={:.2} y={:.2} yaw={:.2} rad in {}",
                            g.pose.position.x,
                            g.pose.position.y,
                            yaw_rad(&g),
                            g.header.frame_id
                        );
                        goals.push(g);
                    }
                    std::thread::sleep(Duration::from_millis(5));
                }
                return Ok(Some(Outcome { state: s.state, goals }));
            }
        }
        if idle {
            std::thread::sleep(Duration::from_millis(2));
        }
    }
    Ok(None)
}

/// Draws the map's grid, its instances (crosses) and the goals (numbered red discs with a
/// heading line) to `png`.
fn draw(map_path: &std::path::Path, goals: &[PoseStamped], png: &std::path::Path, scale: u32) -> anyhow::Result<()> {
    let map = Map::load(map_path).with_context(|| format!("loading map {}", map_path.display()))?;
    let gp = GoalPlannerNodeParams::default();
    let grid = Grid::from_map(&map, &gp.grid).context("occupancy grid of the map")?;
    let marks = crate::cmd_goal::instance_marks(&map);
    let mut img = goal_planner::render_top_down(&grid, None, &marks, scale);
    let s = f64::from(scale.max(1));
    let o = grid.origin_xy_m();
    let r = grid.resolution_m();
    let height_px = f64::from(img.height());
    let to_px = |x: f64, y: f64| (((x - o[0]) / r * s) as f32, (height_px - (y - o[1]) / r * s) as f32);
    let red = image::Rgb([220u8, 20, 30]);
    for i in &map.instances {
        let (x, y) = to_px(f64::from(i.centroid_m[0]), f64::from(i.centroid_m[1]));
        label(&mut img, x as i32 + 6, y as i32 - 4, &format!("{} #{}", i.label, i.id), image::Rgb([40, 40, 40]), 1);
    }
    for (k, g) in goals.iter().enumerate() {
        let (x, y) = to_px(g.pose.position.x, g.pose.position.y);
        let yaw = yaw_rad(g);
        let radius = (s * 2.5).max(4.0) as f32;
        imageproc::drawing::draw_filled_circle_mut(&mut img, (x as i32, y as i32), radius as i32, red);
        let tip = (x + 3.0 * radius * yaw.cos() as f32, y - 3.0 * radius * yaw.sin() as f32);
        imageproc::drawing::draw_line_segment_mut(&mut img, (x, y), tip, red);
        label(&mut img, x as i32 + radius as i32 + 2, y as i32 + 2, &format!("{}", k + 1), red, 2);
    }
    crate::out::save_image(&img, png)?;
    Ok(())
}

/// Sends the commands in order and reports each outcome; fails when a command gets no final
/// status in time (the bridge is not running, or is stuck).
pub fn run(args: CommandArgs) -> anyhow::Result<()> {
    anyhow::ensure!(args.timeout_s.is_finite() && args.timeout_s > 0.0, "--timeout-s must be > 0");
    let mut ctx = NodeCtx::new("o3dsim_commander", RosArgs::default()).context("starting the DDS participant")?;
    let publ = ctx.publisher::<StringMsg>("/o3dsim/command", qos::reliable())?;
    let status = ctx.subscription::<CommandStatus>("/o3dsim/command_status", qos::reliable_depth(100))?;
    let goal_sub = ctx.subscription::<PoseStamped>("/goal_pose", qos::reliable_depth(100))?;
    let wait = Duration::from_secs_f64(args.wait_bridge_s.max(0.0));
    let node = ctx.ros_node();
    let matched = smol::block_on(smol::future::or(
        async {
            publ.wait_for_subscription(node).await;
            true
        },
        async {
            smol::Timer::after(wait).await;
            false
        },
    ));
    if !matched {
        bail!(
            "no subscriber on /o3dsim/command after {:.0} s: is the llm_bridge node running in this ROS_DOMAIN_ID?",
            args.wait_bridge_s
        );
    }
    // Let the status and goal writers match our readers too.
    std::thread::sleep(Duration::from_millis(500));
    let mut all_goals = Vec::new();
    let mut unanswered = Vec::new();
    for text in &args.commands {
        println!("command: {text}");
        match follow(text, &publ, &status, &goal_sub, Duration::from_secs_f64(args.timeout_s))? {
            Some(o) => {
                println!("   => {} ({} goal(s) on /goal_pose)", state_name(o.state), o.goals.len());
                all_goals.extend(o.goals);
            }
            None => {
                println!("   => no final status in {:.0} s", args.timeout_s);
                unanswered.push(text.clone());
            }
        }
    }
    if let (Some(png), Some(map)) = (&args.png, &args.map) {
        draw(map, &all_goals, png, args.png_scale)?;
        println!("goals drawn: {} ({} goal(s))", png.display(), all_goals.len());
    }
    if !unanswered.is_empty() {
        bail!("{} command(s) got no final status: {:?}", unanswered.len(), unanswered);
    }
    Ok(())
}

/// A label on a white box (the map picture's font: [`goal_planner::draw_text`]).
fn label(img: &mut image::RgbImage, x: i32, y: i32, text: &str, color: image::Rgb<u8>, scale: u32) {
    let s = scale.max(1) as i32;
    let w = (text.chars().count() as i32 * 8 * s + 4).max(1) as u32;
    let rect = imageproc::rect::Rect::at(x - 2, y - 2).of_size(w, (8 * s + 4) as u32);
    imageproc::drawing::draw_filled_rect_mut(img, rect, image::Rgb([255, 255, 255]));
    goal_planner::draw_text(img, x, y, text, color, scale);
}
