//! The policy file: one frozen actor network (tether or satellite agent), as the trainer writes
//! it and the controller loads it. Layout in `docs/policy-format.md`; in short:
//!
//! ```text
//! offset  size  field
//! 0       8     magic "TTFSPOL\0"
//! 8       2     format version, u16 little-endian (this code writes 2, or 3 when signed,
//!               and 4 / 5 for an observation other than the standard one; reads 1 to 5)
//! 10      4     total file length in bytes, u32 little-endian (CRC included)
//! 14      n     postcard body: PolicyHeader, then the weights as a byte string
//!               (varint length + f32 little-endian values)
//! 14+n    4     CRC-32 (IEEE, as zlib/PNG) of bytes 0 .. 14+n, u32 little-endian
//! ```
//!
//! A signed file (version 3, [`sign`], [`check_trust`]) has a 105-byte signature block between
//! the body and the CRC: the role it is signed for, a counter, the signer's Ed25519 public key
//! and the signature over every byte before it.
//!
//! Weights are stored layer by layer: the matrix `W` row-major as `[outputs][inputs]` (the
//! `[out, in]` order of PyTorch and candle's `Linear`), then the bias `b` (`outputs` values).
//! Layer k computes `y = act_k(W x + b)`; the last layer's activation is `tanh` and the
//! normalised action is `(y + 1) / 2` in `[0, 1]` (the mean action of the squashed Gaussian).
//!
//! [`decode()`] checks everything that can be checked without running the network and needs no
//! heap: it borrows the weights from the input bytes. The file's CRC-32 doubles as the policy's
//! hash ([`PolicyView::hash`]).
//!
//! The parts: the vocabulary ([`Role`], [`Law`], [`Activation`]), the header ([`PolicyHeader`]
//! and what it holds), the refusals ([`PolicyError`] and what each message says), decoding
//! ([`decode()`], [`PolicyView`]) and encoding ([`encode_into`], [`EncodeError`]). The reply to
//! a pushed policy is part of the swap protocol, not of the file: `msgs::ipc::swap`.
mod decode;
mod encode;
mod envelope;
mod error;
mod header;
mod signature;
#[cfg(test)]
mod tests;
mod vocabulary;

pub use decode::{decode, decode_for, PolicyView};
#[cfg(feature = "alloc")]
pub use encode::{encode, encode_unchecked};
pub use encode::{encode_into, encode_unchecked_into, encoded_len, EncodeError};
pub use envelope::{
    is_valid_public_key, public_key, Envelope, KeyId, TrustError, PUBLIC_KEY_LEN, SECRET_KEY_LEN,
    SIGNATURE_BLOCK_LEN, SIGNATURE_LEN, SIGNED_VERSION,
};
pub use error::PolicyError;
pub use header::{LayerSpec, PolicyHeader, Provenance, TooLong};
pub use signature::check_trust;
#[cfg(feature = "alloc")]
pub use signature::sign;
pub use vocabulary::{Activation, Law, Observation, Role, DISTURBANCE_DIM};

/// The `heapless` the header's lists and strings come from, for writers.
pub use heapless;

/// The first eight bytes of every policy file.
pub const MAGIC: [u8; 8] = *b"TTFSPOL\0";
/// The format version this code writes for an unsigned file of the standard observation
/// ([`SIGNED_VERSION`], 3, for a signed one). Version 2 added the header's output law
/// ([`Law`]); version 1 files (no law) still load, as [`Law::Direct`].
pub const FORMAT_VERSION: u16 = 2;
/// The format version of an unsigned file that names its [`Observation`] (written for every
/// observation but [`Observation::Standard`], so the files of the paper's observation stay
/// byte for byte version 2's): version 2's body with the observation's code between the header
/// and the weights. [`SIGNED_OBSERVATION_VERSION`] is its signed form; files before it are
/// [`Observation::Standard`].
pub const OBSERVATION_VERSION: u16 = 4;
/// A signed [`OBSERVATION_VERSION`] file: its body, then version 3's signature block.
pub const SIGNED_OBSERVATION_VERSION: u16 = 5;
/// The oldest format version this code reads.
pub const OLDEST_VERSION: u16 = 1;
/// Bytes before the postcard body: magic, version, length.
pub const PREAMBLE_LEN: usize = 14;
/// Bytes of the CRC-32 trailer.
pub const CRC_LEN: usize = 4;
/// The shortest byte string that can be a policy file (preamble + CRC).
pub const MIN_FILE_LEN: usize = PREAMBLE_LEN + CRC_LEN;
/// Most linear layers a policy may have (three hidden layers and the output layer).
pub const MAX_LINEAR_LAYERS: usize = 4;
/// Widest layer (inputs or outputs) a policy may have.
pub const MAX_WIDTH: usize = 256;
/// Hidden width whose two-hidden-layer network sets each role's parameter capacity.
pub const CAPACITY_HIDDEN: usize = 256;
/// Largest observation (the satellite agent's 36 values and the 6 of
/// [`Observation::WithDisturbance`]).
pub const MAX_OBS_DIM: usize = Role::Satellite.max_obs_dim();
/// Largest action (the satellite agent's 6 thrusts).
pub const MAX_ACT_DIM: usize = 6;
/// Largest length a file may declare (16 MiB): a guard against absurd length fields. Files
/// under it but over a role's capacity are refused with the capacity message.
pub const MAX_FILE_LEN: usize = 16 << 20;
/// Observation bounds must lie within `[-OBS_BOUND_LIMIT, OBS_BOUND_LIMIT]` (m, m/s).
pub const OBS_BOUND_LIMIT: f32 = 1.0e5;
/// Each observation range `max - min` must be at least this wide.
pub const MIN_OBS_RANGE: f32 = 1.0e-6;

/// Room in the encoded lists, larger than the limits so that an oversized list is refused
/// with a message that names it instead of a generic decode error.
const LIST_ROOM: usize = 64;

/// CRC-32 (IEEE) of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(bytes);
    h.finalize()
}

/// A policy file's hash: the CRC-32 of every byte before its stored CRC (what the file's own
/// CRC says when it is intact, and the hash the controller, its store and the swap record
/// name the policy by); `None` for bytes too short to be a policy file.
pub fn file_hash(bytes: &[u8]) -> Option<u32> {
    (bytes.len() >= MIN_FILE_LEN).then(|| crc32(&bytes[..bytes.len() - CRC_LEN]))
}

/// The short hash of an active policy pair that [`crate::Command::policy_hash`] carries:
/// 0 with no policy, otherwise the CRC-32 of both policy hashes (0 for an empty slot).
pub fn pair_hash(tether: Option<u32>, satellite: Option<u32>) -> u32 {
    if tether.is_none() && satellite.is_none() {
        return 0;
    }
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&tether.unwrap_or(0).to_le_bytes());
    b[4..].copy_from_slice(&satellite.unwrap_or(0).to_le_bytes());
    crc32(&b)
}
