//! What an in-process run flies beside the control core's policies, in place of a satellite
//! policy: a fixed extra satellite gain (the simple controller a control engineer tunes by
//! hand, the honest baseline of a learned satellite level), a gain scheduled from soft to stiff
//! over the first seconds ([`ScheduledGain`]), or the LQR's thrusts ([`LqrArm`]).
//!
//! Each is one of the core's extra laws `controller::core::law::ExtraLaw` ([`FixedGain::law`],
//! [`SatelliteLaw::law`]), which `Controller::set_extra_law` sets: the core composes it with
//! PD under the thrust limit and the safety monitor, as it composes a learned term.
//! `plant-sim simulate`, campaigns and `trainer eval` all fly it so; the controller process
//! does not (`sil run` refuses a scenario that sets one).
use controller::core::feed_forward::DisturbanceFeedForward;
use controller::core::law::{ExtraLaw, TetherLaw};
use controller::{Controller, Gains, StepError};
use msgs::{Command, State};

use plant::params::Params;

mod base;
pub mod design;
mod lqr;

pub use base::{BaseMismatch, SatelliteBase};
pub use lqr::{LqrArm, LqrDesignError};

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

/// A satellite gain scheduled on the time since the start of the run: `soft` until `from`
/// [s], `stiff` from `to` [s] on, blended linearly in between (the core's
/// `ExtraLaw::ScheduledGain`). Soft while the formation settles from its dispersed start,
/// where a stiff gain pays in peak thrust; stiff after, where it buys position accuracy.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ScheduledGain {
    pub soft: FixedGain,
    pub stiff: FixedGain,
    /// End of the soft gain [s].
    pub from: f64,
    /// Start of the stiff gain [s].
    pub to: f64,
}

impl ScheduledGain {
    /// A schedule whose times are finite, `0 <= from <= to` (the gains are checked by
    /// [`FixedGain::checked`] first); the refusal names the key, its value and what is allowed.
    pub fn checked(
        soft: FixedGain,
        stiff: FixedGain,
        from: f64,
        to: f64,
    ) -> Result<ScheduledGain, ScheduleRefused> {
        if !(from.is_finite() && from >= 0.0) {
            return Err(ScheduleRefused {
                name: "from",
                value: from,
                allowed: "must be finite and >= 0 [s] (the time the soft gain starts to blend \
                          into the stiff one)"
                    .into(),
            });
        }
        if !(to.is_finite() && to >= from) {
            return Err(ScheduleRefused {
                name: "to",
                value: to,
                allowed: format!(
                    "must be finite and >= from ({from} s) [s] (the time the stiff gain is \
                     reached)"
                ),
            });
        }
        Ok(ScheduledGain {
            soft,
            stiff,
            from,
            to,
        })
    }

    /// The same schedule with `stiff` as its stiff gain (what `campaign tune` searches).
    pub fn with_stiff(&self, stiff: FixedGain) -> ScheduledGain {
        ScheduledGain { stiff, ..*self }
    }

    /// The control core's extra law of this schedule.
    pub fn law(&self) -> ExtraLaw {
        ExtraLaw::ScheduledGain {
            kp0: self.soft.kp,
            kd0: self.soft.kd,
            kp1: self.stiff.kp,
            kd1: self.stiff.kd,
            from: self.from,
            to: self.to,
        }
    }

    /// `kp 5 s^-2, kd 20 s^-1 until 2 s, kp 40 s^-2, kd 60 s^-1 from 6 s`.
    pub fn label(&self) -> String {
        format!(
            "{} until {} s, {} from {} s",
            self.soft.label(),
            self.from,
            self.stiff.label(),
            self.to
        )
    }
}

/// A schedule value that cannot fly: `name` (`from` or `to`) with `value`.
#[derive(Debug, Clone, PartialEq)]
pub struct ScheduleRefused {
    pub name: &'static str,
    pub value: f64,
    pub allowed: String,
}

