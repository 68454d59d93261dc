//! Safe file access for everything o3dsim writes or reads on someone else's behalf.
//!
//! - [`AtomicFile`] / [`write_atomic`]: a temporary file beside the target, renamed over it only on
//!   success; the target must be absent or a regular file (never a symlink, device, FIFO or
//!   directory) and must not be one of the command's inputs.
//! - [`read_regular`]: reads only regular files, never blocks on a FIFO, never reads past a cap.
//! - [`MapsDir`]: the one folder that DDS save/load requests may name files in; replies built from
//!   its errors name only what the requester sent, never the layout around it.
//! - [`remove_temp_files`]: removes the temporary files of unfinished atomic writes, for signal
//!   handlers (an interrupted import leaves no `.part` files behind).

use std::fs::{File, Metadata, OpenOptions};
use std::io::{Read, Write};
use std::os::unix::fs::{FileTypeExt, MetadataExt, OpenOptionsExt, PermissionsExt};
use std::path::{Component, Path, PathBuf};
use std::sync::Mutex;

/// Why a file was refused or could not be read or written.
#[derive(Debug, thiserror::Error)]
pub enum FileError {
    /// The path exists but is not a regular file.
    #[error("{path}: is {kind}, not a regular file; refusing to replace or read it")]
    NotRegular {
        /// The path.
        path: PathBuf,
        /// What it is ("a symlink", "a device", ...).
        kind: &'static str,
    },
    /// The output is one of the command's inputs.
    #[error("{path}: is also an input ({input}); refusing to overwrite an input")]
    SameAsInput {
        /// The output path.
        path: PathBuf,
        /// The input it names.
        input: PathBuf,
    },
    /// The file is larger than the reader accepts.
    #[error("{path}: {size_bytes} bytes, more than the limit of {max_bytes} bytes")]
    TooLarge {
        /// The path.
        path: PathBuf,
        /// Its size.
        size_bytes: u64,
        /// The cap.
        max_bytes: u64,
    },
    /// A name given to [`MapsDir::resolve`] was refused; the message is safe to send back.
    #[error("refused '{name}': {reason}")]
    Refused {
        /// The name as the requester sent it.
        name: String,
        /// Why, without paths outside what the requester named.
        reason: &'static str,
    },
    /// The OS said no.
    #[error("{path}: {source}")]
    Io {
        /// The path.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
}

impl FileError {
    /// A one-line reason for a reply to a remote requester: the requested `name`, the kind of
    /// failure, and no absolute path, temporary-file name or file content.
    pub fn reply_reason(&self, name: &str) -> String {
        match self {
            FileError::NotRegular { kind, .. } => format!("'{name}' is {kind}, not a regular file"),
            FileError::SameAsInput { .. } => format!("'{name}' is an input of this node"),
            FileError::TooLarge { max_bytes, .. } => format!("'{name}' is larger than {max_bytes} bytes"),
            FileError::Refused { reason, .. } => format!("refused '{name}': {reason}"),
            FileError::Io { source, .. } => format!("'{name}': {}", io_kind(source)),
        }
    }
}

/// The OS error as a short phrase without paths (`NotFound` → "no such file").
fn io_kind(e: &std::io::Error) -> &'static str {
    use std::io::ErrorKind as K;
    match e.kind() {
        K::NotFound => "no such file",
        K::PermissionDenied => "permission denied",
        K::AlreadyExists => "already exists",
        K::StorageFull => "no space left on the device",
        K::ReadOnlyFilesystem => "read-only file system",
        K::WouldBlock => "would block",
        K::IsADirectory => "is a directory",
        K::NotADirectory => "a parent is not a directory",
        K::InvalidData | K::UnexpectedEof => "unreadable data",
        _ => "input/output error",
    }
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> FileError + '_ {
    move |source| FileError::Io { path: path.to_path_buf(), source }
}

