//! The learned terms of Eq. (12) from a policy's de-normalised outputs (Eq. 14), under the
//! policy's output law (`msgs::policy::Law`), clamped to the paper's ranges.
//!
//! - [`Law::Direct`] (the paper's): the outputs are nu_l [V] and u_l [m/s^2] themselves.
//! - [`Law::Gains`] (a gain-scheduled residual): the outputs are gains on the tracking error
//!   `e = reference - state`, and the term is computed here every control period from the
//!   state, so a policy that is evaluated less often (or held in training) still closes a
//!   feedback loop at the control rate.
//!
//! Whatever the law and whatever bounds a file declares, each component of a learned term is
//! clamped to [`TETHER_ACTION_RANGE`] (+-8 V) or [`SATELLITE_ACTION_RANGE`] (+-1 m/s^2): the
//! baseline is the proven-stable part, the learned term only ever adds a bounded correction.
//! A NaN passes the clamp unchanged, for the safety monitor to see.
use msgs::policy::Law;

use super::lqr::{scheduling_length, LqrSchedule, DEPLOYMENT_TABLE_POINTS};
use super::math::{Fast, Real};
use super::normalise::{
    self, ActionBounds, SATELLITE_ACTION_RANGE, SATELLITE_ACT_DIM, TETHER_ACTION_RANGE,
    TETHER_ACT_DIM,
};
use super::reference::{Deviation, Reference};
use msgs::State;

/// The gain-law output ranges the trainer uses for the tether agent: the feed-forward ff in
/// [-8, 8] V (covers the 5.5 V the 1 m/s ramp needs), kp in [0, 100] V/m, kd in [0, 10] V s/m.
/// At the top of both, the reel loop (Eq. 6 with PD's 7 V/m, 1 V s/m) has its poles at about
/// -8 and -28 rad/s, far inside the 10 ms sampling limit.
pub const TETHER_GAIN_BOUNDS: ActionBounds<TETHER_ACT_DIM> = ActionBounds {
    min: [-8.0, 0.0, 0.0],
    max: [8.0, 100.0, 10.0],
};

/// The gain-law output ranges the trainer uses for the satellite agent: kp in [0, 60] s^-2 and
/// kd in [0, 20] s^-1 per satellite (with PD's 1 s^-2, 2 s^-1 on top: poles near -3 and
/// -19 rad/s at the top of both).
pub const SATELLITE_GAIN_BOUNDS: ActionBounds<SATELLITE_ACT_DIM> = ActionBounds {
    min: [0.0; SATELLITE_ACT_DIM],
    max: [60.0, 20.0, 60.0, 20.0, 60.0, 20.0],
};

/// The action bounds a trainer gives a tether agent of `law`.
pub const fn tether_action_bounds(law: Law) -> ActionBounds<TETHER_ACT_DIM> {
    match law {
        Law::Direct => normalise::default_tether_action_bounds(),
        Law::Gains => TETHER_GAIN_BOUNDS,
    }
}

/// The action bounds a trainer gives a satellite agent of `law`.
pub const fn satellite_action_bounds(law: Law) -> ActionBounds<SATELLITE_ACT_DIM> {
    match law {
        Law::Direct => normalise::default_satellite_action_bounds(),
        Law::Gains => SATELLITE_GAIN_BOUNDS,
    }
}

/// The learned reel voltages nu_l [V] of Eq. (12) from the de-normalised outputs `g`, on the
/// state's deviation `d` from the reference ([`Deviation::of`]), in [`Fast`].
pub fn tether_term(law: Law, g: &[Real; TETHER_ACT_DIM], d: &Deviation) -> [Real; TETHER_ACT_DIM] {
    let g = g.map(|v| v as Fast);
    let nu = match law {
        Law::Direct => g,
        Law::Gains => {
            // nu_l_j = ff + kp (l_d - l_j) + kd (a - ldot_j), one gain set for the three reels.
            let [ff, kp, kd] = g;
            core::array::from_fn(|j| ff + kp * -d.length[j] + kd * -d.reel_speed[j])
        }
    };
    clamped(nu, TETHER_ACTION_RANGE)
}

