//! Who may drive the link: every envelope (state, command, policy push, policy reply) carries
//! an HMAC-SHA256 tag under a key of its run, so that only the two gateways holding the link's
//! secret can put anything on it that the other side takes.
//!
//! The secret is a [`LinkKey`]: 32 random bytes in a file of 64 hex digits (`ttfs-gateway
//! link-key --out FILE` writes one, mode 0600), copied to both hosts out of band and given to
//! each gateway with `--link-key FILE`; it never crosses the link. Each run has its own keys,
//! derived from the secret, the run's prefix (fresh for every run) and the kind of envelope
//! ([`RunKeys`]): an envelope of one run never verifies in another, and a state never verifies
//! as a command. What a gateway takes off the link is opened by [`Seal::open`]: an envelope
//! without the right tag is dropped and counted, never published to the local process.
//!
//! `--insecure` (a plain link without a key) is the only way to a link whose envelopes carry
//! no tag; a TLS link may go without a key, its peers being authenticated by their
//! certificates (see [`crate::certs`]).
use std::path::Path;

use controller::swap::record::{hex, parse_digest};
use hmac::{Hmac, Mac as _};
use sha2::Sha256;

use crate::GatewayError;

/// The length of an envelope's tag [bytes] (HMAC-SHA256), appended to its postcard bytes.
pub const TAG_LEN: usize = 32;

/// Largest link key file read [bytes] (one line of 64 hex digits).
const MAX_KEY_FILE_LEN: u64 = 4096;

/// The link's secret, shared by the two gateways of a link.
#[derive(Clone, PartialEq, Eq)]
pub struct LinkKey([u8; 32]);

impl std::fmt::Debug for LinkKey {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("LinkKey(..)")
    }
}

impl LinkKey {
    /// A new secret from the operating system's randomness.
    pub fn generate() -> Result<LinkKey, GatewayError> {
        let mut k = [0u8; 32];
        getrandom::fill(&mut k).map_err(|e| {
            GatewayError::Usage(format!(
                "the operating system gave no randomness for a link key: {e}"
            ))
        })?;
        Ok(LinkKey(k))
    }

    /// The secret of these 32 bytes.
    pub fn from_bytes(secret: [u8; 32]) -> LinkKey {
        LinkKey(secret)
    }

    /// The secret in `path`: one line of 64 lower-case hex digits. A file that others than its
    /// owner may read is refused (`chmod 600` it), as is anything else than a key.
    pub fn read(path: &Path) -> Result<LinkKey, GatewayError> {
        use std::os::unix::fs::PermissionsExt as _;
        let p = path.display();
        let bytes = msgs::file::read_bounded(path, MAX_KEY_FILE_LEN)
            .map_err(|e| GatewayError::Usage(format!("--link-key {p}: {e}")))?;
        if let Ok(m) = std::fs::metadata(path) {
            let mode = m.permissions().mode() & 0o777;
            if mode & 0o077 != 0 {
                return Err(GatewayError::Usage(format!(
                    "--link-key {p} may be read by others than its owner (mode {mode:03o}): \
                     whoever reads it can drive the link; `chmod 600 {p}`"
                )));
            }
        }
        let text = String::from_utf8_lossy(&bytes);
        parse_digest(text.trim()).map(LinkKey).ok_or_else(|| {
            GatewayError::Usage(format!(
                "--link-key {p} does not hold a link key: it should hold one line of 64 \
                 lower-case hex digits, as `ttfs-gateway link-key --out FILE` writes it \
                 ({} characters found)",
                text.trim().len()
            ))
        })
    }

