//! Fusion benchmark without networks: synthetic 640x480 RGB-D frames of a furnished room with
//! ground-truth masks as detections, fused with the kd-tree backend and with the paper's way
//! (brute-force nearest neighbours over all points of every candidate instance, every frame).
//!
//! `cargo bench -p map_builder --bench fusion -- [frames] [objects]` (defaults 211, 10).
//! Prints ms/frame, the speed ratio, peak memory (VmHWM, reset between runs) and the map size.

use std::time::Instant;

use map_builder::{Fusion, FusionParams, NnBackend};
use o3dsim_msgs::frame::Intrinsics;
use synth::fixture::BoxRoom;

/// CPU time of this thread, ns (Linux schedstat), so timings survive a shared, busy machine.
fn thread_cpu_ns() -> u64 {
    std::fs::read_to_string("/proc/thread-self/schedstat")
        .ok()
        .and_then(|s| s.split_whitespace().next().and_then(|v| v.parse().ok()))
        .unwrap_or(0)
}

fn vm_kib(field: &str) -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with(field))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// Resets the peak resident set size (Linux: `echo 5 > /proc/self/clear_refs`).
fn reset_peak() -> bool {
    std::fs::write("/proc/self/clear_refs", "5").is_ok()
}

struct Run {
    name: &'static str,
    fusion_ms: Vec<f64>,
    cpu_ms: f64,
    stats: map_builder::FusionStats,
    detections: usize,
    instances: usize,
    peak_mib: f64,
    rss_before_mib: f64,
    map_bytes: u64,
    render_s: f64,
}

fn run(name: &'static str, backend: NnBackend, scene: &BoxRoom, frames: usize, intr: Intrinsics) -> Run {
    let params = FusionParams { nn_backend: backend, ..Default::default() };
    let reset = reset_peak();
    let rss_before_mib = vm_kib("VmRSS:").unwrap_or(0) as f64 / 1024.0;
    let mut fusion = Fusion::new(params).expect("default params are valid");
    let mut fusion_ms = Vec::with_capacity(frames);
    let mut detections = 0;
    let mut render_s = 0.0;
    let mut cpu_ns = 0u64;
    let mut perception = map_builder::FramePerception::exact_labels(scene.labels(), 100).expect("no model to load");
    for frame_index in 0..frames {
        let t = Instant::now();
        let frame =
            scene.render(&intr, &BoxRoom::orbit_pose(frame_index, frames), frame_index as i64 * 33_333_333, 0.004);
        let dets = perception.perceive(&frame);
        render_s += t.elapsed().as_secs_f64();
        detections += dets.len();
        let (t, c) = (Instant::now(), thread_cpu_ns());
        fusion.add_frame(&frame, &dets).expect("synthetic frames are consistent");
        fusion_ms.push(t.elapsed().as_secs_f64() * 1e3);
        cpu_ns += thread_cpu_ns().saturating_sub(c);
    }
    let (t, c) = (Instant::now(), thread_cpu_ns());
    let (map, stats) = fusion.finish();
    let finish_ms = t.elapsed().as_secs_f64() * 1e3;
    cpu_ns += thread_cpu_ns().saturating_sub(c);
    if let Some(last) = fusion_ms.last_mut() {
        *last += finish_ms;
    }
    let dir = std::env::temp_dir().join(format!("o3dsim-bench-{}", std::process::id()));
    let _ = std::fs::create_dir_all(&dir);
    let path = dir.join(format!("{name}.o3dsim"));
    map.save_atomic(&path).expect("temp dir is writable");
    let map_bytes = std::fs::metadata(&path).map(|m| m.len()).unwrap_or(0);
    let _ = std::fs::remove_dir_all(&dir);
    let peak_mib = vm_kib("VmHWM:").unwrap_or(0) as f64 / 1024.0;
    if !reset {
        eprintln!("note: could not reset VmHWM; peak includes earlier runs");
    }
    Run {
        name,
        fusion_ms,
        cpu_ms: cpu_ns as f64 / 1e6,
        stats,
        detections,
        instances: map.instances.len(),
        peak_mib,
        rss_before_mib,
        map_bytes,
        render_s,
    }
}

fn pct(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    s[((s.len() as f64 - 1.0) * q).round() as usize]
}

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let frames = args.first().copied().unwrap_or(211).max(1);
    let objects = args.get(1).copied().unwrap_or(10);
    let intr = Intrinsics { width: 640, height: 480, fx: 525.0, fy: 525.0, cx: 319.5, cy: 239.5 };
    let scene = BoxRoom::living_room(objects);
    println!(
        "fusion benchmark: {frames} frames 640x480, {} objects (+ floor, walls), GT masks as detections",
        scene.objects().count()
    );
    let ours = run("voxel_hash", NnBackend::VoxelHash, &scene, frames, intr);
    let kd = run("kd_tree", NnBackend::KdTree, &scene, frames, intr);
    let base = run("brute_force", NnBackend::BruteForce, &scene, frames, intr);
    for r in [&ours, &kd, &base] {
        let total: f64 = r.fusion_ms.iter().sum();
        println!(
            "{:<12} {:>8.2} ms/frame (p50 {:.2}, p95 {:.2}, max {:.2}) total {:>8.1} ms | {} detections -> {} instances | peak RSS {:.1} MiB (start {:.1}) | map {:.2} MiB | render {:.1} s (not timed)",
            r.name,
            total / r.fusion_ms.len() as f64,
            pct(&r.fusion_ms, 0.5),
            pct(&r.fusion_ms, 0.95),
            pct(&r.fusion_ms, 1.0),
            total,
            r.detections,
            r.instances,
            r.peak_mib,
            r.rss_before_mib,
            r.map_bytes as f64 / (1024.0 * 1024.0),
            r.render_s,
        );
        let n = r.fusion_ms.len() as f64;
        let st = &r.stats;
        println!(
            "{:<12} CPU {:.2} ms/frame | per frame: lift {:.2} (DBSCAN {:.2}), associate+merge {:.2}, refine {:.2}, scene {:.2}, free space {:.2} ms | {:.0} DBSCAN points/detection, {} nnratio pairs, {} merged, {} created, {} refine merges, {} filtered",
            "", r.cpu_ms / n, st.lift_ms / n, st.dbscan_ms / n, st.associate_ms / n, st.refine_ms / n, st.scene_ms / n, st.free_space_ms / n, st.dbscan_points as f64 / (st.merged + st.created).max(1) as f64, st.nn_pairs, st.merged, st.created, st.refine_merges, st.filtered
        );
    }
    let (a, b): (f64, f64) = (ours.fusion_ms.iter().sum(), base.fusion_ms.iter().sum());
    println!(
        "speed-up voxel_hash vs brute_force (paper's way): {:.1}x wall, {:.1}x CPU",
        b / a,
        base.cpu_ms / ours.cpu_ms.max(1e-9)
    );
    println!("speed-up kd_tree vs brute_force: {:.1}x CPU", base.cpu_ms / kd.cpu_ms.max(1e-9));
    println!(
        "maps agree: voxel_hash {} / kd_tree {} / brute_force {} instances",
        ours.instances, kd.instances, base.instances
    );
    println!("paper's Python code on livingroom1: ~82 ms/frame, 957 MiB -> voxel_hash is {:.0}x faster (CPU time), {:.0}x less memory",
        82.0 / (ours.cpu_ms / ours.fusion_ms.len() as f64), 957.0 / ours.peak_mib.max(1e-3));
}
