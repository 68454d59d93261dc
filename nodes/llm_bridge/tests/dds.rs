//! The llm_bridge node across processes, against a NavigateToPose action server that emulates
//! Nav2 (ros2-client, in this test): commands become goals, Nav2 answers, the bridge reports
//! SUCCEEDED; multi-step commands wait for each result; a new command cancels the running one;
//! ambiguous and absent references are reported, and nothing is sent for them.
//! Opens DDS: `../shared/tools/netns-lo cargo test -p llm_bridge --test dds`.

#[path = "../../map_server/tests/dds_common.rs"]
mod dds_common;

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use dds_common::*;
use o3dsim_msgs::{CommandStatus, NavigateToPoseFeedback, NavigateToPoseGoal, NavigateToPoseResult, StringMsg};
use ros2_client::action::{
    ActionServerQosPolicies, GetResultResponse, GoalId, GoalInfo, GoalStatusEnum, SendGoalResponse,
};
use ros2_client::action_msgs::{CancelGoalResponse, CancelGoalResponseEnum};
use ros2_client::builtin_interfaces::Time;
use ros2_client::{ActionTypeName, Name, ServiceMapping};

/// The goal a cancel request names (`None`: the zero id, all goals). ros2-client keeps the
/// request's field private, so it is read back through its serde form.
fn cancel_target(req: &ros2_client::action_msgs::CancelGoalRequest) -> Option<GoalId> {
    #[derive(serde::Deserialize)]
    struct Request {
        goal_info: GoalInfo,
    }
    let bytes = o3dsim_msgs::cdr::encode(req).expect("encode cancel request");
    let r: Request = o3dsim_msgs::cdr::decode(&bytes).expect("decode cancel request");
    (r.goal_info.goal_id != GoalId::ZERO).then_some(r.goal_info.goal_id)
}

