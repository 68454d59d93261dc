//! A reference pipeline that reads the truth channels: the map comes from back-projecting the
//! bag's depth per ground-truth instance id, commands are answered from `queries.json`, goals
//! are placed on a reachable ring around the target.
//!
//! It is the upper bound the real pipeline is compared with, and it checks the harness end to
//! end (an oracle that does not score 1.0 means the generator, the bag or the scoring is wrong).
//! Its bag reading doubles as the reference decoder of the generated topics.

use nalgebra::{Isometry3, Quaternion as NaQuaternion, Translation3, UnitQuaternion};
use o3dsim_kit::bag::BagReader;
use o3dsim_msgs::{CameraInfo, Image, LabelTable, TFMessage};
use std::collections::{BTreeMap, HashMap, HashSet};

use crate::eval::{GoalOutcome, MapInstance, MapSummary, Pipeline, PipelineError, SceneInput};
use crate::floorplan::FloorPlan;
use crate::queries::QuerySet;
use crate::truth::{SceneTruth, Viewpoint};
use crate::writer::{CAMERA_FRAME, TOPIC_CAMERA_INFO, TOPIC_DEPTH, TOPIC_INSTANCE_IDS, TOPIC_LABELS, TOPIC_TF};
use crate::SynthError;

/// One decoded frame of a generated bag.
#[derive(Debug, Clone)]
pub struct TruthFrame {
    /// Stamp, ns.
    pub stamp_ns: u64,
    /// Camera pose.
    pub world_from_camera: Isometry3<f64>,
    /// fx, fy, cx, cy.
    pub fx_fy_cx_cy: [f64; 4],
    /// Image width, pixels.
    pub width: usize,
    /// Image height, pixels.
    pub height: usize,
    /// Depth, mm (0 = hole).
    pub depth_mm: Vec<u16>,
    /// Instance ids.
    pub instance_ids: Vec<u16>,
}

fn u16_image(img: &Image) -> Option<Vec<u16>> {
    if img.encoding != "16UC1" || img.is_bigendian != 0 {
        return None;
    }
    let (w, h, step) = (img.width as usize, img.height as usize, img.step as usize);
    if step < w * 2 || img.data.len() < step * h {
        return None;
    }
    let mut out = Vec::with_capacity(w * h);
    for r in 0..h {
        let row = &img.data[r * step..r * step + w * 2];
        out.extend(row.chunks_exact(2).map(|b| u16::from_le_bytes([b[0], b[1]])));
    }
    Some(out)
}

/// Reads the depth, instance ids, camera info and camera poses of a generated bag, matched by
/// stamp; also returns the label table.
pub fn read_truth_frames(bag: &std::path::Path) -> Result<(Vec<TruthFrame>, BTreeMap<u32, String>), SynthError> {
    let reader = BagReader::open(bag)?;
    let mut poses: HashMap<u64, Isometry3<f64>> = HashMap::new();
    for (_, tf) in reader.read_topic::<TFMessage>(TOPIC_TF)? {
        for t in tf.transforms.iter().filter(|t| t.child_frame_id == CAMERA_FRAME) {
            let (v, q) = (t.transform.translation, t.transform.rotation);
            let rot = UnitQuaternion::from_quaternion(NaQuaternion::new(q.w, q.x, q.y, q.z));
            poses
                .insert(t.header.stamp.as_nanos() as u64, Isometry3::from_parts(Translation3::new(v.x, v.y, v.z), rot));
        }
    }
    let infos: HashMap<u64, CameraInfo> = reader
        .read_topic::<CameraInfo>(TOPIC_CAMERA_INFO)?
        .into_iter()
        .map(|(_, c)| (c.header.stamp.as_nanos() as u64, c))
        .collect();
    let ids: HashMap<u64, Image> = reader
        .read_topic::<Image>(TOPIC_INSTANCE_IDS)?
        .into_iter()
        .map(|(_, i)| (i.header.stamp.as_nanos() as u64, i))
        .collect();
    let mut labels = BTreeMap::new();
    for (_, t) in reader.read_topic::<LabelTable>(TOPIC_LABELS)? {
        for (id, l) in t.ids.iter().zip(&t.labels) {
            labels.insert(*id, l.clone());
        }
    }
    let mut frames = Vec::new();
    for (_, depth) in reader.read_topic::<Image>(TOPIC_DEPTH)? {
        let stamp = depth.header.stamp.as_nanos() as u64;
        let (Some(pose), Some(info), Some(id_img)) = (poses.get(&stamp), infos.get(&stamp), ids.get(&stamp)) else {
            tracing::warn!(stamp, "depth frame without pose, camera info or instance ids; skipped");
            continue;
        };
        let (Some(depth_mm), Some(instance_ids)) = (u16_image(&depth), u16_image(id_img)) else {
            tracing::warn!(stamp, "depth or instance-id image is not 16UC1; skipped");
            continue;
        };
        if depth_mm.len() != instance_ids.len() {
            continue;
        }
        frames.push(TruthFrame {
            stamp_ns: stamp,
            world_from_camera: *pose,
            fx_fy_cx_cy: info.fx_fy_cx_cy(),
            width: depth.width as usize,
            height: depth.height as usize,
            depth_mm,
            instance_ids,
        });
    }
    Ok((frames, labels))
}

