//! The fuzz targets: each takes one input, drives a parser through the public API the nodes
//! and the CLI use, and checks what it accepted (lengths that must agree, re-encoding that must
//! decode again, both command backends agreeing). A panic, inside the parser or in one of these
//! checks (messages starting with `invariant:`), is a crash.

use std::path::{Path, PathBuf};

use o3dsim_kit::bag::BagReader;
use o3dsim_msgs::map::{Map, FORMAT_MAJOR, MAGIC, PRELUDE_LEN};
use o3dsim_msgs::srv::{LoadMapRequest, LoadMapResponse, QueryRequest, QueryResponse, SaveMapRequest, SaveMapResponse};
use o3dsim_msgs::{
    CameraInfo, CommandStatus, CompressedImage, Header, Image, LabelTable, NavigateToPoseFeedback,
    NavigateToPoseResult, NavigateToPoseResultHumble, PoseStamped, RgbdFrame, StringMsg, TFMessage,
};

use crate::corpus::{self, CorpusError, RawImageInput, Seed};

/// Files a target needs (launch files are read from a path): a private folder, on tmpfs
/// (`/dev/shm`) where there is one, removed when dropped.
pub struct Scratch {
    dir: tempfile::TempDir,
}

impl Scratch {
    /// A new scratch folder.
    pub fn new() -> std::io::Result<Self> {
        let shm = Path::new("/dev/shm");
        let base = if shm.is_dir() { shm.to_path_buf() } else { std::env::temp_dir() };
        Ok(Self { dir: tempfile::Builder::new().prefix("o3dsim-fuzz-").tempdir_in(base)? })
    }

    /// A path inside the folder.
    pub fn path(&self, name: &str) -> PathBuf {
        self.dir.path().join(name)
    }
}

/// One fuzz target.
pub struct Target {
    /// Name on the command line (`--target mcap`).
    pub name: &'static str,
    /// What it drives, one line.
    pub about: &'static str,
    /// Builds the seed corpus.
    pub seeds: fn() -> Result<Vec<Seed>, CorpusError>,
    /// Format tokens for the dictionary mutations.
    pub dictionary: &'static [&'static [u8]],
    /// Applied to half of the mutated inputs: repairs what would stop every mutation at the
    /// door (the map file's length and checksum, the bag's CRCs), as an attacker would, so that
    /// half reaches the code behind the checks.
    pub fixup: Option<fn(&mut Vec<u8>)>,
    /// Structure-aware mutator ([`crate::structured`]) drawn for half of the mutated inputs:
    /// well-formed inputs with hostile values. `None` when it gives nothing for this draw.
    pub structured: Option<fn(&[&[u8]], &mut rand_chacha::ChaCha8Rng) -> Option<Vec<u8>>>,
    /// Inputs are cut to this many bytes.
    pub max_len: usize,
    /// Runs one input; true when the input was accepted (parsed, decoded), false when refused.
    pub run: fn(&[u8], &Scratch) -> bool,
}

