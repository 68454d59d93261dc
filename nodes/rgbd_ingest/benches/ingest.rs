//! Ingestion benchmark (not a test). Two parts:
//!
//! * `local`: Synchronizer + iceoryx2 publish → FrameSubscriber, no DDS: 1280x720 bgra8 colour
//!   with registered 1280x720 16UC1 depth (`depth_to_rgb`) and /tf, fed at 30 Hz.
//! * `dds`: a bag of the same frames played on DDS (RustDDS, raw CDR) → the `rgbd_ingest`
//!   binary → iceoryx2 consumer: frames in vs out, added latency, node CPU. Opens DDS: run under
//!   `../shared/tools/netns-lo`.
//!
//! `../shared/tools/netns-lo cargo bench -p rgbd_ingest --bench ingest -- [local|dds|all] [frames] [WxH]`

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use o3dsim_kit::bag::{BagWriter, RecordedQos};
use o3dsim_kit::frames::{wall_ns, FramePublisher, FrameSubscriber};
use o3dsim_msgs::{CameraInfo, Header, Image, Quaternion, TFMessage, Transform, TransformStamped, Vector3};
use rgbd_ingest::{SyncConfig, SyncInput, Synchronizer};

const PERIOD_NS: i64 = 33_333_333;
const T0: i64 = 1_700_000_000_000_000_000;

struct Sizes {
    w: u32,
    h: u32,
}

fn color(s: &Sizes, st: i64, i: usize) -> Image {
    let data: Vec<u8> = (0..s.w * s.h).flat_map(|p| [(p % 251) as u8, i as u8, 7, 255]).collect();
    Image {
        header: Header::new(st, "rgb_camera_link"),
        width: s.w,
        height: s.h,
        encoding: "bgra8".into(),
        is_bigendian: 0,
        step: s.w * 4,
        data,
    }
}

fn depth(s: &Sizes, st: i64, i: usize) -> Image {
    let mm = 1000u16 + i as u16;
    let data: Vec<u8> = (0..s.w * s.h).flat_map(|_| mm.to_le_bytes()).collect();
    Image {
        header: Header::new(st, "rgb_camera_link"),
        width: s.w,
        height: s.h,
        encoding: "16UC1".into(),
        is_bigendian: 0,
        step: s.w * 2,
        data,
    }
}

fn tf(st: i64, parent: &str, child: &str, x: f64) -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header::new(st, parent),
            child_frame_id: child.into(),
            transform: Transform { translation: Vector3 { x, y: 0.0, z: 0.0 }, rotation: Quaternion::default() },
        }],
    }
}

fn info(s: &Sizes) -> CameraInfo {
    CameraInfo::pinhole(Header::new(0, "rgb_camera_link"), s.w, s.h, 600.0, 600.0, s.w as f64 / 2.0, s.h as f64 / 2.0)
}

fn pct(v: &mut [f64], p: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(|a, b| a.total_cmp(b));
    v[((v.len() - 1) as f64 * p).round() as usize]
}

/// utime + stime of a process, seconds (Linux /proc).
fn cpu_s(pid: u32) -> f64 {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else { return 0.0 };
    let Some(after) = stat.rsplit_once(')').map(|(_, a)| a.to_string()) else { return 0.0 };
    let f: Vec<&str> = after.split_whitespace().collect();
    let tick = 100.0; // USER_HZ
    let u = f.get(11).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    let s = f.get(12).and_then(|v| v.parse::<f64>().ok()).unwrap_or(0.0);
    (u + s) / tick
}

