//! Why the start policies cannot fly ([`PolicyError`]), each message naming the file or the
//! scenario's key and what to do.
use msgs::policy::Role;

use crate::closed_loop::control::{
    BaseMismatch, FixedGain, LqrDesignError, ReelLaw, SatelliteBase, SatelliteLaw,
};

/// Why the start policies cannot fly.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyError {
    /// A start policy cannot be read.
    Unreadable { what: String, error: String },
    /// A start policy is not a valid policy for its slot.
    Invalid {
        what: String,
        role: Role,
        flag: &'static str,
        error: String,
    },
    /// The scenario's `[policies] fixed_gain` asked of a run whose controller is a process
    /// (`sil run`), which flies policy files only.
    FixedGainInProcessOnly { gain: FixedGain },
    /// The scenario's `[policies] reel_law` asked of a run whose controller is a process.
    ReelLawInProcessOnly { law: ReelLaw },
    /// The same for `[policies] scheduled_gain` or `lqr`.
    LawInProcessOnly { law: SatelliteLaw },
    /// The scenario's satellite law cannot be made (the LQR's design failed).
    LawRefused {
        law: SatelliteLaw,
        error: LqrDesignError,
    },
    /// The scenario's `[policies] satellite_base` asked of a run whose controller is a process.
    BaseInProcessOnly { base: SatelliteBase },
    /// The scenario's `[policies] satellite_base` goes with another satellite policy than the
    /// one planned (or none is).
    BaseRefused {
        base: SatelliteBase,
        error: BaseMismatch,
    },
}

impl std::fmt::Display for PolicyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PolicyError::Unreadable { what, error } => write!(f, "{what} cannot be read: {error}"),
            PolicyError::Invalid {
                what,
                role,
                flag,
                error,
            } => write!(
                f,
                "{what} is not a valid {role} policy: {error}. Check it with `controller policy \
                 verify FILE --role {role}`; fly another with {flag} FILE, or the baseline with \
                 --pd-only"
            ),
            PolicyError::FixedGainInProcessOnly { gain } => write!(
                f,
                "the scenario's [policies] fixed_gain ({}) flies only in-process (plant-sim \
                 simulate, plant-sim campaign, trainer eval); the controller process flies policy \
                 files: remove fixed_gain from the scenario, or fly --satellite-policy FILE or \
                 --pd-only",
                gain.label()
            ),
            PolicyError::ReelLawInProcessOnly { law } => write!(
                f,
                "the scenario's [policies] reel_law ({}) flies only in-process (plant-sim \
                 simulate, plant-sim campaign); the controller process flies policy files: \
                 remove reel_law from the scenario, or fly --tether-policy FILE or --pd-only",
                law.label()
            ),
            PolicyError::LawInProcessOnly { law } => write!(
                f,
                "the scenario's [policies] {} ({}) flies only in-process (plant-sim simulate, \
                 plant-sim campaign); the controller process flies policy files: remove {} from \
                 the scenario, or fly --satellite-policy FILE or --pd-only",
                law.key(),
                law.label(),
                law.key()
            ),
            PolicyError::LawRefused { law, error } => write!(
                f,
                "the scenario's [policies] {} ({}) cannot fly: {error}",
                law.key(),
                law.label()
            ),
            PolicyError::BaseInProcessOnly { base } => write!(
                f,
                "the scenario's [policies] satellite_base ({}) flies only in-process (plant-sim \
                 simulate, plant-sim campaign); the controller process flies policy files on PD: \
                 remove satellite_base and its satellite policy from the scenario, or fly \
                 --satellite-policy FILE of a policy trained on PD",
                base.label()
            ),
            PolicyError::BaseRefused { base, error } => write!(
                f,
                "the scenario's [policies] satellite_base ({}) cannot fly: {error}",
                base.label()
            ),
        }
    }
}

impl std::error::Error for PolicyError {}
