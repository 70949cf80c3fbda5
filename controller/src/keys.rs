//! Policy signing keys on the host (std): `controller keys init`, `controller policy sign`,
//! `trainer export --sign` and `controller run --trust`.
//!
//! A key file is one line of text, `ttfs-policy-key ed25519 secret <64 hex digits>` (the
//! 32-byte Ed25519 seed; written with mode 0600) or `ttfs-policy-key ed25519 public <64 hex
//! digits>`. Reading one refuses, each with its own message: a missing or unreadable file, a
//! file that is not a key file, the other kind of key, a key of the wrong length, a secret key
//! others may read.
use std::path::{Path, PathBuf};

use msgs::policy::{self, KeyId, Role, PUBLIC_KEY_LEN, SECRET_KEY_LEN};

/// The secret key's file name in `controller keys init --out DIR`.
pub const SECRET_FILE: &str = "policy-signing.key";
/// The public key's file name in `controller keys init --out DIR`.
pub const PUBLIC_FILE: &str = "policy-signing.pub";
/// Largest key file read [bytes]: a key line is about 100 bytes.
const MAX_KEY_FILE_LEN: u64 = 4096;
const TAG: &str = "ttfs-policy-key";
const ALGORITHM: &str = "ed25519";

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

/// What `controller policy sign` did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Signed {
    pub role: Role,
    pub counter: u64,
    pub hash: u32,
    pub signer: KeyId,
}

/// The counter of `path` if it is a signed policy file, `None` when it does not exist or is
/// not signed.
pub fn signed_counter(path: &Path) -> Option<u64> {
    let bytes = crate::policy_cli::read_policy_file(path).ok()?;
    let view = policy::decode(&bytes).ok()?;
    view.envelope().map(|e| e.counter())
}

/// Why `controller policy sign` signed nothing.
#[derive(Debug, Clone, PartialEq)]
pub enum SignError {
    /// The secret key file cannot be used.
    Key(KeyFileError),
    /// The bytes are not a policy file.
    Policy(policy::PolicyError),
    /// `--counter 0`.
    ZeroCounter,
    /// The counter to follow is `u64::MAX`.
    CounterAtMax,
}

impl std::fmt::Display for SignError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SignError::Key(e) => write!(f, "{e}"),
            SignError::Policy(e) => write!(f, "{e}"),
            SignError::ZeroCounter => f.write_str(
                "--counter 0 is not allowed: counters start at 1 (a controller accepts \
                        only a counter above the last it accepted)",
            ),
            SignError::CounterAtMax => {
                f.write_str("the counter is at its maximum; make a new key pair")
            }
        }
    }
}

impl std::error::Error for SignError {}

/// Signs the policy `bytes` with the secret key in `key_file` for its own role, with `counter`
/// or, by default, one above the counter of the file itself (when signed) and of `out` (when
/// it exists and is signed), else 1. Returns the signed file.
pub fn sign_file(
    bytes: &[u8],
    key_file: &Path,
    counter: Option<u64>,
    previous: &[Option<u64>],
) -> Result<(Vec<u8>, Signed), SignError> {
    let secret = read_key(key_file, KeyKind::Secret).map_err(SignError::Key)?;
    let view = policy::decode(bytes).map_err(SignError::Policy)?;
    let role = view.role();
    let own = view.envelope().map(|e| e.counter());
    let counter = match counter {
        Some(0) => return Err(SignError::ZeroCounter),
        Some(n) => n,
        None => {
            let last = previous.iter().chain([&own]).flatten().max().copied();
            match last {
                Some(u64::MAX) => return Err(SignError::CounterAtMax),
                Some(n) => n + 1,
                None => 1,
            }
        }
    };
    let out = policy::sign(bytes, role, counter, &secret).map_err(SignError::Policy)?;
    let hash = policy::decode(&out).map_err(SignError::Policy)?.hash();
    Ok((
        out,
        Signed {
            role,
            counter,
            hash,
            signer: KeyId::of(&policy::public_key(&secret)),
        },
    ))
}

