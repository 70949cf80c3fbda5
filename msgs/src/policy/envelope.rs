//! The signature block of a signed policy file (format version 3): its layout, as
//! [`decode`](super::decode()) parses it ([`Envelope`]), its verification with a trusted key,
//! the key ids and the refusals of a trusting controller ([`TrustError`]). Needs no heap and
//! runs on the firmware too. Layout in `docs/policy-format.md`.
use super::{PolicyError, Role};

/// The format version of a signed file: version 2's preamble and body, then the
/// [`SIGNATURE_BLOCK_LEN`]-byte signature block, then the CRC.
pub const SIGNED_VERSION: u16 = 3;
/// Bytes of an Ed25519 public key.
pub const PUBLIC_KEY_LEN: usize = 32;
/// Bytes of an Ed25519 secret key (its seed).
pub const SECRET_KEY_LEN: usize = 32;
/// Bytes of an Ed25519 signature.
pub const SIGNATURE_LEN: usize = 64;
/// Bytes of the signature block: role (1), counter (8, u64 LE), signer's public key (32),
/// signature (64).
pub const SIGNATURE_BLOCK_LEN: usize = 1 + 8 + PUBLIC_KEY_LEN + SIGNATURE_LEN;

/// A signed file's signature block, as [`decode`](super::decode()) found it (not yet verified).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Envelope<'a> {
    pub(super) role: Role,
    pub(super) counter: u64,
    pub(super) signer: [u8; PUBLIC_KEY_LEN],
    pub(super) signature: [u8; SIGNATURE_LEN],
    /// The bytes the signature covers: the file from its first byte up to the signature.
    pub(super) signed: &'a [u8],
}

impl Envelope<'_> {
    /// The role the file is signed for.
    pub fn role(&self) -> Role {
        self.role
    }

    /// The signer's counter: a controller accepts only a counter above the last one it
    /// accepted for the role.
    pub fn counter(&self) -> u64 {
        self.counter
    }

    /// The public key the file says signed it (checked by [`Envelope::verify`]).
    pub fn signer(&self) -> &[u8; PUBLIC_KEY_LEN] {
        &self.signer
    }

    /// The signer's key id: the first 8 bytes of its public key, as 16 hex digits print it.
    pub fn signer_id(&self) -> KeyId {
        KeyId::of(&self.signer)
    }

    /// Checks the signature with `trusted`: [`TrustError::ForeignKey`] when another key signed
    /// the file, [`TrustError::BadSignature`] when the trusted key's signature does not match
    /// the bytes (edited after signing). Needs no heap.
    pub fn verify(&self, trusted: &[u8; PUBLIC_KEY_LEN]) -> Result<(), TrustError> {
        if self.signer != *trusted {
            return Err(TrustError::ForeignKey {
                signer: self.signer_id(),
                trusted: KeyId::of(trusted),
            });
        }
        let key = ed25519_dalek::VerifyingKey::from_bytes(trusted)
            .map_err(|_| TrustError::BadTrustedKey)?;
        let sig = ed25519_dalek::Signature::from_bytes(&self.signature);
        key.verify_strict(self.signed, &sig)
            .map_err(|_| TrustError::BadSignature {
                signer: self.signer_id(),
            })
    }
}

/// The short form of a public key: its first 8 bytes (16 hex digits when shown).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct KeyId(pub [u8; 8]);

impl KeyId {
    /// The id of `key`.
    pub fn of(key: &[u8; PUBLIC_KEY_LEN]) -> KeyId {
        let mut id = [0u8; 8];
        id.copy_from_slice(&key[..8]);
        KeyId(id)
    }
}

impl core::fmt::Display for KeyId {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        for b in self.0 {
            write!(f, "{b:02x}")?;
        }
        Ok(())
    }
}

