//! The llm_bridge node's command loop without ROS (`llm_bridge::CommandRunner`): the statuses
//! of a command in order, a newer command cancelling the one in flight (its CANCELED before the
//! new one's RECEIVED), commands that cannot start (no map, no robot pose) answered FAILED, an
//! undecodable one REJECTED, and a command in flight finishing on the map version it started on.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use llm_bridge::{
    BridgeParams, CommandEngine, CommandRunner, GoalSource, NavError, NavGoal, NavOutcome, Navigator, StepContext,
    Viewpoint,
};
use o3dsim_msgs::map::{Aabb3, Map, MapInstance, Obb3};
use o3dsim_msgs::CommandStatus;

/// A map of one instance per `(label, x_m)`.
fn map_of(objects: &[(&str, f32)]) -> Arc<Map> {
    let mut map = Map::default();
    for (k, (label, x_m)) in objects.iter().enumerate() {
        let aabb = Aabb3 { min_m: [*x_m, 0.0, 0.0], max_m: [x_m + 0.6, 0.6, 0.9] };
        map.instances.push(MapInstance {
            id: k as u32 + 1,
            label: label.to_string(),
            label_histogram: BTreeMap::from([(label.to_string(), 3)]),
            num_detections: 3,
            points_m: Vec::new(),
            colors_rgb8: Vec::new(),
            centroid_m: aabb.center_m(),
            aabb,
            obb: Obb3::default(),
            embeddings: BTreeMap::new(),
            sources: Vec::new(),
        });
    }
    Arc::new(map)
}

/// The engine of `map` as version `version` (rules parser, label resolver, geometric goals).
fn engine(version: u64, map: Arc<Map>) -> Arc<CommandEngine> {
    let params = BridgeParams::default();
    let backend = Arc::new(params.backend().expect("rules backend"));
    Arc::new(CommandEngine::new(
        version,
        map,
        backend,
        params.resolver(),
        GoalSource::Geometric,
        params.planner.clone(),
        params.exec.clone(),
    ))
}

/// A navigator that takes `drive` to reach a goal (or stops when asked) and counts goals.
struct SlowNavigator {
    drive: Duration,
    goals: Arc<AtomicUsize>,
    instances: Arc<std::sync::Mutex<Vec<u32>>>,
}

