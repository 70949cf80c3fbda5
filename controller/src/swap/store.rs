//! The policy store: each accepted policy's file, named by its hash, so a restarted controller
//! resumes with what was flying, or with the newest accepted policy whose file is still good.
//!
//! A store is one folder holding `<role>-<hash8>.policy` for each policy a swap accepted (the
//! hash is [`policy::file_hash`], as the trace and the swap record print it). A file is written
//! once, atomically, under its own name and never replaced in place; after each accepted swap
//! the store keeps the files of the [`STORE_KEEP`] newest accepted policies of that role and
//! removes the older ones.
use std::path::{Path, PathBuf};

use msgs::policy::{self, Role};

use crate::core::policy::{SatelliteMlp, TetherMlp};
use crate::core::AnyPolicy;
use crate::keys::Trust;
use crate::Controller;

/// How many accepted policies of each role a store keeps: after each accepted swap, the files
/// of that role's `STORE_KEEP` newest accepted policies (the one just accepted included) stay
/// and every other file of that role is removed. A restarted controller whose newest stored
/// file is refused can so fall back as far as the `STORE_KEEP`-th newest accepted policy.
pub const STORE_KEEP: usize = 4;

/// The file a policy store keeps for the `role` policy of hash `hash`:
/// `<dir>/<role>-<hash8>.policy`.
pub fn store_path(dir: &Path, role: Role, hash: u32) -> PathBuf {
    dir.join(format!("{}-{hash:08x}.policy", role.name()))
}

/// The role and hash a store file's name gives (`<role>-<hash8>.policy`, the hash in eight
/// lower-case hex digits as [`store_path`] writes it); `None` for any other name.
pub fn parse_store_name(name: &str) -> Option<(Role, u32)> {
    let (role, hash) = name.strip_suffix(".policy")?.split_once('-')?;
    let role = Role::from_name(role)?;
    let digits = hash.len() == 8
        && hash
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b));
    digits
        .then(|| u32::from_str_radix(hash, 16).ok())
        .flatten()
        .map(|h| (role, h))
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

/// Writes the accepted `role` policy `bytes` (of hash `hash`) into the store `dir` under its
/// own name, atomically: a crash leaves no file or the whole one. Returns its path.
pub(super) fn store_policy(
    dir: &Path,
    role: Role,
    hash: u32,
    bytes: &[u8],
) -> std::io::Result<PathBuf> {
    let path = store_path(dir, role, hash);
    msgs::file::write_atomic(&path, bytes)?;
    Ok(path)
}

