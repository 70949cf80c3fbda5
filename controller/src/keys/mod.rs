//! Policy signing keys on the host (std): `controller keys init`, `controller policy sign`,
//! `trainer export --sign` and `controller run --trust`.
//!
//! A key file is one line of text, `ttfs-policy-key ed25519 secret <64 hex digits>` (the
//! 32-byte Ed25519 seed; written with mode 0600) or `ttfs-policy-key ed25519 public <64 hex
//! digits>`. Reading one refuses, each with its own message: a missing or unreadable file, a
//! file that is not a key file, the other kind of key, a key of the wrong length, a secret key
//! others may read.
//!
//! The parts: [`file`] (the key files), [`sign`] (signing a policy file), [`counters`] (a
//! trusted key's counter state and its reset) and [`trust`] (what a trusting controller
//! checks).
pub mod counters;
pub mod file;
pub mod sign;
pub mod trust;

pub use counters::{
    counter_log_path, counter_state_path, read_counters, reset_counter, CounterReset,
    CounterStateError, Counters, ResetError,
};
pub use file::{
    init_keys, read_key, InitKeysError, KeyFileError, KeyKind, KeyPair, PUBLIC_FILE, SECRET_FILE,
};
pub use sign::{sign_file, signed_counter, SignError, Signed};
pub use trust::{SignatureNote, StartRefusal, Trust, TrustFileError};

#[cfg(test)]
mod tests;
