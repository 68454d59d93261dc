//! One resolver: the same words name the same instance in `o3dsim goal` (the CLI process), the
//! goal_planner node's phrase requests (`goal_planner::MapGoals`) and the llm_bridge's
//! commands ("go to <phrase>" through the bridge's backend, resolver and executor), on a map
//! built by `o3dsim map synth`. Phrases no instance matches fail in all three.

use std::path::Path;
use std::process::Command;

use goal_planner::{GoalPlanner, GoalPlannerNodeParams, Grid, MapGoals, Pose2D};
use llm_bridge::{
    BridgeParams, CancelToken, GeometricGoalPlanner, NavError, NavGoal, NavOutcome, Navigator, StepContext, Viewpoint,
};
use o3dsim_msgs::map::Map;

const O3DSIM: &str = env!("CARGO_BIN_EXE_o3dsim");

/// Records the instances of every goal and reaches each at once.
#[derive(Default)]
struct Recorder(Vec<u32>);

impl Navigator for Recorder {
    fn navigate(&mut self, goal: &NavGoal, _: &StepContext) -> Result<NavOutcome, NavError> {
        self.0.extend(&goal.instance_ids);
        Ok(NavOutcome::Succeeded)
    }
}

/// `o3dsim goal`'s instance for `phrase` from `start` (`Err`: its error text).
fn cli_instance(map: &Path, phrase: &str, start: Pose2D) -> Result<u32, String> {
    let out = Command::new(O3DSIM)
        .args(["goal", &map.display().to_string(), phrase, "--json", "--start"])
        .arg(format!("{},{},{}", start.x_m, start.y_m, start.yaw_rad))
        .output()
        .expect("run o3dsim goal");
    let json: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("o3dsim goal {phrase:?}: no JSON ({e}): {}", String::from_utf8_lossy(&out.stderr)));
    match json["plan"]["instance_ids"][0].as_u64() {
        Some(id) => Ok(id as u32),
        None => Err(json["error"].as_str().unwrap_or_default().to_string()),
    }
}

/// The llm_bridge node's instance for the command "go to `phrase`".
fn bridge_instance(map: &Map, phrase: &str, start: Pose2D) -> Result<u32, String> {
    let params = BridgeParams::default();
    let backend = params.backend().expect("rules backend");
    let mut models = clip_query::models::TextModels::new("", "");
    let resolver = llm_bridge::resolver_for(map, &params, "auto", &mut models).expect("resolver");
    let (objects, _) = llm_bridge::scene_objects(map);
    let mut nav = Recorder::default();
    let result = llm_bridge::run_command(
        &format!("go to {phrase}"),
        &backend,
        &objects,
        &Viewpoint::at_floor(start),
        &resolver,
        &GeometricGoalPlanner::default(),
        &mut nav,
        &CancelToken::new(),
        &params.exec,
        &mut |_| {},
    );
    match result {
        Ok(_) => nav.0.first().copied().ok_or_else(|| "no goal".to_string()),
        Err(e) => Err(e.to_string()),
    }
}

#[test]
fn goal_cli_goal_planner_and_bridge_pick_the_same_instance() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("room.o3dsim");
    let status = Command::new(O3DSIM)
        .args(["map", "synth", "-o", &path.display().to_string(), "--frames", "24", "--width", "320"])
        .status()
        .expect("run o3dsim map synth");
    assert!(status.success(), "map synth failed");
    let map = Map::load(&path).expect("map");
    let labels: Vec<&str> = map.instances.iter().map(|i| i.label.as_str()).collect();
    assert!(labels.iter().filter(|l| **l == "chair").count() >= 2, "two chairs expected: {labels:?}");

    let gp = GoalPlannerNodeParams::default();
    let planner = GoalPlanner::new(Grid::from_map(&map, &gp.grid).expect("grid"), gp.planner.clone()).expect("planner");
    let mut models = clip_query::models::TextModels::new("", "");
    let resolver = grounding::resolver_for(
        &map,
        &grounding::LabelMatcher::default(),
        &grounding::ResolverConfig::default(),
        "auto",
        &mut models,
    )
    .expect("resolver");
    let goals = MapGoals::new(map.clone(), planner, grounding::PhraseGrounder::new(resolver));

    // From the room's centre looking along +x (the tv wall): the chairs are ahead, left and right.
    let start = Pose2D::new(0.0, 0.0, 0.0);
    let phrases = [
        "the sofa",
        "the tv",
        "the leftmost chair",
        "the chair on the right",
        "the second chair from the left",
        "the chair closest to the lamp",
        "the plant next to the sofa",
        "the cabinet",
        "the bed",
        "the unicorn",
        "the third chair from the left",
    ];
    let mut resolved = 0;
    for phrase in phrases {
        let planner_pick = goals.ground(phrase, start);
        let bridge_pick = bridge_instance(&map, phrase, start);
        let cli_pick = cli_instance(&path, phrase, start);
        assert_eq!(
            planner_pick.is_ok(),
            bridge_pick.is_ok(),
            "{phrase:?}: goal_planner {planner_pick:?} vs bridge {bridge_pick:?}"
        );
        assert_eq!(
            planner_pick.is_ok(),
            cli_pick.is_ok(),
            "{phrase:?}: goal_planner {planner_pick:?} vs cli {cli_pick:?}"
        );
        if let (Ok(a), Ok(b), Ok(c)) = (&planner_pick, &bridge_pick, &cli_pick) {
            assert_eq!((a, a), (b, c), "{phrase:?}: goal_planner, bridge, cli");
            resolved += 1;
        }
    }
    assert!(goals.ground("the unicorn", start).unwrap_err().contains("unicorn"));
    assert!(goals.ground("the third chair from the left", start).is_err(), "two chairs: no third");
    assert!(resolved >= 8, "{resolved} of {} phrases resolved", phrases.len());
}
