//! A small process supervisor for the node suite (`o3dsim launch`): starts each node as its own
//! process with its parameters, prefixes its log lines with the node name, restarts a crashed
//! node with exponential backoff, and stops everything (SIGTERM, then SIGKILL after a grace
//! period) on request.
//!
//! Robustness: every node runs in its own process group with the parent-death signal set to
//! SIGTERM, so a launcher killed by SIGKILL takes its nodes along; [`LaunchLock`] allows one
//! launch per launch file at a time; a node that exhausts `max_restarts` stops the whole launch
//! with [`LaunchError::Exhausted`] unless its spec says `on_exhausted: continue`.

use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::unix::ffi::OsStrExt;
use std::os::unix::fs::{DirBuilderExt, MetadataExt, OpenOptionsExt};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use nix::errno::Errno;
use nix::fcntl::{Flock, FlockArg, OFlag};
use nix::sys::signal::{kill, killpg, Signal};
use nix::unistd::Pid;

/// Largest launch file read, bytes (a launch file is a few KiB; this stops `/dev/zero`).
pub const MAX_LAUNCH_FILE_BYTES: u64 = 1 << 20;

/// Largest accepted time in the restart policy, s (about 11.6 days; keeps `Instant` maths safe).
pub const MAX_POLICY_S: f64 = 1e6;

/// What the launcher does when a node exhausts `max_restarts`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum OnExhausted {
    /// Stop every node and end the launch with an error (the default: a node that keeps
    /// crashing is a failed launch, not something to hide).
    #[default]
    Stop,
    /// Leave this node stopped and keep the others running.
    Continue,
}

/// One node of a launch file.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct NodeSpec {
    /// Name used for log prefixes and `__node:=` (a ROS name: letters, digits, `_`).
    pub name: String,
    /// Executable: a path, or a name looked up beside the launcher, then on `PATH`.
    pub executable: String,
    /// `--params-file` passed to the node (relative to the launch file), if any.
    #[serde(default)]
    pub params_file: Option<PathBuf>,
    /// Parameter overrides, `key: value`, passed as `-p key:=value`.
    #[serde(default)]
    pub parameters: std::collections::BTreeMap<String, serde_norway::Value>,
    /// Remappings `from: to`, passed as `-r from:=to`.
    #[serde(default)]
    pub remappings: std::collections::BTreeMap<String, String>,
    /// Extra arguments before `--ros-args`.
    #[serde(default)]
    pub args: Vec<String>,
    /// Whether to start it.
    #[serde(default = "yes")]
    pub enabled: bool,
    /// Restart it when it exits.
    #[serde(default = "yes")]
    pub respawn: bool,
    /// What to do when it has crashed `max_restarts` times in a row: `stop` (default) or
    /// `continue`.
    #[serde(default)]
    pub on_exhausted: OnExhausted,
}

fn yes() -> bool {
    true
}

/// A launch file: `o3dsim_launch: {nodes: [...], restart: {...}}`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct LaunchFile {
    /// The nodes, started in order.
    pub nodes: Vec<NodeSpec>,
    /// Restart policy.
    #[serde(default)]
    pub restart: RestartPolicy,
}

/// Exponential backoff for crashed nodes; a missing key keeps its default.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
#[serde(default, deny_unknown_fields)]
pub struct RestartPolicy {
    /// First delay, s.
    pub initial_backoff_s: f64,
    /// Largest delay, s.
    pub max_backoff_s: f64,
    /// A run this long resets the backoff, s.
    pub stable_after_s: f64,
    /// Give up on a node after this many restarts in a row (0 = never).
    pub max_restarts: u32,
    /// Grace period between SIGTERM and SIGKILL on shutdown, s.
    pub stop_timeout_s: f64,
}

impl Default for RestartPolicy {
    fn default() -> Self {
        Self { initial_backoff_s: 0.5, max_backoff_s: 10.0, stable_after_s: 30.0, max_restarts: 0, stop_timeout_s: 5.0 }
    }
}

/// `s` seconds as a duration, clamped to `[0, MAX_POLICY_S]` (NaN = 0), so it never panics.
fn secs(s: f64) -> Duration {
    let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, MAX_POLICY_S) };
    Duration::from_secs_f64(s)
}

impl RestartPolicy {
    /// Delay before restart number `n` (1-based).
    pub fn backoff(&self, n: u32) -> Duration {
        let s = self.initial_backoff_s * 2f64.powi(n.saturating_sub(1).min(30) as i32);
        secs(s.min(self.max_backoff_s))
    }

    /// Checks that every time is a number of seconds in `[0, MAX_POLICY_S]`; the message names
    /// the offending key.
    pub fn validate(&self) -> Result<(), String> {
        let times = [
            ("initial_backoff_s", self.initial_backoff_s),
            ("max_backoff_s", self.max_backoff_s),
            ("stable_after_s", self.stable_after_s),
            ("stop_timeout_s", self.stop_timeout_s),
        ];
        for (key, v) in times {
            if !(v.is_finite() && (0.0..=MAX_POLICY_S).contains(&v)) {
                return Err(format!("restart.{key} must be a number of seconds in [0, {MAX_POLICY_S:e}], got {v}"));
            }
        }
        Ok(())
    }
}

