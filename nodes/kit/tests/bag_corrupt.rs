//! Corrupt and hostile MCAP input to `BagReader` (issue 13, "crashes on corrupt bags"): flipped
//! bytes, forged lengths and truncation give either the intact messages or an error naming the
//! file and offset, never a panic, a different message, or an allocation beyond the file and
//! the reader's limits.

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::collections::BTreeMap;
use std::io::Cursor;

use o3dsim_kit::bag::{BagError, BagReader, BagWriter, Damage, ReadLimits};
use o3dsim_msgs::{Header, Image, StringMsg};

/// Counts the largest single allocation of the current thread, so a test can assert that a
/// corrupt length never turns into a huge buffer.
struct Tracking;

thread_local! {
    static LARGEST_BYTES: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    let _ = LARGEST_BYTES.try_with(|c| c.set(c.get().max(size)));
}

// SAFETY: forwards every call to the system allocator unchanged.
unsafe impl GlobalAlloc for Tracking {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Tracking = Tracking;

/// No read of the small bags below may allocate a buffer this large (they are < 64 KiB; the
/// issue's crash asked for 73 GB).
const ALLOCATION_BOUND_BYTES: usize = 1 << 20;

/// The forged size from the issue.
const FORGED_BYTES: u64 = 73_015_558_170;

/// A message as compared here: topic, type, log time, publish time, payload.
type Msg = (String, String, u64, u64, Vec<u8>);

/// What a read gave: the messages before the first error, the error (if any), the largest
/// allocation made.
struct Read {
    messages: Vec<Msg>,
    error: Option<BagError>,
    largest_bytes: usize,
}

fn read_with(bytes: Vec<u8>, limits: ReadLimits) -> Read {
    LARGEST_BYTES.with(|c| c.set(0));
    let mut messages = Vec::new();
    let mut error = None;
    match BagReader::from_bytes("t.mcap", bytes) {
        Err(e) => error = Some(e),
        Ok(reader) => {
            let reader = reader.with_limits(limits);
            let mut items = reader.messages();
            for item in items.by_ref() {
                match item {
                    Ok(m) => messages.push((m.topic, m.type_name, m.log_time_ns, m.publish_time_ns, m.data)),
                    Err(e) => {
                        error = Some(e);
                        break;
                    }
                }
            }
            assert!(error.is_none() || items.next().is_none(), "items after the error");
        }
    }
    let largest_bytes = LARGEST_BYTES.with(|c| c.get());
    Read { messages, error, largest_bytes }
}

fn read(bytes: Vec<u8>) -> Read {
    read_with(bytes, ReadLimits::default())
}

/// Deterministic noise, so the zstd chunk has literals, matches and entropy-coded parts.
fn noise(seed: u64, n: usize) -> Vec<u8> {
    let mut x = seed.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1);
    (0..n)
        .map(|_| {
            x = x.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            (x >> 56) as u8
        })
        .collect()
}

/// A small bag from `BagWriter` (one zstd chunk): text, images of noise and of a pattern.
fn writer_bag() -> Vec<u8> {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    let mut w = BagWriter::create(&path).unwrap();
    for i in 0..30u64 {
        w.write("/chatter", 1_000 + i * 10, &StringMsg { data: format!("go to the sofa number {i}") }).unwrap();
        if i % 10 == 0 {
            let data = if i == 10 { vec![7u8; 1200] } else { noise(i, 1200) };
            let img = Image {
                header: Header::new(i as i64, "cam"),
                height: 20,
                width: 30,
                encoding: "16UC1".into(),
                is_bigendian: 0,
                step: 60,
                data,
            };
            w.write("/depth", 1_005 + i * 10, &img).unwrap();
        }
    }
    w.finish().unwrap();
    std::fs::read(&path).unwrap()
}