/// The learned thrusts u_l [m/s^2] of Eq. (12) from the de-normalised outputs `g`, on the
/// state's deviation `d` from the reference, in [`Fast`].
pub fn satellite_term(
    law: Law,
    g: &[Real; SATELLITE_ACT_DIM],
    d: &Deviation,
) -> [Real; SATELLITE_ACT_DIM] {
    let g = g.map(|v| v as Fast);
    let u = match law {
        Law::Direct => g,
        Law::Gains => {
            // u_l_i = kp_i (r_i^d - r_i) + kd_i (v_i^d - v_i), per axis, gains [kp_i, kd_i].
            core::array::from_fn(|k| {
                let i = k / 2;
                let (kp, kd) = (g[2 * i], g[2 * i + 1]);
                kp * -d.position[k] + kd * -d.velocity[k]
            })
        }
    };
    clamped(u, SATELLITE_ACTION_RANGE)
}

/// The thrust bound per axis [m/s^2] that a learned term may not push the total command past
/// (the paper's "+-1 N", which can only be m/s^2: docs/model.md, "Plant").
pub const THRUST_LIMIT: Real = 1.0;

/// Limits the learned thrust `u_l` so that each total component `u_b + u_l` stays within
/// +-[`THRUST_LIMIT`], or, where the PD term alone is already beyond it, no further from zero
/// than PD's own: the learned term only ever corrects inside the bound, the baseline keeps its
/// authority. A NaN stays a NaN.
pub fn within_thrust_limit(u_b: &[Real; SATELLITE_ACT_DIM], u_l: &mut [Real; SATELLITE_ACT_DIM]) {
    // In [`Fast`]: on the target a command rounded to f32 moves the bound by 6e-8 m/s^2.
    let limit = THRUST_LIMIT as Fast;
    for (l, &b) in u_l.iter_mut().zip(u_b) {
        let b = b as Fast;
        let hi = (limit - b).max(0.0);
        let lo = (-limit - b).min(0.0);
        *l = (*l as Fast).clamp(lo, hi) as Real;
    }
}

/// A control law the core flies on top of PD beside (or in place of) the learned terms of
/// Eq. (12), set by [`crate::Controller::set_extra_law`] and composed by
/// [`crate::Controller::complete`] with the same thrust limit and safety monitor as a
/// learned term. Each variant is a satellite-level law; it stands in for a satellite policy,
/// so while one is set the core flies no satellite policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ExtraLaw {
    /// A fixed extra satellite gain, the simple controller a control engineer tunes by hand:
    /// `u_l = kp (r^d - r) + kd (v^d - v)` per axis [m/s^2] (`kp` [s^-2], `kd` [s^-1]),
    /// clamped exactly as a learned satellite term under the gains law is.
    FixedGain { kp: Real, kd: Real },
    /// A gain scheduled on the time since the start of the run: the soft gain `(kp0, kd0)`
    /// while the formation settles from its dispersed start (until `from` [s]), the stiff
    /// gain `(kp1, kd1)` from `to` [s] on, blended linearly in between
    /// ([`ExtraLaw::gains_at`]); each step flies the fixed gain of its time.
    ScheduledGain {
        kp0: Real,
        kd0: Real,
        kp1: Real,
        kd1: Real,
        from: Real,
        to: Real,
    },
    /// The LQR's thrusts in place of PD's (docs/model.md, "The LQR arm"): the table's law
    /// `u = -K(l) (x - x_ref)` ([`LqrSchedule::command`], scheduled on the mean natural length
    /// of the state flown), as the term `u - u_b` on top of PD's `u_b`, so the total thrust is
    /// the LQR's (under the same clamp, thrust limit and monitor as any extra law). The
    /// table's voltage rows are not flown: the tether level stays PD's (and its policy's). A
    /// reference, not a copy: on a target the table is a `static` in flash.
    Lqr(&'static LqrSchedule<DEPLOYMENT_TABLE_POINTS>),
}