/// A controller's trusted key and the last counter it accepted for each role: what `--trust`
/// checks every start, stored and pushed policy against ([`policy::check_trust`]). Read from
/// a key file ([`Trust::from_file`]), it also holds the key's counter state, so the highest
/// counter accepted per slot outlives the run ([`Trust::save`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Trust {
    key: [u8; PUBLIC_KEY_LEN],
    last: [Option<u64>; 2],
    /// The key file and its counter state, when read from a file.
    files: Option<(PathBuf, PathBuf)>,
}

/// Why a trusted key could not be set up.
#[derive(Debug)]
pub enum TrustFileError {
    /// The key file is not a public key.
    Key(KeyFileError),
    /// Its counter state cannot be read.
    Counters(CounterStateError),
}

impl std::fmt::Display for TrustFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrustFileError::Key(e) => write!(f, "{e}"),
            TrustFileError::Counters(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for TrustFileError {}

/// Why a start policy is refused by a trusting controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StartRefusal {
    /// Its signature does not verify with the trusted key, for its slot.
    Signature(policy::TrustError),
    /// Its counter is below the highest counter the key's counter state holds for the slot.
    RolledBack {
        role: Role,
        counter: u64,
        floor: u64,
        key: KeyId,
        key_file: PathBuf,
        state: PathBuf,
    },
}

impl std::fmt::Display for StartRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartRefusal::Signature(e) => write!(f, "{e}"),
            StartRefusal::RolledBack {
                role,
                counter,
                floor,
                key,
                key_file,
                state,
            } => write!(
                f,
                "policy refused: its signature counter {counter} is below {floor}, the highest \
                 {role} counter of key {key} accepted so far (kept in {}): an older signed \
                 policy, refused as a rollback. Fly one signed with a counter of at least \
                 {floor}, or, to fly this one knowingly, reset the slot with `controller keys \
                 reset-counter --trust {} --slot {role}`",
                state.display(),
                key_file.display()
            ),
        }
    }
}

impl std::error::Error for StartRefusal {}

/// The first word of a counter state file.
const COUNTERS_TAG: &str = "ttfs-policy-counters";
/// The version of the counter state's layout.
const COUNTERS_VERSION: &str = "1";

/// The counter state of the trusted public key file `key`: beside it, with the extension
/// `counters` (`keys/policy-signing.pub` keeps `keys/policy-signing.counters`). It holds, per
/// slot, the highest signature counter a controller trusting that key has accepted, in any run:
/// a controller refuses a start policy below it and a push not above it, as secure boot's
/// anti-rollback counters do. `controller keys reset-counter` lowers it, and logs so in
/// [`counter_log_path`].
pub fn counter_state_path(key: &Path) -> PathBuf {
    key.with_extension("counters")
}

/// Where `controller keys reset-counter` logs each reset: the counter state's name with
/// `.log` added.
pub fn counter_log_path(key: &Path) -> PathBuf {
    let mut p = counter_state_path(key).into_os_string();
    p.push(".log");
    PathBuf::from(p)
}

/// Why a counter state could not be read or written. Nothing is ever overwritten that could
/// not be read.
#[derive(Debug)]
pub enum CounterStateError {
    /// It exists but cannot be read.
    Unreadable { path: PathBuf, error: String },
    /// It is not a counter state as a controller writes it.
    Damaged {
        path: PathBuf,
        line: usize,
        why: String,
    },
    /// It holds the counters of another key.
    OtherKey {
        path: PathBuf,
        found: KeyId,
        trusted: KeyId,
    },
    /// It cannot be written (or locked).
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
}

impl std::fmt::Display for CounterStateError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            CounterStateError::Unreadable { path, error } => write!(
                f,
                "cannot read the counter state {} ({error}); it is left as it is: make it \
                 readable, or put back the file a controller wrote",
                path.display()
            ),
            CounterStateError::Damaged { path, line, why } => write!(
                f,
                "the counter state {} is damaged (line {line}: {why}); it is left as it is and \
                 nothing was flown: restore it from a backup, or, knowing that older signed \
                 policies may then fly again, move it away (a new state starts with no \
                 counter)",
                path.display()
            ),
            CounterStateError::OtherKey {
                path,
                found,
                trusted,
            } => write!(
                f,
                "the counter state {} holds the counters of key {found}, not of the trusted key \
                 {trusted} (the key file beside it was replaced?); it is left as it is: trust \
                 the key it belongs to, or move it away (the new key starts with no counter)",
                path.display()
            ),
            CounterStateError::Write { path, error } => write!(
                f,
                "cannot write the counter state {}: {error}; the counters accepted would not \
                 outlive this run: make the trusted key's folder writable",
                path.display()
            ),
        }
    }
}

