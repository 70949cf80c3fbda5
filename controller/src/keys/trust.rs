//! What a controller with `--trust` checks every start, stored and pushed policy against.
use std::path::{Path, PathBuf};

use msgs::policy::{self, KeyId, Role, PUBLIC_KEY_LEN};

use super::counters::{
    counter_state_path, read_counters, slot, update_counters, CounterStateError,
};
use super::file::{read_key, KeyFileError, KeyKind};

/// A controller's trusted key and the last counter it accepted for each role: what `--trust`
/// checks every start, stored and pushed policy against ([`policy::check_trust`]). Read from
/// a key file ([`Trust::from_file`]), it also holds the key's counter state, so the highest
/// counter accepted per slot outlives the run ([`Trust::save`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Trust {
    key: [u8; PUBLIC_KEY_LEN],
    /// The highest counter accepted per slot (`pub(super)`: the keys tests set it).
    pub(super) last: [Option<u64>; 2],
    /// The key file and its counter state, when read from a file.
    files: Option<(PathBuf, PathBuf)>,
}

/// Why a trusted key could not be set up.
#[derive(Debug)]
pub enum TrustFileError {
    /// The key file is not a public key.
    Key(KeyFileError),
    /// Its counter state cannot be read.
    Counters(CounterStateError),
}

impl std::fmt::Display for TrustFileError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrustFileError::Key(e) => write!(f, "{e}"),
            TrustFileError::Counters(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for TrustFileError {}

/// Why a start policy is refused by a trusting controller.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum StartRefusal {
    /// Its signature does not verify with the trusted key, for its slot.
    Signature(policy::TrustError),
    /// Its counter is below the highest counter the key's counter state holds for the slot.
    RolledBack {
        role: Role,
        counter: u64,
        floor: u64,
        key: KeyId,
        key_file: PathBuf,
        state: PathBuf,
    },
}

impl std::fmt::Display for StartRefusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            StartRefusal::Signature(e) => write!(f, "{e}"),
            StartRefusal::RolledBack {
                role,
                counter,
                floor,
                key,
                key_file,
                state,
            } => write!(
                f,
                "policy refused: its signature counter {counter} is below {floor}, the highest \
                 {role} counter of key {key} accepted so far (kept in {}): an older signed \
                 policy, refused as a rollback. Fly one signed with a counter of at least \
                 {floor}, or, to fly this one knowingly, reset the slot with `controller keys \
                 reset-counter --trust {} --slot {role}`",
                state.display(),
                key_file.display()
            ),
        }
    }
}

impl std::error::Error for StartRefusal {}

/// How a policy's signature was judged, as the swap record and the log say it.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SignatureNote {
    /// `unchecked` (no trusted key), `verified`, or the [`TrustError::code`] of the refusal
    /// (`unsigned`, `foreign-key`, `bad-signature`, `wrong-role`, `replayed`); empty when the
    /// file did not get that far.
    ///
    /// [`TrustError::code`]: policy::TrustError::code
    pub status: String,
    /// The signer's key id, when signed.
    pub signer: Option<String>,
    /// The signature's counter, when signed.
    pub counter: Option<u64>,
}

impl SignatureNote {
    /// What a file's envelope says, with `status`.
    pub fn of(view: &policy::PolicyView<'_>, status: &str) -> SignatureNote {
        SignatureNote {
            status: status.to_string(),
            signer: view.envelope().map(|e| e.signer_id().to_string()),
            counter: view.envelope().map(|e| e.counter()),
        }
    }
}

impl Trust {
    /// Trusts `key`; no counter accepted yet, and none kept beyond this process.
    pub fn new(key: [u8; PUBLIC_KEY_LEN]) -> Trust {
        Trust {
            key,
            last: [None, None],
            files: None,
        }
    }

    /// Reads the public key file `path` ([`read_key`]) and its counter state
    /// ([`counter_state_path`]; none yet when missing): the highest counters accepted with
    /// that key in earlier runs are the floor of this one.
    pub fn from_file(path: &Path) -> Result<Trust, TrustFileError> {
        let key = read_key(path, KeyKind::Public).map_err(TrustFileError::Key)?;
        let state = counter_state_path(path);
        let last = read_counters(&state, &key).map_err(TrustFileError::Counters)?;
        Ok(Trust {
            key,
            last,
            files: Some((path.to_path_buf(), state)),
        })
    }

    /// The counter state this trust keeps its counters in, when read from a key file.
    pub fn counter_state(&self) -> Option<&Path> {
        self.files.as_ref().map(|(_, s)| s.as_path())
    }

    /// Writes the counters accepted so far into the key's counter state (merged with what
    /// it holds: the higher counter of each slot stays). Nothing to do without a key file.
    pub fn save(&self) -> Result<(), CounterStateError> {
        let Some((_, state)) = &self.files else {
            return Ok(());
        };
        let mine = self.last;
        update_counters(state, &self.key, |disk| {
            let higher = |a: Option<u64>, b: Option<u64>| match (a, b) {
                (Some(a), Some(b)) => Some(a.max(b)),
                (a, b) => a.or(b),
            };
            [higher(disk[0], mine[0]), higher(disk[1], mine[1])]
        })
        .map(|_| ())
    }

    /// Checks a start policy: signed by the trusted key for its slot, and with a counter at
    /// least the highest accepted for the slot (in any run, as the counter state holds it),
    /// unless `flown_in_this_run` (a restarted controller given the start policy its run began
    /// with). Returns its counter; accepting it is [`Trust::accept`].
    pub fn check_start(
        &self,
        view: &policy::PolicyView<'_>,
        flown_in_this_run: bool,
    ) -> Result<u64, StartRefusal> {
        let c = self
            .check_signature(view)
            .map_err(StartRefusal::Signature)?;
        match (self.last(view.role()), &self.files) {
            (Some(floor), Some((key_file, state))) if c < floor && !flown_in_this_run => {
                Err(StartRefusal::RolledBack {
                    role: view.role(),
                    counter: c,
                    floor,
                    key: self.key_id(),
                    key_file: key_file.clone(),
                    state: state.clone(),
                })
            }
            _ => Ok(c),
        }
    }

    /// The trusted key's id.
    pub fn key_id(&self) -> KeyId {
        KeyId::of(&self.key)
    }

    /// The last counter accepted for `role`.
    pub fn last(&self, role: Role) -> Option<u64> {
        self.last[slot(role)]
    }

    /// Checks `view` (signed by the trusted key, for its role, counter above the last one
    /// accepted for it); returns its counter. Accepting it is [`Trust::accept`], once it flies.
    pub fn check(&self, view: &policy::PolicyView<'_>) -> Result<u64, policy::TrustError> {
        policy::check_trust(view, &self.key, self.last(view.role()))
    }

    /// Checks `view` like [`Trust::check`] but without the counter: a stored or start policy
    /// of this run, whose counter is compared by the caller.
    pub fn check_signature(
        &self,
        view: &policy::PolicyView<'_>,
    ) -> Result<u64, policy::TrustError> {
        policy::check_trust(view, &self.key, None)
    }

    /// Records that `role` now flies a policy with `counter`: later ones must be above it.
    pub fn accept(&mut self, role: Role, counter: u64) {
        let l = &mut self.last[slot(role)];
        *l = Some(l.map_or(counter, |x| x.max(counter)));
    }
}
