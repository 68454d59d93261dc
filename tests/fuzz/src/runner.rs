//! The fuzz loop: seeds first (unmutated), then mutated inputs, each run under
//! `catch_unwind` and timed; a watchdog thread aborts the process on a hang, and the input
//! being run is mirrored into a file so that a crash the process cannot survive (stack
//! overflow, refused allocation, abort) leaves it behind.

use std::cell::{Cell, RefCell};
use std::fmt::Write as _;
use std::fs::File;
use std::os::unix::fs::FileExt;
use std::panic::AssertUnwindSafe;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Once};
use std::time::{Duration, Instant};

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::corpus::{CorpusError, Seed};
use crate::mutate::Mutator;
use crate::targets::{self, Scratch, Target};

/// Why a run could not be made (not a crash: those are in the [`Report`]).
#[derive(Debug, thiserror::Error)]
pub enum FuzzError {
    /// No target of that name.
    #[error("unknown fuzz target {name:?} (known: {known})")]
    UnknownTarget {
        /// The name asked for.
        name: String,
        /// The known names, comma-separated.
        known: String,
    },
    /// The seed corpus could not be built.
    #[error(transparent)]
    Corpus(#[from] CorpusError),
    /// The output folder, the running-input file or the scratch folder failed.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The fuzzing thread could not be started or died outside any input.
    #[error("fuzz thread: {0}")]
    Thread(String),
}

/// Settings of one run of one target.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// Inputs to run (seeds included).
    pub iterations: u64,
    /// Seed of the input stream; input `i` is a pure function of (target, seed, i).
    pub seed: u64,
    /// Folder for crash inputs and the running-input file.
    pub out_dir: PathBuf,
    /// An input running longer than this is reported as slow (and fails the run).
    pub slow_after: Duration,
    /// An input running longer than this is a hang: the process prints it and aborts.
    pub hang_after: Duration,
    /// Crash inputs saved (and detailed in the report) at most, the first two of each distinct
    /// crash first; all are counted.
    pub max_saved_crashes: usize,
}

/// Default slow-input threshold (2 s).
pub const DEFAULT_SLOW_AFTER: Duration = Duration::from_secs(2);
/// Default hang threshold (60 s).
pub const DEFAULT_HANG_AFTER: Duration = Duration::from_secs(60);
/// Stack of the fuzzing thread, bytes: Rust's default for spawned threads (node executors,
/// test threads), smaller than a main thread's, so deep recursion shows up here first.
pub const FUZZ_THREAD_STACK_BYTES: usize = 2 << 20;

impl RunConfig {
    /// `iterations` inputs from `seed`, crash files under [`default_out_dir`], default limits.
    pub fn new(iterations: u64, seed: u64) -> Self {
        Self {
            iterations,
            seed,
            out_dir: default_out_dir(),
            slow_after: DEFAULT_SLOW_AFTER,
            hang_after: DEFAULT_HANG_AFTER,
            max_saved_crashes: 20,
        }
    }
}

/// `$O3DSIM_FUZZ_OUT`, else `o3dsim-fuzz` in the system temporary folder.
pub fn default_out_dir() -> PathBuf {
    std::env::var_os("O3DSIM_FUZZ_OUT").map(PathBuf::from).unwrap_or_else(|| std::env::temp_dir().join("o3dsim-fuzz"))
}

/// What went wrong with one input.
#[derive(Debug, Clone, PartialEq)]
pub enum CrashKind {
    /// A panic (in the code under test, or an `invariant:` check of the target).
    Panic {
        /// Message and location.
        message: String,
        /// Backtrace frames in this workspace's sources, innermost first.
        backtrace: String,
    },
    /// The input made the code ask for one allocation above the allocator's limit (and the
    /// code survived it through `try_reserve`; otherwise the process aborted).
    AllocationRefused {
        /// Bytes asked for.
        bytes: usize,
    },
}

