//! The navigation filter: nine decoupled constant-gain Kalman filters on the controller's own
//! nominal model, one per satellite axis (x1, y1, .. y3) and one per tether (l12, l23, l13).
//! `docs/estimator.md` gives the model, the equations and the reasons for the choice.
//!
//! Each filter's state is `[q, qdot, b]`: a position (or tether length), its rate and an unknown
//! acceleration `b` (a random walk: the disturbance and whatever the nominal model misses).
//! Between two control steps `q` and `qdot` move under `a + b` held over the period, where `a`
//! is the nominal model's acceleration at the last estimate:
//! - satellite axes: the orbital terms of Eq. (1) linearised at the centroid (Hill-Clohessy-
//!   Wiltshire: `2 n ydot`, `-2 n xdot + 3 n^2 y`), the tether tensions of Eq. (2) at the
//!   estimated positions and lengths with the nominal EA and m, and the commanded thrust;
//! - tethers: Eq. (6) without its disturbance term, `-ldot / Tm + Dr / (Tm ke) nu`, integrated
//!   exactly over the period, with the commanded voltage.
//!
//! The measurement is the full state (`q` and `qdot` of every filter). The gains are the
//! steady-state solution of each filter's discrete Riccati equation, computed once when the
//! filter is configured ([`EstimatorConfig::new`]); a step is then a few dozen multiply-adds,
//! three square roots and three divisions, with no allocation.
use msgs::{layout, State, TETHER_ENDS};

use super::math::Real;

mod config;
mod error;
mod gains;

pub use config::{EstimatorConfig, MAX_NOISE};
pub use error::EstimatorError;
use gains::{kalman_update, predict_covariance, Gain32, M3f};
pub use gains::{AxisGain, Gain, MAX_RICCATI_ITERATIONS, START_UP_HORIZON, START_UP_TOLERANCE};

/// Filters: six satellite axes (x1, y1, .. y3), then the three tethers (l12, l23, l13).
pub const AXES: usize = 9;

/// Longest run of missed states the filter bridges by prediction [control periods]: a longer
/// gap, or a state older than the last one, starts the filter again from the measurement.
pub const MAX_GAP: u64 = 100;

/// The covariance recursion a filter runs itself after a start, for the satellite axes and
/// for the tethers (each set shares one model, so one covariance).
#[derive(Debug, Clone, Copy, PartialEq)]
struct StartUp {
    p: [M3f; 2],
    /// Steps taken since the start.
    steps: u32,
}

/// The filter: its gains, its estimate and the command it predicts with.
///
/// Positions and lengths are kept in double precision; everything else a step computes (the
/// model's accelerations, rates, b, the increments and the start-up's covariances) is single
/// precision, which the Cortex-M4F computes in hardware while double precision is software
/// there. Single precision holds what it carries with room to spare (a step's increments,
/// rates of 1 m/s to 1e-7 m/s, a tension's relative error below 1e-3), host and target round
/// the same, and a position is never rounded to single precision. A quantity measured without
/// noise (a zero noise setting) is taken as measured, as the exact Kalman filter does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimator {
    config: EstimatorConfig,
    /// q (positions, lengths) per filter, after the last update.
    q: [Real; AXES],
    /// qdot and b per filter.
    qdot: [f32; AXES],
    b: [f32; AXES],
    /// The commanded thrust (6) and voltages (3) held over the coming period, within the
    /// nominal limits.
    input: [f32; AXES],
    /// The step index of the last state taken in.
    last_step: Option<u64>,
    /// The last estimate as a state (the measured state's step, time and flags).
    estimate: State,
    /// How many times the filter started from the measurement.
    starts: u64,
    /// The gains in use: satellite axes, tethers.
    gains: [Gain32; 2],
    /// The start-up's covariances, until both gains are near their steady state.
    start_up: Option<StartUp>,
    /// The model's constants in single precision: 2 n, 3 n^2, EA / m, the voltage gain.
    model: [f32; 4],
}