/// Every target, in the order `--target all` runs them.
pub const TARGETS: &[Target] = &[
    Target {
        name: "mcap",
        about: "BagReader::from_bytes, info, messages, and rgbd_ingest::collect_frames (map build's reader)",
        seeds: corpus::mcap_seeds,
        dictionary: MCAP_TOKENS,
        fixup: Some(zero_mcap_crcs),
        structured: Some(crate::structured::rgbd_bag),
        max_len: 1 << 16,
        run: run_mcap,
    },
    Target {
        name: "map",
        about: "Map::from_bytes, re-encoding, and map_server's ServedMap::build (occupancy grid, cloud, markers)",
        seeds: corpus::map_seeds,
        dictionary: MAP_TOKENS,
        fixup: Some(fix_map_prelude),
        structured: Some(crate::structured::map_values),
        max_len: 1 << 16,
        run: run_map,
    },
    Target {
        name: "cdr",
        about: "o3dsim_msgs::decode of every subscribed, served and received message type, re-encoded",
        seeds: corpus::cdr_seeds,
        dictionary: CDR_TOKENS,
        fixup: None,
        structured: None,
        max_len: 1 << 14,
        run: run_cdr,
    },
    Target {
        name: "image_compressed",
        about: "rgbd_ingest::decode::compressed_to_rgb8 as png and as jpeg",
        seeds: corpus::compressed_image_seeds,
        dictionary: IMAGE_TOKENS,
        fixup: None,
        structured: None,
        max_len: 1 << 14,
        run: run_compressed_image,
    },
    Target {
        name: "image_raw",
        about: "rgbd_ingest::decode::{color_to_rgb8, depth_to_m, instance_ids} on every encoding",
        seeds: raw_image_seeds,
        dictionary: &[],
        fixup: None,
        structured: None,
        max_len: 1 << 14,
        run: run_raw_image,
    },
    Target {
        name: "command",
        about: "llm_bridge RuleParser::parse and parse_reference_lenient_with_view; programs re-validated as JSON",
        seeds: command_seeds,
        dictionary: COMMAND_TOKENS,
        fixup: None,
        structured: None,
        max_len: 4096,
        run: run_command,
    },
    Target {
        name: "llm_program",
        about: "llm_bridge program_from_json and llm::program_from_reply (the LLM reply validator)",
        seeds: llm_program_seeds,
        dictionary: JSON_TOKENS,
        fixup: None,
        structured: Some(crate::structured::json_program),
        max_len: 8192,
        run: run_llm_program,
    },
    Target {
        name: "launch_yaml",
        about: "o3dsim_kit::launch::LaunchFile::parse/load, command_for and RestartPolicy::backoff",
        seeds: launch_seeds,
        dictionary: YAML_TOKENS,
        fixup: None,
        structured: None,
        max_len: 16384,
        run: run_launch,
    },
    Target {
        name: "params_yaml",
        about: "o3dsim_kit::params::Params::merge_yaml/nested/get and each node's typed parameters",
        seeds: params_seeds,
        dictionary: YAML_TOKENS,
        fixup: None,
        structured: None,
        max_len: 16384,
        run: run_params,
    },
];

/// The target called `name`.
pub fn find(name: &str) -> Option<&'static Target> {
    TARGETS.iter().find(|t| t.name == name)
}

fn raw_image_seeds() -> Result<Vec<Seed>, CorpusError> {
    Ok(corpus::raw_image_seeds())
}
fn command_seeds() -> Result<Vec<Seed>, CorpusError> {
    Ok(corpus::command_seeds())
}
fn llm_program_seeds() -> Result<Vec<Seed>, CorpusError> {
    Ok(corpus::llm_program_seeds())
}
fn launch_seeds() -> Result<Vec<Seed>, CorpusError> {
    Ok(corpus::launch_seeds())
}
fn params_seeds() -> Result<Vec<Seed>, CorpusError> {
    Ok(corpus::params_seeds())
}

// ---------------------------------------------------------------------------------------------
// Dictionaries.

const MCAP_TOKENS: &[&[u8]] = &[
    b"\x89MCAP0\r\n",
    b"ros2",
    b"ros2msg",
    b"cdr",
    b"zstd",
    b"lz4",
    b"sensor_msgs/msg/Image",
    b"tf2_msgs/msg/TFMessage",
    b"/rgb/image_raw",
    b"/depth_to_rgb/image_raw",
    b"/rgb/camera_info",
    b"/tf_static",
    // Opcodes followed by a record length: header, schema, channel, message, chunk, footer.
    b"\x01\x10\x00\x00\x00\x00\x00\x00\x00",
    b"\x03\x20\x00\x00\x00\x00\x00\x00\x00",
    b"\x04\x20\x00\x00\x00\x00\x00\x00\x00",
    b"\x05\x20\x00\x00\x00\x00\x00\x00\x00",
    b"\x06\xff\xff\xff\xff\xff\xff\xff\xff",
    b"\x02\x14\x00\x00\x00\x00\x00\x00\x00",
];

const MAP_TOKENS: &[&[u8]] = &[
    b"HEAD",
    b"INST",
    b"SCEN",
    b"\x89O3DSIM\n",
    b"NaN",
    b"1e39",
    b"-1e39",
    b"\"frame_id\"",
    b"null",
    b"{}",
    b"[]",
    b"\x00\x00\xc0\x7f",
    b"\x00\x00\x80\x7f",
    b"\xff\xff\x7f\x7f",
];

