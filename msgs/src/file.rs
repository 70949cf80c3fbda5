//! Files (feature `std`). Every file a ttfs command reads goes through [`read_bounded`], so a
//! device (`/dev/zero`), a FIFO or a huge sparse file is refused with its name instead of being
//! read without end or blocking the reader. The files of a run folder are created with
//! [`create_nofollow`] (a symbolic link at their place is refused, never written through) or
//! written whole with [`write_atomic`] (temporary file created new, synced, renamed).
use std::fmt;
use std::io::Read as _;
use std::path::{Path, PathBuf};

/// Largest text input a command reads [bytes]: a scenario, a campaign spec, a trainer
/// config, a JSON summary.
pub const MAX_TEXT_LEN: u64 = 1 << 20;
/// Largest record a run or a campaign leaves and a command reads back [bytes]: a trace, a
/// timing file, a log, samples.jsonl.
pub const MAX_RECORD_LEN: u64 = 4 << 30;

/// Why [`read_bounded`] refused a file.
#[derive(Debug)]
pub enum ReadError {
    /// The file could not be opened or read.
    Io {
        path: PathBuf,
        error: std::io::Error,
    },
    /// The path names a FIFO, a device, a socket or a folder, not a regular file.
    NotRegular { path: PathBuf, kind: &'static str },
    /// The file holds more than `limit` bytes (`len`: its size, or `limit + 1` when it grew
    /// while read).
    TooLarge { path: PathBuf, len: u64, limit: u64 },
    /// The file is not UTF-8 text ([`read_bounded_text`]).
    NotText { path: PathBuf },
    /// The path is a symbolic link, which [`read_bounded_nofollow`] does not follow.
    Link { path: PathBuf },
}

impl ReadError {
    /// The file refused.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Io { path, .. }
            | ReadError::NotRegular { path, .. }
            | ReadError::TooLarge { path, .. }
            | ReadError::NotText { path }
            | ReadError::Link { path } => path,
        }
    }
}

impl fmt::Display for ReadError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ReadError::Io { path, error } => write!(f, "cannot read {}: {error}", path.display()),
            ReadError::NotRegular { path, kind } => write!(
                f,
                "{} is {kind}, not a regular file; give the path of a file",
                path.display()
            ),
            ReadError::TooLarge { path, len, limit } => write!(
                f,
                "{} holds {len} bytes, more than the {limit} this input may hold; give the \
                 right file",
                path.display()
            ),
            ReadError::NotText { path } => {
                write!(f, "{} is not UTF-8 text", path.display())
            }
            ReadError::Link { path } => write!(
                f,
                "{} is a symbolic link, which is not followed here; put the file itself there",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ReadError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            ReadError::Io { error, .. } => Some(error),
            _ => None,
        }
    }
}

fn kind_of(t: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt as _;
    if t.is_dir() {
        "a folder"
    } else if t.is_fifo() {
        "a FIFO"
    } else if t.is_char_device() {
        "a character device"
    } else if t.is_block_device() {
        "a block device"
    } else if t.is_socket() {
        "a socket"
    } else {
        "not a regular file"
    }
}

/// The bytes of the regular file `path`, at most `limit` of them. It is opened without
/// blocking (`O_NONBLOCK`: a FIFO with no writer is refused at once, not waited on) and judged
/// by the opened file's own type and size before a byte is read, so a device, a FIFO or a
/// 3 GiB sparse file costs nothing; the read itself is capped at `limit + 1` bytes in case
/// the file grows meanwhile.
pub fn read_bounded(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    read_bounded_with(path, limit, 0)
}

/// As [`read_bounded`], but a symbolic link at `path` is refused ([`ReadError::Link`]), never
/// followed (`O_NOFOLLOW`): for the files a program wrote itself into a folder of its own.
pub fn read_bounded_nofollow(path: &Path, limit: u64) -> Result<Vec<u8>, ReadError> {
    read_bounded_with(path, limit, libc::O_NOFOLLOW)
}

fn read_bounded_with(path: &Path, limit: u64, flags: i32) -> Result<Vec<u8>, ReadError> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let io = |error| ReadError::Io {
        path: path.to_path_buf(),
        error,
    };
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK | flags)
        .open(path)
        .map_err(|e| {
            if flags & libc::O_NOFOLLOW != 0 && e.raw_os_error() == Some(libc::ELOOP) {
                ReadError::Link {
                    path: path.to_path_buf(),
                }
            } else {
                io(e)
            }
        })?;
    let meta = f.metadata().map_err(io)?;
    if !meta.file_type().is_file() {
        return Err(ReadError::NotRegular {
            path: path.to_path_buf(),
            kind: kind_of(meta.file_type()),
        });
    }
    if meta.len() > limit {
        return Err(ReadError::TooLarge {
            path: path.to_path_buf(),
            len: meta.len(),
            limit,
        });
    }
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    f.take(limit + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > limit {
        return Err(ReadError::TooLarge {
            path: path.to_path_buf(),
            len: limit + 1,
            limit,
        });
    }
    Ok(bytes)
}

