//! Running a program: resolve each step's instances, ask a [`GoalPlanner`] for a pose, drive a
//! [`Navigator`] there; in order, stopping at the first failure, with cancellation, a per-step
//! timeout and status events. No ROS here: the node implements [`Navigator`] over Nav2.

use crate::backend::{CommandError, CommandParser};
use crate::program::{GoalKind, Program, Reference, Step};
use crate::resolve::{anchor_frame, InstanceResolver, ResolveError, SideConvention};
use crate::scene::{SceneObject, Viewpoint};
use serde::{Deserialize, Serialize};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};
use thiserror::Error;

/// A goal pose in the map frame: the goal planner's pose type (one 2D pose type for the
/// planner, the executor and the node).
pub use o3dsim_msgs::goal::Pose2D;

/// What a goal planner gets: the primitive, its resolved objects (one, or two for
/// `go_between`), and where the robot is.
#[derive(Debug, Clone)]
pub struct Target {
    /// The primitive.
    pub primitive: GoalKind,
    /// The resolved instances, in the step's argument order.
    pub objects: Vec<SceneObject>,
    /// The robot's pose when the step starts.
    pub viewer: Viewpoint,
}

/// Why no goal pose could be computed.
#[derive(Debug, Clone, PartialEq, Error, Serialize, Deserialize)]
pub enum GoalError {
    /// No free, reachable pose fits the primitive.
    #[error("no reachable goal: {0}")]
    Unreachable(String),
    /// The target does not have the objects the primitive needs.
    #[error("bad target: {0}")]
    BadTarget(String),
}

/// Turns a target into a goal pose; the real one (occupancy grid, region labels + A*) is in `goal_planner`.
pub trait GoalPlanner {
    /// The pose to drive to for `target`.
    fn goal_for(&self, target: &Target) -> Result<Pose2D, GoalError>;
}

/// Geometry-only goals, ignoring obstacles: a standoff from the box towards the robot, the
/// midpoint for `go_between`, an offset along the object's side or front.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GeometricGoalPlanner {
    /// Gap between the object's box and the goal for `go_to`.
    pub standoff_m: f64,
    /// Gap for `go_near`.
    pub near_m: f64,
    /// Gap beside / in front of the box for `go_left_of`, `go_right_of`, `go_in_front_of`.
    pub side_offset_m: f64,
    /// Reading of left/right for objects with a front (same as the resolver's).
    pub side_convention: SideConvention,
}

impl Default for GeometricGoalPlanner {
    fn default() -> Self {
        GeometricGoalPlanner {
            standoff_m: 0.5,
            near_m: 1.0,
            side_offset_m: 0.5,
            side_convention: SideConvention::ObserverFacingFront,
        }
    }
}

fn unit(v: [f64; 2]) -> Option<[f64; 2]> {
    let n = v[0].hypot(v[1]);
    (n > 1e-6 && n.is_finite()).then(|| [v[0] / n, v[1] / n])
}

fn facing(from: [f64; 2], to: [f64; 2]) -> f64 {
    (to[1] - from[1]).atan2(to[0] - from[0])
}

impl GeometricGoalPlanner {
    /// Pose `gap_m` beyond the box edge along `dir` from the centre, facing the object.
    fn offset_pose(o: &SceneObject, dir: [f64; 2], gap_m: f64) -> Pose2D {
        let s = o.size_m();
        let extent = dir[0].abs() * s[0] / 2.0 + dir[1].abs() * s[1] / 2.0;
        let c = [o.center[0], o.center[1]];
        let p = [c[0] + dir[0] * (extent + gap_m), c[1] + dir[1] * (extent + gap_m)];
        Pose2D { x_m: p[0], y_m: p[1], yaw_rad: facing(p, c) }
    }
}