/// Why a launch could not start, or why it ended badly.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The launch file could not be read or parsed, or a value in it is invalid.
    #[error("{path}: {message}")]
    File {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// A node's executable was not found.
    #[error("node {node}: executable {executable:?} not found beside the launcher or on PATH")]
    NotFound {
        /// Node name.
        node: String,
        /// What was looked for.
        executable: String,
    },
    /// Another launcher holds the lock of this launch file.
    #[error(
        "{} is already being launched by {} (lock {}); stop that launch first",
        .file.display(),
        .pid.map_or_else(|| "another process".to_string(), |p| format!("pid {p}")),
        .lock.display()
    )]
    AlreadyRunning {
        /// The launch file (canonical path).
        file: PathBuf,
        /// The pid of the launcher holding the lock, when it could be read.
        pid: Option<u32>,
        /// The lock file.
        lock: PathBuf,
    },
    /// The lock file could not be created, opened or locked.
    #[error("launch lock {}: {message}", .lock.display())]
    Lock {
        /// The lock file (or its folder).
        lock: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A node crashed `max_restarts` times in a row and says `on_exhausted: stop`: every node
    /// was stopped.
    #[error(
        "node {node} exited {exits} times in a row (max_restarts {max_restarts}), last: {last}; \
         stopped the launch (set `on_exhausted: continue` on the node to keep the others running)"
    )]
    Exhausted {
        /// The node that gave up.
        node: String,
        /// Consecutive failed runs or starts.
        exits: u32,
        /// The policy's limit.
        max_restarts: u32,
        /// Its last exit status or start error.
        last: String,
        /// What happened to every node, the stopped ones included.
        reports: Vec<NodeReport>,
    },
}

/// True for a ROS node name: non-empty, ASCII letters, digits and `_`, not starting with a digit.
fn is_ros_name(s: &str) -> bool {
    let mut chars = s.chars();
    chars.next().is_some_and(|c| c.is_ascii_alphabetic() || c == '_')
        && chars.all(|c| c.is_ascii_alphanumeric() || c == '_')
}

impl LaunchFile {
    /// Reads `o3dsim_launch:` from a YAML file (other top-level keys, such as node parameters,
    /// may share the file); at most [`MAX_LAUNCH_FILE_BYTES`] are read.
    pub fn load(path: &Path) -> Result<Self, LaunchError> {
        let err = |message: String| LaunchError::File { path: path.to_owned(), message };
        let file = File::open(path).map_err(|e| err(e.to_string()))?;
        if !file.metadata().map_err(|e| err(e.to_string()))?.is_file() {
            return Err(err("not a regular file".into()));
        }
        let mut bytes = Vec::new();
        file.take(MAX_LAUNCH_FILE_BYTES + 1).read_to_end(&mut bytes).map_err(|e| err(e.to_string()))?;
        if bytes.len() as u64 > MAX_LAUNCH_FILE_BYTES {
            return Err(err(format!("larger than {MAX_LAUNCH_FILE_BYTES} bytes: not a launch file")));
        }
        let text = String::from_utf8(bytes).map_err(|e| err(format!("not UTF-8: {e}")))?;
        Self::parse(&text, path)
    }

    /// Parses launch-file text; `path` names the file in errors and its folder is the base of
    /// relative `params_file` and `*_path` / `*_dir` parameters. Validates names and the policy.
    pub fn parse(text: &str, path: &Path) -> Result<Self, LaunchError> {
        let err = |message: String| LaunchError::File { path: path.to_owned(), message };
        let doc: serde_norway::Value = serde_norway::from_str(text).map_err(|e| err(e.to_string()))?;
        let section = doc.get("o3dsim_launch").cloned().ok_or_else(|| err("no `o3dsim_launch:` section".into()))?;
        let mut lf: LaunchFile = serde_norway::from_value(section).map_err(|e| err(format!("o3dsim_launch: {e}")))?;
        lf.restart.validate().map_err(err)?;
        let mut names = std::collections::BTreeSet::new();
        for n in &lf.nodes {
            if !is_ros_name(&n.name) {
                return Err(err(format!("node name {:?} is not a ROS name (letters, digits, `_`)", n.name)));
            }
            if !names.insert(n.name.as_str()) {
                return Err(err(format!("node name {:?} is used twice", n.name)));
            }
        }
        let base = path.parent().unwrap_or(Path::new("."));
        for n in &mut lf.nodes {
            if let Some(p) = &n.params_file {
                if p.is_relative() {
                    n.params_file = Some(base.join(p));
                }
            }
            // `*_path` / `*_dir` parameters given here are relative to this file too.
            for (k, v) in n.parameters.iter_mut() {
                if let serde_norway::Value::String(s) = v {
                    let is_path = k.ends_with("_path") || k.ends_with("_dir");
                    if is_path && !s.is_empty() && Path::new(s.as_str()).is_relative() {
                        *v = serde_norway::Value::String(base.join(s.as_str()).display().to_string());
                    }
                }
            }
        }
        Ok(lf)
    }
}

/// Finds an executable: a path as given, beside `beside` (the launcher's folder), or on PATH.
pub fn find_executable(name: &str, beside: Option<&Path>) -> Option<PathBuf> {
    let p = Path::new(name);
    if p.components().count() > 1 {
        return p.is_file().then(|| p.to_owned());
    }
    if name.is_empty() {
        return None;
    }
    let on_path = std::env::var_os("PATH")
        .map(|paths| std::env::split_paths(&paths).map(|d| d.join(name)).collect::<Vec<_>>())
        .unwrap_or_default();
    beside.map(|b| b.join(name)).into_iter().chain(on_path).find(|c| c.is_file())
}

