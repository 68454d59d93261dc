//! rosbag2 MCAP I/O: the `ros2` profile, `ros2msg` schemas with full definitions, `cdr` encoding,
//! zstd chunks. Anything `ros2 bag`, Foxglove, `mcap` (PyPI) or `rosbags` writes can be read, and
//! what is written here they read.
//!
//! Writes go to a temporary file beside the target and are renamed on [`BagWriter::finish`], so a
//! failed import never leaves a partial bag behind.

use std::collections::{BTreeMap, HashMap};
use std::fs::File;
use std::io::BufWriter;
use std::path::{Path, PathBuf};

use o3dsim_msgs::files::{AtomicFile, FileError};
use o3dsim_msgs::RosMessage;

mod folder;
mod scan;
pub use folder::{bag_files, write_metadata, MergeByTime, METADATA_FILE};
pub use scan::{Damage, ReadLimits};

/// Why a bag could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum BagError {
    /// The file could not be opened, mapped, created or renamed.
    #[error("{path}: {source}")]
    Io {
        /// The bag.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The MCAP structure is broken (truncated file, bad magic, bad chunk).
    #[error("{path}: not a readable MCAP file ({source}); the file may be truncated or corrupt")]
    Mcap {
        /// The bag.
        path: PathBuf,
        /// The parser's error.
        source: mcap::McapError,
    },
    /// A record is damaged (CRC mismatch, length past the end of the file or record) or declares
    /// more than [`ReadLimits`] allow. Names the record and the byte offset where it starts.
    #[error("{path}: {record} at offset {offset_bytes}: {damage}")]
    Corrupt {
        /// The bag.
        path: PathBuf,
        /// Kind of record (`chunk`, `data end`, ...).
        record: &'static str,
        /// Where the record starts in the file, bytes.
        offset_bytes: u64,
        /// What is wrong with it.
        damage: Damage,
    },
    /// A message's CDR payload did not decode as its type.
    #[error("{path}: message {index} on {topic}: {source}")]
    Decode {
        /// The bag.
        path: PathBuf,
        /// Topic of the message.
        topic: String,
        /// Position of the message in the file.
        index: usize,
        /// Decoder's error.
        source: o3dsim_msgs::CdrError,
    },
    /// A message on a topic has another type than the one asked for.
    #[error("{path}: topic {topic} carries {found}, not {expected}")]
    WrongType {
        /// The bag.
        path: PathBuf,
        /// The topic.
        topic: String,
        /// Type in the bag.
        found: String,
        /// Type asked for.
        expected: &'static str,
    },
    /// A bag folder could not be read as one: `metadata.yaml` malformed or listing no files, or
    /// a folder with neither `metadata.yaml` nor `.mcap` files.
    #[error("{path}: {message}")]
    Folder {
        /// The folder or its `metadata.yaml`.
        path: PathBuf,
        /// What is wrong.
        message: String,
    },
    /// `metadata.yaml` names a storage other than `mcap` (e.g. `sqlite3`).
    #[error(
        "{path}: storage_identifier is {storage:?}; only mcap bags can be read (convert with `ros2 bag convert` \
         or record with `-s mcap`)"
    )]
    Storage {
        /// The `metadata.yaml`.
        path: PathBuf,
        /// Its storage identifier.
        storage: String,
    },
    /// A file listed in `metadata.yaml` (`relative_file_paths`) does not exist.
    #[error("{metadata}: lists {file}, which does not exist")]
    MissingFile {
        /// The `metadata.yaml`.
        metadata: PathBuf,
        /// The missing file.
        file: PathBuf,
    },
    /// The output was refused (not a regular file, one of the inputs) or its temporary file failed.
    #[error(transparent)]
    File(FileError),
    /// A value could not be encoded.
    #[error("encoding a {type_name} for {topic}: {source}")]
    Encode {
        /// Topic.
        topic: String,
        /// Type.
        type_name: &'static str,
        /// Encoder's error.
        source: o3dsim_msgs::CdrError,
    },
}

impl From<FileError> for BagError {
    fn from(e: FileError) -> Self {
        BagError::File(e)
    }
}

