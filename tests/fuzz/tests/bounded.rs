//! The bounded fuzz run of the test suite (issue 13): 10^4 inputs per target, seeds first, in
//! the dev profile (opt-level 2). Fails on any crash (panic, failed invariant, allocation above
//! 1 GiB) and on a valid seed the target refuses; slow inputs are printed, not asserted (no
//! timing thresholds in tests: the documented long run enforces the 2 s limit).

const INPUTS_PER_TARGET: u64 = 10_000;
const SEED: u64 = 1;

fn fuzz(name: &str) {
    let mut cfg = o3dsim_fuzz::RunConfig::new(INPUTS_PER_TARGET, SEED);
    cfg.out_dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("o3dsim-fuzz");
    let report = o3dsim_fuzz::run(name, &cfg).unwrap_or_else(|e| panic!("{name}: {e}"));
    println!("{}", report.details());
    assert_eq!(report.inputs, INPUTS_PER_TARGET, "{name}: not every input ran");
    // Seeds and some mutated inputs accepted: mutations reach the code behind the format checks.
    assert!(report.accepted > report.seeds as u64, "{name}: no mutated input accepted: {}", report.summary());
    assert!(report.refused_seeds.is_empty(), "{name}: valid seeds refused: {:?}", report.refused_seeds);
    assert!(report.crash_count == 0, "{}", report.details());
}

/// Every input under `tests/fuzz/regressions/<target>/` (crashes found earlier) replays without
/// a crash.
#[test]
fn regressions() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("regressions");
    let mut replayed = 0;
    let mut failures = Vec::new();
    for target in o3dsim_fuzz::target_names() {
        let Ok(dir) = std::fs::read_dir(root.join(target)) else { continue };
        for entry in dir {
            let path = entry.expect("regressions folder entry").path();
            let input = std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            let (_, crash) = o3dsim_fuzz::replay(target, &input).unwrap_or_else(|e| panic!("{target}: {e}"));
            replayed += 1;
            if let Some(kind) = crash {
                failures.push(format!("{}: {}", path.display(), kind.signature()));
            }
        }
    }
    assert!(replayed > 0, "no regression input found under {}", root.display());
    assert!(failures.is_empty(), "regression inputs crash again:\n{}", failures.join("\n"));
}

#[test]
fn every_target_is_tested_here() {
    let tested =
        ["mcap", "map", "cdr", "image_compressed", "image_raw", "command", "llm_program", "launch_yaml", "params_yaml"];
    assert_eq!(o3dsim_fuzz::target_names(), tested, "a target was added: add a test for it below");
}

#[test]
fn mcap() {
    fuzz("mcap");
}

#[test]
fn map() {
    fuzz("map");
}

#[test]
fn cdr() {
    fuzz("cdr");
}

#[test]
fn image_compressed() {
    fuzz("image_compressed");
}

#[test]
fn image_raw() {
    fuzz("image_raw");
}

#[test]
fn command() {
    fuzz("command");
}

#[test]
fn llm_program() {
    fuzz("llm_program");
}

#[test]
fn launch_yaml() {
    fuzz("launch_yaml");
}

#[test]
fn params_yaml() {
    fuzz("params_yaml");
}