    /// Writes the secret to `path` (mode 0600, a new file: never an existing one unless
    /// `force`, never through a link).
    pub fn write(&self, path: &Path, force: bool) -> Result<(), GatewayError> {
        use std::io::Write as _;
        use std::os::unix::fs::OpenOptionsExt as _;
        let io = |source| GatewayError::Io {
            path: path.display().to_string(),
            source,
        };
        if std::fs::symlink_metadata(path).is_ok() {
            if !force {
                return Err(GatewayError::Usage(format!(
                    "{} exists: give --force to replace it (the gateways holding the old key \
                     then no longer reach each other), or another --out",
                    path.display()
                )));
            }
            std::fs::remove_file(path).map_err(io)?;
        }
        let mut f = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .open(path)
            .map_err(io)?;
        f.write_all(format!("{}\n", hex(&self.0)).as_bytes())
            .and_then(|()| f.sync_all())
            .map_err(io)
    }

    /// The keys of the run `prefix` (its prefix on the plant's host).
    pub fn for_run(&self, prefix: &str) -> RunKeys {
        let derive = |kind: Kind| {
            let mut m = mac(&self.0);
            m.update(kind.label().as_bytes());
            m.update(b"/");
            m.update(prefix.as_bytes());
            m.finalize().into_bytes().into()
        };
        RunKeys(Kind::ALL.map(derive))
    }
}

fn mac(key: &[u8]) -> Hmac<Sha256> {
    <Hmac<Sha256>>::new_from_slice(key).expect("HMAC takes any key length")
}

/// The version of the link's layout (docs/link-wire.md): the first part of each kind's
/// [`Kind::label`], which names its zenoh encoding and derives its key.
pub const LINK_VERSION: &str = "ttfs-link/1";

/// What an envelope carries: each kind has its own key.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Kind {
    /// A state, plant side to controller side.
    State,
    /// A command, controller side to plant side.
    Command,
    /// A policy file pushed from the plant's host.
    PolicyPush,
    /// The controller's answer to a push.
    PolicyReply,
}

impl Kind {
    const ALL: [Kind; 4] = [
        Kind::State,
        Kind::Command,
        Kind::PolicyPush,
        Kind::PolicyReply,
    ];

    /// The kind's name, as its [`Kind::label`] ends.
    pub fn name(self) -> &'static str {
        match self {
            Kind::State => "state",
            Kind::Command => "command",
            Kind::PolicyPush => "policy-push",
            Kind::PolicyReply => "policy-reply",
        }
    }

    /// `ttfs-link/1/<name>`: the schema of the kind's zenoh encoding
    /// ([`crate::wire::encoding`]) and, followed by `/<prefix>`, what its run key is derived
    /// from ([`LinkKey::for_run`]).
    pub fn label(self) -> String {
        format!("{LINK_VERSION}/{}", self.name())
    }

    /// The envelope's name in a log line.
    pub fn noun(self) -> &'static str {
        match self {
            Kind::State => "state",
            Kind::Command => "command",
            Kind::PolicyPush => "policy push",
            Kind::PolicyReply => "policy reply",
        }
    }
}

/// One run's keys, one per [`Kind`].
#[derive(Clone, PartialEq, Eq)]
pub struct RunKeys([[u8; 32]; 4]);

impl std::fmt::Debug for RunKeys {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("RunKeys(..)")
    }
}

/// How a gateway seals what it puts on the link and opens what it takes off.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Seal {
    /// Every envelope ends with its tag under the run's key of its kind.
    Keyed(RunKeys),
    /// No tags: `--insecure`, or a TLS link without a key.
    Untagged,
}

impl Seal {
    /// `body` (an envelope's postcard bytes) as it goes on the link.
    pub fn seal(&self, kind: Kind, mut body: Vec<u8>) -> Vec<u8> {
        if let Seal::Keyed(k) = self {
            let mut m = mac(&k.0[kind as usize]);
            m.update(&body);
            body.extend_from_slice(&m.finalize().into_bytes());
        }
        body
    }

