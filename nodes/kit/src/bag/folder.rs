//! rosbag2 bag folders (`ros2 bag record` output): `metadata.yaml` plus one or more `.mcap`
//! files, split by size or duration, read as one bag; and the log-time merge of their messages.

use std::path::{Path, PathBuf};

use super::BagError;

/// Name of the file rosbag2 writes beside the storage files.
pub const METADATA_FILE: &str = "metadata.yaml";

/// The files of the bag at `path`, in the order they are read: `path` itself when it is a file;
/// for a folder, the `relative_file_paths` of its `metadata.yaml` (which must name the `mcap`
/// storage and files that exist), or without one its `.mcap` files in name order (said in a
/// warning).
pub fn bag_files(path: &Path) -> Result<Vec<PathBuf>, BagError> {
    if !path.is_dir() {
        return Ok(vec![path.to_owned()]);
    }
    let metadata = path.join(METADATA_FILE);
    if metadata.is_file() {
        return files_from_metadata(path, &metadata);
    }
    let entries = std::fs::read_dir(path).map_err(|source| BagError::Io { path: path.to_owned(), source })?;
    let mut files = Vec::new();
    for entry in entries {
        let entry = entry.map_err(|source| BagError::Io { path: path.to_owned(), source })?;
        let p = entry.path();
        if p.is_file() && p.extension().is_some_and(|e| e == "mcap") {
            files.push(p);
        }
    }
    files.sort();
    if files.is_empty() {
        return Err(BagError::Folder {
            path: path.to_owned(),
            message: format!("not a bag: no {METADATA_FILE} and no .mcap files"),
        });
    }
    tracing::warn!(
        folder = %path.display(),
        files = files.len(),
        "no {METADATA_FILE}: reading the folder's .mcap files in name order"
    );
    Ok(files)
}

fn folder_err(metadata: &Path, message: impl Into<String>) -> BagError {
    BagError::Folder { path: metadata.to_owned(), message: message.into() }
}

/// The storage files `metadata.yaml` lists, checked to exist.
fn files_from_metadata(dir: &Path, metadata: &Path) -> Result<Vec<PathBuf>, BagError> {
    let text =
        std::fs::read_to_string(metadata).map_err(|source| BagError::Io { path: metadata.to_owned(), source })?;
    let doc: serde_norway::Value =
        serde_norway::from_str(&text).map_err(|e| folder_err(metadata, format!("not valid YAML: {e}")))?;
    let info = doc
        .get("rosbag2_bagfile_information")
        .ok_or_else(|| folder_err(metadata, "no rosbag2_bagfile_information: not a rosbag2 metadata file"))?;
    let storage = info.get("storage_identifier").and_then(|s| s.as_str()).unwrap_or("");
    if storage != "mcap" {
        return Err(BagError::Storage { path: metadata.to_owned(), storage: storage.to_owned() });
    }
    let listed = info
        .get("relative_file_paths")
        .and_then(|p| p.as_sequence())
        .ok_or_else(|| folder_err(metadata, "no relative_file_paths list"))?;
    let mut files = Vec::with_capacity(listed.len());
    for entry in listed {
        let rel = entry.as_str().ok_or_else(|| folder_err(metadata, "relative_file_paths holds a non-string"))?;
        let file = dir.join(rel);
        if !file.is_file() {
            return Err(BagError::MissingFile { metadata: metadata.to_owned(), file });
        }
        files.push(file);
    }
    if files.is_empty() {
        return Err(folder_err(metadata, "relative_file_paths is empty: the bag has no files"));
    }
    Ok(files)
}

/// Merges streams that are each in log-time order (or nearly: ties and disorder inside one
/// stream keep its order) into one: the earliest head goes first, the earlier stream on ties, so
/// streams that do not overlap are simply concatenated. An error is yielded as soon as it is met
/// and ends nothing by itself (the streams end themselves after an error). Each stream is
/// started only when first polled and holds at most its own read-ahead.
pub struct MergeByTime<I: Iterator, F> {
    streams: Vec<I>,
    heads: Vec<Option<I::Item>>,
    ended: Vec<bool>,
    key: F,
}

impl<T, E, I, F> MergeByTime<I, F>
where
    I: Iterator<Item = Result<T, E>>,
    F: Fn(&T) -> u64,
{
    /// Merges `streams` by `key` (log time, ns).
    pub fn new(streams: Vec<I>, key: F) -> Self {
        let n = streams.len();
        Self { streams, heads: (0..n).map(|_| None).collect(), ended: vec![false; n], key }
    }
}

impl<T, E, I, F> Iterator for MergeByTime<I, F>
where
    I: Iterator<Item = Result<T, E>>,
    F: Fn(&T) -> u64,
{
    type Item = Result<T, E>;

    fn next(&mut self) -> Option<Self::Item> {
        let mut best: Option<(usize, u64)> = None;
        for i in 0..self.streams.len() {
            if self.heads[i].is_none() && !self.ended[i] {
                self.heads[i] = self.streams[i].next();
                self.ended[i] = self.heads[i].is_none();
            }
            match &self.heads[i] {
                Some(Err(_)) => return self.heads[i].take(),
                Some(Ok(m)) => {
                    let k = (self.key)(m);
                    if best.is_none_or(|(_, b)| k < b) {
                        best = Some((i, k));
                    }
                }
                None => {}
            }
        }
        best.and_then(|(i, _)| self.heads[i].take())
    }
}

