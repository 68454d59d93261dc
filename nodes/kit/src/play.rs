//! `o3dsim bag play`: republishes a rosbag2 MCAP file (or bag folder) on DDS, raw CDR pass-through with the
//! recorded types, stamps (untouched payloads) and QoS (`offered_qos_profiles`; `/tf_static`
//! is always latched), at the recorded pace scaled by a rate, optionally looping and publishing
//! `rosgraph_msgs/Clock` on `/clock`.

use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ros2_client::qos::QosProfile;

use crate::node::{NodeCtx, NodeError, Shutdown};
use crate::raw::{RawCdr, RawWriter};

/// rosgraph_msgs/Clock.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Clock {
    /// Current simulated time.
    pub clock: o3dsim_msgs::Time,
}

impl o3dsim_msgs::RosMessage for Clock {
    const TYPE_NAME: &'static str = "rosgraph_msgs/msg/Clock";
    const DEFINITION: &'static str = "builtin_interfaces/Time clock\n================================================================================\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n";
}

/// How to play a bag.
#[derive(Debug, Clone)]
pub struct PlayOptions {
    /// Speed factor (1 = recorded pace; 0 or less = as fast as possible).
    pub rate: f64,
    /// Start over at the end until shut down.
    pub loop_playback: bool,
    /// Only these topics (all when empty).
    pub topics: Vec<String>,
    /// Publish `/clock` at `clock_hz`.
    pub clock: bool,
    /// `/clock` rate, Hz.
    pub clock_hz: f64,
    /// Before the first message, wait up to this long until every writer has a subscriber.
    pub wait_for_subscribers: Duration,
    /// Then wait this long more (discovery of late peers).
    pub start_delay: Duration,
}

impl Default for PlayOptions {
    fn default() -> Self {
        Self {
            rate: 1.0,
            loop_playback: false,
            topics: Vec::new(),
            clock: false,
            clock_hz: 40.0,
            wait_for_subscribers: Duration::ZERO,
            start_delay: Duration::from_millis(500),
        }
    }
}

/// What a playback did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PlayStats {
    /// Messages published.
    pub published: u64,
    /// Messages skipped (filtered out, unknown type, big-endian or failed writes).
    pub skipped: u64,
    /// Passes over the bag completed.
    pub passes: u64,
    /// `/clock` messages published.
    pub clock_messages: u64,
}