    /// The envelope's bytes in `bytes` taken off the link; `None` when its tag is missing or
    /// is not the run's (checked in constant time).
    pub fn open<'a>(&self, kind: Kind, bytes: &'a [u8]) -> Option<&'a [u8]> {
        match self {
            Seal::Untagged => Some(bytes),
            Seal::Keyed(k) => {
                let (body, tag) = bytes.split_at_checked(bytes.len().checked_sub(TAG_LEN)?)?;
                let mut m = mac(&k.0[kind as usize]);
                m.update(body);
                m.verify_slice(tag).ok().map(|()| body)
            }
        }
    }

    /// Whether envelopes carry tags.
    pub fn keyed(&self) -> bool {
        matches!(self, Seal::Keyed(_))
    }
}

/// `ttfs-gateway link-key`.
#[derive(Debug, Clone, clap::Args)]
pub struct LinkKeyArgs {
    /// The file to write (mode 0600); copy it to the other host and give it to both gateways
    /// (`--link-key FILE`, `sil run --remote ... --link-key FILE`, `sil run-controller ...
    /// --link-key FILE`).
    #[arg(long, value_name = "FILE")]
    pub out: std::path::PathBuf,
    /// Replace the key in an existing --out.
    #[arg(long)]
    pub force: bool,
}

/// Writes a new link key to `args.out`.
pub fn write_link_key(args: &LinkKeyArgs) -> Result<(), GatewayError> {
    LinkKey::generate()?.write(&args.out, args.force)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tmp(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("ttfs-auth-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn only_the_runs_key_of_the_same_kind_opens_an_envelope() {
        let key = LinkKey::generate().unwrap();
        let seal = Seal::Keyed(key.for_run("ttfs-run1"));
        let sealed = seal.seal(Kind::Command, b"a command".to_vec());
        assert_eq!(sealed.len(), 9 + TAG_LEN);
        assert_eq!(seal.open(Kind::Command, &sealed), Some(&b"a command"[..]));
        // Another kind, another run, another secret, an untagged or a bit-flipped envelope.
        assert_eq!(seal.open(Kind::State, &sealed), None);
        let other_run = Seal::Keyed(key.for_run("ttfs-run2"));
        assert_eq!(other_run.open(Kind::Command, &sealed), None);
        let other_key = Seal::Keyed(LinkKey::generate().unwrap().for_run("ttfs-run1"));
        assert_eq!(other_key.open(Kind::Command, &sealed), None);
        assert_eq!(seal.open(Kind::Command, b"a command"), None);
        assert_eq!(seal.open(Kind::Command, b"short"), None);
        let mut flipped = sealed.clone();
        flipped[0] ^= 1;
        assert_eq!(seal.open(Kind::Command, &flipped), None);
        // Untagged: what goes out is the body itself.
        assert_eq!(Seal::Untagged.seal(Kind::Command, b"x".to_vec()), b"x");
    }

    #[test]
    fn a_key_file_is_written_private_and_read_back_and_a_readable_one_is_refused() {
        use std::os::unix::fs::PermissionsExt as _;
        let d = tmp("file");
        let f = d.join("link.key");
        let k = LinkKey::generate().unwrap();
        k.write(&f, false).unwrap();
        assert_eq!(
            std::fs::metadata(&f).unwrap().permissions().mode() & 0o777,
            0o600
        );
        assert_eq!(LinkKey::read(&f).unwrap(), k);
        let e = k.write(&f, false).unwrap_err().to_string();
        assert!(e.contains("give --force"), "{e}");
        k.write(&f, true).unwrap();
        std::fs::set_permissions(&f, std::fs::Permissions::from_mode(0o644)).unwrap();
        let e = LinkKey::read(&f).unwrap_err().to_string();
        assert!(e.contains("mode 644") && e.contains("chmod 600"), "{e}");
        let g = d.join("bad.key");
        std::fs::write(&g, "not a key\n").unwrap();
        std::fs::set_permissions(&g, std::fs::Permissions::from_mode(0o600)).unwrap();
        let e = LinkKey::read(&g).unwrap_err().to_string();
        assert!(e.contains("64 lower-case hex digits"), "{e}");
    }
}