/// As [`read_bounded`], for a text file.
pub fn read_bounded_text(path: &Path, limit: u64) -> Result<String, ReadError> {
    String::from_utf8(read_bounded(path, limit)?).map_err(|_| ReadError::NotText {
        path: path.to_path_buf(),
    })
}

/// Opens `path` for writing without following a symbolic link at its place (`O_NOFOLLOW`): a
/// link there is refused (`ELOOP`), never written through. `append` appends to an existing
/// file; otherwise the file is created or truncated.
pub fn create_nofollow(path: &Path, append: bool) -> std::io::Result<std::fs::File> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut o = std::fs::OpenOptions::new();
    o.create(true).custom_flags(libc::O_NOFOLLOW);
    if append {
        o.append(true);
    } else {
        o.write(true).truncate(true);
    }
    o.open(path).map_err(|e| {
        if e.raw_os_error() == Some(libc::ELOOP) {
            std::io::Error::other(format!(
                "{} is a symbolic link; it is not written through (remove it)",
                path.display()
            ))
        } else {
            e
        }
    })
}

/// Writes `bytes` to `path` whole or not at all: into a temporary file beside it (`.<name>.tmp`,
/// created new: whatever sat at that name, a link included, is removed first, never
/// followed), synced, then renamed over `path`, and the folder synced. A full disk or a
/// crash leaves the old file or the new one, never half of one.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write as _;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d,
        _ => Path::new("."),
    };
    let name = path
        .file_name()
        .ok_or_else(|| std::io::Error::other(format!("{} names no file", path.display())))?;
    let tmp = dir.join(format!(".{}.tmp", name.to_string_lossy()));
    match std::fs::remove_file(&tmp) {
        Err(e) if e.kind() != std::io::ErrorKind::NotFound => return Err(e),
        _ => {}
    }
    let r = (|| {
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)?;
        std::fs::File::open(dir)?.sync_all()
    })();
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ttfs-file-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_bounded_read_takes_a_small_file_and_refuses_devices_fifos_and_big_files() {
        let d = dir("kinds");
        let small = d.join("small");
        std::fs::write(&small, b"abc").unwrap();
        assert_eq!(read_bounded(&small, 3).unwrap(), b"abc");
        assert_eq!(read_bounded_text(&small, 3).unwrap(), "abc");
        let e = read_bounded(&small, 2).unwrap_err();
        assert!(
            matches!(
                e,
                ReadError::TooLarge {
                    len: 3,
                    limit: 2,
                    ..
                }
            ),
            "{e}"
        );
        assert!(e.to_string().contains("small"), "{e}");
        // A sparse file far over the bound is refused by its size, not read.
        let sparse = d.join("sparse");
        std::fs::File::create(&sparse)
            .unwrap()
            .set_len(3 << 30)
            .unwrap();
        let e = read_bounded(&sparse, 1 << 20).unwrap_err();
        assert!(
            matches!(e, ReadError::TooLarge { len, .. } if len == 3 << 30),
            "{e}"
        );
        let e = read_bounded(Path::new("/dev/zero"), 1 << 20).unwrap_err();
        assert!(matches!(e, ReadError::NotRegular { .. }), "{e}");
        assert!(e.to_string().contains("character device"), "{e}");
        // A FIFO with no writer: refused at once (a blocking open would wait for ever).
        let fifo = d.join("fifo");
        assert!(std::process::Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success());
        let e = read_bounded(&fifo, 1 << 20).unwrap_err();
        assert!(e.to_string().contains("is a FIFO"), "{e}");
        let e = read_bounded(&d, 1 << 20).unwrap_err();
        assert!(e.to_string().contains("is a folder"), "{e}");
        std::fs::write(&small, [0xff, 0xfe]).unwrap();
        assert!(matches!(
            read_bounded_text(&small, 10),
            Err(ReadError::NotText { .. })
        ));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn run_files_are_never_written_through_a_link() {
        let d = dir("links");
        let victim = d.join("victim");
        std::fs::write(&victim, b"keep").unwrap();
        let link = d.join("trace.csv");
        std::os::unix::fs::symlink(&victim, &link).unwrap();
        let e = create_nofollow(&link, false).unwrap_err();
        assert!(e.to_string().contains("symbolic link"), "{e}");
        assert!(create_nofollow(&link, true).is_err());
        // A link at the temporary name is removed, not followed.
        std::os::unix::fs::symlink(&victim, d.join(".summary.json.tmp")).unwrap();
        write_atomic(&d.join("summary.json"), b"new").unwrap();
        assert_eq!(std::fs::read(&victim).unwrap(), b"keep");
        assert_eq!(std::fs::read(d.join("summary.json")).unwrap(), b"new");
        assert!(std::fs::symlink_metadata(d.join(".summary.json.tmp")).is_err());
        std::fs::remove_dir_all(&d).unwrap();
    }
}

