//! The policy store: each accepted policy's file, named by its SHA-256, so a restarted
//! controller resumes with what was flying, or with the newest accepted policy whose file is
//! still good.
//!
//! A store is one folder holding `<role>-<sha256>.policy` (the file's SHA-256 in 64 lower-case
//! hex digits) for each policy a swap accepted; the swap record lists the same digest, and a
//! file is resumed only when its bytes hash to it. A file is written once, atomically, under
//! its own name and never replaced in place; after each accepted swap the store keeps the files
//! of the [`STORE_KEEP`] newest accepted policies of that role and removes the older ones. A
//! symbolic link in the store is never followed. Files named `<role>-<8 hex digits>.policy`
//! (the CRC-32 names of earlier versions) are refused, with the advice to remove them.
use std::path::{Path, PathBuf};

use msgs::policy::{self, Role, TrustError};

use super::record::{hex, parse_digest, sha256, CheckedRecord, Digest, RecordError};
use crate::core::policy::{LoadError, SatelliteMlp, TetherMlp};
use crate::core::AnyPolicy;
use crate::keys::Trust;
use crate::Controller;

/// How many accepted policies of each role a store keeps: after each accepted swap, the files
/// of that role's `STORE_KEEP` newest accepted policies (the one just accepted included) stay
/// and every other file of that role is removed. A restarted controller whose newest stored
/// file is refused can so fall back as far as the `STORE_KEEP`-th newest accepted policy.
pub const STORE_KEEP: usize = 4;

/// The file a policy store keeps for the `role` policy whose bytes have the SHA-256 `digest`:
/// `<dir>/<role>-<64 hex digits>.policy`.
pub fn store_path(dir: &Path, role: Role, digest: &Digest) -> PathBuf {
    dir.join(format!("{}-{}.policy", role.name(), hex(digest)))
}

/// What a name in a store stands for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StoreName {
    /// `<role>-<64 hex digits>.policy`, as [`store_path`] writes it.
    Digest(Role, Digest),
    /// `<role>-<8 hex digits>.policy`: the CRC-32 name of earlier versions.
    Crc(Role, u32),
}

/// The role and digest a store file's name gives; `None` for any other name.
pub fn parse_store_name(name: &str) -> Option<StoreName> {
    let (role, tail) = name.strip_suffix(".policy")?.split_once('-')?;
    let role = Role::from_name(role)?;
    if let Some(d) = parse_digest(tail) {
        return Some(StoreName::Digest(role, d));
    }
    let crc = tail.len() == 8
        && tail
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
    crc.then(|| u32::from_str_radix(tail, 16).ok())
        .flatten()
        .map(|h| StoreName::Crc(role, h))
}

/// The role whose files a name in a store stands for: `<role>.policy` or `<role>-*.policy`
/// (the store's own names, and any other a `role` policy file may have been given there).
fn role_of_name(name: &str) -> Option<Role> {
    let stem = name.strip_suffix(".policy")?;
    Role::ALL.into_iter().find(|r| {
        stem.strip_prefix(r.name())
            .is_some_and(|rest| rest.is_empty() || rest.starts_with('-'))
    })
}

/// Every entry of the store `dir` that stands for a policy file (see [`role_of_name`]), by
/// name; none when the folder cannot be read (it does not exist yet).
fn store_entries(dir: &Path) -> Vec<(String, Role, PathBuf)> {
    let mut v: Vec<_> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let name = e.file_name().into_string().ok()?;
            let role = role_of_name(&name)?;
            Some((name, role, e.path()))
        })
        .collect();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

/// Writes the accepted `role` policy `bytes` into the store `dir` under its own name (its
/// SHA-256), atomically: a crash leaves no file or the whole one. Returns its path.
pub(super) fn store_policy(dir: &Path, role: Role, bytes: &[u8]) -> std::io::Result<PathBuf> {
    let path = store_path(dir, role, &sha256(bytes));
    msgs::file::write_atomic(&path, bytes)?;
    Ok(path)
}

/// Removes from the store `dir` every file of `role` with a store name whose digest is not in
/// `keep` (an older accepted policy, or a file a crash left before the swap record listed it);
/// returns the files removed. Files of other names (the CRC-32 names of earlier versions
/// included) are left alone.
pub(super) fn prune_store(
    dir: &Path,
    role: Role,
    keep: &[Digest],
) -> std::io::Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    for (name, _, path) in store_entries(dir) {
        match parse_store_name(&name) {
            Some(StoreName::Digest(r, d)) if r == role && !keep.contains(&d) => {
                std::fs::remove_file(&path)?;
                removed.push(path);
            }
            _ => {}
        }
    }
    Ok(removed)
}

/// The newest accepted policies of each role, as a store keeps them ([`STORE_KEEP`] a role,
/// newest last).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub(super) struct Kept {
    digests: [Vec<Digest>; 2],
}

impl Kept {
    /// What a store keeps after the accepted swaps of `record`.
    pub(super) fn from_record(record: &CheckedRecord) -> Kept {
        let mut k = Kept::default();
        for s in record.accepted() {
            if let Some(role) = s.role {
                k.accept(role, s.digest);
            }
        }
        k
    }

