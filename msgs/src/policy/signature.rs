//! Signed policy files (format version 3): an Ed25519 signature envelope over the whole file,
//! the role it is signed for and a monotonic counter, so that a controller given a trusted
//! public key flies only what its key holder signed, for that slot, and never an older file
//! again (replay). Layout in `docs/policy-format.md`.
//!
//! Verification ([`Envelope::verify`], [`check_trust`]) needs no heap and runs on the firmware
//! too; signing ([`sign`]) needs `alloc`. The signature block itself is `envelope.rs`.
use super::decode::PolicyView;
use super::envelope::{TrustError, PUBLIC_KEY_LEN};
#[cfg(feature = "alloc")]
use super::envelope::{SECRET_KEY_LEN, SIGNATURE_BLOCK_LEN, SIGNED_VERSION};
#[cfg(feature = "alloc")]
use super::{PolicyError, Role};

/// Everything a controller with the trusted key `trusted` checks of a decoded policy: signed,
/// by that key, over these bytes, for its own role, and with a counter above `last` (the last
/// counter accepted for that role, `None` before the first). Returns the file's counter.
pub fn check_trust(
    view: &PolicyView<'_>,
    trusted: &[u8; PUBLIC_KEY_LEN],
    last: Option<u64>,
) -> Result<u64, TrustError> {
    let env = view.envelope().ok_or(TrustError::Unsigned)?;
    env.verify(trusted)?;
    if env.role != view.role() {
        return Err(TrustError::WrongRole {
            signed_for: env.role,
            slot: view.role(),
        });
    }
    match last {
        Some(last) if env.counter <= last => Err(TrustError::Replayed {
            role: view.role(),
            counter: env.counter,
            last,
        }),
        _ => Ok(env.counter),
    }
}

/// Signs the policy file `file` (any version; a signed file loses its old signature) for
/// `role` with `counter`, by `secret`: returns the format version 3 file (5 for a file that
/// names its observation, version 4). The policy itself
/// (header and weights) is unchanged; the file is checked by decoding it first.
#[cfg(feature = "alloc")]
pub fn sign(
    file: &[u8],
    role: Role,
    counter: u64,
    secret: &[u8; SECRET_KEY_LEN],
) -> Result<alloc::vec::Vec<u8>, PolicyError> {
    use ed25519_dalek::Signer as _;

    use super::{crc32, CRC_LEN, MAGIC, PREAMBLE_LEN};
    let view = super::decode::decode(file)?;
    let body = view.body;
    let len = PREAMBLE_LEN + body.len() + SIGNATURE_BLOCK_LEN + CRC_LEN;
    let mut out = alloc::vec::Vec::with_capacity(len);
    out.extend_from_slice(&MAGIC);
    let version = if view.version() >= super::OBSERVATION_VERSION {
        super::SIGNED_OBSERVATION_VERSION
    } else {
        SIGNED_VERSION
    };
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(len as u32).to_le_bytes());
    out.extend_from_slice(body);
    out.push(role.code());
    out.extend_from_slice(&counter.to_le_bytes());
    let key = ed25519_dalek::SigningKey::from_bytes(secret);
    out.extend_from_slice(key.verifying_key().as_bytes());
    let signature = key.sign(&out);
    out.extend_from_slice(&signature.to_bytes());
    let crc = crc32(&out);
    out.extend_from_slice(&crc.to_le_bytes());
    debug_assert_eq!(out.len(), len);
    super::decode::decode(&out)?;
    Ok(out)
}
