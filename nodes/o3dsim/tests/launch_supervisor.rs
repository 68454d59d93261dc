//! `o3dsim launch` as a process: its nodes die with it (even on SIGKILL), a second launch of the
//! same file is refused while one runs, and a node that exhausts its restarts fails the launch
//! unless it says `on_exhausted: continue`. The nodes are `sh` scripts: no DDS is opened.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// A process killed when dropped (so a failing test leaves no launcher behind).
struct Child(std::process::Child);

impl Drop for Child {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A node line for a launch file: `sh -c script`.
fn node(name: &str, extra: &str, script: &str) -> String {
    format!("    - {{name: {name}, executable: /bin/sh, args: [-c, '{script}', sh]{extra}}}\n")
}

/// A script that records its pid in `<dir>/<name>.pid` (atomically), then sleeps.
fn pid_then_sleep(dir: &Path, name: &str) -> String {
    let d = dir.display();
    format!("echo $$ > {d}/{name}.tmp && mv {d}/{name}.tmp {d}/{name}.pid; exec sleep 600")
}

fn write_launch(dir: &Path, restart: &str, nodes: &[String]) -> std::path::PathBuf {
    let file = dir.join("launch.yaml");
    let text = format!("o3dsim_launch:\n  restart: {{{restart}}}\n  nodes:\n{}", nodes.concat());
    std::fs::write(&file, text).expect("write launch file");
    file
}

fn launch(file: &Path) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_o3dsim"));
    cmd.arg("launch").arg(file).stdin(Stdio::null());
    cmd
}

fn pid_of(dir: &Path, name: &str) -> Option<i32> {
    std::fs::read_to_string(dir.join(format!("{name}.pid"))).ok()?.trim().parse().ok()
}

/// True while `pid` is a live process (a zombie waiting for a reaper counts as gone).
fn alive(pid: i32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // The state follows the parenthesised command name.
        Ok(stat) => stat.rsplit_once(')').is_some_and(|(_, rest)| !rest.trim_start().starts_with(['Z', 'X'])),
        Err(_) => false,
    }
}

/// Polls `done` until it holds or a generous deadline passes; returns its last value.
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

fn wait_for_pids(dir: &Path, names: &[&str]) -> Vec<i32> {
    let started = poll_until(60, || names.iter().all(|n| pid_of(dir, n).is_some()));
    assert!(started, "the launcher did not start {names:?}");
    names.iter().filter_map(|n| pid_of(dir, n)).collect()
}

fn kill_all(pids: &[i32]) {
    for p in pids {
        let _ = Command::new("kill").args(["-KILL", &p.to_string()]).status();
    }
}

#[test]
fn sigkill_of_the_launcher_stops_every_node() {
    let dir = tempfile::tempdir().expect("tempdir");
    let nodes = [node("a", "", &pid_then_sleep(dir.path(), "a")), node("b", "", &pid_then_sleep(dir.path(), "b"))];
    let file = write_launch(dir.path(), "", &nodes);
    let mut launcher = Child(launch(&file).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("o3dsim launch"));
    let pids = wait_for_pids(dir.path(), &["a", "b"]);
    assert!(pids.iter().all(|p| alive(*p)), "{pids:?}");
    launcher.0.kill().expect("SIGKILL the launcher");
    launcher.0.wait().expect("wait");
    let gone = poll_until(30, || pids.iter().all(|p| !alive(*p)));
    if !gone {
        kill_all(&pids);
    }
    assert!(gone, "nodes {pids:?} outlived the SIGKILLed launcher");
}

