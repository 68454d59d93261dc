//! A small process supervisor for the node suite (`o3dsim launch`): starts each node as its own
//! process with its parameters, prefixes its log lines with the node name, restarts a crashed
//! node with exponential backoff, and stops everything (SIGTERM, then SIGKILL after a grace
//! period) on request.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// One node of a launch file.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct NodeSpec {
    /// Name used for log prefixes and `__node:=`.
    pub name: String,
    /// Executable: a path, or a name looked up beside the launcher, then on `PATH`.
    pub executable: String,
    /// `--params-file` passed to the node (relative to the launch file), if any.
    #[serde(default)]
    pub params_file: Option<PathBuf>,
    /// Parameter overrides, `key: value`, passed as `-p key:=value`.
    #[serde(default)]
    pub parameters: std::collections::BTreeMap<String, serde_yaml::Value>,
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
}

fn yes() -> bool {
    true
}

/// A launch file: `o3dsim_launch: {nodes: [...], restart: {...}}`.
#[derive(Debug, Clone, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct LaunchFile {
    /// The nodes, started in order.
    pub nodes: Vec<NodeSpec>,
    /// Restart policy.
    #[serde(default)]
    pub restart: RestartPolicy,
}

/// Exponential backoff for crashed nodes.
#[derive(Debug, Clone, Copy, PartialEq, serde::Deserialize, serde::Serialize)]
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

impl RestartPolicy {
    /// Delay before restart number `n` (1-based).
    pub fn backoff(&self, n: u32) -> Duration {
        let s = self.initial_backoff_s * 2f64.powi(n.saturating_sub(1).min(30) as i32);
        Duration::from_secs_f64(s.min(self.max_backoff_s).max(0.0))
    }
}

/// Why a launch could not start.
#[derive(Debug, thiserror::Error)]
pub enum LaunchError {
    /// The launch file could not be read or parsed.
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
}