/// One message of a bag, still CDR-encoded.
#[derive(Debug, Clone)]
pub struct RawMessage {
    /// Topic name.
    pub topic: String,
    /// ROS type name (`sensor_msgs/msg/Image`).
    pub type_name: String,
    /// Time the recorder received it, ns.
    pub log_time_ns: u64,
    /// Time it was published, ns.
    pub publish_time_ns: u64,
    /// CDR bytes with encapsulation header.
    pub data: Vec<u8>,
}

impl RawMessage {
    /// Decodes the message as `T`, checking the type name.
    pub fn decode<T: RosMessage>(&self, path: &Path, index: usize) -> Result<T, BagError> {
        if self.type_name != T::TYPE_NAME {
            return Err(BagError::WrongType {
                path: path.to_owned(),
                topic: self.topic.clone(),
                found: self.type_name.clone(),
                expected: T::TYPE_NAME,
            });
        }
        o3dsim_msgs::decode(&self.data).map_err(|source| BagError::Decode {
            path: path.to_owned(),
            topic: self.topic.clone(),
            index,
            source,
        })
    }
}

/// What a topic holds, as `ros2 bag info` shows it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TopicInfo {
    /// Topic name.
    pub name: String,
    /// ROS type name.
    #[serde(rename = "type")]
    pub type_name: String,
    /// Messages on the topic.
    pub count: u64,
    /// Serialization format (`cdr`).
    pub serialization_format: String,
    /// Mean rate over the topic's own time span, Hz.
    pub rate_hz: f64,
    /// First log time, ns.
    pub first_ns: u64,
    /// Last log time, ns.
    pub last_ns: u64,
}

/// Summary of a whole bag.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BagInfo {
    /// Topics sorted by name.
    pub topics: Vec<TopicInfo>,
    /// Earliest log time, ns.
    pub start_ns: u64,
    /// Latest log time, ns.
    pub end_ns: u64,
    /// Messages in all.
    pub message_count: u64,
    /// Size of the file (of all files of a folder), bytes.
    pub size_bytes: u64,
    /// MCAP profile (`ros2`).
    pub profile: String,
}

/// Where a [`BagReader`]'s bytes live.
enum BagBytes {
    /// A file, memory-mapped.
    Mapped(memmap2::Mmap),
    /// Bytes handed over by the caller (fuzzing, tests, bags already in memory).
    Owned(Vec<u8>),
}

impl BagBytes {
    fn bytes(&self) -> &[u8] {
        match self {
            BagBytes::Mapped(map) => map,
            BagBytes::Owned(bytes) => bytes,
        }
    }
}

/// One MCAP file of a bag.
struct BagFile {
    path: PathBuf,
    bytes: BagBytes,
}

impl BagFile {
    fn open(path: PathBuf) -> Result<Self, BagError> {
        let file = File::open(&path).map_err(|source| BagError::Io { path: path.clone(), source })?;
        // SAFETY: the mapping is read-only; a file truncated under us while mapped is the one
        // case mmap cannot guard, as for every mmap-based MCAP reader.
        let map = unsafe { memmap2::Mmap::map(&file) }.map_err(|source| BagError::Io { path: path.clone(), source })?;
        Self::checked(path, BagBytes::Mapped(map))
    }

    fn checked(path: PathBuf, bytes: BagBytes) -> Result<Self, BagError> {
        let data = bytes.bytes();
        if data.len() < mcap::MAGIC.len() || &data[..mcap::MAGIC.len()] != mcap::MAGIC {
            return Err(BagError::Mcap { path, source: mcap::McapError::BadMagic });
        }
        Ok(Self { path, bytes })
    }
}

/// A rosbag2 bag: one MCAP file, or a rosbag2 folder of them (see [`bag_files`]), memory-mapped
/// (or in memory), read within [`ReadLimits`]; a folder's files read as one bag. Clones are
/// cheap and share the mapped files (a reader can go to a worker thread).
#[derive(Clone)]
pub struct BagReader {
    path: PathBuf,
    files: std::sync::Arc<[BagFile]>,
    limits: ReadLimits,
}