fn local(s: &Sizes, n: usize) {
    let service = format!("o3dsim/bench_local_{}", std::process::id());
    let mut publ = FramePublisher::new(&service).expect("publisher");
    let mut sync = Synchronizer::new(SyncConfig::default());
    sync.push(SyncInput::CameraInfo(info(s)));
    sync.push(SyncInput::TfStatic(tf(0, "base_link", "rgb_camera_link", 0.1)));
    // Pre-build inputs so that message construction is not measured.
    let inputs: Vec<(Image, Image, TFMessage)> = (0..n)
        .map(|i| {
            (
                color(s, T0 + i as i64 * PERIOD_NS, i),
                depth(s, T0 + i as i64 * PERIOD_NS, i),
                tf(T0 + i as i64 * PERIOD_NS, "map", "base_link", i as f64),
            )
        })
        .collect();
    let (tx, rx) = std::sync::mpsc::channel::<(i64, i64)>();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
    let svc = service.clone();
    let recv = std::thread::spawn(move || {
        let sub = FrameSubscriber::new(&svc).expect("subscriber");
        let _ = ready_tx.send(());
        let mut got = 0usize;
        let end = Instant::now() + Duration::from_secs(60);
        while got < n && Instant::now() < end {
            if let Ok(Some(r)) = sub.recv_timeout(Duration::from_millis(200)) {
                got += 1;
                let _ = tx.send((r.frame.stamp_ns, wall_ns()));
            }
        }
    });
    let _ = ready_rx.recv();
    std::thread::sleep(Duration::from_millis(200));
    let cpu0 = cpu_s(std::process::id());
    let wall0 = Instant::now();
    let mut push_ms = Vec::new();
    let mut in_wall: std::collections::HashMap<i64, i64> = Default::default();
    for (i, (c, d, t)) in inputs.into_iter().enumerate() {
        let due = wall0 + Duration::from_nanos(i as u64 * PERIOD_NS as u64);
        while Instant::now() < due {
            std::thread::sleep(Duration::from_micros(200));
        }
        let st = c.header.stamp.as_nanos();
        let t_in = wall_ns();
        in_wall.insert(st, t_in);
        let start = Instant::now();
        let mut out = sync.push(SyncInput::Tf(t));
        out.extend(sync.push(SyncInput::Color(c)));
        out.extend(sync.push(SyncInput::Depth(d)));
        for f in &out {
            publ.publish(f).expect("publish");
        }
        push_ms.push(start.elapsed().as_secs_f64() * 1e3);
    }
    let _ = recv.join();
    let wall = wall0.elapsed().as_secs_f64();
    let cpu = cpu_s(std::process::id()) - cpu0;
    let mut lat: Vec<f64> =
        rx.try_iter().filter_map(|(st, t)| in_wall.get(&st).map(|t0| (t - t0) as f64 * 1e-6)).collect();
    println!(
        "local  {}x{} bgra8 + {}x{} 16UC1 @30Hz: frames in {n}, out {}, per-frame sync+publish p50 {:.2} ms p99 {:.2} ms, \
         in->consumer latency p50 {:.2} ms p99 {:.2} ms, CPU {:.0}% of one core (producer+consumer threads)",
        s.w,
        s.h,
        s.w,
        s.h,
        lat.len(),
        pct(&mut push_ms, 0.5),
        pct(&mut push_ms, 0.99),
        pct(&mut lat, 0.5),
        pct(&mut lat, 0.99),
        100.0 * cpu / wall
    );
}

