//! Byte-level mutations that find parser bugs without coverage feedback: bit flips, interesting
//! bytes, little-endian length fields overwritten with boundary values, range insertion,
//! deletion and duplication, truncation, splicing of two corpus entries, and dictionary tokens
//! (format keywords a random byte string would never spell).
//!
//! Everything is drawn from the caller's RNG, so an input is a pure function of the corpus and
//! the RNG state: the runner seeds one ChaCha stream per iteration and any input can be rebuilt
//! from `(target, seed, iteration)` alone.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Byte values that sit on boundaries (sign bit, all ones, ASCII edges).
pub const INTERESTING_BYTES: &[u8] = &[0x00, 0x01, 0x7f, 0x80, 0xff, 0xfe, 0x20, 0x0a, 0x22, 0x5c];

/// Values written into 2/4/8-byte little-endian fields: lengths and counts a parser must not
/// trust (0, 1, 2^31 - 1, 2^32 - 1, u64::MAX, huge), signed boundaries, powers of two.
pub const INTERESTING_VALUES: &[u64] = &[
    0,
    1,
    2,
    3,
    4,
    7,
    8,
    0x10,
    0x7f,
    0x80,
    0xff,
    0x100,
    0x3fff,
    0x7fff,
    0x8000,
    0xffff,
    0x1_0000,
    0x10_0000,
    0x7fff_ffff,
    0x8000_0000,
    0xffff_fffe,
    0xffff_ffff,
    0x1_0000_0000,
    1 << 40,
    0x7fff_ffff_ffff_ffff,
    0x8000_0000_0000_0000,
    u64::MAX - 1,
    u64::MAX,
];

/// The kinds of mutation, for counting and documentation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mutation {
    /// Flip one bit.
    FlipBit,
    /// Set one byte to an [`INTERESTING_BYTES`] value.
    InterestingByte,
    /// Set one byte to a random value.
    RandomByte,
    /// Overwrite a 2/4/8-byte little-endian field with an [`INTERESTING_VALUES`] value (or one
    /// relative to the input's length).
    InterestingField,
    /// Add or subtract a small delta to a 2/4/8-byte little-endian field (off-by-one lengths).
    FieldDelta,
    /// Insert 1-16 random bytes.
    InsertRandom,
    /// Insert a run of one repeated byte (up to 4 KiB).
    InsertRepeated,
    /// Delete a range.
    DeleteRange,
    /// Copy a range of the input to another position (repeated records, nested structures).
    DuplicateRange,
    /// Cut the input short.
    Truncate,
    /// Prefix of this input + suffix of another corpus entry.
    Splice,
    /// Insert a dictionary token.
    InsertToken,
    /// Overwrite bytes with a dictionary token.
    OverwriteToken,
}

/// Every mutation, in the order they are drawn from.
pub const ALL_MUTATIONS: &[Mutation] = &[
    Mutation::FlipBit,
    Mutation::InterestingByte,
    Mutation::RandomByte,
    Mutation::InterestingField,
    Mutation::FieldDelta,
    Mutation::InsertRandom,
    Mutation::InsertRepeated,
    Mutation::DeleteRange,
    Mutation::DuplicateRange,
    Mutation::Truncate,
    Mutation::Splice,
    Mutation::InsertToken,
    Mutation::OverwriteToken,
];

/// Mutates inputs drawn from a fixed corpus.
#[derive(Debug, Clone, Copy)]
pub struct Mutator<'a> {
    /// The corpus inputs are drawn from (and spliced with); must not be empty.
    pub corpus: &'a [&'a [u8]],
    /// Format tokens for [`Mutation::InsertToken`] / [`Mutation::OverwriteToken`] (may be empty).
    pub dictionary: &'a [&'a [u8]],
    /// Inputs are cut to this many bytes.
    pub max_len: usize,
}

fn pick<T: Copy>(rng: &mut ChaCha8Rng, items: &[T]) -> Option<T> {
    if items.is_empty() {
        None
    } else {
        Some(items[rng.random_range(0..items.len())])
    }
}

