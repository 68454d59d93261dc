//! Structure-aware mutators: inputs that pass the format checks (valid JSON, a map file with a
//! good checksum, a well-formed bag) but carry hostile values (NaN and 1e30 coordinates,
//! mismatched sizes, backwards stamps, 2^32 ordinals, nesting past the limits). Byte mutations
//! rarely get there; these test the code behind the parsers, the checks of "no silent wrong
//! answer". Half of a target's mutated inputs come from here when it has one.

use std::collections::BTreeMap;
use std::io::Cursor;
use std::path::Path;

use o3dsim_msgs::map::Map;
use o3dsim_msgs::{
    CameraInfo, CompressedImage, Header, Image, Quaternion, RosMessage, TFMessage, Transform, TransformStamped, Vector3,
};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde_json::Value;

use crate::corpus::RAW_ENCODINGS;

/// f32 values on the edges: zeros, denormals, huge, infinite, NaN.
pub const INTERESTING_F32: &[f32] = &[
    0.0,
    -0.0,
    1.0,
    -1.0,
    0.5,
    1e-45,
    1e-30,
    1e9,
    1e30,
    -1e30,
    f32::MAX,
    f32::MIN,
    f32::INFINITY,
    f32::NEG_INFINITY,
    f32::NAN,
];

fn pick<T: Copy>(rng: &mut ChaCha8Rng, items: &[T]) -> T {
    items[rng.random_range(0..items.len())]
}

fn interesting_f32(rng: &mut ChaCha8Rng, around: f32) -> f32 {
    if rng.random_bool(0.7) {
        pick(rng, INTERESTING_F32)
    } else {
        around + rng.random_range(-10.0f32..10.0)
    }
}

fn interesting_f64(rng: &mut ChaCha8Rng, around: f64) -> f64 {
    f64::from(interesting_f32(rng, around as f32))
}

// ---------------------------------------------------------------------------------------------
// JSON programs.

const STRINGS: &[&str] = &[
    "",
    " ",
    "chair",
    "coffee table",
    "aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa",
    "chair; rm -rf /",
    "sofa\u{0}",
    "\u{202e}afos",
    "日本",
    "left",
    "nearest",
    "go_to",
    "closest",
];

const NUMBERS: &[f64] = &[0.0, 1.0, -1.0, 2.0, 20.0, 21.0, 0.5, 4294967295.0, 4294967296.0, 1e300, -1e300];

