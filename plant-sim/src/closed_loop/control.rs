//! What an in-process run flies beside the control core's policies: an optional fixed extra
//! satellite gain (the simple controller a control engineer tunes by hand, the honest baseline
//! of a learned satellite level), in place of a satellite policy.
//!
//! The fixed gain is the core's extra law `controller::core::law::ExtraLaw::FixedGain`
//! ([`FixedGain::law`]), which `Controller::set_extra_law` sets: the core composes it with PD
//! under the thrust limit and the safety monitor, as it composes a learned term.
//! `plant-sim simulate`, campaigns and `trainer eval` all fly it so; the controller process
//! does not (`sil run` refuses a scenario that sets one).
use controller::core::law::ExtraLaw;
use controller::{Controller, Gains, StepError};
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

    /// The control core's extra law of this gain.
    pub fn law(&self) -> ExtraLaw {
        ExtraLaw::FixedGain {
            kp: self.kp,
            kd: self.kd,
        }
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

/// One control step from the state the controller sees.
pub trait ControlStep {
    /// The command answering `seen`, into `out` (as [`Controller::step`]).
    fn control(&mut self, seen: &State, out: &mut Command) -> Result<(), StepError>;
}

impl ControlStep for Controller {
    fn control(&mut self, seen: &State, out: &mut Command) -> Result<(), StepError> {
        self.step(seen, out)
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
