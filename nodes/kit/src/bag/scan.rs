//! Bounded, CRC-checked walk over the records of an MCAP file held in memory.
//!
//! The `mcap` crate's `MessageStream` reads chunks with no record length limit and trusts every
//! declared length, so one flipped byte can make it allocate tens of gigabytes; it checks no CRC
//! unless asked. This walk uses the crate's sans-io reader with its limits and CRC options:
//!
//! * the data section CRC, where the file's footer locates it, is checked before any message is
//!   yielded: damage outside every chunk (a chunk's opcode flipped into one readers must skip)
//!   would otherwise drop messages silently. On a mismatch a dry walk looks for the damaged
//!   record; if it finds one the walk reports it there (after the messages of the chunks before
//!   it, each vouched for by its own CRC), else the data end is reported before any message;
//! * top-level records: each length must fit in the bytes left in the file (checked here before
//!   the reader sees it), the summary section CRC (and the data section CRC of a file whose end
//!   is missing) checked by the reader;
//! * each chunk: its declared uncompressed size is bounded by [`ReadLimits`] before anything is
//!   decompressed, then it is read by a second sans-io reader whose record length limit is that
//!   size, with the chunk CRC checked; its messages are released only once the whole chunk has
//!   passed, so a damaged chunk never yields a message;
//! * every string and byte field of a record we parse must fit in its record before the crate's
//!   parser (which reserves what a length field says) is called.

use std::collections::VecDeque;
use std::path::PathBuf;

use mcap::read::ChannelAccumulator;
use mcap::records::{op, Record};
use mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use mcap::McapError;

use super::{BagError, RawMessage};

/// Opcode byte plus 64-bit length that start every MCAP record.
const RECORD_PREFIX_BYTES: usize = 1 + 8;
/// A footer record: prefix, summary start, summary offset start, summary CRC.
const FOOTER_RECORD_BYTES: usize = RECORD_PREFIX_BYTES + 8 + 8 + 4;
/// A data end record: prefix, data section CRC.
const DATA_END_RECORD_BYTES: usize = RECORD_PREFIX_BYTES + 4;

/// What reading a bag may allocate and what it checks. The defaults accept every valid bag and
/// refuse declared sizes no real chunk can have.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ReadLimits {
    /// Largest uncompressed size a chunk may declare, bytes. Writers use chunks of a few MiB
    /// (`ros2 bag` 768 KiB, this crate 4 MiB); the default is 1 GiB.
    pub max_chunk_uncompressed_bytes: u64,
    /// Largest ratio of a compressed chunk's declared uncompressed size to its compressed size.
    /// zstd's best case is a 4-byte RLE block for 128 KiB (32 768:1) and lz4's about 255:1, so
    /// the default 65 536 never refuses a valid chunk but caps what a small file may claim.
    pub max_compression_ratio: u64,
    /// Check the chunk CRCs and the data and summary section CRCs (each where the writer stored
    /// one; 0 means "not computed" in MCAP). On by default: without it a flipped byte in a chunk
    /// can silently change a message.
    pub validate_crcs: bool,
}

impl Default for ReadLimits {
    fn default() -> Self {
        Self { max_chunk_uncompressed_bytes: 1 << 30, max_compression_ratio: 1 << 16, validate_crcs: true }
    }
}

