//! Benchmarks, reference (full 8-connected Dijkstra flood per query, `goal_planner::reference`)
//! against the planner (component labels once per grid, then rings around the target + A* per
//! query), side by side:
//! - room-like grids of 2000x2000 and 200x200 cells (walls with doors, furniture blocks):
//!   one-time preparation, per-query median, ratio, and a check that both give the same goals
//!   and path lengths;
//! - query → goal on a synthetic 10 m x 8 m two-room map (toy text encoder, so model inference
//!   is not included).
//!
//! Dev profile (goal_planner is built at opt-level 2 there):
//! `cargo test -p goal_planner --benches --no-run`, then run the printed
//! `target/debug/deps/plan-*` binary. Add `--write-map PATH` to also save the synthetic map as
//! an `.o3dsim` file for `o3dsim goal`, `--png PATH` to draw a plan.

use std::collections::BTreeMap;
use std::time::Instant;

use clip_query::{Candidate, EmbeddingSpace, QueryError, QueryParams, TextEmbedder};
use goal_planner::{
    reference, CellState, GoalPlan, GoalPlanner, Grid, GridParams, PlanError, PlannerParams, Pose2D, Target,
    TargetObject,
};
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
        embeddings
            .insert("text".to_string(), Embedding { model: "toy-hash-384".into(), vector: word_vector(label, 0, 0.0) });
        embeddings.insert(
            "clip".to_string(),
            Embedding { model: "toy-hash-384".into(), vector: word_vector(label, k as u64 + 1, 0.6) },
        );
        instances.push(MapInstance {
            id: k as u32,
            label: label.to_string(),
            label_histogram: [(label.to_string(), 4)].into_iter().collect(),
            num_detections: 4,
            colors_rgb8: vec![[180, 120, 60]; pts.len()],
            points_m: pts,
            centroid_m: c,
            aabb: Aabb3 { min_m: [*x0, *y0, 0.0], max_m: [*x1, *y1, *h] },
            obb: Obb3 {
                center_m: [(x0 + x1) / 2.0, (y0 + y1) / 2.0, h / 2.0],
                half_extents_m: [(x1 - x0) / 2.0, (y1 - y0) / 2.0, h / 2.0],
                yaw_rad: 0.0,
            },
            embeddings,
            sources: Vec::new(),
        });
    }
    let colors = vec![[160, 160, 160]; scene.len()];
    let mut map = Map {
        instances,
        scene: SceneCloud { voxel_size_m: 0.05, points_m: scene, colors_rgb8: colors },
        ..Map::default()
    };
    map.header.models = vec![
        ModelInfo { role: "text".into(), name: "toy-hash-384".into(), sha256: None },
        ModelInfo { role: "clip".into(), name: "toy-hash-384".into(), sha256: None },
    ];
    map.header.created.source = "synthetic (goal_planner bench)".into();
    map
}

/// splitmix64: seeded layouts and queries, the same on every run.
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e3779b97f4a7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58476d1ce4e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d049bb133111eb);
        z ^ (z >> 31)
    }
    fn below(&mut self, n: u32) -> u32 {
        (self.next_u64() % u64::from(n.max(1))) as u32
    }
}

