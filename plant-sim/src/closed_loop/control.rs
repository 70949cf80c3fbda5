//! What an in-process run flies beside the control core's policies: an optional fixed extra
//! satellite gain (the simple controller a control engineer tunes by hand, the honest baseline
//! of a learned satellite level), in place of a satellite policy.
//!
//! The fixed gain is the core's extra law `controller::core::law::ExtraLaw::FixedGain`
//! ([`FixedGain::law`]), which `Controller::set_extra_law` sets: the core composes it with PD
//! under the thrust limit and the safety monitor, as it composes a learned term.
//! `plant-sim simulate`, campaigns and `trainer eval` all fly it so; the controller process
//! does not (`sil run` refuses a scenario that sets one).
use controller::core::law::{ExtraLaw, TetherLaw};
use controller::{Controller, Gains, StepError};
use msgs::estimator::EstimatorSettings;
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

/// A tuned reel law, the classical counterpart of a learned tether level: PD's structure on
/// the reels with its own gains on top of PD's, `nu_x = ff + kp (l_d - l) + kd (ldot_d -
/// ldot)` per reel [V], plus (when `feed_forward`) the deployment ramp's voltage
/// `ff = (ke / Dr) ldot_d` of the nominal model. It is the core's
/// `controller::core::law::TetherLaw::Reel` ([`ReelLaw::law`]), which
/// `Controller::set_tether_law` sets, in place of a tether policy. In-process runs only, as
/// [`FixedGain`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ReelLaw {
    /// Length gain [V/m], on top of PD's kp1.
    pub kp: f64,
    /// Speed gain [V s/m], on top of PD's kd1.
    pub kd: f64,
    /// The ramp's feed-forward voltage on (true) or off.
    pub feed_forward: bool,
}

impl ReelLaw {
    /// A law whose `kp` and `kd` are finite and >= 0.
    pub fn checked(kp: f64, kd: f64, feed_forward: bool) -> Result<ReelLaw, GainRefused> {
        for (name, value, unit) in [("kp", kp, "V/m"), ("kd", kd, "V s/m")] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(GainRefused { name, value, unit });
            }
        }
        Ok(ReelLaw {
            kp,
            kd,
            feed_forward,
        })
    }

    /// The voltage per reel speed [V s/m] that holds a reel of the nominal model at a
    /// constant speed: Eq. (6) at rest without disturbance, `0 = -ldot/Tm + b nu` with the
    /// voltage gain b = Dr / (Tm ke), gives `nu = ldot / (Tm b) = (ke / Dr) ldot`.
    pub fn ramp_voltage_per_speed(nominal: &EstimatorSettings) -> f64 {
        1.0 / (nominal.motor_time_constant * nominal.voltage_gain)
    }

    /// The control core's tether law of this law on the `nominal` model (the one the
    /// navigation filter takes: the flight computer knows only that).
    pub fn law(&self, nominal: &EstimatorSettings) -> TetherLaw {
        TetherLaw::Reel {
            kp: self.kp,
            kd: self.kd,
            feed_forward: if self.feed_forward {
                ReelLaw::ramp_voltage_per_speed(nominal)
            } else {
                0.0
            },
        }
    }

    /// Whether one reel's error loop, Eq. (6) on the nominal model
    /// (`e'' = -e'/Tm - b (Kp e + Kd e')`, Kp = kp + kp1, Kd = kd + kd1, the disturbance left
    /// out), sampled every `dt`
    /// with the voltage held, is stable. The zero-order hold of `[[0, 1], [0, -1/Tm]]`,
    /// `[0, b]` is exact: with `q = exp(-dt/Tm)`, `Ad = [[1, Tm (1 - q)], [0, q]]` and
    /// `Bd = b Tm [dt - Tm (1 - q), 1 - q]`; the closed loop `Ad - Bd [Kp, Kd]` has both
    /// eigenvalues inside the unit circle exactly when |det| < 1 and |trace| < 1 + det
    /// (Jury). The reel disturbance moves the damping 1/Tm by at most Dr/Tm (5 %).
    pub fn sampled_loop_stable(&self, pd: &Gains, nominal: &EstimatorSettings, dt: f64) -> bool {
        let (kp, kd) = (self.kp + pd.kp1, self.kd + pd.kd1);
        let (tm, b) = (nominal.motor_time_constant, nominal.voltage_gain);
        let q = (-dt / tm).exp();
        let (a12, a22) = (tm * (1.0 - q), q);
        let (b1, b2) = (b * tm * (dt - tm * (1.0 - q)), b * tm * (1.0 - q));
        let m = [[1.0 - b1 * kp, a12 - b1 * kd], [-b2 * kp, a22 - b2 * kd]];
        let det = m[0][0] * m[1][1] - m[0][1] * m[1][0];
        let trace = m[0][0] + m[1][1];
        det.abs() < 1.0 && trace.abs() < 1.0 + det
    }

    /// `kp 20 V/m, kd 1 V s/m, with the ramp's feed-forward`.
    pub fn label(&self) -> String {
        format!(
            "kp {} V/m, kd {} V s/m, {} the ramp's feed-forward",
            self.kp,
            self.kd,
            if self.feed_forward { "with" } else { "without" }
        )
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
    use crate::closed_loop::scenario::Scenario;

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
    fn the_reel_loop_limit_is_the_sampled_loop_of_eq_6() {
        let nominal = Scenario::default().nominal;
        let (pd, dt) = (Gains::default(), 0.01);
        // Table 1: ke / Dr = 5.5 V s/m.
        let ff = ReelLaw::ramp_voltage_per_speed(&nominal);
        assert!((ff - 5.5).abs() < 1e-12, "{ff}");
        let law = |kp, kd| ReelLaw::checked(kp, kd, true).unwrap();
        assert!(law(0.0, 0.0).sampled_loop_stable(&pd, &nominal, dt));
        assert!(law(100.0, 10.0).sampled_loop_stable(&pd, &nominal, dt));
        // The speed loop alone: the pole exp(-dt/Tm) - b Tm (1 - q) Kd leaves the unit circle
        // at Kd = (1 + q) / (b Tm (1 - q)), 2 / (b dt) to first order: about 90 V s/m.
        let q = (-dt / nominal.motor_time_constant).exp();
        let kd_max = (1.0 + q) / (nominal.voltage_gain * nominal.motor_time_constant * (1.0 - q));
        assert!((kd_max - 90.0).abs() < 1.0, "{kd_max}");
        let none = Gains {
            kp1: 0.0,
            kd1: 0.0,
            ..pd
        };
        assert!(law(1e-9, 0.99 * kd_max).sampled_loop_stable(&none, &nominal, dt));
        assert!(!law(1e-9, 1.01 * kd_max).sampled_loop_stable(&none, &nominal, dt));
        // A stiff length gain goes unstable too.
        assert!(!law(1e5, 10.0).sampled_loop_stable(&pd, &nominal, dt));
        let off = law(3.0, 1.0);
        assert_eq!(
            ReelLaw {
                feed_forward: false,
                ..off
            }
            .law(&nominal),
            TetherLaw::Reel {
                kp: 3.0,
                kd: 1.0,
                feed_forward: 0.0
            }
        );
        let e = ReelLaw::checked(1.0, -2.0, true).unwrap_err();
        assert_eq!(
            (e.name, e.allowed().as_str()),
            ("kd", "must be finite and >= 0 [V s/m]")
        );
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