impl LaunchFile {
    /// Reads `o3dsim_launch:` from a YAML file (other top-level keys, such as node parameters,
    /// may share the file).
    pub fn load(path: &Path) -> Result<Self, LaunchError> {
        let err = |message: String| LaunchError::File { path: path.to_owned(), message };
        let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
        let doc: serde_yaml::Value = serde_yaml::from_str(&text).map_err(|e| err(e.to_string()))?;
        let section = doc.get("o3dsim_launch").cloned().ok_or_else(|| err("no `o3dsim_launch:` section".into()))?;
        let mut lf: LaunchFile = serde_yaml::from_value(section).map_err(|e| err(e.to_string()))?;
        let base = path.parent().unwrap_or(Path::new("."));
        for n in &mut lf.nodes {
            if let Some(p) = &n.params_file {
                if p.is_relative() {
                    n.params_file = Some(base.join(p));
                }
            }
            // `*_path` / `*_dir` parameters given here are relative to this file too.
            for (k, v) in n.parameters.iter_mut() {
                if let serde_yaml::Value::String(s) = v {
                    if (k.ends_with("_path") || k.ends_with("_dir")) && !s.is_empty() && Path::new(s.as_str()).is_relative() {
                        *v = serde_yaml::Value::String(base.join(s.as_str()).display().to_string());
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
    let candidates = beside.map(|b| b.join(name)).into_iter().chain(std::env::var_os("PATH").into_iter().flat_map(|paths| std::env::split_paths(&paths).map(|d| d.join(name)).collect::<Vec<_>>()));
    candidates.into_iter().find(|c| c.is_file())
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
            serde_yaml::Value::String(s) => s.clone(),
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

fn spawn(r: &mut Running, log: &Arc<dyn Fn(&str, &str) + Send + Sync>) -> std::io::Result<()> {
    let mut cmd = command_for(&r.spec, &r.exe);
    cmd.stdin(Stdio::null()).stdout(Stdio::piped()).stderr(Stdio::piped());
    let mut child = cmd.spawn()?;
    for stream in [child.stdout.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>), child.stderr.take().map(|s| Box::new(s) as Box<dyn std::io::Read + Send>)].into_iter().flatten() {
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

fn terminate(child: &mut Child) {
    // SIGTERM lets the node shut down cleanly (the kit handles it); kill() is the fallback.
    let pid = nix::unistd::Pid::from_raw(child.id() as i32);
    if nix::sys::signal::kill(pid, nix::sys::signal::Signal::SIGTERM).is_err() {
        let _ = child.kill();
    }
}

/// Runs the enabled nodes until `stop` is set, restarting crashed ones; then stops them all.
/// `log(node, line)` receives every output line of every node.
pub fn supervise(lf: &LaunchFile, beside: Option<&Path>, stop: Arc<AtomicBool>, log: Arc<dyn Fn(&str, &str) + Send + Sync>) -> Result<Vec<NodeReport>, LaunchError> {
    let mut running = Vec::new();
    for spec in lf.nodes.iter().filter(|n| n.enabled) {
        let exe = find_executable(&spec.executable, beside).ok_or_else(|| LaunchError::NotFound { node: spec.name.clone(), executable: spec.executable.clone() })?;
        running.push(Running { spec: spec.clone(), exe, child: None, report: NodeReport { name: spec.name.clone(), ..NodeReport::default() }, started_at: Instant::now(), restart_at: Some(Instant::now()), consecutive: 0 });
    }
    let policy = lf.restart;
    while !stop.load(Ordering::SeqCst) {
        for r in &mut running {
            if let Some(child) = r.child.as_mut() {
                if let Ok(Some(status)) = child.try_wait() {
                    r.child = None;
                    r.report.exits.push(status.code());
                    let ran = r.started_at.elapsed().as_secs_f64();
                    if ran >= policy.stable_after_s {
                        r.consecutive = 0;
                    }
                    r.consecutive += 1;
                    if !r.spec.respawn || (policy.max_restarts > 0 && r.consecutive > policy.max_restarts) {
                        r.report.abandoned = r.spec.respawn;
                        log(&r.spec.name, &format!("[launch] exited with {status}; not restarting"));
                    } else {
                        let delay = policy.backoff(r.consecutive);
                        log(&r.spec.name, &format!("[launch] exited with {status} after {ran:.1} s; restarting in {:.1} s", delay.as_secs_f64()));
                        r.restart_at = Some(Instant::now() + delay);
                    }
                }
            }
            if r.child.is_none() && r.restart_at.is_some_and(|t| Instant::now() >= t) {
                r.restart_at = None;
                if let Err(e) = spawn(r, &log) {
                    log(&r.spec.name, &format!("[launch] cannot start {}: {e}", r.exe.display()));
                    r.consecutive += 1;
                    r.restart_at = Some(Instant::now() + policy.backoff(r.consecutive));
                }
            }
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    for r in &mut running {
        if let Some(child) = r.child.as_mut() {
            terminate(child);
        }
    }
    let deadline = Instant::now() + Duration::from_secs_f64(policy.stop_timeout_s);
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
                        let _ = child.kill();
                        let _ = child.wait().map(|s| r.report.exits.push(s.code()));
                        break;
                    }
                }
            }
        }
    }
    Ok(running.into_iter().map(|r| r.report).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    fn spec(name: &str, script: &str) -> NodeSpec {
        NodeSpec { name: name.into(), executable: "/bin/sh".into(), params_file: None, parameters: Default::default(), remappings: Default::default(), args: vec!["-c".into(), script.into(), "sh".into()], enabled: true, respawn: true }
    }

    #[test]
    fn crashed_node_restarts_with_backoff_and_all_stop() {
        let lf = LaunchFile {
            nodes: vec![spec("crasher", "echo up; exit 3"), spec("sleeper", "echo \"args: $*\"; exec sleep 30")],
            restart: RestartPolicy { initial_backoff_s: 0.05, max_backoff_s: 0.2, stable_after_s: 30.0, max_restarts: 3, stop_timeout_s: 2.0 },
        };
        let stop = Arc::new(AtomicBool::new(false));
        let lines = Arc::new(Mutex::new(Vec::<(String, String)>::new()));
        let l2 = lines.clone();
        let stopper = stop.clone();
        std::thread::spawn(move || {
            std::thread::sleep(Duration::from_millis(1500));
            stopper.store(true, Ordering::SeqCst);
        });
        let t0 = Instant::now();
        let reports = supervise(&lf, None, stop, Arc::new(move |n: &str, l: &str| l2.lock().unwrap().push((n.into(), l.into())))).unwrap();
        assert!(t0.elapsed() < Duration::from_secs(5), "stop took too long");
        assert_eq!(reports[0].starts, 4, "first start + 3 restarts: {:?}", reports[0]);
        assert!(reports[0].abandoned);
        assert_eq!(reports[0].exits.iter().filter(|e| **e == Some(3)).count(), 4);
        assert_eq!(reports[1].starts, 1);
        assert_eq!(reports[1].exits, vec![None], "sleeper stopped by SIGTERM");
        let lines = lines.lock().unwrap();
        assert!(lines.iter().any(|(n, l)| n == "crasher" && l == "up"));
        let args = lines.iter().find(|(n, l)| n == "sleeper" && l.starts_with("args:")).map(|(_, l)| l.clone()).unwrap();
        assert!(args.contains("--ros-args -r __node:=sleeper"), "{args}");
    }

    #[test]
    fn backoff_doubles_up_to_the_cap() {
        let p = RestartPolicy { initial_backoff_s: 0.5, max_backoff_s: 3.0, ..RestartPolicy::default() };
        let b: Vec<f64> = (1..=5).map(|n| p.backoff(n).as_secs_f64()).collect();
        assert_eq!(b, vec![0.5, 1.0, 2.0, 3.0, 3.0]);
    }

    #[test]
    fn launch_file_parses_and_resolves_params_files() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("robot.yaml");
        std::fs::write(&f, "o3dsim_launch:\n  nodes:\n    - name: map_server\n      executable: map_server\n      params_file: map_server.yaml\n      parameters: {map_path: /tmp/m.o3dsim, top_k: 3}\n      remappings: {/map: /o3dsim/map}\n    - name: llm_bridge\n      executable: llm_bridge\n      parameters: {map_path: ../bags/m.o3dsim, start_pose: [1.5, 2.0, 0.5]}\n").unwrap();
        let lf = LaunchFile::load(&f).unwrap();
        assert_eq!(lf.nodes[0].params_file.as_deref(), Some(dir.path().join("map_server.yaml").as_path()));
        let cmd = command_for(&lf.nodes[0], Path::new("/bin/true"));
        let args: Vec<String> = cmd.get_args().map(|a| a.to_string_lossy().into_owned()).collect();
        assert!(args.contains(&"map_path:=/tmp/m.o3dsim".to_string()) && args.contains(&"top_k:=3".to_string()) && args.contains(&"/map:=/o3dsim/map".to_string()), "{args:?}");
        // Relative *_path parameters resolve against the launch file; lists stay one flow value.
        let args: Vec<String> = command_for(&lf.nodes[1], Path::new("/bin/true")).get_args().map(|a| a.to_string_lossy().into_owned()).collect();
        let rel = format!("map_path:={}", dir.path().join("../bags/m.o3dsim").display());
        assert!(args.contains(&rel) && args.contains(&"start_pose:=[1.5,2.0,0.5]".to_string()), "{args:?}");
        let (ros, _) = crate::params::RosArgs::parse(std::iter::once("llm_bridge".to_string()).chain(args.iter().cloned())).unwrap();
        let p = crate::params::Params::load(&ros, "/", "llm_bridge").unwrap();
        assert_eq!(p.get::<[f64; 3]>("start_pose", [0.0; 3]).unwrap(), [1.5, 2.0, 0.5]);
        assert!(LaunchFile::load(&dir.path().join("none.yaml")).is_err());
        assert!(find_executable("definitely-not-a-binary-o3dsim", None).is_none());
    }
}