/// Why [`take_out_folder`] refused a command's `--out` folder.
#[derive(Debug)]
pub enum OutFolderError {
    /// Another command writing into the folder holds its lock.
    InUse { path: PathBuf },
    /// The folder holds an earlier run's files (a symbolic link marked as such) and `--force`
    /// was not given.
    Holds { path: PathBuf, found: Vec<String> },
    /// The folder could not be created, locked, listed or cleared.
    Io {
        what: &'static str,
        path: PathBuf,
        error: std::io::Error,
    },
}

impl fmt::Display for OutFolderError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            OutFolderError::InUse { path } => write!(
                f,
                "{} is the folder of a run that is still going (its lock is held); wait for \
                 it, or give this run another --out",
                path.display()
            ),
            OutFolderError::Holds { path, found } => write!(
                f,
                "{} already holds a run's files ({}); give another --out, or add --force to \
                 replace them (a link is removed, never followed)",
                path.display(),
                found.join(", ")
            ),
            OutFolderError::Io { what, path, error } => {
                write!(f, "cannot {what} {}: {error}", path.display())
            }
        }
    }
}

impl std::error::Error for OutFolderError {}

/// Takes the `--out` folder `out` of a command that writes `files` (names in the folder) into
/// it, the convention of every ttfs command: the folder is created if need be; one another
/// command is writing into holds its lock and is refused; without `force`, one that holds any
/// of `files` (a dangling link included) or any symbolic link is refused, naming them; with
/// `force` those are removed (a link removed, never followed) and nothing else. The lock
/// (`out/.lock`) is held while the returned file lives and released by the OS when the
/// process dies.
pub fn take_out_folder(
    out: &Path,
    files: &[&str],
    force: bool,
) -> Result<std::fs::File, OutFolderError> {
    use std::os::unix::fs::OpenOptionsExt as _;
    let io = |what, path: &Path| {
        let path = path.to_path_buf();
        move |error| OutFolderError::Io { what, path, error }
    };
    std::fs::create_dir_all(out).map_err(io("create the folder", out))?;
    let lock_path = out.join(".lock");
    let lock = std::fs::OpenOptions::new()
        .custom_flags(libc::O_NOFOLLOW)
        .create(true)
        .truncate(false)
        .write(true)
        .open(&lock_path)
        .map_err(io("open", &lock_path))?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(OutFolderError::InUse {
                path: out.to_path_buf(),
            })
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io("lock", &lock_path)(e)),
    }
    // A run file is there when its name is taken at all, a dangling link included; and any
    // symbolic link in the folder counts as an earlier run's file (a run never makes one,
    // and a run file or temporary file must not be written through one).
    let mut earlier: Vec<PathBuf> = files
        .iter()
        .map(|f| out.join(f))
        .filter(|p| std::fs::symlink_metadata(p).is_ok())
        .collect();
    for entry in std::fs::read_dir(out).map_err(io("list", out))?.flatten() {
        let p = entry.path();
        if entry.file_type().is_ok_and(|t| t.is_symlink()) && !earlier.contains(&p) {
            earlier.push(p);
        }
    }
    if earlier.is_empty() {
        return Ok(lock);
    }
    if !force {
        let found = earlier
            .iter()
            .map(|p| {
                let name = p.file_name().unwrap_or_default().to_string_lossy();
                match std::fs::read_link(p) {
                    Ok(to) => format!("{name}, a symbolic link to {}", to.display()),
                    Err(_) => name.to_string(),
                }
            })
            .collect();
        return Err(OutFolderError::Holds {
            path: out.to_path_buf(),
            found,
        });
    }
    for p in earlier {
        // A link is removed, never followed: only a real folder is removed with its files.
        let r = if std::fs::symlink_metadata(&p).is_ok_and(|m| m.is_dir()) {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        r.map_err(io("remove", &p))?;
    }
    Ok(lock)
}

/// The nearest folder, from `start` upward, holding a workspace `Cargo.toml` (one with a
/// `[workspace]` table) for which `holds` is true: how every command finds its checkout
/// (`plant_sim::closed_loop::policies::checkout_root_from` for the policies and the
/// scenario; `pil::firmware` for the firmware).
pub fn workspace_root_from(start: &Path, holds: impl Fn(&Path) -> bool) -> Option<PathBuf> {
    start.ancestors().find_map(|d| {
        let manifest = d.join("Cargo.toml");
        let is_workspace = std::fs::metadata(&manifest)
            .is_ok_and(|m| m.is_file() && m.len() < 1 << 20)
            && std::fs::read_to_string(&manifest)
                .is_ok_and(|t| t.lines().any(|l| l.trim() == "[workspace]"));
        (is_workspace && holds(d)).then(|| d.to_path_buf())
    })
}
