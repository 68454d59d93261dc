//! The README's two commands, `scripts/demo.sh` and `scripts/test.sh`, say what they do from
//! their first line on, without building anything here: `cargo` and `python3` are fakes first
//! on PATH that record how they were called, and the fetch scripts find their files already
//! in place in a temporary `O3DSIM_HOME`.

mod common;

use std::io::{BufRead, BufReader};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};

use common::repo_root;

/// A temp dir with fake `cargo` and `python3` that append their arguments to `calls.log` and
/// exit with `$FAKE_STATUS` (default 3); with `$FAKE_WAIT_FOR` set, `cargo` first waits for
/// that file to exist (at most ~120 s, then exits 4).
struct Sandbox {
    dir: tempfile::TempDir,
}

impl Sandbox {
    fn new() -> Sandbox {
        let dir = tempfile::tempdir().expect("tempdir");
        let bin = dir.path().join("bin");
        std::fs::create_dir_all(&bin).expect("bin dir");
        let fake = |name: &str, wait: bool| {
            let wait_loop = if wait {
                "if [ -n \"$FAKE_WAIT_FOR\" ]; then n=0; while [ ! -e \"$FAKE_WAIT_FOR\" ]; do \
                 sleep 0.1; n=$((n+1)); [ $n -gt 1200 ] && exit 4; done; fi\n"
            } else {
                ""
            };
            let text = format!(
                "#!/bin/sh\necho \"{name} $*\" >> \"$FAKE_LOG\"\n{wait_loop}echo \"   Compiling fake-{name}\" >&2\n\
                 exit \"${{FAKE_STATUS:-3}}\"\n"
            );
            let path = bin.join(name);
            std::fs::write(&path, text).expect("write fake");
            std::fs::set_permissions(&path, std::fs::Permissions::from_mode(0o755)).expect("chmod");
        };
        fake("cargo", true);
        fake("python3", false);
        // An O3DSIM_HOME where both fetch scripts find their files (links to dummies: the
        // scripts only check that they are there).
        let home = dir.path().join("home");
        std::fs::create_dir_all(home.join("onnxruntime")).expect("ort dir");
        std::fs::write(home.join("onnxruntime/libonnxruntime.so.1.32.0"), b"").expect("lib");
        let lib = home.join("onnxruntime/libonnxruntime.so");
        std::os::unix::fs::symlink("libonnxruntime.so.1.32.0", lib).expect("link");
        std::fs::write(home.join("onnxruntime/.version"), "1.32.0\n").expect("stamp");
        std::fs::create_dir_all(home.join("minilm")).expect("minilm dir");
        for f in ["model.safetensors", "tokenizer.json", "config.json"] {
            std::fs::write(home.join("minilm").join(f), b"{}").expect("minilm file");
        }
        Sandbox { dir }
    }

    fn path(&self) -> &Path {
        self.dir.path()
    }

    fn home(&self) -> PathBuf {
        self.path().join("home")
    }

    /// The recorded calls of the fakes, one per line.
    fn calls(&self) -> Vec<String> {
        std::fs::read_to_string(self.path().join("calls.log")).unwrap_or_default().lines().map(str::to_string).collect()
    }

    /// `scripts/<script>` from a folder outside the repository, with the fakes first on PATH.
    fn command(&self, script: &str) -> Command {
        let path = format!("{}:{}", self.path().join("bin").display(), std::env::var("PATH").unwrap_or_default());
        let mut c = Command::new(repo_root().join("scripts").join(script));
        c.current_dir(self.path())
            .env("PATH", path)
            .env("FAKE_LOG", self.path().join("calls.log"))
            .env("O3DSIM_HOME", self.home())
            .env("ORT_VERSION", "1.32.0")
            .env_remove("O3DSIM_CACHE")
            .env_remove("O3DSIM_DRY_RUN")
            .env_remove("O3DSIM_HEARTBEAT_S")
            .stdin(Stdio::null());
        c
    }
}

