//! Zero-copy same-machine transport of posed RGB-D frames over iceoryx2 (shared memory).
//!
//! Service: publish-subscribe named [`DEFAULT_SERVICE`] (`o3dsim/rgbd_frames`, set by the
//! `rgbd_ingest` parameter `iceoryx_service`), payload `[u8]` (dynamic size) with the
//! `#[repr(C)]` user header [`FrameHeader`]. The payload holds, at the offsets the header gives:
//! colour RGB8 (`width * height * 3` bytes), depth f32 metres little-endian (`width * height * 4`)
//! and, when `has_instance_ids == 1`, u32 ids (`width * height * 4`). Subscribers that fall
//! behind lose the oldest frames (safe overflow), never block the publisher.

use iceoryx2::prelude::*;
use nalgebra::{Isometry3, Matrix4, Rotation3, Translation3, UnitQuaternion};
use o3dsim_msgs::frame::{Intrinsics, PosedFrame};

/// Default iceoryx2 service name of the frame stream.
pub const DEFAULT_SERVICE: &str = "o3dsim/rgbd_frames";
/// Layout version in [`FrameHeader::version`]; bumped on any layout change.
pub const FRAME_LAYOUT_VERSION: u32 = 1;
/// Frames a slow subscriber may have queued before the oldest is dropped.
pub const SUBSCRIBER_BUFFER: usize = 4;

/// Why the frame channel failed.
#[derive(Debug, thiserror::Error)]
pub enum FrameChannelError {
    /// iceoryx2 could not create the node, service or port, or loan/send/receive failed.
    #[error("iceoryx2 {what}: {message}")]
    Iceoryx {
        /// The operation.
        what: &'static str,
        /// iceoryx2's error.
        message: String,
    },
    /// A received sample does not match the documented layout.
    #[error("malformed frame sample: {0}")]
    Malformed(&'static str),
}

fn ice<E: std::fmt::Debug>(what: &'static str) -> impl FnOnce(E) -> FrameChannelError {
    move |e| FrameChannelError::Iceoryx { what, message: format!("{e:?}") }
}

/// Fixed-layout header of one frame sample (iceoryx2 user header).
#[derive(Debug, Clone, Copy, ZeroCopySend)]
#[type_name("o3dsim::FrameHeader")]
#[repr(C)]
pub struct FrameHeader {
    /// [`FRAME_LAYOUT_VERSION`].
    pub version: u32,
    /// Image width, pixels.
    pub width: u32,
    /// Image height, pixels.
    pub height: u32,
    /// 1 when the payload carries instance ids.
    pub has_instance_ids: u32,
    /// Publisher's frame counter (gaps mean dropped frames).
    pub sequence: u64,
    /// Colour stamp, ns.
    pub stamp_ns: i64,
    /// Publisher's wall clock when the sample was sent, ns since the Unix epoch (latency).
    pub sent_wall_ns: i64,
    /// fx, fy, cx, cy, pixels.
    pub fx_fy_cx_cy: [f64; 4],
    /// world_from_camera, 4x4 row-major.
    pub world_from_camera: [f64; 16],
    /// Offset/length of the colour bytes in the payload.
    pub color_offset_bytes: u64,
    /// Length of the colour bytes.
    pub color_len_bytes: u64,
    /// Offset of the depth (f32 m).
    pub depth_offset_bytes: u64,
    /// Length of the depth bytes.
    pub depth_len_bytes: u64,
    /// Offset of the instance ids (u32).
    pub ids_offset_bytes: u64,
    /// Length of the instance id bytes (0 when absent).
    pub ids_len_bytes: u64,
    /// `rgb8`, NUL-padded.
    pub color_encoding: [u8; 16],
    /// `32FC1`, NUL-padded.
    pub depth_encoding: [u8; 16],
    /// Camera frame id, NUL-padded (truncated to 63 bytes).
    pub camera_frame_id: [u8; 64],
    /// World frame id, NUL-padded.
    pub world_frame_id: [u8; 64],
}

impl Default for FrameHeader {
    fn default() -> Self {
        Self {
            version: FRAME_LAYOUT_VERSION,
            width: 0,
            height: 0,
            has_instance_ids: 0,
            sequence: 0,
            stamp_ns: 0,
            sent_wall_ns: 0,
            fx_fy_cx_cy: [0.0; 4],
            world_from_camera: [0.0; 16],
            color_offset_bytes: 0,
            color_len_bytes: 0,
            depth_offset_bytes: 0,
            depth_len_bytes: 0,
            ids_offset_bytes: 0,
            ids_len_bytes: 0,
            color_encoding: [0; 16],
            depth_encoding: [0; 16],
            camera_frame_id: [0; 64],
            world_frame_id: [0; 64],
        }
    }
}

fn fixed<const N: usize>(s: &str) -> [u8; N] {
    let mut out = [0u8; N];
    let b = s.as_bytes();
    let n = b.len().min(N - 1);
    out[..n].copy_from_slice(&b[..n]);
    out
}

fn unfixed(b: &[u8]) -> String {
    let end = b.iter().position(|c| *c == 0).unwrap_or(b.len());
    String::from_utf8_lossy(&b[..end]).into_owned()
}

/// Wall clock, ns since the Unix epoch.
pub fn wall_ns() -> i64 {
    std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos() as i64)
}