    /// Notes that `role` accepted the policy of digest `digest` (again, when it was accepted
    /// before: it becomes the newest); returns the digests the store keeps for `role`.
    pub(super) fn accept(&mut self, role: Role, digest: Digest) -> &[Digest] {
        let v = &mut self.digests[Role::ALL.iter().position(|&r| r == role).unwrap_or(0)];
        v.retain(|&d| d != digest);
        v.push(digest);
        if v.len() > STORE_KEEP {
            v.drain(..v.len() - STORE_KEEP);
        }
        &v[..]
    }
}

/// One swap a swap record lists as accepted, on a line its tag vouches for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AcceptedSwap {
    pub role: Role,
    /// Its policy hash (CRC-32), as the trace prints it.
    pub hash: u32,
    /// The SHA-256 of its file: its name in the store.
    pub digest: Digest,
    /// Its signature's counter (a controller with `--trust`), `None` when unsigned.
    pub counter: Option<u64>,
}

/// Every swap `record` lists as accepted, in order.
pub fn accepted_swaps(record: &CheckedRecord) -> Vec<AcceptedSwap> {
    record
        .accepted()
        .filter_map(|r| {
            Some(AcceptedSwap {
                role: r.role?,
                hash: r.hash,
                digest: r.digest,
                counter: r.signature.counter,
            })
        })
        .collect()
}

/// Why a restarted controller has no swap record to resume from.
#[derive(Debug, Clone, Copy)]
pub enum NoRecord<'a> {
    /// No `--swap-record` was given.
    NotGiven,
    /// It could not be read.
    Unreadable(&'a RecordError),
}

/// Why a file of the policy store is not resumed. Each says what was wrong and what to do.
#[derive(Debug)]
pub enum StoredRefusal {
    /// The file this run stored for an accepted swap is gone.
    Missing,
    /// A symbolic link sits at a name of the store.
    Link,
    /// It cannot be read with the bound (a FIFO, a device, a huge file, ...).
    Unreadable(msgs::file::ReadError),
    /// Its bytes do not hash to the SHA-256 the record lists (and its name says).
    Digest { found: Digest, want: Digest },
    /// It does not decode or load.
    Load(LoadError),
    /// Its signature does not verify with the trusted key, for its role.
    Signature(TrustError),
    /// Its counter is not the one the record lists for that swap.
    Counter {
        role: Role,
        found: u64,
        want: u64,
        hash: u32,
    },
    /// No accepted swap of this run, on a record line that verifies, names it.
    Unlisted { role: Role, digest: Digest },
    /// A CRC-32 name of earlier versions.
    CrcName,
    /// No swap record was given (`--swap-record`): nothing can be checked.
    NoRecordGiven,
    /// The swap record cannot be read (its error's text): nothing can be checked.
    RecordUnreadable { error: String },
}

impl std::fmt::Display for StoredRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StoredRefusal::Missing => f.write_str("the file this run stored for it is missing"),
            StoredRefusal::Link => f.write_str(
                "it is a symbolic link, which the store never follows (its controller writes \
                 only files there); remove the link",
            ),
            StoredRefusal::Unreadable(e) => write!(f, "{e}"),
            StoredRefusal::Digest { found, want } => write!(
                f,
                "its SHA-256 {} is not {}, that of the policy this run accepted and stored \
                 under this name: the file changed after it was stored",
                hex(found),
                hex(want)
            ),
            StoredRefusal::Load(e) => write!(f, "it does not load: {e}"),
            StoredRefusal::Signature(e) => write!(f, "its signature does not verify: {e}"),
            StoredRefusal::Counter {
                role,
                found,
                want,
                hash,
            } if found < want => write!(
                f,
                "its signature counter {found} is below {want}, the counter of the {} swap \
                 this run accepted as {hash:08x}: an older signed file put in its place",
                role.name()
            ),
            StoredRefusal::Counter {
                role,
                found,
                want,
                hash,
            } => write!(
                f,
                "its signature counter {found} is not {want}, the counter of the {} swap this \
                 run accepted as {hash:08x}: another signed file put in its place",
                role.name()
            ),
            StoredRefusal::Unlisted { role, digest } => write!(
                f,
                "its SHA-256 {} is not that of a {} swap accepted in this run (on a swap \
                 record line whose tag verifies)",
                hex(digest),
                role.name()
            ),
            StoredRefusal::CrcName => f.write_str(
                "it is named by a CRC-32, as stores of earlier versions were; stores are named \
                 by SHA-256 now and it is not resumed: remove it (push the policy again if it \
                 should fly)",
            ),
            StoredRefusal::NoRecordGiven => f.write_str(
                "no swap record (--swap-record) names the policies accepted in this run",
            ),
            StoredRefusal::RecordUnreadable { error } => f.write_str(error),
        }
    }
}

/// What became of one stored file at start.
#[derive(Debug, Clone, PartialEq)]
pub struct Resumed {
    pub role: Role,
    /// The file's policy hash, when it has one.
    pub hash: Option<u32>,
    /// True when it flies now; false when refused.
    pub resumed: bool,
    /// One line for the log, as `sil run` reads it back: `policy store: resumed|refused
    /// <role> policy <hash, or -------- when the file has none> from <path> (<why>)...`.
    pub line: String,
}

/// Reads the store file `path` with the bound, never through a link.
fn read_stored(path: &Path) -> Result<Vec<u8>, StoredRefusal> {
    match std::fs::symlink_metadata(path) {
        Ok(m) if m.file_type().is_symlink() => return Err(StoredRefusal::Link),
        _ => {}
    }
    msgs::file::read_bounded_nofollow(path, policy::MAX_FILE_LEN as u64).map_err(|e| match e {
        msgs::file::ReadError::Link { .. } => StoredRefusal::Link,
        e => StoredRefusal::Unreadable(e),
    })
}