impl Estimator {
    pub fn new(config: EstimatorConfig) -> Estimator {
        let s = &config.settings;
        let n = s.orbital_rate;
        Estimator {
            config,
            q: [0.0; AXES],
            qdot: [0.0; AXES],
            b: [0.0; AXES],
            input: [0.0; AXES],
            last_step: None,
            estimate: State::ZERO,
            starts: 0,
            gains: [config.satellite.step.gain, config.tether.step.gain],
            start_up: None,
            model: [
                (2.0 * n) as f32,
                (3.0 * n * n) as f32,
                (s.ea / s.mass) as f32,
                s.voltage_gain as f32,
            ],
        }
    }

    /// True while the filter runs its start-up (the time-varying gain after a start).
    pub fn starting_up(&self) -> bool {
        self.start_up.is_some()
    }

    pub fn config(&self) -> &EstimatorConfig {
        &self.config
    }

    /// The estimate of the last state taken in (zero before the first).
    pub fn estimate(&self) -> &State {
        &self.estimate
    }

    /// The unknown accelerations b of the nine filters (satellite axes x1..y3 [m/s^2], then
    /// tethers l12, l23, l13 [m/s^2]): on the satellites, the disturbance d plus what the
    /// nominal model misses.
    pub fn unknown_accelerations(&self) -> [Real; AXES] {
        self.b.map(Real::from)
    }

    /// How many times the filter started from the measurement (the first state, a gap longer
    /// than [`MAX_GAP`] or a step back).
    pub fn starts(&self) -> u64 {
        self.starts
    }

    /// Forgets the estimate: the next state starts the filter from its measurement.
    pub fn reset(&mut self) {
        self.last_step = None;
        self.input = [0.0; AXES];
    }

    /// Takes the command that will be held over the coming period (within the nominal
    /// actuator limits), for the next prediction.
    pub fn set_input(&mut self, nu: &[Real; 3], u: &[Real; 6]) {
        let s = &self.config.settings;
        for (i, v) in self.input[..6].iter_mut().zip(u) {
            *i = v.clamp(-s.max_thrust, s.max_thrust) as f32;
        }
        for (i, v) in self.input[6..].iter_mut().zip(nu) {
            *i = v.clamp(-s.max_voltage, s.max_voltage) as f32;
        }
    }

    /// Takes in the measured state `z` and returns the estimate of it: predicted from the last
    /// estimate over the periods since (with the command held), then corrected by the
    /// measurement. The same step taken in twice is corrected once (the second call returns
    /// the same estimate).
    pub fn update(&mut self, z: &State) -> &State {
        match self.last_step {
            Some(k) if z.step == k => return &self.estimate,
            Some(k) if z.step > k && z.step - k <= MAX_GAP => {
                let periods = z.step - k;
                for _ in 0..periods {
                    self.predict();
                }
                self.start_up_gains(periods);
                self.correct(z);
            }
            _ => self.start(z),
        }
        self.last_step = Some(z.step);
        self.estimate = *z;
        let (sat, tether) = (&self.config.satellite.step, &self.config.tether.step);
        for a in 0..AXES {
            let (iq, iv, exact) = if a < 6 {
                (layout::POSITION + a, layout::VELOCITY + a, sat.exact)
            } else {
                (
                    layout::LENGTH + a - 6,
                    layout::REEL_SPEED + a - 6,
                    tether.exact,
                )
            };
            // A quantity measured exactly is its measurement (z itself, already there).
            if !exact[0] {
                self.estimate.y[iq] = self.q[a];
            }
            if !exact[1] {
                self.estimate.y[iv] = Real::from(self.qdot[a]);
            }
        }
        &self.estimate
    }

    /// The measurement as it is, b zero, and the start-up's covariances.
    fn start(&mut self, z: &State) {
        for a in 0..AXES {
            let (q, qdot) = measured(z, a);
            self.q[a] = q;
            self.qdot[a] = qdot as f32;
            self.b[a] = 0.0;
        }
        self.starts += 1;
        let (sat, tether) = (&self.config.satellite.step, &self.config.tether.step);
        self.start_up = Some(StartUp {
            p: [sat.p0, tether.p0],
            steps: 0,
        });
        self.gains = [sat.gain, tether.gain];
    }