const CDR_TOKENS: &[&[u8]] = &[
    b"\x00\x01\x00\x00",
    b"\x00\x00\x00\x00",
    b"\x00\x02\x00\x00",
    b"\x00\x0a\x00\x00",
    b"rgb8\x00",
    b"16UC1\x00",
    b"32FC1\x00",
    b"map\x00",
    b"\x00\x00\xc0\x7f",
    b"\x00\x00\x00\x00\x00\x00\xf8\x7f",
    b"\xff\xff\xff\xff",
    b"\xc3\x28",
    b"\xed\xa0\x80",
];

const IMAGE_TOKENS: &[&[u8]] = &[
    b"\x89PNG\r\n\x1a\n",
    b"IHDR",
    b"IDAT",
    b"IEND",
    b"PLTE",
    b"tRNS",
    b"acTL",
    b"fcTL",
    b"\xff\xd8",
    b"\xff\xd9",
    b"\xff\xc0",
    b"\xff\xc2",
    b"\xff\xc4",
    b"\xff\xda",
    b"\xff\xdb",
    b"\xff\xdd",
    b"\xff\xe0",
    b"\x00\x00\xff\xff",
    b"\x7f\xff\xff\xff",
];

const COMMAND_TOKENS: &[&[u8]] = &[
    b" go to ",
    b" the ",
    b", then ",
    b" and then ",
    b" and ",
    b" face ",
    b" near ",
    b" between ",
    b" left ",
    b" right ",
    b" of ",
    b" from the left",
    b" second ",
    b" 21st ",
    b" 4294967296th ",
    b" closest to ",
    b" next to ",
    b" that is under ",
    b" with a lamp on top of it",
    b" it ",
    b"facing ",
    b" leftmost ",
    b"-",
    b"'",
    b"\x00",
    b"\t",
    b"\n",
    b"\xc3\xa9",
    b"\xe6\x97\xa5\xe6\x9c\xac",
    b"\xf0\x9f\x99\x82",
    b"\xe2\x80\xae",
];

const JSON_TOKENS: &[&[u8]] = &[
    b"{",
    b"}",
    b"[",
    b"]",
    b",",
    b":",
    b"\"op\"",
    b"\"go_to\"",
    b"\"go_between\"",
    b"\"face\"",
    b"\"target\"",
    b"\"description\"",
    b"\"relations\"",
    b"\"rel\"",
    b"\"anchor\"",
    b"\"between\"",
    b"\"ordinal\"",
    b"\"index\"",
    b"\"from\"",
    b"\"program\"",
    b"\"refusal\"",
    b"null",
    b"true",
    b"-1",
    b"1e999",
    b"4294967296",
    b"18446744073709551616",
    b"\"\\u0000\"",
    b"\"\\ud800\"",
    b"```json\n",
    b"```",
    b"[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[[",
    b"{\"a\":{\"a\":{\"a\":{\"a\":{\"a\":{",
    b"{\"description\":\"chair\",\"relations\":[{\"rel\":\"closest\",\"anchor\":",
];

const YAML_TOKENS: &[&[u8]] = &[
    b": ",
    b"\n  - ",
    b"\n    ",
    b"o3dsim_launch:\n",
    b"ros__parameters:\n",
    b"/**:\n",
    b"nodes:",
    b"restart:",
    b"name: ",
    b"executable: ",
    b"params_file: ",
    b"parameters: ",
    b"remappings: ",
    b"args: ",
    b"respawn: ",
    b"max_restarts: ",
    b"initial_backoff_s: ",
    b"max_backoff_s: ",
    b"stop_timeout_s: ",
    b"stable_after_s: ",
    b"_path: ",
    b"limits:",
    b".inf",
    b"-.inf",
    b".nan",
    b"-1",
    b"1e400",
    b"18446744073709551616",
    b"~",
    b"null",
    b"&a ",
    b"*a",
    b"<<: *a",
    b"!!binary ",
    b"!!str ",
    b"---\n",
    b"...\n",
    b"\t",
    b"'",
    b"\"",
    b"{",
    b"[",
    b"? ",
    b"|\n",
    b"# ",
    b"\x00",
];