/// The same kind of bag written with the `mcap` crate directly, with options `BagWriter` does
/// not expose (small chunks, no compression, no chunks).
fn mcap_bag(options: mcap::WriteOptions, messages: u64) -> Vec<u8> {
    let mut w = options.profile("ros2").create(Cursor::new(Vec::new())).unwrap();
    let schema = w.add_schema("std_msgs/msg/String", "ros2msg", b"string data").unwrap();
    let chatter = w.add_channel(schema, "/chatter", "cdr", &BTreeMap::new()).unwrap();
    let other = w.add_channel(schema, "/other", "cdr", &BTreeMap::new()).unwrap();
    for i in 0..messages {
        let channel_id = if i % 3 == 0 { other } else { chatter };
        let header = mcap::records::MessageHeader { channel_id, sequence: i as u32, log_time: i, publish_time: i };
        let mut data = vec![0, 1, 0, 0];
        data.extend(format!("message {i} ").as_bytes());
        data.extend(noise(i, (i % 40) as usize));
        w.write_to_known_channel(&header, &data).unwrap();
    }
    w.finish().unwrap();
    w.into_inner().into_inner()
}

fn le_u64(bytes: &[u8], at: usize) -> u64 {
    u64::from_le_bytes(bytes[at..at + 8].try_into().unwrap())
}

fn le_u32(bytes: &[u8], at: usize) -> u32 {
    u32::from_le_bytes(bytes[at..at + 4].try_into().unwrap())
}

/// Where a chunk record and its fields lie in the file.
#[derive(Debug, Clone, Copy)]
struct ChunkAt {
    /// Start of the record (its opcode).
    offset: usize,
    /// The uncompressed-size field.
    uncompressed_size_at: usize,
    /// First byte of the (compressed) records.
    records_at: usize,
    /// Bytes of (compressed) records.
    records_len: usize,
}

/// The chunks of a well-formed file, found by walking its top-level records.
fn chunks(bytes: &[u8]) -> Vec<ChunkAt> {
    let mut out = Vec::new();
    let mut at = 8;
    while at + 9 <= bytes.len() {
        let opcode = bytes[at];
        let len = le_u64(bytes, at + 1) as usize;
        let body = at + 9;
        if opcode == 0x06 {
            let compression_len = le_u32(bytes, body + 28) as usize;
            let records_len = le_u64(bytes, body + 32 + compression_len) as usize;
            out.push(ChunkAt {
                offset: at,
                uncompressed_size_at: body + 16,
                records_at: body + 40 + compression_len,
                records_len,
            });
        }
        if opcode == 0x02 {
            break;
        }
        at = body + len;
    }
    out
}

/// `(end offset of the chunk record, messages in it)` for every chunk, from the file's own
/// summary and message indexes (independent of the reader under test).
fn chunk_message_counts(bytes: &[u8]) -> Vec<(usize, usize)> {
    let summary = mcap::Summary::read(bytes).unwrap().unwrap();
    summary
        .chunk_indexes
        .iter()
        .map(|ci| {
            let indexes = summary.read_message_indexes(bytes, ci).unwrap();
            let count = indexes.values().map(Vec::len).sum();
            ((ci.chunk_start_offset + ci.chunk_length) as usize, count)
        })
        .collect()
}

/// Checks the rule for a damaged file: the messages are the intact ones or a prefix of them
/// followed by an error, and no big allocation was made. Returns whether it was an error.
fn check_damaged(what: &str, got: &Read, want: &[Msg]) -> bool {
    assert!(got.largest_bytes <= ALLOCATION_BOUND_BYTES, "{what}: allocated {} bytes", got.largest_bytes);
    assert!(got.messages.len() <= want.len(), "{what}: {} messages, more than the {}", got.messages.len(), want.len());
    for (i, (g, w)) in got.messages.iter().zip(want).enumerate() {
        assert_eq!(g, w, "{what}: message {i} differs");
    }
    if got.error.is_none() {
        assert_eq!(got.messages.len(), want.len(), "{what}: messages lost without an error");
    }
    got.error.is_some()
}