impl GoalPlanner for GeometricGoalPlanner {
    fn goal_for(&self, target: &Target) -> Result<Pose2D, GoalError> {
        let v = target.viewer;
        let vp = [v.position[0], v.position[1]];
        let first = target.objects.first().ok_or_else(|| GoalError::BadTarget("no object".into()))?;
        let c = [first.center[0], first.center[1]];
        let toward_viewer = unit([vp[0] - c[0], vp[1] - c[1]]).unwrap_or_else(|| {
            let (s, co) = v.yaw_rad.sin_cos();
            [-co, -s]
        });
        Ok(match target.primitive {
            GoalKind::GoTo => Self::offset_pose(first, toward_viewer, self.standoff_m),
            GoalKind::GoNear => Self::offset_pose(first, toward_viewer, self.near_m),
            GoalKind::GoBetween => {
                let second =
                    target.objects.get(1).ok_or_else(|| GoalError::BadTarget("go_between needs two objects".into()))?;
                let c2 = [second.center[0], second.center[1]];
                let mid = [(c[0] + c2[0]) / 2.0, (c[1] + c2[1]) / 2.0];
                let yaw = match unit([mid[0] - vp[0], mid[1] - vp[1]]) {
                    Some(d) => d[1].atan2(d[0]),
                    None => facing(c, c2) + std::f64::consts::FRAC_PI_2,
                };
                Pose2D { x_m: mid[0], y_m: mid[1], yaw_rad: yaw }
            }
            GoalKind::GoLeftOf | GoalKind::GoRightOf | GoalKind::GoInFrontOf | GoalKind::GoBehind => {
                let (front, left) = anchor_frame(first, &v, self.side_convention);
                let dir = match target.primitive {
                    GoalKind::GoLeftOf => left,
                    GoalKind::GoRightOf => [-left[0], -left[1]],
                    GoalKind::GoBehind => [-front[0], -front[1]],
                    _ => front,
                };
                Self::offset_pose(first, dir, self.side_offset_m)
            }
            GoalKind::Face => Pose2D { x_m: vp[0], y_m: vp[1], yaw_rad: facing(vp, c) },
        })
    }
}

/// A shared cancel flag; clone it into the thread that may cancel.
#[derive(Debug, Clone, Default)]
pub struct CancelToken(Arc<AtomicBool>);

impl CancelToken {
    /// A token not yet cancelled.
    pub fn new() -> Self {
        CancelToken::default()
    }
    /// Ask the running program to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::SeqCst);
    }
    /// True once [`CancelToken::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::SeqCst)
    }
    /// The underlying flag, for code that wants an `Arc<AtomicBool>`.
    pub fn flag(&self) -> Arc<AtomicBool> {
        self.0.clone()
    }
}

/// What a navigator is given with each goal: poll [`StepContext::should_stop`] while driving.
#[derive(Debug, Clone)]
pub struct StepContext {
    /// Cancellation of the whole program.
    pub cancel: CancelToken,
    /// When this step times out.
    pub deadline: Instant,
}

impl StepContext {
    /// True when cancelled or past the deadline: stop driving and return.
    pub fn should_stop(&self) -> bool {
        self.cancel.is_cancelled() || Instant::now() >= self.deadline
    }
    /// Time left before the deadline.
    pub fn remaining(&self) -> Duration {
        self.deadline.saturating_duration_since(Instant::now())
    }
}

/// One goal for the navigator.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NavGoal {
    /// Where to go (map frame).
    pub pose: Pose2D,
    /// 1-based step number.
    pub step: usize,
    /// The primitive it comes from.
    pub primitive: GoalKind,
    /// The instances it is about.
    pub instance_ids: Vec<u32>,
}

/// How a navigation attempt ended.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum NavOutcome {
    /// Reached the goal.
    Succeeded,
    /// The navigation stack gave up (blocked, no path...).
    Aborted {
        /// Its reason.
        reason: String,
    },
    /// Stopped because [`StepContext::should_stop`] turned true.
    Canceled,
}

/// The navigation stack could not be used at all.
#[derive(Debug, Clone, PartialEq, Error, Serialize, Deserialize)]
#[error("navigator error: {0}")]
pub struct NavError(pub String);

/// Drives the robot; the node implements it with Nav2's `navigate_to_pose`.
pub trait Navigator {
    /// Drive to `goal`, returning early when `ctx.should_stop()`.
    fn navigate(&mut self, goal: &NavGoal, ctx: &StepContext) -> Result<NavOutcome, NavError>;
}

/// Execution settings; from `params/llm_bridge.yaml`.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ExecConfig {
    /// Longest one step may drive, seconds.
    pub step_timeout_s: f64,
    /// After a step, use its goal as the viewer pose for the next (egocentric words follow the
    /// robot); else keep the initial pose.
    pub update_viewer: bool,
}

impl Default for ExecConfig {
    fn default() -> Self {
        ExecConfig { step_timeout_s: 120.0, update_viewer: true }
    }
}