// ---------------------------------------------------------------------------------------------
// mcap.

fn check_frame(f: &o3dsim_msgs::frame::PosedFrame) {
    let px = f.intrinsics.width as usize * f.intrinsics.height as usize;
    assert_eq!(f.color_rgb8.len(), px * 3, "invariant: frame colour is not width * height * 3 bytes");
    assert_eq!(f.depth_m.len(), px, "invariant: frame depth is not width * height values");
    if let Some(ids) = &f.instance_ids {
        assert_eq!(ids.len(), px, "invariant: frame instance ids are not width * height values");
    }
    let t = f.world_from_camera.translation.vector;
    let q = f.world_from_camera.rotation.coords;
    assert!(
        t.iter().chain(q.iter()).all(|v| v.is_finite()),
        "invariant: frame pose is not finite: {:?}",
        f.world_from_camera
    );
}

fn run_mcap(data: &[u8], _: &Scratch) -> bool {
    let Ok(bag) = BagReader::from_bytes("fuzz.mcap", data.to_vec()) else {
        return false;
    };
    let info = bag.info();
    let mut messages = 0u64;
    let mut broken = false;
    for m in bag.messages() {
        match m {
            Ok(m) => {
                messages += 1;
                decode_by_type_name(&m.type_name, &m.data);
            }
            Err(e) => {
                let _ = e.to_string();
                broken = true;
                break;
            }
        }
    }
    if let Ok(info) = &info {
        assert!(!broken, "invariant: info() succeeded but messages() fails");
        assert_eq!(info.message_count, messages, "invariant: info() and messages() disagree on the count");
    }
    let frames = rgbd_ingest::collect_frames(&bag, &rgbd_ingest::SyncConfig::default());
    if let Ok((frames, _)) = &frames {
        frames.iter().for_each(check_frame);
    }
    info.is_ok() && frames.is_ok()
}

/// Sets every MCAP CRC a top-level walk finds (chunk `uncompressed_crc`, data end, footer
/// summary CRC) to 0, "not computed" in the MCAP spec: what an attacker does to a bag after
/// editing it, so that mutations reach the records rather than stop at a CRC mismatch.
#[allow(clippy::ptr_arg)] // the fixup signature lets a fixup resize its input
fn zero_mcap_crcs(data: &mut Vec<u8>) {
    use mcap::records::op;
    let le_u64 = |d: &[u8], at: usize| d.get(at..at + 8).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes);
    let mut at = mcap::MAGIC.len();
    while let Some(len) = le_u64(data, at + 1) {
        let body = at + 9;
        let Some(end) = usize::try_from(len).ok().and_then(|l| body.checked_add(l)).filter(|&e| e <= data.len()) else {
            return;
        };
        let crc_at = match data[at] {
            op::CHUNK => Some(body + 24),  // start, end, uncompressed size, then uncompressed crc
            op::DATA_END => Some(body),    // data section crc
            op::FOOTER => Some(body + 16), // summary start, summary offset start, then summary crc
            _ => None,
        };
        if let Some(c) = crc_at.filter(|c| c + 4 <= end) {
            data[c..c + 4].fill(0);
        }
        at = end;
    }
}

fn decode_by_type_name(type_name: &str, data: &[u8]) {
    use o3dsim_msgs::RosMessage;
    macro_rules! by_name {
        ($($t:ty),*) => {
            $(if type_name == <$t>::TYPE_NAME { let _ = cdr_round_trip::<$t>(data); return; })*
        };
    }
    by_name!(Image, CompressedImage, CameraInfo, TFMessage, StringMsg, LabelTable, CommandStatus, PoseStamped);
}

// ---------------------------------------------------------------------------------------------
// map.

#[allow(clippy::ptr_arg)] // the fixup signature lets a fixup resize its input
fn fix_map_prelude(data: &mut Vec<u8>) {
    if data.len() < PRELUDE_LEN {
        return;
    }
    data[..MAGIC.len()].copy_from_slice(&MAGIC);
    data[8..10].copy_from_slice(&FORMAT_MAJOR.to_le_bytes());
    let body_len = (data.len() - PRELUDE_LEN) as u64;
    data[16..24].copy_from_slice(&body_len.to_le_bytes());
    let crc = crc32fast::hash(&data[PRELUDE_LEN..]);
    data[24..28].copy_from_slice(&crc.to_le_bytes());
}