/// A Nav2 stand-in: accepts every NavigateToPose goal, "drives" for `drive`, then succeeds;
/// honours cancel requests.
struct Nav2Emulator {
    /// Goals received, in order.
    goals: Arc<Mutex<Vec<NavigateToPoseGoal>>>,
    /// Cancel requests received.
    cancels: Arc<Mutex<usize>>,
    /// Stops the server thread.
    stop: Arc<AtomicBool>,
    /// The server thread.
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Nav2Emulator {
    fn start(domain: u16, drive: Duration) -> Nav2Emulator {
        let goals = Arc::new(Mutex::new(Vec::new()));
        let cancels = Arc::new(Mutex::new(0usize));
        let stop = Arc::new(AtomicBool::new(false));
        let (g, c, s) = (goals.clone(), cancels.clone(), stop.clone());
        let thread = std::thread::spawn(move || {
            let mut t = TestNode::new("nav2_emulator", domain);
            let q = reliable().history(ros2_client::qos::History::KeepLast { depth: 10 });
            let policies = ActionServerQosPolicies {
                goal_service: q.clone(),
                result_service: q.clone(),
                cancel_service: q.clone(),
                feedback_publisher: q.clone(),
                status_publisher: latched(),
            };
            let server = t
                .node
                .create_action_server::<Ros<NavigateToPoseGoal>, Ros<NavigateToPoseResult>, Ros<NavigateToPoseFeedback>>(
                    ServiceMapping::Enhanced,
                    &Name::parse("/navigate_to_pose").expect("name"),
                    &ActionTypeName::new("nav2_msgs", "NavigateToPose"),
                    policies,
                )
                .expect("action server");
            // goal -> (accepted at, cancelled)
            let mut active: BTreeMap<GoalId, (Instant, bool)> = BTreeMap::new();
            let mut pending = Vec::new();
            while !s.load(Ordering::SeqCst) {
                if let Ok(Some((rid, req))) = server.receive_goal() {
                    g.lock().expect("lock").push(req.goal.0.clone());
                    active.insert(req.goal_id, (Instant::now(), false));
                    server
                        .send_goal_response(rid, SendGoalResponse { accepted: true, stamp: Time::now() })
                        .expect("goal response");
                }
                if let Ok(Some((rid, req))) = server.receive_cancel_request() {
                    *c.lock().expect("lock") += 1;
                    // As Nav2 does: a zero goal id cancels every goal, else only the one named.
                    let target = cancel_target(&req);
                    let mut canceling = Vec::new();
                    for (id, (_, cancelled)) in active.iter_mut() {
                        if target.is_none_or(|t| t == *id) {
                            *cancelled = true;
                            canceling.push(GoalInfo { goal_id: *id, stamp: Time::now() });
                        }
                    }
                    let resp =
                        CancelGoalResponse { return_code: CancelGoalResponseEnum::None, goals_canceling: canceling };
                    let _ = server.send_cancel_response(rid, resp);
                }
                if let Ok(Some((rid, req))) = server.receive_result_request() {
                    pending.push((rid, req.goal_id));
                }
                pending.retain(|(rid, id)| {
                    let Some((t0, cancelled)) = active.get(id).copied() else { return true };
                    let status = if cancelled {
                        GoalStatusEnum::Canceled
                    } else if t0.elapsed() >= drive {
                        GoalStatusEnum::Succeeded
                    } else {
                        let fb = NavigateToPoseFeedback { distance_remaining: 1.0, ..Default::default() };
                        let _ = server.send_feedback(*id, Ros(fb));
                        return true;
                    };
                    let result = NavigateToPoseResult { error_code: 0, error_msg: String::new() };
                    let _ = server.send_result(*rid, GetResultResponse { status, result: Ros(result) });
                    active.remove(id);
                    false
                });
                std::thread::sleep(Duration::from_millis(2));
            }
        });
        Nav2Emulator { goals, cancels, stop, thread: Some(thread) }
    }

    fn goals(&self) -> Vec<NavigateToPoseGoal> {
        self.goals.lock().expect("lock").clone()
    }
}

impl Drop for Nav2Emulator {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

fn spawn_bridge(domain: u16, map: &std::path::Path, mode: &str) -> ChildGuard {
    spawn_bridge_with(domain, map, mode, &["use_tf_start:=false", "start_pose:=[3.0, 3.0, 0.0]"])
}

/// The bridge with `extra` `-p` parameters.
fn spawn_bridge_with(domain: u16, map: &std::path::Path, mode: &str, extra: &[&str]) -> ChildGuard {
    let mode = format!("nav2_mode:={mode}");
    let mut overrides = vec![mode.as_str(), "exec.step_timeout_s:=10.0"];
    overrides.extend_from_slice(extra);
    let args = node_args("llm_bridge", map, &overrides);
    spawn_node(env!("CARGO_BIN_EXE_llm_bridge"), "llm_bridge", domain, &args)
}

fn states(v: &[CommandStatus]) -> Vec<u8> {
    v.iter().map(|s| s.state).collect()
}

#[test]
fn commands_drive_an_emulated_nav2() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(3);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let nav2 = Nav2Emulator::start(domain, Duration::from_millis(300));
    let mut bridge = spawn_bridge(domain, &map, "action");
    let mut t = TestNode::new("commander", domain);
    let status = t.sub::<CommandStatus>("/o3dsim/command_status", reliable());
    let cmd = t.publisher::<StringMsg>("/o3dsim/command", reliable());
    assert!(t.wait_matched(&cmd, Duration::from_secs(20)), "llm_bridge never subscribed /o3dsim/command");
    std::thread::sleep(Duration::from_millis(500));