/// Every value of a JSON tree, as paths of keys/indices (so one can be picked and replaced).
fn paths(v: &Value, prefix: &mut Vec<PathStep>, out: &mut Vec<Vec<PathStep>>) {
    out.push(prefix.clone());
    match v {
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(PathStep::Index(i));
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        Value::Object(m) => {
            for (k, x) in m {
                prefix.push(PathStep::Key(k.clone()));
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

#[derive(Debug, Clone)]
enum PathStep {
    Index(usize),
    Key(String),
}

fn at_mut<'a>(v: &'a mut Value, path: &[PathStep]) -> Option<&'a mut Value> {
    let Some((first, rest)) = path.split_first() else { return Some(v) };
    let next = match (first, v) {
        (PathStep::Index(i), Value::Array(a)) => a.get_mut(*i)?,
        (PathStep::Key(k), Value::Object(m)) => m.get_mut(k)?,
        _ => return None,
    };
    at_mut(next, rest)
}

fn mutate_json_value(root: &mut Value, rng: &mut ChaCha8Rng) {
    let mut all = Vec::new();
    paths(root, &mut Vec::new(), &mut all);
    let path = all[rng.random_range(0..all.len())].clone();
    let snapshot = at_mut(root, &path).map(|v| v.clone());
    let Some(target) = at_mut(root, &path) else { return };
    match rng.random_range(0..9) {
        0 => *target = Value::String(pick(rng, STRINGS).into()),
        1 => *target = serde_json::json!(pick(rng, NUMBERS)),
        2 => {
            *target = match rng.random_range(0..4) {
                0 => Value::Null,
                1 => Value::Bool(true),
                2 => Value::Array(Vec::new()),
                _ => Value::Object(serde_json::Map::new()),
            }
        }
        3 => {
            // Repeat an array element (too many steps, relations) or wrap a value in itself.
            if let Value::Array(a) = target {
                if let Some(x) = a.first().cloned() {
                    let n = rng.random_range(1..=12);
                    a.extend(std::iter::repeat_n(x, n));
                }
            } else if let Some(copy) = snapshot {
                *target = serde_json::json!([copy]);
            }
        }
        4 => {
            if let Value::Object(m) = target {
                if let Some(k) = m.keys().nth(rng.random_range(0..m.len().max(1))).cloned() {
                    m.remove(&k);
                }
            }
        }
        5 => {
            if let Value::Object(m) = target {
                m.insert(
                    pick(rng, &["shell", "then_execute", "ordinal", "relations", "a", "b", "anchor"]).into(),
                    Value::Null,
                );
            }
        }
        6 => *target = Value::String(pick(rng, llm_bridge::program::KNOWN_OPS).into()),
        7 => *target = Value::String(pick(rng, llm_bridge::program::KNOWN_RELATIONS).into()),
        _ => {
            // Nest: the whole program's first reference as an anchor, deeper each time.
            if let (Value::Object(m), Some(copy)) = (target, snapshot) {
                let rel = pick(rng, llm_bridge::program::KNOWN_RELATIONS);
                m.insert("relations".into(), serde_json::json!([{"rel": rel, "anchor": copy}]));
            }
        }
    }
}

/// A program from the corpus (JSON, maybe fenced or wrapped), with 1 to 4 value mutations,
/// serialised again (compact or pretty, sometimes fenced).
pub fn json_program(corpus: &[&[u8]], rng: &mut ChaCha8Rng) -> Option<Vec<u8>> {
    let text = String::from_utf8_lossy(corpus[rng.random_range(0..corpus.len())]);
    let body = text.trim().trim_start_matches("```json").trim_matches('`').trim();
    let mut value: Value = serde_json::from_str(body).ok()?;
    for _ in 0..rng.random_range(1..=4) {
        mutate_json_value(&mut value, rng);
    }
    let out = if rng.random_bool(0.5) { serde_json::to_string(&value) } else { serde_json::to_string_pretty(&value) };
    let out = out.ok()?;
    Some(if rng.random_bool(0.2) { format!("```json\n{out}\n```") } else { out }.into_bytes())
}

// ---------------------------------------------------------------------------------------------
// Map files.

/// A corpus map with 1 to 4 value mutations (coordinates, boxes, voxel sizes, embeddings, point
/// and colour counts, duplicated instances), re-encoded with a valid checksum.
pub fn map_values(corpus: &[&[u8]], rng: &mut ChaCha8Rng) -> Option<Vec<u8>> {
    let path = Path::new("fuzz.o3dsim");
    let mut map = Map::from_bytes(corpus[rng.random_range(0..corpus.len())], path).ok()?;
    for _ in 0..rng.random_range(1..=4) {
        let n_inst = map.instances.len();
        match rng.random_range(0..12) {
            0 | 1 => {
                if !map.scene.points_m.is_empty() {
                    let i = rng.random_range(0..map.scene.points_m.len());
                    let k = rng.random_range(0..3);
                    map.scene.points_m[i][k] = interesting_f32(rng, map.scene.points_m[i][k]);
                }
            }
            2 => map.scene.voxel_size_m = interesting_f32(rng, 0.05),
            3 => map.header.voxel_size_m = interesting_f32(rng, 0.025),
            4 if n_inst > 0 => {
                let inst = &mut map.instances[rng.random_range(0..n_inst)];
                let k = rng.random_range(0..3);
                match rng.random_range(0..5) {
                    0 => inst.aabb.min_m[k] = interesting_f32(rng, 0.0),
                    1 => inst.aabb.max_m[k] = interesting_f32(rng, 1.0),
                    2 => inst.obb.half_extents_m[k] = interesting_f32(rng, 0.5),
                    3 => inst.obb.yaw_rad = interesting_f32(rng, 0.0),
                    _ => inst.centroid_m[k] = interesting_f32(rng, 0.0),
                }
            }
            5 if n_inst > 0 => {
                let inst = &mut map.instances[rng.random_range(0..n_inst)];
                if let Some(p) = inst.points_m.first_mut() {
                    p[rng.random_range(0..3)] = interesting_f32(rng, 0.0);
                }
            }
            6 if n_inst > 0 => {
                let inst = &mut map.instances[rng.random_range(0..n_inst)];
                if let Some(e) = inst.embeddings.values_mut().next() {
                    match rng.random_range(0..3) {
                        0 => e.vector.clear(),
                        1 => e.vector.push(interesting_f32(rng, 0.0)),
                        _ => {
                            if let Some(x) = e.vector.first_mut() {
                                *x = interesting_f32(rng, 0.5);
                            }
                        }
                    }
                }
            }
            7 if n_inst > 0 => {
                // Duplicate id, or an id on the boundary.
                let copy = map.instances[rng.random_range(0..n_inst)].clone();
                map.instances.push(copy);
                if let Some(last) = map.instances.last_mut() {
                    last.id = pick(rng, &[0, 1, u32::MAX, last.id]);
                }
            }
            8 => {
                // Many scene points spread far apart (grid extents), or none.
                if rng.random_bool(0.5) {
                    map.scene.points_m.clear();
                    map.scene.colors_rgb8.clear();
                } else {
                    // 100 m spreads make the largest grid max_extent_m allows (~1 s to build):
                    // rare, or the loop would spend most of its time there.
                    let spread =
                        if rng.random_bool(0.05) { 100.0 } else { pick(rng, &[1.0f32, 10.0, 30.0, 1e6, 1e30]) };
                    for _ in 0..rng.random_range(1..=64) {
                        map.scene.points_m.push([
                            rng.random_range(-spread..spread),
                            rng.random_range(-spread..spread),
                            rng.random_range(-1.0..3.0),
                        ]);
                        map.scene.colors_rgb8.push([1, 2, 3]);
                    }
                }
            }
            9 => {
                if let Some(free) = map.free_space.as_mut() {
                    match rng.random_range(0..5) {
                        0 => free.resolution_m = interesting_f32(rng, 0.5),
                        1 => free.origin_xy_m[rng.random_range(0..2)] = interesting_f32(rng, -1.0),
                        2 => {
                            // Other dimensions, the counts resized to match (the reader checks that).
                            free.width_cells = pick(rng, &[0, 1, 2, 7, 64]);
                            free.height_cells = pick(rng, &[0, 1, 5, 64]);
                            let n = free.width_cells as usize * free.height_cells as usize;
                            free.free_frames.resize(n, u16::MAX);
                            free.hit_frames.resize(n, 1);
                        }
                        3 => free.floor_z_m = interesting_f32(rng, 0.0),
                        _ => {
                            free.band_min_height_m = interesting_f32(rng, 0.1);
                            free.band_max_height_m = interesting_f32(rng, 1.8);
                        }
                    }
                } else {
                    map.free_space = None;
                }
            }
            10 => {
                if let Some(pose) = map.trajectory.first_mut() {
                    match rng.random_range(0..3) {
                        0 => pose.map_from_camera_translation_m[rng.random_range(0..3)] = interesting_f32(rng, 0.0),
                        1 => pose.map_from_camera_rotation_xyzw[rng.random_range(0..4)] = interesting_f32(rng, 0.5),
                        _ => pose.stamp_ns = pick(rng, &[i64::MIN, -1, 0, i64::MAX]),
                    }
                }
                if rng.random_bool(0.1) {
                    map.trajectory.clear();
                }
            }
            _ => {
                if n_inst > 0 {
                    let inst = &mut map.instances[rng.random_range(0..n_inst)];
                    inst.label = pick(rng, STRINGS).into();
                    inst.label_histogram.insert(pick(rng, STRINGS).into(), pick(rng, &[0, 1, u32::MAX]));
                }
            }
        }
    }
    map.to_bytes(path).ok()
}

// ---------------------------------------------------------------------------------------------
// RGB-D bags.

struct Bag {
    writer: mcap::Writer<Cursor<Vec<u8>>>,
    channels: BTreeMap<String, u16>,
    sequence: u32,
}

impl Bag {
    fn put<T: RosMessage>(&mut self, topic: &str, log_time_ns: u64, msg: &T) -> Option<()> {
        let channel_id = match self.channels.get(topic) {
            Some(id) => *id,
            None => {
                let schema = self.writer.add_schema(T::TYPE_NAME, "ros2msg", T::DEFINITION.as_bytes()).ok()?;
                let id = self.writer.add_channel(schema, topic, "cdr", &BTreeMap::new()).ok()?;
                self.channels.insert(topic.to_string(), id);
                id
            }
        };
        let data = o3dsim_msgs::encode(msg).ok()?;
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence: self.sequence,
            log_time: log_time_ns,
            publish_time: log_time_ns,
        };
        self.writer.write_to_known_channel(&header, &data).ok()
    }
}

fn image(rng: &mut ChaCha8Rng, stamp_ns: i64, frame: &str, w: u32, h: u32, depth: bool) -> Image {
    let encoding: String = if rng.random_bool(0.8) {
        if depth { pick(rng, &["16UC1", "32FC1"]) } else { pick(rng, &["rgb8", "bgra8"]) }.into()
    } else {
        pick(rng, RAW_ENCODINGS).into()
    };
    let bpp: u32 = match encoding.as_str() {
        "rgb8" | "bgr8" => 3,
        "rgba8" | "bgra8" | "32FC1" | "32SC1" => 4,
        "16UC1" | "mono16" => 2,
        _ => 1,
    };
    let step = w.saturating_mul(bpp) + if rng.random_bool(0.1) { 2 } else { 0 };
    let mut len = step as usize * h as usize;
    if rng.random_bool(0.1) {
        len = rng.random_range(0..=len + 8);
    }
    let data: Vec<u8> = if encoding == "32FC1" {
        (0..len / 4)
            .flat_map(|_| {
                if rng.random_bool(0.8) { rng.random_range(0.3f32..5.0) } else { interesting_f32(rng, 1.0) }
                    .to_le_bytes()
            })
            .chain(std::iter::repeat_n(0, len % 4))
            .collect()
    } else {
        (0..len).map(|_| rng.random()).collect()
    };
    Image {
        header: Header::new(stamp_ns, frame),
        height: h,
        width: w,
        encoding,
        is_bigendian: u8::from(rng.random_bool(0.05)),
        step,
        data,
    }
}

fn transform(rng: &mut ChaCha8Rng, x_m: f64) -> Transform {
    let mut t =
        Transform { translation: Vector3 { x: x_m, y: 0.2, z: 1.0 }, rotation: Quaternion::from_yaw(x_m * 0.1) };
    if rng.random_bool(0.2) {
        match rng.random_range(0..4) {
            0 => t.translation.x = interesting_f64(rng, x_m),
            1 => t.translation.z = interesting_f64(rng, 1.0),
            2 => t.rotation = Quaternion { x: 0.0, y: 0.0, z: 0.0, w: 0.0 },
            _ => t.rotation.w = interesting_f64(rng, 1.0),
        }
    }
    t
}

fn stamp(rng: &mut ChaCha8Rng, nominal_ns: i64) -> i64 {
    if rng.random_bool(0.9) {
        nominal_ns
    } else {
        pick(rng, &[0, -1, i64::MIN, i64::MAX, nominal_ns - 1_000_000_000, nominal_ns + 5_000_000, nominal_ns * 1000])
    }
}

/// A bag built from scratch on the default ingest topics, with hostile values drawn at random:
/// NaN/1e30/zero-quaternion poses, backwards or extreme stamps, images whose size, encoding,
/// step or data length disagree with each other or with camera_info, missing static TF, PNG
/// colour of another size; uncompressed or zstd chunks.
pub fn rgbd_bag(_corpus: &[&[u8]], rng: &mut ChaCha8Rng) -> Option<Vec<u8>> {
    const MS: i64 = 1_000_000;
    let camera = if rng.random_bool(0.95) { "rgb_camera_link" } else { pick(rng, &["", "map", "base_link", "other"]) };
    let (w, h) = if rng.random_bool(0.8) { (4, 3) } else { (pick(rng, &[0, 1, 2, 4, 16]), pick(rng, &[0, 1, 3, 9])) };
    let compression = if rng.random_bool(0.5) { None } else { Some(mcap::Compression::Zstd) };
    let writer =
        mcap::WriteOptions::new().profile("ros2").compression(compression).create(Cursor::new(Vec::new())).ok()?;
    let mut bag = Bag { writer, channels: BTreeMap::new(), sequence: 0 };
    if rng.random_bool(0.9) {
        let tf = TFMessage {
            transforms: vec![TransformStamped {
                header: Header::new(0, "base_link"),
                child_frame_id: camera.into(),
                transform: transform(rng, 0.1),
            }],
        };
        bag.put("/tf_static", 0, &tf)?;
    }
    let (iw, ih) = if rng.random_bool(0.9) { (w, h) } else { (pick(rng, &[0, 1, 4, 8]), pick(rng, &[0, 3, 6])) };
    let mut info = CameraInfo::pinhole(Header::new(0, camera), iw, ih, 5.0, 5.0, 2.0, 1.5);
    if rng.random_bool(0.2) {
        let k = rng.random_range(0..9);
        info.k[k] = interesting_f64(rng, info.k[k]);
    }
    bag.put("/rgb/camera_info", 1, &info)?;
    let frames = rng.random_range(1..=4);
    for i in 0..frames {
        let nominal = 1_000 * MS + i64::from(i) * 33 * MS;
        let t = nominal as u64;
        let tf = TFMessage {
            transforms: vec![TransformStamped {
                header: Header::new(stamp(rng, nominal), "map"),
                child_frame_id: "base_link".into(),
                transform: transform(rng, f64::from(i)),
            }],
        };
        bag.put("/tf", t, &tf)?;
        if rng.random_bool(0.2) {
            let (pw, ph) = if rng.random_bool(0.7) { (w.max(1), h.max(1)) } else { (pick(rng, &[1u32, 3, 8]), 2) };
            let mut png = Vec::new();
            let px: Vec<u8> = (0..pw * ph * 3).map(|_| rng.random()).collect();
            image::ImageEncoder::write_image(
                image::codecs::png::PngEncoder::new(&mut png),
                &px,
                pw,
                ph,
                image::ExtendedColorType::Rgb8,
            )
            .ok()?;
            let msg =
                CompressedImage { header: Header::new(stamp(rng, nominal), camera), format: "png".into(), data: png };
            bag.put("/rgb/image_raw/compressed", t + 1, &msg)?;
        } else {
            let color_stamp = stamp(rng, nominal);
            bag.put("/rgb/image_raw", t + 1, &image(rng, color_stamp, camera, w, h, false))?;
        }
        let depth_stamp = stamp(rng, nominal + 2 * MS);
        bag.put("/depth_to_rgb/image_raw", t + 2, &image(rng, depth_stamp, camera, w, h, true))?;
    }
    bag.writer.finish().ok()?;
    Some(bag.writer.into_inner().into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn structured_inputs_pass_the_format_checks() {
        let maps = crate::corpus::map_seeds().expect("map seeds");
        let map_views: Vec<&[u8]> = maps.iter().map(|s| s.bytes.as_slice()).collect();
        let programs = crate::corpus::llm_program_seeds();
        let program_views: Vec<&[u8]> = programs.iter().map(|s| s.bytes.as_slice()).collect();
        let (mut maps_read, mut bags_read, mut json_read) = (0, 0, 0);
        for i in 0..100 {
            let mut rng = ChaCha8Rng::seed_from_u64(i);
            let m = map_values(&map_views, &mut rng).expect("a corpus map re-encodes");
            maps_read += usize::from(Map::from_bytes(&m, Path::new("m")).is_ok());
            let b = rgbd_bag(&[], &mut rng).expect("a bag is written");
            bags_read += usize::from(o3dsim_kit::bag::BagReader::from_bytes("b", b).and_then(|r| r.info()).is_ok());
            if let Some(j) = json_program(&program_views, &mut rng) {
                let text = String::from_utf8_lossy(&j);
                let body = text.trim().trim_start_matches("```json").trim_matches('`').trim();
                json_read += usize::from(serde_json::from_str::<Value>(body).is_ok());
            }
        }
        // Every map re-encodes with a good checksum: the reader may refuse it only for its
        // values (colour/point count), never for the framing.
        assert!(maps_read >= 90, "{maps_read} of 100 structured maps read");
        assert_eq!(bags_read, 100, "structured bags must be well-formed MCAP");
        assert!(json_read >= 90, "{json_read} structured programs are JSON");
    }
}