fn run_map(data: &[u8], _: &Scratch) -> bool {
    let path = Path::new("fuzz.o3dsim");
    let map = match Map::from_bytes(data, path) {
        Ok(map) => map,
        Err(e) => {
            let _ = e.to_string();
            return false;
        }
    };
    let bytes = map.to_bytes(path).unwrap_or_else(|e| panic!("invariant: a map that was read does not encode: {e}"));
    let again =
        Map::from_bytes(&bytes, path).unwrap_or_else(|e| panic!("invariant: a re-encoded map does not read: {e}"));
    let bytes_again = again.to_bytes(path).unwrap_or_else(|e| panic!("invariant: re-read map does not encode: {e}"));
    assert!(bytes == bytes_again, "invariant: map encoding is not stable across a round trip");
    let _ = map.embedding_spaces();
    let _ = map.rank_by_embedding("clip", &[0.5, 0.5, 0.5, 0.5]);
    for pose in &map.trajectory {
        let _ = (pose.xy_m(), pose.heading_yaw_rad());
    }
    // What map_server does with a map it loaded: grid (the same Grid::from_points as
    // goal_planner's and llm_bridge's Grid::from_map), cloud, markers, instances.
    let params = map_server::MapServerParams::default();
    let served = map_server::ServedMap::build(path.to_path_buf(), map, data.to_vec(), 1, &params, 0);
    if let Some(grid) = &served.messages.grid {
        let cells = grid.info.width as usize * grid.info.height as usize;
        assert_eq!(grid.data.len(), cells, "invariant: occupancy grid data is not width * height cells");
    }
    true
}

// ---------------------------------------------------------------------------------------------
// cdr.

fn cdr_round_trip<T: serde::Serialize + serde::de::DeserializeOwned>(data: &[u8]) -> bool {
    let Ok(value) = o3dsim_msgs::decode::<T>(data) else {
        return false;
    };
    let name = std::any::type_name::<T>();
    let bytes =
        o3dsim_msgs::encode(&value).unwrap_or_else(|e| panic!("invariant: a decoded {name} does not encode: {e}"));
    let back: T =
        o3dsim_msgs::decode(&bytes).unwrap_or_else(|e| panic!("invariant: a re-encoded {name} does not decode: {e}"));
    let bytes_again =
        o3dsim_msgs::encode(&back).unwrap_or_else(|e| panic!("invariant: {name} does not re-encode: {e}"));
    assert!(bytes == bytes_again, "invariant: {name} encoding is not stable across a round trip");
    true
}

fn run_cdr(data: &[u8], _: &Scratch) -> bool {
    let decoded = [
        // rgbd_ingest
        cdr_round_trip::<Image>(data),
        cdr_round_trip::<CompressedImage>(data),
        cdr_round_trip::<CameraInfo>(data),
        cdr_round_trip::<TFMessage>(data),
        // clip_query, goal_planner, llm_bridge, map_builder (~/save)
        cdr_round_trip::<StringMsg>(data),
        // map_builder
        cdr_round_trip::<LabelTable>(data),
        cdr_round_trip::<SaveMapRequest>(data),
        // map_server, clip_query services
        cdr_round_trip::<LoadMapRequest>(data),
        cdr_round_trip::<QueryRequest>(data),
        // clients: o3dsim CLI, Nav2 action client
        cdr_round_trip::<CommandStatus>(data),
        cdr_round_trip::<PoseStamped>(data),
        cdr_round_trip::<QueryResponse>(data),
        cdr_round_trip::<LoadMapResponse>(data),
        cdr_round_trip::<SaveMapResponse>(data),
        cdr_round_trip::<NavigateToPoseResult>(data),
        cdr_round_trip::<NavigateToPoseResultHumble>(data),
        cdr_round_trip::<NavigateToPoseFeedback>(data),
        cdr_round_trip::<RgbdFrame>(data),
    ];
    decoded.iter().any(|d| *d)
}

// ---------------------------------------------------------------------------------------------
// images.