/// A position in `0..=len` (insertion point).
fn position(rng: &mut ChaCha8Rng, len: usize) -> usize {
    rng.random_range(0..=len)
}

/// A range `start..end` inside `0..len`, biased to short ranges; `None` for an empty input.
fn range(rng: &mut ChaCha8Rng, len: usize) -> Option<(usize, usize)> {
    if len == 0 {
        return None;
    }
    let start = rng.random_range(0..len);
    let max = (len - start).min(if rng.random_bool(0.8) { 16 } else { len });
    let n = rng.random_range(1..=max);
    Some((start, start + n))
}

fn write_le(buf: &mut [u8], at: usize, width: usize, value: u64) {
    let bytes = value.to_le_bytes();
    buf[at..at + width].copy_from_slice(&bytes[..width]);
}

fn read_le(buf: &[u8], at: usize, width: usize) -> u64 {
    let mut bytes = [0u8; 8];
    bytes[..width].copy_from_slice(&buf[at..at + width]);
    u64::from_le_bytes(bytes)
}

/// Offset of a `width`-byte field: aligned to `width` half of the time (CDR and MCAP lay out
/// lengths aligned), anywhere otherwise; `None` when the input is shorter than the field.
fn field_offset(rng: &mut ChaCha8Rng, len: usize, width: usize) -> Option<usize> {
    if len < width {
        return None;
    }
    let at = rng.random_range(0..=len - width);
    Some(if rng.random_bool(0.5) { at - at % width } else { at })
}