    // 1: one step, Nav2 succeeds.
    cmd.publish(StringMsg { data: "go to the sofa".into() }).expect("publish");
    let s = until_final(&status, 1, Duration::from_secs(20));
    let st = states(&s);
    assert_eq!(st.first(), Some(&CommandStatus::RECEIVED), "{s:#?}");
    assert!(st.contains(&CommandStatus::PARSED), "{st:?}");
    assert_eq!(st.last(), Some(&CommandStatus::SUCCEEDED), "{s:#?}");
    let exec = s.iter().find(|s| s.state == CommandStatus::EXECUTING).expect("EXECUTING status");
    assert_eq!((exec.instance_id, exec.instance_label.as_str(), exec.step, exec.num_steps), (3, "sofa", 1, 1));
    assert_eq!(exec.goal.header.frame_id, "map");
    assert!(exec.program.contains("go_to"), "{}", exec.program);
    let goals = nav2.goals();
    assert_eq!(goals.len(), 1, "one NavigateToPose goal");
    assert_eq!(goals[0].pose.header.frame_id, "map");
    assert!((goals[0].pose.pose.position.x - exec.goal.pose.position.x).abs() < 1e-9);
    assert!(goals[0].pose.pose.position.x > 3.0, "goal near the sofa: {:?}", goals[0].pose.pose.position);

    // 2: two steps, each waits for Nav2's result.
    cmd.publish(StringMsg { data: "go to the table, then go to the sofa".into() }).expect("publish");
    let s = until_final(&status, 2, Duration::from_secs(20));
    assert_eq!(s.last().map(|s| s.state), Some(CommandStatus::SUCCEEDED), "{s:#?}");
    let steps: Vec<(u32, i64)> = s
        .iter()
        .filter(|s| s.state == CommandStatus::EXECUTING && s.instance_id >= 0)
        .map(|s| (s.step, s.instance_id))
        .collect();
    assert_eq!(steps, vec![(1, 4), (2, 3)]);
    assert_eq!(nav2.goals().len(), 3);

    // 3: ambiguous -> NEEDS_CLARIFICATION naming both chairs; absent -> FAILED; nothing sent.
    cmd.publish(StringMsg { data: "go to the chair".into() }).expect("publish");
    let s = until_final(&status, 3, Duration::from_secs(10));
    let last = s.last().expect("statuses");
    assert_eq!(last.state, CommandStatus::NEEDS_CLARIFICATION, "{s:#?}");
    assert!(last.message.contains("#1") && last.message.contains("#2"), "{}", last.message);
    cmd.publish(StringMsg { data: "go to the unicorn".into() }).expect("publish");
    let s = until_final(&status, 4, Duration::from_secs(10));
    assert_eq!(s.last().map(|s| s.state), Some(CommandStatus::FAILED), "{s:#?}");
    cmd.publish(StringMsg { data: "make me a sandwich".into() }).expect("publish");
    let s = until_final(&status, 5, Duration::from_secs(10));
    assert_eq!(s.last().map(|s| s.state), Some(CommandStatus::REJECTED), "{s:#?}");
    assert_eq!(nav2.goals().len(), 3, "no goal for unresolved commands");
    assert!(bridge.terminate(), "llm_bridge did not exit on SIGTERM");
}

#[test]
fn new_command_cancels_the_running_one() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(4);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let nav2 = Nav2Emulator::start(domain, Duration::from_millis(1500));
    let mut bridge = spawn_bridge(domain, &map, "action");
    let mut t = TestNode::new("commander", domain);
    let status = t.sub::<CommandStatus>("/o3dsim/command_status", reliable());
    let cmd = t.publisher::<StringMsg>("/o3dsim/command", reliable());
    assert!(t.wait_matched(&cmd, Duration::from_secs(20)), "llm_bridge never subscribed /o3dsim/command");
    std::thread::sleep(Duration::from_millis(500));
    cmd.publish(StringMsg { data: "go to the table".into() }).expect("publish");
    wait_for(&status, Duration::from_secs(10), |s| s.command_id == 1 && s.state == CommandStatus::EXECUTING)
        .expect("first command executing");
    // Let Nav2 accept it, then preempt.
    let end = Instant::now() + Duration::from_secs(5);
    while nav2.goals().is_empty() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(10));
    }
    std::thread::sleep(Duration::from_millis(200));
    cmd.publish(StringMsg { data: "go to the sofa".into() }).expect("publish");
    let s = until_final(&status, 1, Duration::from_secs(10));
    assert_eq!(s.last().map(|s| s.state), Some(CommandStatus::CANCELED), "{s:#?}");
    let s = until_final(&status, 2, Duration::from_secs(20));
    assert_eq!(s.last().map(|s| s.state), Some(CommandStatus::SUCCEEDED), "{s:#?}");
    assert!(*nav2.cancels.lock().expect("lock") >= 1, "Nav2 got a cancel request");
    assert_eq!(nav2.goals().len(), 2);
    assert!(bridge.terminate(), "llm_bridge did not exit on SIGTERM");
}

