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

/// Writes a new key pair into `dir` (created if missing): [`SECRET_FILE`] with mode 0600 and
/// [`PUBLIC_FILE`]. The secret comes from the operating system's randomness. Refuses to
/// overwrite either file.
pub fn init_keys(dir: &Path) -> Result<KeyPair, String> {
    let secret_file = dir.join(SECRET_FILE);
    let public_file = dir.join(PUBLIC_FILE);
    for f in [&secret_file, &public_file] {
        if std::fs::symlink_metadata(f).is_ok() {
            return Err(format!(
                "{} exists; refusing to overwrite a key (a policy signed with it could no longer \
                 be trusted). Move it away or choose another --out",
                f.display()
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| format!("cannot create {}: {e}", dir.display()))?;
    let mut secret = [0u8; SECRET_KEY_LEN];
    getrandom::fill(&mut secret)
        .map_err(|e| format!("the operating system gave no randomness for a key: {e}"))?;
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
fn write_new(path: &Path, text: &str, mode: u32) -> Result<(), String> {
    use std::io::Write as _;
    use std::os::unix::fs::OpenOptionsExt as _;
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(mode)
        .open(path)
        .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
    f.write_all(text.as_bytes())
        .and_then(|()| f.sync_all())
        .map_err(|e| format!("cannot write {}: {e}", path.display()))
}

/// Reads a key file of `kind`; the error says what is wrong with it and what to do.
pub fn read_key(path: &Path, kind: KeyKind) -> Result<[u8; 32], String> {
    let p = path.display();
    let bytes = msgs::file::read_bounded(path, MAX_KEY_FILE_LEN).map_err(|e| match e {
        msgs::file::ReadError::TooLarge { .. } => format!(
            "{p} is over {MAX_KEY_FILE_LEN} bytes: not a key file (one line, as `controller keys \
             init` writes it)"
        ),
        e => format!("cannot read key file {p}: {e}"),
    })?;
    let format = || {
        format!(
            "{p} is not a ttfs key file: it should hold one line `{TAG} {ALGORITHM} {} <64 hex \
             digits>`, as `controller keys init` writes it",
            kind.word()
        )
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
        return Err(format!(
            "{p} holds a {alg} key; policies are signed with {ALGORITHM} keys (`controller keys \
             init`)"
        ));
    }
    match (kind, word) {
        (KeyKind::Secret, "public") => {
            return Err(format!(
                "{p} is a public key; signing needs the secret key ({SECRET_FILE} beside it)"
            ))
        }
        (KeyKind::Public, "secret") => {
            return Err(format!(
                "{p} is a secret key; a controller trusts the public key ({PUBLIC_FILE} beside \
                 it), and the secret key should stay with whoever signs"
            ))
        }
        (_, w) if w == kind.word() => {}
        _ => return Err(format()),
    }
    if !hex.bytes().all(|c| c.is_ascii_hexdigit()) {
        return Err(format!(
            "{p}: the key {hex:?} is not hexadecimal (64 digits 0-9, a-f)"
        ));
    }
    if hex.len() != 64 {
        return Err(format!(
            "{p}: the key has {} hex digits ({} bytes), an Ed25519 {} key has 64 (32 bytes); the \
             file is cut or not an Ed25519 key",
            hex.len(),
            hex.len() / 2,
            kind.word()
        ));
    }
    let mut key = [0u8; 32];
    for (i, b) in key.iter_mut().enumerate() {
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16).map_err(|_| format())?;
    }
    if kind == KeyKind::Secret {
        use std::os::unix::fs::PermissionsExt as _;
        let mode = std::fs::metadata(path)
            .map_err(|e| format!("cannot read key file {p}: {e}"))?
            .permissions()
            .mode();
        if mode & 0o077 != 0 {
            return Err(format!(
                "{p} is a secret key that others may read (mode {:04o}); `chmod 600 {p}`, and \
                 make a new key pair if others did read it",
                mode & 0o7777
            ));
        }
    } else if !policy::is_valid_public_key(&key) {
        return Err(format!(
            "{p}: {} is not a valid Ed25519 public key; write a new pair with `controller keys \
             init`",
            KeyId::of(&key)
        ));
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

/// Signs the policy `bytes` with the secret key in `key_file` for its own role, with `counter`
/// or, by default, one above the counter of the file itself (when signed) and of `out` (when
/// it exists and is signed), else 1. Returns the signed file.
pub fn sign_file(
    bytes: &[u8],
    key_file: &Path,
    counter: Option<u64>,
    previous: &[Option<u64>],
) -> Result<(Vec<u8>, Signed), String> {
    let secret = read_key(key_file, KeyKind::Secret)?;
    let view = policy::decode(bytes).map_err(|e| e.to_string())?;
    let role = view.role();
    let own = view.envelope().map(|e| e.counter());
    let counter = match counter {
        Some(0) => {
            return Err(
                "--counter 0 is not allowed: counters start at 1 (a controller accepts \
                        only a counter above the last it accepted)"
                    .into(),
            )
        }
        Some(n) => n,
        None => {
            let last = previous.iter().chain([&own]).flatten().max().copied();
            match last {
                Some(u64::MAX) => {
                    return Err("the counter is at its maximum; make a new key pair".into())
                }
                Some(n) => n + 1,
                None => 1,
            }
        }
    };
    let out = policy::sign(bytes, role, counter, &secret).map_err(|e| e.to_string())?;
    let hash = policy::decode(&out).map_err(|e| e.to_string())?.hash();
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
/// checks every start, stored and pushed policy against ([`policy::check_trust`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Trust {
    key: [u8; PUBLIC_KEY_LEN],
    last: [Option<u64>; 2],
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
    /// Trusts `key`; no counter accepted yet.
    pub fn new(key: [u8; PUBLIC_KEY_LEN]) -> Trust {
        Trust {
            key,
            last: [None, None],
        }
    }

    /// Reads the public key file `path` ([`read_key`]).
    pub fn from_file(path: &Path) -> Result<Trust, String> {
        read_key(path, KeyKind::Public).map(Trust::new)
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
        assert!(init_keys(&d).unwrap_err().contains("refusing to overwrite"));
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
            .contains("is a secret key"));
        assert!(read_key(&pair.public_file, KeyKind::Secret)
            .unwrap_err()
            .contains("is a public key"));
        std::fs::set_permissions(&pair.secret_file, std::fs::Permissions::from_mode(0o644))
            .unwrap();
        assert!(read_key(&pair.secret_file, KeyKind::Secret)
            .unwrap_err()
            .contains("others may read (mode 0644)"));
        let short = d.join("short.pub");
        std::fs::write(
            &short,
            format!("{TAG} {ALGORITHM} public {}\n", "ab".repeat(31)),
        )
        .unwrap();
        assert!(read_key(&short, KeyKind::Public)
            .unwrap_err()
            .contains("has 62 hex digits (31 bytes)"));
        std::fs::write(&short, "hello\n").unwrap();
        assert!(read_key(&short, KeyKind::Public)
            .unwrap_err()
            .contains("is not a ttfs key file"));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