/// A room-like `n` x `n` layout: outer walls and walls every `room` cells both ways, one
/// `door`-cell gap per wall segment (a tenth of them left closed), `per_room` furniture blocks
/// per room. Returns the cells and the furniture rectangles `[c0, r0, c1, r1)`.
fn room_layout(n: u32, room: u32, door: u32, per_room: u32, seed: u64) -> (Vec<CellState>, Vec<[u32; 4]>) {
    let mut rng = Rng(seed);
    let mut cells = vec![CellState::Free; (n * n) as usize];
    let at = |c: u32, r: u32| (r * n + c) as usize;
    let mut lines: Vec<u32> = (0..n).step_by(room as usize).collect();
    lines.push(n - 1);
    for &k in &lines {
        for t in 0..n {
            cells[at(k, t)] = CellState::Occupied;
            cells[at(t, k)] = CellState::Occupied;
        }
    }
    let margin = room / 5;
    for &k in &lines[1..lines.len() - 1] {
        for seg in (0..n).step_by(room as usize) {
            for vertical in [true, false] {
                if rng.below(10) == 0 {
                    continue; // closed
                }
                let d = seg + margin + rng.below(room.saturating_sub(2 * margin + door));
                for t in d..(d + door).min(n - 1) {
                    let i = if vertical { at(k, t) } else { at(t, k) };
                    cells[i] = CellState::Free;
                }
            }
        }
    }
    let mut furniture = Vec::new();
    for rr in (0..n / room).map(|k| k * room) {
        for rc in (0..n / room).map(|k| k * room) {
            for _ in 0..per_room {
                let (w, h) = (3 + rng.below(room / 4), 3 + rng.below(room / 4));
                let c0 = rc + 3 + rng.below(room.saturating_sub(w + 6));
                let r0 = rr + 3 + rng.below(room.saturating_sub(h + 6));
                for r in r0..r0 + h {
                    for c in c0..c0 + w {
                        cells[at(c, r)] = CellState::Occupied;
                    }
                }
                furniture.push([c0, r0, c0 + w, r0 + h]);
            }
        }
    }
    (cells, furniture)
}

fn ms_since(t: Instant, c: u64) -> (f64, f64) {
    (t.elapsed().as_secs_f64() * 1e3, (cpu_ns().saturating_sub(c)) as f64 / 1e6)
}

fn same_result(a: &Result<GoalPlan, PlanError>, b: &Result<GoalPlan, PlanError>) -> (bool, bool) {
    match (a, b) {
        (Ok(a), Ok(b)) => {
            (a.goal == b.goal && a.goal_cell == b.goal_cell, (a.path_length_m - b.path_length_m).abs() < 1e-9)
        }
        (Err(a), Err(b)) => {
            let same = a.to_string() == b.to_string();
            (same, same)
        }
        _ => (false, false),
    }
}