fn dds(s: &Sizes, n: usize) {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id();
    std::env::set_var("ROS_DOMAIN_ID", domain.to_string());
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("bench.mcap");
    {
        let mut w = BagWriter::create(&bag).expect("bag");
        w.write("/tf_static", T0 as u64, &tf(T0, "base_link", "rgb_camera_link", 0.1)).expect("write");
        for i in 0..n {
            let st = T0 + i as i64 * PERIOD_NS;
            let t = st as u64;
            let mut ci = info(s);
            ci.header.stamp = o3dsim_msgs::Time::from_nanos(st);
            w.write("/tf", t, &tf(st, "map", "base_link", i as f64)).expect("write");
            w.write_with_qos("/rgb/camera_info", t, &ci, RecordedQos::SensorData).expect("write");
            w.write_with_qos("/rgb/image_raw", t, &color(s, st, i), RecordedQos::SensorData).expect("write");
            w.write_with_qos("/depth_to_rgb/image_raw", t, &depth(s, st, i), RecordedQos::SensorData).expect("write");
        }
        w.finish().expect("finish");
    }
    let exe = std::env::current_exe().expect("exe");
    let node_bin = exe.parent().and_then(|p| p.parent()).map(|p| p.join("rgbd_ingest")).expect("target dir");
    assert!(node_bin.exists(), "{} not built: cargo build --release -p rgbd_ingest first", node_bin.display());
    let service = format!("o3dsim/bench_dds_{}", std::process::id());
    let reliable = std::env::var("BENCH_RELIABLE").is_ok_and(|v| v == "1");
    let mut child = Command::new(&node_bin)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("RUST_LOG", "warn")
        .args([
            "--ros-args",
            "-p",
            &format!("iceoryx_service:={service}"),
            "-p",
            &format!("reliable_images:={reliable}"),
        ])
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("spawn rgbd_ingest");
    let pid = child.id();
    let (tx, rx) = std::sync::mpsc::channel::<(i64, i64)>();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();
    let svc = service.clone();
    let recv = std::thread::spawn(move || {
        let sub = FrameSubscriber::new(&svc).expect("subscriber");
        let _ = ready_tx.send(());
        let end = Instant::now() + Duration::from_secs(30 + n as u64 / 10);
        let mut got = 0;
        while got < n && Instant::now() < end {
            if let Ok(Some(r)) = sub.recv_timeout(Duration::from_millis(200)) {
                got += 1;
                let _ = tx.send((r.frame.stamp_ns, wall_ns()));
            }
        }
    });
    let _ = ready_rx.recv();
    let mut ctx = o3dsim_kit::node::NodeCtx::new("bench_player", Default::default()).expect("player");
    let opts = o3dsim_kit::play::PlayOptions {
        wait_for_subscribers: Duration::from_secs(15),
        start_delay: Duration::from_millis(1000),
        ..Default::default()
    };
    let cpu0 = cpu_s(pid);
    // Bag time t maps to wall `play_wall0 + (t - T0)`; play starts after the discovery waits.
    let before = wall_ns();
    let t_play = Instant::now();
    let stats = o3dsim_kit::play::play(&mut ctx, &bag, &opts, &o3dsim_kit::node::Shutdown::manual()).expect("play");
    let play_s = t_play.elapsed().as_secs_f64();
    let _ = recv.join();
    let cpu = cpu_s(pid) - cpu0;
    let _ = Command::new("kill").arg("-TERM").arg(pid.to_string()).status();
    let _ = child.wait();
    let got: Vec<(i64, i64)> = rx.try_iter().collect();
    // Estimate the wall time of the first message: the last frame was published at the end of
    // the play minus the closing pause (300 ms); every frame is due PERIOD after the previous.
    let play_end = before + (play_s * 1e9) as i64;
    let first_pub = play_end - 300_000_000 - (n as i64 - 1) * PERIOD_NS;
    let mut lat: Vec<f64> = got.iter().map(|(st, t)| (t - (first_pub + (st - T0))) as f64 * 1e-6).collect();
    println!(
        "dds    {}x{} bgra8 + {}x{} 16UC1 @30Hz over RustDDS ({}) -> rgbd_ingest -> iceoryx2: messages published {}, \
         frames in {n}, out {}, added latency p50 {:.1} ms p99 {:.1} ms, node CPU {:.0}% of one core over {:.1} s",
        s.w,
        s.h,
        s.w,
        s.h,
        if reliable { "reliable" } else { "best effort" },
        stats.published,
        got.len(),
        pct(&mut lat, 0.5),
        pct(&mut lat, 0.99),
        100.0 * cpu / play_s,
        play_s
    );
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let mode = args.first().cloned().unwrap_or_else(|| "all".into());
    let n: usize = args.get(1).and_then(|v| v.parse().ok()).unwrap_or(90);
    let (w, h) = args
        .get(2)
        .and_then(|v| v.split_once('x'))
        .and_then(|(a, b)| Some((a.parse().ok()?, b.parse().ok()?)))
        .unwrap_or((1280, 720));
    let s = Sizes { w, h };
    if mode == "local" || mode == "all" {
        local(&s, n);
    }
    if mode == "dds" || mode == "all" {
        dds(&s, n);
    }
}