#[test]
fn the_sample_bags_read_whole() {
    let bag = writer_bag();
    let got = read(bag.clone());
    assert!(got.error.is_none(), "{:?}", got.error);
    assert_eq!(got.messages.len(), 33);
    assert_eq!(got.messages[0].0, "/chatter");
    assert_eq!(got.messages[1].1, "sensor_msgs/msg/Image");
    assert_eq!(chunks(&bag).len(), 1);
    let small = mcap_bag(mcap::WriteOptions::new().chunk_size(Some(512)), 200);
    let got = read(small.clone());
    assert!(got.error.is_none(), "{:?}", got.error);
    assert_eq!(got.messages.len(), 200);
    assert!(chunks(&small).len() > 10, "{} chunks", chunks(&small).len());
}

/// The bag with its data section CRC set to 0 ("not computed"), so that only the chunk's own
/// checks stand between a flipped byte and a wrong message.
fn without_data_crc(mut bag: Vec<u8>) -> Vec<u8> {
    let mut at = 8;
    while bag[at] != 0x0f {
        at += 9 + le_u64(&bag, at + 1) as usize;
    }
    bag[at + 9..at + 13].copy_from_slice(&[0; 4]);
    bag
}

#[test]
fn flipped_bytes_in_a_zstd_chunk_give_the_same_messages_or_an_error() {
    for data_crc in [true, false] {
        let bag = if data_crc { writer_bag() } else { without_data_crc(writer_bag()) };
        let want = read(bag.clone()).messages;
        assert_eq!(want.len(), 33);
        let chunk = chunks(&bag)[0];
        let (mut in_chunk, mut flips) = (0, 0);
        for at in chunk.records_at..chunk.records_at + chunk.records_len {
            for mask in [0x01u8, 0x80, 0xff] {
                let mut b = bag.clone();
                b[at] ^= mask;
                let got = read(b);
                flips += 1;
                let what = format!("data crc {data_crc}, byte {at} ^ {mask:#x}");
                let Some(e) = check_damaged(&what, &got, &want).then(|| got.error.unwrap().to_string()) else {
                    // Only possible when no data section CRC covers the file: a flip in bytes
                    // zstd never needed, giving the same records (checked above).
                    assert!(!data_crc, "{what}: no error");
                    continue;
                };
                if e.starts_with(&format!("t.mcap: chunk at offset {}: ", chunk.offset)) {
                    // Messages of a chunk that failed are never yielded.
                    assert!(got.messages.is_empty(), "{what}: {} messages", got.messages.len());
                    in_chunk += 1;
                } else {
                    // The chunk decoded to the same records: the data section CRC still reports
                    // the damaged file, before any message.
                    assert!(data_crc, "{what}: {e}");
                    assert!(e.contains(": data end at offset ") && e.contains("CRC mismatch"), "{what}: {e}");
                    assert!(got.messages.is_empty(), "{what}: {} messages", got.messages.len());
                }
            }
        }
        // Nearly every flip of compressed bytes changes the content, and is caught at the chunk.
        assert!(in_chunk * 10 >= flips * 9, "data crc {data_crc}: only {in_chunk} of {flips} caught at the chunk");
    }
}

#[test]
fn flipped_bytes_anywhere_give_the_same_messages_or_an_error() {
    for bag in [writer_bag(), mcap_bag(mcap::WriteOptions::new().chunk_size(Some(512)), 60)] {
        let want = read(bag.clone()).messages;
        for at in 0..bag.len() {
            let mut b = bag.clone();
            b[at] ^= 0xff;
            let got = read(b);
            // Every byte of the file is covered by a CRC, a magic or a length, so none goes unseen.
            assert!(check_damaged(&format!("byte {at} of {}", bag.len()), &got, &want), "byte {at}: no error");
            let e = got.error.unwrap().to_string();
            assert!(e.starts_with("t.mcap: "), "byte {at}: {e}");
        }
    }
}