/// A classical satellite law flown in place of a satellite policy, beside the fixed gain: the
/// scheduled gain (`scheduled_gain = { .. }`), the LQR (`lqr = { .. }`) or the scheduled gain
/// with the navigation filter's estimated disturbance fed forward
/// (`disturbance_feed_forward = { scheduled_gain = { .. }, gain = .. }`, the core's
/// `feed_forward.rs`; it needs the filter), the keys of a scenario's `[policies]` and of a
/// campaign arm alike.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SatelliteLaw {
    Scheduled(ScheduledGain),
    Lqr(LqrArm),
    FeedForward(ScheduledGain, DisturbanceFeedForward),
}

impl SatelliteLaw {
    /// The key that sets it.
    pub fn key(&self) -> &'static str {
        match self {
            SatelliteLaw::Scheduled(_) => "scheduled_gain",
            SatelliteLaw::Lqr(_) => "lqr",
            SatelliteLaw::FeedForward(..) => "disturbance_feed_forward",
        }
    }

    /// The disturbance feed-forward the law flies beside its extra law, if any
    /// (`Controller::set_disturbance_feed_forward`).
    pub fn feed_forward(&self) -> Option<DisturbanceFeedForward> {
        match self {
            SatelliteLaw::FeedForward(_, ff) => Some(*ff),
            _ => None,
        }
    }

    /// Why the law cannot fly with the navigation filter `filter_on` or not: the feed-forward
    /// flies the filter's estimate of the disturbance.
    pub fn needs_filter(&self, filter_on: bool) -> Result<(), String> {
        match self {
            SatelliteLaw::FeedForward(..) if !filter_on => Err(
                "the disturbance feed-forward flies the navigation filter's estimate of the \
                 disturbance, and the filter is off: switch it on ([estimator] enabled = true in \
                 a scenario, estimator = true in a campaign arm)"
                    .into(),
            ),
            _ => Ok(()),
        }
    }

    /// The control core's extra law for a scenario's PD `gains`, `nominal` model and control
    /// period `dt` [s] (the LQR is designed on them: [`LqrArm::table`]).
    pub fn law(
        &self,
        gains: &Gains,
        nominal: &Params,
        dt: f64,
    ) -> Result<ExtraLaw, LqrDesignError> {
        Ok(match self {
            SatelliteLaw::Scheduled(g) => g.law(),
            SatelliteLaw::Lqr(l) => ExtraLaw::Lqr(l.table(gains, nominal, dt)?),
            SatelliteLaw::FeedForward(g, _) => g.law(),
        })
    }

    pub fn label(&self) -> String {
        match self {
            SatelliteLaw::Scheduled(g) => format!("scheduled gain {}", g.label()),
            SatelliteLaw::Lqr(l) => l.label(),
            SatelliteLaw::FeedForward(g, ff) => format!(
                "scheduled gain {} and {} x the estimated disturbance fed forward",
                g.label(),
                ff.gain
            ),
        }
    }

    /// `{"scheduled_gain": {..}}` or `{"lqr": {..}}`'s value, for `campaign.json` and
    /// `summary.json`.
    pub fn to_json(&self) -> serde_json::Value {
        match self {
            SatelliteLaw::Scheduled(g) => serde_json::json!({
                "soft": {"kp": g.soft.kp, "kd": g.soft.kd},
                "stiff": {"kp": g.stiff.kp, "kd": g.stiff.kd},
                "from": g.from, "to": g.to}),
            SatelliteLaw::Lqr(l) => {
                serde_json::json!({"position": l.position, "velocity": l.velocity})
            }
            SatelliteLaw::FeedForward(g, ff) => serde_json::json!({
                "scheduled_gain": SatelliteLaw::Scheduled(*g).to_json(), "gain": ff.gain}),
        }
    }

    /// The value as a scenario's `[policies]` writes it (a replay's scenario file).
    pub fn to_toml(&self) -> toml::Value {
        let mut t = toml::Table::new();
        let gain = |g: &FixedGain| {
            let mut t = toml::Table::new();
            t.insert("kp".into(), toml::Value::Float(g.kp));
            t.insert("kd".into(), toml::Value::Float(g.kd));
            toml::Value::Table(t)
        };
        match self {
            SatelliteLaw::Scheduled(g) => {
                t.insert("soft".into(), gain(&g.soft));
                t.insert("stiff".into(), gain(&g.stiff));
                t.insert("from".into(), toml::Value::Float(g.from));
                t.insert("to".into(), toml::Value::Float(g.to));
            }
            SatelliteLaw::Lqr(l) => {
                t.insert("position".into(), toml::Value::Float(l.position));
                t.insert("velocity".into(), toml::Value::Float(l.velocity));
            }
            SatelliteLaw::FeedForward(g, ff) => {
                t.insert(
                    "scheduled_gain".into(),
                    SatelliteLaw::Scheduled(*g).to_toml(),
                );
                t.insert("gain".into(), toml::Value::Float(ff.gain));
            }
        }
        toml::Value::Table(t)
    }

    /// Reads `v`, the value of key `key` (`scheduled_gain`, `lqr` or
    /// `disturbance_feed_forward`; `prefix` is the dotted path before it, for messages), checked
    /// key by key.
    pub fn parse(key: &str, prefix: &str, v: &toml::Value) -> Result<SatelliteLaw, LawRefused> {
        let at = |k: &str| format!("{prefix}{key}.{k}");
        let refuse = |key: String, value: &dyn std::fmt::Display, allowed: String| LawRefused {
            key,
            value: value.to_string(),
            allowed,
        };
        let (example, keys): (&str, &[&str]) = match key {
            "disturbance_feed_forward" => (
                "e.g. { scheduled_gain = { soft = { kp = 5.0, kd = 20.0 }, stiff = { kp = 160.0, \
                 kd = 15.0 }, from = 0.0, to = 4.0 }, gain = 1.0 } (gain: the share of the \
                 filter's estimated disturbance fed forward, 0 to 2)",
                &["scheduled_gain", "gain"],
            ),
            "scheduled_gain" => (
                "e.g. { soft = { kp = 5.0, kd = 20.0 }, stiff = { kp = 40.0, kd = 60.0 }, from = \
                 2.0, to = 8.0 } (kp [s^-2], kd [s^-1], from and to [s] since the start)",
                &["soft", "stiff", "from", "to"],
            ),
            _ => (
                "e.g. { position = 0.02, velocity = 0.05 } (Bryson's values [m], [m/s])",
                &["position", "velocity"],
            ),
        };
        let toml::Value::Table(t) = v else {
            return Err(refuse(
                format!("{prefix}{key}"),
                v,
                format!("must be a table, {example}"),
            ));
        };
        if let Some((k, x)) = t.iter().find(|(k, _)| !keys.contains(&k.as_str())) {
            return Err(refuse(
                at(k),
                x,
                format!("{k} is not a key of {key}: use {}", keys.join(", ")),
            ));
        }
        if let Some(missing) = keys.iter().find(|k| !t.contains_key(**k)) {
            return Err(refuse(
                format!("{prefix}{key}"),
                v,
                format!("{missing} is missing, {example}"),
            ));
        }
        let number = |x: &toml::Value, k: String| -> Result<f64, LawRefused> {
            match x {
                toml::Value::Float(f) => Ok(*f),
                toml::Value::Integer(i) => Ok(*i as f64),
                other => Err(refuse(k, other, "must be a number".into())),
            }
        };
        let refused = |e: ScheduleRefused| refuse(at(e.name), &e.value, e.allowed);
        if key == "disturbance_feed_forward" {
            let g = number(&t["gain"], at("gain"))?;
            let ff = DisturbanceFeedForward::checked(g).map_err(|g| {
                refuse(
                    at("gain"),
                    &g,
                    "must be a number from 0 to 2 (1: all of the filter's \
                                        estimated disturbance fed forward)"
                        .into(),
                )
            })?;
            let inner = format!("{prefix}{key}.");
            return match SatelliteLaw::parse("scheduled_gain", &inner, &t["scheduled_gain"])? {
                SatelliteLaw::Scheduled(s) => Ok(SatelliteLaw::FeedForward(s, ff)),
                _ => unreachable!("scheduled_gain parses as a schedule"),
            };
        }
        if key == "lqr" {
            let position = number(&t["position"], at("position"))?;
            let velocity = number(&t["velocity"], at("velocity"))?;
            return LqrArm::checked(position, velocity)
                .map(SatelliteLaw::Lqr)
                .map_err(refused);
        }
        let gain = |k: &str| -> Result<FixedGain, LawRefused> {
            let want = "must be a table { kp = .., kd = .. } (kp [s^-2], kd [s^-1])";
            let toml::Value::Table(g) = &t[k] else {
                return Err(refuse(at(k), &t[k], want.into()));
            };
            if let Some((n, x)) = g.iter().find(|(n, _)| *n != "kp" && *n != "kd") {
                return Err(refuse(
                    format!("{}.{n}", at(k)),
                    x,
                    format!("{n} is not a key of a gain: use kp [s^-2] and kd [s^-1]"),
                ));
            }
            let (Some(kp), Some(kd)) = (g.get("kp"), g.get("kd")) else {
                return Err(refuse(
                    at(k),
                    &t[k],
                    format!("needs both kp and kd: {want}"),
                ));
            };
            let kp = number(kp, format!("{}.kp", at(k)))?;
            let kd = number(kd, format!("{}.kd", at(k)))?;
            FixedGain::checked(kp, kd)
                .map_err(|e| refuse(format!("{}.{}", at(k), e.name), &e.value, e.allowed()))
        };
        let (soft, stiff) = (gain("soft")?, gain("stiff")?);
        let from = number(&t["from"], at("from"))?;
        let to = number(&t["to"], at("to"))?;
        ScheduledGain::checked(soft, stiff, from, to)
            .map(SatelliteLaw::Scheduled)
            .map_err(refused)
    }
}

