//! Benchmarks: flood (8-connected Dijkstra) on a 2000x2000 grid, and query → goal on a synthetic
//! 10 m x 8 m two-room map (toy text encoder, so model inference is not included).
//!
//! `cargo bench -p goal_planner --bench plan` (add `-- --write-map PATH` to also save the
//! synthetic map as an `.o3dsim` file for `o3dsim goal`).

use std::collections::BTreeMap;
use std::time::Instant;

use clip_query::{Candidate, EmbeddingSpace, QueryError, QueryParams, TextEmbedder};
use goal_planner::{CellState, GoalPlanner, Grid, GridParams, PlannerParams, Pose2D, Target, TargetObject};
use o3dsim_msgs::map::{Aabb3, Embedding, Map, MapInstance, ModelInfo, Obb3, SceneCloud};

const DIM: usize = 384;

/// On-CPU time of this thread (ns, `CLOCK_THREAD_CPUTIME_ID`): separates our work from time
/// spent waiting for a core on a loaded machine.
fn cpu_ns() -> u64 {
    let mut ts = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime only writes the timespec we pass.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc == 0 {
        ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
    } else {
        0
    }
}

fn percentile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    v[((p / 100.0) * (v.len() - 1) as f64).round() as usize]
}

/// Deterministic pseudo-random unit vector for a word (splitmix64 over an FNV hash).
fn word_vector(word: &str, noise_seed: u64, noise: f32) -> Vec<f32> {
    let mut h: u64 = 0xcbf29ce484222325;
    for b in word.bytes() {
        h = (h ^ u64::from(b)).wrapping_mul(0x100000001b3);
    }
    let next = |s: &mut u64| {
        *s = s.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = *s;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        ((z ^ (z >> 31)) as f64 / u64::MAX as f64) as f32 * 2.0 - 1.0
    };
    let mut s = h;
    let mut n = noise_seed;
    let mut v: Vec<f32> = (0..DIM).map(|_| next(&mut s) + noise * next(&mut n)).collect();
    let norm = v.iter().map(|x| x * x).sum::<f32>().sqrt();
    v.iter_mut().for_each(|x| *x /= norm);
    v
}

struct ToyEncoder;
impl TextEmbedder for ToyEncoder {
    fn embed_texts(&self, texts: &[&str]) -> Result<Vec<Vec<f32>>, QueryError> {
        // The last word stands for the object ("go to the sofa" -> "sofa").
        Ok(texts.iter().map(|t| word_vector(t.split_whitespace().last().unwrap_or(""), 0, 0.0)).collect())
    }
}

fn push_box(pts: &mut Vec<[f32; 3]>, x0: f32, y0: f32, x1: f32, y1: f32, h: f32) {
    let s = 0.05f32;
    let (nx, ny, nz) = (((x1 - x0) / s).ceil() as i32, ((y1 - y0) / s).ceil() as i32, (h / s).ceil() as i32);
    for i in 0..nx {
        for j in 0..ny {
            for k in 1..=nz {
                let edge = i == 0 || j == 0 || i == nx - 1 || j == ny - 1 || k == nz;
                if edge {
                    pts.push([x0 + (i as f32 + 0.5) * s, y0 + (j as f32 + 0.5) * s, k as f32 * s]);
                }
            }
        }
    }
}