/// What is wrong with one record of a bag (see [`BagError::Corrupt`], which says where).
#[derive(Debug, thiserror::Error)]
pub enum Damage {
    /// The stored CRC32 does not match the bytes.
    #[error("CRC mismatch (stored {stored:#010x}, computed {computed:#010x})")]
    CrcMismatch {
        /// CRC the writer stored.
        stored: u32,
        /// CRC of the bytes read.
        computed: u32,
    },
    /// A record says it is longer than what is left of the file.
    #[error(
        "record length {length_bytes} bytes exceeds the {left_bytes} bytes left in the file (truncated or corrupt)"
    )]
    RecordTooLong {
        /// Declared length.
        length_bytes: u64,
        /// Bytes after the record's opcode and length.
        left_bytes: u64,
    },
    /// A string or byte field says it is longer than what is left of its record.
    #[error("{field} length {length_bytes} bytes exceeds the {left_bytes} bytes left in the record")]
    FieldTooLong {
        /// Which field.
        field: &'static str,
        /// Declared length.
        length_bytes: u64,
        /// Bytes left in the record.
        left_bytes: u64,
    },
    /// A chunk declares an uncompressed size over a [`ReadLimits`] bound.
    #[error("declares {declared_bytes} uncompressed bytes, over the limit of {limit_bytes} ({why})")]
    ChunkTooLarge {
        /// Declared uncompressed size.
        declared_bytes: u64,
        /// The bound it broke.
        limit_bytes: u64,
        /// Which bound.
        why: &'static str,
    },
    /// Anything else the MCAP parser refused (bad magic, unknown channel, decompression error).
    #[error("{0}")]
    Mcap(McapError),
}

impl From<McapError> for Damage {
    fn from(e: McapError) -> Self {
        match e {
            McapError::BadChunkCrc { saved, calculated }
            | McapError::BadDataCrc { saved, calculated }
            | McapError::BadSummaryCrc { saved, calculated } => {
                Damage::CrcMismatch { stored: saved, computed: calculated }
            }
            other => Damage::Mcap(other),
        }
    }
}

/// Name of a record kind for error messages.
fn record_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        op::SUMMARY_OFFSET => "summary offset",
        op::DATA_END => "data end",
        _ => "record",
    }
}

/// Walks the fixed layout of a record body, checking that each field fits.
struct Fields<'a> {
    body: &'a [u8],
    pos: usize,
}

impl Fields<'_> {
    fn left(&self) -> usize {
        self.body.len() - self.pos
    }

    fn skip(&mut self, field: &'static str, n: u64) -> Result<(), Damage> {
        let left = self.left();
        match usize::try_from(n) {
            Ok(n) if n <= left => {
                self.pos += n;
                Ok(())
            }
            _ => Err(Damage::FieldTooLong { field, length_bytes: n, left_bytes: left as u64 }),
        }
    }

    fn u32(&mut self, field: &'static str) -> Result<u32, Damage> {
        let start = self.pos;
        self.skip(field, 4)?;
        let mut le = [0u8; 4];
        le.copy_from_slice(&self.body[start..start + 4]);
        Ok(u32::from_le_bytes(le))
    }

    /// A u32 length followed by that many bytes (MCAP strings and schema data).
    fn sized(&mut self, field: &'static str) -> Result<(), Damage> {
        let n = self.u32(field)?;
        self.skip(field, u64::from(n))
    }
}

/// Checks that every length-prefixed field of a record we parse fits in the record, so that the
/// parser never reserves more than the record holds. Returns the length of the fixed part (for
/// a chunk: its header, up to the compressed records).
fn check_fields(opcode: u8, body: &[u8]) -> Result<usize, Damage> {
    let mut f = Fields { body, pos: 0 };
    match opcode {
        op::HEADER => {
            f.sized("profile")?;
            f.sized("library")?;
        }
        op::SCHEMA => {
            f.skip("schema id", 2)?;
            f.sized("schema name")?;
            f.sized("schema encoding")?;
            f.sized("schema data")?;
        }
        op::CHANNEL => {
            f.skip("channel and schema ids", 4)?;
            f.sized("topic")?;
            f.sized("message encoding")?;
            let map_bytes = f.u32("channel metadata")?;
            let map_start = f.pos;
            f.skip("channel metadata", u64::from(map_bytes))?;
            f.pos = map_start;
            while f.pos - map_start < map_bytes as usize {
                f.sized("metadata key")?;
                f.sized("metadata value")?;
            }
        }
        op::MESSAGE => f.skip("message header", 2 + 4 + 8 + 8)?,
        op::CHUNK => {
            f.skip("chunk times, size and crc", 8 + 8 + 8 + 4)?;
            f.sized("compression")?;
            f.skip("compressed size", 8)?;
        }
        _ => {}
    }
    Ok(f.pos)
}