impl Navigator for SlowNavigator {
    fn navigate(&mut self, goal: &NavGoal, ctx: &StepContext) -> Result<NavOutcome, NavError> {
        self.goals.fetch_add(1, Ordering::SeqCst);
        self.instances.lock().expect("lock").extend(&goal.instance_ids);
        let start = Instant::now();
        while start.elapsed() < self.drive {
            if ctx.should_stop() {
                return Ok(NavOutcome::Canceled);
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        Ok(NavOutcome::Succeeded)
    }
}

/// Collects statuses until one of `command_id` reaches a final state (or 10 s pass).
fn until_final(runner: &mut CommandRunner<SlowNavigator>, command_id: u64, seen: &mut Vec<CommandStatus>) {
    let deadline = Instant::now() + Duration::from_secs(10);
    let is_final = |s: &CommandStatus| {
        s.command_id == command_id
            && [
                CommandStatus::SUCCEEDED,
                CommandStatus::FAILED,
                CommandStatus::REJECTED,
                CommandStatus::CANCELED,
                CommandStatus::NEEDS_CLARIFICATION,
            ]
            .contains(&s.state)
    };
    while Instant::now() < deadline {
        seen.extend(runner.take_statuses());
        if seen.iter().any(is_final) {
            return;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    panic!("command {command_id} did not end; statuses: {seen:?}");
}

fn viewer() -> Result<Viewpoint, String> {
    Ok(Viewpoint { position: [-2.0, 0.3, 0.0], yaw_rad: 0.0 })
}

fn runner(drive: Duration) -> (CommandRunner<SlowNavigator>, Arc<AtomicUsize>, Arc<std::sync::Mutex<Vec<u32>>>) {
    let goals = Arc::new(AtomicUsize::new(0));
    let instances = Arc::new(std::sync::Mutex::new(Vec::new()));
    let nav = SlowNavigator { drive, goals: goals.clone(), instances: instances.clone() };
    (CommandRunner::new(nav, "map", Arc::new(|| 42)), goals, instances)
}

#[test]
fn a_command_reports_received_parsed_executing_and_succeeded_in_order() {
    let (mut r, goals, instances) = runner(Duration::from_millis(10));
    let id = r.submit("go to the sofa".into(), Ok(engine(1, map_of(&[("chair", 0.0), ("sofa", 2.0)]))), viewer());
    let mut seen = Vec::new();
    until_final(&mut r, id, &mut seen);
    let states: Vec<u8> = seen.iter().map(|s| s.state).collect();
    assert_eq!(
        states,
        [
            CommandStatus::RECEIVED,
            CommandStatus::PARSED,
            CommandStatus::EXECUTING,
            CommandStatus::EXECUTING,
            CommandStatus::SUCCEEDED
        ],
        "{seen:?}"
    );
    assert!(seen.iter().all(|s| s.command_id == id && s.header.frame_id == "map" && s.header.stamp.as_nanos() == 42));
    let exec = &seen[2];
    assert_eq!((exec.instance_id, exec.instance_label.as_str()), (2, "sofa"));
    assert!(!seen[4].program.is_empty() && seen[4].num_steps == 1, "{:?}", seen[4]);
    assert_eq!(goals.load(Ordering::SeqCst), 1);
    assert_eq!(*instances.lock().expect("lock"), vec![2]);
}

#[test]
fn a_newer_command_cancels_the_one_in_flight_and_its_statuses_come_first() {
    let (mut r, goals, _) = runner(Duration::from_secs(30));
    let e = engine(1, map_of(&[("chair", 0.0), ("sofa", 2.0)]));
    let first = r.submit("go to the sofa".into(), Ok(e.clone()), viewer());
    // Wait until the first is driving.
    let mut seen = Vec::new();
    let deadline = Instant::now() + Duration::from_secs(10);
    while goals.load(Ordering::SeqCst) == 0 && Instant::now() < deadline {
        seen.extend(r.take_statuses());
        std::thread::sleep(Duration::from_millis(2));
    }
    assert_eq!(goals.load(Ordering::SeqCst), 1, "the first command never drove: {seen:?}");
    let second = r.submit("go to the chair".into(), Ok(e), viewer());
    assert_eq!(second, first + 1);
    seen.extend(r.take_statuses());
    let canceled = seen.iter().position(|s| s.command_id == first && s.state == CommandStatus::CANCELED);
    let received = seen.iter().position(|s| s.command_id == second && s.state == CommandStatus::RECEIVED);
    assert!(canceled.is_some(), "first not cancelled: {seen:?}");
    if let (Some(c), Some(rcv)) = (canceled, received) {
        assert!(c < rcv, "CANCELED of the first after RECEIVED of the second: {seen:?}");
    }
    r.shutdown();
}

#[test]
fn commands_that_cannot_start_are_failed_and_undecodable_ones_rejected() {
    let (mut r, goals, _) = runner(Duration::from_millis(1));
    let no_map = r.submit("go to the sofa".into(), Err("no map yet".into()), viewer());
    let e = engine(1, map_of(&[("sofa", 2.0)]));
    let no_pose = r.submit("go to the sofa".into(), Ok(e), Err("robot pose unknown".into()));
    r.reject_unreadable("string without its terminator".into());
    let seen = r.take_statuses();
    assert_eq!(seen.len(), 3, "{seen:?}");
    assert_eq!(
        (seen[0].command_id, seen[0].state, seen[0].message.as_str()),
        (no_map, CommandStatus::FAILED, "no map yet")
    );
    assert_eq!((seen[1].command_id, seen[1].state), (no_pose, CommandStatus::FAILED));
    assert!(seen[1].message.contains("robot pose unknown"));
    assert_eq!((seen[2].command_id, seen[2].state), (no_pose + 1, CommandStatus::REJECTED));
    assert!(seen[2].message.contains("does not decode"), "{}", seen[2].message);
    assert_eq!(goals.load(Ordering::SeqCst), 0, "nothing may drive");
}

#[test]
fn an_object_missing_from_one_version_is_no_match_and_found_in_the_next() {
    let (mut r, _, instances) = runner(Duration::from_millis(1));
    let early = engine(1, map_of(&[("chair", 0.0)]));
    let id = r.submit("go to the sofa".into(), Ok(early), viewer());
    let mut seen = Vec::new();
    until_final(&mut r, id, &mut seen);
    let last = seen.last().expect("statuses");
    assert_ne!(last.state, CommandStatus::SUCCEEDED, "{seen:?}");
    assert!(last.message.contains("sofa"), "{}", last.message);
    let late = engine(2, map_of(&[("chair", 0.0), ("sofa", 3.0)]));
    let id = r.submit("go to the sofa".into(), Ok(late), viewer());
    let mut seen = Vec::new();
    until_final(&mut r, id, &mut seen);
    assert_eq!(seen.last().map(|s| s.state), Some(CommandStatus::SUCCEEDED), "{seen:?}");
    assert_eq!(*instances.lock().expect("lock"), vec![2]);
}
