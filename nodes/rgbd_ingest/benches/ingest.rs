//! Ingestion benchmark (not a test). Two parts:
//!
//! * `local`: Synchronizer + iceoryx2 publish → FrameSubscriber, no DDS: 1280x720 bgra8 colour
//!   with registered 1280x720 16UC1 depth (`depth_to_rgb`) and /tf, fed at 30 Hz.
//! * `dds`: a bag of the same frames played on DDS (RustDDS, raw CDR) → the `rgbd_ingest`
//!   binary → iceoryx2 consumer: frames in vs out, added latency, node CPU. Opens DDS: run under
//!   `../shared/tools/netns-lo`.
//! * `dds-compressed`: the same through the driver's image_transport topics: JPEG colour
//!   (`/rgb/image_raw/compressed`, quality [`JPEG_QUALITY`]) and `compressedDepth` PNG depth
//!   (`/depth_to_rgb/image_raw/compressedDepth`), the node with `color_transport: compressed`,
//!   `depth_transport: compressedDepth`. `dds-both` runs `dds` then `dds-compressed`.
//!
//! Each `dds*` line reports messages sent, colour and depth images the node received
//! (`color_in`/`depth_in` of its closing log line), frames out of the node, and the mean size of
//! a colour and a depth message on the wire.
//!
//! `../shared/tools/netns-lo cargo bench -p rgbd_ingest --bench ingest -- [local|dds|dds-compressed|dds-both|all] [frames] [WxH]`

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use o3dsim_kit::bag::{BagWriter, RecordedQos};
use o3dsim_kit::frames::{wall_ns, FramePublisher, FrameSubscriber};
use o3dsim_msgs::{
    CameraInfo, CompressedImage, Header, Image, Quaternion, TFMessage, Transform, TransformStamped, Vector3,
};
use rgbd_ingest::{SyncConfig, SyncInput, Synchronizer};

const PERIOD_NS: i64 = 33_333_333;
/// JPEG quality of the compressed colour (image_transport's `jpeg_quality` defaults to 95; a
/// driver's MJPEG is around 90).
const JPEG_QUALITY: u8 = 90;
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

/// Depth of pixel `p` in frame `i`, mm: a slanted plane with a few mm of sensor-like noise and
/// 5 % holes (0), so that PNG does not compress it better than real depth.
fn depth_mm(s: &Sizes, i: usize, p: u32) -> u16 {
    let (x, y) = (p % s.w, p / s.w);
    let h = (p.wrapping_mul(2_654_435_761) ^ (i as u32).wrapping_mul(40_503)) >> 16;
    if h.is_multiple_of(20) {
        return 0;
    }
    (1000 + i as u32 + x / 2 + y + h % 5) as u16
}

fn depth(s: &Sizes, st: i64, i: usize) -> Image {
    let data: Vec<u8> = (0..s.w * s.h).flat_map(|p| depth_mm(s, i, p).to_le_bytes()).collect();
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

/// The colour of [`color`] as a driver's `compressed` topic (JPEG).
fn color_jpeg(s: &Sizes, st: i64, i: usize) -> CompressedImage {
    let bgra = color(s, st, i).data;
    let rgb: Vec<u8> = bgra.chunks_exact(4).flat_map(|px| [px[2], px[1], px[0]]).collect();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, JPEG_QUALITY)
        .encode(&rgb, s.w, s.h, image::ExtendedColorType::Rgb8)
        .expect("jpeg");
    CompressedImage { header: Header::new(st, "rgb_camera_link"), format: "jpeg".into(), data: jpeg }
}

/// The depth of [`depth`] as a driver's `compressedDepth` topic (16UC1 PNG).
fn depth_png(s: &Sizes, st: i64, i: usize) -> CompressedImage {
    let mm: Vec<u16> = (0..s.w * s.h).map(|p| depth_mm(s, i, p)).collect();
    rgbd_ingest::compressed_depth::encode_16uc1_mm(Header::new(st, "rgb_camera_link"), s.w, s.h, &mm)
        .expect("compressedDepth")
}

/// Size of a message as CDR on the wire, bytes.
fn cdr_bytes<M: serde::Serialize>(m: &M) -> usize {
    o3dsim_msgs::encode(m).map(|v| v.len()).unwrap_or(0)
}