impl std::error::Error for CounterStateError {}

/// The highest counter accepted per slot (tether, satellite), `None` before the first.
pub type Counters = [Option<u64>; 2];

/// Reads the counter state `path` of `key`; a missing file holds no counter.
pub fn read_counters(
    path: &Path,
    key: &[u8; PUBLIC_KEY_LEN],
) -> Result<Counters, CounterStateError> {
    let text = match msgs::file::read_bounded_nofollow(path, MAX_KEY_FILE_LEN) {
        Ok(b) => b,
        Err(msgs::file::ReadError::Io { error, .. })
            if error.kind() == std::io::ErrorKind::NotFound =>
        {
            return Ok([None, None])
        }
        Err(e) => {
            return Err(CounterStateError::Unreadable {
                path: path.to_path_buf(),
                error: e.to_string(),
            })
        }
    };
    let damaged = |line: usize, why: String| CounterStateError::Damaged {
        path: path.to_path_buf(),
        line,
        why,
    };
    let text = String::from_utf8(text).map_err(|_| damaged(1, "not UTF-8 text".into()))?;
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap_or("").split_whitespace().collect();
    let [tag, version, hex] = head[..] else {
        return Err(damaged(
            1,
            format!("expected `{COUNTERS_TAG} {COUNTERS_VERSION} <public key, 64 hex digits>`"),
        ));
    };
    if tag != COUNTERS_TAG || version != COUNTERS_VERSION {
        return Err(damaged(
            1,
            format!("expected `{COUNTERS_TAG} {COUNTERS_VERSION} ...`, found `{tag} {version}`"),
        ));
    }
    let found = parse_key_hex(hex)
        .ok_or_else(|| damaged(1, format!("{hex:?} is not a public key (64 hex digits)")))?;
    if found != *key {
        return Err(CounterStateError::OtherKey {
            path: path.to_path_buf(),
            found: KeyId::of(&found),
            trusted: KeyId::of(key),
        });
    }
    let mut last = [None, None];
    for (i, line) in lines.enumerate() {
        let n = i + 2;
        let w: Vec<&str> = line.split_whitespace().collect();
        let [name, value] = w[..] else {
            return Err(damaged(
                n,
                format!("expected `<slot> <counter>`, found {line:?}"),
            ));
        };
        let role = Role::from_name(name)
            .ok_or_else(|| damaged(n, format!("{name:?} is not a slot (tether, satellite)")))?;
        let c: u64 = value
            .parse()
            .map_err(|_| damaged(n, format!("{value:?} is not a counter")))?;
        if last[slot(role)].is_some() {
            return Err(damaged(n, format!("the {name} slot is listed twice")));
        }
        last[slot(role)] = Some(c);
    }
    Ok(last)
}

/// The 32 bytes 64 hex digits spell.
fn parse_key_hex(hex: &str) -> Option<[u8; 32]> {
    if hex.len() != 64 || !hex.bytes().all(|c| c.is_ascii_hexdigit()) {
        return None;
    }
    let mut key = [0u8; 32];
    for (i, b) in key.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).ok()?;
    }
    Some(key)
}

fn counters_text(key: &[u8; PUBLIC_KEY_LEN], last: &Counters) -> String {
    let hex: String = key.iter().map(|b| format!("{b:02x}")).collect();
    let mut t = format!("{COUNTERS_TAG} {COUNTERS_VERSION} {hex}\n");
    for role in Role::ALL {
        if let Some(c) = last[slot(role)] {
            t.push_str(&format!("{} {c}\n", role.name()));
        }
    }
    t
}

