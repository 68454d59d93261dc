//! `o3dsim ground`: resolve ReferIt3D-style utterances against scene object lists with the
//! llm_bridge parser, primitives and resolver, and report selection accuracy.
//!
//! ```text
//! o3dsim ground --scene scenes/scene0011_00.json --utterance "the chair closest to the door"
//! o3dsim ground --scenes ../shared/data/referit3d/scenes --csv ../shared/data/referit3d/sr3d_dev.csv --json
//! ```

use anyhow::{bail, Context, Result};
use llm_bridge::referit::{evaluate, load_cases, GroundingCase, SceneSource};
use llm_bridge::{load_scene, AmbiguityPolicy, Resolver, RuleParser};
use std::path::PathBuf;

/// How ties are handled.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PolicyArg {
    /// Always answer with the best candidate (the ReferIt3D protocol).
    BestGuess,
    /// Report "ambiguous" with the candidates, as the robot does.
    Ask,
}

/// Arguments of `o3dsim ground`.
#[derive(Debug, clap::Args)]
pub struct GroundArgs {
    /// Scene JSON (`{"scan_id", "objects": [...]}`) used for every utterance; with --csv it may
    /// also be a folder of `<scan_id>.json`.
    #[arg(long, required_unless_present = "scenes")]
    pub scene: Option<PathBuf>,
    /// Folder of `<scan_id>.json` scenes, picked per CSV row by its `scan_id`.
    #[arg(long, conflicts_with = "scene", requires = "csv")]
    pub scenes: Option<PathBuf>,
    /// One utterance to ground; it may start with "-" ("-3rd chair" is an utterance, not a flag).
    #[arg(long, conflicts_with = "csv", required_unless_present = "csv", allow_hyphen_values = true)]
    pub utterance: Option<String>,
    /// Sr3D/Nr3D-style CSV (columns utterance, and scan_id, target_id, stimulus_id,
    /// reference_type when present).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    /// Print the summary as JSON too (per-utterance lines are always JSON).
    #[arg(long)]
    pub json: bool,
    /// Tie handling.
    #[arg(long, value_enum, default_value_t = PolicyArg::BestGuess)]
    pub policy: PolicyArg,
    /// Also print each result's reason.
    #[arg(long)]
    pub verbose: bool,
}

/// Run `o3dsim ground`.
pub fn run(args: GroundArgs) -> Result<()> {
    let policy = match args.policy {
        PolicyArg::BestGuess => AmbiguityPolicy::BestGuess,
        PolicyArg::Ask => AmbiguityPolicy::Ask,
    };
    let resolver = Resolver::with_policy(policy);
    let parser = RuleParser::default();
    let scene_path = args.scenes.clone().or(args.scene.clone());
    let Some(scene_path) = scene_path else {
        bail!("give --scene FILE or --scenes DIR");
    };
    let source = if scene_path.is_dir() {
        if args.csv.is_none() {
            bail!("{} is a folder: a single --utterance needs one scene file", scene_path.display());
        }
        SceneSource::Dir(scene_path.clone())
    } else {
        let scene = load_scene(&scene_path).with_context(|| format!("loading scene {}", scene_path.display()))?;
        SceneSource::Single(scene)
    };
    let cases: Vec<GroundingCase> = match (&args.utterance, &args.csv) {
        (Some(u), _) => vec![GroundingCase {
            stimulus_id: "0".into(),
            scan_id: String::new(),
            target_id: None,
            utterance: u.clone(),
            groups: Vec::new(),
        }],
        (None, Some(csv)) => load_cases(csv).with_context(|| format!("reading {}", csv.display()))?,
        (None, None) => bail!("give --utterance TEXT or --csv FILE"),
    };
    let (results, summary) = evaluate(&cases, &source, &parser, &resolver);
    for r in &results {
        let mut line = serde_json::json!({
            "stimulus_id": r.stimulus_id,
            "predicted_id": r.predicted_id,
            "status": r.status,
        });
        if let Some(c) = r.correct {
            line["correct"] = c.into();
        }
        if args.verbose || args.utterance.is_some() {
            line["detail"] = r.detail.clone().into();
        }
        println!("{line}");
    }
    if summary.overall.1 > 0 {
        if args.json {
            let groups: serde_json::Map<String, serde_json::Value> = summary
                .groups
                .iter()
                .map(|(g, (c, t))| {
                    let acc = *c as f64 / (*t).max(1) as f64;
                    (g.clone(), serde_json::json!({"correct": c, "total": t, "accuracy": acc}))
                })
                .collect();
            println!(
                "{}",
                serde_json::json!({"summary": {
                    "correct": summary.overall.0,
                    "total": summary.overall.1,
                    "accuracy": summary.accuracy(),
                    "per_reference_type": groups,
                }})
            );
        } else {
            eprintln!("selection accuracy {:.3} ({}/{})", summary.accuracy(), summary.overall.0, summary.overall.1);
            for (g, (c, t)) in &summary.groups {
                eprintln!("  {g:<14} {:.3} ({c}/{t})", *c as f64 / (*t).max(1) as f64);
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    /// `o3dsim ground`'s arguments on their own.
    #[derive(Debug, clap::Parser)]
    struct Cli {
        #[command(flatten)]
        args: GroundArgs,
    }

    fn parse(argv: &[&str]) -> Result<GroundArgs, clap::Error> {
        Cli::try_parse_from(std::iter::once("ground").chain(argv.iter().copied())).map(|c| c.args)
    }

    #[test]
    fn utterance_starting_with_a_hyphen_is_an_utterance() {
        let a = parse(&["--scene", "s.json", "--utterance", "-3rd chair"]).unwrap();
        assert_eq!(a.utterance.as_deref(), Some("-3rd chair"));
        assert!(!a.json && !a.verbose);
        // Even one that looks exactly like a flag of this command.
        let a = parse(&["--scene", "s.json", "--utterance", "--json"]).unwrap();
        assert_eq!(a.utterance.as_deref(), Some("--json"));
        assert!(!a.json);
        let a = parse(&["--scene", "s.json", "--utterance=-the chair", "--verbose"]).unwrap();
        assert_eq!(a.utterance.as_deref(), Some("-the chair"));
        assert!(a.verbose);
    }

    #[test]
    fn other_arguments_still_parse_and_fail_as_before() {
        let a = parse(&["--scene", "s.json", "--utterance", "the chair", "--json"]).unwrap();
        assert_eq!((a.utterance.as_deref(), a.json), (Some("the chair"), true));
        // --utterance still needs a value, and an unknown flag is still an error.
        assert!(parse(&["--scene", "s.json", "--utterance"]).is_err());
        assert!(parse(&["--scene", "s.json", "--utterance", "x", "--bogus"]).is_err());
        assert!(parse(&["--scene", "s.json"]).is_err());
    }
}