/// Reference vs planner on a room-like grid of `n` x `n` cells: one-time preparation, then
/// go_to a random furniture block from a random traversable start, `queries` times.
fn bench_rooms(n: u32, room: u32, door: u32, per_room: u32, queries: usize, prep_runs: usize) {
    let res = 0.05;
    let (cells, furniture) = room_layout(n, room, door, per_room, 0x0003_d51a ^ u64::from(n));
    let t = Instant::now();
    let grid = Grid::from_cells(n, n, res, [0.0, 0.0], cells, 0.25).expect("grid");
    let edt_ms = t.elapsed().as_secs_f64() * 1e3;
    let (mut prep, mut mask) = (Vec::new(), Vec::new());
    let mut planner = None;
    for _ in 0..prep_runs {
        let g = grid.clone();
        let (t, c) = (Instant::now(), cpu_ns());
        let m = g.traversable_mask();
        mask.push(ms_since(t, c).1);
        drop(m);
        let (t, c) = (Instant::now(), cpu_ns());
        let p = GoalPlanner::new(g, PlannerParams::default()).expect("planner");
        prep.push(ms_since(t, c).1);
        planner = Some(p);
    }
    let Some(planner) = planner else { return };
    let g = planner.grid();
    let mut rng = Rng(0x9e37 ^ u64::from(n));
    let (mut ref_wall, mut ref_cpu, mut new_wall, mut new_cpu) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut same_goal, mut same_len, mut ok, mut unreachable, mut lengths) = (0, 0, 0, 0, Vec::new());
    for q in 0..queries {
        let mut start = Pose2D::new(0.0, 0.0, 0.0);
        for _ in 0..1000 {
            let cell = [rng.below(n), rng.below(n)];
            if g.is_traversable(cell) {
                let xy = g.cell_center_m(cell);
                start = Pose2D::new(xy[0], xy[1], 0.0);
                break;
            }
        }
        let Some(f) = furniture.get(rng.below(furniture.len() as u32) as usize) else { return };
        let mut pts = Vec::new();
        for r in f[1]..f[3] {
            for c in f[0]..f[2] {
                let xy = g.cell_center_m([c, r]);
                pts.push([xy[0] as f32, xy[1] as f32, 0.5f32]);
            }
        }
        let centroid = [f64::from(f[0] + f[2]) * res / 2.0, f64::from(f[1] + f[3]) * res / 2.0, 0.5];
        let target = Target::go_to(TargetObject { id: q as u32, label: "block", centroid_m: centroid, points_m: &pts });
        let (t, c) = (Instant::now(), cpu_ns());
        let want = reference::plan(&planner, Some(start), &target);
        let (w, cu) = ms_since(t, c);
        ref_wall.push(w);
        ref_cpu.push(cu);
        let (t, c) = (Instant::now(), cpu_ns());
        let got = planner.plan(Some(start), &target);
        let (w, cu) = ms_since(t, c);
        new_wall.push(w);
        new_cpu.push(cu);
        let (sg, sl) = same_result(&want, &got);
        same_goal += usize::from(sg);
        same_len += usize::from(sl);
        match &got {
            Ok(p) => {
                ok += 1;
                lengths.push(p.path_length_m);
            }
            Err(_) => unreachable += 1,
        }
    }
    let p50 = |v: &[f64]| percentile(&mut v.to_vec(), 50.0);
    let (r, nw) = (p50(&ref_cpu), p50(&new_cpu));
    let prep_ms = p50(&prep);
    println!(
        "== grid {n}x{n} ({:.2} Mcells, {res} m): rooms of {:.1} m, {:.2} m doors (a tenth closed), {} furniture blocks, robot radius 0.25 m",
        f64::from(n * n) / 1e6,
        f64::from(room) * res,
        f64::from(door) * res,
        furniture.len()
    );
    println!("   distance transform + inflation (Grid::from_cells, once per map): {edt_ms:.1} ms");
    println!(
        "   one-time preparation GoalPlanner::new (mask + component labels): on-CPU p50 {prep_ms:.2} ms over {prep_runs} runs (mask alone {:.2} ms; {} components)",
        p50(&mask),
        planner.component_count()
    );
    println!(
        "   per query, go_to a random furniture block from a random start, {queries} queries, on-CPU p50 (wall p50):"
    );
    println!("     reference  full Dijkstra flood + goal + backtrack : {r:9.3} ms ({:.3} ms)", p50(&ref_wall));
    println!(
        "     new        labels + rings around target + A*      : {nw:9.3} ms ({:.3} ms)   ratio {:.0}x",
        p50(&new_wall),
        r / nw.max(1e-9)
    );
    println!(
        "   same goal {same_goal}/{queries}, same path length {same_len}/{queries}; {ok} plans (path p50 {:.1} m), {unreachable} unreachable; preparation repaid after {:.1} queries",
        if lengths.is_empty() { 0.0 } else { p50(&lengths) },
        prep_ms / (r - nw).max(1e-9)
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
    let phrases = [
        "go to the sofa",
        "the tv",
        "find the plant",
        "go to the bed",
        "the wardrobe",
        "the desk",
        "go to the lamp",
        "the bookshelf",
        "the unicorn",
    ];
    let starts = [
        Pose2D::new(2.5, 2.5, 0.0),
        Pose2D::new(4.0, 6.0, 1.0),
        Pose2D::new(8.0, 3.5, 3.0),
        Pose2D::new(6.0, 7.0, -1.0),
    ];
    let params = QueryParams { text_threshold: 0.5, ..QueryParams::default() };
    // Per run: rank the phrase (shared), then plan with the reference and with the planner.
    let (mut new_wall, mut new_cpu, mut ref_wall, mut ref_cpu) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    let (mut plan_only_new, mut plan_only_ref) = (Vec::new(), Vec::new());
    let (mut ok, mut no_match, mut unreachable, mut same) = (0, 0, 0, 0);
    for it in 0..400 {
        let phrase = phrases[it % phrases.len()];
        let start = starts[(it / phrases.len()) % starts.len()];
        let (t, c) = (Instant::now(), cpu_ns());
        let cands: Vec<Candidate<'_>> = clip_query::candidates(map, EmbeddingSpace::Text);
        let outcome = clip_query::query(phrase, EmbeddingSpace::Text, &ToyEncoder, &cands, &params).expect("query");
        let (rank_w, rank_c) = ms_since(t, c);
        let (mut plan_new, mut plan_ref) = ((0.0, 0.0), (0.0, 0.0));
        if let Some(best) = outcome.best() {
            let inst = map.instance(best.id).expect("instance");
            let target = Target::go_to(TargetObject::from_instance(inst));
            let (t, c) = (Instant::now(), cpu_ns());
            let want = reference::plan(&planner, Some(start), &target);
            plan_ref = ms_since(t, c);
            let (t, c) = (Instant::now(), cpu_ns());
            let got = planner.plan(Some(start), &target);
            plan_new = ms_since(t, c);
            plan_only_ref.push(plan_ref.1);
            plan_only_new.push(plan_new.1);
            let (sg, sl) = same_result(&want, &got);
            same += usize::from(sg && sl);
            match got {
                Ok(_) => ok += 1,
                Err(_) => unreachable += 1,
            }
        } else {
            no_match += 1; // nothing to plan: both pipelines end after ranking
        }
        new_wall.push(rank_w + plan_new.0);
        new_cpu.push(rank_c + plan_new.1);
        ref_wall.push(rank_w + plan_ref.0);
        ref_cpu.push(rank_c + plan_ref.1);
    }
    let q = |v: &[f64], p: f64| percentile(&mut v.to_vec(), p);
    println!(
        "query -> goal (rank {} instances + plan), 400 runs; {ok} goals, {no_match} no-match ('unicorn'), {unreachable} unreachable; same result {same}/{}",
        map.instances.len(),
        ok + unreachable
    );
    for (name, wall, cpu) in
        [("reference (full flood)", &ref_wall, &ref_cpu), ("new (labels + A*)     ", &new_wall, &new_cpu)]
    {
        println!(
            "   {name}: wall p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms; on-CPU p50 {:.3} ms, p99 {:.3} ms",
            q(wall, 50.0),
            q(wall, 99.0),
            wall.iter().cloned().fold(0.0, f64::max),
            q(cpu, 50.0),
            q(cpu, 99.0)
        );
    }
    println!("   ratio of on-CPU p50: {:.1}x", q(&ref_cpu, 50.0) / q(&new_cpu, 50.0).max(1e-9));
    let (pr, pn) = (q(&plan_only_ref, 50.0), q(&plan_only_new, 50.0));
    println!("   plan step alone, on-CPU p50: reference {pr:.3} ms, new {pn:.3} ms, ratio {:.1}x", pr / pn.max(1e-9));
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
            let plan = planner
                .plan(Some(Pose2D::new(8.0, 3.5, 3.1)), &Target::go_to(TargetObject::from_instance(sofa)))
                .expect("plan");
            goal_planner::render_top_down(planner.grid(), Some(&plan), &[], 4).save(path).expect("png");
            println!(
                "drew go_to sofa from (8.0, 3.5) to {path}: goal {:?}, path {:.2} m",
                plan.goal, plan.path_length_m
            );
        }
    }
    bench_rooms(2000, 200, 20, 4, 21, 5);
    bench_rooms(200, 50, 20, 2, 201, 21);
    bench_query_to_goal(&map);
}