impl CrashKind {
    /// What identifies the bug: the panic message and location, or "allocation refused".
    pub fn signature(&self) -> String {
        match self {
            // Numbers in the message ("the len is 6 but the index is 12") vary per input; the
            // location after the last " at " does not.
            CrashKind::Panic { message, .. } => {
                let (text, location) = message.rsplit_once(" at ").unwrap_or((message.as_str(), ""));
                let mut sig = String::with_capacity(message.len());
                // Digits inside words (`o3dsim`, `f32`) are kept, numbers become `#`.
                let mut in_word = false;
                for c in text.chars() {
                    if c.is_ascii_digit() && !in_word {
                        if !sig.ends_with('#') {
                            sig.push('#');
                        }
                        continue;
                    }
                    in_word = c.is_ascii_alphanumeric() || c == '_';
                    sig.push(c);
                }
                format!("{sig} at {location}")
            }
            CrashKind::AllocationRefused { .. } => "allocation above the limit refused".into(),
        }
    }
}

/// One crashing input.
#[derive(Debug, Clone)]
pub struct Crash {
    /// Iteration that produced it.
    pub iteration: u64,
    /// What happened.
    pub kind: CrashKind,
    /// Input length, bytes.
    pub input_len: usize,
    /// Where the input was saved (`None` past [`RunConfig::max_saved_crashes`]).
    pub saved: Option<PathBuf>,
    /// Hex dump of the input's first bytes.
    pub hex_head: String,
}

/// One input and how long it took.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timed {
    /// Iteration.
    pub iteration: u64,
    /// Time it took.
    pub elapsed: Duration,
    /// Input length, bytes.
    pub input_len: usize,
}

/// The result of fuzzing one target.
#[derive(Debug, Clone)]
pub struct Report {
    /// Target name.
    pub target: &'static str,
    /// Seed of the input stream.
    pub seed: u64,
    /// Inputs run (seeds included).
    pub inputs: u64,
    /// Seeds in the corpus (run first, unmutated).
    pub seeds: usize,
    /// Inputs the target accepted (parsed without error): how far mutations get past the
    /// format checks.
    pub accepted: u64,
    /// Crashing inputs counted.
    pub crash_count: u64,
    /// The first crashes of each distinct kind, detailed.
    pub crashes: Vec<Crash>,
    /// Crashes counted by signature ([`CrashKind::signature`]): the distinct bugs found.
    pub signatures: std::collections::BTreeMap<String, u64>,
    /// Inputs slower than [`RunConfig::slow_after`] (the first 20).
    pub slow: Vec<Timed>,
    /// Inputs slower than [`RunConfig::slow_after`], counted.
    pub slow_count: u64,
    /// The slowest input.
    pub slowest: Option<Timed>,
    /// Seeds marked valid that the target refused: the harness would not reach the code
    /// behind the format checks (a broken corpus, or a parser that refuses good input).
    pub refused_seeds: Vec<String>,
    /// Wall time of the run.
    pub elapsed: Duration,
}

impl Report {
    /// No crash, no slow input, every valid seed accepted.
    pub fn passed(&self) -> bool {
        self.crash_count == 0 && self.slow_count == 0 && self.refused_seeds.is_empty()
    }

    /// One line: inputs, accepted, crashes, slow, slowest.
    pub fn summary(&self) -> String {
        let slowest = self
            .slowest
            .map(|t| {
                format!("{:.1} ms (iteration {}, {} bytes)", t.elapsed.as_secs_f64() * 1e3, t.iteration, t.input_len)
            })
            .unwrap_or_else(|| "-".into());
        format!(
            "{:<17} seed {:<4} inputs {:>8}  accepted {:>8}  crashes {}  slow (>2 s) {}  slowest {}  [{:.1} s]",
            self.target,
            self.seed,
            self.inputs,
            self.accepted,
            self.crash_count,
            self.slow_count,
            slowest,
            self.elapsed.as_secs_f64()
        )
    }