impl Mutator<'_> {
    /// A new input: a random corpus entry with 1 to 8 stacked mutations (fewer more likely).
    pub fn mutate(&self, rng: &mut ChaCha8Rng) -> Vec<u8> {
        let mut data = pick(rng, self.corpus).map(<[u8]>::to_vec).unwrap_or_default();
        let mut count = 1;
        while count < 8 && rng.random_bool(0.5) {
            count += 1;
        }
        for _ in 0..count {
            let m = pick(rng, ALL_MUTATIONS).unwrap_or(Mutation::FlipBit);
            self.apply(m, &mut data, rng);
        }
        data.truncate(self.max_len);
        data
    }

    /// Applies one mutation in place (a no-op where it cannot apply, such as a bit flip of an
    /// empty input).
    pub fn apply(&self, m: Mutation, data: &mut Vec<u8>, rng: &mut ChaCha8Rng) {
        let len = data.len();
        match m {
            Mutation::FlipBit => {
                if len > 0 {
                    let at = rng.random_range(0..len);
                    data[at] ^= 1 << rng.random_range(0..8);
                }
            }
            Mutation::InterestingByte => {
                if len > 0 {
                    let at = rng.random_range(0..len);
                    data[at] = pick(rng, INTERESTING_BYTES).unwrap_or(0);
                }
            }
            Mutation::RandomByte => {
                if len > 0 {
                    let at = rng.random_range(0..len);
                    data[at] = rng.random();
                }
            }
            Mutation::InterestingField => {
                let width = pick(rng, &[2usize, 4, 8]).unwrap_or(4);
                if let Some(at) = field_offset(rng, len, width) {
                    let value = match rng.random_range(0..8) {
                        // Lengths relative to the input: just fits, one past, the rest of it.
                        0 => (len as u64).wrapping_add(rng.random_range(0..3)).wrapping_sub(1),
                        1 => (len - at) as u64,
                        _ => pick(rng, INTERESTING_VALUES).unwrap_or(0),
                    };
                    write_le(data, at, width, value);
                }
            }
            Mutation::FieldDelta => {
                let width = pick(rng, &[2usize, 4, 8]).unwrap_or(4);
                if let Some(at) = field_offset(rng, len, width) {
                    let delta = rng.random_range(1..=16u64);
                    let old = read_le(data, at, width);
                    let new = if rng.random_bool(0.5) { old.wrapping_add(delta) } else { old.wrapping_sub(delta) };
                    write_le(data, at, width, new);
                }
            }
            Mutation::InsertRandom => {
                let at = position(rng, len);
                let n = rng.random_range(1..=16);
                let bytes: Vec<u8> = (0..n).map(|_| rng.random()).collect();
                data.splice(at..at, bytes);
            }
            Mutation::InsertRepeated => {
                let at = position(rng, len);
                let n = if rng.random_bool(0.9) { rng.random_range(1..=64) } else { rng.random_range(1..=4096) };
                let byte = if rng.random_bool(0.5) { pick(rng, INTERESTING_BYTES).unwrap_or(0) } else { rng.random() };
                data.splice(at..at, std::iter::repeat_n(byte, n));
            }
            Mutation::DeleteRange => {
                if let Some((a, b)) = range(rng, len) {
                    data.drain(a..b);
                }
            }
            Mutation::DuplicateRange => {
                if let Some((a, b)) = range(rng, len) {
                    let chunk = data[a..b].to_vec();
                    let at = position(rng, len);
                    data.splice(at..at, chunk);
                }
            }
            Mutation::Truncate => {
                if len > 0 {
                    data.truncate(rng.random_range(0..len));
                }
            }
            Mutation::Splice => {
                if let Some(other) = pick(rng, self.corpus) {
                    let cut_here = position(rng, len);
                    let cut_there = position(rng, other.len());
                    data.truncate(cut_here);
                    data.extend_from_slice(&other[cut_there..]);
                }
            }
            Mutation::InsertToken => {
                if let Some(token) = pick(rng, self.dictionary) {
                    let at = position(rng, len);
                    data.splice(at..at, token.iter().copied());
                }
            }
            Mutation::OverwriteToken => {
                if let Some(token) = pick(rng, self.dictionary) {
                    if token.len() <= len {
                        let at = rng.random_range(0..=len - token.len());
                        data[at..at + token.len()].copy_from_slice(token);
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    fn rng(stream: u64) -> ChaCha8Rng {
        let mut r = ChaCha8Rng::seed_from_u64(7);
        r.set_stream(stream);
        r
    }

    #[test]
    fn same_stream_same_input_and_inputs_differ() {
        let a: &[u8] = b"hello world, a seed of some length";
        let b: &[u8] = b"\x00\x01\x00\x00\x05\x00\x00\x00abcd\x00";
        let corpus = [a, b];
        let m = Mutator { corpus: &corpus, dictionary: &[b"TOKEN"], max_len: 1 << 16 };
        assert_eq!(m.mutate(&mut rng(3)), m.mutate(&mut rng(3)));
        let distinct: std::collections::BTreeSet<Vec<u8>> = (0..200).map(|i| m.mutate(&mut rng(i))).collect();
        assert!(distinct.len() > 150, "only {} distinct inputs out of 200", distinct.len());
        assert!(distinct.iter().all(|d| d.len() <= 1 << 16));
    }

    #[test]
    fn each_mutation_changes_a_nonempty_input() {
        let seed: Vec<u8> = (0u8..64).collect();
        let other: Vec<u8> = vec![0xaa; 10];
        let corpus = [seed.as_slice(), other.as_slice()];
        let m = Mutator { corpus: &corpus, dictionary: &[b"\xde\xad"], max_len: 1 << 16 };
        for &kind in ALL_MUTATIONS {
            // A single draw may be a no-op (a splice at the very end with an empty suffix, a
            // field overwritten with its own value): some of 20 draws must change the input.
            let changed = (0..20).any(|i| {
                let mut d = seed.clone();
                m.apply(kind, &mut d, &mut rng(i));
                d != seed
            });
            assert!(changed, "{kind:?} never changed the input");
        }
    }

    #[test]
    fn interesting_field_writes_huge_lengths() {
        let corpus: [&[u8]; 1] = [&[0u8; 16]];
        let m = Mutator { corpus: &corpus, dictionary: &[], max_len: 64 };
        let mut saw_u32_max = false;
        for i in 0..2000 {
            let mut d = vec![0u8; 16];
            m.apply(Mutation::InterestingField, &mut d, &mut rng(i));
            saw_u32_max |= d.windows(4).any(|w| w == [0xff; 4]);
        }
        assert!(saw_u32_max, "0xffffffff never written in 2000 draws");
    }
}
