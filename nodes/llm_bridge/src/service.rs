//! The llm_bridge node's command service without ROS: one [`CommandEngine`] per served map
//! version, commands run one at a time on a worker thread (a newer command cancels the running
//! one; a command finishes on the engine it started with), and every executor event turned into
//! an `o3dsim_msgs/CommandStatus` for the node to publish.

use std::sync::mpsc::{self, Receiver, Sender};
use std::sync::Arc;
use std::thread::JoinHandle;

use o3dsim_msgs::map::Map;
use o3dsim_msgs::{CommandStatus, Header};
use tracing::{error, info, warn};

use crate::executor::{run_command, CancelToken, ExecConfig, GeometricGoalPlanner, Navigator, StatusEvent};
use crate::map_goals::GridGoals;
use crate::resolve::Resolver;
use crate::scene::{SceneObject, Viewpoint};
use crate::Backend;

/// Where the bridge's goals come from (`goal_source`).
pub enum GoalSource {
    /// goal_planner's occupancy-grid planner over the map.
    Grid(goal_planner::GoalPlanner),
    /// The obstacle-blind geometric planner.
    Geometric,
}

/// Everything a command needs that does not change during it: one per served map version.
pub struct CommandEngine {
    /// The served map's version.
    pub version: u64,
    /// Command parser (rules / LLM), shared by every version.
    backend: Arc<Backend>,
    /// Instance resolver over this map.
    resolver: Resolver,
    /// The map (instance footprints for the planner).
    map: Arc<Map>,
    /// The goals' source.
    goals: GoalSource,
    /// The fallback planner (and the planner of `GoalSource::Geometric`).
    geometric: GeometricGoalPlanner,
    /// The map's instances as the parser and resolver see them.
    objects: Vec<SceneObject>,
    /// Step timeout etc.
    exec: ExecConfig,
}

impl CommandEngine {
    /// The engine of map `version`; instances with non-finite boxes are left out (logged).
    pub fn new(
        version: u64,
        map: Arc<Map>,
        backend: Arc<Backend>,
        resolver: Resolver,
        goals: GoalSource,
        geometric: GeometricGoalPlanner,
        exec: ExecConfig,
    ) -> CommandEngine {
        let (objects, skipped) = crate::scene_objects(&map);
        if skipped > 0 {
            warn!(skipped, "instances with non-finite boxes left out");
        }
        CommandEngine { version, backend, resolver, map, goals, geometric, objects, exec }
    }

    /// The map's instances.
    pub fn objects(&self) -> &[SceneObject] {
        &self.objects
    }
}

/// Builds one `CommandStatus` per executor event of one command, remembering its program and
/// step count for the later events.
pub struct StatusBuilder {
    /// Command number.
    command_id: u64,
    /// Command text.
    command: String,
    /// Program JSON, once parsed.
    program: String,
    /// Steps, once parsed.
    num_steps: u32,
    /// Frame of the goals (REP 105 `map`).
    map_frame: String,
}

impl StatusBuilder {
    /// The builder of command `command_id` (`command` is its text).
    pub fn new(command_id: u64, command: &str, map_frame: &str) -> StatusBuilder {
        StatusBuilder {
            command_id,
            command: command.to_string(),
            program: String::new(),
            num_steps: 0,
            map_frame: map_frame.to_string(),
        }
    }

    /// A status of this command in `state` with `message` (and nothing else known).
    pub fn plain(&self, state: u8, message: String, stamp_ns: i64) -> CommandStatus {
        CommandStatus {
            header: Header::new(stamp_ns, self.map_frame.clone()),
            command_id: self.command_id,
            command: self.command.clone(),
            state,
            instance_id: -1,
            num_steps: self.num_steps,
            message,
            program: self.program.clone(),
            ..CommandStatus::default()
        }
    }

    /// The status message of one event, stamped `stamp_ns`.
    pub fn build(&mut self, ev: &StatusEvent, stamp_ns: i64) -> CommandStatus {
        if let StatusEvent::Parsed { program } = ev {
            self.program = serde_json::to_string(program).unwrap_or_default();
            self.num_steps = program.len() as u32;
        }
        let mut s = self.plain(CommandStatus::RECEIVED, String::new(), stamp_ns);
        match ev {
            StatusEvent::Received { .. } => s.message = "command received".into(),
            StatusEvent::Parsed { program } => {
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
                s.goal = goal.to_pose_stamped(stamp_ns, &self.map_frame);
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
        s
    }
}

/// A command being executed on its worker thread.
struct Running<N> {
    /// Its cancel flag.
    cancel: CancelToken,
    /// The worker; gives the navigator back.
    handle: JoinHandle<N>,
}

/// The clock that stamps statuses (wall time, or the node's `/clock` under `use_sim_time`).
pub type StampClock = Arc<dyn Fn() -> i64 + Send + Sync>;

/// Runs commands one at a time with navigator `N`, a newer one cancelling the one in flight,
/// and hands out their statuses in order.
pub struct CommandRunner<N: Navigator + Send + 'static> {
    /// The navigator while no command holds it.
    navigator: Option<N>,
    /// The command in flight.
    running: Option<Running<N>>,
    /// Status sender cloned into each worker.
    tx: Sender<CommandStatus>,
    /// Statuses not yet taken.
    rx: Receiver<CommandStatus>,
    /// Next command number (from 1).
    next_id: u64,
    /// Frame of goals and statuses.
    map_frame: String,
    /// Stamps.
    clock: StampClock,
}

impl<N: Navigator + Send + 'static> CommandRunner<N> {
    /// A runner driving `navigator`; statuses in `map_frame`, stamped by `clock`.
    pub fn new(navigator: N, map_frame: &str, clock: StampClock) -> Self {
        let (tx, rx) = mpsc::channel();
        CommandRunner {
            navigator: Some(navigator),
            running: None,
            tx,
            rx,
            next_id: 1,
            map_frame: map_frame.into(),
            clock,
        }
    }