/// Removes from the store `dir` every file of `role` with a store name whose hash is not in
/// `keep` (an older accepted policy, or a file a crash left before the swap record listed it);
/// returns the files removed. Files of other names are left alone.
pub(super) fn prune_store(dir: &Path, role: Role, keep: &[u32]) -> std::io::Result<Vec<PathBuf>> {
    let mut removed = Vec::new();
    for (name, _, path) in store_entries(dir) {
        match parse_store_name(&name) {
            Some((r, h)) if r == role && !keep.contains(&h) => {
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
    hashes: [Vec<u32>; 2],
}

impl Kept {
    /// What a store keeps after the swaps `accepted` (in the swap record's order).
    pub(super) fn from_accepted(accepted: &[AcceptedSwap]) -> Kept {
        let mut k = Kept::default();
        for s in accepted {
            k.accept(s.role, s.hash);
        }
        k
    }

    /// Notes that `role` accepted the policy of hash `hash` (again, when it was accepted
    /// before: it becomes the newest); returns the hashes the store keeps for `role`.
    pub(super) fn accept(&mut self, role: Role, hash: u32) -> &[u32] {
        let v = &mut self.hashes[Role::ALL.iter().position(|&r| r == role).unwrap_or(0)];
        v.retain(|&h| h != hash);
        v.push(hash);
        if v.len() > STORE_KEEP {
            v.drain(..v.len() - STORE_KEEP);
        }
        &v[..]
    }
}

/// Largest swap record read at start [bytes]: a record line is about 100 bytes.
pub const MAX_RECORD_LEN: u64 = 16 << 20;

/// One swap a swap record lists as accepted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AcceptedSwap {
    pub role: Role,
    pub hash: u32,
    /// Its signature's counter (a controller with `--trust`), `None` when unsigned.
    pub counter: Option<u64>,
}

/// Every swap a swap record (`--swap-record`, one JSON line per outcome as
/// [`SwapRecord::json_line`](super::record::SwapRecord::json_line) writes it) lists as
/// accepted, in order. A missing record lists none; a torn last line is skipped.
pub fn accepted_swaps(record: &std::path::Path) -> Result<Vec<AcceptedSwap>, String> {
    let text = match msgs::file::read_bounded_text(record, MAX_RECORD_LEN) {
        Ok(t) => t,
        Err(msgs::file::ReadError::Io { error, .. })
            if error.kind() == std::io::ErrorKind::NotFound =>
        {
            return Ok(Vec::new())
        }
        Err(e) => return Err(e.to_string()),
    };
    let field = |line: &str, key: &str| -> Option<String> {
        let at = line.find(&format!("\"{key}\":\""))? + key.len() + 4;
        let len = line[at..].find('"')?;
        Some(line[at..at + len].to_string())
    };
    Ok(text
        .lines()
        .filter(|l| l.ends_with('}') && field(l, "outcome").as_deref() == Some("accepted"))
        .filter_map(|l| {
            let role = match field(l, "role")?.as_str() {
                "tether" => Role::Tether,
                "satellite" => Role::Satellite,
                _ => return None,
            };
            let counter = l.rfind("\"counter\":").and_then(|at| {
                let rest = &l[at + "\"counter\":".len()..];
                let end = rest
                    .find(|c: char| !c.is_ascii_digit())
                    .unwrap_or(rest.len());
                rest[..end].parse().ok()
            });
            Some(AcceptedSwap {
                role,
                hash: u32::from_str_radix(&field(l, "hash")?, 16).ok()?,
                counter,
            })
        })
        .collect())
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

/// Reads, checks and loads the stored file `path` of the accepted swap `swap`: it must read
/// with the bound, (with `trust`) carry a signature of the trusted key for its role with the
/// counter the record lists for that swap, hash to the swap's hash, and load. Returns the
/// policy and its signature's counter, or the file's hash (when it has one) and why it is
/// refused.
fn check_stored(
    path: &Path,
    swap: &AcceptedSwap,
    trust: Option<&Trust>,
) -> Result<(AnyPolicy, Option<u64>), (Option<u32>, String)> {
    let role = swap.role;
    let bytes = msgs::file::read_bounded(path, policy::MAX_FILE_LEN as u64)
        .map_err(|e| (None, e.to_string()))?;
    let hash = policy::file_hash(&bytes);
    let mut counter = None;
    if let Some(t) = trust {
        let view = policy::decode_for(&bytes, role)
            .map_err(|e| (hash, format!("it does not load: {e}")))?;
        let c = t
            .check_signature(&view)
            .map_err(|e| (hash, format!("its signature does not verify: {e}")))?;
        match swap.counter {
            Some(l) if c < l => {
                return Err((
                    hash,
                    format!(
                        "its signature counter {c} is below {l}, the counter of the {} swap \
                         this run accepted as {:08x}: an older signed file put in its place",
                        role.name(),
                        swap.hash
                    ),
                ))
            }
            Some(l) if c != l => {
                return Err((
                    hash,
                    format!(
                        "its signature counter {c} is not {l}, the counter of the {} swap \
                         this run accepted as {:08x}: another signed file put in its place",
                        role.name(),
                        swap.hash
                    ),
                ))
            }
            _ => counter = Some(c),
        }
    }
    if hash != Some(swap.hash) {
        return Err((
            hash,
            format!(
                "its hash {} is not {:08x}, that of the {} policy this run accepted and \
                 stored under this name: the file changed after it was stored",
                hash.map_or_else(|| "(none)".to_string(), |h| format!("{h:08x}")),
                swap.hash,
                role.name()
            ),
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
        .map_err(|e| (hash, format!("it does not load: {e}")))
}

/// Activates in `controller`, for each level, the newest policy of this run whose stored file
/// is good, and says what became of each file on the way.
///
/// For each role, the swaps `record` lists as accepted (by an earlier controller of this run,
/// before a crash) are walked from the newest to the oldest, each policy once: the first whose
/// stored file ([`store_path`]) exists, reads with the bound ([`policy::MAX_FILE_LEN`], without
/// blocking: a FIFO, a device or an oversized file is refused before a byte is read), hashes to
/// the hash the record lists and loads is resumed. Each one refused on the way is reported
/// (a missing file too, among the [`STORE_KEEP`] newest, which the store keeps). Only when none
/// is good does the policy already active for that level (the start policy) keep flying.
/// Every other file of the store (one no accepted swap lists: put there by anyone else, or left
/// by a crash between the store and the record) is refused and left alone. Without a record
/// nothing can be checked and every stored file is refused.
///
/// With `trust` (`controller run --trust`) each stored file's signature is verified again
/// (trusted key, its own role) and its counter must be the one the record lists for that swap:
/// a stored file edited, or replaced by another signed one (an older one included) while the
/// controller was down is refused with the reason, and the walk goes on to the next older
/// accepted policy. `trust` then holds, per role, the highest counter the record lists as
/// accepted, so that a restarted controller still refuses a push of anything older, even when
/// it resumed an older accepted policy.
pub fn resume_from_store(
    controller: &mut Controller,
    dir: &Path,
    record: Option<&Path>,
    mut trust: Option<&mut Trust>,
) -> Vec<Resumed> {
    let mut out = Vec::new();
    let accepted = match record {
        Some(r) => accepted_swaps(r).map_err(|e| format!("the swap record is unreadable: {e}")),
        None => {
            Err("no swap record (--swap-record) names the policies accepted in this run".into())
        }
    };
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
        // Newest first, each policy once (a policy accepted twice is one file).
        let mut walk: Vec<AcceptedSwap> = Vec::new();
        for s in accepted.iter().flatten().rev().filter(|s| s.role == role) {
            if !walk.iter().any(|w| w.hash == s.hash) {
                walk.push(*s);
            }
        }
        let mut refused: Vec<(Option<u32>, PathBuf, String)> = Vec::new();
        let mut resumed = None;
        for (rank, s) in walk.iter().enumerate() {
            let path = store_path(dir, role, s.hash);
            if std::fs::symlink_metadata(&path).is_err() {
                // Older ones than the store keeps were removed on purpose.
                if rank < STORE_KEEP {
                    refused.push((
                        Some(s.hash),
                        path,
                        "the file this run stored for it is missing".into(),
                    ));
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
                            ", the newest accepted {} policy whose stored file is good: {n} \
                             newer refused",
                            role.name()
                        ),
                    };
                    resumed = Some((s.hash, path, signed, fallback));
                    break;
                }
                Err((hash, why)) => refused.push((hash, path, why)),
            }
        }
        let mut unlisted = Vec::new();
        for (name, _, path) in entries.iter().filter(|(_, r, _)| *r == role) {
            let listed = parse_store_name(name).is_some_and(|(_, h)| {
                accepted
                    .iter()
                    .flatten()
                    .any(|s| (s.role, s.hash) == (role, h))
            });
            if listed {
                continue;
            }
            let (hash, why) = match msgs::file::read_bounded(path, policy::MAX_FILE_LEN as u64) {
                Err(e) => (None, e.to_string()),
                Ok(b) => {
                    let hash = policy::file_hash(&b);
                    let why = match &accepted {
                        Err(e) => e.clone(),
                        Ok(_) => format!(
                            "its hash {} is not that of a {} swap accepted in this run",
                            hash.map_or_else(|| "(none)".to_string(), |h| format!("{h:08x}")),
                            role.name()
                        ),
                    };
                    (hash, why)
                }
            };
            unlisted.push((hash, path.clone(), why));
        }
        let then = match &resumed {
            Some((h, ..)) => format!("{} policy {h:08x} from the store flies", role.name()),
            None => "the start policy flies".to_string(),
        };
        let refusal = |(hash, path, why): (Option<u32>, PathBuf, String)| Resumed {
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
        if let Some((hash, path, signed, fallback)) = resumed {
            out.push(Resumed {
                role,
                hash: Some(hash),
                resumed: true,
                line: format!(
                    "policy store: resumed {} policy {hash:08x} from {} (accepted in this run \
                     before a restart{signed}{fallback}; it replaces the start policy)",
                    role.name(),
                    path.display()
                ),
            });
        }
        out.extend(unlisted.into_iter().map(&refusal));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::policy_cli::{init_policy, InitOptions};
    use crate::{ControllerConfig, Gains, Mode, ReferenceParams};

    fn accepted(role: Role, bytes: &[u8]) -> String {
        super::super::record::SwapRecord {
            at_step: 3,
            role: Some(role),
            hash: policy::file_hash(bytes).unwrap(),
            accepted: true,
            reason: String::new(),
            signature: Default::default(),
        }
        .json_line()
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
        store_policy(dir, role, hash(bytes), bytes).unwrap();
        let keep = kept.accept(role, hash(bytes)).to_vec();
        prune_store(dir, role, &keep).unwrap();
    }

    #[test]
    fn a_store_file_is_named_by_its_role_and_hash() {
        let p = store_path(Path::new("s"), Role::Tether, 0x00ab_12cd);
        assert_eq!(p, Path::new("s/tether-00ab12cd.policy"));
        assert_eq!(
            parse_store_name("tether-00ab12cd.policy"),
            Some((Role::Tether, 0x00ab_12cd))
        );
        assert_eq!(
            parse_store_name("satellite-ffffffff.policy"),
            Some((Role::Satellite, u32::MAX))
        );
        for other in [
            "tether.policy",
            "tether-00AB12CD.policy",
            "tether-0ab12cd.policy",
            "tether-00ab12cd.pol",
            "reel-00ab12cd.policy",
            ".tether-00ab12cd.policy.tmp",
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
            store_path(&store_dir, Role::Tether, hash(&foreign)),
            &foreign,
        )
        .unwrap();
        let listed_t = pol(Role::Tether, 7);
        let rejected = super::super::record::SwapRecord {
            accepted: false,
            reason: "x".into(),
            ..Default::default()
        };
        std::fs::write(
            &record,
            accepted(Role::Satellite, &older_s)
                + &accepted(Role::Satellite, &stored_s)
                + &accepted(Role::Tether, &listed_t)
                + &rejected.json_line()
                + "{\"at_step\":9,\"role\":\"tether\",\"hash\":\"", // torn last line
        )
        .unwrap();
        let (mut c, start_hash) = started_with(&start_t);
        let got = resume_from_store(&mut c, &store_dir, Some(&record), None);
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
        let got = resume_from_store(&mut fresh, &store_dir, None, None);
        assert_eq!(got.len(), 3, "{got:#?}");
        assert!(got.iter().all(|r| !r.resumed), "{got:?}");
        assert!(fresh.satellite_policy().is_none());
        // A FIFO in the store, at the name of a listed swap, is refused at once, not waited on.
        assert!(std::process::Command::new("mkfifo")
            .arg(store_path(&store_dir, Role::Tether, hash(&listed_t)))
            .status()
            .unwrap()
            .success());
        let got = resume_from_store(&mut fresh, &store_dir, Some(&record), None);
        assert!(!got[0].resumed && got[0].line.contains("FIFO"), "{got:?}");
        // An empty store of a run that accepted nothing changes nothing and says nothing.
        let (empty, none) = (dir.join("empty"), dir.join("none.jsonl"));
        assert!(resume_from_store(&mut c, &empty, Some(&none), None).is_empty());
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
        std::fs::write(
            &record,
            accepted(Role::Tether, &t2) + &accepted(Role::Tether, &t3),
        )
        .unwrap();
        // A crash between the store and the record leaves t4 stored but unlisted.
        store(&store_dir, &mut kept, Role::Tether, &t4);
        // t3's file is edited while the controller is down.
        let t3_file = store_path(&store_dir, Role::Tether, hash(&t3));
        let mut b = std::fs::read(&t3_file).unwrap();
        let n = b.len();
        b[n / 2] ^= 0x01;
        std::fs::write(&t3_file, &b).unwrap();

        let (mut c, _) = started_with(&t1);
        let got = resume_from_store(&mut c, &store_dir, Some(&record), None);
        let lines: Vec<&str> = got.iter().map(|r| r.line.as_str()).collect();
        assert_eq!(got.len(), 3, "{lines:#?}");
        let then = format!("; tether policy {:08x} from the store flies", hash(&t2));
        assert!(
            !got[0].resumed
                && got[0].line.starts_with(&format!(
                    "policy store: refused tether policy {:08x} from {} (its hash ",
                    policy::file_hash(&b).unwrap(),
                    t3_file.display()
                ))
                && got[0].line.contains(&format!("is not {:08x}", hash(&t3)))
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
        std::fs::remove_file(store_path(&store_dir, Role::Tether, hash(&t2))).unwrap();
        let (mut c, start) = started_with(&t1);
        let got = resume_from_store(&mut c, &store_dir, Some(&record), None);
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
            assert!(
                names.contains(&format!("tether-{:08x}.policy", hash(t))),
                "{names:?}"
            );
        }
        let mut want: Vec<String> = tether[tether.len() - STORE_KEEP..]
            .iter()
            .map(|t| format!("tether-{:08x}.policy", hash(t)))
            .collect();
        want.sort();
        let mut left: Vec<String> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().into_string().unwrap())
            .collect();
        left.sort();
        let mut all = want.clone();
        all.push(format!("satellite-{:08x}.policy", hash(&sat)));
        all.push("notes.txt".into());
        all.sort();
        assert_eq!(
            left, all,
            "the newest {STORE_KEEP} tether files, the satellite one"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
