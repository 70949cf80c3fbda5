//! The policy store: each accepted policy's file, kept so a restarted controller resumes
//! with what was flying.
use msgs::policy::Role;

use crate::core::policy::{SatelliteMlp, TetherMlp};
use crate::core::AnyPolicy;
use crate::Controller;

/// The file of `role` in a policy store.
pub fn store_path(dir: &std::path::Path, role: Role) -> std::path::PathBuf {
    dir.join(format!("{}.policy", role.name()))
}

/// Replaces `role`'s file in the store by `bytes` atomically: a crash leaves the old file or
/// the new one, never half of one.
pub(super) fn store_policy(dir: &std::path::Path, role: Role, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write as _;
    let path = store_path(dir, role);
    let tmp = dir.join(format!(".{}.policy.tmp", role.name()));
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(bytes)?;
    f.sync_all()?;
    std::fs::rename(&tmp, &path)?;
    // The rename itself is durable once the folder is synced.
    std::fs::File::open(dir)?.sync_all()
}

/// What a policy store holds for `role`: `None` when it has no file (nothing was accepted
/// yet), else the file's bytes or why they cannot be read.
pub fn stored_policy(dir: &std::path::Path, role: Role) -> Option<Result<Vec<u8>, String>> {
    let path = store_path(dir, role);
    match std::fs::read(&path) {
        Ok(b) => Some(Ok(b)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => Some(Err(format!("{}: {e}", path.display()))),
    }
}

/// Activates in `controller` the policies a store holds (accepted by an earlier run of this
/// controller, before a crash) and returns one line per stored file saying what became of it.
/// A file that does not load is reported and left alone: the policy already active (the
/// start policy) keeps flying.
pub fn resume_from_store(controller: &mut Controller, dir: &std::path::Path) -> Vec<String> {
    let mut lines = Vec::new();
    for role in [Role::Tether, Role::Satellite] {
        let path = store_path(dir, role);
        let bytes = match stored_policy(dir, role) {
            None => continue,
            Some(Ok(b)) => b,
            Some(Err(e)) => {
                lines.push(format!(
                    "cannot read the stored {} policy ({e}); the start policy flies",
                    role.name()
                ));
                continue;
            }
        };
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
        lines.push(match loaded {
            Ok((hash, policy)) => {
                controller.activate(policy);
                format!(
                    "{} policy {hash:08x} from the policy store {} (accepted before a restart; \
                     it replaces the start policy)",
                    role.name(),
                    path.display()
                )
            }
            Err(e) => format!(
                "the stored {} policy {} does not load ({e}); the start policy flies",
                role.name(),
                path.display()
            ),
        });
    }
    lines
}

#[cfg(test)]
mod tests {
    use super::*;
    use msgs::policy;

    #[test]
    fn a_policy_store_resumes_what_loads_and_reports_what_does_not() {
        use crate::policy_cli::{init_policy, InitOptions};
        use crate::{ControllerConfig, Gains, Mode, ReferenceParams};
        let dir = std::env::temp_dir().join(format!("ttfs-store-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pol = |role, seed| init_policy(&InitOptions::new(role, seed)).unwrap();
        let (start_t, stored_s) = (pol(Role::Tether, 3), pol(Role::Satellite, 4));
        store_policy(&dir, Role::Satellite, &pol(Role::Satellite, 5)).unwrap();
        store_policy(&dir, Role::Satellite, &stored_s).unwrap(); // replaced, not appended
        let mut corrupt = pol(Role::Tether, 6);
        corrupt[100] ^= 0x01;
        store_policy(&dir, Role::Tether, &corrupt).unwrap();
        let mut c = Controller::new(ControllerConfig {
            mode: Mode::Pd,
            gains: Gains::default(),
            reference: ReferenceParams::default(),
            estimator: None,
        });
        let mut m = TetherMlp::boxed();
        let start_hash = m.load_bytes(&start_t).unwrap();
        c.activate(AnyPolicy::Tether(m));
        let lines = resume_from_store(&mut c, &dir);
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(lines[0].contains("does not load") && lines[0].contains("start policy flies"));
        assert!(lines[1].contains("from the policy store"), "{lines:?}");
        assert_eq!(c.tether_policy().unwrap().hash(), start_hash);
        let want = policy::crc32(&stored_s[..stored_s.len() - policy::CRC_LEN]);
        assert_eq!(c.satellite_policy().unwrap().hash(), want);
        // An empty store changes nothing and says nothing.
        let empty = dir.join("empty");
        assert!(resume_from_store(&mut c, &empty).is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