/// Writes `metadata.yaml` (rosbag2 bag information, format version 5, storage `mcap`) into
/// `folder` for its one storage file `file_name`, from that file's own MCAP summary: the topics
/// with their types, message counts and recorded QoS (`offered_qos_profiles`), the time span
/// and the message count; so `ros2 bag info/play` and rosbags read the folder as a bag.
/// Written atomically (a temporary file renamed over it).
pub fn write_metadata(folder: &Path, file_name: &str) -> Result<(), BagError> {
    let file = folder.join(file_name);
    let io = |path: &Path| {
        let path = path.to_owned();
        move |source| BagError::Io { path, source }
    };
    let opened = std::fs::File::open(&file).map_err(io(&file))?;
    // SAFETY: as in `BagFile::open`: the file was just written by this process and is not
    // modified while mapped; the summary is read from the end without touching the rest.
    let bytes = unsafe { memmap2::Mmap::map(&opened) }.map_err(io(&file))?;
    let bad = |message: String| BagError::Folder { path: file.clone(), message };
    let summary = mcap::Summary::read(&bytes)
        .map_err(|e| bad(format!("no readable MCAP summary: {e}")))?
        .ok_or_else(|| bad("the MCAP file has no summary section".into()))?;
    let stats = summary.stats.as_ref().ok_or_else(|| bad("the MCAP summary has no statistics".into()))?;
    let (start_ns, end_ns) = (stats.message_start_time, stats.message_end_time.max(stats.message_start_time));
    let mut channels: Vec<_> = summary.channels.values().collect();
    channels.sort_by(|a, b| a.topic.cmp(&b.topic));
    let topics: Vec<serde_json::Value> = channels
        .iter()
        .map(|c| {
            serde_json::json!({
                "topic_metadata": {
                    "name": c.topic,
                    "type": c.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                    "serialization_format": c.message_encoding,
                    "offered_qos_profiles": c.metadata.get("offered_qos_profiles").cloned().unwrap_or_default(),
                },
                "message_count": stats.channel_message_counts.get(&c.id).copied().unwrap_or(0),
            })
        })
        .collect();
    let starting_time = serde_json::json!({ "nanoseconds_since_epoch": start_ns });
    let duration = serde_json::json!({ "nanoseconds": end_ns - start_ns });
    let message_count = stats.message_count;
    let info = serde_json::json!({
        "rosbag2_bagfile_information": {
            "version": 5,
            "storage_identifier": "mcap",
            "duration": duration,
            "starting_time": starting_time,
            "message_count": message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [file_name],
            "files": [{
                "path": file_name,
                "starting_time": starting_time,
                "duration": duration,
                "message_count": message_count,
            }],
        }
    });
    let text = serde_norway::to_string(&info).map_err(|e| bad(format!("metadata not encoded: {e}")))?;
    let target = folder.join(METADATA_FILE);
    let tmp = folder.join(format!(".{METADATA_FILE}.tmp"));
    std::fs::write(&tmp, text).map_err(io(&tmp))?;
    std::fs::rename(&tmp, &target).map_err(io(&target))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn merge_concatenates_and_interleaves() {
        let a: Vec<Result<u64, ()>> = vec![Ok(1), Ok(2), Ok(5)];
        let b: Vec<Result<u64, ()>> = vec![Ok(2), Ok(3), Ok(9)];
        let got: Vec<u64> = MergeByTime::new(vec![a.into_iter(), b.into_iter()], |t| *t).map(|r| r.unwrap()).collect();
        assert_eq!(got, vec![1, 2, 2, 3, 5, 9]);
        let a: Vec<Result<u64, ()>> = vec![Ok(1), Err(())];
        let b: Vec<Result<u64, ()>> = vec![Ok(7)];
        let got: Vec<Result<u64, ()>> = MergeByTime::new(vec![a.into_iter(), b.into_iter()], |t| *t).collect();
        assert_eq!(got, vec![Ok(1), Err(()), Ok(7)]);
    }

    #[test]
    fn folder_errors() {
        let dir = tempfile::tempdir().unwrap();
        assert!(matches!(bag_files(dir.path()), Err(BagError::Folder { .. })));
        let meta = dir.path().join(METADATA_FILE);
        std::fs::write(&meta, "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: sqlite3\n  relative_file_paths: [a_0.db3]\n").unwrap();
        let e = bag_files(dir.path()).unwrap_err().to_string();
        assert!(e.contains("sqlite3"), "{e}");
        std::fs::write(&meta, "rosbag2_bagfile_information:\n  version: 9\n  storage_identifier: mcap\n  relative_file_paths: [a_0.mcap]\n").unwrap();
        let e = bag_files(dir.path()).unwrap_err().to_string();
        assert!(e.contains("a_0.mcap"), "{e}");
    }
}
