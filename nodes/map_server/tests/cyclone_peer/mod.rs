//! Runs the independent Cyclone DDS topic peers of `tests/dds/` (`topic_subscriber.py`,
//! `command_client.py`: PyPI `cyclonedds`, types written from the ROS 2 .msg definitions) and
//! parses the JSON lines they print, `{"topic": ..., "type": ..., "msg": {...}}`. Shared by the
//! tests of map_server, map_builder and llm_bridge with
//! `#[path = "../../map_server/tests/cyclone_peer/mod.rs"] mod cyclone_peer;`.
//! Call only from tests that first called `require_netns()` (the scripts refuse otherwise).
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// One message a peer heard.
#[derive(Debug, Clone)]
pub struct Heard {
    /// The ROS topic.
    pub topic: String,
    /// Its ROS type, `pkg/msg/Name`.
    pub ty: String,
    /// Every field, decoded by the peer.
    pub msg: Value,
}

/// `tests/dds/<name>` of this repository.
pub fn script(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../tests/dds").join(name)
}

/// The JSON message lines of a peer's stdout, in order (other lines, e.g. `MATCHED`, skipped).
pub fn heard(stdout: &str) -> Vec<Heard> {
    stdout
        .lines()
        .filter(|l| l.starts_with('{'))
        .map(|l| {
            let v: Value = serde_json::from_str(l).unwrap_or_else(|e| panic!("peer line {l:?}: {e}"));
            let field = |k: &str| v[k].as_str().unwrap_or_else(|| panic!("{k} in peer line {l}")).to_string();
            Heard { topic: field("topic"), ty: field("type"), msg: v["msg"].clone() }
        })
        .collect()
}

/// Runs `python3 tests/dds/<name> --domain DOMAIN ARGS...` to its end; what it heard. Panics
/// (with its output) when it exits non-zero, e.g. nothing matched or heard before its timeout.
pub fn run(name: &str, domain: u16, args: &[String]) -> Vec<Heard> {
    let out = Command::new("python3")
        .arg(script(name))
        .args(["--domain", &domain.to_string()])
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("python3 tests/dds/{name} (pip install cyclonedds): {e}"));
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{name} {args:?} failed ({}):\n{stdout}\n{stderr}", out.status);
    heard(&stdout)
}

/// `topic_subscriber.py --until-signal` in the background: reads until [`Listening::stop`].
pub struct Listening {
    /// The peer process (killed when dropped).
    child: Option<Child>,
    /// Where its stdout goes.
    stdout: PathBuf,
}

impl Listening {
    /// Starts `topic_subscriber.py --domain DOMAIN --until-signal --timeout-s TIMEOUT ARGS...`
    /// with its stdout in `dir/<name>.out`.
    pub fn start(dir: &Path, name: &str, domain: u16, timeout_s: u32, args: &[String]) -> Listening {
        let stdout = dir.join(format!("{name}.out"));
        let file = std::fs::File::create(&stdout).expect("peer stdout file");
        let child = Command::new("python3")
            .arg(script("topic_subscriber.py"))
            .args(["--domain", &domain.to_string(), "--until-signal", "--timeout-s", &timeout_s.to_string()])
            .args(args)
            .stdout(Stdio::from(file))
            .spawn()
            .expect("python3 tests/dds/topic_subscriber.py (pip install cyclonedds)");
        Listening { child: Some(child), stdout }
    }

    /// What it heard so far.
    pub fn heard_so_far(&self) -> Vec<Heard> {
        heard(&std::fs::read_to_string(&self.stdout).unwrap_or_default())
    }

    /// SIGTERM, wait for its exit; what it heard. Panics when it exited non-zero (a reader below
    /// its count) or does not exit within 10 s.
    pub fn stop(mut self) -> Vec<Heard> {
        let mut child = self.child.take().expect("running peer");
        let _ = Command::new("kill").arg("-TERM").arg(child.id().to_string()).status();
        let end = Instant::now() + Duration::from_secs(10);
        let status = loop {
            if let Ok(Some(status)) = child.try_wait() {
                break status;
            }
            assert!(Instant::now() < end, "topic_subscriber.py did not exit on SIGTERM");
            std::thread::sleep(Duration::from_millis(20));
        };
        let stdout = std::fs::read_to_string(&self.stdout).unwrap_or_default();
        assert!(status.success(), "topic_subscriber.py failed ({status}):\n{stdout}");
        heard(&stdout)
    }
}

impl Drop for Listening {
    fn drop(&mut self) {
        if let Some(mut c) = self.child.take() {
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}
