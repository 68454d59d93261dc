//! Latency of the rule parser (and parse + resolve) on typical commands.
//!
//! `cargo run --release -p llm_bridge --example parse_bench`

use llm_bridge::{InstanceResolver, Reference, Resolver, RuleParser, SceneObject, Step, Viewpoint};
use std::time::Instant;

const COMMANDS: &[&str] = &[
    "go to the sofa",
    "go to the second chair from the left",
    "go to the rightmost table",
    "go to the chair closest to the door",
    "go to the lamp between the sofa and the tv",
    "facing the front of the cabinet, select the table that is on the left of it",
    "go to the sofa, then to the fridge and then face the tv",
    "find the keyboard that is on top of the desk",
];

fn object(id: u32, label: &str, x: f64, y: f64) -> SceneObject {
    SceneObject {
        id,
        label: label.into(),
        center: [x, y, 0.4],
        aabb_min: [x - 0.3, y - 0.3, 0.0],
        aabb_max: [x + 0.3, y + 0.3, 0.8],
        front_point: None,
        yaw_rad: None,
    }
}

fn main() {
    let parser = RuleParser::default();
    let n = 20_000;
    let mut times_us = Vec::with_capacity(n);
    let t0 = Instant::now();
    for i in 0..n {
        let c = COMMANDS[i % COMMANDS.len()];
        let t = Instant::now();
        let p = parser.parse(c);
        times_us.push(t.elapsed().as_secs_f64() * 1e6);
        std::hint::black_box(p.ok());
    }
    let mean_us = t0.elapsed().as_secs_f64() * 1e6 / n as f64;
    times_us.sort_by(|a, b| a.total_cmp(b));
    let pct = |q: f64| times_us[((n as f64 - 1.0) * q) as usize];
    println!(
        "rule parser: mean {mean_us:.1} us, p50 {:.1} us, p99 {:.1} us, max {:.1} us over {n} parses",
        pct(0.5),
        pct(0.99),
        pct(1.0)
    );
    for c in COMMANDS {
        let t = Instant::now();
        for _ in 0..1000 {
            std::hint::black_box(parser.parse(c).ok());
        }
        println!("  {:>7.1} us  {c}", t.elapsed().as_secs_f64() * 1e3); // 1000 runs: ms total = us each
    }
    let mut objects = Vec::new();
    let labels = ["chair", "table", "sofa", "tv", "door", "lamp", "fridge", "cabinet"];
    for i in 0..200u32 {
        objects.push(object(i, labels[i as usize % labels.len()], (i % 20) as f64 * 0.7, (i / 20) as f64 * 0.9));
    }
    let resolver = Resolver::default();
    let viewer = Viewpoint { position: [-1.0, 4.0, 1.0], yaw_rad: 0.0 };
    let t = Instant::now();
    let m = 2000;
    for _ in 0..m {
        let p = parser.parse("go to the chair closest to the door").unwrap_or_default();
        if let Some(Step::GoTo { target }) = p.first() {
            std::hint::black_box(resolver.resolve(target, &objects, &viewer).ok());
        }
    }
    println!("parse + resolve against 200 objects: {:.1} us", t.elapsed().as_secs_f64() * 1e6 / m as f64);
    let _ = Reference::plain("x");
}
