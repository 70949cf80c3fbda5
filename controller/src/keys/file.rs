//! Key files: `controller keys init` writes a pair, [`read_key`] reads one back.
use std::path::{Path, PathBuf};

use msgs::policy::{self, KeyId, PUBLIC_KEY_LEN, SECRET_KEY_LEN};

/// The secret key's file name in `controller keys init --out DIR`.
pub const SECRET_FILE: &str = "policy-signing.key";
/// The public key's file name in `controller keys init --out DIR`.
pub const PUBLIC_FILE: &str = "policy-signing.pub";
/// Largest key file read [bytes]: a key line is about 100 bytes.
pub(super) const MAX_KEY_FILE_LEN: u64 = 4096;
pub(super) const TAG: &str = "ttfs-policy-key";
pub(super) const ALGORITHM: &str = "ed25519";

/// Secret or public.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum KeyKind {
    Secret,
    Public,
}

impl KeyKind {
    fn word(self) -> &'static str {
        match self {
            KeyKind::Secret => "secret",
            KeyKind::Public => "public",
        }
    }
}

/// The text of a key file.
fn key_line(kind: KeyKind, key: &[u8; 32]) -> String {
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    format!("{TAG} {ALGORITHM} {} {hex}\n", kind.word())
}

/// A key pair as `keys init` wrote it.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyPair {
    pub secret_file: PathBuf,
    pub public_file: PathBuf,
    pub public: [u8; PUBLIC_KEY_LEN],
}

/// Why `controller keys init` wrote no key pair.
#[derive(Debug)]
pub enum InitKeysError {
    /// A key file of that name is there already.
    Exists { path: PathBuf },
    /// The folder cannot be created.
    CreateDir {
        path: PathBuf,
        error: std::io::Error,
    },
    /// The operating system gave no randomness.
    NoRandomness { error: String },
    /// A key file cannot be created.
    Create {
        path: PathBuf,
        error: std::io::Error,
    },
    /// A key file cannot be written.
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
}

impl std::fmt::Display for InitKeysError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InitKeysError::Exists { path } => write!(
                f,
                "{} exists; refusing to overwrite a key (a policy signed with it could no longer \
                 be trusted). Move it away or choose another --out",
                path.display()
            ),
            InitKeysError::CreateDir { path, error } | InitKeysError::Create { path, error } => {
                write!(f, "cannot create {}: {error}", path.display())
            }
            InitKeysError::NoRandomness { error } => write!(
                f,
                "the operating system gave no randomness for a key: {error}"
            ),
            InitKeysError::Write { path, error } => {
                write!(f, "cannot write {}: {error}", path.display())
            }
        }
    }
}

impl std::error::Error for InitKeysError {}

/// Writes a new key pair into `dir` (created if missing): [`SECRET_FILE`] with mode 0600 and
/// [`PUBLIC_FILE`]. The secret comes from the operating system's randomness. Refuses to
/// overwrite either file.
pub fn init_keys(dir: &Path) -> Result<KeyPair, InitKeysError> {
    let secret_file = dir.join(SECRET_FILE);
    let public_file = dir.join(PUBLIC_FILE);
    for f in [&secret_file, &public_file] {
        if std::fs::symlink_metadata(f).is_ok() {
            return Err(InitKeysError::Exists { path: f.clone() });
        }
    }
    std::fs::create_dir_all(dir).map_err(|error| InitKeysError::CreateDir {
        path: dir.to_path_buf(),
        error,
    })?;
    let mut secret = [0u8; SECRET_KEY_LEN];
    getrandom::fill(&mut secret).map_err(|e| InitKeysError::NoRandomness {
        error: e.to_string(),
    })?;
    let public = policy::public_key(&secret);
    write_new(&secret_file, &key_line(KeyKind::Secret, &secret), 0o600)?;
    secret.fill(0);
    write_new(&public_file, &key_line(KeyKind::Public, &public), 0o644)?;
    Ok(KeyPair {
        secret_file,
        public_file,
        public,
    })
}

/// Creates `path` (never an existing file, never through a link) with `mode` and `text`.
fn write_new(path: &Path, text: &str, mode: u32) -> Result<(), InitKeysError> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .map_err(|error| InitKeysError::Create {
            path: path.to_path_buf(),
            error,
        })?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .map_err(|error| InitKeysError::Write {
            path: path.to_path_buf(),
            error,
        })
}

/// Why a key file cannot be used. Each says what is wrong with the file and what to do.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum KeyFileError {
    /// Over `MAX_KEY_FILE_LEN` (4096) bytes.
    TooLarge { path: PathBuf },
    /// It cannot be read (the system's error).
    Unreadable { path: PathBuf, error: String },
    /// Not one line `ttfs-policy-key ed25519 <kind> <64 hex digits>`.
    NotAKeyFile { path: PathBuf, kind: KeyKind },
    /// A key of another algorithm.
    Algorithm { path: PathBuf, algorithm: String },
    /// A public key where the secret one is needed.
    PublicNotSecret { path: PathBuf },
    /// A secret key where the public one is needed.
    SecretNotPublic { path: PathBuf },
    /// The key is not hexadecimal.
    NotHex { path: PathBuf, text: String },
    /// The key has `digits` hex digits, not 64.
    Length {
        path: PathBuf,
        digits: usize,
        kind: KeyKind,
    },
    /// A secret key others may read (`mode`: its permission bits).
    Exposed { path: PathBuf, mode: u32 },
    /// The public key is not a valid Ed25519 point.
    InvalidPublic { path: PathBuf, key: KeyId },
}

