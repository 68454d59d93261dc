//! Issue 13: command text with NUL or other control characters is refused before any backend
//! or navigator sees it (`Failed { step: None }`, which the node publishes as REJECTED), both on
//! the rule parser and on the rules-then-LLM path, where it must not fall through to the LLM.

mod common;

use common::{living_room, viewer};
use llm_bridge::{
    run_command, CancelToken, ExecConfig, ExecError, GeometricGoalPlanner, NavError, NavGoal, NavOutcome, Navigator,
    Resolver, RuleParser, StatusEvent, StepContext,
};

/// Records the goals it is sent; every goal succeeds.
#[derive(Default)]
struct RecordingNav {
    goals: Vec<NavGoal>,
}

impl Navigator for RecordingNav {
    fn navigate(&mut self, goal: &NavGoal, _ctx: &StepContext) -> Result<NavOutcome, NavError> {
        self.goals.push(goal.clone());
        Ok(NavOutcome::Succeeded)
    }
}

fn run(text: &str) -> (Result<usize, ExecError>, Vec<StatusEvent>, usize) {
    let mut nav = RecordingNav::default();
    let mut events = Vec::new();
    let r = run_command(
        text,
        &RuleParser::default(),
        &living_room(),
        &viewer(),
        &Resolver::default(),
        &GeometricGoalPlanner::default(),
        &mut nav,
        &CancelToken::new(),
        &ExecConfig::default(),
        &mut |e| events.push(e.clone()),
    );
    (r.map(|r| r.steps_done), events, nav.goals.len())
}

#[test]
fn command_with_nul_is_rejected_and_nothing_moves() {
    // The control: the same command without the NUL runs.
    let (r, _, goals) = run("go to the sofa");
    assert_eq!((r.expect("runs"), goals), (1, 1));

    for text in ["go to the sofa\0", "go to the\0 sofa", "\u{1b}[2Jgo to the sofa", "go to the sofa\u{7f}"] {
        let (r, events, goals) = run(text);
        assert!(matches!(r, Err(ExecError::Parse(_))), "{text:?}: {r:?}");
        assert_eq!(goals, 0, "{text:?}: a goal was sent");
        match events.last() {
            Some(StatusEvent::Failed { step: None, reason }) => {
                assert!(reason.contains("control character"), "{text:?}: {reason}")
            }
            other => panic!("{text:?}: last event {other:?}"),
        }
        assert!(!events.iter().any(|e| matches!(e, StatusEvent::Parsed { .. })), "{text:?} was parsed");
    }
}

#[test]
fn rules_then_llm_does_not_send_control_characters_to_the_llm() {
    // No LLM is configured: reaching it would fail with a transport error, not the input error.
    let backend =
        llm_bridge::Backend { kind: llm_bridge::BackendKind::RulesThenLlm, rules: RuleParser::default(), llm: None };
    let e = llm_bridge::CommandParser::parse_command(&backend, "go to the sofa\0").unwrap_err();
    assert!(e.to_string().contains("control character U+0000"), "{e}");
}