impl BagReader {
    /// Opens and maps a bag: an `.mcap` file, or a rosbag2 folder (`metadata.yaml` naming its
    /// `.mcap` files, or just `.mcap` files, read in name order). Checks each file's magic so that
    /// a non-MCAP file fails here.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, BagError> {
        let path = path.as_ref().to_owned();
        let files = bag_files(&path)?.into_iter().map(BagFile::open).collect::<Result<Vec<_>, _>>()?;
        Ok(Self { path, files: files.into(), limits: ReadLimits::default() })
    }

    /// A reader over a bag already in memory, for fuzzing and tests: reads exactly as
    /// [`open`](Self::open) would read a file holding `bytes`; `path` only names it in errors.
    pub fn from_bytes(path: impl Into<PathBuf>, bytes: Vec<u8>) -> Result<Self, BagError> {
        let path = path.into();
        let file = BagFile::checked(path.clone(), BagBytes::Owned(bytes))?;
        Ok(Self { path, files: vec![file].into(), limits: ReadLimits::default() })
    }

    /// The same reader with other limits (the defaults suit every valid bag).
    pub fn with_limits(mut self, limits: ReadLimits) -> Self {
        self.limits = limits;
        self
    }

    /// The limits this reader reads within.
    pub fn limits(&self) -> ReadLimits {
        self.limits
    }

    /// Path of the bag (the file, or the folder).
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The MCAP files read, in order (one for a single-file bag).
    pub fn files(&self) -> impl Iterator<Item = &Path> + '_ {
        self.files.iter().map(|f| f.path.as_path())
    }

    /// Every message in file order (the files of a folder merged by log time: a split bag's
    /// files follow each other, overlapping ones interleave), CDR-encoded. A truncated or corrupt file yields an error
    /// item where it breaks (after every intact message before it): record lengths are checked
    /// against the file, chunk sizes against [`ReadLimits`], CRCs where the writer stored them;
    /// no message of a chunk that fails its CRC is yielded, and a data section CRC mismatch
    /// with no damaged record to point at is reported before any message.
    /// Errors name the file they are in. Each file streams (a folder's files hold at most one
    /// chunk each in memory at a time).
    pub fn messages(&self) -> impl Iterator<Item = Result<RawMessage, BagError>> + '_ {
        let limits = self.limits;
        let streams: Vec<_> = self
            .files
            .iter()
            .map(|f| {
                std::iter::once(()).flat_map(move |()| match &f.bytes {
                    BagBytes::Mapped(map) => scan::Scan::over_map(map, f.path.clone(), limits),
                    BagBytes::Owned(bytes) => scan::Scan::new(bytes, f.path.clone(), limits),
                })
            })
            .collect();
        MergeByTime::new(streams, |m: &RawMessage| m.log_time_ns)
    }

    /// The messages of one topic, decoded as `T`, in log-time order. Where every file has an
    /// MCAP summary with chunk indexes, only the chunks that hold the topic are read (a label
    /// table written once costs one chunk, not a pass over the bag); otherwise, or when the
    /// index does not match the file, the whole bag is scanned, which names any damage.
    pub fn read_topic<T: RosMessage>(&self, topic: &str) -> Result<Vec<(u64, T)>, BagError> {
        if let Some(found) = self.read_topic_indexed::<T>(topic) {
            return found;
        }
        let mut out = Vec::new();
        for (index, m) in self.messages().enumerate() {
            let m = m?;
            if m.topic == topic {
                out.push((m.log_time_ns, m.decode::<T>(&self.path, index)?));
            }
        }
        Ok(out)
    }

    /// [`BagReader::read_topic`] through the files' chunk indexes; `None` when a file has no
    /// usable index (no summary, no chunk indexes, an index past the end or a chunk that does
    /// not decode): the caller scans instead.
    fn read_topic_indexed<T: RosMessage>(&self, topic: &str) -> Option<Result<Vec<(u64, T)>, BagError>> {
        let mut out = Vec::new();
        for f in self.files.iter() {
            let bytes = f.bytes.bytes();
            let summary = mcap::Summary::read(bytes).ok()??;
            if summary.chunk_indexes.is_empty() {
                return None;
            }
            let channels: Vec<u16> = summary.channels.values().filter(|c| c.topic == topic).map(|c| c.id).collect();
            for chunk in &summary.chunk_indexes {
                if !channels.iter().any(|id| chunk.message_index_offsets.contains_key(id)) {
                    continue;
                }
                for m in summary.stream_chunk(bytes, chunk).ok()? {
                    let m = m.ok()?;
                    if !channels.contains(&m.channel.id) {
                        continue;
                    }
                    let raw = RawMessage {
                        topic: topic.to_string(),
                        type_name: m.channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                        log_time_ns: m.log_time,
                        publish_time_ns: m.publish_time,
                        data: m.data.into_owned(),
                    };
                    let index = out.len();
                    out.push((raw.log_time_ns, raw.decode::<T>(&f.path, index)));
                }
            }
        }
        out.sort_by_key(|(t, _)| *t);
        Some(out.into_iter().map(|(t, r)| r.map(|m| (t, m))).collect())
    }

    /// Topics, counts, rates and time span. Scans the whole file, so a truncated bag is reported
    /// as an error rather than summarised from a stale index.
    pub fn info(&self) -> Result<BagInfo, BagError> {
        let mut topics: BTreeMap<String, TopicInfo> = BTreeMap::new();
        let mut count = 0u64;
        let (mut start, mut end) = (u64::MAX, 0u64);
        for m in self.messages() {
            let m = m?;
            count += 1;
            start = start.min(m.log_time_ns);
            end = end.max(m.log_time_ns);
            let t = topics.entry(m.topic.clone()).or_insert_with(|| TopicInfo {
                name: m.topic.clone(),
                type_name: m.type_name.clone(),
                count: 0,
                serialization_format: "cdr".into(),
                rate_hz: 0.0,
                first_ns: m.log_time_ns,
                last_ns: m.log_time_ns,
            });
            t.count += 1;
            t.first_ns = t.first_ns.min(m.log_time_ns);
            t.last_ns = t.last_ns.max(m.log_time_ns);
        }
        let mut topics: Vec<TopicInfo> = topics.into_values().collect();
        for t in &mut topics {
            let span_s = (t.last_ns - t.first_ns) as f64 * 1e-9;
            t.rate_hz = if t.count > 1 && span_s > 0.0 { (t.count - 1) as f64 / span_s } else { 0.0 };
        }
        let profile = self.files.first().and_then(|f| scan::header_profile(f.bytes.bytes())).unwrap_or_default();
        if count == 0 {
            start = 0;
        }
        let size_bytes = self.files.iter().map(|f| f.bytes.bytes().len() as u64).sum();
        Ok(BagInfo { topics, start_ns: start, end_ns: end, message_count: count, size_bytes, profile })
    }
}

