//! Reading an input file with a bound (feature `std`): every file a ttfs command reads goes
//! through [`read_bounded`], so a device (`/dev/zero`), a FIFO or a huge sparse file is refused
//! with its name instead of being read without end or blocking the reader.
use std::fmt;
use std::io::Read as _;
use std::path::{Path, PathBuf};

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
}

impl ReadError {
    /// The file refused.
    pub fn path(&self) -> &Path {
        match self {
            ReadError::Io { path, .. }
            | ReadError::NotRegular { path, .. }
            | ReadError::TooLarge { path, .. }
            | ReadError::NotText { path } => path,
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
    use std::os::unix::fs::OpenOptionsExt as _;
    let io = |error| ReadError::Io {
        path: path.to_path_buf(),
        error,
    };
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NONBLOCK)
        .open(path)
        .map_err(io)?;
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
}