/// Reads, checks and loads the stored file `path` of the accepted swap `swap`: it must be a
/// file (not a link), read with the bound, (with `trust`) carry a signature of the trusted key
/// for its role with the counter the record lists for that swap, hash to the swap's SHA-256
/// (the whole digest), and load. Returns the policy and its signature's counter, or the file's hash (when it has
/// one) and why it is refused.
fn check_stored(
    path: &Path,
    swap: &AcceptedSwap,
    trust: Option<&Trust>,
) -> Result<(AnyPolicy, Option<u64>), (Option<u32>, StoredRefusal)> {
    let role = swap.role;
    let bytes = read_stored(path).map_err(|e| (None, e))?;
    let hash = policy::file_hash(&bytes);
    let mut counter = None;
    if let Some(t) = trust {
        let view = policy::decode_for(&bytes, role)
            .map_err(|e| (hash, StoredRefusal::Load(LoadError::Decode(e))))?;
        let c = t
            .check_signature(&view)
            .map_err(|e| (hash, StoredRefusal::Signature(e)))?;
        match swap.counter {
            Some(want) if c != want => {
                return Err((
                    hash,
                    StoredRefusal::Counter {
                        role,
                        found: c,
                        want,
                        hash: swap.hash,
                    },
                ))
            }
            _ => counter = Some(c),
        }
    }
    let found = sha256(&bytes);
    if found != swap.digest {
        return Err((
            hash,
            StoredRefusal::Digest {
                found,
                want: swap.digest,
            },
        ));
    }
    let loaded = match role {
        Role::Tether => {
            let mut m = TetherMlp::boxed();
            m.load_bytes(&bytes).map(|_| AnyPolicy::Tether(m))
        }
        Role::Satellite => {
            let mut m = SatelliteMlp::boxed();
            m.load_bytes(&bytes).map(|_| AnyPolicy::Satellite(m))
        }
    };
    loaded
        .map(|p| (p, counter))
        .map_err(|e| (hash, StoredRefusal::Load(e)))
}

/// Activates in `controller`, for each level, the newest policy of this run whose stored file
/// is good, and says what became of each file on the way.
///
/// For each role, the swaps `record` lists as accepted (by an earlier controller of this run,
/// before a crash), on lines whose tag verifies under the run's record key, are walked from the
/// newest to the oldest, each policy once: the first whose stored file ([`store_path`]) is a
/// file (a symbolic link is refused, never followed), reads with the bound
/// ([`policy::MAX_FILE_LEN`], without blocking: a FIFO, a device or an oversized file is
/// refused before a byte is read), hashes to the SHA-256 the record lists and loads is resumed.
/// Each one refused on the way is reported (a missing file too, among the [`STORE_KEEP`]
/// newest, which the store keeps). Only when none is good does the policy already active for
/// that level (the start policy) keep flying. Every other file of the store (one no verified
/// accepted swap lists: put there by anyone else, named on a record line someone edited, or
/// left by a crash between the store and the record) is refused and left alone. Without a
/// record nothing can be checked and every stored file is refused.
///
/// With `trust` (`controller run --trust`) each stored file's signature is verified again
/// (trusted key, its own role) and its counter must be the one the record lists for that swap:
/// a stored file replaced by another signed one (an older one included) while the controller
/// was down is refused with the reason, and the walk goes on to the next older accepted
/// policy. `trust` then holds, per role, at least the highest counter the record lists as
/// accepted, so that a restarted controller still refuses a push of anything older, even when
/// it resumed an older accepted policy.
pub fn resume_from_store(
    controller: &mut Controller,
    dir: &Path,
    record: Result<&CheckedRecord, NoRecord<'_>>,
    mut trust: Option<&mut Trust>,
) -> Vec<Resumed> {
    let mut out = Vec::new();
    let accepted = record.map(accepted_swaps);
    if let (Some(t), Ok(a)) = (trust.as_deref_mut(), &accepted) {
        for s in a {
            if let Some(c) = s.counter {
                t.accept(s.role, c);
            }
        }
    }
    let entries = store_entries(dir);
    let shown = |h: Option<u32>| h.map_or_else(|| "--------".to_string(), |h| format!("{h:08x}"));
    for role in Role::ALL {
        let (refused, resumed) = match &accepted {
            Ok(a) => resume_role(controller, dir, role, a, trust.as_deref_mut()),
            Err(_) => (Vec::new(), None),
        };
        let unlisted = unlisted_files(&entries, role, &accepted);
        let then = match &resumed {
            Some(r) => format!("{} policy {:08x} from the store flies", role.name(), r.hash),
            None => "the start policy flies".to_string(),
        };
        let refusal = |(hash, path, why): Refused| Resumed {
            role,
            hash,
            resumed: false,
            line: format!(
                "policy store: refused {} policy {} from {} ({why}); {then}",
                role.name(),
                shown(hash),
                path.display()
            ),
        };
        out.extend(refused.into_iter().map(&refusal));
        if let Some(r) = resumed {
            out.push(Resumed {
                role,
                hash: Some(r.hash),
                resumed: true,
                line: format!(
                    "policy store: resumed {} policy {:08x} from {} (accepted in this run \
                     before a restart{}{}; it replaces the start policy)",
                    role.name(),
                    r.hash,
                    r.path.display(),
                    r.signed,
                    r.fallback
                ),
            });
        }
        out.extend(unlisted.into_iter().map(&refusal));
    }
    out
}