    /// The summary, then every detailed crash (kind, iteration, saved file, hex dump).
    pub fn details(&self) -> String {
        let mut s = self.summary();
        for name in &self.refused_seeds {
            let _ = write!(s, "\n  valid seed refused: {name}");
        }
        for (signature, count) in &self.signatures {
            let _ = write!(s, "\n  {count:>8} x {signature}");
        }
        for c in &self.crashes {
            let what = match &c.kind {
                CrashKind::Panic { message, .. } => format!("panic: {message}"),
                CrashKind::AllocationRefused { bytes } => format!("allocation of {bytes} bytes refused"),
            };
            let saved = c.saved.as_ref().map(|p| p.display().to_string()).unwrap_or_else(|| "(not saved)".into());
            let _ = write!(
                s,
                "\n  CRASH target {} seed {} iteration {} ({} bytes): {what}\n  input: {saved}\n{}",
                self.target, self.seed, c.iteration, c.input_len, c.hex_head
            );
            if let CrashKind::Panic { backtrace, .. } = &c.kind {
                if !backtrace.is_empty() {
                    let _ = write!(s, "\n  in:\n{backtrace}");
                }
            }
        }
        for t in &self.slow {
            let _ = write!(
                s,
                "\n  SLOW iteration {}: {:.2} s ({} bytes)",
                t.iteration,
                t.elapsed.as_secs_f64(),
                t.input_len
            );
        }
        s
    }
}

/// A hex dump (16 bytes a line, with ASCII) of the first `max` bytes of `data`.
pub fn hex_dump(data: &[u8], max: usize) -> String {
    let mut s = String::new();
    for (i, line) in data[..data.len().min(max)].chunks(16).enumerate() {
        let _ = write!(s, "    {:06x}  ", i * 16);
        for b in line {
            let _ = write!(s, "{b:02x} ");
        }
        for _ in line.len()..16 {
            s.push_str("   ");
        }
        s.push(' ');
        s.extend(line.iter().map(|&b| if b.is_ascii_graphic() || b == b' ' { b as char } else { '.' }));
        s.push('\n');
    }
    if data.len() > max {
        let _ = writeln!(s, "    ... {} more bytes", data.len() - max);
    }
    s
}

// ---------------------------------------------------------------------------------------------
// Panic capture.

thread_local! {
    static IN_INPUT: Cell<bool> = const { Cell::new(false) };
    static LAST_PANIC: RefCell<Option<(String, String)>> = const { RefCell::new(None) };
}

static HOOK: Once = Once::new();

/// Frames of a backtrace that are in this workspace's crates (not std, not the fuzzer).
fn workspace_frames(bt: &std::backtrace::Backtrace) -> String {
    let text = bt.to_string();
    let lines: Vec<&str> = text.lines().collect();
    let mut out = String::new();
    for pair in lines.windows(2) {
        let (func, at) = (pair[0].trim(), pair[1].trim());
        let ours = ["/msgs/src/", "/nodes/"].iter().any(|p| at.contains(p));
        if at.starts_with("at ") && ours {
            let _ = writeln!(out, "    {func}\n      {at}");
            if out.lines().count() >= 16 {
                break;
            }
        }
    }
    out
}

/// Installs (once per process) a panic hook that records, instead of printing, the panics of
/// fuzz inputs; other panics go to the previous hook.
fn install_panic_hook() {
    HOOK.call_once(|| {
        let previous = std::panic::take_hook();
        std::panic::set_hook(Box::new(move |info| {
            if IN_INPUT.with(Cell::get) {
                let payload = info.payload();
                let message = payload
                    .downcast_ref::<&str>()
                    .map(|s| s.to_string())
                    .or_else(|| payload.downcast_ref::<String>().cloned())
                    .unwrap_or_else(|| "(non-string panic payload)".into());
                let location = info.location().map(|l| l.to_string()).unwrap_or_default();
                let frames = workspace_frames(&std::backtrace::Backtrace::force_capture());
                // A panic inside std (an overflowing `sum`) is named by the workspace function
                // that called it, so that distinct bugs get distinct signatures.
                let caller = match frames.lines().next() {
                    Some(f) if location.starts_with("/rustc/") => {
                        format!(" in {}", f.trim().split_once(": ").map_or(f.trim(), |(_, name)| name))
                    }
                    _ => String::new(),
                };
                LAST_PANIC.with(|p| *p.borrow_mut() = Some((format!("{message} at {location}{caller}"), frames)));
            } else {
                previous(info);
            }
        }));
    });
}