/// A 10 m x 8 m flat with a wall at x = 5 (door at y 3..4) and 14 furnished instances.
fn synthetic_map() -> Map {
    let mut scene = Vec::new();
    for i in 0..200 {
        for j in 0..160 {
            scene.push([i as f32 * 0.05 + 0.025, j as f32 * 0.05 + 0.025, 0.0]);
        }
    }
    push_box(&mut scene, -0.1, -0.1, 10.1, 0.0, 2.4);
    push_box(&mut scene, -0.1, 8.0, 10.1, 8.1, 2.4);
    push_box(&mut scene, -0.1, 0.0, 0.0, 8.0, 2.4);
    push_box(&mut scene, 10.0, 0.0, 10.1, 8.0, 2.4);
    push_box(&mut scene, 5.0, 0.0, 5.1, 3.0, 2.4);
    push_box(&mut scene, 5.0, 4.0, 5.1, 8.0, 2.4);
    let objects: [(&str, f32, f32, f32, f32, f32); 14] = [
        ("sofa", 1.0, 6.5, 3.0, 7.4, 0.8),
        ("table", 1.8, 4.5, 3.0, 5.3, 0.75),
        ("chair", 1.2, 4.7, 1.6, 5.1, 0.9),
        ("chair", 3.2, 4.7, 3.6, 5.1, 0.9),
        ("tv", 1.5, 0.1, 2.7, 0.3, 1.2),
        ("plant", 4.4, 7.3, 4.8, 7.7, 1.1),
        ("lamp", 0.2, 0.2, 0.5, 0.5, 1.6),
        ("bed", 7.5, 5.5, 9.8, 7.8, 0.6),
        ("wardrobe", 9.2, 0.5, 9.9, 2.5, 1.9),
        ("desk", 6.0, 0.2, 7.4, 0.9, 0.75),
        ("chair", 6.5, 1.1, 6.9, 1.5, 0.9),
        ("bookshelf", 5.2, 5.5, 5.6, 7.5, 1.8),
        ("rug", 6.5, 3.0, 8.5, 4.5, 0.02),
        ("laptop", 6.3, 0.4, 6.7, 0.7, 0.8),
    ];
    let mut instances = Vec::new();
    for (k, (label, x0, y0, x1, y1, h)) in objects.iter().enumerate() {
        let mut pts = Vec::new();
        push_box(&mut pts, *x0, *y0, *x1, *y1, h.max(0.05));
        scene.extend_from_slice(&pts);
        let n = pts.len().max(1) as f32;
        let c = pts.iter().fold([0.0f32; 3], |a, p| [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]);
        let mut embeddings = BTreeMap::new();
        embeddings.insert("text".to_string(), Embedding { model: "toy-hash-384".into(), vector: word_vector(label, 0, 0.0) });
        embeddings.insert("clip".to_string(), Embedding { model: "toy-hash-384".into(), vector: word_vector(label, k as u64 + 1, 0.6) });
        instances.push(MapInstance {
            id: k as u32,
            label: label.to_string(),
            label_histogram: [(label.to_string(), 4)].into_iter().collect(),
            num_detections: 4,
            colors_rgb8: vec![[180, 120, 60]; pts.len()],
            points_m: pts,
            centroid_m: c,
            aabb: Aabb3 { min_m: [*x0, *y0, 0.0], max_m: [*x1, *y1, *h] },
            obb: Obb3 { center_m: [(x0 + x1) / 2.0, (y0 + y1) / 2.0, h / 2.0], half_extents_m: [(x1 - x0) / 2.0, (y1 - y0) / 2.0, h / 2.0], yaw_rad: 0.0 },
            embeddings,
            sources: Vec::new(),
        });
    }
    let colors = vec![[160, 160, 160]; scene.len()];
    let mut map = Map { instances, scene: SceneCloud { voxel_size_m: 0.05, points_m: scene, colors_rgb8: colors }, ..Map::default() };
    map.header.models = vec![
        ModelInfo { role: "text".into(), name: "toy-hash-384".into(), sha256: None },
        ModelInfo { role: "clip".into(), name: "toy-hash-384".into(), sha256: None },
    ];
    map.header.created.source = "synthetic (goal_planner bench)".into();
    map
}

fn bench_flood_2000() {
    let n = 2000u32;
    let mut cells = vec![CellState::Free; (n * n) as usize];
    // Walls every 200 cells (10 m) in both directions, each with a 20-cell door per room.
    for r in 0..n {
        for c in 0..n {
            let wall_x = c % 200 == 0 && (r % 200) < 90 || c % 200 == 0 && (r % 200) > 110;
            let wall_y = r % 200 == 0 && (c % 200) < 90 || r % 200 == 0 && (c % 200) > 110;
            if wall_x || wall_y {
                cells[(r * n + c) as usize] = CellState::Occupied;
            }
        }
    }
    let t = Instant::now();
    let grid = Grid::from_cells(n, n, 0.05, [0.0, 0.0], cells, 0.25).expect("grid");
    let edt_ms = t.elapsed().as_secs_f64() * 1e3;
    let t = Instant::now();
    let planner = GoalPlanner::new(grid, PlannerParams::default()).expect("planner");
    let mask_ms = t.elapsed().as_secs_f64() * 1e3;
    let start = Some(Pose2D::new(50.05, 50.05, 0.0));
    let mut times = Vec::new();
    let mut cpu = Vec::new();
    let mut reached = 0;
    for _ in 0..10 {
        let (t, c) = (Instant::now(), cpu_ns());
        let r = planner.flood(start).expect("flood");
        times.push(t.elapsed().as_secs_f64() * 1e3);
        cpu.push((cpu_ns() - c) as f64 / 1e6);
        reached = r.reachable_cells();
    }
    let pts = [[95.0f32, 95.0, 0.5]];
    let far = Target::go_to(TargetObject { id: 0, label: "far", centroid_m: [95.0, 95.0, 0.5], points_m: &pts });
    let t = Instant::now();
    let plan = planner.plan(start, &far).expect("plan");
    let plan_ms = t.elapsed().as_secs_f64() * 1e3;
    println!("grid 2000x2000 (4.0 Mcells, 0.05 m): distance transform + inflation {edt_ms:.1} ms, traversable mask {mask_ms:.1} ms");
    println!(
        "flood 8-connected Dijkstra (bucket queue) from centre: wall p50 {:.1} ms (min {:.1}), on-CPU p50 {:.1} ms, 10 runs; {} cells reached",
        percentile(&mut times.clone(), 50.0),
        times.iter().cloned().fold(f64::INFINITY, f64::min),
        percentile(&mut cpu.clone(), 50.0),
        reached
    );
    println!(
        "plan to a point 63.6 m away (flood + goal + backtrack): {plan_ms:.1} ms, path {:.2} m, {} cells",
        plan.path_length_m,
        plan.path_cells.len()
    );
}

