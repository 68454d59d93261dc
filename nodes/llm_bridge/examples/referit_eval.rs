//! Sr3D / Nr3D selection accuracy per reference type on `../shared/data/referit3d`.
//!
//! `cargo run --release -p llm_bridge --example referit_eval -- [DATA_DIR] [--policy ask|best_guess] [--failures]`
//!
//! `--failures` prints the failures of the tuned rows only; of the held-back rows
//! ([`llm_bridge::referit::is_held_back`]) only the aggregate is printed.

use llm_bridge::referit::{evaluate, is_held_back, load_cases, split_accuracy, SceneSource};
use llm_bridge::resolve::DistanceMeasure;
use llm_bridge::{AmbiguityPolicy, LabelMatcher, Resolver, ResolverConfig, RuleParser, SideConvention};
use std::path::PathBuf;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dir = args
        .iter()
        .find(|a| !a.starts_with("--") && *a != "ask" && *a != "best_guess")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/data/referit3d")));
    let policy = if args.iter().any(|a| a == "ask") { AmbiguityPolicy::Ask } else { AmbiguityPolicy::BestGuess };
    let show_failures = args.iter().any(|a| a == "--failures");
    let parser = RuleParser::default();
    // Tuning knobs (defaults = ResolverConfig::default()), for measuring alternatives.
    let env = |k: &str| std::env::var(k).ok();
    let mut config = ResolverConfig { policy, ..ResolverConfig::default() };
    if let Some(deg) = env("LLMB_SECTOR_DEG").and_then(|v| v.parse::<f64>().ok()) {
        config.side_sector_half_angle_rad = deg.to_radians();
    }
    if env("LLMB_DIST").as_deref() == Some("box") {
        config.distance = DistanceMeasure::Box;
    }
    if env("LLMB_DIST").as_deref() == Some("center") {
        config.distance = DistanceMeasure::Center;
    }
    if env("LLMB_SIDE").as_deref() == Some("intrinsic") {
        config.side_convention = SideConvention::AnchorIntrinsic;
    }
    if env("LLMB_STRICT_VERTICAL").is_some() {
        config.loose_vertical = false;
    }
    let mut matcher = LabelMatcher::default();
    if let Some(p) = env("LLMB_VARIANT").and_then(|v| v.parse::<f32>().ok()) {
        matcher.variant_penalty = p;
    }
    let resolver = Resolver::new(Box::new(matcher), config);
    for name in ["sr3d_dev.csv", "nr3d_dev.csv"] {
        let cases = match load_cases(&dir.join(name)) {
            Ok(c) => c,
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(1);
            }
        };
        let t0 = std::time::Instant::now();
        let (results, summary) = evaluate(&cases, &SceneSource::Dir(dir.join("scenes")), &parser, &resolver);
        let dt = t0.elapsed();
        println!(
            "{name}: accuracy {:.3} ({}/{}) in {:.1} ms",
            summary.accuracy(),
            summary.overall.0,
            summary.overall.1,
            dt.as_secs_f64() * 1e3
        );
        for (g, (c, t)) in &summary.groups {
            println!("  {g:<14} {:.3} ({c}/{t})", *c as f64 / (*t).max(1) as f64);
        }
        let ((tc, tt), (hc, ht)) = split_accuracy(&results);
        println!(
            "  tuned rows     {:.3} ({tc}/{tt}); held back {:.3} ({hc}/{ht})",
            tc as f64 / tt.max(1) as f64,
            hc as f64 / ht.max(1) as f64
        );
        if show_failures {
            // Only the tuned rows: the held-back rows are never shown (see `is_held_back`).
            for (row, (case, r)) in cases.iter().zip(&results).enumerate() {
                if r.correct == Some(false) && !is_held_back(row) {
                    println!(
                        "  FAIL [{}] {} | target {:?} got {:?} {:?}: {}",
                        case.groups.join(","),
                        case.utterance,
                        case.target_id,
                        r.predicted_id,
                        r.status,
                        r.detail
                    );
                }
            }
        }
    }
}