/// Back-projects pixel (u, v) at `depth_m` into the map frame.
pub fn back_project(frame: &TruthFrame, u: usize, v: usize, depth_m: f64) -> [f64; 3] {
    let [fx, fy, cx, cy] = frame.fx_fy_cx_cy;
    let p = nalgebra::Point3::new((u as f64 - cx) / fx * depth_m, (v as f64 - cy) / fy * depth_m, depth_m);
    let w = frame.world_from_camera * p;
    [w.x, w.y, w.z]
}

/// The oracle's map: instances (ids = truth ids) plus what commands need.
pub struct OracleMap {
    summary: MapSummary,
    queries: QuerySet,
    truth: SceneTruth,
    plan: FloorPlan,
}

/// The truth-reading reference pipeline.
#[derive(Debug, Clone, Copy)]
pub struct OraclePipeline {
    /// Use every n-th pixel when back-projecting.
    pub pixel_stride: usize,
    /// Voxel size for thinning instance points, m.
    pub voxel_m: f64,
    /// Distance of goals from the target's box, m.
    pub standoff_m: f64,
}

impl Default for OraclePipeline {
    fn default() -> Self {
        Self { pixel_stride: 2, voxel_m: 0.03, standoff_m: 0.5 }
    }
}

impl OraclePipeline {
    /// Map instances from the bag's truth channels (one per instance id seen with valid depth).
    pub fn map_from_bag(&self, bag: &std::path::Path) -> Result<MapSummary, SynthError> {
        let (frames, labels) = read_truth_frames(bag)?;
        let mut voxels: BTreeMap<u32, HashSet<[i64; 3]>> = BTreeMap::new();
        let mut points: BTreeMap<u32, Vec<[f32; 3]>> = BTreeMap::new();
        let stride = self.pixel_stride.max(1);
        for f in &frames {
            for v in (0..f.height).step_by(stride) {
                for u in (0..f.width).step_by(stride) {
                    let i = v * f.width + u;
                    let (id, mm) = (f.instance_ids[i] as u32, f.depth_mm[i]);
                    if id == 0 || mm == 0 {
                        continue;
                    }
                    let p = back_project(f, u, v, mm as f64 * 1e-3);
                    let key = [
                        (p[0] / self.voxel_m).floor() as i64,
                        (p[1] / self.voxel_m).floor() as i64,
                        (p[2] / self.voxel_m).floor() as i64,
                    ];
                    if voxels.entry(id).or_default().insert(key) {
                        points.entry(id).or_default().push([p[0] as f32, p[1] as f32, p[2] as f32]);
                    }
                }
            }
        }
        let instances = points
            .into_iter()
            .map(|(id, pts)| {
                let mut lo = [f64::INFINITY; 3];
                let mut hi = [f64::NEG_INFINITY; 3];
                for p in &pts {
                    for k in 0..3 {
                        lo[k] = lo[k].min(p[k] as f64);
                        hi[k] = hi[k].max(p[k] as f64);
                    }
                }
                MapInstance {
                    id,
                    label: labels.get(&id).cloned().unwrap_or_default(),
                    aabb_min: lo,
                    aabb_max: hi,
                    points_m: pts,
                }
            })
            .collect();
        Ok(MapSummary { instances })
    }

