//! The `rgbd_ingest` DDS node: subscribes to the camera driver's topics, runs the
//! [`Synchronizer`], publishes each frame over iceoryx2 ([`o3dsim_kit::frames`]) and, when
//! `publish_rgbd_frame` is set, as `o3dsim_msgs/RgbdFrame` on DDS.

use std::time::{Duration, Instant};

use futures::StreamExt;
use o3dsim_kit::frames::{FrameChannelError, FramePublisher};
use o3dsim_kit::node::{NodeCtx, NodeError};
use o3dsim_kit::qos;
use o3dsim_msgs::frame::PosedFrame;
use o3dsim_msgs::{CameraInfo, CompressedImage, Header, Image, RgbdFrame, TFMessage};

use crate::sync::{IngestTopics, SyncConfig, SyncInput, SyncStats, Synchronizer, WarningKind};

/// Why the node stopped with an error.
#[derive(Debug, thiserror::Error)]
pub enum NodeRunError {
    /// Parameters, names or DDS endpoints.
    #[error(transparent)]
    Node(#[from] NodeError),
    /// The iceoryx2 frame channel.
    #[error(transparent)]
    Frames(#[from] FrameChannelError),
    /// A parameter has a value outside its range.
    #[error("parameter {name}: {why}")]
    BadParam {
        /// Parameter.
        name: &'static str,
        /// What is wrong.
        why: String,
    },
}

/// The node's settings, from its ROS parameters (see `params/rgbd_ingest.yaml`).
#[derive(Debug, Clone, PartialEq)]
pub struct IngestParams {
    /// Synchroniser settings.
    pub sync: SyncConfig,
    /// Subscribe to the compressed colour topic (`<colour>/compressed`, image_transport
    /// `compressed`) instead of the raw one (`color_transport: compressed`).
    pub compressed_color: bool,
    /// Subscribe to the `compressedDepth` depth topic (`<depth>/compressedDepth`) instead of the
    /// raw one (`depth_transport: compressedDepth`).
    pub compressed_depth: bool,
    /// Subscribe to the ground-truth instance-id topic.
    pub instance_ids: bool,
    /// Subscribe to images with reliable QoS (else best effort, which matches any publisher).
    pub reliable_images: bool,
    /// iceoryx2 service of the frame stream (empty: no iceoryx2 output).
    pub iceoryx_service: String,
    /// Also publish `o3dsim_msgs/RgbdFrame` on DDS.
    pub publish_rgbd_frame: bool,
    /// Seconds between statistics log lines.
    pub stats_period_s: f64,
}

impl IngestParams {
    /// Reads the parameters (defaults as in `params/rgbd_ingest.yaml`).
    pub fn from_ctx(ctx: &NodeCtx) -> Result<Self, NodeRunError> {
        let d = SyncConfig::default();
        let ms = |v: f64| (v * 1e6) as i64;
        let max_diff_ms: f64 = ctx.param("max_stamp_diff_ms", d.max_stamp_diff_ns as f64 * 1e-6)?;
        let tf_tol_ms: f64 = ctx.param("tf_tolerance_ms", d.tf_tolerance_ns as f64 * 1e-6)?;
        let tf_cache_s: f64 = ctx.param("tf_cache_s", d.tf_cache_ns as f64 * 1e-9)?;
        let queue_size: i64 = ctx.param("queue_size", d.queue_size as i64)?;
        if !(max_diff_ms >= 0.0 && tf_tol_ms >= 0.0 && tf_cache_s > 0.0) {
            return Err(NodeRunError::BadParam {
                name: "max_stamp_diff_ms/tf_tolerance_ms/tf_cache_s",
                why: "must be >= 0 (cache > 0)".into(),
            });
        }
        if !(1..=1000).contains(&queue_size) {
            return Err(NodeRunError::BadParam { name: "queue_size", why: format!("{queue_size} is not in 1..=1000") });
        }
        let sync = SyncConfig {
            world_frame: ctx.param("world_frame", d.world_frame.clone())?,
            max_stamp_diff_ns: ms(max_diff_ms),
            tf_cache_ns: (tf_cache_s * 1e9) as i64,
            tf_tolerance_ns: ms(tf_tol_ms),
            tf_backwards_reset_ns: d.tf_backwards_reset_ns,
            queue_size: queue_size as usize,
            drop_empty_depth: ctx.param("drop_empty_depth", d.drop_empty_depth)?,
            require_pose: true,
            undistort: ctx.param("undistort", d.undistort)?,
            topics: IngestTopics::default(),
        };
        // `compressed_color: true` (older parameter files) still selects the compressed colour.
        let legacy_compressed_color: bool = ctx.param("compressed_color", false)?;
        let color_transport: String = ctx.param("color_transport", "raw".to_string())?;
        let compressed_color = match color_transport.as_str() {
            "raw" => legacy_compressed_color,
            "compressed" => true,
            other => {
                return Err(NodeRunError::BadParam {
                    name: "color_transport",
                    why: format!("{other:?} is not raw or compressed"),
                })
            }
        };
        let depth_transport: String = ctx.param("depth_transport", "raw".to_string())?;
        let compressed_depth = match depth_transport.as_str() {
            "raw" => false,
            "compressedDepth" => true,
            other => {
                return Err(NodeRunError::BadParam {
                    name: "depth_transport",
                    why: format!("{other:?} is not raw or compressedDepth (rvl is not supported)"),
                })
            }
        };
        Ok(Self {
            sync,
            compressed_color,
            compressed_depth,
            instance_ids: ctx.param("instance_ids", true)?,
            reliable_images: ctx.param("reliable_images", false)?,
            iceoryx_service: ctx.param("iceoryx_service", o3dsim_kit::frames::DEFAULT_SERVICE.to_string())?,
            publish_rgbd_frame: ctx.param("publish_rgbd_frame", false)?,
            stats_period_s: ctx.param("stats_period_s", 10.0)?,
        })
    }
}

/// Converts a posed frame into the DDS message (`rgb8` colour, `32FC1` depth).
pub fn rgbd_frame_msg(f: &PosedFrame) -> RgbdFrame {
    let header = Header::new(f.stamp_ns, f.camera_frame_id.clone());
    let (w, h) = (f.intrinsics.width, f.intrinsics.height);
    let depth: Vec<u8> = f.depth_m.iter().flat_map(|d| d.to_le_bytes()).collect();
    RgbdFrame {
        header: header.clone(),
        color: Image {
            header: header.clone(),
            height: h,
            width: w,
            encoding: "rgb8".into(),
            is_bigendian: 0,
            step: w * 3,
            data: f.color_rgb8.clone(),
        },
        depth: Image {
            header: header.clone(),
            height: h,
            width: w,
            encoding: "32FC1".into(),
            is_bigendian: 0,
            step: w * 4,
            data: depth,
        },
        camera_info: CameraInfo::pinhole(
            header,
            w,
            h,
            f.intrinsics.fx,
            f.intrinsics.fy,
            f.intrinsics.cx,
            f.intrinsics.cy,
        ),
        world_frame_id: f.world_frame_id.clone(),
        world_from_camera: crate::tf::msg_from_isometry(&f.world_from_camera),
    }
}

enum Event {
    Input(SyncInput),
    ReadError(String),
    Tick,
    Shutdown,
}

/// Runs the node until SIGINT/SIGTERM: `topics` are the (remappable) input topic names and
/// `rgbd_frame_topic` the DDS output. Returns the synchroniser's final counters.
pub fn run(
    ctx: &mut NodeCtx,
    topics: &IngestTopics,
    rgbd_frame_topic: &str,
    p: &IngestParams,
) -> Result<SyncStats, NodeRunError> {
    let image_qos = if p.reliable_images { qos::reliable() } else { qos::sensor_data() };
    let tf_qos = qos::reliable().history(ros2_client::qos::History::KeepLast { depth: 100 });
    let tf_static_qos = qos::latched().history(ros2_client::qos::History::KeepLast { depth: 100 });
    let color_raw =
        if p.compressed_color { None } else { Some(ctx.subscription::<Image>(&topics.color, image_qos.clone())?) };
    let color_jpeg = if p.compressed_color {
        Some(ctx.subscription::<CompressedImage>(&topics.color_compressed, image_qos.clone())?)
    } else {
        None
    };
    let depth_raw =
        if p.compressed_depth { None } else { Some(ctx.subscription::<Image>(&topics.depth, image_qos.clone())?) };
    let depth_png = if p.compressed_depth {
        Some(ctx.subscription::<CompressedImage>(&topics.depth_compressed, image_qos.clone())?)
    } else {
        None
    };
    let info = ctx.subscription::<CameraInfo>(&topics.camera_info, image_qos.clone())?;
    let tf = ctx.subscription::<TFMessage>(&topics.tf, tf_qos)?;
    let tf_static = ctx.subscription::<TFMessage>(&topics.tf_static, tf_static_qos)?;
    let ids = if p.instance_ids { Some(ctx.subscription::<Image>(&topics.instance_ids, image_qos)?) } else { None };
    let rgbd_pub =
        if p.publish_rgbd_frame { Some(ctx.publisher::<RgbdFrame>(rgbd_frame_topic, qos::reliable())?) } else { None };
    let mut frames_pub =
        if p.iceoryx_service.is_empty() { None } else { Some(FramePublisher::new(&p.iceoryx_service)?) };
    tracing::info!(
        color = %ctx.resolve_topic(if p.compressed_color { &topics.color_compressed } else { &topics.color }),
        depth = %ctx.resolve_topic(if p.compressed_depth { &topics.depth_compressed } else { &topics.depth }),
        iceoryx = %p.iceoryx_service,
        "rgbd_ingest running"
    );
    let mut sync = Synchronizer::new(p.sync.clone());
    let shutdown = ctx.shutdown().clone();
    let stats_period = Duration::from_secs_f64(p.stats_period_s.max(0.1));

    smol::block_on(async {
        type Boxed<'a> = futures::stream::LocalBoxStream<'a, Event>;
        fn wrap<'a, M: 'static, E: std::fmt::Debug>(
            s: impl futures::Stream<Item = Result<(M, ros2_client::MessageInfo), E>> + 'a,
            f: fn(M) -> SyncInput,
        ) -> Boxed<'a> {
            s.map(move |r| match r {
                Ok((m, _)) => Event::Input(f(m)),
                Err(e) => Event::ReadError(format!("{e:?}")),
            })
            .boxed_local()
        }
        let mut streams: Vec<Boxed<'_>> = vec![
            wrap(info.async_stream(), SyncInput::CameraInfo),
            wrap(tf.async_stream(), SyncInput::Tf),
            wrap(tf_static.async_stream(), SyncInput::TfStatic),
        ];
        if let Some(s) = &depth_raw {
            streams.push(wrap(s.async_stream(), SyncInput::Depth));
        }
        if let Some(s) = &depth_png {
            streams.push(wrap(s.async_stream(), SyncInput::CompressedDepth));
        }
        if let Some(s) = &color_raw {
            streams.push(wrap(s.async_stream(), SyncInput::Color));
        }
        if let Some(s) = &color_jpeg {
            streams.push(wrap(s.async_stream(), SyncInput::CompressedColor));
        }
        if let Some(s) = &ids {
            streams.push(wrap(s.async_stream(), SyncInput::InstanceIds));
        }
        let sd = shutdown.clone();
        streams.push(futures::stream::once(async move { sd.wait().await }).map(|_| Event::Shutdown).boxed_local());
        streams.push(
            futures::stream::unfold((), move |_| async move {
                smol::Timer::after(stats_period).await;
                Some((Event::Tick, ()))
            })
            .boxed_local(),
        );
        let mut all = futures::stream::select_all(streams);
        let mut last_out = 0u64;
        let started = Instant::now();
        while let Some(ev) = all.next().await {
            let frames = match ev {
                Event::Shutdown => break,
                Event::Tick => {
                    let s = sync.stats();
                    tracing::info!(
                        color_in = s.color_in,
                        depth_in = s.depth_in,
                        frames_out = s.frames_out,
                        rate_hz = (s.frames_out - last_out) as f64 / stats_period.as_secs_f64(),
                        warnings = s.total_warnings(),
                        uptime_s = started.elapsed().as_secs(),
                        "ingest stats"
                    );
                    last_out = s.frames_out;
                    continue;
                }
                Event::ReadError(e) => {
                    sync.count_warning(WarningKind::BadMessage, &format_args!("DDS sample did not decode: {e}"));
                    continue;
                }
                Event::Input(input) => sync.push(input),
            };
            for f in &frames {
                if let Some(fp) = frames_pub.as_mut() {
                    if let Err(e) = fp.publish(f) {
                        tracing::warn!("iceoryx2 publish failed: {e}");
                    }
                }
                if let Some(rp) = &rgbd_pub {
                    if let Err(e) = rp.publish(rgbd_frame_msg(f)) {
                        tracing::warn!("RgbdFrame publish failed: {e:?}");
                    }
                }
            }
        }
    });
    let s = sync.stats().clone();
    let warnings: Vec<String> = s.warnings.iter().map(|(k, v)| format!("{}={v}", k.as_str())).collect();
    tracing::info!(frames_out = s.frames_out, color_in = s.color_in, depth_in = s.depth_in, warnings = %warnings.join(","), "rgbd_ingest stopped");
    Ok(s)
}