/// Runs `f` on the counter state `path` of `key` under an exclusive lock (a `.lock` file
/// beside it), so that controllers trusting the same key never lose each other's counters:
/// `f` gets the counters on disk and returns those to write. Returns those it got.
fn update_counters(
    path: &Path,
    key: &[u8; PUBLIC_KEY_LEN],
    f: impl FnOnce(Counters) -> Counters,
) -> Result<Counters, CounterStateError> {
    let write = |error| CounterStateError::Write {
        path: path.to_path_buf(),
        error,
    };
    let mut lock = path.as_os_str().to_owned();
    lock.push(".lock");
    let lock = msgs::file::create_nofollow(Path::new(&lock), true).map_err(write)?;
    lock.lock().map_err(write)?;
    let before = read_counters(path, key)?;
    let after = f(before);
    if after != before {
        msgs::file::write_atomic(path, counters_text(key, &after).as_bytes()).map_err(write)?;
    }
    Ok(before)
}

/// What `controller keys reset-counter` did.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CounterReset {
    pub state: PathBuf,
    pub log: PathBuf,
    pub key: KeyId,
    /// Each slot reset and the counter it held.
    pub reset: Vec<(Role, Option<u64>)>,
}

/// Why a counter could not be reset.
#[derive(Debug)]
pub enum ResetError {
    /// The key file is not a public key.
    Key(KeyFileError),
    /// The counter state cannot be read or written.
    Counters(CounterStateError),
    /// The reset could not be logged (the counter state was reset).
    Log {
        path: PathBuf,
        error: std::io::Error,
    },
}

impl std::fmt::Display for ResetError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ResetError::Key(e) => write!(f, "{e}"),
            ResetError::Counters(e) => write!(f, "{e}"),
            ResetError::Log { path, error } => write!(
                f,
                "the counter was reset, but the reset could not be logged to {}: {error}; \
                 note it by hand",
                path.display()
            ),
        }
    }
}

impl std::error::Error for ResetError {}

/// Forgets the highest counter accepted for `slots` in the counter state of the public key
/// file `key_file`, so a policy signed with any counter may fly there again, and appends one
/// line per reset to [`counter_log_path`] (`<unix seconds> reset <slot> from <counter|none>`).
pub fn reset_counter(key_file: &Path, slots: &[Role]) -> Result<CounterReset, ResetError> {
    let key = read_key(key_file, KeyKind::Public).map_err(ResetError::Key)?;
    let state = counter_state_path(key_file);
    let before = update_counters(&state, &key, |mut c| {
        for &r in slots {
            c[slot(r)] = None;
        }
        c
    })
    .map_err(ResetError::Counters)?;
    let reset: Vec<(Role, Option<u64>)> = slots.iter().map(|&r| (r, before[slot(r)])).collect();
    let log = counter_log_path(key_file);
    let now = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let text: String = reset
        .iter()
        .map(|(r, c)| {
            format!(
                "{now} reset {} from {}\n",
                r.name(),
                c.map_or_else(|| "none".to_string(), |c| c.to_string())
            )
        })
        .collect();
    let logged = (|| {
        use std::io::Write as _;
        let mut f = msgs::file::create_nofollow(&log, true)?;
        f.write_all(text.as_bytes())?;
        f.sync_all()
    })();
    logged.map_err(|error| ResetError::Log {
        path: log.clone(),
        error,
    })?;
    Ok(CounterReset {
        state,
        log,
        key: KeyId::of(&key),
        reset,
    })
}

/// How a policy's signature was judged, as the swap record and the log say it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SignatureNote {
    /// `unchecked` (no trusted key), `verified`, or the [`TrustError::code`] of the refusal
    /// (`unsigned`, `foreign-key`, `bad-signature`, `wrong-role`, `replayed`); empty when the
    /// file did not get that far.
    ///
    /// [`TrustError::code`]: policy::TrustError::code
    pub status: String,
    /// The signer's key id, when signed.
    pub signer: Option<String>,
    /// The signature's counter, when signed.
    pub counter: Option<u64>,
}