/// Why playback failed.
#[derive(Debug, thiserror::Error)]
pub enum PlayError {
    /// The bag could not be opened or read.
    #[error("{path}: {message}")]
    Bag {
        /// The bag.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// The bag folder could not be resolved to its files (see [`crate::bag::bag_files`]).
    #[error(transparent)]
    Folder(#[from] crate::bag::BagError),
    /// DDS refused an endpoint.
    #[error(transparent)]
    Node(#[from] NodeError),
}

/// QoS for a recorded channel: its `offered_qos_profiles`, else reliable (latched for
/// `/tf_static`).
pub fn channel_qos(topic: &str, metadata: &std::collections::BTreeMap<String, String>) -> QosProfile {
    let recorded = metadata.get("offered_qos_profiles").and_then(|y| crate::qos::from_offered_qos_yaml(y));
    match recorded {
        _ if topic == "/tf_static" => crate::qos::latched().history(ros2_client::qos::History::KeepLast { depth: 100 }),
        Some(q) => q,
        None => crate::qos::reliable(),
    }
}

fn bag_err(path: &Path, e: impl std::fmt::Display) -> PlayError {
    PlayError::Bag { path: path.to_owned(), message: e.to_string() }
}

/// The messages of every file, merged by log time; errors name their file.
fn merged_messages<'a>(
    maps: &'a [(PathBuf, memmap2::Mmap)],
) -> impl Iterator<Item = Result<mcap::Message<'a>, PlayError>> + 'a {
    type Stream<'a> = Box<dyn Iterator<Item = Result<mcap::Message<'a>, PlayError>> + 'a>;
    let streams: Vec<_> = maps
        .iter()
        .map(|(p, map)| {
            std::iter::once(()).flat_map(move |()| -> Stream<'a> {
                match mcap::MessageStream::new(map) {
                    Ok(s) => Box::new(s.map(move |m| m.map_err(|e| bag_err(p, e)))),
                    Err(e) => Box::new(std::iter::once(Err(bag_err(p, e)))),
                }
            })
        })
        .collect();
    crate::bag::MergeByTime::new(streams, |m: &mcap::Message<'a>| m.log_time)
}

/// Plays `path` (an `.mcap` file or a rosbag2 folder, see [`crate::bag::bag_files`]) on the
/// node's participant until done (or `shutdown`); see [`PlayOptions`].
pub fn play(ctx: &mut NodeCtx, path: &Path, opts: &PlayOptions, shutdown: &Shutdown) -> Result<PlayStats, PlayError> {
    let mut maps = Vec::new();
    for file_path in crate::bag::bag_files(path)? {
        let file = std::fs::File::open(&file_path).map_err(|e| bag_err(&file_path, e))?;
        // SAFETY: read-only mapping of a bag that is not modified while played.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|e| bag_err(&file_path, e))?;
        maps.push((file_path, map));
    }
    let clock_pub = if opts.clock { Some(ctx.publisher::<Clock>("/clock", crate::qos::reliable())?) } else { None };
    // Keyed by topic: channel ids differ between the files of a folder.
    let mut writers: HashMap<String, Option<RawWriter>> = HashMap::new();
    let wanted = |topic: &str| opts.topics.is_empty() || opts.topics.iter().any(|t| t == topic);
    // Create every writer up front (from the summaries) so discovery runs before playback.
    for (_, map) in &maps {
        let Ok(Some(summary)) = mcap::Summary::read(map) else { continue };
        for ch in summary.channels.values() {
            if !wanted(&ch.topic) || writers.contains_key(&ch.topic) {
                continue;
            }
            let ty = ch.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
            let w = RawWriter::new(ctx.context(), &ch.topic, &ty, &channel_qos(&ch.topic, &ch.metadata))?;
            writers.insert(ch.topic.clone(), Some(w));
        }
    }
    let wait_end = Instant::now() + opts.wait_for_subscribers;
    while Instant::now() < wait_end && !shutdown.requested() {
        if writers.values().flatten().all(|w| w.matched_subscriptions() > 0) {
            break;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    shutdown.sleep(opts.start_delay);
    let mut stats = PlayStats::default();
    let clock_period = Duration::from_secs_f64(1.0 / opts.clock_hz.max(0.1));
    'passes: loop {
        let stream = merged_messages(&maps);
        let wall0 = Instant::now();
        let mut bag0: Option<u64> = None;
        let mut next_clock = Instant::now();
        for m in stream {
            if shutdown.requested() {
                break 'passes;
            }
            let m = m?;
            let t0 = *bag0.get_or_insert(m.log_time);
            if opts.rate > 0.0 {
                let due = wall0 + Duration::from_secs_f64(m.log_time.saturating_sub(t0) as f64 * 1e-9 / opts.rate);
                loop {
                    let now = Instant::now();
                    if let Some(c) = &clock_pub {
                        if now >= next_clock {
                            let bag_now = t0 as f64 + (now - wall0).as_secs_f64() * opts.rate * 1e9;
                            let msg =
                                Clock { clock: o3dsim_msgs::Time::from_nanos(bag_now.min(m.log_time as f64) as i64) };
                            if c.publish(msg).is_ok() {
                                stats.clock_messages += 1;
                            }
                            next_clock = now + clock_period;
                        }
                    }
                    if now >= due || shutdown.requested() {
                        break;
                    }
                    let wake = if clock_pub.is_some() { due.min(next_clock) } else { due };
                    std::thread::sleep((wake - now).min(Duration::from_millis(20)));
                }
            }
            if !wanted(&m.channel.topic) {
                stats.skipped += 1;
                continue;
            }
            let writer = match writers.get(&m.channel.topic) {
                Some(w) => w,
                None => {
                    let ty = m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default();
                    let w = match RawWriter::new(
                        ctx.context(),
                        &m.channel.topic,
                        &ty,
                        &channel_qos(&m.channel.topic, &m.channel.metadata),
                    ) {
                        Ok(w) => Some(w),
                        Err(e) => {
                            tracing::warn!(topic = %m.channel.topic, "cannot publish: {e}");
                            None
                        }
                    };
                    writers.entry(m.channel.topic.clone()).or_insert(w)
                }
            };
            let Some(writer) = writer else {
                stats.skipped += 1;
                continue;
            };
            let Some(raw) = RawCdr::from_encapsulated(&m.data) else {
                stats.skipped += 1;
                tracing::warn!(topic = %m.channel.topic, "not little-endian CDR: skipped");
                continue;
            };
            match writer.write(raw) {
                Ok(()) => stats.published += 1,
                Err(e) => {
                    stats.skipped += 1;
                    tracing::warn!(topic = %writer.topic, "write failed: {e}");
                }
            }
        }
        stats.passes += 1;
        if !opts.loop_playback || shutdown.requested() {
            break;
        }
        tracing::info!(passes = stats.passes, "bag loop: starting over");
    }
    // Give reliable writers a moment to deliver the last samples.
    for w in writers.values().flatten() {
        let _ = w.matched_subscriptions();
    }
    shutdown.sleep(Duration::from_millis(300));
    Ok(stats)
}