#[test]
fn second_launch_of_the_same_file_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = write_launch(dir.path(), "", &[node("a", "", &pid_then_sleep(dir.path(), "a"))]);
    let mut first = Child(launch(&file).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("o3dsim launch"));
    let pids = wait_for_pids(dir.path(), &["a"]);
    // The same file by another path.
    let same = dir.path().join(".").join("launch.yaml");
    let second = launch(&same).output().expect("second o3dsim launch");
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert!(!second.status.success(), "second launch ran: {stderr}");
    let holder = format!("already being launched by pid {}", first.0.id());
    assert!(stderr.contains(&holder), "{stderr}");
    assert!(pid_of(dir.path(), "a") == Some(pids[0]), "the second launch started a node");
    // Ctrl-C ends the first launch cleanly, and the file can be launched again.
    let sent = Command::new("kill").args(["-INT", &first.0.id().to_string()]).status().expect("kill(1)");
    assert!(sent.success());
    let status = first.0.wait().expect("wait");
    assert!(status.success(), "{status}");
    assert!(poll_until(30, || !alive(pids[0])), "node survived the stop");
    let again = launch(&file).arg("--duration-s").arg("0.5").output().expect("third o3dsim launch");
    assert!(again.status.success(), "{}", String::from_utf8_lossy(&again.stderr));
}

#[test]
fn exhausted_restarts_fail_the_launch() {
    let dir = tempfile::tempdir().expect("tempdir");
    let restart = "initial_backoff_s: 0.05, max_backoff_s: 0.1, max_restarts: 2";
    let nodes = [node("crasher", "", "exit 7"), node("sleeper", "", &pid_then_sleep(dir.path(), "sleeper"))];
    let file = write_launch(dir.path(), restart, &nodes);
    // --duration-s is only a backstop: a launcher that ignored the exhaustion would end there,
    // successfully, and fail the exit-code assertion below.
    let out = launch(&file).args(["--duration-s", "120"]).output().expect("o3dsim launch");
    let (stdout, stderr) = (String::from_utf8_lossy(&out.stdout), String::from_utf8_lossy(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{stdout}\n{stderr}");
    assert!(stderr.contains("node crasher exited 3 times in a row (max_restarts 2)"), "{stderr}");
    assert!(stderr.contains("exit status: 7"), "{stderr}");
    assert!(
        stdout.contains("[launch] crasher: started 3 time(s), exits [Some(7), Some(7), Some(7)], abandoned"),
        "{stdout}"
    );
    assert!(stdout.contains("[launch] sleeper: started 1 time(s), exits [None]"), "{stdout}");
    let sleeper = pid_of(dir.path(), "sleeper").expect("sleeper pid");
    assert!(poll_until(30, || !alive(sleeper)), "the healthy node was left running");
}

#[test]
fn on_exhausted_continue_keeps_the_launch_going() {
    let dir = tempfile::tempdir().expect("tempdir");
    let restart = "initial_backoff_s: 0.05, max_backoff_s: 0.1, max_restarts: 2";
    // The waiter runs until the test creates `done`, then ends (respawn off): with the crasher
    // given up on, no node is left and the launch ends by itself, successfully.
    let d = dir.path().display();
    let waiter = format!("echo $$ > {d}/waiter.pid; while [ ! -e {d}/done ]; do sleep 0.05; done");
    let nodes = [node("crasher", ", on_exhausted: continue", "exit 5"), node("waiter", ", respawn: false", &waiter)];
    let file = write_launch(dir.path(), restart, &nodes);
    let mut child = Child(
        launch(&file)
            .args(["--duration-s", "120"])
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .expect("launch"),
    );
    let mut lines = BufReader::new(child.0.stdout.take().expect("stdout")).lines().map_while(Result::ok);
    let gave_up = lines.by_ref().find(|l| l.contains("giving up on this node"));
    assert!(gave_up.is_some_and(|l| l.contains("crasher")), "no give-up line");
    assert!(matches!(child.0.try_wait(), Ok(None)), "the launch ended when the crasher gave up");
    let waiter_pid = wait_for_pids(dir.path(), &["waiter"])[0];
    assert!(alive(waiter_pid), "the other node was stopped");
    std::fs::write(dir.path().join("done"), "").expect("touch done");
    let rest: Vec<String> = lines.collect();
    let status = child.0.wait().expect("wait");
    assert!(status.success(), "{status}: {rest:?}");
    assert!(rest.iter().any(|l| l.contains("crasher: started 3 time(s)") && l.ends_with("abandoned")), "{rest:?}");
    assert!(rest.iter().any(|l| l.contains("waiter: started 1 time(s), exits [Some(0)]")), "{rest:?}");
}