fn run_compressed_image(data: &[u8], _: &Scratch) -> bool {
    let mut accepted = false;
    for format in ["png", "jpeg"] {
        let img = CompressedImage { header: Header::default(), format: format.into(), data: data.to_vec() };
        if let Ok(rgb) = rgbd_ingest::decode::compressed_to_rgb8(&img, None) {
            let px = rgb.width as usize * rgb.height as usize;
            assert_eq!(rgb.data.len(), px * 3, "invariant: decoded {format} is not width * height * 3 bytes");
            // What the node does once camera_info gave the frame size: the same pixels.
            match rgbd_ingest::decode::compressed_to_rgb8(&img, Some((rgb.width, rgb.height))) {
                Ok(again) => assert!(again == rgb, "invariant: {format} decodes differently with its size expected"),
                Err(e) => panic!("invariant: {format} refused at its own size {}x{}: {e}", rgb.width, rgb.height),
            }
            accepted = true;
        }
    }
    accepted
}

fn run_raw_image(data: &[u8], _: &Scratch) -> bool {
    let Some(input) = RawImageInput::from_bytes(data) else {
        return false;
    };
    let img = input.to_image();
    let expected = input.expected();
    let px = img.width as usize * img.height as usize;
    let mut accepted = false;
    let size_ok = |what: &str| {
        if let Some((w, h)) = expected {
            assert_eq!(
                (w, h),
                (img.width, img.height),
                "invariant: {what} accepted an image that is not the expected size"
            );
        }
    };
    if let Ok(rgb) = rgbd_ingest::decode::color_to_rgb8(&img, expected) {
        size_ok("color_to_rgb8");
        assert_eq!((rgb.width, rgb.height), (img.width, img.height), "invariant: colour size changed");
        assert_eq!(rgb.data.len(), px * 3, "invariant: colour is not width * height * 3 bytes");
        accepted = true;
    }
    if let Ok(depth) = rgbd_ingest::decode::depth_to_m(&img, expected) {
        size_ok("depth_to_m");
        assert_eq!(depth.len(), px, "invariant: depth is not width * height values");
        assert!(
            depth.iter().all(|d| d.is_finite() && *d >= 0.0),
            "invariant: depth_to_m returned a negative or non-finite depth"
        );
        accepted = true;
    }
    if let Ok(ids) = rgbd_ingest::decode::instance_ids(&img, expected) {
        size_ok("instance_ids");
        assert_eq!(ids.len(), px, "invariant: instance ids are not width * height values");
        accepted = true;
    }
    accepted
}

// ---------------------------------------------------------------------------------------------
// commands and LLM programs.

fn check_program(program: &llm_bridge::program::Program, limits: &llm_bridge::program::ProgramLimits, who: &str) {
    if let Err(e) = llm_bridge::program::validate(program, limits) {
        panic!("invariant: {who} returned a program that does not validate: {e}");
    }
    let json =
        serde_json::to_string(program).unwrap_or_else(|e| panic!("invariant: {who} program does not serialise: {e}"));
    match llm_bridge::program::program_from_json(&json, limits) {
        Ok(back) => assert!(back == *program, "invariant: {who} program changes through its JSON form: {json}"),
        Err(e) => panic!("invariant: the JSON validator refuses a {who} program ({e}): {json}"),
    }
}

fn run_command(data: &[u8], _: &Scratch) -> bool {
    let text = String::from_utf8_lossy(data);
    let parser = llm_bridge::RuleParser::default();
    let accepted = match parser.parse(&text) {
        Ok(program) => {
            check_program(&program, &parser.limits, "the rule parser");
            true
        }
        Err(e) => {
            let _ = e.to_string();
            false
        }
    };
    let lenient = parser.parse_reference_lenient_with_view(&text);
    if let Ok((reference, _view)) = &lenient {
        let step = llm_bridge::program::Step::GoTo { target: reference.clone() };
        check_program(&vec![step], &parser.limits, "the lenient reference parser");
    }
    accepted || lenient.is_ok()
}