fn le_u64(bytes: &[u8], at: usize) -> Option<u64> {
    Some(u64::from_le_bytes(bytes.get(at..at.checked_add(8)?)?.try_into().ok()?))
}

fn le_u32(bytes: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(bytes.get(at..at.checked_add(4)?)?.try_into().ok()?))
}

/// Where the file's end says the data end record is, and the data section CRC it stores (not
/// 0). `None` when the end of the file does not locate one (truncated or damaged end, no CRC).
fn data_end(bytes: &[u8]) -> Option<(usize, u32)> {
    let magic = mcap::MAGIC.len();
    let footer_at = bytes.len().checked_sub(magic + FOOTER_RECORD_BYTES)?;
    if &bytes[bytes.len() - magic..] != mcap::MAGIC
        || bytes[footer_at] != op::FOOTER
        || le_u64(bytes, footer_at + 1)? != (FOOTER_RECORD_BYTES - RECORD_PREFIX_BYTES) as u64
    {
        return None;
    }
    // The summary, if any, starts right after the data end record; else the footer does.
    let summary_at = match le_u64(bytes, footer_at + RECORD_PREFIX_BYTES)? {
        0 => footer_at,
        s => usize::try_from(s).ok().filter(|&s| s <= footer_at)?,
    };
    let at = summary_at.checked_sub(DATA_END_RECORD_BYTES).filter(|&at| at >= magic)?;
    if bytes[at] != op::DATA_END || le_u64(bytes, at + 1)? != (DATA_END_RECORD_BYTES - RECORD_PREFIX_BYTES) as u64 {
        return None;
    }
    let stored = le_u32(bytes, at + RECORD_PREFIX_BYTES)?;
    (stored != 0).then_some((at, stored))
}

/// The profile in the header record, if the file starts with a well-formed one.
pub(super) fn header_profile(bytes: &[u8]) -> Option<String> {
    let prefix = bytes.get(mcap::MAGIC.len()..mcap::MAGIC.len() + RECORD_PREFIX_BYTES)?;
    if prefix[0] != op::HEADER {
        return None;
    }
    let start = mcap::MAGIC.len() + RECORD_PREFIX_BYTES;
    let end = start.checked_add(usize::try_from(le_u64(prefix, 1)?).ok()?)?;
    let body = bytes.get(start..end)?;
    check_fields(op::HEADER, body).ok()?;
    match mcap::parse_record(op::HEADER, body) {
        Ok(Record::Header(h)) => Some(h.profile),
        _ => None,
    }
}

/// Gives `reader` up to `need` of the bytes of `parts` (concatenated) after the first `*fed`.
/// Nothing left tells the reader it is at the end.
fn feed(reader: &mut LinearReader, parts: &[&[u8]], fed: &mut usize, need: usize) {
    let mut skip = *fed;
    for part in parts {
        if skip >= part.len() {
            skip -= part.len();
            continue;
        }
        let n = need.max(1).min(part.len() - skip);
        reader.insert(n).copy_from_slice(&part[skip..skip + n]);
        reader.notify_read(n);
        *fed += n;
        return;
    }
    reader.insert(0);
    reader.notify_read(0);
}

/// Resident mapped bytes behind a walk that are handed back at once (a few chunks' worth).
const RELEASE_SLAB_BYTES: usize = 8 << 20;
/// Alignment of the handed-back ranges: a multiple of every page size Linux uses (4-64 KiB).
const RELEASE_ALIGN_BYTES: usize = 64 << 10;

/// Iterator over the messages of an MCAP file; see the module doc for what it checks.
pub(super) struct Scan<'a> {
    bytes: &'a [u8],
    /// The mapping `bytes` is, when it is one: the pages the walk is past are handed back to the
    /// kernel (see [`Scan::release_behind`]), so that a walk's resident memory does not grow
    /// with the file.
    map: Option<&'a memmap2::Mmap>,
    /// Bytes at the start of the mapping already handed back.
    released: usize,
    path: PathBuf,
    limits: ReadLimits,
    reader: LinearReader,
    /// Bytes of `bytes` given to `reader`.
    fed: usize,
    /// Where the next top-level record starts.
    next_record: usize,
    after_footer: bool,
    past_data_end: bool,
    channels: ChannelAccumulator<'static>,
    /// Messages checked and ready to yield.
    ready: VecDeque<RawMessage>,
    /// The error to yield once `ready` is empty; the walk ends after it.
    failed: Option<BagError>,
    /// Whether the up-front data section check has run (it runs on the first `next`).
    started: bool,
    /// Whether that check may run: not in the dry walk it starts itself.
    check_data_first: bool,
    done: bool,
}