impl SignatureNote {
    /// What a file's envelope says, with `status`.
    pub fn of(view: &policy::PolicyView<'_>, status: &str) -> SignatureNote {
        SignatureNote {
            status: status.to_string(),
            signer: view.envelope().map(|e| e.signer_id().to_string()),
            counter: view.envelope().map(|e| e.counter()),
        }
    }
}

fn slot(role: Role) -> usize {
    match role {
        Role::Tether => 0,
        Role::Satellite => 1,
    }
}

impl Trust {
    /// Trusts `key`; no counter accepted yet, and none kept beyond this process.
    pub fn new(key: [u8; PUBLIC_KEY_LEN]) -> Trust {
        Trust {
            key,
            last: [None, None],
            files: None,
        }
    }

    /// Reads the public key file `path` ([`read_key`]) and its counter state
    /// ([`counter_state_path`]; none yet when missing): the highest counters accepted with
    /// that key in earlier runs are the floor of this one.
    pub fn from_file(path: &Path) -> Result<Trust, TrustFileError> {
        let key = read_key(path, KeyKind::Public).map_err(TrustFileError::Key)?;
        let state = counter_state_path(path);
        let last = read_counters(&state, &key).map_err(TrustFileError::Counters)?;
        Ok(Trust {
            key,
            last,
            files: Some((path.to_path_buf(), state)),
        })
    }

    /// The counter state this trust keeps its counters in, when read from a key file.
    pub fn counter_state(&self) -> Option<&Path> {
        self.files.as_ref().map(|(_, s)| s.as_path())
    }

    /// Writes the counters accepted so far into the key's counter state (merged with what
    /// it holds: the higher counter of each slot stays). Nothing to do without a key file.
    pub fn save(&self) -> Result<(), CounterStateError> {
        let Some((_, state)) = &self.files else {
            return Ok(());
        };
        let mine = self.last;
        update_counters(state, &self.key, |disk| {
            let higher = |a: Option<u64>, b: Option<u64>| match (a, b) {
                (Some(a), Some(b)) => Some(a.max(b)),
                (a, b) => a.or(b),
            };
            [higher(disk[0], mine[0]), higher(disk[1], mine[1])]
        })
        .map(|_| ())
    }

    /// Checks a start policy: signed by the trusted key for its slot, and with a counter at
    /// least the highest accepted for the slot (in any run, as the counter state holds it),
    /// unless `flown_in_this_run` (a restarted controller given the start policy its run began
    /// with). Returns its counter; accepting it is [`Trust::accept`].
    pub fn check_start(
        &self,
        view: &policy::PolicyView<'_>,
        flown_in_this_run: bool,
    ) -> Result<u64, StartRefusal> {
        let c = self
            .check_signature(view)
            .map_err(StartRefusal::Signature)?;
        match (self.last(view.role()), &self.files) {
            (Some(floor), Some((key_file, state))) if c < floor && !flown_in_this_run => {
                Err(StartRefusal::RolledBack {
                    role: view.role(),
                    counter: c,
                    floor,
                    key: self.key_id(),
                    key_file: key_file.clone(),
                    state: state.clone(),
                })
            }
            _ => Ok(c),
        }
    }

    /// The trusted key's id.
    pub fn key_id(&self) -> KeyId {
        KeyId::of(&self.key)
    }

    /// The last counter accepted for `role`.
    pub fn last(&self, role: Role) -> Option<u64> {
        self.last[slot(role)]
    }

    /// Checks `view` (signed by the trusted key, for its role, counter above the last one
    /// accepted for it); returns its counter. Accepting it is [`Trust::accept`], once it flies.
    pub fn check(&self, view: &policy::PolicyView<'_>) -> Result<u64, policy::TrustError> {
        policy::check_trust(view, &self.key, self.last(view.role()))
    }

    /// Checks `view` like [`Trust::check`] but without the counter: a stored or start policy
    /// of this run, whose counter is compared by the caller.
    pub fn check_signature(
        &self,
        view: &policy::PolicyView<'_>,
    ) -> Result<u64, policy::TrustError> {
        policy::check_trust(view, &self.key, None)
    }