fn bench_query_to_goal(map: &Map) {
    let t = Instant::now();
    let grid = Grid::from_map(map, &GridParams::default()).expect("grid");
    let grid_ms = t.elapsed().as_secs_f64() * 1e3;
    println!(
        "synthetic map: {} scene points, {} instances -> grid {}x{} in {grid_ms:.1} ms (built once per map load)",
        map.scene.points_m.len(),
        map.instances.len(),
        grid.width_cells(),
        grid.height_cells()
    );
    let planner = GoalPlanner::new(grid, PlannerParams::default()).expect("planner");
    let phrases = ["go to the sofa", "the tv", "find the plant", "go to the bed", "the wardrobe", "the desk", "go to the lamp", "the bookshelf", "the unicorn"];
    let starts = [Pose2D::new(2.5, 2.5, 0.0), Pose2D::new(4.0, 6.0, 1.0), Pose2D::new(8.0, 3.5, 3.0), Pose2D::new(6.0, 7.0, -1.0)];
    let params = QueryParams { text_threshold: 0.5, ..QueryParams::default() };
    let mut times = Vec::new();
    let mut cpu = Vec::new();
    let (mut ok, mut no_match, mut unreachable) = (0, 0, 0);
    for it in 0..400 {
        let phrase = phrases[it % phrases.len()];
        let start = starts[(it / phrases.len()) % starts.len()];
        let (t, c) = (Instant::now(), cpu_ns());
        let cands: Vec<Candidate<'_>> = clip_query::candidates(map, EmbeddingSpace::Text);
        let outcome = clip_query::query(phrase, EmbeddingSpace::Text, &ToyEncoder, &cands, &params).expect("query");
        if let Some(best) = outcome.best() {
            let inst = map.instance(best.id).expect("instance");
            match planner.plan(Some(start), &Target::go_to(TargetObject::from_instance(inst))) {
                Ok(_) => ok += 1,
                Err(_) => unreachable += 1,
            }
        } else {
            no_match += 1;
        }
        times.push(t.elapsed().as_secs_f64() * 1e3);
        cpu.push((cpu_ns() - c) as f64 / 1e6);
    }
    println!(
        "query -> goal (rank {} instances + flood + goal), 400 runs: wall p50 {:.2} ms, p99 {:.2} ms, max {:.2} ms; on-CPU p50 {:.2} ms, p99 {:.2} ms; {ok} goals, {no_match} no-match ('unicorn'), {unreachable} unreachable",
        map.instances.len(),
        percentile(&mut times.clone(), 50.0),
        percentile(&mut times.clone(), 99.0),
        times.iter().cloned().fold(0.0, f64::max),
        percentile(&mut cpu.clone(), 50.0),
        percentile(&mut cpu.clone(), 99.0)
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let map = synthetic_map();
    if let Some(i) = args.iter().position(|a| a == "--write-map") {
        if let Some(path) = args.get(i + 1) {
            map.save_atomic(path).expect("write map");
            println!("wrote synthetic map to {path}");
        }
    }
    if let Some(i) = args.iter().position(|a| a == "--png") {
        if let Some(path) = args.get(i + 1) {
            let grid = Grid::from_map(&map, &GridParams::default()).expect("grid");
            let planner = GoalPlanner::new(grid, PlannerParams::default()).expect("planner");
            let sofa = map.instances.iter().find(|i| i.label == "sofa").expect("sofa");
            let plan = planner.plan(Some(Pose2D::new(8.0, 3.5, 3.1)), &Target::go_to(TargetObject::from_instance(sofa))).expect("plan");
            goal_planner::render_top_down(planner.grid(), Some(&plan), &[], 4).save(path).expect("png");
            println!("drew go_to sofa from (8.0, 3.5) to {path}: goal {:?}, path {:.2} m", plan.goal, plan.path_length_m);
        }
    }
    bench_flood_2000();
    bench_query_to_goal(&map);
}
