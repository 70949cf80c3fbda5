//! The disturbance feed-forward: the navigation filter's estimate of each satellite axis's
//! unknown acceleration `b` (the disturbance d of Eq. (1) plus whatever the filter's nominal
//! model misses, [`super::estimator::Estimator::unknown_accelerations`]) flown back as thrust,
//! `u_f = -gain b` per axis [m/s^2], on top of whatever else the satellite level flies.
//!
//! A gain law leaves a periodic disturbance's response whole, divided by its stiffness
//! (d / Kp: about 0.62 mm for 0.1 m/s^2 through kp 160, docs/measurements.md, "Where the
//! schedule's millimetre comes from"); cancelling the estimated disturbance removes it, down
//! to what the filter's estimate of it misses. The filter predicts with the whole command,
//! this term included, so its `b` stays the unknown part.
//!
//! [`Controller::complete`] composes it last: clamped to [`SATELLITE_ACTION_RANGE`], then
//! limited so that each total thrust component stays within the thrust bound (as a learned
//! term, [`law::within_thrust_limit`] around everything else the satellite level flies); not
//! flown without the filter, on a level the fault detector judged failing, with a non-finite
//! estimate, or while the safety monitor holds the controller at PD.
use super::law;
use super::math::Real;
use super::normalise::{SATELLITE_ACTION_RANGE, SATELLITE_ACT_DIM};
use super::Controller;

/// The share of the estimated unknown acceleration fed forward (1: all of it).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DisturbanceFeedForward {
    pub gain: Real,
}

/// The largest gain [`DisturbanceFeedForward::checked`] takes: past 2 the feed-forward would
/// push harder against the estimate than without it.
pub const MAX_FEED_FORWARD_GAIN: Real = 2.0;

impl DisturbanceFeedForward {
    /// A feed-forward whose gain is finite and in [0, [`MAX_FEED_FORWARD_GAIN`]]; `Err` holds
    /// the value refused.
    pub fn checked(gain: Real) -> Result<DisturbanceFeedForward, Real> {
        if gain.is_finite() && (0.0..=MAX_FEED_FORWARD_GAIN).contains(&gain) {
            Ok(DisturbanceFeedForward { gain })
        } else {
            Err(gain)
        }
    }

    /// `-gain b` on the six satellite axes of the filter's unknown accelerations `b` (x1..y3
    /// first), clamped to [`SATELLITE_ACTION_RANGE`]; `None` when one is not finite.
    pub fn satellite_term(&self, b: &[Real]) -> Option<[Real; SATELLITE_ACT_DIM]> {
        let (lo, hi) = SATELLITE_ACTION_RANGE;
        let u: [Real; SATELLITE_ACT_DIM] =
            core::array::from_fn(|k| (-self.gain * b[k]).clamp(Real::from(lo), Real::from(hi)));
        u.iter().all(|v| v.is_finite()).then_some(u)
    }
}

impl<const TP: usize, const SP: usize> Controller<TP, SP> {
    /// Sets the disturbance feed-forward (`None`: none), flown from the next step on top of
    /// the satellite level's other terms (this module's doc says how). It needs the navigation
    /// filter: without one it flies nothing.
    pub fn set_disturbance_feed_forward(&mut self, ff: Option<DisturbanceFeedForward>) {
        self.feed_forward = ff;
    }

    /// The disturbance feed-forward, when one is set.
    pub fn disturbance_feed_forward(&self) -> Option<&DisturbanceFeedForward> {
        self.feed_forward.as_ref()
    }