#[test]
fn robot_pose_comes_from_tf_and_unknown_pose_sends_nothing() {
    o3dsim_kit::testing::require_netns();
    let domain = domain(6);
    let dir = tempfile::tempdir().expect("tempdir");
    let map = write_map(dir.path(), "room.o3dsim", 4);
    let mut bridge = spawn_bridge_with(domain, &map, "topic", &["use_tf_start:=true"]);
    let mut t = TestNode::new("commander", domain);
    let status = t.sub::<CommandStatus>("/o3dsim/command_status", reliable());
    let goals = t.sub::<o3dsim_msgs::PoseStamped>("/goal_pose", reliable());
    let cmd = t.publisher::<StringMsg>("/o3dsim/command", reliable());
    let tf = t.publisher::<o3dsim_msgs::TFMessage>("/tf", reliable());
    assert!(t.wait_matched(&cmd, Duration::from_secs(20)), "llm_bridge never subscribed /o3dsim/command");
    std::thread::sleep(Duration::from_millis(500));

    // No TF yet: the pose is unknown, the command fails and nothing is published.
    cmd.publish(StringMsg { data: "go to the sofa".into() }).expect("publish");
    let s = until_final(&status, 1, Duration::from_secs(10));
    let last = s.last().expect("a status");
    assert_eq!(last.state, CommandStatus::FAILED, "{s:#?}");
    assert!(last.message.contains("robot pose unknown"), "{}", last.message);
    assert!(wait_for(&goals, Duration::from_millis(500), |_| true).is_none(), "a goal was sent without a robot pose");

    // TF map -> base_link: the command succeeds, planned from there.
    assert!(t.wait_matched(&tf, Duration::from_secs(20)), "llm_bridge never subscribed /tf");
    let stamp = o3dsim_msgs::Time::from_nanos(o3dsim_kit::frames::wall_ns());
    let pose = o3dsim_msgs::TransformStamped {
        header: o3dsim_msgs::Header { stamp, frame_id: "map".into() },
        child_frame_id: "base_link".into(),
        transform: o3dsim_msgs::Transform {
            translation: o3dsim_msgs::Vector3 { x: 3.0, y: 3.0, z: 0.0 },
            rotation: o3dsim_msgs::Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 1.0 },
        },
    };
    let end = Instant::now() + Duration::from_secs(10);
    let mut id = 2;
    loop {
        tf.publish(o3dsim_msgs::TFMessage { transforms: vec![pose.clone()] }).expect("publish tf");
        std::thread::sleep(Duration::from_millis(100));
        cmd.publish(StringMsg { data: "go to the sofa".into() }).expect("publish");
        let s = until_final(&status, id, Duration::from_secs(10));
        if s.last().map(|s| s.state) == Some(CommandStatus::SUCCEEDED) {
            break;
        }
        assert!(Instant::now() < end, "never succeeded with TF: {s:#?}");
        id += 1;
    }
    let g = wait_for(&goals, Duration::from_secs(5), |_| true).expect("a goal on /goal_pose");
    assert_eq!(g.header.frame_id, "map");
    assert!(g.pose.position.x > 3.0, "goal near the sofa: {:?}", g.pose.position);
    assert!(bridge.terminate(), "llm_bridge did not exit on SIGTERM");
}