/// `key=<integer>` in a log line.
fn field(line: &str, key: &str) -> Option<u64> {
    let rest = &line[line.find(&format!("{key}="))? + key.len() + 1..];
    rest.split(|c: char| !c.is_ascii_digit()).next()?.parse().ok()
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

fn dds(s: &Sizes, n: usize, compressed: bool) {
    o3dsim_kit::testing::require_netns();
    let domain = o3dsim_kit::testing::test_domain_id();
    std::env::set_var("ROS_DOMAIN_ID", domain.to_string());
    let dir = tempfile::tempdir().expect("tempdir");
    let bag = dir.path().join("bench.mcap");
    let (mut color_bytes, mut depth_bytes) = (0usize, 0usize);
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
            if compressed {
                let c = color_jpeg(s, st, i);
                let d = depth_png(s, st, i);
                (color_bytes, depth_bytes) = (color_bytes + cdr_bytes(&c), depth_bytes + cdr_bytes(&d));
                w.write_with_qos("/rgb/image_raw/compressed", t, &c, RecordedQos::SensorData).expect("write");
                w.write_with_qos("/depth_to_rgb/image_raw/compressedDepth", t, &d, RecordedQos::SensorData)
                    .expect("write");
            } else {
                let (c, d) = (color(s, st, i), depth(s, st, i));
                (color_bytes, depth_bytes) = (color_bytes + cdr_bytes(&c), depth_bytes + cdr_bytes(&d));
                w.write_with_qos("/rgb/image_raw", t, &c, RecordedQos::SensorData).expect("write");
                w.write_with_qos("/depth_to_rgb/image_raw", t, &d, RecordedQos::SensorData).expect("write");
            }
        }
        w.finish().expect("finish");
    }
    let exe = std::env::current_exe().expect("exe");
    let node_bin = exe.parent().and_then(|p| p.parent()).map(|p| p.join("rgbd_ingest")).expect("target dir");
    assert!(node_bin.exists(), "{} not built: cargo build --release -p rgbd_ingest first", node_bin.display());
    let service = format!("o3dsim/bench_dds_{}", std::process::id());
    let reliable = std::env::var("BENCH_RELIABLE").is_ok_and(|v| v == "1");
    let (color_transport, depth_transport) =
        if compressed { ("compressed", "compressedDepth") } else { ("raw", "raw") };
    let mut child = Command::new(&node_bin)
        .env("ROS_DOMAIN_ID", domain.to_string())
        // The closing "rgbd_ingest stopped" line carries the images received.
        .env("RUST_LOG", "warn,rgbd_ingest=info")
        .args([
            "--ros-args",
            "-p",
            &format!("iceoryx_service:={service}"),
            "-p",
            &format!("reliable_images:={reliable}"),
            "-p",
            &format!("color_transport:={color_transport}"),
            "-p",
            &format!("depth_transport:={depth_transport}"),
        ])
        .stdout(Stdio::inherit())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rgbd_ingest");
    let node_log = child.stderr.take().map(|e| {
        std::thread::spawn(move || {
            use std::io::BufRead;
            let mut stopped = String::new();
            for line in std::io::BufReader::new(e).lines().map_while(Result::ok) {
                if line.contains("rgbd_ingest stopped") {
                    stopped = line;
                } else if line.contains("WARN") || line.contains("ERROR") {
                    eprintln!("{line}");
                }
            }
            stopped
        })
    });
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
    let stopped = node_log.and_then(|h| h.join().ok()).unwrap_or_default();
    let (color_in, depth_in) = (field(&stopped, "color_in"), field(&stopped, "depth_in"));
    let node_out = field(&stopped, "frames_out");
    let shown = |v: Option<u64>| v.map_or_else(|| "?".to_string(), |v| v.to_string());
    let got: Vec<(i64, i64)> = rx.try_iter().collect();
    // Estimate the wall time of the first message: the last frame was published at the end of
    // the play minus the closing pause (300 ms); every frame is due PERIOD after the previous.
    let play_end = before + (play_s * 1e9) as i64;
    let first_pub = play_end - 300_000_000 - (n as i64 - 1) * PERIOD_NS;
    let mut lat: Vec<f64> = got.iter().map(|(st, t)| (t - (first_pub + (st - T0))) as f64 * 1e-6).collect();
    let what = if compressed { "jpeg + 16UC1 compressedDepth png" } else { "bgra8 + 16UC1 raw" };
    println!(
        "dds    {}x{} {what} @30Hz over RustDDS ({}) -> rgbd_ingest -> iceoryx2: messages published {}, \
         colour/depth sent {n}/{n} ({:.0} KB / {:.0} KB each), received by the node {}/{}, frames out of the node {}, to the consumer {}/{n}, \
         added latency p50 {:.1} ms p99 {:.1} ms, node CPU {:.0}% of one core over {:.1} s",
        s.w,
        s.h,
        if reliable { "reliable" } else { "best effort" },
        stats.published,
        color_bytes as f64 / n.max(1) as f64 / 1e3,
        depth_bytes as f64 / n.max(1) as f64 / 1e3,
        shown(color_in),
        shown(depth_in),
        shown(node_out),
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
    if mode == "dds" || mode == "dds-both" || mode == "all" {
        dds(&s, n, false);
    }
    if mode == "dds-compressed" || mode == "dds-both" || mode == "all" {
        dds(&s, n, true);
    }
}
