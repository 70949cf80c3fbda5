//! A trusted key's counter state: per slot, the highest signature counter accepted in any
//! run, and `controller keys reset-counter`, which lowers it.
use std::path::{Path, PathBuf};

use msgs::policy::{KeyId, Role, PUBLIC_KEY_LEN};

use super::file::{read_key, KeyFileError, KeyKind, MAX_KEY_FILE_LEN};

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
pub(super) fn update_counters(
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

pub(super) fn slot(role: Role) -> usize {
    match role {
        Role::Tether => 0,
        Role::Satellite => 1,
    }
}