    /// Takes the next command number (also for commands answered without running).
    fn take_id(&mut self) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        id
    }

    /// Cancels the command in flight (if any) and takes the navigator back.
    fn stop_running(&mut self) {
        if let Some(r) = self.running.take() {
            r.cancel.cancel();
            match r.handle.join() {
                Ok(n) => self.navigator = Some(n),
                Err(_) => error!("command worker panicked; the navigator is lost"),
            }
        }
    }

    /// Starts command `text` on `engine` seen from `viewer` (`Err`: why it cannot start, e.g.
    /// no map or no robot pose, answered as FAILED), cancelling the one in flight first.
    /// Returns the command's number.
    pub fn submit(
        &mut self,
        text: String,
        engine: Result<Arc<CommandEngine>, String>,
        viewer: Result<Viewpoint, String>,
    ) -> u64 {
        let command_id = self.take_id();
        info!(command_id, text = %text, "command");
        self.stop_running();
        let sb = StatusBuilder::new(command_id, &text, &self.map_frame);
        let (engine, viewer) = match (engine, viewer) {
            (Ok(e), Ok(v)) => (e, v),
            (Err(why), _) | (_, Err(why)) => {
                warn!(command_id, "{why}");
                let _ = self.tx.send(sb.plain(CommandStatus::FAILED, why, (self.clock)()));
                return command_id;
            }
        };
        let Some(mut navigator) = self.navigator.take() else {
            let why = "no navigator (lost to a panic); command ignored".to_string();
            error!(command_id, "{why}");
            let _ = self.tx.send(sb.plain(CommandStatus::FAILED, why, (self.clock)()));
            return command_id;
        };
        let cancel = CancelToken::new();
        let (tx, c, clock) = (self.tx.clone(), cancel.clone(), self.clock.clone());
        let spawned = std::thread::Builder::new().name(format!("command-{command_id}")).spawn(move || {
            let mut sb = sb;
            let planner = match &engine.goals {
                GoalSource::Grid(p) => Some(p),
                GoalSource::Geometric => None,
            };
            let goals = GridGoals { planner, map: &engine.map, geometric: engine.geometric.clone() };
            let r = run_command(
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
                    let _ = tx.send(sb.build(ev, clock()));
                },
            );
            match r {
                Ok(rep) => info!(command_id, steps = rep.steps_done, "command succeeded"),
                Err(e) => info!(command_id, "command ended: {e}"),
            }
            navigator
        });
        match spawned {
            Ok(handle) => self.running = Some(Running { cancel, handle }),
            Err(e) => error!("cannot start the command thread: {e}"),
        }
        command_id
    }

    /// Answers a command message that does not decode: REJECTED with the reason.
    pub fn reject_unreadable(&mut self, why: String) {
        let command_id = self.take_id();
        warn!(command_id, "command unreadable: {why}");
        let sb = StatusBuilder::new(command_id, "", &self.map_frame);
        let _ = self.tx.send(sb.plain(
            CommandStatus::REJECTED,
            format!("command message does not decode: {why}"),
            (self.clock)(),
        ));
    }

    /// The statuses produced since the last call, in order; joins a finished worker.
    pub fn take_statuses(&mut self) -> Vec<CommandStatus> {
        if self.running.as_ref().is_some_and(|r| r.handle.is_finished()) {
            self.stop_running();
        }
        self.rx.try_iter().collect()
    }

    /// Cancels the command in flight and returns the statuses left (for shutdown).
    pub fn shutdown(&mut self) -> Vec<CommandStatus> {
        self.stop_running();
        self.rx.try_iter().collect()
    }
}

/// The instance resolver of `map` under the bridge's parameters ([`grounding::resolver_for`]).
#[cfg(feature = "models")]
pub fn resolver_for(
    map: &Map,
    params: &crate::BridgeParams,
    query_space: &str,
    models: &mut clip_query::models::TextModels,
) -> Result<Resolver, String> {
    grounding::resolver_for(map, &params.matcher, &params.resolver, query_space, models)
}