fn text(out: &Output) -> (String, String) {
    (String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

#[test]
fn plans_list_every_step_and_run_nothing() {
    let sb = Sandbox::new();
    for (script, args, env, first, steps) in [
        ("demo.sh", vec!["--plan"], None, "demo: ", 8),
        ("demo.sh", vec![], Some(("O3DSIM_DRY_RUN", "1")), "demo: ", 8),
        ("test.sh", vec![], Some(("O3DSIM_DRY_RUN", "1")), "test: ", 6),
    ] {
        let mut c = sb.command(script);
        c.args(&args);
        if let Some((k, v)) = env {
            c.env(k, v);
        }
        let out = c.output().expect("run the script");
        let (stdout, stderr) = text(&out);
        assert!(out.status.success(), "{script} {args:?}: {stdout}\n{stderr}");
        let lines: Vec<&str> = stdout.lines().collect();
        assert!(lines[0].starts_with(first) && lines[0].ends_with(&format!("in {steps} steps:")), "{stdout}");
        for k in 1..=steps {
            assert!(lines[k].starts_with(&format!("  {k}. ")), "step {k} missing:\n{stdout}");
        }
        assert!(stdout.contains("build the binaries (cargo build"), "{stdout}");
        assert!(lines.last().is_some_and(|l| l.contains("dry run")), "{stdout}");
    }
    assert!(sb.calls().is_empty(), "a dry run called {:?}", sb.calls());
}

#[test]
fn demo_names_each_step_before_running_it_and_builds_with_cargo_progress() {
    let sb = Sandbox::new();
    let out = sb.command("demo.sh").output().expect("run demo.sh");
    let (stdout, stderr) = text(&out);
    // The fake build fails (status 3): the demo stops there and says which step failed.
    assert_eq!(out.status.code(), Some(3), "{stdout}\n{stderr}");
    let lines: Vec<&str> = stdout.lines().collect();
    assert!(lines[0].starts_with("demo: ") && lines[0].contains("8 steps"), "{stdout}");
    let home = sb.home();
    let step = |k: usize| lines.iter().position(|l| l.starts_with(&format!("[demo {k}/8] "))).map(|i| lines[i]);
    let fetch = step(1).expect("step 1 line");
    let ort_dir = format!("{}/onnxruntime", home.display());
    assert!(fetch.contains("fetch ONNX Runtime") && fetch.contains(&ort_dir), "{fetch}");
    assert!(stdout.contains(&format!("already at {}/onnxruntime", home.display())), "{stdout}");
    assert!(step(2).expect("step 2 line").contains("MiniLM"), "{stdout}");
    assert!(step(3).expect("step 3 line").contains("build the binaries"), "{stdout}");
    assert!(step(4).is_none(), "ran past the failed build:\n{stdout}");
    // cargo was called once, for the build, without -q (its own progress is shown).
    let calls = sb.calls();
    assert_eq!(calls.len(), 1, "{calls:?}");
    assert!(calls[0].starts_with("cargo build --workspace --bins"), "{calls:?}");
    assert!(!calls[0].split(' ').any(|a| a == "-q" || a == "--quiet"), "{calls:?}");
    assert!(stderr.contains("Compiling fake-cargo"), "cargo's output hidden: {stderr}");
    assert!(stderr.contains("step 3/8 (build the binaries") && stderr.contains("exit status 3"), "{stderr}");
}

#[test]
fn test_sh_shows_what_pip_installs_then_builds() {
    let sb = Sandbox::new();
    let mut c = sb.command("test.sh");
    let out = c.env("FAKE_STATUS", "0").env("O3DSIM_NETNS_LO", "/bin/true").output().expect("run test.sh");
    let (stdout, stderr) = text(&out);
    assert!(out.status.success(), "{stdout}\n{stderr}");
    assert!(stdout.lines().next().is_some_and(|l| l.starts_with("test: ") && l.contains("6 steps")), "{stdout}");
    let calls = sb.calls();
    let pip = &calls[0];
    assert!(pip.starts_with("python3 -m pip install") && pip.ends_with("-r tests/requirements.txt"), "{calls:?}");
    assert!(!calls[0].split(' ').any(|a| a == "-q" || a == "--quiet"), "pip output hidden: {calls:?}");
    assert_eq!(calls[1], "cargo build --workspace --bins", "{calls:?}");
    for k in 1..=6 {
        assert!(stdout.contains(&format!("[test {k}/6] ")), "step {k} line missing:\n{stdout}");
    }
    // After the tests: formatting and lints, as CI runs them.
    assert!(calls.iter().any(|c| c == "cargo fmt --all --check"), "{calls:?}");
    assert!(calls.iter().any(|c| c == "cargo clippy --workspace --all-targets -- -D warnings"), "{calls:?}");
    assert!(stdout.contains("formatting and lints: clean"), "{stdout}");
    // The closing summary: one time per step and the outcome.
    assert!(stdout.contains("== test: done in "), "{stdout}");
    assert!(stdout.contains("tests: all passed"), "{stdout}");
}

#[test]
fn a_long_silent_step_gets_a_heartbeat_line_off_a_terminal() {
    let sb = Sandbox::new();
    let release = sb.path().join("release-cargo");
    let mut child = sb
        .command("demo.sh")
        .env("O3DSIM_HEARTBEAT_S", "1")
        .env("FAKE_WAIT_FOR", &release)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start demo.sh");
    let stderr = child.stderr.take().expect("stderr");
    let mut seen = Vec::new();
    let mut heartbeat = None;
    for line in BufReader::new(stderr).lines() {
        let line = line.expect("stderr line");
        if line.contains("[demo 3/8] still running after") {
            heartbeat = Some(line.clone());
            // Let the (fake) build finish now.
            std::fs::write(&release, b"").expect("release the fake cargo");
        }
        seen.push(line);
    }
    let status = child.wait().expect("demo.sh exit");
    assert!(heartbeat.is_some(), "no heartbeat during the build:\n{}", seen.join("\n"));
    assert_eq!(status.code(), Some(3), "{}", seen.join("\n"));
}