/// Progress of a command, for the status topic (JSON `{"status":"executing",...}`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "status", rename_all = "snake_case")]
pub enum StatusEvent {
    /// A command arrived.
    Received {
        /// Its text.
        text: String,
    },
    /// It became this program.
    Parsed {
        /// The program.
        program: Program,
    },
    /// Step `step` of `of` starts.
    Executing {
        /// 1-based.
        step: usize,
        /// Step count.
        of: usize,
        /// The primitive.
        op: GoalKind,
        /// (id, label) of each resolved instance.
        instances: Vec<(u32, String)>,
        /// Why each instance was chosen.
        why: Vec<String>,
        /// Where the robot is sent.
        goal: Pose2D,
    },
    /// Step `step` reached its goal.
    StepSucceeded {
        /// 1-based.
        step: usize,
        /// Step count.
        of: usize,
    },
    /// All steps done.
    Succeeded {
        /// Step count.
        steps: usize,
    },
    /// Stopped with an error.
    Failed {
        /// The failing step (1-based), `None` before any step (parsing).
        step: Option<usize>,
        /// Human-readable reason.
        reason: String,
    },
    /// A reference is ambiguous: the user must pick.
    NeedsClarification {
        /// 1-based step.
        step: usize,
        /// "which chair? candidates: ..."
        question: String,
        /// (id, "label at (x, y)") per candidate.
        candidates: Vec<(u32, String)>,
    },
    /// Cancelled by the user.
    Canceled {
        /// The step running then (1-based).
        step: usize,
    },
}

/// How far a program got.
#[derive(Debug, Clone, PartialEq)]
pub struct ExecReport {
    /// Steps completed.
    pub steps_done: usize,
    /// The viewer pose after the last step.
    pub final_viewer: Viewpoint,
}

/// Why a command stopped.
#[derive(Debug, Error)]
pub enum ExecError {
    /// No program came out of the text.
    #[error("{0}")]
    Parse(#[from] CommandError),
    /// A reference did not resolve to one instance.
    #[error("step {step}: {source}")]
    Resolve {
        /// 1-based step.
        step: usize,
        /// Why.
        source: ResolveError,
    },
    /// No goal pose.
    #[error("step {step}: {source}")]
    Goal {
        /// 1-based step.
        step: usize,
        /// Why.
        source: GoalError,
    },
    /// The navigator failed or aborted.
    #[error("step {step}: navigation failed: {reason}")]
    Navigation {
        /// 1-based step.
        step: usize,
        /// Why.
        reason: String,
    },
    /// The step ran past its timeout.
    #[error("step {step}: timed out after {timeout_s} s")]
    TimedOut {
        /// 1-based step.
        step: usize,
        /// The limit.
        timeout_s: f64,
    },
    /// Cancelled.
    #[error("step {step}: cancelled")]
    Canceled {
        /// 1-based step.
        step: usize,
    },
}

fn references_deep<'a>(r: &'a Reference, out: &mut Vec<&'a Reference>) {
    out.push(r);
    for rel in &r.relations {
        for a in rel.anchors() {
            references_deep(a, out);
        }
    }
}

