//! The fuzzer's global allocator: the system allocator, except that any single allocation above
//! a limit (1 GiB by default) is refused (null is returned). A parser that trusts a length field
//! and calls `Vec::with_capacity(len)` then aborts loudly ("memory allocation of N bytes
//! failed") instead of paging the machine to death; one that uses `try_reserve` gets an error
//! it can handle. Either way the refusal is noted for the running thread, and the runner counts
//! it as a crash of the input being run.
//!
//! Linking this crate installs the allocator (in the `o3dsim-fuzz` binary and in its tests).

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::Write;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Default largest single allocation, bytes (1 GiB): far above what any fuzz input (a few KiB)
/// legitimately needs, far below what a trusted 32- or 64-bit length field asks for.
pub const DEFAULT_MAX_ALLOC_BYTES: usize = 1 << 30;

static MAX_ALLOC_BYTES: AtomicUsize = AtomicUsize::new(DEFAULT_MAX_ALLOC_BYTES);
/// Refusals printed so far; after [`PRINTED_REFUSALS`] the rest are only recorded.
static REFUSALS: AtomicUsize = AtomicUsize::new(0);
const PRINTED_REFUSALS: usize = 10;

thread_local! {
    // Const-initialised: reading it never allocates (it is read inside the allocator).
    static REFUSED_BYTES: Cell<usize> = const { Cell::new(0) };
}

/// The allocator type; see the module documentation.
pub struct GuardAlloc;

#[global_allocator]
static GLOBAL: GuardAlloc = GuardAlloc;

fn refuse(bytes: usize) {
    let _ = REFUSED_BYTES.try_with(|r| r.set(r.get().max(bytes)));
    if REFUSALS.fetch_add(1, Ordering::Relaxed) >= PRINTED_REFUSALS {
        return;
    }
    // Formatted into a stack buffer: no allocation while refusing one.
    let mut buf = [0u8; 256];
    let mut cursor = std::io::Cursor::new(&mut buf[..]);
    let _ = writeln!(
        cursor,
        "o3dsim-fuzz: refused an allocation of {bytes} bytes (limit {}); should the process abort now, \
         the input is in the output folder as running-<target>.input",
        max_alloc_bytes()
    );
    let end = cursor.position() as usize;
    let _ = std::io::stderr().write_all(&buf[..end]);
}

// SAFETY: every call is forwarded unchanged to `System`, or answered with null, which the
// `GlobalAlloc` contract allows for any request.
unsafe impl GlobalAlloc for GuardAlloc {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if layout.size() > max_alloc_bytes() {
            refuse(layout.size());
            return std::ptr::null_mut();
        }
        // SAFETY: forwarded with the caller's (valid, non-zero-size) layout.
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if layout.size() > max_alloc_bytes() {
            refuse(layout.size());
            return std::ptr::null_mut();
        }
        // SAFETY: as `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `System` through this allocator with this layout.
        unsafe { System.dealloc(ptr, layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        if new_size > max_alloc_bytes() {
            refuse(new_size);
            return std::ptr::null_mut();
        }
        // SAFETY: `ptr`/`layout` as the caller got them from this allocator.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
}

/// Sets the largest single allocation allowed, bytes (for the whole process).
pub fn set_max_alloc_bytes(bytes: usize) {
    MAX_ALLOC_BYTES.store(bytes, Ordering::Relaxed);
}

/// The largest single allocation allowed now, bytes.
pub fn max_alloc_bytes() -> usize {
    MAX_ALLOC_BYTES.load(Ordering::Relaxed)
}

/// The largest allocation refused on this thread since the last call (`None`: none), and
/// resets the record; the runner calls it around each input.
pub fn take_refused() -> Option<usize> {
    let bytes = REFUSED_BYTES.try_with(|r| r.replace(0)).unwrap_or(0);
    (bytes > 0).then_some(bytes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_above_the_limit_and_records_it() {
        let _ = take_refused();
        let mut v: Vec<u8> = Vec::new();
        assert!(v.try_reserve_exact(DEFAULT_MAX_ALLOC_BYTES + 1).is_err(), "a 1 GiB + 1 reservation must be refused");
        assert_eq!(take_refused(), Some(DEFAULT_MAX_ALLOC_BYTES + 1));
        assert_eq!(take_refused(), None, "the record is reset once read");
        v.try_reserve_exact(1 << 20).expect("1 MiB is allowed");
        assert_eq!(take_refused(), None);
    }
}