impl<'a> Scan<'a> {
    /// Starts a walk over a whole MCAP file (magic included).
    pub(super) fn new(bytes: &'a [u8], path: PathBuf, limits: ReadLimits) -> Self {
        Self {
            bytes,
            map: None,
            released: 0,
            path,
            limits,
            reader: Self::top_reader(bytes, limits, limits.validate_crcs),
            fed: 0,
            next_record: mcap::MAGIC.len(),
            after_footer: false,
            past_data_end: false,
            channels: ChannelAccumulator::default(),
            ready: VecDeque::new(),
            failed: None,
            started: false,
            check_data_first: limits.validate_crcs,
            done: false,
        }
    }

    /// A walk over a memory-mapped file that hands the pages behind it back to the kernel.
    pub(super) fn over_map(map: &'a memmap2::Mmap, path: PathBuf, limits: ReadLimits) -> Self {
        Self { map: Some(map), ..Self::new(map, path, limits) }
    }

    /// Drops the mapped pages before `upto` from this process's resident set once at least
    /// [`RELEASE_SLAB_BYTES`] of them are behind the walk (they are read again from the page
    /// cache or the file if touched again: the mapping is read-only and file-backed). Messages
    /// are copies, so nothing handed out points into them. Best effort: errors are ignored.
    fn release_behind(&mut self, upto: usize) {
        let Some(map) = self.map else { return };
        let end = upto.min(map.len()) / RELEASE_ALIGN_BYTES * RELEASE_ALIGN_BYTES;
        if end < self.released + RELEASE_SLAB_BYTES {
            return;
        }
        #[cfg(unix)]
        {
            // SAFETY: MADV_DONTNEED on a read-only, file-backed mapping only drops page-table
            // entries; later reads fault the same file contents back in (no zero-fill: the
            // mapping is not private-writable), so every slice of it stays valid.
            let _ = unsafe {
                map.unchecked_advise_range(memmap2::UncheckedAdvice::DontNeed, self.released, end - self.released)
            };
        }
        self.released = end;
    }

    /// The sans-io reader for the top-level records.
    fn top_reader(bytes: &[u8], limits: ReadLimits, validate_data_section_crc: bool) -> LinearReader {
        LinearReader::new_with_options(
            LinearReaderOptions::default()
                .with_emit_chunks(true)
                .with_record_length_limit(bytes.len())
                .with_validate_data_section_crc(validate_data_section_crc)
                .with_validate_summary_section_crc(limits.validate_crcs),
        )
    }

    /// Checks the data section CRC before anything is yielded (see the module doc). An `Err` is
    /// the error to report before any message.
    fn check_data_section(&mut self) -> Result<(), BagError> {
        if !self.check_data_first {
            return Ok(());
        }
        let Some((at, stored)) = data_end(self.bytes) else {
            // The streaming reader checks it when it gets there, if it does.
            return Ok(());
        };
        // Checked here, once.
        self.reader = Self::top_reader(self.bytes, self.limits, false);
        // In slabs, each handed back once hashed: the walk that follows reads them again.
        let mut hasher = crc32fast::Hasher::new();
        for (i, slab) in self.bytes[..at].chunks(RELEASE_SLAB_BYTES).enumerate() {
            hasher.update(slab);
            self.release_behind((i + 1) * RELEASE_SLAB_BYTES);
        }
        self.released = 0;
        let computed = hasher.finalize();
        if computed == stored {
            return Ok(());
        }
        let mut dry = Scan::new(self.bytes, self.path.clone(), self.limits);
        dry.map = self.map;
        dry.check_data_first = false;
        dry.reader = Self::top_reader(self.bytes, self.limits, false);
        if dry.any(|item| item.is_err()) {
            // This walk meets the same damaged record, and reports it where it is.
            return Ok(());
        }
        Err(self.corrupt(at, Damage::CrcMismatch { stored, computed }))
    }