/// Run `program` step by step; `on_event` gets every status change. Before moving, every
/// description of every step must match something in `objects`, so a command whose later step
/// names an absent object is refused up front.
#[allow(clippy::too_many_arguments)]
pub fn execute(
    program: &Program,
    objects: &[SceneObject],
    viewer: &Viewpoint,
    resolver: &dyn InstanceResolver,
    planner: &dyn GoalPlanner,
    navigator: &mut dyn Navigator,
    cancel: &CancelToken,
    config: &ExecConfig,
    on_event: &mut dyn FnMut(&StatusEvent),
) -> Result<ExecReport, ExecError> {
    let n = program.len();
    let fail = |on_event: &mut dyn FnMut(&StatusEvent), e: ExecError, step: usize| {
        match &e {
            ExecError::Resolve { source, .. } if source.needs_clarification() => {
                on_event(&StatusEvent::NeedsClarification {
                    step,
                    question: source.to_string(),
                    candidates: source.candidates().to_vec(),
                })
            }
            ExecError::Canceled { .. } => on_event(&StatusEvent::Canceled { step }),
            _ => on_event(&StatusEvent::Failed { step: Some(step), reason: e.to_string() }),
        }
        tracing::warn!(step, error = %e, "command stopped");
        Err(e)
    };
    // Pre-flight: absent objects anywhere stop the command before it moves.
    for (i, step) in program.iter().enumerate() {
        let mut refs = Vec::new();
        for r in step.references() {
            references_deep(r, &mut refs);
        }
        if let Some(missing) = refs.iter().find(|r| !resolver.has_match(&r.description, objects)) {
            let e = ExecError::Resolve {
                step: i + 1,
                source: ResolveError::NoMatch { description: missing.description.clone() },
            };
            return fail(on_event, e, i + 1);
        }
    }
    let timeout = Duration::from_secs_f64(config.step_timeout_s.clamp(0.001, 86_400.0));
    let mut viewer = *viewer;
    for (i, step) in program.iter().enumerate() {
        let k = i + 1;
        if cancel.is_cancelled() {
            return fail(on_event, ExecError::Canceled { step: k }, k);
        }
        let mut resolved = Vec::new();
        let mut why = Vec::new();
        for r in step.references() {
            match resolver.resolve(r, objects, &viewer) {
                Ok(res) => {
                    let Some(o) = objects.iter().find(|o| o.id == res.id) else {
                        let e = ExecError::Resolve {
                            step: k,
                            source: ResolveError::NoMatch { description: r.description.clone() },
                        };
                        return fail(on_event, e, k);
                    };
                    resolved.push(o.clone());
                    why.push(res.why);
                }
                Err(source) => return fail(on_event, ExecError::Resolve { step: k, source }, k),
            }
        }
        // "between the chair and the chair" with one chair: one place, not two.
        let refs = step.references();
        for (x, a) in resolved.iter().enumerate() {
            if let Some(y) = resolved.iter().skip(x + 1).position(|b| b.id == a.id) {
                let source = ResolveError::SameInstanceTwice {
                    first: refs[x].description.clone(),
                    second: refs[x + 1 + y].description.clone(),
                    id: a.id,
                    label: a.label.clone(),
                };
                return fail(on_event, ExecError::Resolve { step: k, source }, k);
            }
        }
        let target = Target { primitive: step.kind(), objects: resolved, viewer };
        let pose = match planner.goal_for(&target) {
            Ok(p) => p,
            Err(source) => return fail(on_event, ExecError::Goal { step: k, source }, k),
        };
        let goal = NavGoal {
            pose,
            step: k,
            primitive: step.kind(),
            instance_ids: target.objects.iter().map(|o| o.id).collect(),
        };
        on_event(&StatusEvent::Executing {
            step: k,
            of: n,
            op: step.kind(),
            instances: target.objects.iter().map(|o| (o.id, o.label.clone())).collect(),
            why,
            goal: pose,
        });
        // Per step: debug (the eval runs ~45 of them; the status topic and `o3dsim command` report each).
        tracing::debug!(step = k, of = n, ?goal, "executing");
        let ctx = StepContext { cancel: cancel.clone(), deadline: Instant::now() + timeout };
        let outcome = navigator.navigate(&goal, &ctx);
        if cancel.is_cancelled() {
            return fail(on_event, ExecError::Canceled { step: k }, k);
        }
        match outcome {
            Ok(NavOutcome::Succeeded) if Instant::now() <= ctx.deadline => {}
            Ok(NavOutcome::Succeeded) | Ok(NavOutcome::Canceled) => {
                let e = ExecError::TimedOut { step: k, timeout_s: config.step_timeout_s };
                return fail(on_event, e, k);
            }
            Ok(NavOutcome::Aborted { reason }) => return fail(on_event, ExecError::Navigation { step: k, reason }, k),
            Err(NavError(reason)) => return fail(on_event, ExecError::Navigation { step: k, reason }, k),
        }
        on_event(&StatusEvent::StepSucceeded { step: k, of: n });
        if config.update_viewer {
            viewer = Viewpoint { position: [pose.x_m, pose.y_m, viewer.position[2]], yaw_rad: pose.yaw_rad };
        }
    }
    on_event(&StatusEvent::Succeeded { steps: n });
    Ok(ExecReport { steps_done: n, final_viewer: viewer })
}

/// Parse `text` with `parser` and execute it, emitting `received`, `parsed` (or `failed`), then
/// the events of [`execute`]. What the node calls per command.
#[allow(clippy::too_many_arguments)]
pub fn run_command(
    text: &str,
    parser: &dyn CommandParser,
    objects: &[SceneObject],
    viewer: &Viewpoint,
    resolver: &dyn InstanceResolver,
    planner: &dyn GoalPlanner,
    navigator: &mut dyn Navigator,
    cancel: &CancelToken,
    config: &ExecConfig,
    on_event: &mut dyn FnMut(&StatusEvent),
) -> Result<ExecReport, ExecError> {
    let shown: String = text.chars().take(1000).collect();
    on_event(&StatusEvent::Received { text: shown });
    let program = match parser.parse_command_in(text, objects) {
        Ok(p) => p,
        Err(e) => {
            on_event(&StatusEvent::Failed { step: None, reason: e.to_string() });
            return Err(ExecError::Parse(e));
        }
    };
    on_event(&StatusEvent::Parsed { program: program.clone() });
    execute(&program, objects, viewer, resolver, planner, navigator, cancel, config, on_event)
}

/// Convenience for tests and the CLI: the step kinds of a program.
pub fn step_kinds(program: &[Step]) -> Vec<GoalKind> {
    program.iter().map(Step::kind).collect()
}