/// What a non-regular file is, for messages.
fn kind_of(meta: &Metadata) -> &'static str {
    let t = meta.file_type();
    if t.is_symlink() {
        "a symlink"
    } else if t.is_dir() {
        "a directory"
    } else if t.is_block_device() || t.is_char_device() {
        "a device"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// Checks that `path` may be replaced by a new file: it is absent, or a regular file that is not
/// a symlink, and it is not the same file as any of `inputs` (same device and inode, so
/// `./a.mcap` and `a.mcap` are caught too).
pub fn check_output(path: &Path, inputs: &[&Path]) -> Result<(), FileError> {
    let meta = match std::fs::symlink_metadata(path) {
        Ok(m) => m,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(()),
        Err(e) => return Err(io_err(path)(e)),
    };
    if !meta.file_type().is_file() {
        return Err(FileError::NotRegular { path: path.to_path_buf(), kind: kind_of(&meta) });
    }
    for input in inputs {
        if let Ok(m) = std::fs::metadata(input) {
            if m.dev() == meta.dev() && m.ino() == meta.ino() {
                return Err(FileError::SameAsInput { path: path.to_path_buf(), input: input.to_path_buf() });
            }
        }
    }
    Ok(())
}

/// Reads a whole regular file of at most `max_bytes`: opened without following a final symlink
/// and without blocking (a FIFO or device is refused, not waited on or read forever).
pub fn read_regular(path: &Path, max_bytes: u64) -> Result<Vec<u8>, FileError> {
    let file = open_regular(path)?;
    let size_bytes = file.metadata().map_err(io_err(path))?.len();
    if size_bytes > max_bytes {
        return Err(FileError::TooLarge { path: path.to_path_buf(), size_bytes, max_bytes });
    }
    let mut bytes = Vec::with_capacity(size_bytes as usize);
    file.take(max_bytes + 1).read_to_end(&mut bytes).map_err(io_err(path))?;
    if bytes.len() as u64 > max_bytes {
        return Err(FileError::TooLarge { path: path.to_path_buf(), size_bytes: bytes.len() as u64, max_bytes });
    }
    Ok(bytes)
}

/// Opens a regular file for reading, refusing symlinks, FIFOs, devices and directories without
/// blocking on any of them.
pub fn open_regular(path: &Path) -> Result<File, FileError> {
    let file =
        OpenOptions::new().read(true).custom_flags(libc::O_NONBLOCK | libc::O_NOFOLLOW).open(path).map_err(|e| {
            match std::fs::symlink_metadata(path) {
                Ok(m) if !m.file_type().is_file() => {
                    FileError::NotRegular { path: path.to_path_buf(), kind: kind_of(&m) }
                }
                _ => io_err(path)(e),
            }
        })?;
    let meta = file.metadata().map_err(io_err(path))?;
    if !meta.file_type().is_file() {
        return Err(FileError::NotRegular { path: path.to_path_buf(), kind: kind_of(&meta) });
    }
    Ok(file)
}

/// Temporary files of atomic writes in progress, removed by [`remove_temp_files`] on a signal.
static TEMP_FILES: Mutex<Vec<PathBuf>> = Mutex::new(Vec::new());

fn register_temp(path: &Path) {
    if let Ok(mut v) = TEMP_FILES.lock() {
        v.push(path.to_path_buf());
    }
}

fn unregister_temp(path: &Path) {
    if let Ok(mut v) = TEMP_FILES.lock() {
        v.retain(|p| p != path);
    }
}

/// Removes the temporary files of every unfinished [`AtomicFile`]; for a SIGINT/SIGTERM handler
/// that then exits. Returns how many were removed.
pub fn remove_temp_files() -> usize {
    let paths = match TEMP_FILES.lock() {
        Ok(mut v) => std::mem::take(&mut *v),
        Err(_) => return 0,
    };
    paths.iter().filter(|p| std::fs::remove_file(p).is_ok()).count()
}

/// A file being written atomically: it appears at its target only on [`commit`](Self::commit);
/// dropped uncommitted, or interrupted by a signal whose handler calls [`remove_temp_files`],
/// it leaves nothing behind.
pub struct AtomicFile {
    target: PathBuf,
    tmp: Option<tempfile::NamedTempFile>,
}

impl AtomicFile {
    /// Starts a file that will replace `target`; refused when `target` exists and is not a
    /// regular file, or is one of `inputs`. `prefix`/`suffix` name the hidden temporary file.
    pub fn create(target: &Path, inputs: &[&Path], prefix: &str, suffix: &str) -> Result<Self, FileError> {
        check_output(target, inputs)?;
        let dir = match target.parent() {
            Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
            _ => PathBuf::from("."),
        };
        let tmp = tempfile::Builder::new().prefix(prefix).suffix(suffix).tempfile_in(&dir).map_err(io_err(target))?;
        register_temp(tmp.path());
        Ok(Self { target: target.to_path_buf(), tmp: Some(tmp) })
    }

    /// The file being written.
    pub fn file(&self) -> Option<&File> {
        self.tmp.as_ref().map(|t| t.as_file())
    }

    /// A second handle on the temporary file (for writers that take ownership of a `File`).
    pub fn reopen(&self) -> Result<File, FileError> {
        match &self.tmp {
            Some(t) => t.reopen().map_err(io_err(&self.target)),
            None => Err(io_err(&self.target)(std::io::Error::other("already committed"))),
        }
    }

    /// The target path.
    pub fn target(&self) -> &Path {
        &self.target
    }

    /// Syncs the data, sets `mode` (0644 for shared data), checks the target is still absent or
    /// a regular file, renames it into place and syncs the folder.
    pub fn commit(mut self, mode: u32) -> Result<PathBuf, FileError> {
        let Some(tmp) = self.tmp.take() else {
            return Ok(self.target.clone());
        };
        let path = tmp.path().to_path_buf();
        let result = (|| {
            tmp.as_file().sync_all().map_err(io_err(&self.target))?;
            std::fs::set_permissions(tmp.path(), std::fs::Permissions::from_mode(mode))
                .map_err(io_err(&self.target))?;
            check_output(&self.target, &[])?;
            tmp.persist(&self.target).map_err(|e| io_err(&self.target)(e.error))?;
            Ok(())
        })();
        unregister_temp(&path);
        result?;
        let dir = self.target.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        // Make the rename durable; directories cannot be synced on every platform, so best effort.
        if let Ok(d) = File::open(dir) {
            let _ = d.sync_all();
        }
        Ok(self.target.clone())
    }
}

impl Drop for AtomicFile {
    fn drop(&mut self) {
        if let Some(tmp) = self.tmp.take() {
            unregister_temp(tmp.path());
            // NamedTempFile's own drop removes the file.
        }
    }
}

/// Writes `bytes` to `path` atomically with mode 0644 under the rules of [`AtomicFile`].
pub fn write_atomic(path: &Path, inputs: &[&Path], bytes: &[u8]) -> Result<(), FileError> {
    let f = AtomicFile::create(path, inputs, ".o3dsim-", ".tmp")?;
    match f.file() {
        Some(mut file) => file.write_all(bytes).map_err(io_err(path))?,
        None => return Err(io_err(path)(std::io::Error::other("no temporary file"))),
    }
    f.commit(0o644).map(|_| ())
}

/// The folder that files named in DDS requests (save a map, load a map) must lie in.
#[derive(Debug, Clone)]
pub struct MapsDir {
    root: PathBuf,
}

impl MapsDir {
    /// Opens the maps folder; it must exist and be a directory.
    pub fn new(dir: &Path) -> Result<Self, FileError> {
        let dir = if dir.as_os_str().is_empty() { Path::new(".") } else { dir };
        let root = dir.canonicalize().map_err(io_err(dir))?;
        if !root.is_dir() {
            return Err(FileError::NotRegular { path: root, kind: "not a directory" });
        }
        Ok(Self { root })
    }

    /// The folder (canonical).
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The folder for a node: `maps_dir` when set, else the folder of its `map_path` (the current
    /// directory when that has none).
    pub fn for_node(maps_dir: &str, map_path: &Path) -> Result<Self, FileError> {
        if !maps_dir.is_empty() {
            return Self::new(Path::new(maps_dir));
        }
        Self::new(map_path.parent().unwrap_or(Path::new("")))
    }

    /// A name relative to the folder, for log lines and replies (the requester's view).
    pub fn display_name(&self, path: &Path) -> String {
        path.strip_prefix(&self.root).unwrap_or(path).display().to_string()
    }

    /// The path a requested `name` stands for, if it is allowed: a relative name without `..`
    /// (or an absolute path that lies inside the folder), whose parent folder resolves inside
    /// the maps folder and whose last component, if it exists, is a regular file (not a symlink).
    pub fn resolve(&self, name: &str) -> Result<PathBuf, FileError> {
        let refuse = |reason| FileError::Refused { name: name.to_string(), reason };
        if name.is_empty() {
            return Err(refuse("empty name"));
        }
        if name.contains('\0') || name.chars().any(char::is_control) {
            return Err(refuse("control characters in the name"));
        }
        let requested = Path::new(name);
        if requested.components().any(|c| matches!(c, Component::ParentDir)) {
            return Err(refuse("'..' is not allowed"));
        }
        let candidate = if requested.is_absolute() { requested.to_path_buf() } else { self.root.join(requested) };
        let (Some(parent), Some(file_name)) = (candidate.parent(), candidate.file_name()) else {
            return Err(refuse("not a file name"));
        };
        let parent = parent.canonicalize().map_err(|_| refuse("no such folder in the maps folder"))?;
        if !parent.starts_with(&self.root) {
            return Err(refuse("outside the maps folder"));
        }
        let path = parent.join(file_name);
        match std::fs::symlink_metadata(&path) {
            Ok(m) if !m.file_type().is_file() => Err(FileError::NotRegular { path, kind: kind_of(&m) }),
            _ => Ok(path),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outputs_that_are_not_regular_files_or_are_inputs_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let text = dir.path().join("a.txt");
        std::fs::write(&text, "keep").unwrap();
        let link = dir.path().join("link");
        std::os::unix::fs::symlink(&text, &link).unwrap();
        assert!(matches!(check_output(&link, &[]), Err(FileError::NotRegular { kind: "a symlink", .. })));
        assert!(matches!(
            check_output(Path::new("/dev/full"), &[]),
            Err(FileError::NotRegular { kind: "a device", .. })
        ));
        assert!(matches!(check_output(dir.path(), &[]), Err(FileError::NotRegular { kind: "a directory", .. })));
        let same = dir.path().join(".").join("a.txt");
        assert!(matches!(check_output(&same, &[&text]), Err(FileError::SameAsInput { .. })));
        assert!(check_output(&text, &[]).is_ok());
        assert!(write_atomic(&link, &[], b"new").is_err());
        // A FIFO stands in for a device here: a broken check must not replace /dev/full as root.
        let fifo = dir.path().join("fifo");
        assert!(std::process::Command::new("mkfifo").arg(&fifo).status().unwrap().success());
        assert!(matches!(write_atomic(&fifo, &[], b"new"), Err(FileError::NotRegular { kind: "a FIFO", .. })));
        assert!(std::fs::symlink_metadata(&fifo).unwrap().file_type().is_fifo());
        assert_eq!(std::fs::read_to_string(&text).unwrap(), "keep");
        assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink());
        assert!(std::fs::metadata("/dev/full").unwrap().file_type().is_char_device());
    }

    #[test]
    fn atomic_write_replaces_a_regular_file_and_leaves_no_temp_on_drop() {
        let dir = tempfile::tempdir().unwrap();
        let target = dir.path().join("m.bin");
        write_atomic(&target, &[], b"one").unwrap();
        write_atomic(&target, &[], b"two").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"two");
        let mode = std::fs::metadata(&target).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o644);
        let pending = AtomicFile::create(&target, &[], ".x-", ".part").unwrap();
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 2);
        drop(pending);
        let names: Vec<_> = std::fs::read_dir(dir.path()).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert_eq!(names, vec![std::ffi::OsString::from("m.bin")]);
        // remove_temp_files (the signal path) is tested alone in tests/files_signal.rs: it removes
        // every pending temp file of the process, which would race the other tests here.
    }

    #[test]
    fn bounded_reads_refuse_fifos_devices_symlinks_and_large_files() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("f");
        std::fs::write(&f, vec![7u8; 100]).unwrap();
        assert_eq!(read_regular(&f, 100).unwrap().len(), 100);
        assert!(matches!(read_regular(&f, 99), Err(FileError::TooLarge { .. })));
        assert!(matches!(read_regular(Path::new("/dev/zero"), 1 << 20), Err(FileError::NotRegular { .. })));
        let fifo = dir.path().join("fifo");
        let status = std::process::Command::new("mkfifo").arg(&fifo).status().unwrap();
        assert!(status.success());
        assert!(matches!(read_regular(&fifo, 1 << 20), Err(FileError::NotRegular { kind: "a FIFO", .. })));
        let link = dir.path().join("l");
        std::os::unix::fs::symlink(&f, &link).unwrap();
        assert!(matches!(read_regular(&link, 1 << 20), Err(FileError::NotRegular { kind: "a symlink", .. })));
    }

    #[test]
    fn maps_dir_confines_names() {
        let outer = tempfile::tempdir().unwrap();
        let maps = outer.path().join("maps");
        std::fs::create_dir_all(maps.join("sub")).unwrap();
        std::fs::write(outer.path().join("secret"), "x").unwrap();
        std::os::unix::fs::symlink(outer.path(), maps.join("up")).unwrap();
        std::os::unix::fs::symlink(outer.path().join("secret"), maps.join("s.o3dsim")).unwrap();
        let d = MapsDir::new(&maps).unwrap();
        let root = d.root().to_path_buf();
        assert_eq!(d.resolve("a.o3dsim").unwrap(), root.join("a.o3dsim"));
        assert_eq!(d.resolve("sub/b.o3dsim").unwrap(), root.join("sub/b.o3dsim"));
        assert_eq!(d.resolve(root.join("c.o3dsim").to_str().unwrap()).unwrap(), root.join("c.o3dsim"));
        for bad in ["", "../secret", "sub/../../secret", "/etc/passwd", "up/secret", "a\0b", "nope/x.o3dsim"] {
            let e = d.resolve(bad).unwrap_err();
            assert!(matches!(e, FileError::Refused { .. }), "{bad:?}: {e}");
            assert!(!e.reply_reason(bad).contains(outer.path().to_str().unwrap()), "{bad:?} leaks the layout");
        }
        assert!(matches!(d.resolve("s.o3dsim"), Err(FileError::NotRegular { kind: "a symlink", .. })));
        assert!(matches!(d.resolve("sub"), Err(FileError::NotRegular { kind: "a directory", .. })));
    }
}