#[test]
fn a_flipped_payload_byte_is_a_crc_error_not_a_different_message() {
    // An uncompressed chunk: the flip reaches the message itself, only the CRC can tell.
    let bag = mcap_bag(mcap::WriteOptions::new().compression(None), 20);
    let want = read(bag.clone()).messages;
    let chunk = chunks(&bag)[0];
    let mut b = bag.clone();
    let at = chunk.records_at + chunk.records_len - 3;
    b[at] ^= 0x10;
    let got = read(b.clone());
    check_damaged("payload flip", &got, &want);
    let e = got.error.as_ref().map(ToString::to_string).unwrap_or_default();
    assert!(e.starts_with(&format!("t.mcap: chunk at offset {}: CRC mismatch (stored 0x", chunk.offset)), "{e}");
    assert!(matches!(got.error, Some(BagError::Corrupt { damage: Damage::CrcMismatch { .. }, .. })));
    // What the check buys: without it the changed message comes out.
    let unchecked = read_with(b, ReadLimits { validate_crcs: false, ..ReadLimits::default() });
    assert!(unchecked.error.is_none(), "{:?}", unchecked.error);
    assert_eq!(unchecked.messages.len(), want.len());
    assert_ne!(unchecked.messages, want);
}

#[test]
fn a_forged_73_gb_chunk_size_is_refused_with_its_offset() {
    let bag = writer_bag();
    let chunk = chunks(&bag)[0];
    let mut b = bag.clone();
    b[chunk.uncompressed_size_at..chunk.uncompressed_size_at + 8].copy_from_slice(&FORGED_BYTES.to_le_bytes());
    let got = read(b);
    assert!(got.messages.is_empty());
    assert!(got.largest_bytes <= ALLOCATION_BOUND_BYTES, "allocated {}", got.largest_bytes);
    let e = got.error.unwrap().to_string();
    let want = format!(
        "t.mcap: chunk at offset {}: declares {FORGED_BYTES} uncompressed bytes, over the limit of 1073741824 \
         (max_chunk_uncompressed_bytes)",
        chunk.offset
    );
    assert_eq!(e, want);
}

#[test]
fn a_chunk_size_beyond_any_compression_ratio_is_refused() {
    let bag = writer_bag();
    let chunk = chunks(&bag)[0];
    let declared = chunk.records_len as u64 * 65_536 + 1;
    assert!(declared < 1 << 30);
    let mut b = bag.clone();
    b[chunk.uncompressed_size_at..chunk.uncompressed_size_at + 8].copy_from_slice(&declared.to_le_bytes());
    let got = read(b);
    assert!(got.largest_bytes <= ALLOCATION_BOUND_BYTES, "allocated {}", got.largest_bytes);
    let e = got.error.unwrap().to_string();
    assert!(e.contains(&format!("chunk at offset {}: declares {declared}", chunk.offset)), "{e}");
    assert!(e.contains("max_compression_ratio"), "{e}");
    // A tighter limit refuses the intact bag, and says which limit.
    let limits = ReadLimits { max_chunk_uncompressed_bytes: 1024, ..ReadLimits::default() };
    let e = read_with(bag, limits).error.unwrap().to_string();
    assert!(e.contains("over the limit of 1024 (max_chunk_uncompressed_bytes)"), "{e}");
}

#[test]
fn a_forged_73_gb_record_length_is_refused_with_its_offset() {
    let bag = writer_bag();
    let chunk = chunks(&bag)[0];
    let mut b = bag.clone();
    b[chunk.offset + 1..chunk.offset + 9].copy_from_slice(&FORGED_BYTES.to_le_bytes());
    let got = read(b);
    assert!(got.messages.is_empty());
    assert!(got.largest_bytes <= ALLOCATION_BOUND_BYTES, "allocated {}", got.largest_bytes);
    let e = got.error.unwrap().to_string();
    let left = bag.len() - chunk.offset - 9;
    let want = format!(
        "t.mcap: chunk at offset {}: record length {FORGED_BYTES} bytes exceeds the {left} bytes left in the file (truncated or corrupt)",
        chunk.offset
    );
    assert_eq!(e, want);
}

