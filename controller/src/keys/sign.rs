//! `controller policy sign` and `trainer export --sign`: a policy file signed for its own role.
use std::path::Path;

use msgs::policy::{self, KeyId, Role};

use super::file::{read_key, KeyFileError, KeyKind};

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