/// Runs one input of `target`; `Some(kind)` when it crashed. Also true/false for accepted.
fn run_one(target: &Target, input: &[u8], scratch: &Scratch) -> (bool, Option<CrashKind>) {
    let _ = crate::alloc::take_refused();
    IN_INPUT.with(|f| f.set(true));
    let result = std::panic::catch_unwind(AssertUnwindSafe(|| (target.run)(input, scratch)));
    IN_INPUT.with(|f| f.set(false));
    let refused = crate::alloc::take_refused();
    match result {
        Err(_) => {
            let (message, backtrace) = LAST_PANIC
                .with(|p| p.borrow_mut().take())
                .unwrap_or_else(|| ("(panic not recorded)".into(), String::new()));
            (false, Some(CrashKind::Panic { message, backtrace }))
        }
        Ok(accepted) => match refused {
            Some(bytes) => (accepted, Some(CrashKind::AllocationRefused { bytes })),
            None => (accepted, None),
        },
    }
}

/// Runs one input (a saved crash, say) against a target: whether it was accepted, and the crash
/// if it crashed.
pub fn replay(target: &str, input: &[u8]) -> Result<(bool, Option<CrashKind>), FuzzError> {
    let target = find(target)?;
    install_panic_hook();
    let scratch = Scratch::new().map_err(|source| FuzzError::Io { path: std::env::temp_dir(), source })?;
    Ok(run_one(target, input, &scratch))
}

// ---------------------------------------------------------------------------------------------
// Inputs.