/// Why a `scheduled_gain` or `lqr` value was refused: `key` (its full dotted path) = `value`
/// is not allowed: `allowed`.
#[derive(Debug, Clone, PartialEq)]
pub struct LawRefused {
    pub key: String,
    pub value: String,
    pub allowed: String,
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
    pub fn ramp_voltage_per_speed(nominal: &Params) -> f64 {
        let (tm, b) = ReelLaw::reel_constants(nominal);
        1.0 / (tm * b)
    }

    /// The nominal reel's motor time constant Tm = Ra J / (ke km) [s] and voltage gain
    /// b = Dr / (Tm ke) [m/(V s^2)], as the navigation filter takes them.
    pub fn reel_constants(nominal: &Params) -> (f64, f64) {
        let tm = nominal.motor_time_constant();
        (tm, nominal.drum / (tm * nominal.ke))
    }

    /// The control core's tether law of this law on the `nominal` model (the one the
    /// navigation filter takes: the flight computer knows only that).
    pub fn law(&self, nominal: &Params) -> TetherLaw {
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
    pub fn sampled_loop_stable(&self, pd: &Gains, nominal: &Params, dt: f64) -> bool {
        let (kp, kd) = (self.kp + pd.kp1, self.kd + pd.kd1);
        let (tm, b) = ReelLaw::reel_constants(nominal);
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
        // Table 1, the default scenario's nominal plant.
        let nominal = Params::default();
        let (pd, dt) = (Gains::default(), 0.01);
        // Table 1: ke / Dr = 5.5 V s/m.
        let ff = ReelLaw::ramp_voltage_per_speed(&nominal);
        assert!((ff - 5.5).abs() < 1e-12, "{ff}");
        let law = |kp, kd| ReelLaw::checked(kp, kd, true).unwrap();
        assert!(law(0.0, 0.0).sampled_loop_stable(&pd, &nominal, dt));
        assert!(law(100.0, 10.0).sampled_loop_stable(&pd, &nominal, dt));
        // The speed loop alone: the pole exp(-dt/Tm) - b Tm (1 - q) Kd leaves the unit circle
        // at Kd = (1 + q) / (b Tm (1 - q)), 2 / (b dt) to first order: about 90 V s/m.
        let (tm, b) = ReelLaw::reel_constants(&nominal);
        let q = (-dt / tm).exp();
        let kd_max = (1.0 + q) / (b * tm * (1.0 - q));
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
