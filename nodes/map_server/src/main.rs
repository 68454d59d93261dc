//! `map_server` executable, ROS node `o3dsim_map_server` ([`map_server::NODE_NAME`], not Nav2's
//! `map_server`): serves an `.o3dsim` map on latched (transient-local) topics and reloads it
//! on request.
//!
//! | kind    | name                        | type                              |
//! |---------|-----------------------------|-----------------------------------|
//! | pub     | `/o3dsim/scene_cloud`       | `sensor_msgs/msg/PointCloud2`     |
//! | pub     | `/o3dsim/instance_markers`  | `visualization_msgs/msg/MarkerArray` (DELETEALL first) |
//! | pub     | `/o3dsim/instances`         | `o3dsim_msgs/msg/InstanceArray`   |
//! | pub     | `/o3dsim/detections`        | `vision_msgs/msg/Detection3DArray` (one per instance) |
//! | pub     | `/o3dsim/map`               | `nav_msgs/msg/OccupancyGrid` (`-r /o3dsim/map:=/map` to put it on `/map`) |
//! | service | `~/load_map` = `/o3dsim_map_server/load_map` | `o3dsim_msgs/srv/LoadMap` (empty path = reload) |
//!
//! Parameters: `params/map_server.yaml`, entry `o3dsim_map_server` (`map_path`, `frame_id`, `publish_inflated_grid`,
//! `markers.*`, `grid.*`) plus `service_mapping` (`auto`: from `RMW_IMPLEMENTATION`; `enhanced`,
//! `cyclone`, `basic`).
//! A map that fails to load (missing, truncated, corrupt) is rejected with the reason and the
//! previous map keeps being served.
//!
//! `map_server --ros-args --params-file params/map_server.yaml -p map_path:=room.o3dsim`

use std::path::Path;

use anyhow::Context as _;
use map_server::{MapServerParams, MapState, ServedMap};
use o3dsim_kit::node::{NodeCtx, Publisher};
use o3dsim_kit::qos;
use o3dsim_kit::serve::Service;
use o3dsim_msgs::files::MapsDir;
use o3dsim_msgs::srv::{LoadMapRequest, LoadMapResponse};
use o3dsim_msgs::{Detection3DArray, InstanceArray, MapSnapshot, MarkerArray, OccupancyGrid, PointCloud2};
use tracing::{error, info, warn};

/// The latched publishers of a served map.
struct MapPublishers {
    /// Scene cloud.
    cloud: Publisher<PointCloud2>,
    /// Instance boxes and labels.
    markers: Publisher<MarkerArray>,
    /// Instance summaries.
    instances: Publisher<InstanceArray>,
    /// The instances as 3D detections.
    detections: Publisher<Detection3DArray>,
    /// Occupancy grid.
    grid: Publisher<OccupancyGrid>,
    /// The whole map, versioned, for the nodes that follow the served map.
    snapshot: Publisher<MapSnapshot>,
}

impl MapPublishers {
    /// Publishes every message of `served` (the grid only when one could be built).
    fn publish(&self, served: &ServedMap) {
        let m = &served.messages;
        let report = |what: &str, r: Result<(), String>| {
            if let Err(e) = r {
                warn!(topic = what, error = %e, "publish failed");
            }
        };
        report("scene_cloud", self.cloud.publish(m.cloud.clone()).map_err(|e| format!("{e:?}")));
        report("instance_markers", self.markers.publish(m.markers.clone()).map_err(|e| format!("{e:?}")));
        report("instances", self.instances.publish(m.instances.clone()).map_err(|e| format!("{e:?}")));
        report("detections", self.detections.publish(m.detections.clone()).map_err(|e| format!("{e:?}")));
        report("map_snapshot", self.snapshot.publish(m.snapshot.clone()).map_err(|e| format!("{e:?}")));
        match &m.grid {
            Some(g) => report("map", self.grid.publish(g.clone()).map_err(|e| format!("{e:?}"))),
            None => warn!(
                reason = served.grid_error.as_deref().unwrap_or("?"),
                "no occupancy grid for this map; grid topic not updated"
            ),
        }
        info!(
            path = %served.path.display(),
            version = served.version,
            instances = m.instances.instances.len(),
            cloud_points = m.cloud.width,
            markers = m.markers.markers.len(),
            grid = ?m.grid.as_ref().map(|g| (g.info.width, g.info.height)),
            "map published"
        );
    }
}

fn main() -> anyhow::Result<()> {
    o3dsim_kit::logging::init("info");
    let (mut ctx, params, _rest) =
        NodeCtx::from_env_typed::<MapServerParams>(map_server::NODE_NAME, map_server::RUNTIME_PARAMS)?;
    let pubs = MapPublishers {
        cloud: ctx.publisher("/o3dsim/scene_cloud", qos::latched())?,
        markers: ctx.publisher("/o3dsim/instance_markers", qos::latched())?,
        instances: ctx.publisher("/o3dsim/instances", qos::latched())?,
        detections: ctx.publisher(map_server::DETECTIONS_TOPIC, qos::latched())?,
        grid: ctx.publisher(map_server::GRID_TOPIC, qos::latched())?,
        snapshot: ctx.publisher(o3dsim_kit::map_follow::SNAPSHOT_TOPIC, qos::latched())?,
    };
    // The online map_builder hands its growing map over here; each valid update is served as
    // the next version.
    let updates = ctx.subscription::<MapSnapshot>(o3dsim_kit::map_follow::UPDATE_TOPIC, qos::latched())?;
    let server = Service::<LoadMapRequest, LoadMapResponse>::create(
        &mut ctx,
        map_server::LOAD_MAP_SERVICE,
        o3dsim_msgs::srv::PACKAGE,
        "LoadMap",
    )?;

    let map_path = params.map_path.clone();
    let maps = MapsDir::for_node(&params.maps_dir, Path::new(&map_path)).context("maps_dir")?;
    info!(maps_dir = %maps.root().display(), "load_map requests are confined to this folder");
    let mut state = MapState::new(params);
    if map_path.is_empty() {
        warn!("map_path is empty: nothing served until {} is called with a path", server.name());
    } else {
        match state.load(Path::new(&map_path), ctx.now_ns()) {
            Ok(served) => pubs.publish(&served),
            Err(e) => error!("initial map {map_path} not loaded: {e}"),
        }
    }

    while !ctx.shutdown().requested() {
        let clock = ctx.clock();
        server.serve(|req| {
            info!(path = %req.path, "load_map request");
            let reply = state.handle_request(&maps, req.path.trim(), clock.now_ns());
            if let Some(served) = &reply.served {
                pubs.publish(served);
            }
            LoadMapResponse { success: reply.success, message: reply.message }
        });
        loop {
            match updates.take() {
                Ok(Some((update, _))) => match state.serve_update(&update, ctx.now_ns()) {
                    Ok(served) => pubs.publish(&served),
                    Err(e) => warn!(error = %e, "live map update refused; keeping the served map"),
                },
                Ok(None) => break,
                Err(e) => {
                    warn!("map update unreadable: {e:?}");
                    break;
                }
            }
        }
        if !ctx.take_param_changes().is_empty() {
            match ctx.typed_params::<MapServerParams>() {
                Ok(p) => state.set_params(p, ctx.now_ns()).iter().for_each(|served| pubs.publish(served)),
                Err(e) => warn!(error = %e, "changed parameters unreadable; keeping the old ones"),
            }
        }
        ctx.shutdown().sleep(std::time::Duration::from_millis(10));
    }
    info!("shutting down");
    Ok(())
}