    /// During the start-up, the exact Kalman gains of this step (`periods` after the last);
    /// the constant gains once both have come near them.
    fn start_up_gains(&mut self, periods: u64) {
        let Some(su) = self.start_up.as_mut() else {
            return;
        };
        su.steps = su.steps.saturating_add(1);
        let mut done = true;
        for (i, g) in [&self.config.satellite, &self.config.tether]
            .into_iter()
            .enumerate()
        {
            let st = &g.step;
            if su.steps > g.start_steps {
                self.gains[i] = st.gain;
                continue;
            }
            // A missed state's period passes without a measurement.
            let mut m = su.p[i];
            for _ in 0..periods {
                m = predict_covariance(&st.f, &m, &st.q);
            }
            match kalman_update(&m, &st.r) {
                Some((k, p)) => {
                    self.gains[i] = k;
                    su.p[i] = p;
                    done = false;
                }
                None => self.gains[i] = st.gain,
            }
        }
        if done {
            self.start_up = None;
        }
    }

    /// One period ahead under the nominal model and the held command.
    fn predict(&mut self) {
        let [two_n, three_n2, ea_over_m, voltage_gain] = self.model;
        let mut a = [0.0f32; AXES];
        // Satellites: Eq. (1)'s orbital terms linearised at the centroid, and the thrust.
        for i in 0..3 {
            let (x, y) = (2 * i, 2 * i + 1);
            a[x] = two_n * self.qdot[y] + self.input[x];
            a[y] = -two_n * self.qdot[x] + three_n2 * self.q[y] as f32 + self.input[y];
        }
        // Eq. (2) at the estimated positions and lengths, equal and opposite on both ends.
        for (j, &(p, q)) in TETHER_ENDS.iter().enumerate() {
            let dx = (self.q[2 * q] - self.q[2 * p]) as f32;
            let dy = (self.q[2 * q + 1] - self.q[2 * p + 1]) as f32;
            let f = tension_per_mass(dx, dy, self.q[6 + j] as f32, ea_over_m);
            a[2 * p] += f[0];
            a[2 * p + 1] += f[1];
            a[2 * q] -= f[0];
            a[2 * q + 1] -= f[1];
        }
        // Reels: Eq. (6)'s voltage term (its -ldot/Tm is in the transition).
        for j in 0..3 {
            a[6 + j] = voltage_gain * self.input[6 + j];
        }
        for (k, ak) in a.iter().enumerate() {
            let [f01, f02, f11, f12] = if k < 6 {
                self.config.satellite.step.transition
            } else {
                self.config.tether.step.transition
            };
            let w = ak + self.b[k];
            let v = self.qdot[k];
            self.q[k] += Real::from(f01 * v + f02 * w);
            self.qdot[k] = f11 * v + f12 * w;
        }
    }

    /// The correction by the measurement, with the gain of this step.
    fn correct(&mut self, z: &State) {
        for a in 0..AXES {
            let k = &self.gains[usize::from(a >= 6)];
            let (q, qdot) = measured(z, a);
            let e0 = (q - self.q[a]) as f32;
            let e1 = qdot as f32 - self.qdot[a];
            self.q[a] += Real::from(k[0][0] * e0 + k[0][1] * e1);
            self.qdot[a] += k[1][0] * e0 + k[1][1] * e1;
            self.b[a] += k[2][0] * e0 + k[2][1] * e1;
        }
    }
}

/// The measured (q, qdot) of filter `a`.
fn measured(z: &State, a: usize) -> (Real, Real) {
    if a < 6 {
        (z.y[layout::POSITION + a], z.y[layout::VELOCITY + a])
    } else {
        (z.y[layout::LENGTH + a - 6], z.y[layout::REEL_SPEED + a - 6])
    }
}

/// Eq. (2) as the filter's model has it, per unit mass: the acceleration [m/s^2] a tether of
/// natural length `l` and stiffness per mass `ea_over_m` [N/kg] gives the satellite at one end,
/// towards the other at (`dx`, `dy`) from it; zero when slack.
pub fn tension_per_mass(dx: f32, dy: f32, l: f32, ea_over_m: f32) -> [f32; 2] {
    let dist = libm::sqrtf(dx * dx + dy * dy);
    if dist > l && dist > 0.0 {
        let k = ea_over_m * (dist - l) / (l * dist);
        [k * dx, k * dy]
    } else {
        [0.0, 0.0]
    }
}

#[cfg(test)]
mod tests;