/// QoS a topic was offered with, stored in the channel metadata as rosbag2 does so that
/// `ros2 bag play` re-offers it (latched topics stay latched).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RecordedQos {
    /// Reliable, volatile, keep last 10.
    Reliable,
    /// Best effort sensor data.
    SensorData,
    /// Reliable, transient local (`/tf_static`, maps).
    Latched,
}

impl RecordedQos {
    fn yaml(self) -> String {
        let (reliability, durability) = match self {
            RecordedQos::Reliable => (1, 2),
            RecordedQos::SensorData => (2, 2),
            RecordedQos::Latched => (1, 1),
        };
        format!(
            "- history: 1\n  depth: 10\n  reliability: {reliability}\n  durability: {durability}\n  deadline:\n    sec: 9223372036\n    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n  avoid_ros_namespace_conventions: false\n"
        )
    }
}

/// Writes a rosbag2 MCAP file atomically.
pub struct BagWriter {
    final_path: PathBuf,
    tmp: Option<AtomicFile>,
    writer: Option<mcap::Writer<BufWriter<File>>>,
    schemas: HashMap<&'static str, u16>,
    channels: HashMap<String, (u16, &'static str)>,
    sequence: u32,
}

impl BagWriter {
    /// Starts a bag that appears at `path` only when [`finish`](Self::finish) succeeds; refused
    /// when `path` exists and is not a regular file (a device, symlink, FIFO or folder).
    pub fn create(path: impl AsRef<Path>) -> Result<Self, BagError> {
        Self::create_checked(path, &[])
    }

