//! What an in-process run flies: the control core with its policies, plus, in place of a
//! satellite policy, an optional fixed extra satellite gain (the simple controller a control
//! engineer tunes by hand, the honest baseline of a learned satellite level).
//!
//! The fixed gain is `controller::core::law::fixed_gain_term` (the gains law with one gain pair,
//! clamped and kept within the thrust limit as a learned term is), applied on top of the
//! core's command to the state the core flew on. `plant-sim simulate`, campaigns and
//! `trainer eval` all fly it through [`InProcessController`]; the controller process does not
//! (`sil run` refuses a scenario that sets one).
use controller::core::law;
use controller::{Controller, Gains, Mode, StepError};
use msgs::{Command, State};

/// A fixed extra satellite gain: `u_l = kp (r^d - r) + kd (v^d - v)` per axis, on top of PD.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FixedGain {
    /// Proportional gain [s^-2].
    pub kp: f64,
    /// Derivative gain [s^-1].
    pub kd: f64,
}

impl FixedGain {
    /// A gain whose `kp` and `kd` are finite and >= 0.
    pub fn checked(kp: f64, kd: f64) -> Result<FixedGain, GainRefused> {
        for (name, value, unit) in [("kp", kp, "s^-2"), ("kd", kd, "s^-1")] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(GainRefused { name, value, unit });
            }
        }
        Ok(FixedGain { kp, kd })
    }

    /// Whether one satellite axis, seen as a double integrator under this gain plus the PD
    /// gains `pd` (kp2, kd2), sampled every `dt` with the command held, is stable: the
    /// closed loop's characteristic polynomial `z^2 - (2 - Kp dt^2/2 - Kd dt) z + (1 - Kd dt +
    /// Kp dt^2/2)` (Kp = kp + kp2, Kd = kd + kd2) has both roots inside the unit circle
    /// exactly when Kp > 0, Kd dt < 2 and Kp dt < 2 Kd (Jury). The tethers' and the orbit's
    /// terms are left out: at these gains they are small against the gains.
    pub fn sampled_loop_stable(&self, pd: &Gains, dt: f64) -> bool {
        let (kp, kd) = (self.kp + pd.kp2, self.kd + pd.kd2);
        kp > 0.0 && kd * dt < 2.0 && kp * dt < 2.0 * kd
    }

    /// `kp 10 s^-2, kd 4 s^-1`.
    pub fn label(&self) -> String {
        format!("kp {} s^-2, kd {} s^-1", self.kp, self.kd)
    }
}

impl std::fmt::Display for FixedGain {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.kp, self.kd)
    }
}

/// A gain value that cannot fly: `name` (`kp` or `kd`) is not finite and >= 0.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GainRefused {
    pub name: &'static str,
    pub value: f64,
    pub unit: &'static str,
}

impl GainRefused {
    /// What is allowed, for messages: `must be finite and >= 0 [s^-2]`.
    pub fn allowed(&self) -> String {
        format!("must be finite and >= 0 [{}]", self.unit)
    }
}

/// One control step from the state the controller sees: the control core alone
/// ([`Controller`]) or with a fixed gain ([`InProcessController`]).
pub trait ControlStep {
    /// The command answering `seen`, into `out` (as [`Controller::step`]).
    fn control(&mut self, seen: &State, out: &mut Command) -> Result<(), StepError>;
}

impl ControlStep for Controller {
    fn control(&mut self, seen: &State, out: &mut Command) -> Result<(), StepError> {
        self.step(seen, out)
    }
}

/// The control core and, when set, a fixed extra satellite gain on top of its command. The
/// gain stands in for a satellite policy, so the core should fly none (the callers that build
/// one from a plan or an arm make sure of it).
#[derive(Debug)]
pub struct InProcessController {
    pub core: Controller,
    pub fixed_gain: Option<FixedGain>,
}

impl InProcessController {
    pub fn new(core: Controller, fixed_gain: Option<FixedGain>) -> InProcessController {
        InProcessController { core, fixed_gain }
    }
}

impl ControlStep for InProcessController {
    fn control(&mut self, seen: &State, out: &mut Command) -> Result<(), StepError> {
        self.core.step(seen, out)?;
        add_fixed_gain(&mut self.core, self.fixed_gain, seen, out);
        Ok(())
    }
}

/// Adds the fixed gain `gain` (when set) to `out`, the command `core` just computed for
/// `seen`: what [`InProcessController`] does after the core's step, for a batch of lanes too.
pub fn add_fixed_gain(
    core: &mut Controller,
    gain: Option<FixedGain>,
    seen: &State,
    out: &mut Command,
) {
    let Some(g) = gain else { return };
    // Open loop (`controller = "none"`) flies nothing, the fixed gain included.
    if core.config().mode == Mode::Pd {
        // On the state the control law flew: the navigation filter's estimate when it is on,
        // else the state seen.
        let flown = out
            .estimated()
            .map_or(*seen, |y| State::new(seen.step, seen.t, *y));
        let reference = core.last_reference();
        let u_l = law::fixed_gain_term(g.kp, g.kd, &out.u, &flown, reference);
        for (u, l) in out.u.iter_mut().zip(u_l) {
            *u += l;
        }
        // The filter predicts the next state with the command finally sent.
        core.command_sent(out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_sampled_loop_limit_is_kd_dt_below_2_and_kp_dt_below_2_kd() {
        let pd = Gains::default(); // kp2 1, kd2 2
        let dt = 0.01;
        assert!(FixedGain { kp: 0.0, kd: 0.0 }.sampled_loop_stable(&pd, dt));
        assert!(FixedGain { kp: 1e4, kd: 150.0 }.sampled_loop_stable(&pd, dt));
        // Kd = 198 + 2 = 200: Kd dt = 2.
        assert!(!FixedGain {
            kp: 10.0,
            kd: 198.0
        }
        .sampled_loop_stable(&pd, dt));
        // Kp dt = 2 Kd: 1 + kp = 200 * (kd + 2).
        assert!(!FixedGain { kp: 799.0, kd: 2.0 }.sampled_loop_stable(&pd, dt));
        assert!(FixedGain { kp: 798.0, kd: 2.0 }.sampled_loop_stable(&pd, dt));
        let none = Gains {
            kp2: 0.0,
            kd2: 0.0,
            ..pd
        };
        assert!(!FixedGain { kp: 0.0, kd: 1.0 }.sampled_loop_stable(&none, dt));
    }

    #[test]
    fn a_gain_must_be_finite_and_not_negative() {
        let e = FixedGain::checked(-1.0, 4.0).unwrap_err();
        assert_eq!((e.name, e.value), ("kp", -1.0));
        assert_eq!(e.allowed(), "must be finite and >= 0 [s^-2]");
        let e = FixedGain::checked(1.0, f64::NAN).unwrap_err();
        assert_eq!(
            (e.name, e.allowed().as_str()),
            ("kd", "must be finite and >= 0 [s^-1]")
        );
        assert!(FixedGain::checked(0.0, 0.0).is_ok());
    }
}