/// Why a controller with a trusted key refuses a policy file. Each has its own message (what
/// was wrong and what to do) and its own [`TrustError::code`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TrustError {
    /// The file carries no signature (format version 1 or 2).
    Unsigned,
    /// Signed, but by another key than the trusted one.
    ForeignKey { signer: KeyId, trusted: KeyId },
    /// The trusted key's name is on it, but the signature does not match the bytes: the file
    /// was changed after it was signed.
    BadSignature { signer: KeyId },
    /// Signed for the other agent's slot.
    WrongRole { signed_for: Role, slot: Role },
    /// The counter is not above the last one accepted for the role: an older file again.
    Replayed { role: Role, counter: u64, last: u64 },
    /// The trusted public key is not a valid Ed25519 point.
    BadTrustedKey,
}

impl TrustError {
    /// A one-word name of the refusal, as the swap record's `signature` field carries it.
    pub fn code(&self) -> &'static str {
        match self {
            TrustError::Unsigned => "unsigned",
            TrustError::ForeignKey { .. } => "foreign-key",
            TrustError::BadSignature { .. } => "bad-signature",
            TrustError::WrongRole { .. } => "wrong-role",
            TrustError::Replayed { .. } => "replayed",
            TrustError::BadTrustedKey => "bad-trusted-key",
        }
    }
}

impl core::fmt::Display for TrustError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            TrustError::Unsigned => write!(
                f,
                "policy refused: unsigned, and this controller flies only policies signed by its \
                 trusted key; sign it with `controller policy sign --key KEY FILE`"
            ),
            TrustError::ForeignKey { signer, trusted } => write!(
                f,
                "policy refused: signed by key {signer}, not by the trusted key {trusted}; sign \
                 it with the trusted key's secret key"
            ),
            TrustError::BadSignature { signer } => write!(
                f,
                "policy refused: the signature of key {signer} does not match the file's bytes; \
                 the file was changed after it was signed (sign it again)"
            ),
            TrustError::WrongRole { signed_for, slot } => write!(
                f,
                "policy refused: signed for the {signed_for} slot, but it is a {slot} policy; \
                 sign it again for its own role"
            ),
            TrustError::Replayed {
                role,
                counter,
                last,
            } => write!(
                f,
                "policy refused: signature counter {counter} is not above {last}, the last \
                 {role} counter this controller accepted (an older file sent again?); sign it \
                 again, which takes the next counter"
            ),
            TrustError::BadTrustedKey => write!(
                f,
                "policy refused: the trusted public key is not a valid Ed25519 key; write it \
                 again with `controller keys init`"
            ),
        }
    }
}

impl core::error::Error for TrustError {}

/// True when `key` is an Ed25519 public key a signature can verify with (a point on the
/// curve, not of small order).
pub fn is_valid_public_key(key: &[u8; PUBLIC_KEY_LEN]) -> bool {
    ed25519_dalek::VerifyingKey::from_bytes(key).is_ok_and(|k| !k.is_weak())
}

/// The public key of the secret key `secret`.
pub fn public_key(secret: &[u8; SECRET_KEY_LEN]) -> [u8; PUBLIC_KEY_LEN] {
    ed25519_dalek::SigningKey::from_bytes(secret)
        .verifying_key()
        .to_bytes()
}

/// Parses a signature block (`block` is exactly [`SIGNATURE_BLOCK_LEN`] bytes) whose signature
/// covers `signed`.
pub(super) fn parse_block<'a>(block: &[u8], signed: &'a [u8]) -> Result<Envelope<'a>, PolicyError> {
    let role =
        Role::from_code(block[0]).ok_or(PolicyError::UnknownSignedRole { code: block[0] })?;
    let mut counter = [0u8; 8];
    counter.copy_from_slice(&block[1..9]);
    let mut signer = [0u8; PUBLIC_KEY_LEN];
    signer.copy_from_slice(&block[9..9 + PUBLIC_KEY_LEN]);
    let mut signature = [0u8; SIGNATURE_LEN];
    signature.copy_from_slice(&block[9 + PUBLIC_KEY_LEN..]);
    Ok(Envelope {
        role,
        counter: u64::from_le_bytes(counter),
        signer,
        signature,
        signed,
    })
}