impl std::fmt::Display for KeyFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            KeyFileError::TooLarge { path } => write!(
                f,
                "{} is over {MAX_KEY_FILE_LEN} bytes: not a key file (one line, as `controller \
                 keys init` writes it)",
                path.display()
            ),
            KeyFileError::Unreadable { path, error } => {
                write!(f, "cannot read key file {}: {error}", path.display())
            }
            KeyFileError::NotAKeyFile { path, kind } => write!(
                f,
                "{} is not a ttfs key file: it should hold one line `{TAG} {ALGORITHM} {} <64 \
                 hex digits>`, as `controller keys init` writes it",
                path.display(),
                kind.word()
            ),
            KeyFileError::Algorithm { path, algorithm } => write!(
                f,
                "{} holds a {algorithm} key; policies are signed with {ALGORITHM} keys \
                 (`controller keys init`)",
                path.display()
            ),
            KeyFileError::PublicNotSecret { path } => write!(
                f,
                "{} is a public key; signing needs the secret key ({SECRET_FILE} beside it)",
                path.display()
            ),
            KeyFileError::SecretNotPublic { path } => write!(
                f,
                "{} is a secret key; a controller trusts the public key ({PUBLIC_FILE} beside \
                 it), and the secret key should stay with whoever signs",
                path.display()
            ),
            KeyFileError::NotHex { path, text } => write!(
                f,
                "{}: the key {text:?} is not hexadecimal (64 digits 0-9, a-f)",
                path.display()
            ),
            KeyFileError::Length { path, digits, kind } => write!(
                f,
                "{}: the key has {digits} hex digits ({} bytes), an Ed25519 {} key has 64 (32 \
                 bytes); the file is cut or not an Ed25519 key",
                path.display(),
                digits / 2,
                kind.word()
            ),
            KeyFileError::Exposed { path, mode } => {
                let p = path.display();
                write!(
                    f,
                    "{p} is a secret key that others may read (mode {mode:04o}); `chmod 600 \
                     {p}`, and make a new key pair if others did read it"
                )
            }
            KeyFileError::InvalidPublic { path, key } => write!(
                f,
                "{}: {key} is not a valid Ed25519 public key; write a new pair with \
                 `controller keys init`",
                path.display()
            ),
        }
    }
}

impl std::error::Error for KeyFileError {}

/// Reads a key file of `kind`; the error says what is wrong with it and what to do.
pub fn read_key(path: &Path, kind: KeyKind) -> Result<[u8; 32], KeyFileError> {
    let path_buf = || path.to_path_buf();
    let bytes = msgs::file::read_bounded(path, MAX_KEY_FILE_LEN).map_err(|e| match e {
        msgs::file::ReadError::TooLarge { .. } => KeyFileError::TooLarge { path: path_buf() },
        e => KeyFileError::Unreadable {
            path: path_buf(),
            error: e.to_string(),
        },
    })?;
    let format = || KeyFileError::NotAKeyFile {
        path: path_buf(),
        kind,
    };
    let text = std::str::from_utf8(&bytes).map_err(|_| format())?;
    let fields: Vec<&str> = text.split_whitespace().collect();
    let [tag, alg, word, hex] = fields[..] else {
        return Err(format());
    };
    if tag != TAG {
        return Err(format());
    }
    if alg != ALGORITHM {
        return Err(KeyFileError::Algorithm {
            path: path_buf(),
            algorithm: alg.to_string(),
        });
    }
    match (kind, word) {
        (KeyKind::Secret, "public") => {
            return Err(KeyFileError::PublicNotSecret { path: path_buf() })
        }
        (KeyKind::Public, "secret") => {
            return Err(KeyFileError::SecretNotPublic { path: path_buf() })
        }
        (_, w) if w == kind.word() => {}
        _ => return Err(format()),
    }
    if !hex.bytes().all(|c| c.is_ascii_hexdigit()) {
        return Err(KeyFileError::NotHex {
            path: path_buf(),
            text: hex.to_string(),
        });
    }
    if hex.len() != 64 {
        return Err(KeyFileError::Length {
            path: path_buf(),
            digits: hex.len(),
            kind,
        });
    }
    let mut key = [0u8; 32];
    for (i, b) in key.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| format())?;
    }
    if kind == KeyKind::Secret {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = std::fs::metadata(path)
            .map_err(|e| KeyFileError::Unreadable {
                path: path_buf(),
                error: e.to_string(),
            })?
            .permissions()
            .mode();
        if mode & 0o077 != 0 {
            return Err(KeyFileError::Exposed {
                path: path_buf(),
                mode: mode & 0o7777,
            });
        }
    } else if !policy::is_valid_public_key(&key) {
        return Err(KeyFileError::InvalidPublic {
            path: path_buf(),
            key: KeyId::of(&key),
        });
    }
    Ok(key)
}
