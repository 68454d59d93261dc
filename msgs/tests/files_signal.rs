//! The signal-handler path of `o3dsim_msgs::files`: alone in its own test binary, since
//! `remove_temp_files` removes every pending temporary file of the process.

use o3dsim_msgs::files::{remove_temp_files, AtomicFile};

#[test]
fn signal_cleanup_removes_pending_temp_files_and_commit_still_fails_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let target = dir.path().join("bag.mcap");
    let a = AtomicFile::create(&target, &[], ".o3dsim-bag-", ".part").unwrap();
    let b = AtomicFile::create(&dir.path().join("map.o3dsim"), &[], ".o3dsim-", ".tmp").unwrap();
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
    assert_eq!(remove_temp_files(), 2, "both pending temp files removed");
    assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 0);
    assert_eq!(remove_temp_files(), 0, "nothing left to remove");
    assert!(a.commit(0o644).is_err(), "a removed temp file cannot be committed");
    drop(b);
    assert!(!target.exists());
    // A committed file is not touched by a later cleanup.
    o3dsim_msgs::files::write_atomic(&target, &[], b"done").unwrap();
    assert_eq!(remove_temp_files(), 0);
    assert_eq!(std::fs::read(&target).unwrap(), b"done");
}