fn run_llm_program(data: &[u8], _: &Scratch) -> bool {
    let text = String::from_utf8_lossy(data);
    let limits = llm_bridge::program::ProgramLimits::default();
    let from_json = llm_bridge::program::program_from_json(&text, &limits);
    if let Ok(p) = &from_json {
        check_program(p, &limits, "program_from_json");
    }
    let from_reply = llm_bridge::llm::program_from_reply(&text, &limits);
    match &from_reply {
        Ok(p) => check_program(p, &limits, "program_from_reply"),
        Err(e) => {
            let _ = e.to_string();
        }
    }
    from_json.is_ok() || from_reply.is_ok()
}

// ---------------------------------------------------------------------------------------------
// YAML.

fn run_launch(data: &[u8], scratch: &Scratch) -> bool {
    use o3dsim_kit::launch::LaunchFile;
    let text = String::from_utf8_lossy(data);
    let path = scratch.path("launch.yaml");
    // The text as given (what `o3dsim launch` parses after reading), and one input in eight
    // through the file reader too (size cap, UTF-8 check).
    let parsed = LaunchFile::parse(&text, &path);
    if data.len().is_multiple_of(8) {
        if let Err(e) = std::fs::write(&path, data) {
            panic!("scratch file {}: {e}", path.display());
        }
        let loaded = LaunchFile::load(&path);
        if let (Ok(a), Ok(b)) = (&parsed, &loaded) {
            assert!(a == b, "invariant: load and parse of the same UTF-8 text differ");
        }
    }
    let lf = match parsed {
        Ok(lf) => lf,
        Err(e) => {
            let _ = e.to_string();
            return false;
        }
    };
    if let Err(e) = lf.restart.validate() {
        panic!("invariant: a parsed launch file has an invalid restart policy: {e}");
    }
    for node in &lf.nodes {
        let cmd = o3dsim_kit::launch::command_for(node, Path::new("/nonexistent/o3dsim-node"));
        let _ = cmd.get_args().count();
    }
    for n in [0, 1, 2, 3, 10, 30, 31, 32, 1000, u32::MAX] {
        let _ = lf.restart.backoff(n);
    }
    true
}

/// Node names the params target merges each input for (the nodes with a params file).
const PARAM_NODES: &[&str] = &[
    "llm_bridge",
    "goal_planner",
    "map_builder",
    map_server::NODE_NAME,
    "clip_query",
    "rgbd_ingest",
    "perception",
    "synth",
];

fn run_params(data: &[u8], _: &Scratch) -> bool {
    let text = String::from_utf8_lossy(data);
    let mut accepted = true;
    for node in PARAM_NODES {
        let mut params = o3dsim_kit::params::Params::default();
        if let Err(e) = params.merge_yaml(&text, "/", node) {
            let _ = e.to_string();
            accepted = false;
            continue;
        }
        for (name, _) in params.iter() {
            let _ = params.get::<f64>(name, 0.0);
            let _ = params.get::<i64>(name, 0);
            let _ = params.get::<bool>(name, false);
            let _ = params.get::<String>(name, String::new());
            let _ = params.get::<Vec<f64>>(name, Vec::new());
        }
        let nested = params.nested();
        match *node {
            "llm_bridge" => {
                if let Ok(p) = llm_bridge::BridgeParams::from_ros_parameters(nested) {
                    let _ = p.backend();
                    let _ = p.resolver();
                }
            }
            "goal_planner" => {
                if let Ok(p) = serde_norway::from_value::<goal_planner::GoalPlannerNodeParams>(nested) {
                    let _ = p.grid.validate();
                    let _ = p.planner.validate();
                }
            }
            "map_builder" => {
                let _ = map_builder::FusionParams::from_block(nested, "fuzz");
            }
            map_server::NODE_NAME => {
                let _ = serde_norway::from_value::<map_server::MapServerParams>(nested);
            }
            "clip_query" => {
                let _ = serde_norway::from_value::<clip_query::ClipQueryNodeParams>(nested);
            }
            _ => {}
        }
    }
    let _ = goal_planner::GoalPlannerNodeParams::from_ros_yaml(&text, "goal_planner");
    let _ = map_server::MapServerParams::from_ros_yaml(&text, map_server::NODE_NAME);
    let _ = map_builder::FusionParams::from_ros_yaml(&text, "fuzz");
    let _ = perception::PerceptionParams::from_yaml_str(&text, Path::new("/nonexistent"));
    accepted
}