fn matrix_of(iso: &Isometry3<f64>) -> [f64; 16] {
    let m = iso.to_homogeneous();
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[r * 4 + c] = m[(r, c)];
        }
    }
    out
}

fn isometry_of(m: &[f64; 16]) -> Isometry3<f64> {
    let m = Matrix4::from_row_slice(m);
    let rot = Rotation3::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&rot),
    )
}

/// An iceoryx2 node that leaves SIGINT/SIGTERM to the application (the kit's [`crate::node::Shutdown`]).
fn iceoryx_node() -> Result<Node<ipc::Service>, FrameChannelError> {
    NodeBuilder::new().signal_handling_mode(SignalHandlingMode::Disabled).create::<ipc::Service>().map_err(ice("node"))
}

/// Copies `src` into the start of `dst` (one memcpy).
fn copy_bytes(dst: &mut [std::mem::MaybeUninit<u8>], src: &[u8]) {
    let n = dst.len().min(src.len());
    // SAFETY: both ranges are valid for n bytes, u8 has no invalid values, and a loaned
    // shared-memory sample cannot overlap a heap buffer.
    unsafe { std::ptr::copy_nonoverlapping(src.as_ptr(), dst.as_mut_ptr().cast::<u8>(), n) };
}

/// The little-endian bytes of f32 values, borrowed on little-endian machines.
fn le_bytes_f32(v: &[f32]) -> std::borrow::Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        // SAFETY: f32 has no padding; the slice covers exactly the values' bytes.
        std::borrow::Cow::Borrowed(unsafe {
            std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v))
        })
    } else {
        std::borrow::Cow::Owned(v.iter().flat_map(|x| x.to_le_bytes()).collect())
    }
}

/// The little-endian bytes of u32 values, borrowed on little-endian machines.
fn le_bytes_u32(v: &[u32]) -> std::borrow::Cow<'_, [u8]> {
    if cfg!(target_endian = "little") {
        // SAFETY: u32 has no padding; the slice covers exactly the values' bytes.
        std::borrow::Cow::Borrowed(unsafe {
            std::slice::from_raw_parts(v.as_ptr().cast::<u8>(), std::mem::size_of_val(v))
        })
    } else {
        std::borrow::Cow::Owned(v.iter().flat_map(|x| x.to_le_bytes()).collect())
    }
}

type FrameService = iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, [u8], FrameHeader>;

fn open_service(node: &Node<ipc::Service>, service: &str) -> Result<FrameService, FrameChannelError> {
    let name: ServiceName = service.try_into().map_err(ice("service name"))?;
    node.service_builder(&name)
        .publish_subscribe::<[u8]>()
        .user_header::<FrameHeader>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(SUBSCRIBER_BUFFER)
        .history_size(0)
        .subscriber_max_borrowed_samples(1)
        .max_publishers(2)
        .max_subscribers(4)
        .open_or_create()
        .map_err(ice("open service"))
}

/// Publishes posed frames on an iceoryx2 service.
pub struct FramePublisher {
    _node: Node<ipc::Service>,
    _service: FrameService,
    publisher: iceoryx2::port::publisher::Publisher<ipc::Service, [u8], FrameHeader>,
    sequence: u64,
}

impl FramePublisher {
    /// Opens (or creates) `service` and a publisher on it; memory grows to fit the frames.
    pub fn new(service: &str) -> Result<Self, FrameChannelError> {
        let node = iceoryx_node()?;
        let svc = open_service(&node, service)?;
        let publisher = svc
            .publisher_builder()
            .initial_max_slice_len(640 * 480 * 11)
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .create()
            .map_err(ice("publisher"))?;
        Ok(Self { _node: node, _service: svc, publisher, sequence: 0 })
    }

