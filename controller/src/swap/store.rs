//! The policy store: each accepted policy's file, kept so a restarted controller resumes
//! with what was flying.
use msgs::policy::{self, Role};

use crate::core::policy::{SatelliteMlp, TetherMlp};
use crate::core::AnyPolicy;
use crate::keys::Trust;
use crate::Controller;

/// The file of `role` in a policy store.
pub fn store_path(dir: &std::path::Path, role: Role) -> std::path::PathBuf {
    dir.join(format!("{}.policy", role.name()))
}

/// Replaces `role`'s file in the store by `bytes` atomically: a crash leaves the old file or
/// the new one, never half of one.
pub(super) fn store_policy(dir: &std::path::Path, role: Role, bytes: &[u8]) -> std::io::Result<()> {
    msgs::file::write_atomic(&store_path(dir, role), bytes)
}

/// What a policy store holds for `role`: `None` when it has no file (nothing was accepted
/// yet), else the file's bytes or why they cannot be read. The file is read with a bound
/// ([`policy::MAX_FILE_LEN`]) and without blocking: a FIFO, a device or an oversized file is
/// refused before a byte is read.
pub fn stored_policy(dir: &std::path::Path, role: Role) -> Option<Result<Vec<u8>, String>> {
    let path = store_path(dir, role);
    if std::fs::symlink_metadata(&path).is_err() {
        return None;
    }
    Some(msgs::file::read_bounded(&path, policy::MAX_FILE_LEN as u64).map_err(|e| e.to_string()))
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
    /// True when it flies now; false when refused (the start policy flies that level).
    pub resumed: bool,
    /// One line for the log, as `sil run` reads it back: `policy store: resumed|refused
    /// <role> policy <hash, or -------- when the file has none> from <path> (<why>)...`.
    pub line: String,
}