/// The command line of a node: executable, its args, then `--ros-args` with params and remaps.
pub fn command_for(spec: &NodeSpec, exe: &Path) -> Command {
    let mut cmd = Command::new(exe);
    cmd.args(&spec.args);
    cmd.arg("--ros-args").arg("-r").arg(format!("__node:={}", spec.name));
    if let Some(p) = &spec.params_file {
        cmd.arg("--params-file").arg(p);
    }
    for (k, v) in &spec.parameters {
        let v = match v {
            serde_norway::Value::String(s) => s.clone(),
            // JSON is YAML flow style: one line that `-p name:=value` parses back.
            other => serde_json::to_string(other).unwrap_or_default(),
        };
        cmd.arg("-p").arg(format!("{k}:={v}"));
    }
    for (from, to) in &spec.remappings {
        cmd.arg("-r").arg(format!("{from}:={to}"));
    }
    cmd
}

/// The lock of one launch file, held while its launch runs, so that a second launch of the same
/// file is refused instead of starting duplicate nodes. Released when dropped, and by the kernel
/// when the launcher dies (the descriptor is close-on-exec: nodes do not inherit it).
#[derive(Debug)]
pub struct LaunchLock {
    _file: Flock<File>,
    path: PathBuf,
}

/// Where launch locks live: `$XDG_RUNTIME_DIR/o3dsim` when that is set, else
/// `<temp dir>/o3dsim-<uid>` (a per-user folder, created 0700).
pub fn runtime_dir() -> PathBuf {
    match std::env::var_os("XDG_RUNTIME_DIR") {
        Some(d) if !d.is_empty() && Path::new(&d).is_absolute() => Path::new(&d).join("o3dsim"),
        _ => std::env::temp_dir().join(format!("o3dsim-{}", nix::unistd::getuid())),
    }
}

/// FNV-1a, 64 bit: a hash that is the same in every build, to name a lock file after a path.
fn fnv1a64(bytes: &[u8]) -> u64 {
    bytes.iter().fold(0xcbf2_9ce4_8422_2325, |h, b| (h ^ u64::from(*b)).wrapping_mul(0x0100_0000_01b3))
}

impl LaunchLock {
    /// Locks `launch_file` with its lock file in [`runtime_dir`].
    pub fn acquire(launch_file: &Path) -> Result<Self, LaunchError> {
        Self::acquire_in(&runtime_dir(), launch_file)
    }