impl ExtraLaw {
    /// The gain `(kp, kd)` a gain law flies at time `t` [s] (`None` for the LQR). For the
    /// scheduled gain: `w = (t - from) / (to - from)` clamped to [0, 1] (0 before `from`, 1
    /// from `to` on, a step at `from` when `to == from`), `kp = kp0 + w (kp1 - kp0)`, the same
    /// for kd.
    pub fn gains_at(&self, t: Real) -> Option<(Real, Real)> {
        match *self {
            ExtraLaw::FixedGain { kp, kd } => Some((kp, kd)),
            ExtraLaw::ScheduledGain {
                kp0,
                kd0,
                kp1,
                kd1,
                from,
                to,
            } => {
                let w = if t <= from {
                    0.0
                } else if t >= to {
                    1.0
                } else {
                    (t - from) / (to - from)
                };
                Some((kp0 + w * (kp1 - kp0), kd0 + w * (kd1 - kd0)))
            }
            ExtraLaw::Lqr(_) => None,
        }
    }

    /// The law's thrust u [m/s^2] for the flown `state`, its `reference` and their deviation
    /// `d`, on top of PD's thrust `u_b`, clamped to [`SATELLITE_ACTION_RANGE`] (before the
    /// thrust limit, which the core applies).
    pub fn satellite_term(
        &self,
        state: &State,
        reference: &Reference,
        d: &Deviation,
        u_b: &[Real; SATELLITE_ACT_DIM],
    ) -> [Real; SATELLITE_ACT_DIM] {
        match self {
            ExtraLaw::Lqr(table) => {
                let cmd = table.command(d, reference, scheduling_length(state));
                clamped(
                    core::array::from_fn(|k| (cmd.u[k] - u_b[k]) as Fast),
                    SATELLITE_ACTION_RANGE,
                )
            }
            gain => {
                let (kp, kd) = gain.gains_at(state.t).unwrap_or((0.0, 0.0));
                satellite_term(Law::Gains, &[kp, kd, kp, kd, kp, kd], d)
            }
        }
    }
}

/// A classical law the core flies on the tether level on top of PD in place of a tether
/// policy, set by [`crate::Controller::set_tether_law`] and composed by
/// [`crate::Controller::complete`] with the same clamp, effort bound, trip rule and
/// fault-detector level rule as a learned tether term. While one is set the core flies no
/// tether policy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TetherLaw {
    /// PD's structure on the reels (Eq. 34) with its own gains, plus the deployment ramp's
    /// feed-forward: `nu_x_j = feed_forward ldot_d + kp (l_d - l_j) + kd (ldot_d - ldot_j)`
    /// [V] (`kp` [V/m], `kd` [V s/m], `feed_forward` [V s/m]), the gains law of a tether
    /// policy ([`tether_term`] under [`Law::Gains`]) with constant outputs, clamped as it is.
    /// The reels then fly PD's gains plus these (kp1 + kp, kd1 + kd).
    ///
    /// `feed_forward` is the voltage per reel speed that holds a reel at a constant speed on
    /// the nominal Eq. (6) without disturbance: `0 = -ldot/Tm + Dr/(Tm ke) nu` gives
    /// `nu = (ke / Dr) ldot`, 1 / (Tm b) with b = Dr / (Tm ke) the voltage gain (5.5 V s/m
    /// on Table 1). Eq. (6) has no tension term, and the reference's tension is zero, so the
    /// ramp needs nothing for it; the ramp's speed is constant, so nothing for acceleration.
    /// 0: no feed-forward. A held deployment (reference speed 0) asks none.
    Reel {
        kp: Real,
        kd: Real,
        feed_forward: Real,
    },
}

impl TetherLaw {
    /// The law's reel voltages [V] on the state's deviation `d` from the reference whose reel
    /// speed is `reel_speed` [m/s] (ldot_d), clamped to [`TETHER_ACTION_RANGE`].
    pub fn tether_term(&self, d: &Deviation, reel_speed: Real) -> [Real; TETHER_ACT_DIM] {
        match *self {
            TetherLaw::Reel {
                kp,
                kd,
                feed_forward,
            } => tether_term(Law::Gains, &[feed_forward * reel_speed, kp, kd], d),
        }
    }
}