    /// Subscribers currently connected.
    pub fn subscriber_count(&self) -> usize {
        self._service.dynamic_config().number_of_subscribers()
    }

    /// Copies one frame into shared memory and sends it; returns its sequence number.
    pub fn publish(&mut self, frame: &PosedFrame) -> Result<u64, FrameChannelError> {
        let (w, h) = (frame.intrinsics.width as usize, frame.intrinsics.height as usize);
        let n = w * h;
        if frame.color_rgb8.len() != n * 3 || frame.depth_m.len() != n {
            return Err(FrameChannelError::Malformed("frame buffers do not match its intrinsics size"));
        }
        let ids = frame.instance_ids.as_ref().filter(|v| v.len() == n);
        let color_len = n * 3;
        let depth_off = color_len.next_multiple_of(8);
        let depth_len = n * 4;
        let ids_off = depth_off + depth_len;
        let ids_len = if ids.is_some() { n * 4 } else { 0 };
        let total = ids_off + ids_len;
        let mut sample = self.publisher.loan_slice_uninit(total).map_err(ice("loan"))?;
        self.sequence += 1;
        {
            let hdr = sample.user_header_mut();
            *hdr = FrameHeader {
                version: FRAME_LAYOUT_VERSION,
                width: w as u32,
                height: h as u32,
                has_instance_ids: u32::from(ids.is_some()),
                sequence: self.sequence,
                stamp_ns: frame.stamp_ns,
                sent_wall_ns: 0,
                fx_fy_cx_cy: [frame.intrinsics.fx, frame.intrinsics.fy, frame.intrinsics.cx, frame.intrinsics.cy],
                world_from_camera: matrix_of(&frame.world_from_camera),
                color_offset_bytes: 0,
                color_len_bytes: color_len as u64,
                depth_offset_bytes: depth_off as u64,
                depth_len_bytes: depth_len as u64,
                ids_offset_bytes: ids_off as u64,
                ids_len_bytes: ids_len as u64,
                color_encoding: fixed("rgb8"),
                depth_encoding: fixed("32FC1"),
                camera_frame_id: fixed(&frame.camera_frame_id),
                world_frame_id: fixed(&frame.world_frame_id),
            };
        }
        let payload = sample.payload_mut();
        copy_bytes(&mut payload[..color_len], &frame.color_rgb8);
        for b in &mut payload[color_len..depth_off] {
            b.write(0);
        }
        copy_bytes(&mut payload[depth_off..depth_off + depth_len], le_bytes_f32(&frame.depth_m).as_ref());
        if let Some(ids) = ids {
            copy_bytes(&mut payload[ids_off..ids_off + ids_len], le_bytes_u32(ids).as_ref());
        }
        // SAFETY: every byte of the payload was written above.
        let mut sample = unsafe { sample.assume_init() };
        sample.user_header_mut().sent_wall_ns = wall_ns();
        sample.send().map_err(ice("send"))?;
        Ok(self.sequence)
    }
}

/// A received frame with its transport metadata.
#[derive(Debug, Clone)]
pub struct ReceivedFrame {
    /// The frame.
    pub frame: PosedFrame,
    /// Publisher's sequence number.
    pub sequence: u64,
    /// Publisher's wall clock at send, ns.
    pub sent_wall_ns: i64,
}

/// Receives posed frames from an iceoryx2 service (the map builder's input). At most 4
/// subscribers per service (shared memory is sized for them); not `Send`: create it on the
/// thread that reads.
pub struct FrameSubscriber {
    _node: Node<ipc::Service>,
    _service: FrameService,
    subscriber: iceoryx2::port::subscriber::Subscriber<ipc::Service, [u8], FrameHeader>,
}

impl FrameSubscriber {
    /// Opens (or creates) `service` and subscribes; frames sent before this are not seen.
    pub fn new(service: &str) -> Result<Self, FrameChannelError> {
        let node = iceoryx_node()?;
        let svc = open_service(&node, service)?;
        let subscriber = svc.subscriber_builder().create().map_err(ice("subscriber"))?;
        Ok(Self { _node: node, _service: svc, subscriber })
    }