fn stream_key(target: &str, seed: u64) -> u64 {
    // FNV-1a of the name, so every target gets its own stream for the same seed.
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    for b in target.bytes() {
        h ^= u64::from(b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    h ^ seed
}

/// Input `iteration` of `target` for `seed`: the corpus entry itself for the first
/// `corpus.len()` iterations, then a mutation drawn from ChaCha8 stream `iteration`.
pub fn input_for(target: &Target, corpus: &[Seed], seed: u64, iteration: u64) -> Vec<u8> {
    if let Some(s) = usize::try_from(iteration).ok().and_then(|i| corpus.get(i)) {
        return s.bytes.clone();
    }
    let views: Vec<&[u8]> = corpus.iter().map(|s| s.bytes.as_slice()).collect();
    mutated(target, &views, seed, iteration)
}

fn mutated(target: &Target, views: &[&[u8]], seed: u64, iteration: u64) -> Vec<u8> {
    let mut rng = ChaCha8Rng::seed_from_u64(stream_key(target.name, seed));
    rng.set_stream(iteration);
    if let Some(structured) = target.structured {
        if rng.random_bool(0.5) {
            if let Some(mut data) = structured(views, &mut rng) {
                data.truncate(target.max_len);
                return data;
            }
        }
    }
    let mutator = Mutator { corpus: views, dictionary: target.dictionary, max_len: target.max_len };
    let mut data = mutator.mutate(&mut rng);
    if let Some(fix) = target.fixup {
        if rng.random_bool(0.5) {
            fix(&mut data);
        }
    }
    data
}

/// The target called `name`.
pub fn find(name: &str) -> Result<&'static Target, FuzzError> {
    targets::find(name).ok_or_else(|| FuzzError::UnknownTarget {
        name: name.to_string(),
        known: targets::TARGETS.iter().map(|t| t.name).collect::<Vec<_>>().join(", "),
    })
}

// ---------------------------------------------------------------------------------------------
// Running-input file and watchdog.

/// The input being run, mirrored into `<out>/running-<target>.input` (positioned write, no
/// sync: page cache only); removed when the run ends normally, so one left behind is the input
/// that killed the process.
struct RunningInput {
    path: PathBuf,
    file: File,
    len: usize,
}

impl RunningInput {
    fn create(out_dir: &Path, target: &str) -> Result<Self, FuzzError> {
        let path = out_dir.join(format!("running-{target}.input"));
        let file = File::create(&path).map_err(|source| FuzzError::Io { path: path.clone(), source })?;
        Ok(Self { path, file, len: 0 })
    }

    fn record(&mut self, input: &[u8]) {
        // Best effort: a failed mirror must not stop the fuzzing.
        if input.len() < self.len {
            let _ = self.file.set_len(input.len() as u64);
        }
        let _ = self.file.write_all_at(input, 0);
        self.len = input.len();
    }

    fn remove(self) {
        drop(self.file);
        let _ = std::fs::remove_file(&self.path);
    }
}

const IDLE: u64 = u64::MAX;

struct Watchdog {
    /// Milliseconds since `epoch` when the current input started, or [`IDLE`].
    started_ms: Arc<AtomicU64>,
    iteration: Arc<AtomicU64>,
    stop: Arc<AtomicBool>,
    epoch: Instant,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Watchdog {
    fn start(target: &'static str, seed: u64, hang_after: Duration, running: PathBuf) -> Result<Self, FuzzError> {
        let started_ms = Arc::new(AtomicU64::new(IDLE));
        let iteration = Arc::new(AtomicU64::new(0));
        let stop = Arc::new(AtomicBool::new(false));
        let epoch = Instant::now();
        let (s, it, st) = (started_ms.clone(), iteration.clone(), stop.clone());
        let hang_ms = hang_after.as_millis() as u64;
        let thread = std::thread::Builder::new()
            .name(format!("fuzz-watchdog-{target}"))
            .spawn(move || {
                while !st.load(Ordering::Relaxed) {
                    std::thread::park_timeout(Duration::from_millis(250));
                    let began = s.load(Ordering::Relaxed);
                    let now = epoch.elapsed().as_millis() as u64;
                    if began != IDLE && now.saturating_sub(began) > hang_ms {
                        eprintln!(
                            "o3dsim-fuzz: HANG: target {target} seed {seed} iteration {} has run for over {} s; \
                             its input is {}; aborting",
                            it.load(Ordering::Relaxed),
                            hang_ms / 1000,
                            running.display()
                        );
                        std::process::abort();
                    }
                }
            })
            .map_err(|e| FuzzError::Thread(e.to_string()))?;
        Ok(Self { started_ms, iteration, stop, epoch, thread: Some(thread) })
    }

    fn begin(&self, iteration: u64) {
        self.iteration.store(iteration, Ordering::Relaxed);
        self.started_ms.store(self.epoch.elapsed().as_millis() as u64, Ordering::Relaxed);
    }

    fn end(&self) {
        self.started_ms.store(IDLE, Ordering::Relaxed);
    }
}

impl Drop for Watchdog {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(t) = self.thread.take() {
            t.thread().unpark();
            let _ = t.join();
        }
    }
}

// ---------------------------------------------------------------------------------------------
// The loop.

/// Fuzzes the target called `name` with `cfg`, on a thread of [`FUZZ_THREAD_STACK_BYTES`].
pub fn run(name: &str, cfg: &RunConfig) -> Result<Report, FuzzError> {
    run_with(find(name)?, cfg)
}

/// Fuzzes `target` (one of [`targets::TARGETS`], or another) with `cfg`, on a thread of
/// [`FUZZ_THREAD_STACK_BYTES`].
pub fn run_with(target: &'static Target, cfg: &RunConfig) -> Result<Report, FuzzError> {
    let name = target.name;
    let cfg = cfg.clone();
    std::thread::Builder::new()
        .name(format!("fuzz-{name}"))
        .stack_size(FUZZ_THREAD_STACK_BYTES)
        .spawn(move || run_on_this_thread(target, &cfg))
        .map_err(|e| FuzzError::Thread(e.to_string()))?
        .join()
        .map_err(|_| FuzzError::Thread(format!("the {name} fuzz thread panicked outside an input")))?
}

fn run_on_this_thread(target: &'static Target, cfg: &RunConfig) -> Result<Report, FuzzError> {
    let t0 = Instant::now();
    install_panic_hook();
    std::fs::create_dir_all(&cfg.out_dir).map_err(|source| FuzzError::Io { path: cfg.out_dir.clone(), source })?;
    let corpus = (target.seeds)()?;
    let views: Vec<&[u8]> = corpus.iter().map(|s| s.bytes.as_slice()).collect();
    let scratch = Scratch::new().map_err(|source| FuzzError::Io { path: std::env::temp_dir(), source })?;
    let mut running = RunningInput::create(&cfg.out_dir, target.name)?;
    let watchdog = Watchdog::start(target.name, cfg.seed, cfg.hang_after, running.path.clone())?;
    let mut report = Report {
        target: target.name,
        seed: cfg.seed,
        inputs: 0,
        seeds: corpus.len(),
        accepted: 0,
        crash_count: 0,
        crashes: Vec::new(),
        signatures: std::collections::BTreeMap::new(),
        slow: Vec::new(),
        slow_count: 0,
        slowest: None,
        refused_seeds: Vec::new(),
        elapsed: Duration::ZERO,
    };
    for iteration in 0..cfg.iterations {
        let seed_entry = usize::try_from(iteration).ok().and_then(|i| corpus.get(i));
        let input = match seed_entry {
            Some(s) => s.bytes.clone(),
            None => mutated(target, &views, cfg.seed, iteration),
        };
        running.record(&input);
        watchdog.begin(iteration);
        let started = Instant::now();
        let (accepted, crash) = run_one(target, &input, &scratch);
        let elapsed = started.elapsed();
        watchdog.end();
        report.inputs += 1;
        report.accepted += u64::from(accepted);
        if let Some(s) = seed_entry {
            if s.valid && !accepted && crash.is_none() {
                report.refused_seeds.push(s.name.clone());
            }
        }
        let timed = Timed { iteration, elapsed, input_len: input.len() };
        if report.slowest.is_none_or(|s| elapsed > s.elapsed) {
            report.slowest = Some(timed);
        }
        if elapsed > cfg.slow_after {
            report.slow_count += 1;
            if report.slow.len() < 20 {
                report.slow.push(timed);
            }
        }
        if let Some(kind) = crash {
            report.crash_count += 1;
            let seen = report.signatures.entry(kind.signature()).or_insert(0);
            *seen += 1;
            if *seen <= 2 && report.crashes.len() < cfg.max_saved_crashes {
                let path = cfg.out_dir.join(format!("crash-{}-seed{}-iter{}.input", target.name, cfg.seed, iteration));
                let saved = std::fs::write(&path, &input).ok().map(|_| path);
                let crash = Crash { iteration, kind, input_len: input.len(), saved, hex_head: hex_dump(&input, 256) };
                eprintln!(
                    "o3dsim-fuzz: CRASH target {} seed {} iteration {}: {:?}\n  input: {}\n{}",
                    target.name,
                    cfg.seed,
                    iteration,
                    crash.kind,
                    crash.saved.as_ref().map(|p| p.display().to_string()).unwrap_or_default(),
                    crash.hex_head
                );
                report.crashes.push(crash);
            }
        }
    }
    drop(watchdog);
    running.remove();
    report.elapsed = t0.elapsed();
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A length-prefixed record parser with the two classic bugs: it reserves what the length
    /// field says, and indexes with it.
    fn trusting_parser(data: &[u8], _: &Scratch) -> bool {
        let Some(&[a, b, c, d]) = data.get(..4) else { return false };
        let len = u32::from_le_bytes([a, b, c, d]) as usize;
        if len > 1 << 20 {
            let mut v: Vec<u8> = Vec::new();
            if v.try_reserve_exact(len.saturating_mul(1024)).is_err() {
                return false;
            }
        }
        data[3 + len] != 0xff
    }

    fn toy_seeds() -> Result<Vec<Seed>, CorpusError> {
        Ok(vec![Seed { name: "toy/one".into(), bytes: vec![1, 0, 0, 0, 0xaa, 0xbb], valid: true }])
    }

    static TOY: Target = Target {
        name: "toy",
        about: "a parser with known bugs",
        seeds: toy_seeds,
        dictionary: &[],
        fixup: None,
        structured: None,
        max_len: 64,
        run: trusting_parser,
    };

    #[test]
    fn finds_the_known_bugs_and_saves_replayable_inputs() {
        let out = tempfile::tempdir().expect("tempdir");
        let mut cfg = RunConfig::new(2_000, 5);
        cfg.out_dir = out.path().to_path_buf();
        let report = run_with(&TOY, &cfg).expect("run");
        assert_eq!(report.inputs, 2_000);
        assert!(report.refused_seeds.is_empty(), "{:?}", report.refused_seeds);
        assert!(!report.passed());
        assert!(report.crash_count > 10, "only {} crashes: {}", report.crash_count, report.details());
        let panics = report
            .crashes
            .iter()
            .filter(|c| matches!(&c.kind, CrashKind::Panic { message, .. } if message.contains("index out of bounds")))
            .count();
        assert!(panics > 0, "no out-of-bounds panic found: {}", report.details());
        // Allocation refusals are rarer (a 4-byte field set above 2^20): look further for one.
        let mut far = cfg.clone();
        far.iterations = 20_000;
        far.max_saved_crashes = usize::MAX;
        let far_report = run_with(&TOY, &far).expect("run");
        assert!(
            far_report.crashes.iter().any(|c| matches!(c.kind, CrashKind::AllocationRefused { .. })),
            "no refused allocation in 20000 inputs"
        );
        let first = &report.crashes[0];
        let saved = first.saved.as_ref().expect("the first crash is saved");
        let bytes = std::fs::read(saved).expect("saved input");
        assert_eq!(bytes.len(), first.input_len);
        let scratch = Scratch::new().expect("scratch");
        assert!(run_one(&TOY, &bytes, &scratch).1.is_some(), "the saved input does not crash again");
        let corpus = toy_seeds().expect("seeds");
        assert_eq!(input_for(&TOY, &corpus, 5, first.iteration), bytes, "input not rebuilt from (seed, iteration)");
        assert!(!out.path().join("running-toy.input").exists(), "running-input file left after a clean end");
        // Same seed, same crashes.
        let again = run_with(&TOY, &cfg).expect("run");
        let iterations = |r: &Report| r.crashes.iter().map(|c| c.iteration).collect::<Vec<_>>();
        assert_eq!(iterations(&report), iterations(&again));
    }

    #[test]
    fn signatures_drop_the_numbers_of_one_input_only() {
        let panic = |m: &str| CrashKind::Panic { message: m.into(), backtrace: String::new() };
        let a = panic("index out of bounds: the len is 6 but the index is 12 at nodes/x/src/a.rs:3:9");
        let b = panic("index out of bounds: the len is 7 but the index is 99 at nodes/x/src/a.rs:3:9");
        assert_eq!(a.signature(), b.signature());
        assert_eq!(a.signature(), "index out of bounds: the len is # but the index is # at nodes/x/src/a.rs:3:9");
        let c = panic("fuzz.o3dsim: expected f32 at line 4 at nodes/x/src/a.rs:3:9");
        assert_eq!(c.signature(), "fuzz.o3dsim: expected f32 at line # at nodes/x/src/a.rs:3:9");
        assert_ne!(a.signature(), panic("index out of bounds at nodes/x/src/a.rs:4:9").signature());
    }

    #[test]
    fn every_target_builds_its_corpus_and_accepts_its_valid_seeds() {
        let scratch = Scratch::new().expect("scratch");
        for t in targets::TARGETS {
            let corpus = (t.seeds)().unwrap_or_else(|e| panic!("{}: {e}", t.name));
            assert!(corpus.iter().any(|s| s.valid), "{}: no valid seed", t.name);
            for s in &corpus {
                let (accepted, crash) = run_one(t, &s.bytes, &scratch);
                assert!(crash.is_none(), "{} seed {} crashes: {crash:?}", t.name, s.name);
                assert!(accepted || !s.valid, "{}: valid seed {} refused", t.name, s.name);
                assert!(s.bytes.len() <= t.max_len, "{}: seed {} longer than max_len", t.name, s.name);
            }
        }
    }
}