    fn corrupt(&self, offset: usize, damage: Damage) -> BagError {
        let record = if self.after_footer {
            "end magic"
        } else if offset < mcap::MAGIC.len() {
            "start magic"
        } else {
            self.bytes.get(offset).map_or("record", |&opcode| record_name(opcode))
        };
        BagError::Corrupt { path: self.path.clone(), record, offset_bytes: offset as u64, damage }
    }

    /// Reads one top-level record. `Ok(false)` at the end of the file.
    fn step(&mut self) -> Result<bool, BagError> {
        let start = self.next_record;
        if !self.after_footer {
            if let Some(length_bytes) = le_u64(self.bytes, start + 1) {
                let left_bytes = (self.bytes.len() - start - RECORD_PREFIX_BYTES) as u64;
                if length_bytes > left_bytes {
                    return Err(self.corrupt(start, Damage::RecordTooLong { length_bytes, left_bytes }));
                }
            }
        }
        let (opcode, len) = loop {
            match self.reader.next_event() {
                None => return Ok(false),
                Some(Ok(LinearReadEvent::ReadRequest(need))) => {
                    feed(&mut self.reader, &[self.bytes], &mut self.fed, need);
                }
                Some(Ok(LinearReadEvent::Record { data, opcode })) => break (opcode, data.len()),
                Some(Err(e)) => return Err(self.corrupt(start, e.into())),
            }
        };
        let body_start = start + RECORD_PREFIX_BYTES;
        let bytes = self.bytes;
        let Some(body) = bytes.get(body_start..body_start + len) else {
            // The reader yields top-level records back to back; anything else is a reader bug.
            return Err(self.corrupt(start, Damage::Mcap(McapError::UnexpectedEof)));
        };
        self.next_record = body_start + len;
        match opcode {
            op::FOOTER => self.after_footer = true,
            op::DATA_END => self.past_data_end = true,
            // The summary repeats schemas and channels; like MessageStream, it is not re-read.
            _ if self.past_data_end => {}
            op::SCHEMA | op::CHANNEL | op::MESSAGE => {
                if let Some(m) = self.record(opcode, body).map_err(|d| self.corrupt(start, d))? {
                    self.ready.push_back(m);
                }
            }
            op::CHUNK => self.chunk(body, start)?,
            _ => {}
        }
        Ok(true)
    }