    /// The next frame if one is queued (non-blocking), copied out of shared memory.
    pub fn recv(&self) -> Result<Option<ReceivedFrame>, FrameChannelError> {
        let Some(sample) = self.subscriber.receive().map_err(ice("receive"))? else { return Ok(None) };
        let h = *sample.user_header();
        if h.version != FRAME_LAYOUT_VERSION {
            return Err(FrameChannelError::Malformed("layout version differs"));
        }
        let p: &[u8] = sample.payload();
        let n = h.width as usize * h.height as usize;
        let slice = |off: u64, len: u64| -> Result<&[u8], FrameChannelError> {
            let (off, len) = (off as usize, len as usize);
            p.get(off..off.saturating_add(len)).ok_or(FrameChannelError::Malformed("section outside payload"))
        };
        let color = slice(h.color_offset_bytes, h.color_len_bytes)?;
        let depth = slice(h.depth_offset_bytes, h.depth_len_bytes)?;
        if color.len() != n * 3 || depth.len() != n * 4 {
            return Err(FrameChannelError::Malformed("section sizes do not match width x height"));
        }
        let instance_ids = if h.has_instance_ids == 1 {
            let ids = slice(h.ids_offset_bytes, h.ids_len_bytes)?;
            if ids.len() != n * 4 {
                return Err(FrameChannelError::Malformed("instance id section size"));
            }
            Some(ids.chunks_exact(4).map(|c| u32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect())
        } else {
            None
        };
        let [fx, fy, cx, cy] = h.fx_fy_cx_cy;
        let frame = PosedFrame {
            stamp_ns: h.stamp_ns,
            camera_frame_id: unfixed(&h.camera_frame_id),
            world_frame_id: unfixed(&h.world_frame_id),
            intrinsics: Intrinsics { width: h.width, height: h.height, fx, fy, cx, cy },
            color_rgb8: color.to_vec(),
            depth_m: depth.chunks_exact(4).map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]])).collect(),
            world_from_camera: isometry_of(&h.world_from_camera),
            instance_ids,
        };
        Ok(Some(ReceivedFrame { frame, sequence: h.sequence, sent_wall_ns: h.sent_wall_ns }))
    }

    /// Waits up to `timeout` for a frame, polling every millisecond.
    pub fn recv_timeout(&self, timeout: std::time::Duration) -> Result<Option<ReceivedFrame>, FrameChannelError> {
        let end = std::time::Instant::now() + timeout;
        loop {
            if let Some(f) = self.recv()? {
                return Ok(Some(f));
            }
            if std::time::Instant::now() >= end {
                return Ok(None);
            }
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_round_trip_over_shared_memory() {
        let service = format!("o3dsim/test_frames_{}", std::process::id());
        let sub = FrameSubscriber::new(&service).unwrap();
        let mut publ = FramePublisher::new(&service).unwrap();
        let (w, h) = (64u32, 48u32);
        let n = (w * h) as usize;
        let pose =
            Isometry3::from_parts(Translation3::new(1.0, 2.0, 3.0), UnitQuaternion::from_euler_angles(0.1, -0.2, 0.3));
        let frame = PosedFrame {
            stamp_ns: 123,
            camera_frame_id: "rgb_camera_link".into(),
            world_frame_id: "map".into(),
            intrinsics: Intrinsics { width: w, height: h, fx: 50.0, fy: 51.0, cx: 32.0, cy: 24.0 },
            color_rgb8: (0..n * 3).map(|i| i as u8).collect(),
            depth_m: (0..n).map(|i| i as f32 * 0.001).collect(),
            world_from_camera: pose,
            instance_ids: Some((0..n as u32).collect()),
        };
        // Larger than the initial slice: memory must grow.
        let big = PosedFrame {
            intrinsics: Intrinsics { width: 1280, height: 720, ..frame.intrinsics },
            color_rgb8: vec![7; 1280 * 720 * 3],
            depth_m: vec![1.0; 1280 * 720],
            instance_ids: None,
            ..frame.clone()
        };
        assert_eq!(publ.publish(&frame).unwrap(), 1);
        assert_eq!(publ.publish(&big).unwrap(), 2);
        let r = sub.recv_timeout(std::time::Duration::from_secs(2)).unwrap().unwrap();
        assert_eq!(r.sequence, 1);
        assert_eq!(r.frame.color_rgb8, frame.color_rgb8);
        assert_eq!(r.frame.depth_m, frame.depth_m);
        assert_eq!(r.frame.instance_ids, frame.instance_ids);
        assert_eq!(r.frame.camera_frame_id, "rgb_camera_link");
        assert_eq!(r.frame.intrinsics, frame.intrinsics);
        assert!((r.frame.world_from_camera.to_homogeneous() - pose.to_homogeneous()).norm() < 1e-12);
        let r2 = sub.recv_timeout(std::time::Duration::from_secs(2)).unwrap().unwrap();
        assert_eq!(r2.frame.color_rgb8.len(), 1280 * 720 * 3);
        assert!(r2.frame.instance_ids.is_none());
    }
}
