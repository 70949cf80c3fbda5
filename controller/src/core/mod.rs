//! The control core: reference (Eqs. 60-62), PD baseline (Eqs. 34, 56) and the composition of
//! baseline and learned terms (Eq. 12). No heap, no syscalls, no locks, no logging.

pub mod math;
pub mod normalise;
pub mod pd;
pub mod reference;

use msgs::{command_flags, Command, State};

use self::pd::Gains;
use self::reference::{Reference, ReferenceParams};

/// What the controller computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// PD baseline (plus the learned terms, once policies are loaded).
    Pd,
    /// Every command zero: the open-loop plant.
    None,
}

/// Everything the control law needs, fixed before the first step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    pub mode: Mode,
    pub gains: Gains,
    pub reference: ReferenceParams,
}

/// Why a control step produced no command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepError {
    /// The state holds a NaN or an infinity at the given index (time is index 18).
    NonFiniteState { index: usize },
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StepError::NonFiniteState { index } => write!(
                f,
                "state value {index} is not finite; the plant diverged or the message is corrupt, \
                 so no command was computed"
            ),
        }
    }
}

impl core::error::Error for StepError {}

/// The control law as a plain struct: one [`Controller::step`] per control period.
#[derive(Debug, Clone)]
pub struct Controller {
    config: ControllerConfig,
    last_reference: Reference,
}

impl Controller {
    pub fn new(config: ControllerConfig) -> Controller {
        Controller {
            config,
            last_reference: Reference::at(0.0, &config.reference),
        }
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The reference evaluated at the last stepped state's time.
    pub fn last_reference(&self) -> &Reference {
        &self.last_reference
    }

    /// Computes the command answering `state` into `out`.
    ///
    /// Only the control fields of `out` (`answers_step`, `nu`, `u`, `flags`, `policy_hash`) are
    /// written; time stamps belong to the caller. On error `out` is left untouched.
    pub fn step(&mut self, state: &State, out: &mut Command) -> Result<(), StepError> {
        if !state.t.is_finite() {
            return Err(StepError::NonFiniteState { index: 18 });
        }
        if let Some(index) = state.y.iter().position(|v| !v.is_finite()) {
            return Err(StepError::NonFiniteState { index });
        }
        let reference = Reference::at(state.t, &self.config.reference);
        self.last_reference = reference;
        out.answers_step = state.step;
        out.policy_hash = 0;
        match self.config.mode {
            Mode::None => {
                out.nu = [0.0; 3];
                out.u = [0.0; 6];
                out.flags = command_flags::OPEN_LOOP;
            }
            Mode::Pd => {
                // Eq. (12): nu = nu_b + nu_l, u = u_b + u_l; the learned terms are zero until
                // policies are loaded.
                let nu_b = pd::reel_voltage(&self.config.gains, state, &reference);
                let u_b = pd::thrust(&self.config.gains, state, &reference);
                let nu_l = [0.0; 3];
                let u_l = [0.0; 6];
                for j in 0..3 {
                    out.nu[j] = nu_b[j] + nu_l[j];
                }
                for k in 0..6 {
                    out.u[k] = u_b[k] + u_l[k];
                }
                out.flags = 0;
            }
        }
        Ok(())
    }
}