/// A stored file refused at start: its hash (when it has one), its path and why.
type Refused = (Option<u32>, PathBuf, StoredRefusal);

/// The stored file a role resumed, and what its log line adds.
struct Flying {
    hash: u32,
    path: PathBuf,
    /// `, signature of key K verified, counter N` (with a trusted key), else empty.
    signed: String,
    /// How many newer accepted files were refused before it, else empty.
    fallback: String,
}

/// Walks the `role` swaps of `accepted` from the newest, each policy once, and activates the
/// first whose stored file is good; returns those refused on the way and the one resumed.
fn resume_role(
    controller: &mut Controller,
    dir: &Path,
    role: Role,
    accepted: &[AcceptedSwap],
    mut trust: Option<&mut Trust>,
) -> (Vec<Refused>, Option<Flying>) {
    // Newest first, each policy once (a policy accepted twice is one file).
    let mut walk: Vec<AcceptedSwap> = Vec::new();
    for s in accepted.iter().rev().filter(|s| s.role == role) {
        if !walk.iter().any(|w| w.digest == s.digest) {
            walk.push(*s);
        }
    }
    let mut refused: Vec<Refused> = Vec::new();
    for (rank, s) in walk.iter().enumerate() {
        let path = store_path(dir, role, &s.digest);
        if std::fs::symlink_metadata(&path).is_err() {
            // Older ones than the store keeps were removed on purpose.
            if rank < STORE_KEEP {
                refused.push((Some(s.hash), path, StoredRefusal::Missing));
            }
            continue;
        }
        match check_stored(&path, s, trust.as_deref()) {
            Ok((p, counter)) => {
                controller.activate(p);
                let signed = match (counter, trust.as_deref_mut()) {
                    (Some(c), Some(t)) => {
                        t.accept(role, c);
                        format!(", signature of key {} verified, counter {c}", t.key_id())
                    }
                    _ => String::new(),
                };
                let fallback = match refused.len() {
                    0 => String::new(),
                    n => format!(
                        ", the newest accepted {} policy whose stored file is good: {n} newer \
                         refused",
                        role.name()
                    ),
                };
                let flying = Flying {
                    hash: s.hash,
                    path,
                    signed,
                    fallback,
                };
                return (refused, Some(flying));
            }
            Err((hash, why)) => refused.push((hash, path, why)),
        }
    }
    (refused, None)
}