    /// [`create`](Self::create), also refusing a `path` that is one of `inputs` (the recording
    /// being imported), before any work is done.
    pub fn create_checked(path: impl AsRef<Path>, inputs: &[&Path]) -> Result<Self, BagError> {
        let final_path = path.as_ref().to_owned();
        let tmp = AtomicFile::create(&final_path, inputs, ".o3dsim-bag-", ".part")?;
        let file = tmp.reopen()?;
        let opts = mcap::WriteOptions::new()
            .profile("ros2")
            .library(concat!("o3dsim ", env!("CARGO_PKG_VERSION")))
            .compression(Some(mcap::Compression::Zstd))
            .chunk_size(Some(4 * 1024 * 1024));
        let writer = opts
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(|source| BagError::Mcap { path: final_path.clone(), source })?;
        Ok(Self {
            final_path,
            tmp: Some(tmp),
            writer: Some(writer),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            sequence: 0,
        })
    }

    fn mcap_err(&self, source: mcap::McapError) -> BagError {
        BagError::Mcap { path: self.final_path.clone(), source }
    }

    fn channel(
        &mut self,
        topic: &str,
        type_name: &'static str,
        definition: &'static str,
        qos: RecordedQos,
    ) -> Result<u16, BagError> {
        if let Some((id, t)) = self.channels.get(topic) {
            if *t != type_name {
                return Err(BagError::WrongType {
                    path: self.final_path.clone(),
                    topic: topic.into(),
                    found: (*t).into(),
                    expected: type_name,
                });
            }
            return Ok(*id);
        }
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.mcap_err(mcap::McapError::UnexpectedEof));
        };
        let schema_id = match self.schemas.get(type_name) {
            Some(id) => *id,
            None => {
                let id = writer
                    .add_schema(type_name, "ros2msg", definition.as_bytes())
                    .map_err(|source| BagError::Mcap { path: self.final_path.clone(), source })?;
                self.schemas.insert(type_name, id);
                id
            }
        };
        let mut meta = BTreeMap::new();
        meta.insert("offered_qos_profiles".to_string(), qos.yaml());
        let id = writer
            .add_channel(schema_id, topic, "cdr", &meta)
            .map_err(|source| BagError::Mcap { path: self.final_path.clone(), source })?;
        self.channels.insert(topic.to_string(), (id, type_name));
        Ok(id)
    }

    /// Appends a message; the first message on a topic fixes its type.
    pub fn write<T: RosMessage>(&mut self, topic: &str, log_time_ns: u64, msg: &T) -> Result<(), BagError> {
        let qos = if topic == "/tf_static" { RecordedQos::Latched } else { RecordedQos::Reliable };
        self.write_with_qos(topic, log_time_ns, msg, qos)
    }

    /// Appends a message, recording the QoS it is offered with.
    pub fn write_with_qos<T: RosMessage>(
        &mut self,
        topic: &str,
        log_time_ns: u64,
        msg: &T,
        qos: RecordedQos,
    ) -> Result<(), BagError> {
        let data = o3dsim_msgs::encode(msg).map_err(|source| BagError::Encode {
            topic: topic.into(),
            type_name: T::TYPE_NAME,
            source,
        })?;
        let channel_id = self.channel(topic, T::TYPE_NAME, T::DEFINITION, qos)?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        let Some(writer) = self.writer.as_mut() else {
            return Err(self.mcap_err(mcap::McapError::UnexpectedEof));
        };
        writer
            .write_to_known_channel(&header, &data)
            .map_err(|source| BagError::Mcap { path: self.final_path.clone(), source })
    }

    /// Number of messages written so far.
    pub fn message_count(&self) -> u32 {
        self.sequence
    }

    /// Writes the summary, syncs and renames the file into place.
    pub fn finish(mut self) -> Result<PathBuf, BagError> {
        let io = |path: &Path, source| BagError::Io { path: path.to_owned(), source };
        if let Some(mut writer) = self.writer.take() {
            writer.finish().map_err(|source| BagError::Mcap { path: self.final_path.clone(), source })?;
            let buf = writer.into_inner();
            let file = buf.into_inner().map_err(|e| io(&self.final_path, e.into_error()))?;
            file.sync_all().map_err(|e| io(&self.final_path, e))?;
        }
        if let Some(tmp) = self.tmp.take() {
            // A bag is data others read (ros2 bag, Foxglove): 0644.
            tmp.commit(0o644)?;
        }
        Ok(self.final_path.clone())
    }
}