    /// A reachable goal `standoff_m` outside the target's box, preferring the side facing its
    /// front, else the side nearest the start.
    pub fn goal_for(&self, truth: &SceneTruth, plan: &FloorPlan, target: u32) -> Option<[f64; 2]> {
        let o = truth.object(target)?;
        let prefer = o.front_point.map(|p| [p[0], p[1]]).unwrap_or([truth.start.position[0], truth.start.position[1]]);
        let mut best: Option<(f64, [f64; 2])> = None;
        for ring in [self.standoff_m, self.standoff_m + 0.25, self.standoff_m + 0.45] {
            let (lo, hi) = ([o.aabb_min[0] - ring, o.aabb_min[1] - ring], [o.aabb_max[0] + ring, o.aabb_max[1] + ring]);
            let n = 48;
            for k in 0..n {
                // Walk the perimeter of the grown box.
                let t = k as f64 / n as f64;
                let (w, h) = (hi[0] - lo[0], hi[1] - lo[1]);
                let s = t * 2.0 * (w + h);
                let p = if s < w {
                    [lo[0] + s, lo[1]]
                } else if s < w + h {
                    [hi[0], lo[1] + s - w]
                } else if s < 2.0 * w + h {
                    [hi[0] - (s - w - h), hi[1]]
                } else {
                    [lo[0], hi[1] - (s - 2.0 * w - h)]
                };
                if plan.is_reachable(p) {
                    let d = (p[0] - prefer[0]).hypot(p[1] - prefer[1]);
                    if best.is_none_or(|b| d < b.0) {
                        best = Some((d, p));
                    }
                }
            }
            if best.is_some() {
                break;
            }
        }
        best.map(|b| b.1)
    }
}

impl Pipeline for OraclePipeline {
    type Map = OracleMap;

    fn name(&self) -> String {
        "oracle".into()
    }

    fn build(&self, scene: SceneInput<'_>) -> Result<OracleMap, PipelineError> {
        let summary = self.map_from_bag(scene.bag)?;
        let queries = QuerySet::load(&scene.dir.join("queries.json"))?;
        let plan = FloorPlan::new(scene.truth, 0.05, 0.2);
        Ok(OracleMap { summary, queries, truth: scene.truth.clone(), plan })
    }

    fn summarize(&self, map: &OracleMap) -> MapSummary {
        map.summary.clone()
    }

    fn command(&self, map: &OracleMap, text: &str, _start: &Viewpoint) -> Result<Vec<GoalOutcome>, PipelineError> {
        let q = map
            .queries
            .queries
            .iter()
            .find(|q| q.text == text)
            .ok_or_else(|| format!("oracle knows no query {text:?}"))?;
        Ok(q.steps
            .iter()
            .map(|s| {
                let target = s.target_ids.first().copied();
                let goal = target.and_then(|t| self.goal_for(&map.truth, &map.plan, t));
                GoalOutcome {
                    instance_id: target,
                    goal_xy_m: goal,
                    goal_yaw_rad: None,
                    planner_reachable: goal.map(|_| true),
                    message: if goal.is_none() { "no reachable goal around the target".into() } else { String::new() },
                }
            })
            .collect())
    }
}