    /// Takes in a schema, channel or message record; returns the message.
    fn record(&mut self, opcode: u8, body: &[u8]) -> Result<Option<RawMessage>, Damage> {
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
            return Ok(None);
        }
        check_fields(opcode, body)?;
        match mcap::parse_record(opcode, body)? {
            Record::Schema { header, data } => self.channels.add_schema_from_slice(header, &data)?,
            Record::Channel(channel) => self.channels.add_channel(channel)?,
            Record::Message { header, data } => {
                let Some(channel) = self.channels.get(header.channel_id) else {
                    return Err(McapError::UnknownChannel(header.sequence, header.channel_id).into());
                };
                return Ok(Some(RawMessage {
                    topic: channel.topic.clone(),
                    type_name: channel.schema.as_ref().map(|s| s.name.clone()).unwrap_or_default(),
                    log_time_ns: header.log_time,
                    publish_time_ns: header.publish_time,
                    data: data.into_owned(),
                }));
            }
            _ => {}
        }
        Ok(None)
    }

    /// Reads a chunk record (body at file offset `start`), bounded and CRC-checked.
    fn chunk(&mut self, body: &[u8], start: usize) -> Result<(), BagError> {
        let header_len = check_fields(op::CHUNK, body).map_err(|d| self.corrupt(start, d))?;
        let header = match mcap::parse_record(op::CHUNK, body) {
            Ok(Record::Chunk { header, .. }) => header,
            Ok(_) => return Err(self.corrupt(start, Damage::Mcap(McapError::BadIndex))),
            Err(e) => return Err(self.corrupt(start, e.into())),
        };
        // parse_record checked that the compressed records fit in the body.
        let compressed = header.compressed_size;
        let declared = header.uncompressed_size;
        let (ratio_limit, ratio_why) = if header.compression.is_empty() {
            (compressed, "an uncompressed chunk holds its compressed size")
        } else {
            (compressed.saturating_mul(self.limits.max_compression_ratio), "max_compression_ratio x compressed size")
        };
        let too_large = if declared > self.limits.max_chunk_uncompressed_bytes {
            Some((self.limits.max_chunk_uncompressed_bytes, "max_chunk_uncompressed_bytes"))
        } else if declared > ratio_limit {
            Some((ratio_limit, ratio_why))
        } else {
            None
        };
        if let Some((limit_bytes, why)) = too_large {
            return Err(self.corrupt(start, Damage::ChunkTooLarge { declared_bytes: declared, limit_bytes, why }));
        }
        let chunk_len = header_len.saturating_add(usize::try_from(compressed).unwrap_or(usize::MAX));
        let Some(chunk) = body.get(..chunk_len) else {
            return Err(self.corrupt(start, Damage::Mcap(McapError::UnexpectedEoc)));
        };
        // Records inside may be no longer than the chunk's declared content (bounded above), nor
        // than the chunk itself (it is in the file).
        let inner_limit = usize::try_from(declared).unwrap_or(usize::MAX).max(chunk_len);
        let options = LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_validate_chunk_crcs(self.limits.validate_crcs)
            .with_record_length_limit(inner_limit);
        let mut inner = LinearReader::new_with_options(options);
        // The chunk again, with any padding after the compressed records dropped (the crate's
        // uncompressed-chunk path would subtract a record overrunning into it).
        let mut prefix = [0u8; RECORD_PREFIX_BYTES];
        prefix[0] = op::CHUNK;
        prefix[1..].copy_from_slice(&(chunk_len as u64).to_le_bytes());
        let parts: [&[u8]; 2] = [&prefix, chunk];
        let mut fed = 0;
        let crc_checked = self.limits.validate_crcs && header.uncompressed_crc != 0;
        let mut pending = Vec::new();
        loop {
            match inner.next_event() {
                None => break,
                Some(Ok(LinearReadEvent::ReadRequest(need))) => feed(&mut inner, &parts, &mut fed, need),
                Some(Ok(LinearReadEvent::Record { data, opcode })) => match self.record(opcode, data) {
                    Ok(Some(m)) => pending.push(m),
                    Ok(None) => {}
                    Err(d) => return Err(self.chunk_failed(start, d, pending, crc_checked)),
                },
                Some(Err(e)) => return Err(self.chunk_failed(start, e.into(), pending, crc_checked)),
            }
        }
        self.ready.extend(pending);
        Ok(())
    }

    /// The error for a chunk that broke. Its messages read so far are kept only when no CRC
    /// could vouch for them either way (they are then as good as the old reader's).
    fn chunk_failed(&mut self, start: usize, damage: Damage, pending: Vec<RawMessage>, crc_checked: bool) -> BagError {
        if !crc_checked {
            self.ready.extend(pending);
        }
        self.corrupt(start, damage)
    }
}

impl Iterator for Scan<'_> {
    type Item = Result<RawMessage, BagError>;

    fn next(&mut self) -> Option<Self::Item> {
        if !self.started {
            self.started = true;
            if let Err(e) = self.check_data_section() {
                self.done = true;
                return Some(Err(e));
            }
        }
        loop {
            if let Some(m) = self.ready.pop_front() {
                return Some(Ok(m));
            }
            if let Some(e) = self.failed.take() {
                return Some(Err(e));
            }
            if self.done {
                return None;
            }
            match self.step() {
                Ok(true) => self.release_behind(self.next_record),
                Ok(false) => self.done = true,
                Err(e) => {
                    self.done = true;
                    self.failed = Some(e);
                }
            }
        }
    }
}