/// Offset of the first record with `opcode` inside an uncompressed chunk.
fn record_in_chunk(bytes: &[u8], chunk: ChunkAt, opcode: u8) -> usize {
    let mut at = chunk.records_at;
    while bytes[at] != opcode {
        at += 9 + le_u64(bytes, at + 1) as usize;
        assert!(at < chunk.records_at + chunk.records_len, "no record {opcode:#x} in the chunk");
    }
    at
}

#[test]
fn forged_lengths_inside_a_chunk_are_refused() {
    let bag = mcap_bag(mcap::WriteOptions::new().compression(None), 20);
    let want = read(bag.clone()).messages;
    let chunk = chunks(&bag)[0];
    // A message record claiming 73 GB.
    let message = record_in_chunk(&bag, chunk, 0x05);
    let mut b = bag.clone();
    b[message + 1..message + 9].copy_from_slice(&FORGED_BYTES.to_le_bytes());
    let got = read(b);
    check_damaged("message length", &got, &want);
    let e = got.error.unwrap().to_string();
    assert!(e.starts_with(&format!("t.mcap: chunk at offset {}: ", chunk.offset)), "{e}");
    assert!(e.contains(&FORGED_BYTES.to_string()), "{e}");
    // A channel topic string claiming 4 GB: refused before the parser reserves it.
    let channel = record_in_chunk(&bag, chunk, 0x04);
    let mut b = bag.clone();
    b[channel + 9 + 4..channel + 9 + 8].copy_from_slice(&0xffff_fff0u32.to_le_bytes());
    let got = read(b);
    check_damaged("topic length", &got, &want);
    let e = got.error.unwrap().to_string();
    assert!(e.starts_with(&format!("t.mcap: chunk at offset {}: topic length 4294967280 bytes", chunk.offset)), "{e}");
}

#[test]
fn truncation_anywhere_gives_an_error_after_every_intact_chunk() {
    for bag in [writer_bag(), mcap_bag(mcap::WriteOptions::new().chunk_size(Some(512)), 120)] {
        let want = read(bag.clone()).messages;
        let counts = chunk_message_counts(&bag);
        assert_eq!(counts.iter().map(|c| c.1).sum::<usize>(), want.len());
        for cut in 0..bag.len() {
            let got = read(bag[..cut].to_vec());
            assert!(check_damaged(&format!("cut at {cut}"), &got, &want), "cut at {cut}: no error");
            let intact: usize = counts.iter().filter(|(end, _)| *end <= cut).map(|c| c.1).sum();
            assert_eq!(got.messages.len(), intact, "cut at {cut}");
            let e = got.error.unwrap().to_string();
            assert!(e.starts_with("t.mcap: "), "cut at {cut}: {e}");
            if cut >= 8 {
                assert!(e.contains(" at offset "), "cut at {cut}: {e}");
            }
        }
    }
}

#[test]
fn unchunked_and_uncompressed_bags_still_read() {
    for options in [mcap::WriteOptions::new().use_chunks(false), mcap::WriteOptions::new().compression(None)] {
        let bag = mcap_bag(options, 50);
        let got = read(bag);
        assert!(got.error.is_none(), "{:?}", got.error);
        assert_eq!(got.messages.len(), 50);
        assert_eq!(got.messages[49].4[4..15], *b"message 49 ");
        assert_eq!(got.messages[3].0, "/other");
    }
}

#[test]
fn from_bytes_matches_open() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("t.mcap");
    let bag = writer_bag();
    std::fs::write(&path, &bag).unwrap();
    let opened = BagReader::open(&path).unwrap().info().unwrap();
    let in_memory = BagReader::from_bytes("t.mcap", bag).unwrap().info().unwrap();
    assert_eq!(opened, in_memory);
    assert_eq!(in_memory.message_count, 33);
    assert_eq!(in_memory.profile, "ros2");
    assert!(BagReader::from_bytes("x.mcap", b"\x89MCAP0\r".to_vec()).is_err());
}