/// Every `role` file of the store that no accepted swap of `accepted` lists, and why it is
/// refused (all of them when there is no record).
fn unlisted_files(
    entries: &[(String, Role, PathBuf)],
    role: Role,
    accepted: &Result<Vec<AcceptedSwap>, NoRecord<'_>>,
) -> Vec<Refused> {
    let mut unlisted = Vec::new();
    for (name, _, path) in entries.iter().filter(|(_, r, _)| *r == role) {
        let parsed = parse_store_name(name);
        let listed = match parsed {
            Some(StoreName::Digest(_, d)) => accepted
                .iter()
                .flatten()
                .any(|s| (s.role, s.digest) == (role, d)),
            _ => false,
        };
        if listed {
            continue;
        }
        let (hash, why) = match read_stored(path) {
            Err(e) => (None, e),
            Ok(b) => {
                let hash = policy::file_hash(&b);
                let why = match (accepted, parsed) {
                    (_, Some(StoreName::Crc(..))) => StoredRefusal::CrcName,
                    (Err(NoRecord::NotGiven), _) => StoredRefusal::NoRecordGiven,
                    (Err(NoRecord::Unreadable(e)), _) => StoredRefusal::RecordUnreadable {
                        error: e.to_string(),
                    },
                    (Ok(_), _) => StoredRefusal::Unlisted {
                        role,
                        digest: sha256(&b),
                    },
                };
                (hash, why)
            }
        };
        unlisted.push((hash, path.clone(), why));
    }
    unlisted
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy_cli::{init_policy, InitOptions};
    use crate::swap::record::{read_record, RecordKey, RecordWriter, SwapRecord};
    use crate::{ControllerConfig, Gains, Mode, ReferenceParams};

    fn accepted(role: Role, bytes: &[u8]) -> SwapRecord {
        SwapRecord {
            at_step: 3,
            role: Some(role),
            hash: policy::file_hash(bytes).unwrap(),
            digest: sha256(bytes),
            accepted: true,
            reason: String::new(),
            signature: Default::default(),
        }
    }

    /// Appends `lines` to the record `path` as a controller of the run of `key` does.
    fn write_record(path: &Path, key: &RecordKey, lines: &[SwapRecord]) {
        let read = read_record(path, Some(key)).unwrap();
        let mut w = RecordWriter::open(path, key.clone(), &read).unwrap();
        for l in lines {
            w.append(l).unwrap();
        }
    }

    /// The record `path` as a restarted controller of the run of `key` reads it.
    fn checked(path: &Path, key: &RecordKey) -> CheckedRecord {
        read_record(path, Some(key)).unwrap()
    }

    fn pol(role: Role, seed: u64) -> Vec<u8> {
        init_policy(&InitOptions::new(role, seed)).unwrap()
    }

    fn hash(bytes: &[u8]) -> u32 {
        policy::file_hash(bytes).unwrap()
    }

    fn controller() -> Controller {
        Controller::new(ControllerConfig {
            mode: Mode::Pd,
            gains: Gains::default(),
            reference: ReferenceParams::default(),
            estimator: None,
        })
    }

    /// A controller flying `start` for the tether, and the start policy's hash.
    fn started_with(start: &[u8]) -> (Controller, u32) {
        let mut c = controller();
        let mut m = TetherMlp::boxed();
        let h = m.load_bytes(start).unwrap();
        c.activate(AnyPolicy::Tether(m));
        (c, h)
    }

    fn fresh_dir(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ttfs-store-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    /// Stores `bytes` as the loader does after an accepted swap.
    fn store(dir: &Path, kept: &mut Kept, role: Role, bytes: &[u8]) {
        store_policy(dir, role, bytes).unwrap();
        let keep = kept.accept(role, sha256(bytes)).to_vec();
        prune_store(dir, role, &keep).unwrap();
    }

    fn name(role: Role, bytes: &[u8]) -> String {
        format!("{}-{}.policy", role.name(), hex(&sha256(bytes)))
    }

    #[test]
    fn a_store_file_is_named_by_its_role_and_sha256() {
        let d = sha256(b"x");
        let p = store_path(Path::new("s"), Role::Tether, &d);
        assert_eq!(p, Path::new("s").join(format!("tether-{}.policy", hex(&d))));
        assert_eq!(
            parse_store_name(&format!("satellite-{}.policy", hex(&d))),
            Some(StoreName::Digest(Role::Satellite, d))
        );
        // The CRC-32 names of earlier versions are told apart, to be refused with advice.
        assert_eq!(
            parse_store_name("tether-00ab12cd.policy"),
            Some(StoreName::Crc(Role::Tether, 0x00ab_12cd))
        );
        for other in [
            "tether.policy",
            "tether-00AB12CD.policy",
            "tether-0ab12cd.policy",
            "tether-00ab12cd.pol",
            "reel-00ab12cd.policy",
            ".tether-00ab12cd.policy.tmp",
            &format!("tether-{}.policy", hex(&d).to_uppercase()),
            &format!("tether-{}.policy", &hex(&d)[..63]),
        ] {
            assert_eq!(parse_store_name(other), None, "{other}");
        }
        assert_eq!(role_of_name("tether.policy"), Some(Role::Tether));
        assert_eq!(role_of_name("satellite-x.policy"), Some(Role::Satellite));
        assert_eq!(role_of_name("tethers.policy"), None);
        assert_eq!(role_of_name(".tether-00ab12cd.policy.tmp"), None);
    }

    #[test]
    fn a_policy_store_resumes_only_what_this_run_accepted_and_reports_the_rest() {
        let dir = fresh_dir("accepted");
        let record = dir.join("policy-swaps.jsonl");
        let store_dir = dir.join("store");
        let mut kept = Kept::default();
        let (start_t, older_s, stored_s) = (
            pol(Role::Tether, 3),
            pol(Role::Satellite, 5),
            pol(Role::Satellite, 4),
        );
        std::fs::create_dir_all(&store_dir).unwrap();
        store(&store_dir, &mut kept, Role::Satellite, &older_s);
        store(&store_dir, &mut kept, Role::Satellite, &stored_s);
        // A valid tether policy that no swap of this run accepted, under a store name; the
        // record lists another, whose file is missing.
        let foreign = pol(Role::Tether, 6);
        std::fs::write(
            store_path(&store_dir, Role::Tether, &sha256(&foreign)),
            &foreign,
        )
        .unwrap();
        let listed_t = pol(Role::Tether, 7);
        let rejected = SwapRecord {
            accepted: false,
            reason: "x".into(),
            ..Default::default()
        };
        let key = RecordKey::generate().unwrap();
        write_record(
            &record,
            &key,
            &[
                accepted(Role::Satellite, &older_s),
                accepted(Role::Satellite, &stored_s),
                accepted(Role::Tether, &listed_t),
                rejected,
            ],
        );
        let mut f = std::fs::OpenOptions::new()
            .append(true)
            .open(&record)
            .unwrap();
        // A torn last line.
        std::io::Write::write_all(&mut f, b"{\"at_step\":9,\"role\":\"tether\",\"hash\":\"")
            .unwrap();
        let (mut c, start_hash) = started_with(&start_t);
        let rec = checked(&record, &key);
        let got = resume_from_store(&mut c, &store_dir, Ok(&rec), None);
        let lines: Vec<&str> = got.iter().map(|r| r.line.as_str()).collect();
        assert_eq!(got.len(), 3, "{lines:#?}");
        let (missing, foreign_r, sat) = (&got[0], &got[1], &got[2]);
        assert!(
            !missing.resumed && missing.hash == Some(hash(&listed_t)),
            "{lines:#?}"
        );
        assert!(missing.line.contains("is missing"), "{lines:#?}");
        assert!(
            !foreign_r.resumed && foreign_r.hash == Some(hash(&foreign)),
            "{lines:#?}"
        );
        assert!(
            foreign_r.line.starts_with(&format!(
                "policy store: refused tether policy {:08x} from ",
                hash(&foreign)
            )) && foreign_r
                .line
                .contains("not that of a tether swap accepted")
                && foreign_r.line.ends_with("; the start policy flies"),
            "{lines:#?}"
        );
        assert!(sat.resumed && sat.role == Role::Satellite, "{lines:#?}");
        assert!(
            sat.line.starts_with(&format!(
                "policy store: resumed satellite policy {:08x} from ",
                hash(&stored_s)
            )),
            "{lines:#?}"
        );
        assert_eq!(c.tether_policy().unwrap().hash(), start_hash);
        assert_eq!(c.satellite_policy().unwrap().hash(), hash(&stored_s));
        // Without a record nothing is resumed and every stored file is refused.
        let mut fresh = controller();
        let got = resume_from_store(&mut fresh, &store_dir, Err(NoRecord::NotGiven), None);
        assert_eq!(got.len(), 3, "{got:#?}");
        assert!(got.iter().all(|r| !r.resumed), "{got:?}");
        assert!(fresh.satellite_policy().is_none());
        // A FIFO in the store, at the name of a listed swap, is refused at once, not waited on.
        assert!(std::process::Command::new("mkfifo")
            .arg(store_path(&store_dir, Role::Tether, &sha256(&listed_t)))
            .status()
            .unwrap()
            .success());
        let got = resume_from_store(&mut fresh, &store_dir, Ok(&rec), None);
        assert!(!got[0].resumed && got[0].line.contains("FIFO"), "{got:?}");
        // An empty store of a run that accepted nothing changes nothing and says nothing.
        let (empty, none) = (dir.join("empty"), dir.join("none.jsonl"));
        let none = checked(&none, &key);
        assert!(resume_from_store(&mut c, &empty, Ok(&none), None).is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_restart_falls_back_to_the_newest_accepted_policy_whose_stored_file_is_good() {
        let dir = fresh_dir("fallback");
        let record = dir.join("policy-swaps.jsonl");
        let store_dir = dir.join("store");
        std::fs::create_dir_all(&store_dir).unwrap();
        let mut kept = Kept::default();
        let (t1, t2, t3, t4) = (
            pol(Role::Tether, 1),
            pol(Role::Tether, 2),
            pol(Role::Tether, 3),
            pol(Role::Tether, 4),
        );
        store(&store_dir, &mut kept, Role::Tether, &t2);
        store(&store_dir, &mut kept, Role::Tether, &t3);
        let key = RecordKey::generate().unwrap();
        write_record(
            &record,
            &key,
            &[accepted(Role::Tether, &t2), accepted(Role::Tether, &t3)],
        );
        // A crash between the store and the record leaves t4 stored but unlisted.
        store(&store_dir, &mut kept, Role::Tether, &t4);
        // t3's file is edited while the controller is down.
        let t3_file = store_path(&store_dir, Role::Tether, &sha256(&t3));
        let mut b = std::fs::read(&t3_file).unwrap();
        let n = b.len();
        b[n / 2] ^= 0x01;
        std::fs::write(&t3_file, &b).unwrap();

        let (mut c, _) = started_with(&t1);
        let rec = checked(&record, &key);
        let got = resume_from_store(&mut c, &store_dir, Ok(&rec), None);
        let lines: Vec<&str> = got.iter().map(|r| r.line.as_str()).collect();
        assert_eq!(got.len(), 3, "{lines:#?}");
        let then = format!("; tether policy {:08x} from the store flies", hash(&t2));
        assert!(
            !got[0].resumed
                && got[0].line.starts_with(&format!(
                    "policy store: refused tether policy {:08x} from {} (its SHA-256 {} ",
                    policy::file_hash(&b).unwrap(),
                    t3_file.display(),
                    hex(&sha256(&b))
                ))
                && got[0]
                    .line
                    .contains(&format!("is not {}", hex(&sha256(&t3))))
                && got[0].line.ends_with(&then),
            "{lines:#?}"
        );
        assert!(
            got[1].resumed && got[1].hash == Some(hash(&t2)),
            "{lines:#?}"
        );
        assert!(got[1].line.contains("1 newer refused"), "{lines:#?}");
        assert!(
            !got[2].resumed
                && got[2].hash == Some(hash(&t4))
                && got[2].line.contains("not that of a tether swap accepted")
                && got[2].line.ends_with(&then),
            "{lines:#?}"
        );
        assert_eq!(c.tether_policy().unwrap().hash(), hash(&t2));
        // When no accepted file is good, the start policy flies.
        std::fs::remove_file(store_path(&store_dir, Role::Tether, &sha256(&t2))).unwrap();
        let (mut c, start) = started_with(&t1);
        let got = resume_from_store(&mut c, &store_dir, Ok(&rec), None);
        assert!(got.iter().all(|r| !r.resumed), "{got:#?}");
        assert!(got[1].line.contains("is missing"), "{got:#?}");
        assert!(
            got.iter()
                .all(|r| r.line.ends_with("; the start policy flies")),
            "{got:#?}"
        );
        assert_eq!(c.tether_policy().unwrap().hash(), start);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_store_keeps_at_most_the_bound_of_files_per_role() {
        let dir = fresh_dir("bound");
        let mut kept = Kept::default();
        let sat = pol(Role::Satellite, 100);
        store(&dir, &mut kept, Role::Satellite, &sat);
        // A file of another name is not the store's, and is left alone.
        std::fs::write(dir.join("notes.txt"), "x").unwrap();
        let tether: Vec<Vec<u8>> = (0..STORE_KEEP as u64 + 3)
            .map(|s| pol(Role::Tether, s))
            .collect();
        for (k, t) in tether.iter().enumerate() {
            store(&dir, &mut kept, Role::Tether, t);
            // Accepting an older one again makes it the newest, not a second file.
            if k == 2 {
                store(&dir, &mut kept, Role::Tether, &tether[0]);
            }
            let mut names: Vec<String> = std::fs::read_dir(&dir)
                .unwrap()
                .map(|e| e.unwrap().file_name().into_string().unwrap())
                .filter(|n| n.starts_with("tether"))
                .collect();
            names.sort();
            assert!(names.len() <= STORE_KEEP, "{names:?}");
            assert!(names.contains(&name(Role::Tether, t)), "{names:?}");
        }
        let mut want: Vec<String> = tether[tether.len() - STORE_KEEP..]
            .iter()
            .map(|t| name(Role::Tether, t))
            .collect();
        want.sort();
        let mut left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        let mut all = want.clone();
        all.push(name(Role::Satellite, &sat));
        all.push("notes.txt".into());
        all.sort();
        assert_eq!(
            left, all,
            "the newest {STORE_KEEP} tether files, the satellite one"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// `bytes` with the low bytes of its last weights changed so that its CRC-32 (its policy
    /// hash) becomes `target`: CRC-32 is affine over GF(2), so flipping a set of bits moves
    /// the CRC by the XOR of what each bit alone moves it by, and 48 bits give a solution.
    fn forge_crc(bytes: &[u8], target: u32) -> Vec<u8> {
        let n = bytes.len();
        // The least significant byte of each of the last 6 weights (f32, little-endian; the
        // weights end where the CRC begins).
        let bits: Vec<(usize, u8)> = (0..6)
            .flat_map(|k| (0..8).map(move |b| (n - 8 - 4 * k, 1u8 << b)))
            .collect();
        let base = hash(bytes);
        let effect: Vec<u32> = bits
            .iter()
            .map(|&(at, m)| {
                let mut b = bytes.to_vec();
                b[at] ^= m;
                hash(&b) ^ base
            })
            .collect();
        // Gaussian elimination over GF(2): rows are the bits' effects, with the set of bits
        // each row stands for.
        let mut rows: Vec<(u32, u64)> = effect
            .iter()
            .enumerate()
            .map(|(i, &e)| (e, 1u64 << i))
            .collect();
        let mut want = base ^ target;
        let mut chosen = 0u64;
        for bit in (0..32).rev() {
            let Some(p) = rows.iter().position(|r| r.0 >> bit & 1 == 1) else {
                continue;
            };
            let pivot = rows.swap_remove(p);
            for r in rows.iter_mut() {
                if r.0 >> bit & 1 == 1 {
                    r.0 ^= pivot.0;
                    r.1 ^= pivot.1;
                }
            }
            if want >> bit & 1 == 1 {
                want ^= pivot.0;
                chosen ^= pivot.1;
            }
        }
        assert_eq!(want, 0, "the chosen bits do not span CRC-32");
        let mut out = bytes.to_vec();
        for (i, &(at, m)) in bits.iter().enumerate() {
            if chosen >> i & 1 == 1 {
                out[at] ^= m;
            }
        }
        // The file's own CRC, made good.
        out[n - 4..].copy_from_slice(&target.to_le_bytes());
        out
    }

    /// The forgery that CRC-32 names allowed: another policy made to the accepted one's CRC-32
    /// (so to its policy hash, its old store name and the record's `hash`), put in its place.
    /// Its SHA-256 differs, and it is refused, under either name.
    #[test]
    fn a_policy_forged_to_the_accepted_ones_crc_is_not_resumed() {
        let dir = fresh_dir("forged");
        let record = dir.join("policy-swaps.jsonl");
        let store_dir = dir.join("store");
        std::fs::create_dir_all(&store_dir).unwrap();
        let (t1, t2, other) = (
            pol(Role::Tether, 1),
            pol(Role::Tether, 2),
            pol(Role::Tether, 9),
        );
        let forged = forge_crc(&other, hash(&t2));
        assert_eq!(hash(&forged), hash(&t2), "a CRC-32 forgery");
        assert_ne!(forged, t2);
        let mut m = TetherMlp::boxed();
        assert_eq!(
            m.load_bytes(&forged),
            Ok(hash(&t2)),
            "it loads as t2's hash"
        );
        let mut kept = Kept::default();
        store(&store_dir, &mut kept, Role::Tether, &t2);
        let key = RecordKey::generate().unwrap();
        write_record(&record, &key, &[accepted(Role::Tether, &t2)]);
        // In place of t2's file, and under its own store name.
        let t2_file = store_path(&store_dir, Role::Tether, &sha256(&t2));
        std::fs::write(&t2_file, &forged).unwrap();
        std::fs::write(
            store_path(&store_dir, Role::Tether, &sha256(&forged)),
            &forged,
        )
        .unwrap();
        let (mut c, start) = started_with(&t1);
        let got = resume_from_store(&mut c, &store_dir, Ok(&checked(&record, &key)), None);
        let lines: Vec<&str> = got.iter().map(|r| r.line.as_str()).collect();
        assert_eq!(got.len(), 2, "{lines:#?}");
        assert!(got.iter().all(|r| !r.resumed), "{lines:#?}");
        assert!(
            lines[0].contains(&format!(
                "its SHA-256 {} is not {}",
                hex(&sha256(&forged)),
                hex(&sha256(&t2))
            )),
            "{lines:#?}"
        );
        assert!(lines[1].contains("is not that of a tether swap accepted in this run"));
        assert_eq!(c.tether_policy().unwrap().hash(), start);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// A symbolic link in the store, at the name of an accepted policy and pointing to an
    /// identical file, is refused and never followed; so is a link under any other name.
    #[test]
    fn a_link_in_the_store_is_refused_even_to_an_identical_file() {
        let dir = fresh_dir("link");
        let record = dir.join("policy-swaps.jsonl");
        let store_dir = dir.join("store");
        std::fs::create_dir_all(&store_dir).unwrap();
        let (t1, t2, t3) = (
            pol(Role::Tether, 1),
            pol(Role::Tether, 2),
            pol(Role::Tether, 3),
        );
        let mut kept = Kept::default();
        store(&store_dir, &mut kept, Role::Tether, &t2);
        let key = RecordKey::generate().unwrap();
        write_record(
            &record,
            &key,
            &[accepted(Role::Tether, &t2), accepted(Role::Tether, &t3)],
        );
        let copy = dir.join("t3-elsewhere.policy");
        std::fs::write(&copy, &t3).unwrap();
        let t3_file = store_path(&store_dir, Role::Tether, &sha256(&t3));
        std::os::unix::fs::symlink(&copy, &t3_file).unwrap();
        std::os::unix::fs::symlink(&copy, store_dir.join("tether-extra.policy")).unwrap();
        let (mut c, _) = started_with(&t1);
        let got = resume_from_store(&mut c, &store_dir, Ok(&checked(&record, &key)), None);
        let lines: Vec<&str> = got.iter().map(|r| r.line.as_str()).collect();
        assert_eq!(got.len(), 3, "{lines:#?}");
        assert_eq!(
            lines[0],
            format!(
                "policy store: refused tether policy -------- from {} (it is a symbolic link, \
                 which the store never follows (its controller writes only files there); \
                 remove the link); tether policy {:08x} from the store flies",
                t3_file.display(),
                hash(&t2)
            )
        );
        assert!(
            got[1].resumed && got[1].hash == Some(hash(&t2)),
            "{lines:#?}"
        );
        assert!(lines[2].contains("symbolic link"), "{lines:#?}");
        assert_eq!(c.tether_policy().unwrap().hash(), hash(&t2));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The record-edit attack: the record's newest accepted line is rewritten to name an
    /// older signed policy this run never received, and that file is put in the store under
    /// the name the line gives it. Its signature verifies and its counter is the one the edited
    /// line lists, but the line's tag does not verify, so it is not resumed; nor is the policy
    /// the line named before (its line is gone). The controller flies the newest policy it
    /// truly accepted whose line and file are intact.
    #[test]
    fn an_edited_record_line_cannot_make_a_restart_resume_a_policy_never_received() {
        let dir = fresh_dir("edited-record");
        let record = dir.join("policy-swaps.jsonl");
        let store_dir = dir.join("store");
        std::fs::create_dir_all(&store_dir).unwrap();
        let secret = [7u8; 32];
        let signed = |seed: u64, counter: u64| {
            policy::sign(&pol(Role::Tether, seed), Role::Tether, counter, &secret).unwrap()
        };
        let (t0, t1, t2, t3) = (signed(10, 1), signed(11, 2), signed(12, 3), signed(13, 4));
        let verified = |bytes: &[u8], counter: u64| SwapRecord {
            signature: crate::keys::SignatureNote {
                status: "verified".into(),
                signer: None,
                counter: Some(counter),
            },
            ..accepted(Role::Tether, bytes)
        };
        let mut kept = Kept::default();
        store(&store_dir, &mut kept, Role::Tether, &t2);
        store(&store_dir, &mut kept, Role::Tether, &t3);
        let key = RecordKey::generate().unwrap();
        write_record(&record, &key, &[verified(&t2, 3), verified(&t3, 4)]);
        // The newest accepted line, rewritten to name t0 (counter 1), and t0 stored.
        let text = std::fs::read_to_string(&record).unwrap();
        let forged = text
            .replace(&format!("{:08x}", hash(&t3)), &format!("{:08x}", hash(&t0)))
            .replace(&hex(&sha256(&t3)), &hex(&sha256(&t0)))
            .replace("\"counter\":4", "\"counter\":1");
        assert_ne!(forged, text);
        std::fs::write(&record, &forged).unwrap();
        std::fs::write(store_path(&store_dir, Role::Tether, &sha256(&t0)), &t0).unwrap();
        let rec = checked(&record, &key);
        assert_eq!(rec.refused, [(2, crate::swap::record::LineRefusal::BadTag)]);
        let mut trust = Trust::new(policy::public_key(&secret));
        let (mut c, _) = started_with(&t1);
        let got = resume_from_store(&mut c, &store_dir, Ok(&rec), Some(&mut trust));
        let lines: Vec<&str> = got.iter().map(|r| r.line.as_str()).collect();
        assert_eq!(c.tether_policy().unwrap().hash(), hash(&t2), "{lines:#?}");
        let refused: Vec<&&str> = lines.iter().filter(|l| l.contains("refused")).collect();
        assert_eq!(refused.len(), 2, "t0 and t3: {lines:#?}");
        assert!(
            refused
                .iter()
                .any(|l| l.contains(&format!("tether policy {:08x}", hash(&t0)))
                    && l.contains("not that of a tether swap accepted in this run")),
            "{lines:#?}"
        );
        // Pushes stay refused down to the newest counter a verified line lists.
        assert_eq!(trust.last(Role::Tether), Some(3));
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