    /// Records that `role` now flies a policy with `counter`: later ones must be above it.
    pub fn accept(&mut self, role: Role, counter: u64) {
        let l = &mut self.last[slot(role)];
        *l = Some(l.map_or(counter, |x| x.max(counter)));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ttfs-keys-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_key_pair_signs_policies_its_public_key_trusts() {
        use std::os::unix::fs::PermissionsExt as _;
        let d = dir("pair");
        let pair = init_keys(&d).unwrap();
        let mode = std::fs::metadata(&pair.secret_file)
            .unwrap()
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        assert!(init_keys(&d)
            .unwrap_err()
            .to_string()
            .contains("refusing to overwrite"));
        let public = read_key(&pair.public_file, KeyKind::Public).unwrap();
        assert_eq!(public, pair.public);
        let f =
            crate::policy_cli::init_policy(&crate::policy_cli::InitOptions::new(Role::Tether, 1))
                .unwrap();
        let (signed, s) = sign_file(&f, &pair.secret_file, None, &[]).unwrap();
        assert_eq!((s.role, s.counter), (Role::Tether, 1));
        let view = policy::decode(&signed).unwrap();
        assert_eq!(policy::check_trust(&view, &public, None), Ok(1));
        // The default counter follows the file's own and the output's.
        let (_, s) = sign_file(&signed, &pair.secret_file, None, &[Some(4), None]).unwrap();
        assert_eq!(s.counter, 5);
        let (_, s) = sign_file(&signed, &pair.secret_file, None, &[]).unwrap();
        assert_eq!(s.counter, 2);
        let (_, s) = sign_file(&signed, &pair.secret_file, Some(9), &[Some(20)]).unwrap();
        assert_eq!(s.counter, 9);
        // Each key-file mistake has its own message.
        assert!(read_key(&pair.secret_file, KeyKind::Public)
            .unwrap_err()
            .to_string()
            .contains("is a secret key"));
        assert!(read_key(&pair.public_file, KeyKind::Secret)
            .unwrap_err()
            .to_string()
            .contains("is a public key"));
        std::fs::set_permissions(&pair.secret_file, std::fs::Permissions::from_mode(0o644))
            .unwrap();
        assert!(read_key(&pair.secret_file, KeyKind::Secret)
            .unwrap_err()
            .to_string()
            .contains("others may read (mode 0644)"));
        let short = d.join("short.pub");
        std::fs::write(
            &short,
            format!("{TAG} {ALGORITHM} public {}\n", "ab".repeat(31)),
        )
        .unwrap();
        assert!(read_key(&short, KeyKind::Public)
            .unwrap_err()
            .to_string()
            .contains("has 62 hex digits (31 bytes)"));
        std::fs::write(&short, "hello\n").unwrap();
        assert!(read_key(&short, KeyKind::Public)
            .unwrap_err()
            .to_string()
            .contains("is not a ttfs key file"));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn the_highest_counter_outlives_the_run_and_only_an_explicit_reset_lowers_it() {
        let d = dir("counters");
        let pair = init_keys(&d).unwrap();
        let f =
            crate::policy_cli::init_policy(&crate::policy_cli::InitOptions::new(Role::Tether, 1))
                .unwrap();
        let signed = |c| sign_file(&f, &pair.secret_file, Some(c), &[]).unwrap().0;
        let (p1, p5) = (signed(1), signed(5));
        let (v1, v5) = (policy::decode(&p1).unwrap(), policy::decode(&p5).unwrap());
        // A run accepts counter 5.
        let mut t = Trust::from_file(&pair.public_file).unwrap();
        let state = counter_state_path(&pair.public_file);
        assert_eq!(state, d.join("policy-signing.counters"));
        assert_eq!(t.counter_state(), Some(state.as_path()));
        assert_eq!(t.last(Role::Tether), None);
        assert_eq!(t.check(&v5), Ok(5));
        t.accept(Role::Tether, 5);
        t.save().unwrap();
        // A fresh run refuses counter 1, as a start policy and as a push; not counter 5, nor
        // counter 1 when this run flew it before a restart.
        let fresh = Trust::from_file(&pair.public_file).unwrap();
        assert_eq!(fresh.last(Role::Tether), Some(5));
        assert_eq!(fresh.last(Role::Satellite), None);
        let e = fresh.check_start(&v1, false).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "policy refused: its signature counter 1 is below 5, the highest tether counter \
                 of key {} accepted so far (kept in {}): an older signed policy, refused as a \
                 rollback. Fly one signed with a counter of at least 5, or, to fly this one \
                 knowingly, reset the slot with `controller keys reset-counter --trust {} \
                 --slot tether`",
                fresh.key_id(),
                state.display(),
                pair.public_file.display()
            )
        );
        assert!(matches!(
            fresh.check(&v1),
            Err(policy::TrustError::Replayed { last: 5, .. })
        ));
        assert_eq!(fresh.check_start(&v5, false), Ok(5));
        assert_eq!(fresh.check_start(&v1, true), Ok(1));
        // Saving a lower counter (another controller of the key) keeps the higher one.
        let mut low = Trust::from_file(&pair.public_file).unwrap();
        low.last = [Some(2), Some(3)];
        low.save().unwrap();
        let t = Trust::from_file(&pair.public_file).unwrap();
        assert_eq!(
            (t.last(Role::Tether), t.last(Role::Satellite)),
            (Some(5), Some(3))
        );
        // The reset: said, logged, and counter 1 flies again.
        let r = reset_counter(&pair.public_file, &[Role::Tether]).unwrap();
        assert_eq!(r.reset, [(Role::Tether, Some(5))]);
        assert_eq!(r.log, d.join("policy-signing.counters.log"));
        let log = std::fs::read_to_string(&r.log).unwrap();
        assert!(log.ends_with(" reset tether from 5\n"), "{log}");
        let t = Trust::from_file(&pair.public_file).unwrap();
        assert_eq!(
            (t.last(Role::Tether), t.last(Role::Satellite)),
            (None, Some(3))
        );
        assert_eq!(t.check_start(&v1, false), Ok(1));
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_damaged_or_foreign_counter_state_is_refused_and_left_as_it_is() {
        let d = dir("damaged");
        let pair = init_keys(&d).unwrap();
        let state = counter_state_path(&pair.public_file);
        let mut t = Trust::from_file(&pair.public_file).unwrap();
        t.accept(Role::Tether, 4);
        t.save().unwrap();
        let good = std::fs::read_to_string(&state).unwrap();
        let damaged = good.replace("tether 4", "tether four");
        std::fs::write(&state, &damaged).unwrap();
        let e = Trust::from_file(&pair.public_file).unwrap_err();
        assert_eq!(
            e.to_string(),
            format!(
                "the counter state {} is damaged (line 2: \"four\" is not a counter); it is left \
                 as it is and nothing was flown: restore it from a backup, or, knowing that \
                 older signed policies may then fly again, move it away (a new state starts \
                 with no counter)",
                state.display()
            )
        );
        // Neither a save nor a reset writes over it.
        assert!(matches!(
            t.save(),
            Err(CounterStateError::Damaged { line: 2, .. })
        ));
        assert!(matches!(
            reset_counter(&pair.public_file, &Role::ALL),
            Err(ResetError::Counters(CounterStateError::Damaged { .. }))
        ));
        assert_eq!(std::fs::read_to_string(&state).unwrap(), damaged);
        // The counters of another key.
        let other = init_keys(&d.join("other")).unwrap();
        let other_text = std::fs::read_to_string(&other.public_file).unwrap();
        let other_hex = other_text.split_whitespace().last().unwrap();
        let mine_hex = good.split_whitespace().nth(2).unwrap();
        std::fs::write(&state, good.replace(mine_hex, other_hex)).unwrap();
        let e = Trust::from_file(&pair.public_file).unwrap_err().to_string();
        assert!(
            e.contains(&format!(
                "holds the counters of key {}, not of the trusted key {}",
                KeyId::of(&other.public),
                KeyId::of(&pair.public)
            )),
            "{e}"
        );
        std::fs::remove_dir_all(&d).unwrap();
    }
}
