//! Hostile and broken input to the CLI (issue 13): outputs that are inputs, devices, FIFOs or
//! symlinks are refused and left as they were; bags without RGB-D or without a usable frame fail
//! with the reason instead of an empty map; an interrupted import leaves no temporary file.

mod common;

use common::*;
use o3dsim_kit::bag::BagWriter;
use o3dsim_msgs::StringMsg;
use std::os::unix::fs::FileTypeExt;
use std::path::Path;
use std::time::{Duration, Instant};

/// A Redwood folder of the first `frames` livingroom1 frames with its trajectory.
fn livingroom_folder(dst: &Path, frames: usize, zero_depth: bool) {
    let src = shared_data("livingroom1");
    std::fs::create_dir_all(dst.join("image")).unwrap();
    std::fs::create_dir_all(dst.join("depth")).unwrap();
    for i in 0..frames {
        std::fs::copy(src.join(format!("image/{i:05}.jpg")), dst.join(format!("image/{i:05}.jpg"))).unwrap();
        let depth = dst.join(format!("depth/{i:05}.png"));
        if zero_depth {
            image::ImageBuffer::<image::Luma<u16>, Vec<u16>>::new(640, 480).save(&depth).unwrap();
        } else {
            std::fs::copy(src.join(format!("depth/{i:05}.png")), depth).unwrap();
        }
    }
    std::fs::copy(src.join("camera_primesense.json"), dst.join("camera_primesense.json")).unwrap();
    std::fs::copy(src.join("trajectory_open3d_estimate_rel_frame0.log"), dst.join("traj.log")).unwrap();
}

fn leftovers(dir: &Path) -> Vec<String> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains(".part") || n.contains(".tmp"))
        .collect()
}

#[test]
fn outputs_never_replace_inputs_devices_fifos_or_symlinks() {
    let dir = tempfile::tempdir().unwrap();
    let folder = dir.path().join("lr");
    livingroom_folder(&folder, 3, false);
    let bag = dir.path().join("lr.mcap");
    o3dsim_ok(&["bag", "import", folder.to_str().unwrap(), "-o", bag.to_str().unwrap()]);
    let before = std::fs::read(&bag).unwrap();

    // `map build X -o X` would replace the bag it reads.
    let err = o3dsim_err(&["map", "build", bag.to_str().unwrap(), "-o", bag.to_str().unwrap()]);
    assert!(err.contains("is also an input"), "{err}");
    let same_via_dot = dir.path().join(".").join("lr.mcap");
    let err = o3dsim_err(&["map", "build", bag.to_str().unwrap(), "-o", same_via_dot.to_str().unwrap()]);
    assert!(err.contains("is also an input"), "{err}");
    assert_eq!(std::fs::read(&bag).unwrap(), before, "the input bag is unchanged");

    // A device, a FIFO, a symlink and a read-only file's symlink as outputs.
    let victim = dir.path().join("victim.txt");
    std::fs::write(&victim, "keep").unwrap();
    std::fs::set_permissions(&victim, std::os::unix::fs::PermissionsExt::from_mode(0o444)).unwrap();
    let link = dir.path().join("link.mcap");
    std::os::unix::fs::symlink(&victim, &link).unwrap();
    let fifo = dir.path().join("fifo.mcap");
    assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
    for target in [Path::new("/dev/full"), link.as_path(), fifo.as_path()] {
        let err = o3dsim_err(&["bag", "import", folder.to_str().unwrap(), "-o", target.to_str().unwrap()]);
        assert!(err.contains("not a regular file"), "{}: {err}", target.display());
    }
    assert!(std::fs::metadata("/dev/full").unwrap().file_type().is_char_device(), "/dev/full is still a device");
    assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
    assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep");
    assert!(leftovers(dir.path()).is_empty(), "{:?}", leftovers(dir.path()));
}

#[test]
fn bags_without_rgbd_or_without_a_usable_frame_fail_with_the_reason() {
    let dir = tempfile::tempdir().unwrap();
    // A recording of /chatter only.
    let chatter = dir.path().join("chatter.mcap");
    let mut w = BagWriter::create(&chatter).unwrap();
    for i in 0..5u64 {
        w.write("/chatter", i * 1_000_000, &StringMsg { data: format!("hello {i}") }).unwrap();
    }
    w.finish().unwrap();
    let out = dir.path().join("m.o3dsim");
    let err = o3dsim_err(&["map", "build", chatter.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(err.contains("no colour and no depth images") && err.contains("/depth_to_rgb/image_raw"), "{err}");
    assert!(err.contains("the bag has: /chatter"), "{err}");
    assert!(!out.exists());

    // Real colour with all-zero depth: every frame is dropped, and the error says why.
    let folder = dir.path().join("zero");
    livingroom_folder(&folder, 3, true);
    let bag = dir.path().join("zero.mcap");
    o3dsim_ok(&["bag", "import", folder.to_str().unwrap(), "-o", bag.to_str().unwrap()]);
    let err = o3dsim_err(&["map", "build", bag.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(err.contains("no usable frame") && err.contains("depth with no valid pixel"), "{err}");
    assert!(!out.exists());
}

#[test]
fn an_interrupted_import_leaves_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("lr.mcap");
    let src = shared_data("livingroom1");
    let mut child = std::process::Command::new(env!("CARGO_BIN_EXE_o3dsim"))
        .args(["bag", "import", src.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .current_dir(repo_root())
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait until the temporary bag exists, then SIGTERM the import mid-way.
    let end = Instant::now() + Duration::from_secs(60);
    while leftovers(dir.path()).is_empty() && Instant::now() < end {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!leftovers(dir.path()).is_empty(), "the import never started writing");
    let pid = child.id().to_string();
    assert!(std::process::Command::new("kill").args(["-TERM", &pid]).status().unwrap().success());
    let status = child.wait().unwrap();
    assert!(!status.success(), "an interrupted import must not exit 0");
    assert!(leftovers(dir.path()).is_empty(), "temporary files left: {:?}", leftovers(dir.path()));
    assert!(!out.exists(), "no partial bag");
}
