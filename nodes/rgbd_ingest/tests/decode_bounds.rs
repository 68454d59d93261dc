//! Issue 13: a small compressed image whose header claims a huge frame must be refused before
//! its pixels are decoded. A counting global allocator measures what the refusal allocates.
//! One test only in this binary, so that no other test allocates while it measures.

use std::alloc::{GlobalAlloc, Layout, System};
use std::io::Cursor;
use std::sync::atomic::{AtomicUsize, Ordering};

use o3dsim_msgs::{CompressedImage, Header};
use rgbd_ingest::decode::{compressed_to_rgb8, DecodeError, MAX_FRAME_PIXELS};

/// Counts live heap bytes and their peak.
struct Counting;

static LIVE_BYTES: AtomicUsize = AtomicUsize::new(0);
static PEAK_BYTES: AtomicUsize = AtomicUsize::new(0);

// SAFETY: forwards every call to the system allocator unchanged; only counts sizes.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let live = LIVE_BYTES.fetch_add(layout.size(), Ordering::SeqCst) + layout.size();
            PEAK_BYTES.fetch_max(live, Ordering::SeqCst);
        }
        p
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE_BYTES.fetch_sub(layout.size(), Ordering::SeqCst);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Peak heap growth while `f` runs, bytes.
fn peak_growth<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let base = LIVE_BYTES.load(Ordering::SeqCst);
    PEAK_BYTES.store(base, Ordering::SeqCst);
    let out = f();
    (out, PEAK_BYTES.load(Ordering::SeqCst).saturating_sub(base))
}

/// A valid all-black greyscale PNG of `w` x `h` (zeros compress ~1000:1).
fn black_png(w: u32, h: u32) -> Vec<u8> {
    let pixels = vec![0u8; w as usize * h as usize];
    let mut out = Cursor::new(Vec::new());
    image::GrayImage::from_raw(w, h, pixels).unwrap().write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

#[test]
fn oversized_png_is_refused_before_decoding() {
    // 48 Mpx: 144 MiB as RGB8, a few hundred KB as PNG.
    let (w, h) = (8000u32, 6000u32);
    let data = black_png(w, h);
    assert!(data.len() < 1 << 20, "test PNG is {} bytes", data.len());
    let msg = CompressedImage { header: Header::default(), format: "png".into(), data };

    // camera_info says 640x480: refused from the header.
    let (r, grown) = peak_growth(|| compressed_to_rgb8(&msg, Some((640, 480))));
    let e = r.unwrap_err();
    assert_eq!(e, DecodeError::UnexpectedSize { width: w, height: h, expected_width: 640, expected_height: 480 });
    assert!(grown < 4 << 20, "refusal allocated {grown} bytes");

    // No calibration known: still refused, it exceeds the frame limit.
    assert!(u64::from(w) * u64::from(h) > MAX_FRAME_PIXELS);
    let (r, grown) = peak_growth(|| compressed_to_rgb8(&msg, None));
    assert_eq!(r.unwrap_err(), DecodeError::TooLarge { width: w, height: h });
    assert!(grown < 4 << 20, "refusal allocated {grown} bytes");

    // The control: a frame of the expected size decodes, and needs its pixels' memory.
    let small = CompressedImage { header: Header::default(), format: "png".into(), data: black_png(640, 480) };
    let (r, grown) = peak_growth(|| compressed_to_rgb8(&small, Some((640, 480))));
    let rgb = r.unwrap();
    assert_eq!((rgb.width, rgb.height, rgb.data.len()), (640, 480, 640 * 480 * 3));
    assert!(grown >= 640 * 480 * 3, "decode allocated only {grown} bytes");
}