/// Each component of `v` clamped to `(lo, hi)`, as [`Real`]. `clamp` keeps a NaN a NaN.
fn clamped<const N: usize>(v: [Fast; N], (lo, hi): (f32, f32)) -> [Real; N] {
    v.map(|x| x.clamp(lo as Fast, hi as Fast) as Real)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::{Reference, ReferenceParams};
    use msgs::State;

    fn reference(t: Real) -> Reference {
        Reference::at(t, &ReferenceParams::default())
    }

    #[test]
    fn the_direct_law_passes_the_outputs_through_within_the_paper_ranges() {
        let rf = reference(3.0);
        let s = State::new(300, 3.0, rf.as_state());
        assert_eq!(
            tether_term(Law::Direct, &[5.5, -2.0, 0.0], &Deviation::of(&s, &rf)),
            [5.5, -2.0, 0.0]
        );
        // A file may declare +-12 V bounds: the term stays within +-8 V.
        assert_eq!(
            tether_term(Law::Direct, &[11.0, -12.0, 8.0], &Deviation::of(&s, &rf)),
            [8.0, -8.0, 8.0]
        );
        let u = satellite_term(
            Law::Direct,
            &[0.5, -3.0, 0.0, 0.0, 1.0, -1.0],
            &Deviation::of(&s, &rf),
        );
        assert_eq!(u, [0.5, -1.0, 0.0, 0.0, 1.0, -1.0]);
        assert!(satellite_term(Law::Direct, &[f64::NAN; 6], &Deviation::of(&s, &rf))[0].is_nan());
    }

    #[test]
    fn the_gain_law_is_feedback_on_the_error_per_reel_and_per_satellite() {
        let rf = reference(3.0);
        let mut y = rf.as_state();
        y[12] -= 0.01; // l12 1 cm short
        y[16] += 0.1; // l23dot 0.1 m/s fast
        y[2] += 0.002; // x2 2 mm off
        y[9] -= 0.001; // vy2 1 mm/s slow
        let s = State::new(300, 3.0, y);
        let nu = tether_term(Law::Gains, &[5.5, 100.0, 2.0], &Deviation::of(&s, &rf));
        assert!((nu[0] - (5.5 + 1.0)).abs() < 1e-9, "{nu:?}");
        assert!((nu[1] - (5.5 - 0.2)).abs() < 1e-9, "{nu:?}");
        assert!((nu[2] - 5.5).abs() < 1e-9, "{nu:?}");
        let u = satellite_term(
            Law::Gains,
            &[10.0, 1.0, 50.0, 20.0, 30.0, 3.0],
            &Deviation::of(&s, &rf),
        );
        let want = [0.0, 0.0, -0.1, 0.02, 0.0, 0.0];
        for k in 0..6 {
            assert!((u[k] - want[k]).abs() < 1e-9, "{u:?}");
        }
        // Far off the reference the gains saturate at the thrust range.
        let mut y = rf.as_state();
        y[0] += 0.5;
        let s = State::new(300, 3.0, y);
        let u = satellite_term(
            Law::Gains,
            &[60.0, 20.0, 0.0, 0.0, 0.0, 0.0],
            &Deviation::of(&s, &rf),
        );
        assert_eq!(u[0], -1.0);
    }

    #[test]
    fn a_fixed_gain_is_the_gain_law_with_one_gain_pair() {
        let rf = reference(3.0);
        let mut y = rf.as_state();
        y[2] += 0.002; // x2 2 mm off
        y[9] -= 0.001; // vy2 1 mm/s slow
        y[0] += 2.0; // x1 2 m off: saturates
        let s = State::new(300, 3.0, y);
        let d = Deviation::of(&s, &rf);
        let u = ExtraLaw::FixedGain { kp: 10.0, kd: 4.0 }.satellite_term(&s, &rf, &d, &[0.0; 6]);
        let want = satellite_term(Law::Gains, &[10.0, 4.0, 10.0, 4.0, 10.0, 4.0], &d);
        assert_eq!(u, want);
        assert!(
            (u[2] + 0.02).abs() < 1e-12 && (u[3] - 0.004).abs() < 1e-12,
            "{u:?}"
        );
        // -20 m/s^2 asked, clamped to the paper's -1.
        assert_eq!(u[0], -1.0);
    }

    #[test]
    fn the_reel_law_is_the_gain_law_with_the_ramp_voltage_as_its_feed_forward() {
        let rf = reference(3.0);
        let mut y = rf.as_state();
        y[12] -= 0.01; // l12 1 cm short
        y[16] += 0.1; // l23dot 0.1 m/s fast
        y[14] += 1.0; // l13 1 m long: saturates
        let s = State::new(300, 3.0, y);
        let d = Deviation::of(&s, &rf);
        let law = TetherLaw::Reel {
            kp: 20.0,
            kd: 3.0,
            feed_forward: 5.5,
        };
        let nu = law.tether_term(&d, rf.ldot);
        assert_eq!(nu, tether_term(Law::Gains, &[5.5, 20.0, 3.0], &d));
        assert!((nu[0] - (5.5 + 0.2)).abs() < 1e-12, "{nu:?}");
        assert!((nu[1] - (5.5 - 0.3)).abs() < 1e-12, "{nu:?}");
        // 5.5 - 20 V asked, clamped to the paper's -8.
        assert_eq!(nu[2], -8.0);
        // A held deployment (reference speed 0) asks no feed-forward.
        let held = law.tether_term(&d, 0.0);
        assert!((held[0] - 0.2).abs() < 1e-12, "{held:?}");
    }

    #[test]
    fn the_core_adds_the_reel_law_to_pd_under_the_monitor() {
        use crate::monitor::MonitorConfig;
        use crate::{Controller, ControllerConfig, Mode};
        use msgs::{command_flags, Command};
        let config = ControllerConfig {
            mode: Mode::Pd,
            gains: crate::pd::Gains::default(),
            reference: ReferenceParams::default(),
            estimator: None,
        };
        let rf = reference(3.0);
        let mut y = rf.as_state();
        y[12] -= 0.01;
        y[16] += 0.1;
        let s = State::new(300, 3.0, y);
        let mut c = Controller::new(config);
        let mut pd = Command::ZERO;
        c.step(&s, &mut pd).unwrap();
        let law = TetherLaw::Reel {
            kp: 20.0,
            kd: 3.0,
            feed_forward: 5.5,
        };
        c.set_tether_law(Some(law));
        assert_eq!(c.tether_law(), Some(&law));
        let mut out = Command::ZERO;
        c.step(&State { step: 301, ..s }, &mut out).unwrap();
        let want = law.tether_term(&Deviation::of(&s, &rf), 1.0);
        for (j, w) in want.iter().enumerate() {
            assert_eq!(out.nu[j], pd.nu[j] + w, "reel {j}");
        }
        assert_eq!(out.u, pd.u, "the reel law flies on the reels only");
        assert_eq!(out.flags & command_flags::POLICY_ACTIVE, 0, "not a policy");
        // Past the effort bound the monitor trips and the reels fly PD alone.
        c.set_monitor(MonitorConfig {
            max_tether_effort: 0.5,
            ..MonitorConfig::default()
        });
        c.step(&State { step: 302, ..s }, &mut out).unwrap();
        assert_ne!(out.flags & command_flags::MONITOR_TRIPPED, 0);
        assert_eq!(out.nu, pd.nu);
        // Open loop flies nothing, the reel law included.
        let mut open = Controller::new(ControllerConfig {
            mode: Mode::None,
            ..config
        });
        open.set_tether_law(Some(law));
        open.step(&s, &mut out).unwrap();
        assert_eq!(out.nu, [0.0; 3]);
    }

    #[test]
    fn a_scheduled_gain_is_soft_before_its_ramp_stiff_after_and_linear_between() {
        let law = ExtraLaw::ScheduledGain {
            kp0: 5.0,
            kd0: 20.0,
            kp1: 45.0,
            kd1: 60.0,
            from: 2.0,
            to: 6.0,
        };
        assert_eq!(law.gains_at(0.0), Some((5.0, 20.0)));
        assert_eq!(law.gains_at(2.0), Some((5.0, 20.0)));
        assert_eq!(law.gains_at(3.0), Some((15.0, 30.0)));
        assert_eq!(law.gains_at(6.0), Some((45.0, 60.0)));
        assert_eq!(law.gains_at(90.0), Some((45.0, 60.0)));
        // A step at `from` when the ramp has no length.
        let step = ExtraLaw::ScheduledGain {
            kp0: 5.0,
            kd0: 20.0,
            kp1: 45.0,
            kd1: 60.0,
            from: 4.0,
            to: 4.0,
        };
        assert_eq!(step.gains_at(4.0), Some((5.0, 20.0)));
        assert_eq!(step.gains_at(4.0 + 1e-9), Some((45.0, 60.0)));
        // Each step flies the fixed gain of its time.
        for t in [1.0, 3.0, 50.0] {
            let rf = reference(t);
            let mut y = rf.as_state();
            y[2] += 0.002;
            y[9] -= 0.001;
            let s = State::new(100, t, y);
            let d = Deviation::of(&s, &rf);
            let (kp, kd) = law.gains_at(t).unwrap();
            assert_eq!(
                law.satellite_term(&s, &rf, &d, &[0.3; 6]),
                ExtraLaw::FixedGain { kp, kd }.satellite_term(&s, &rf, &d, &[0.0; 6])
            );
        }
    }

    #[test]
    fn the_lqr_law_flies_the_tables_thrust_in_place_of_pds() {
        use crate::lqr::{GainMatrix, LQR_INPUTS, LQR_STATES};
        // One gain: satellite 1's thrust along the triangle's x axis from its x deviation.
        let mut g: [GainMatrix; DEPLOYMENT_TABLE_POINTS] =
            [[[0.0 as Fast; LQR_STATES]; LQR_INPUTS]; DEPLOYMENT_TABLE_POINTS];
        for k in g.iter_mut() {
            k[0][0] = 4.0;
        }
        let lengths = core::array::from_fn(|i| 1.0 + i as Real);
        let table = LqrSchedule::new(lengths, g).unwrap();
        let table: &'static LqrSchedule<DEPLOYMENT_TABLE_POINTS> =
            std::boxed::Box::leak(std::boxed::Box::new(table));
        let rf = reference(0.0); // theta = 0: the triangle's axes are the orbit frame's
        let mut y = rf.as_state();
        y[0] += 0.1;
        let s = State::new(0, 0.0, y);
        let d = Deviation::of(&s, &rf);
        let u_b = [0.05, -0.02, 0.0, 0.0, 0.0, 0.0];
        let u = ExtraLaw::Lqr(table).satellite_term(&s, &rf, &d, &u_b);
        // PD's u_b plus the term is the table's -4 * 0.1 on x1, 0 elsewhere.
        assert!((u_b[0] + u[0] + 0.4).abs() < 1e-6, "{u:?}");
        for k in 1..6 {
            assert!((u_b[k] + u[k]).abs() < 1e-12, "{u:?}");
        }
        assert_eq!(ExtraLaw::Lqr(table).gains_at(3.0), None);
    }

    #[test]
    fn the_learned_thrust_never_pushes_the_total_past_the_bound_or_past_pd() {
        let u_b = [0.3, -0.3, 1.5, -1.5, 0.0, 0.99];
        let mut u_l = [1.0, -1.0, 0.4, -0.4, -1.0, 0.5];
        within_thrust_limit(&u_b, &mut u_l);
        assert_eq!(u_l, [0.7, -0.7, 0.0, 0.0, -1.0, 0.010000000000000009]);
        // Corrections towards zero keep their full size.
        let mut u_l = [-1.0, 1.0, -1.0, 1.0, 1.0, -1.0];
        within_thrust_limit(&u_b, &mut u_l);
        assert_eq!(u_l, [-1.0, 1.0, -1.0, 1.0, 1.0, -1.0]);
        let mut u_l = [f64::NAN; 6];
        within_thrust_limit(&u_b, &mut u_l);
        assert!(u_l[0].is_nan());
    }
}