impl Drop for BagWriter {
    fn drop(&mut self) {
        // An unfinished bag is abandoned: the temporary file is removed by AtomicFile's drop.
        if let Some(writer) = self.writer.as_mut() {
            let _ = writer.flush();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use o3dsim_msgs::{Header, Image, StringMsg};

    #[test]
    fn write_then_read_back() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut w = BagWriter::create(&path).unwrap();
        for i in 0..5u64 {
            let img = Image {
                header: Header::new(i as i64, "cam"),
                height: 1,
                width: 2,
                encoding: "16UC1".into(),
                is_bigendian: 0,
                step: 4,
                data: vec![1, 2, 3, i as u8],
            };
            w.write("/img", 1_000 + i * 100, &img).unwrap();
        }
        w.write("/cmd", 1_050, &StringMsg { data: "hi".into() }).unwrap();
        assert!(!path.exists(), "bag visible before finish");
        w.finish().unwrap();
        let r = BagReader::open(&path).unwrap();
        let info = r.info().unwrap();
        assert_eq!(info.message_count, 6);
        assert_eq!(info.profile, "ros2");
        assert_eq!(info.topics[1].name, "/img");
        assert_eq!(info.topics[1].count, 5);
        assert_eq!((info.start_ns, info.end_ns), (1_000, 1_400));
        let imgs = r.read_topic::<Image>("/img").unwrap();
        assert_eq!(imgs[4].1.data, vec![1, 2, 3, 4]);
        assert!(r.read_topic::<StringMsg>("/img").is_err());
    }

    #[test]
    fn a_topic_is_read_from_its_chunks_alone_and_equals_the_full_scan() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut w = BagWriter::create(&path).unwrap();
        w.write("/labels", 5, &StringMsg { data: "table".into() }).unwrap();
        // Enough bulk for several chunks after the one that holds the label message.
        for i in 0..400u64 {
            w.write("/cmd", 10 + i, &StringMsg { data: format!("{i}").repeat(20_000) }).unwrap();
        }
        w.write("/labels", 9_000, &StringMsg { data: "late".into() }).unwrap();
        w.finish().unwrap();
        let r = BagReader::open(&path).unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
        let label_ids: Vec<u16> = summary.channels.values().filter(|c| c.topic == "/labels").map(|c| c.id).collect();
        let with_labels = summary
            .chunk_indexes
            .iter()
            .filter(|c| label_ids.iter().any(|id| c.message_index_offsets.contains_key(id)))
            .count();
        assert!(summary.chunk_indexes.len() > with_labels, "only some chunks hold the topic");
        let indexed = r.read_topic_indexed::<StringMsg>("/labels").expect("an index").unwrap();
        let got: Vec<(u64, String)> = indexed.into_iter().map(|(t, m)| (t, m.data)).collect();
        assert_eq!(got, vec![(5, "table".to_string()), (9_000, "late".to_string())]);
        let scanned: Vec<(u64, String)> = r
            .messages()
            .map(Result::unwrap)
            .filter(|m| m.topic == "/labels")
            .map(|m| (m.log_time_ns, m.decode::<StringMsg>(&path, 0).unwrap().data))
            .collect();
        assert_eq!(got, scanned);
        assert!(r.read_topic_indexed::<Image>("/labels").expect("an index").is_err(), "types are checked");
        // A truncated bag has no summary: the scan reads it, and names the damage.
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let rc = BagReader::open(&cut).unwrap();
        assert!(rc.read_topic_indexed::<StringMsg>("/labels").is_none());
        assert!(rc.read_topic::<StringMsg>("/labels").is_err());
    }

    #[test]
    fn dropped_writer_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        {
            let mut w = BagWriter::create(&path).unwrap();
            w.write("/cmd", 1, &StringMsg { data: "x".into() }).unwrap();
        }
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    }

    #[test]
    fn truncated_bag_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.mcap");
        let mut w = BagWriter::create(&path).unwrap();
        for i in 0..50u64 {
            w.write("/cmd", i, &StringMsg { data: "x".repeat(1000) }).unwrap();
        }
        w.finish().unwrap();
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.path().join("cut.mcap");
        std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
        let r = BagReader::open(&cut).unwrap();
        let err = r.info().unwrap_err().to_string();
        assert!(err.contains("cut.mcap"), "{err}");
        std::fs::write(&cut, b"not an mcap at all").unwrap();
        assert!(BagReader::open(&cut).is_err());
    }
}