/// Activates in `controller` the policies a store holds, each only when its hash is that of a
/// swap `record` lists as accepted (by an earlier controller of this run, before a crash), and
/// says what became of each stored file. A file that was never accepted (put there by anyone
/// else), that does not load, or that cannot be read (a FIFO, a device, an oversized file) is
/// refused and left alone: the policy already active for that level (the start policy) keeps
/// flying. Without a record nothing can be checked and every stored file is refused.
///
/// With `trust` (`controller run --trust`) each stored file's signature is verified again
/// (trusted key, its own role) and its counter must be the highest this run accepted for the
/// role: a stored file edited, replaced by another signed one, or by an older signed one
/// while the controller was down is refused with the reason. `trust` then holds, per role,
/// the highest counter the record lists as accepted (or the resumed file's), so that a
/// restarted controller still refuses a replay of anything older.
pub fn resume_from_store(
    controller: &mut Controller,
    dir: &std::path::Path,
    record: Option<&std::path::Path>,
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
    for role in [Role::Tether, Role::Satellite] {
        let path = store_path(dir, role);
        let refused = |hash, why: String| Resumed {
            role,
            hash,
            resumed: false,
            line: format!(
                "policy store: refused {} policy {} from {} ({why}); the start policy flies",
                role.name(),
                hash.map_or_else(|| "--------".to_string(), |h: u32| format!("{h:08x}")),
                path.display()
            ),
        };
        let bytes = match stored_policy(dir, role) {
            None => continue,
            Some(Ok(b)) => b,
            Some(Err(e)) => {
                out.push(refused(None, e));
                continue;
            }
        };
        let hash = policy::file_hash(&bytes);
        let mut counter = None;
        if let Some(t) = trust.as_deref() {
            let checked = policy::decode_for(&bytes, role)
                .map_err(|e| format!("it does not load: {e}"))
                .and_then(|view| {
                    let c = t
                        .check_signature(&view)
                        .map_err(|e| format!("its signature does not verify: {e}"))?;
                    match t.last(role) {
                        Some(last) if c < last => Err(format!(
                            "its signature counter {c} is below {last}, the last {} counter \
                             accepted in this run: an older signed file put in its place",
                            role.name()
                        )),
                        _ => Ok(c),
                    }
                });
            match checked {
                Ok(c) => counter = Some(c),
                Err(why) => {
                    out.push(refused(hash, why));
                    continue;
                }
            }
        }
        match (&accepted, hash) {
            (Err(e), _) => {
                out.push(refused(hash, e.clone()));
                continue;
            }
            (Ok(a), Some(h)) if a.iter().any(|s| (s.role, s.hash) == (role, h)) => {}
            (Ok(_), _) => {
                out.push(refused(
                    hash,
                    format!(
                        "its hash {} is not that of a {} swap accepted in this run",
                        hash.map_or_else(|| "(none)".to_string(), |h| format!("{h:08x}")),
                        role.name()
                    ),
                ));
                continue;
            }
        }
        let loaded = match role {
            Role::Tether => {
                let mut m = TetherMlp::boxed();
                m.load_bytes(&bytes).map(|h| (h, AnyPolicy::Tether(m)))
            }
            Role::Satellite => {
                let mut m = SatelliteMlp::boxed();
                m.load_bytes(&bytes).map(|h| (h, AnyPolicy::Satellite(m)))
            }
        };
        out.push(match loaded {
            Ok((hash, p)) => {
                controller.activate(p);
                let signed = match (counter, trust.as_deref_mut()) {
                    (Some(c), Some(t)) => {
                        t.accept(role, c);
                        format!(", signature of key {} verified, counter {c}", t.key_id())
                    }
                    _ => String::new(),
                };
                Resumed {
                    role,
                    hash: Some(hash),
                    resumed: true,
                    line: format!(
                        "policy store: resumed {} policy {hash:08x} from {} (accepted in this \
                         run before a restart{signed}; it replaces the start policy)",
                        role.name(),
                        path.display()
                    ),
                }
            }
            Err(e) => refused(hash, format!("it does not load: {e}")),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn a_policy_store_resumes_only_what_this_run_accepted_and_reports_the_rest() {
        use crate::policy_cli::{init_policy, InitOptions};
        use crate::{ControllerConfig, Gains, Mode, ReferenceParams};
        let dir = std::env::temp_dir().join(format!("ttfs-store-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let record = dir.join("policy-swaps.jsonl");
        let pol = |role, seed| init_policy(&InitOptions::new(role, seed)).unwrap();
        let (start_t, stored_s) = (pol(Role::Tether, 3), pol(Role::Satellite, 4));
        store_policy(&dir, Role::Satellite, &pol(Role::Satellite, 5)).unwrap();
        store_policy(&dir, Role::Satellite, &stored_s).unwrap(); // replaced, not appended
                                                                 // A valid tether policy that no swap of this run accepted (the record lists another).
        let foreign = pol(Role::Tether, 6);
        store_policy(&dir, Role::Tether, &foreign).unwrap();
        let rejected = super::super::record::SwapRecord {
            accepted: false,
            reason: "x".into(),
            ..Default::default()
        };
        std::fs::write(
            &record,
            accepted(Role::Satellite, &stored_s)
                + &accepted(Role::Tether, &pol(Role::Tether, 7))
                + &rejected.json_line()
                + "{\"at_step\":9,\"role\":\"tether\",\"hash\":\"", // torn last line
        )
        .unwrap();
        let mut c = Controller::new(ControllerConfig {
            mode: Mode::Pd,
            gains: Gains::default(),
            reference: ReferenceParams::default(),
            estimator: None,
        });
        let mut m = TetherMlp::boxed();
        let start_hash = m.load_bytes(&start_t).unwrap();
        c.activate(AnyPolicy::Tether(m));
        let got = resume_from_store(&mut c, &dir, Some(&record), None);
        assert_eq!(got.len(), 2, "{got:?}");
        assert!(!got[0].resumed && got[0].line.contains("not that of a tether swap accepted"));
        assert!(got[0].line.contains("the start policy flies"), "{got:?}");
        assert!(got[1].resumed && got[1].line.contains("resumed"), "{got:?}");
        assert_eq!(c.tether_policy().unwrap().hash(), start_hash);
        let want = policy::file_hash(&stored_s).unwrap();
        assert_eq!(c.satellite_policy().unwrap().hash(), want);
        // Without a record nothing is resumed.
        let mut fresh = Controller::new(ControllerConfig {
            mode: Mode::Pd,
            gains: Gains::default(),
            reference: ReferenceParams::default(),
            estimator: None,
        });
        let got = resume_from_store(&mut fresh, &dir, None, None);
        assert!(got.iter().all(|r| !r.resumed), "{got:?}");
        assert!(fresh.satellite_policy().is_none());
        // A FIFO in the store is refused at once, not waited on.
        std::fs::remove_file(store_path(&dir, Role::Tether)).unwrap();
        assert!(std::process::Command::new("mkfifo")
            .arg(store_path(&dir, Role::Tether))
            .status()
            .unwrap()
            .success());
        let got = resume_from_store(&mut fresh, &dir, Some(&record), None);
        assert!(!got[0].resumed && got[0].line.contains("FIFO"), "{got:?}");
        // An empty store changes nothing and says nothing.
        let empty = dir.join("empty");
        assert!(resume_from_store(&mut c, &empty, Some(&record), None).is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