    /// The feed-forward's thrust for this step on top of the total `around` the satellite
    /// level commands without it, within the thrust limit; `None`: none flies.
    pub(super) fn feed_forward_term(
        &self,
        satellite_faulty: bool,
        around: &[Real; SATELLITE_ACT_DIM],
    ) -> Option<[Real; SATELLITE_ACT_DIM]> {
        let ff = self.feed_forward.filter(|_| !satellite_faulty)?;
        let b = self.estimator.as_ref()?.unknown_accelerations();
        let mut term = ff.satellite_term(&b)?;
        law::within_thrust_limit(around, &mut term);
        Some(term)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::EstimatorConfig;
    use crate::reference::{Reference, ReferenceParams};
    use crate::{ControllerConfig, Mode};
    use msgs::estimator::EstimatorSettings;
    use msgs::{Command, State};

    /// PD with the navigation filter on the deployment's nominal model.
    fn filtered() -> Controller {
        let tm = 0.062 * 0.1 / (0.275 * 0.275);
        let settings = EstimatorSettings {
            dt: 0.01,
            mass: 50.0,
            ea: 1.528e9 * 1.963e-7,
            orbital_rate: (3.98603e14_f64 / (7378e3_f64 * 7378e3 * 7378e3)).sqrt(),
            motor_time_constant: tm,
            voltage_gain: 0.05 / (tm * 0.275),
            max_thrust: 1.0,
            max_voltage: 8.0,
            position_noise: 0.001,
            velocity_noise: 0.0001,
            length_noise: 0.0,
            length_rate_noise: 0.0,
            satellite_accel_noise: 0.001,
            satellite_disturbance_walk: 0.03,
            tether_accel_noise: 0.001,
            tether_disturbance_walk: 0.3,
        };
        Controller::new(ControllerConfig {
            mode: Mode::Pd,
            gains: crate::pd::Gains::default(),
            reference: ReferenceParams::default(),
            estimator: Some(EstimatorConfig::new(settings).unwrap()),
        })
    }

    /// Step `k` of a run where satellite 1 drifts off the reference along x under an
    /// unmodelled 0.05 m/s^2.
    fn drifting(k: u64) -> State {
        let t = k as Real * 0.01;
        let mut y = Reference::at(t, &ReferenceParams::default()).as_state();
        y[0] += 0.5 * 0.05 * t * t;
        y[6] += 0.05 * t;
        State::new(k, t, y)
    }

    #[test]
    fn the_core_flies_minus_the_filters_estimate_on_top_of_the_rest() {
        let mut c = filtered();
        c.set_disturbance_feed_forward(Some(DisturbanceFeedForward { gain: 1.0 }));
        let mut out = Command::ZERO;
        for k in 0..300 {
            c.step(&drifting(k), &mut out).unwrap();
            let b = c.estimator().unwrap().unknown_accelerations();
            let (_, u_b) = c.last_baseline();
            // Minus the estimate (in the action range), inside the thrust limit around PD as
            // every added term is.
            let mut term = DisturbanceFeedForward { gain: 1.0 }
                .satellite_term(&b)
                .unwrap();
            for i in 0..6 {
                assert!(
                    term[i] == -b[i] || term[i].abs() < b[i].abs(),
                    "step {k}, axis {i}"
                );
            }
            law::within_thrust_limit(&u_b, &mut term);
            for i in 0..6 {
                assert_eq!(out.u[i], u_b[i] + term[i], "step {k}, axis {i}");
                if u_b[i].abs() <= law::THRUST_LIMIT {
                    assert!(out.u[i].abs() <= law::THRUST_LIMIT, "step {k}, axis {i}");
                }
            }
        }
        // The filter sees the unmodelled acceleration, and the feed-forward pushes against it.
        let b = c.estimator().unwrap().unknown_accelerations();
        assert!(b[0] > 0.02, "{b:?}");
        // Without a feed-forward, and without the filter, the thrust is PD's alone.
        for ff in [None, Some(DisturbanceFeedForward { gain: 1.0 })] {
            let mut plain = Controller::new(ControllerConfig {
                estimator: if ff.is_some() {
                    None
                } else {
                    filtered().config().estimator
                },
                ..*filtered().config()
            });
            plain.set_disturbance_feed_forward(ff);
            for k in 0..50 {
                plain.step(&drifting(k), &mut out).unwrap();
                assert_eq!(out.u, plain.last_baseline().1, "step {k}");
            }
        }
    }

    #[test]
    fn the_feed_forward_cancels_the_estimate_within_the_thrust_range() {
        let ff = DisturbanceFeedForward::checked(1.0).unwrap();
        let b = [0.1, -0.05, 0.0, 2.0, -3.0, 0.02, 9.0, 9.0, 9.0];
        assert_eq!(
            ff.satellite_term(&b),
            Some([-0.1, 0.05, 0.0, -1.0, 1.0, -0.02])
        );
        let half = DisturbanceFeedForward::checked(0.5).unwrap();
        assert_eq!(half.satellite_term(&b).unwrap()[0], -0.05);
        let mut nan = b;
        nan[2] = Real::NAN;
        assert_eq!(ff.satellite_term(&nan), None);
        for bad in [-0.1, 2.5, Real::NAN, Real::INFINITY] {
            assert!(DisturbanceFeedForward::checked(bad).is_err(), "{bad}");
        }
    }
}
