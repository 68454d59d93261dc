//! Shared helpers of the integration tests (the DDS ones run under `shared/tools/netns-lo`).
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use o3dsim_kit::frames::{FrameSubscriber, ReceivedFrame};
use o3dsim_msgs::{Header, Quaternion, TFMessage, Transform, TransformStamped, Vector3};

/// A `/tf` message of one transform `parent` → `child`: `x` m along x, no rotation.
pub fn tf(stamp_ns: i64, parent: &str, child: &str, x: f64) -> TFMessage {
    TFMessage {
        transforms: vec![TransformStamped {
            header: Header::new(stamp_ns, parent),
            child_frame_id: child.into(),
            transform: Transform { translation: Vector3 { x, y: 0.0, z: 0.0 }, rotation: Quaternion::default() },
        }],
    }
}

/// Repository root.
pub fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// A child process killed (SIGTERM, then SIGKILL) when dropped.
pub struct ChildGuard(pub Child, pub &'static str);

impl ChildGuard {
    /// Sends SIGTERM and waits up to 5 s; returns whether it exited by itself.
    pub fn terminate(&mut self) -> bool {
        let _ = Command::new("kill").arg("-TERM").arg(self.0.id().to_string()).status();
        let end = Instant::now() + Duration::from_secs(5);
        while Instant::now() < end {
            if let Ok(Some(_)) = self.0.try_wait() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        false
    }
}

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Ok(None) = self.0.try_wait() {
            let _ = self.0.kill();
            let _ = self.0.wait();
        }
    }
}

/// Starts the built `rgbd_ingest` node on `domain`, publishing frames on `service`.
pub fn spawn_ingest(domain: u16, service: &str, extra: &[&str]) -> ChildGuard {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_rgbd_ingest"));
    cmd.env("ROS_DOMAIN_ID", domain.to_string())
        .env("RUST_LOG", std::env::var("RUST_LOG").unwrap_or_else(|_| "info,rustdds=warn,ros2_client=warn".into()))
        .arg("--ros-args")
        .arg("--params-file")
        .arg(repo_root().join("params/rgbd_ingest.yaml"))
        .arg("-p")
        .arg(format!("iceoryx_service:={service}"))
        .args(extra)
        .stdout(Stdio::inherit())
        .stderr(Stdio::inherit());
    ChildGuard(cmd.spawn().expect("spawning rgbd_ingest"), "rgbd_ingest")
}

/// Subscribes to `service` on a background thread (iceoryx2 ports are not `Send`) and collects
/// frames until `n` arrived or `timeout` passed; returns once the subscriber exists.
pub fn collector(service: &str, n: usize, timeout: Duration) -> std::thread::JoinHandle<Vec<ReceivedFrame>> {
    let service = service.to_string();
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let h = std::thread::spawn(move || {
        let sub = FrameSubscriber::new(&service).expect("iceoryx2 subscriber");
        let _ = ready_tx.send(());
        let end = Instant::now() + timeout;
        let mut out = Vec::new();
        while out.len() < n && Instant::now() < end {
            match sub.recv_timeout(Duration::from_millis(100)) {
                Ok(Some(f)) => out.push(f),
                Ok(None) => {}
                Err(e) => panic!("frame channel: {e}"),
            }
        }
        out
    });
    ready_rx.recv().expect("collector thread started");
    h
}

/// A unique iceoryx2 service name for one test.
pub fn service_name(tag: &str) -> String {
    format!("o3dsim/test_{tag}_{}", std::process::id())
}