    /// Locks `launch_file` with its lock file in `dir` (created 0700 when missing; it must be a
    /// real folder owned by this user and writable by no one else). The lock file is named after
    /// the canonical path of the launch file, so two spellings of one file share it.
    pub fn acquire_in(dir: &Path, launch_file: &Path) -> Result<Self, LaunchError> {
        let canonical = launch_file
            .canonicalize()
            .map_err(|e| LaunchError::File { path: launch_file.to_owned(), message: e.to_string() })?;
        let dir_err = |message: String| LaunchError::Lock { lock: dir.to_owned(), message };
        std::fs::DirBuilder::new().recursive(true).mode(0o700).create(dir).map_err(|e| dir_err(e.to_string()))?;
        let meta = std::fs::symlink_metadata(dir).map_err(|e| dir_err(e.to_string()))?;
        if !meta.is_dir() {
            return Err(dir_err("not a folder (a symlink is not accepted)".into()));
        }
        if meta.uid() != nix::unistd::getuid().as_raw() || meta.mode() & 0o022 != 0 {
            return Err(dir_err("the folder must be owned by this user and writable by no one else".into()));
        }
        let path = dir.join(format!("launch-{:016x}.lock", fnv1a64(canonical.as_os_str().as_bytes())));
        let lock_err = |message: String| LaunchError::Lock { lock: path.clone(), message };
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .mode(0o600)
            .custom_flags((OFlag::O_NOFOLLOW | OFlag::O_NONBLOCK).bits())
            .open(&path)
            .map_err(|e| lock_err(e.to_string()))?;
        if !file.metadata().map_err(|e| lock_err(e.to_string()))?.is_file() {
            return Err(lock_err("not a regular file".into()));
        }
        let mut file = match Flock::lock(file, FlockArg::LockExclusiveNonblock) {
            Ok(locked) => locked,
            Err((mut file, Errno::EWOULDBLOCK)) => {
                let mut text = String::new();
                let _ = (&mut file).take(256).read_to_string(&mut text);
                let pid = text.lines().next().and_then(|l| l.trim().parse::<u32>().ok());
                return Err(LaunchError::AlreadyRunning { file: canonical, pid, lock: path });
            }
            Err((_, errno)) => return Err(lock_err(format!("flock: {errno}"))),
        };
        // Ours now: record who holds it, for the error a second launch prints.
        let record = format!("{}\n{}\n", std::process::id(), canonical.display());
        file.set_len(0).and_then(|()| file.write_all(record.as_bytes())).map_err(|e| lock_err(e.to_string()))?;
        Ok(LaunchLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// What happened to one node during a launch.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NodeReport {
    /// Node name.
    pub name: String,
    /// Times it was started.
    pub starts: u32,
    /// Exit codes seen (None = killed by a signal).
    pub exits: Vec<Option<i32>>,
    /// True when it was given up on (max_restarts).
    pub abandoned: bool,
}

struct Running {
    spec: NodeSpec,
    exe: PathBuf,
    child: Option<Child>,
    report: NodeReport,
    started_at: Instant,
    restart_at: Option<Instant>,
    consecutive: u32,
}

/// Runs in the forked child before `exec`: asks for SIGTERM when the launcher (`parent`) dies,
/// then checks that it has not died already (the race between `fork` and `prctl`). Only system
/// calls, no allocation: safe between `fork` and `exec`.
fn die_with_parent(parent: Pid) -> std::io::Result<()> {
    nix::sys::prctl::set_pdeathsig(Signal::SIGTERM).map_err(|e| std::io::Error::from_raw_os_error(e as i32))?;
    if nix::unistd::getppid() != parent {
        return Err(std::io::Error::from_raw_os_error(Errno::ESRCH as i32));
    }
    Ok(())
}

fn spawn(r: &mut Running, log: &Arc<dyn Fn(&str, &str) + Send + Sync>) -> std::io::Result<()> {
    let mut cmd = command_for(&r.spec, &r.exe);
    cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    // Its own process group: a terminal's Ctrl-C reaches the launcher only, which stops the
    // nodes in order, and a stop signal reaches whatever the node started itself.
    cmd.process_group(0);
    let parent = nix::unistd::getpid();
    // SAFETY: the closure runs between fork and exec and only makes async-signal-safe system
    // calls (prctl, getppid); it allocates nothing and takes no lock.
    unsafe {
        cmd.pre_exec(move || die_with_parent(parent));
    }
    let mut child = cmd.spawn()?;
    let stdout = child.stdout.take().map(|s| Box::new(s) as Box<dyn Read + Send>);
    let stderr = child.stderr.take().map(|s| Box::new(s) as Box<dyn Read + Send>);
    for stream in [stdout, stderr].into_iter().flatten() {
        let (name, log) = (r.spec.name.clone(), log.clone());
        std::thread::spawn(move || {
            for line in BufReader::new(stream).lines().map_while(Result::ok) {
                log(&name, &line);
            }
        });
    }
    r.report.starts += 1;
    r.started_at = Instant::now();
    r.child = Some(child);
    Ok(())
}

/// Sends `signal` to the node's process group (the node and what it started), falling back to
/// the node alone.
fn signal_node(child: &Child, signal: Signal) -> nix::Result<()> {
    let pid = Pid::from_raw(child.id() as i32);
    killpg(pid, signal).or_else(|_| kill(pid, signal))
}

fn terminate(child: &mut Child) {
    // SIGTERM lets the node shut down cleanly (the kit handles it); kill() is the fallback.
    if signal_node(child, Signal::SIGTERM).is_err() {
        let _ = child.kill();
    }
}

/// A node that ended a run or failed to start: counts it and decides what comes next. Returns
/// the error that stops the launch when the node is exhausted and says `on_exhausted: stop`.
fn after_exit(r: &mut Running, policy: &RestartPolicy, what: &str, log: &dyn Fn(&str, &str)) -> Option<(u32, String)> {
    let ran = r.started_at.elapsed().as_secs_f64();
    if ran >= policy.stable_after_s {
        r.consecutive = 0;
    }
    r.consecutive += 1;
    if !r.spec.respawn {
        log(&r.spec.name, &format!("[launch] {what}; respawn is off: not restarting"));
        return None;
    }
    if policy.max_restarts > 0 && r.consecutive > policy.max_restarts {
        r.report.abandoned = true;
        let times = r.consecutive;
        let head = format!("[launch] {what}, {times} times in a row");
        return match r.spec.on_exhausted {
            OnExhausted::Stop => {
                let line = format!("{head}: max_restarts reached, stopping the launch");
                log(&r.spec.name, &line);
                Some((times, what.to_string()))
            }
            OnExhausted::Continue => {
                let line = format!("{head}: giving up on this node (on_exhausted: continue)");
                log(&r.spec.name, &line);
                None
            }
        };
    }
    let delay = policy.backoff(r.consecutive);
    log(&r.spec.name, &format!("[launch] {what} after {ran:.1} s; restarting in {:.1} s", delay.as_secs_f64()));
    r.restart_at = Instant::now().checked_add(delay);
    None
}

fn exit_text(status: ExitStatus) -> String {
    format!("exited with {status}")
}

/// Runs the enabled nodes until `stop` is set or none is left, restarting crashed ones; then
/// stops them all. `log(node, line)` receives every output line of every node.
///
/// A node that exhausts `max_restarts` with `on_exhausted: stop` ends the launch with
/// [`LaunchError::Exhausted`] (the others stopped, their reports inside). Each node gets SIGTERM
/// when the thread that called this function dies, so call it from a thread that lives as long
/// as the launch (the launcher's main thread).
pub fn supervise(
    lf: &LaunchFile,
    beside: Option<&Path>,
    stop: Arc<AtomicBool>,
    log: Arc<dyn Fn(&str, &str) + Send + Sync>,
) -> Result<Vec<NodeReport>, LaunchError> {
    let mut running = Vec::new();
    for spec in lf.nodes.iter().filter(|n| n.enabled) {
        let exe = find_executable(&spec.executable, beside)
            .ok_or_else(|| LaunchError::NotFound { node: spec.name.clone(), executable: spec.executable.clone() })?;
        running.push(Running {
            spec: spec.clone(),
            exe,
            child: None,
            report: NodeReport { name: spec.name.clone(), ..NodeReport::default() },
            started_at: Instant::now(),
            restart_at: Some(Instant::now()),
            consecutive: 0,
        });
    }
    let policy = lf.restart;
    let mut exhausted: Option<(String, u32, String)> = None;
    while !stop.load(Ordering::SeqCst) && exhausted.is_none() {
        for r in &mut running {
            if let Some(child) = r.child.as_mut() {
                if let Ok(Some(status)) = child.try_wait() {
                    r.child = None;
                    r.report.exits.push(status.code());
                    if let Some((n, last)) = after_exit(r, &policy, &exit_text(status), &*log) {
                        exhausted = Some((r.spec.name.clone(), n, last));
                        break;
                    }
                }
            }
            if r.child.is_none() && r.restart_at.is_some_and(|t| Instant::now() >= t) {
                r.restart_at = None;
                if let Err(e) = spawn(r, &log) {
                    let what = format!("cannot start {}: {e}", r.exe.display());
                    r.started_at = Instant::now();
                    if let Some((n, last)) = after_exit(r, &policy, &what, &*log) {
                        exhausted = Some((r.spec.name.clone(), n, last));
                        break;
                    }
                }
            }
        }
        if exhausted.is_none() && running.iter().all(|r| r.child.is_none() && r.restart_at.is_none()) {
            log("launch", "[launch] no node is running or due to restart: the launch is over");
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    for r in &mut running {
        if let Some(child) = r.child.as_mut() {
            terminate(child);
        }
    }
    let deadline = Instant::now().checked_add(secs(policy.stop_timeout_s)).unwrap_or_else(Instant::now);
    for r in &mut running {
        if let Some(mut child) = r.child.take() {
            loop {
                match child.try_wait() {
                    Ok(Some(status)) => {
                        r.report.exits.push(status.code());
                        break;
                    }
                    Ok(None) if Instant::now() < deadline => std::thread::sleep(Duration::from_millis(20)),
                    _ => {
                        log(&r.spec.name, "[launch] did not stop in time; killing");
                        if signal_node(&child, Signal::SIGKILL).is_err() {
                            let _ = child.kill();
                        }
                        let _ = child.wait().map(|s| r.report.exits.push(s.code()));
                        break;
                    }
                }
            }
        }
    }
    let reports: Vec<NodeReport> = running.into_iter().map(|r| r.report).collect();
    match exhausted {
        Some((node, exits, last)) => {
            Err(LaunchError::Exhausted { node, exits, max_restarts: policy.max_restarts, last, reports })
        }
        None => Ok(reports),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    type Lines = Arc<Mutex<Vec<(String, String)>>>;

    fn spec(name: &str, script: &str) -> NodeSpec {
        NodeSpec {
            name: name.into(),
            executable: "/bin/sh".into(),
            params_file: None,
            parameters: Default::default(),
            remappings: Default::default(),
            args: vec!["-c".into(), script.into(), "sh".into()],
            enabled: true,
            respawn: true,
            on_exhausted: OnExhausted::Stop,
        }
    }

    fn fast_policy(max_restarts: u32) -> RestartPolicy {
        RestartPolicy {
            initial_backoff_s: 0.05,
            max_backoff_s: 0.2,
            stable_after_s: 30.0,
            max_restarts,
            stop_timeout_s: 2.0,
        }
    }

    /// A stop flag that a watchdog sets after a generous deadline, so a broken supervisor fails
    /// the test instead of hanging it.
    fn stop_flag_with_watchdog() -> Arc<AtomicBool> {
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_secs(120));
            s.store(true, Ordering::SeqCst);
        });
        stop
    }

    fn collecting_log(lines: &Lines) -> Arc<dyn Fn(&str, &str) + Send + Sync> {
        let l = lines.clone();
        Arc::new(move |n: &str, line: &str| l.lock().unwrap().push((n.into(), line.into())))
    }

    #[test]
    fn crashed_node_restarts_with_backoff_and_all_stop() {
        let mut crasher = spec("crasher", "echo up; exit 3");
        crasher.on_exhausted = OnExhausted::Continue;
        let lf = LaunchFile {
            nodes: vec![crasher, spec("sleeper", "echo \"args: $*\"; exec sleep 30")],
            restart: fast_policy(3),
        };
        let stop = Arc::new(AtomicBool::new(false));
        let lines: Lines = Default::default();
        let stopper = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(1500));
            stopper.store(true, Ordering::SeqCst);
        });
        let t0 = Instant::now();
        let reports = supervise(&lf, None, stop, collecting_log(&lines)).unwrap();
        assert!(t0.elapsed() < Duration::from_secs(5), "stop took too long");
        assert_eq!(reports[0].starts, 4, "first start + 3 restarts: {:?}", reports[0]);
        assert!(reports[0].abandoned);
        assert_eq!(reports[0].exits.iter().filter(|e| **e == Some(3)).count(), 4);
        assert_eq!(reports[1].starts, 1);
        assert_eq!(reports[1].exits, vec![None], "sleeper stopped by SIGTERM");
        let lines = lines.lock().unwrap();
        assert!(lines.iter().any(|(n, l)| n == "crasher" && l == "up"));
        let args =
            lines.iter().find(|(n, l)| n == "sleeper" && l.starts_with("args:")).map(|(_, l)| l.clone()).unwrap();
        assert!(args.contains("--ros-args -r __node:=sleeper"), "{args}");
    }

    #[test]
    fn launch_exhausted_restarts_stop_the_whole_launch() {
        let lf = LaunchFile {
            nodes: vec![spec("crasher", "exit 4"), spec("sleeper", "exec sleep 60")],
            restart: fast_policy(2),
        };
        let lines: Lines = Default::default();
        let stop = stop_flag_with_watchdog();
        let err = supervise(&lf, None, stop.clone(), collecting_log(&lines)).unwrap_err();
        assert!(!stop.load(Ordering::SeqCst), "the launch ended only because of the watchdog");
        let LaunchError::Exhausted { node, exits, max_restarts, last, reports } = &err else {
            panic!("expected Exhausted, got {err}");
        };
        assert_eq!((node.as_str(), *exits, *max_restarts), ("crasher", 3, 2));
        assert!(last.contains("exit status: 4"), "{last}");
        assert_eq!(reports[0].starts, 3, "first start + 2 restarts: {:?}", reports[0]);
        assert!(reports[0].abandoned);
        assert_eq!(reports[1].starts, 1);
        assert_eq!(reports[1].exits, vec![None], "the healthy node was stopped by SIGTERM");
        let msg = err.to_string();
        assert!(msg.contains("node crasher") && msg.contains("on_exhausted: continue"), "{msg}");
    }

    #[test]
    fn launch_on_exhausted_continue_keeps_the_others_running() {
        let mut crasher = spec("crasher", "exit 5");
        crasher.on_exhausted = OnExhausted::Continue;
        let lf = LaunchFile { nodes: vec![crasher, spec("sleeper", "exec sleep 60")], restart: fast_policy(1) };
        let lines: Lines = Default::default();
        let stop = stop_flag_with_watchdog();
        // Stop once the crasher has been given up on: the sleeper must still be running then.
        let (l, s) = (lines.clone(), stop.clone());
        let log: Arc<dyn Fn(&str, &str) + Send + Sync> = Arc::new(move |n: &str, line: &str| {
            if n == "crasher" && line.contains("giving up on this node") {
                s.store(true, Ordering::SeqCst);
            }
            l.lock().unwrap().push((n.into(), line.into()));
        });
        let reports = supervise(&lf, None, stop, log).unwrap();
        assert_eq!(reports[0].starts, 2, "{:?}", reports[0]);
        assert!(reports[0].abandoned);
        assert_eq!(reports[1].starts, 1, "the sleeper was never restarted: {:?}", reports[1]);
        assert_eq!(reports[1].exits, vec![None], "the sleeper ran until the stop");
        assert!(!lines.lock().unwrap().iter().any(|(_, l)| l.contains("stopping the launch")));
    }

    #[test]
    fn launch_ends_when_no_node_is_left() {
        let mut once = spec("once", "exit 0");
        once.respawn = false;
        let lf = LaunchFile { nodes: vec![once], restart: fast_policy(0) };
        let lines: Lines = Default::default();
        let stop = stop_flag_with_watchdog();
        let reports = supervise(&lf, None, stop.clone(), collecting_log(&lines)).unwrap();
        assert!(!stop.load(Ordering::SeqCst), "ended by the watchdog, not by itself");
        assert_eq!(reports[0].exits, vec![Some(0)]);
        assert!(!reports[0].abandoned);
    }

    #[test]
    fn launch_unstartable_node_is_exhausted_too() {
        let dir = tempfile::tempdir().unwrap();
        let not_exe = dir.path().join("not-executable");
        std::fs::write(&not_exe, "data").unwrap();
        let mut s = spec("broken", "");
        s.executable = not_exe.display().to_string();
        s.args.clear();
        let lf = LaunchFile { nodes: vec![s], restart: fast_policy(2) };
        let stop = stop_flag_with_watchdog();
        let err = supervise(&lf, None, stop, collecting_log(&Default::default())).unwrap_err();
        let LaunchError::Exhausted { node, last, reports, .. } = &err else { panic!("{err}") };
        assert_eq!(node, "broken");
        assert!(last.contains("cannot start"), "{last}");
        assert_eq!(reports[0].starts, 0);
    }

    #[test]
    fn backoff_doubles_up_to_the_cap() {
        let p = RestartPolicy { initial_backoff_s: 0.5, max_backoff_s: 3.0, ..RestartPolicy::default() };
        let b: Vec<f64> = (1..=5).map(|n| p.backoff(n).as_secs_f64()).collect();
        assert_eq!(b, vec![0.5, 1.0, 2.0, 3.0, 3.0]);
        let wild = RestartPolicy { initial_backoff_s: f64::INFINITY, max_backoff_s: f64::NAN, ..p };
        assert_eq!(wild.backoff(3), Duration::from_secs_f64(MAX_POLICY_S), "clamped, no panic");
    }

    #[test]
    fn launch_file_parses_and_resolves_params_files() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("robot.yaml");
        let text = "o3dsim_launch:\n  nodes:\n\
            \x20   - name: map_server\n      executable: map_server\n      params_file: map_server.yaml\n\
            \x20     parameters: {map_path: /tmp/m.o3dsim, top_k: 3}\n      remappings: {/map: /o3dsim/map}\n\
            \x20   - name: llm_bridge\n      executable: llm_bridge\n      on_exhausted: continue\n\
            \x20     parameters: {map_path: ../bags/m.o3dsim, start_pose: [1.5, 2.0, 0.5]}\n";
        std::fs::write(&f, text).unwrap();
        let lf = LaunchFile::load(&f).unwrap();
        assert_eq!(lf.nodes[0].params_file.as_deref(), Some(dir.path().join("map_server.yaml").as_path()));
        assert_eq!((lf.nodes[0].on_exhausted, lf.nodes[1].on_exhausted), (OnExhausted::Stop, OnExhausted::Continue));
        let cmd = command_for(&lf.nodes[0], Path::new("/bin/true"));
        let args: Vec<String> = cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
        assert!(
            args.contains(&"map_path:=/tmp/m.o3dsim".to_string())
                && args.contains(&"top_k:=3".to_string())
                && args.contains(&"/map:=/o3dsim/map".to_string()),
            "{args:?}"
        );
        // Relative *_path parameters resolve against the launch file; lists stay one flow value.
        let args: Vec<String> = command_for(&lf.nodes[1], Path::new("/bin/true"))
            .get_args()
            .map(|a| a.to_string_lossy().into_owned())
            .collect();
        let rel = format!("map_path:={}", dir.path().join("../bags/m.o3dsim").display());
        assert!(args.contains(&rel) && args.contains(&"start_pose:=[1.5,2.0,0.5]".to_string()), "{args:?}");
        let (ros, _) =
            crate::params::RosArgs::parse(std::iter::once("llm_bridge".to_string()).chain(args.iter().cloned()))
                .unwrap();
        let p = crate::params::Params::load(&ros, "/", "llm_bridge").unwrap();
        assert_eq!(p.get::<[f64; 3]>("start_pose", [0.0; 3]).unwrap(), [1.5, 2.0, 0.5]);
        assert!(LaunchFile::load(&dir.path().join("none.yaml")).is_err());
        assert!(find_executable("definitely-not-a-binary-o3dsim", None).is_none());
        assert!(find_executable("", None).is_none());
    }

    #[test]
    fn launch_file_bad_values_are_refused_with_the_key() {
        let f = Path::new("/x/launch.yaml");
        let node = "  nodes:\n    - {name: a, executable: sh}\n";
        let cases = [
            (format!("o3dsim_launch:\n{node}  restart: {{max_backoff_s: .inf}}\n"), "restart.max_backoff_s"),
            (format!("o3dsim_launch:\n{node}  restart: {{stop_timeout_s: -1}}\n"), "restart.stop_timeout_s"),
            (format!("o3dsim_launch:\n{node}  restart: {{initial_backoff_s: .nan}}\n"), "restart.initial_backoff_s"),
            (format!("o3dsim_launch:\n{node}  restart: {{max_restart: 3}}\n"), "`max_restart`"),
            ("o3dsim_launch:\n  nodes:\n    - {name: a, executable: sh, on_exhasted: stop}\n".into(), "on_exhasted"),
            ("o3dsim_launch:\n  nodes:\n    - {name: a, executable: sh, on_exhausted: maybe}\n".into(), "maybe"),
            (format!("o3dsim_launch:\n{node}{}", &node[9..]), "twice"),
            ("o3dsim_launch:\n  nodes:\n    - {name: 'a b', executable: sh}\n".into(), "not a ROS name"),
            ("o3dsim_launch:\n  nodes:\n    - {name: '', executable: sh}\n".into(), "not a ROS name"),
            ("other: 1\n".into(), "no `o3dsim_launch:` section"),
            ("o3dsim_launch: [1, 2]\n".into(), "o3dsim_launch:"),
        ];
        for (text, needle) in cases {
            let err = LaunchFile::parse(&text, f).expect_err(&text).to_string();
            assert!(err.starts_with("/x/launch.yaml: ") && err.contains(needle), "{text:?} -> {err}");
        }
        // A partial restart policy keeps the defaults for the rest.
        let lf = LaunchFile::parse(&format!("o3dsim_launch:\n{node}  restart: {{max_restarts: 3}}\n"), f).unwrap();
        assert_eq!(lf.restart, RestartPolicy { max_restarts: 3, ..RestartPolicy::default() });
    }

    #[test]
    fn launch_file_that_is_not_a_file_is_refused() {
        let err = LaunchFile::load(Path::new("/dev/zero")).unwrap_err().to_string();
        assert!(err.contains("not a regular file"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let big = dir.path().join("big.yaml");
        std::fs::write(&big, vec![b'#'; MAX_LAUNCH_FILE_BYTES as usize + 1]).unwrap();
        let err = LaunchFile::load(&big).unwrap_err().to_string();
        assert!(err.contains("larger than"), "{err}");
    }

    #[test]
    fn launch_lock_refuses_a_second_launch_of_the_same_file() {
        let dir = tempfile::tempdir().unwrap();
        let runtime = dir.path().join("run");
        let file = dir.path().join("robot.yaml");
        std::fs::write(&file, "o3dsim_launch: {nodes: []}\n").unwrap();
        let first = LaunchLock::acquire_in(&runtime, &file).unwrap();
        assert!(first.path().starts_with(&runtime));
        // Another spelling of the same file maps to the same lock.
        let other_spelling = dir.path().join(".").join("robot.yaml");
        let err = LaunchLock::acquire_in(&runtime, &other_spelling).unwrap_err();
        let LaunchError::AlreadyRunning { pid, lock, .. } = &err else { panic!("{err}") };
        assert_eq!(*pid, Some(std::process::id()));
        assert_eq!(lock, first.path());
        assert!(err.to_string().contains(&format!("pid {}", std::process::id())), "{err}");
        // A different launch file is independent.
        let other = dir.path().join("demo.yaml");
        std::fs::write(&other, "o3dsim_launch: {nodes: []}\n").unwrap();
        let second = LaunchLock::acquire_in(&runtime, &other).unwrap();
        assert_ne!(second.path(), first.path());
        drop(first);
        LaunchLock::acquire_in(&runtime, &file).expect("free again once the first launch is over");
        let mode = std::fs::metadata(&runtime).unwrap().mode() & 0o777;
        assert_eq!(mode, 0o700, "runtime folder is private");
    }

    #[test]
    fn launch_lock_refuses_a_shared_or_symlinked_folder() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("robot.yaml");
        std::fs::write(&file, "o3dsim_launch: {nodes: []}\n").unwrap();
        let open = dir.path().join("open");
        std::fs::create_dir(&open).unwrap();
        std::fs::set_permissions(&open, std::os::unix::fs::PermissionsExt::from_mode(0o777)).unwrap();
        let err = LaunchLock::acquire_in(&open, &file).unwrap_err().to_string();
        assert!(err.contains("writable by no one else"), "{err}");
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(dir.path(), &link).unwrap();
        let err = LaunchLock::acquire_in(&link, &file).unwrap_err().to_string();
        assert!(err.contains("symlink"), "{err}");
    }

    /// Set by the SIGKILL test: the launch file the helper process supervises.
    const HELPER_ENV: &str = "O3DSIM_LAUNCH_TEST_SUPERVISE";

    /// Not a test: the supervisor process that `launch_sigkill_of_the_supervisor_stops_its_nodes`
    /// starts (this test binary, running only this function) and then kills.
    #[test]
    #[ignore = "helper process of launch_sigkill_of_the_supervisor_stops_its_nodes"]
    fn launch_helper_supervisor() {
        let Some(file) = std::env::var_os(HELPER_ENV) else {
            return;
        };
        let lf = LaunchFile::load(Path::new(&file)).unwrap();
        let _ = supervise(&lf, None, Arc::new(AtomicBool::new(false)), Arc::new(|_: &str, _: &str| {}));
    }

    /// True while `pid` is a live process (a zombie waiting for a reaper counts as gone).
    fn alive(pid: i32) -> bool {
        match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
            // The state follows the parenthesised command name.
            Ok(stat) => stat.rsplit_once(')').is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
            Err(_) => false,
        }
    }

    fn poll_until(deadline_s: u64, mut done: impl FnMut() -> bool) -> bool {
        let end = Instant::now() + Duration::from_secs(deadline_s);
        while Instant::now() < end {
            if done() {
                return true;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        done()
    }

    #[test]
    fn launch_sigkill_of_the_supervisor_stops_its_nodes() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path().display();
        let file = dir.path().join("launch.yaml");
        let node = |n: &str| {
            let script = format!("echo $$ > {d}/{n}.pid.tmp && mv {d}/{n}.pid.tmp {d}/{n}.pid; exec sleep 600");
            format!("    - {{name: {n}, executable: /bin/sh, args: [-c, '{script}', sh]}}\n")
        };
        std::fs::write(&file, format!("o3dsim_launch:\n  nodes:\n{}{}", node("a"), node("b"))).unwrap();
        let exe = std::env::current_exe().unwrap();
        let mut helper = Command::new(exe)
            .args(["--exact", "launch::tests::launch_helper_supervisor", "--ignored", "--test-threads=1"])
            .env(HELPER_ENV, &file)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap();
        let pid_of =
            |n: &str| std::fs::read_to_string(dir.path().join(format!("{n}.pid"))).ok()?.trim().parse::<i32>().ok();
        let started = poll_until(60, || pid_of("a").is_some() && pid_of("b").is_some());
        let pids: Vec<i32> = ["a", "b"].iter().filter_map(|n| pid_of(n)).collect();
        if !started {
            let _ = helper.kill();
            panic!("the helper supervisor did not start both nodes: {pids:?}");
        }
        assert!(pids.iter().all(|p| alive(*p)), "nodes run under the supervisor");
        // Each node leads its own process group.
        for p in &pids {
            assert_eq!(nix::unistd::getpgid(Some(Pid::from_raw(*p))).unwrap(), Pid::from_raw(*p));
        }
        helper.kill().unwrap(); // SIGKILL: no handler, no cleanup in the supervisor.
        helper.wait().unwrap();
        let gone = poll_until(30, || pids.iter().all(|p| !alive(*p)));
        if !gone {
            for p in &pids {
                let _ = kill(Pid::from_raw(*p), Signal::SIGKILL);
            }
        }
        assert!(gone, "nodes {pids:?} outlived the SIGKILLed supervisor");
    }
}
