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
use msgs::estimator::EstimatorSettings;
use msgs::{layout, State, TETHER_ENDS};

use super::math::Real;

/// Filters: six satellite axes (x1, y1, .. y3), then the three tethers (l12, l23, l13).
pub const AXES: usize = 9;

/// Longest run of missed states the filter bridges by prediction [control periods]: a longer
/// gap, or a state older than the last one, starts the filter again from the measurement.
pub const MAX_GAP: u64 = 100;

/// Most Riccati iterations tried before a configuration is refused.
pub const MAX_RICCATI_ITERATIONS: u32 = 1_000_000;

/// Largest noise setting (a standard deviation or a noise density, SI units): beyond it the
/// Riccati iteration loses its precision, and no sensor of this formation is that poor.
pub const MAX_NOISE: Real = 1e3;

/// Subintervals of the Simpson rule that integrates the process noise over one period.
const NOISE_QUADRATURE: usize = 256;

/// Why a filter could not be built from its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimatorError {
    /// A setting outside what makes a filter.
    Invalid {
        /// Its name ([`msgs::estimator::FIELDS`]).
        field: &'static str,
        value: Real,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The Riccati iteration of one filter did not settle.
    NoSteadyState {
        /// "satellite" or "tether".
        filter: &'static str,
        iterations: u32,
    },
}

impl core::fmt::Display for EstimatorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EstimatorError::Invalid {
                field,
                value,
                allowed,
            } => write!(
                f,
                "estimator setting `{field}` = {value} is not allowed: {allowed}"
            ),
            EstimatorError::NoSteadyState { filter, iterations } => write!(
                f,
                "the {filter} filter's gains did not settle (Riccati iteration {iterations}); \
                 its noise settings are too far apart (bring the process noise and the \
                 measurement noise within a few orders of magnitude of each other)"
            ),
        }
    }
}

impl core::error::Error for EstimatorError {}

/// A filter's gain: rows q, qdot, b; columns the q and qdot innovations.
pub type Gain = [[Real; 2]; 3];

/// Relative distance to the steady-state gain at which the start-up (the time-varying gain of
/// the exact Kalman filter) ends and the constant gain takes over.
pub const START_UP_TOLERANCE: Real = 1e-3;

/// What b's random walk accumulates over this time is b's starting spread [s]: the filter
/// starts from the measurement with b = 0 and that uncertainty on it.
pub const START_UP_HORIZON: Real = 1.0;

/// One filter's model, its steady-state gain and what the Riccati solution says about it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxisGain {
    /// `q += f01 qdot + f02 w`, `qdot = f11 qdot + f12 w`, with `w = a + b` held over dt.
    pub transition: [Real; 4],
    /// The steady-state gain K.
    pub gain: Gain,
    /// Standard deviations of the steady-state estimate of q, qdot and b, as the model has
    /// them (the square roots of the posterior covariance's diagonal).
    pub sd: [Real; 3],
    /// Riccati iterations to the steady state.
    pub iterations: u32,
    /// Steps after a start during which the filter runs the Riccati recursion itself (the
    /// exact Kalman filter from the starting covariance) before it holds the constant gain.
    pub start_steps: u32,
    /// What a step computes with, in single precision (see [`Estimator`]).
    step: Step32,
}

/// One filter's model in single precision, as the step uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Step32 {
    transition: [f32; 4],
    gain: Gain32,
    f: M3f,
    q: M3f,
    /// Measurement variances of q and qdot.
    r: [f32; 2],
    /// The covariance the filter starts with: the measurement's on q and qdot, b's spread.
    p0: M3f,
    /// q, qdot measured without noise (zero variance): the estimate is the measurement.
    exact: [bool; 2],
}

type Gain32 = [[f32; 2]; 3];
type M3f = [[f32; 3]; 3];

fn to_f32<const R: usize, const C: usize>(m: &[[Real; C]; R]) -> [[f32; C]; R] {
    let mut out = [[0.0f32; C]; R];
    for (o, row) in out.iter_mut().zip(m) {
        for (v, x) in o.iter_mut().zip(row) {
            *v = *x as f32;
        }
    }
    out
}
/// The checked settings of a navigation filter and the gains computed from them, fixed before
/// the first step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    settings: EstimatorSettings,
    satellite: AxisGain,
    tether: AxisGain,
}

impl EstimatorConfig {
    /// Checks `settings` and solves each filter's Riccati equation to its steady state.
    pub fn new(settings: EstimatorSettings) -> Result<EstimatorConfig, EstimatorError> {
        check(&settings)?;
        let s = &settings;
        let satellite = AxisGain::solve(
            "satellite",
            s.dt,
            0.0,
            [s.position_noise, s.velocity_noise],
            [s.satellite_accel_noise, s.satellite_disturbance_walk],
        )?;
        let tether = AxisGain::solve(
            "tether",
            s.dt,
            1.0 / s.motor_time_constant,
            [s.length_noise, s.length_rate_noise],
            [s.tether_accel_noise, s.tether_disturbance_walk],
        )?;
        Ok(EstimatorConfig {
            settings,
            satellite,
            tether,
        })
    }

    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// The gain of every satellite axis.
    pub fn satellite(&self) -> &AxisGain {
        &self.satellite
    }

    /// The gain of every tether.
    pub fn tether(&self) -> &AxisGain {
        &self.tether
    }
}

fn check(s: &EstimatorSettings) -> Result<(), EstimatorError> {
    let bad = |field, value, allowed| {
        Err(EstimatorError::Invalid {
            field,
            value,
            allowed,
        })
    };
    let positive = [
        ("dt", s.dt, "must be finite and > 0 [s]"),
        ("mass", s.mass, "must be finite and > 0 [kg]"),
        ("ea", s.ea, "must be finite and > 0 [N]"),
        (
            "motor_time_constant",
            s.motor_time_constant,
            "must be finite and > 0 [s]",
        ),
        (
            "voltage_gain",
            s.voltage_gain,
            "must be finite and > 0 [m/s^2 per V]",
        ),
        (
            "satellite_disturbance_walk",
            s.satellite_disturbance_walk,
            "must be finite and > 0 [m/s^3 per sqrt(Hz)]",
        ),
        (
            "tether_disturbance_walk",
            s.tether_disturbance_walk,
            "must be finite and > 0 [m/s^3 per sqrt(Hz)]",
        ),
    ];
    for (field, v, allowed) in positive {
        if !(v.is_finite() && v > 0.0) {
            return bad(field, v, allowed);
        }
    }
    let noises = [
        ("position_noise", s.position_noise),
        ("velocity_noise", s.velocity_noise),
        ("length_noise", s.length_noise),
        ("length_rate_noise", s.length_rate_noise),
        ("satellite_accel_noise", s.satellite_accel_noise),
        ("satellite_disturbance_walk", s.satellite_disturbance_walk),
        ("tether_accel_noise", s.tether_accel_noise),
        ("tether_disturbance_walk", s.tether_disturbance_walk),
    ];
    for (field, v) in noises {
        if v > MAX_NOISE {
            return bad(field, v, "must be at most 1000 (SI units)");
        }
    }
    let non_negative = [
        (
            "orbital_rate",
            s.orbital_rate,
            "must be finite and >= 0 [rad/s]",
        ),
        (
            "position_noise",
            s.position_noise,
            "must be finite and >= 0 [m, a standard deviation]",
        ),
        (
            "velocity_noise",
            s.velocity_noise,
            "must be finite and >= 0 [m/s, a standard deviation]",
        ),
        (
            "length_noise",
            s.length_noise,
            "must be finite and >= 0 [m, a standard deviation]",
        ),
        (
            "length_rate_noise",
            s.length_rate_noise,
            "must be finite and >= 0 [m/s, a standard deviation]",
        ),
        (
            "satellite_accel_noise",
            s.satellite_accel_noise,
            "must be finite and >= 0 [m/s^2 per sqrt(Hz)]",
        ),
        (
            "tether_accel_noise",
            s.tether_accel_noise,
            "must be finite and >= 0 [m/s^2 per sqrt(Hz)]",
        ),
    ];
    for (field, v, allowed) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return bad(field, v, allowed);
        }
    }
    for (field, v) in [("max_thrust", s.max_thrust), ("max_voltage", s.max_voltage)] {
        if v.is_nan() || v <= 0.0 {
            return bad(field, v, "must be > 0 (inf: no limit)");
        }
    }
    Ok(())
}

type M3 = [[Real; 3]; 3];

/// `[phi1(s), phi2(s), e(s)]` of `qddot = -alpha qdot + w`: over a time s, a held w moves
/// qdot by phi1 w and q by phi2 w, and qdot decays by e.
fn phi(alpha: Real, s: Real) -> [Real; 3] {
    if alpha == 0.0 {
        [s, 0.5 * s * s, 1.0]
    } else {
        let e = libm::exp(-alpha * s);
        let p1 = -libm::expm1(-alpha * s) / alpha;
        [p1, (s - p1) / alpha, e]
    }
}

/// The transition of `[q, qdot, b]` over a time s.
fn transition(alpha: Real, s: Real) -> M3 {
    let [p1, p2, e] = phi(alpha, s);
    [[1.0, p1, p2], [0.0, e, p1], [0.0, 0.0, 1.0]]
}

/// The process noise over one period: the integral over [0, dt] of F(s) G Qc G' F(s)', with
/// white noise of density `qa` on qddot and `qb` on bdot (Simpson's rule).
fn process_noise(alpha: Real, dt: Real, qa: Real, qb: Real) -> M3 {
    let mut q = [[0.0; 3]; 3];
    let h = dt / NOISE_QUADRATURE as Real;
    for k in 0..=NOISE_QUADRATURE {
        let w = if k == 0 || k == NOISE_QUADRATURE {
            1.0
        } else if k % 2 == 1 {
            4.0
        } else {
            2.0
        };
        let f = transition(alpha, k as Real * h);
        // Columns of F(s) that the noise enters by: qdot's and b's.
        let ca = [f[0][1], f[1][1], f[2][1]];
        let cb = [f[0][2], f[1][2], f[2][2]];
        for i in 0..3 {
            for j in 0..3 {
                q[i][j] += w * h / 3.0 * (qa * ca[i] * ca[j] + qb * cb[i] * cb[j]);
            }
        }
    }
    q
}

/// The arithmetic the covariance recursion needs, in either precision (double when the gains
/// are solved at configuration, single in the start-up of a step).
trait Float:
    Copy
    + PartialOrd
    + core::ops::Add<Output = Self>
    + core::ops::Sub<Output = Self>
    + core::ops::Mul<Output = Self>
    + core::ops::Div<Output = Self>
    + core::ops::Neg<Output = Self>
{
    const ZERO: Self;
    fn finite(self) -> bool;
}

impl Float for f64 {
    const ZERO: f64 = 0.0;
    fn finite(self) -> bool {
        self.is_finite()
    }
}

impl Float for f32 {
    const ZERO: f32 = 0.0;
    fn finite(self) -> bool {
        self.is_finite()
    }
}

/// The Kalman update of the predicted covariance `m` by a measurement of q and qdot with
/// variances `r`: the gain and the posterior covariance, or `None` when the innovation's
/// covariance is not positive.
#[allow(clippy::type_complexity)]
fn kalman_update<T: Float>(m: &[[T; 3]; 3], r: &[T; 2]) -> Option<([[T; 2]; 3], [[T; 3]; 3])> {
    // S = H M H' + R (2x2), K = M H' S^-1.
    let (s00, s01, s11) = (m[0][0] + r[0], m[0][1], m[1][1] + r[1]);
    let det = s00 * s11 - s01 * s01;
    if !(det.finite() && det > T::ZERO) {
        return None;
    }
    let (i00, i01, i11) = (s11 / det, -s01 / det, s00 / det);
    let mut k = [[T::ZERO; 2]; 3];
    for (row, kr) in k.iter_mut().enumerate() {
        kr[0] = m[row][0] * i00 + m[row][1] * i01;
        kr[1] = m[row][0] * i01 + m[row][1] * i11;
    }
    // P = M - K H M, kept symmetric.
    let mut p = [[T::ZERO; 3]; 3];
    for i in 0..3 {
        for j in i..3 {
            let v = m[i][j] - (k[i][0] * m[0][j] + k[i][1] * m[1][j]);
            p[i][j] = v;
            p[j][i] = v;
        }
    }
    Some((k, p))
}

/// The predicted covariance one period after `p`: F P F' + Q, with F = [[1, f01, f02],
/// [0, f11, f12], [0, 0, 1]] (the start-up runs it every step, so its zeros are skipped).
fn predict_covariance<T: Float>(f: &[[T; 3]; 3], p: &[[T; 3]; 3], q: &[[T; 3]; 3]) -> [[T; 3]; 3] {
    let (f01, f02, f11, f12) = (f[0][1], f[0][2], f[1][1], f[1][2]);
    let mut fp = [[T::ZERO; 3]; 3];
    for j in 0..3 {
        fp[0][j] = p[0][j] + f01 * p[1][j] + f02 * p[2][j];
        fp[1][j] = f11 * p[1][j] + f12 * p[2][j];
        fp[2][j] = p[2][j];
    }
    let mut m = [[T::ZERO; 3]; 3];
    for i in 0..3 {
        m[i][0] = fp[i][0] + f01 * fp[i][1] + f02 * fp[i][2] + q[i][0];
        m[i][1] = f11 * fp[i][1] + f12 * fp[i][2] + q[i][1];
        m[i][2] = fp[i][2] + q[i][2];
    }
    m
}

/// The largest element of `a - b` against the largest of `b`.
fn relative_distance(a: &Gain, b: &Gain) -> Real {
    let mut change: Real = 0.0;
    let mut size: Real = 0.0;
    for (x, y) in a.iter().zip(b.iter()) {
        for c in 0..2 {
            change = change.max((x[c] - y[c]).abs());
            size = size.max(y[c].abs());
        }
    }
    if size > 0.0 {
        change / size
    } else {
        change
    }
}

/// True when every element of `a` is within `tol` of `b`'s, relatively (elements near zero
/// against the largest one).
fn near(a: &Gain, b: &Gain, tol: Real) -> bool {
    let mut size: Real = 0.0;
    for row in b.iter() {
        size = size.max(row[0].abs()).max(row[1].abs());
    }
    a.iter()
        .zip(b.iter())
        .all(|(x, y)| (0..2).all(|c| (x[c] - y[c]).abs() <= tol * y[c].abs() + 1e-12 * size))
}

impl AxisGain {
    /// Iterates the discrete Riccati recursion from the starting covariance until the gain
    /// settles, then counts the steps of the start-up. `r` holds the measurement standard
    /// deviations of q and qdot, `noise` the densities (square roots) of the acceleration
    /// noise and of b's random walk.
    fn solve(
        filter: &'static str,
        dt: Real,
        alpha: Real,
        r: [Real; 2],
        noise: [Real; 2],
    ) -> Result<AxisGain, EstimatorError> {
        let f = transition(alpha, dt);
        let q = process_noise(alpha, dt, noise[0] * noise[0], noise[1] * noise[1]);
        let r = [r[0] * r[0], r[1] * r[1]];
        let p0: M3 = [
            [r[0], 0.0, 0.0],
            [0.0, r[1], 0.0],
            [0.0, 0.0, noise[1] * noise[1] * START_UP_HORIZON],
        ];
        let fail = |iterations| EstimatorError::NoSteadyState { filter, iterations };
        let mut p = p0;
        let mut k = [[0.0; 2]; 3];
        let mut steady = None;
        for it in 1..=MAX_RICCATI_ITERATIONS {
            let (next, np) = kalman_update(&predict_covariance(&f, &p, &q), &r).ok_or(fail(it))?;
            let settled = it > 1 && relative_distance(&next, &k) <= 1e-13;
            k = next;
            p = np;
            if settled {
                steady = Some((k, p, it));
                break;
            }
        }
        let (gain, p, iterations) = steady.ok_or(fail(MAX_RICCATI_ITERATIONS))?;
        // The start-up: the same recursion from p0 until the gain is near the steady one.
        let mut pk = p0;
        let mut start_steps = iterations;
        for it in 1..=iterations {
            let (kk, np) = kalman_update(&predict_covariance(&f, &pk, &q), &r).ok_or(fail(it))?;
            pk = np;
            if near(&kk, &gain, START_UP_TOLERANCE) {
                start_steps = it;
                break;
            }
        }
        Ok(AxisGain {
            transition: [f[0][1], f[0][2], f[1][1], f[1][2]],
            gain,
            sd: [
                libm::sqrt(p[0][0].max(0.0)),
                libm::sqrt(p[1][1].max(0.0)),
                libm::sqrt(p[2][2].max(0.0)),
            ],
            iterations,
            start_steps,
            step: Step32 {
                transition: [
                    f[0][1] as f32,
                    f[0][2] as f32,
                    f[1][1] as f32,
                    f[1][2] as f32,
                ],
                gain: to_f32(&gain),
                f: to_f32(&f),
                q: to_f32(&q),
                r: [r[0] as f32, r[1] as f32],
                p0: to_f32(&p0),
                exact: [r[0] == 0.0, r[1] == 0.0],
            },
        })
    }
}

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
mod tests {
    use super::*;

    /// The deployment's nominal settings with the given measurement noise.
    fn settings(noise: [Real; 4]) -> EstimatorSettings {
        let tm = 0.062 * 0.1 / (0.275 * 0.275);
        EstimatorSettings {
            dt: 0.01,
            mass: 50.0,
            ea: 1.528e9 * 1.963e-7,
            orbital_rate: (3.98603e14_f64 / (7378e3_f64 * 7378e3 * 7378e3)).sqrt(),
            motor_time_constant: tm,
            voltage_gain: 0.05 / (tm * 0.275),
            max_thrust: Real::INFINITY,
            max_voltage: Real::INFINITY,
            position_noise: noise[0],
            velocity_noise: noise[1],
            length_noise: noise[2],
            length_rate_noise: noise[3],
            satellite_accel_noise: 0.001,
            satellite_disturbance_walk: 0.03,
            tether_accel_noise: 0.001,
            tether_disturbance_walk: 0.3,
        }
    }

    #[test]
    fn the_transition_integrates_a_held_acceleration_exactly() {
        // With alpha = 0: q moves by qdot dt + w dt^2 / 2.
        let f = transition(0.0, 0.01);
        assert_eq!(f[0], [1.0, 0.01, 0.5 * 0.01 * 0.01]);
        // With alpha > 0, against a fine Euler integration of qddot = -alpha qdot + w.
        let (alpha, dt, w) = (12.2, 0.01, 3.0);
        let [p1, p2, e] = phi(alpha, dt);
        let (mut q, mut v) = (0.0, 1.0);
        let n = 100_000;
        let h = dt / n as Real;
        for _ in 0..n {
            let a = -alpha * v + w;
            q += v * h + 0.5 * a * h * h;
            v += a * h;
        }
        assert!((q - (p1 * 1.0 + p2 * w)).abs() < 1e-8, "q {q}");
        assert!((v - (e * 1.0 + p1 * w)).abs() < 1e-6, "v {v}");
    }

    #[test]
    fn the_process_noise_of_a_double_integrator_matches_its_closed_form() {
        let (dt, qa, qb) = (0.01, 2.0, 3.0);
        let q = process_noise(0.0, dt, qa, qb);
        let exact: M3 = [
            [
                qa * dt.powi(3) / 3.0 + qb * dt.powi(5) / 20.0,
                qa * dt.powi(2) / 2.0 + qb * dt.powi(4) / 8.0,
                qb * dt.powi(3) / 6.0,
            ],
            [
                qa * dt.powi(2) / 2.0 + qb * dt.powi(4) / 8.0,
                qa * dt + qb * dt.powi(3) / 3.0,
                qb * dt.powi(2) / 2.0,
            ],
            [qb * dt.powi(3) / 6.0, qb * dt.powi(2) / 2.0, qb * dt],
        ];
        for i in 0..3 {
            for j in 0..3 {
                assert!(
                    (q[i][j] - exact[i][j]).abs() <= 1e-12 * exact[i][j].abs(),
                    "Q[{i}][{j}] {} vs {}",
                    q[i][j],
                    exact[i][j]
                );
            }
        }
    }

    #[test]
    fn with_exact_measurements_the_gain_takes_the_measurement() {
        let c = EstimatorConfig::new(settings([0.0; 4])).unwrap();
        for g in [c.satellite(), c.tether()] {
            assert!((g.gain[0][0] - 1.0).abs() < 1e-12, "{:?}", g.gain);
            assert!(g.gain[0][1].abs() < 1e-12, "{:?}", g.gain);
            assert!(g.gain[1][0].abs() < 1e-12, "{:?}", g.gain);
            assert!((g.gain[1][1] - 1.0).abs() < 1e-12, "{:?}", g.gain);
        }
    }

    #[test]
    fn noisier_measurements_get_smaller_gains_and_the_steady_state_is_a_fixed_point() {
        let quiet = EstimatorConfig::new(settings([0.001, 1e-4, 0.001, 1e-4])).unwrap();
        let noisy = EstimatorConfig::new(settings([0.01, 1e-3, 0.01, 1e-3])).unwrap();
        assert!(noisy.satellite().gain[0][0] < quiet.satellite().gain[0][0]);
        assert!(noisy.tether().gain[1][1] < quiet.tether().gain[1][1]);
        // The estimate is better than one measurement.
        let g = noisy.satellite();
        assert!(g.sd[0] < 0.01 && g.sd[1] < 1e-3, "{:?}", g.sd);
    }

    #[test]
    fn bad_settings_are_refused_by_name() {
        let mut s = settings([0.0; 4]);
        s.mass = -50.0;
        assert_eq!(
            EstimatorConfig::new(s).unwrap_err().to_string(),
            "estimator setting `mass` = -50 is not allowed: must be finite and > 0 [kg]"
        );
        let mut s = settings([0.0; 4]);
        s.velocity_noise = Real::NAN;
        assert_eq!(
            EstimatorConfig::new(s).unwrap_err().to_string(),
            "estimator setting `velocity_noise` = NaN is not allowed: must be finite and >= 0 \
             [m/s, a standard deviation]"
        );
        let mut s = settings([0.0; 4]);
        s.max_thrust = 0.0;
        assert_eq!(
            EstimatorConfig::new(s).unwrap_err().to_string(),
            "estimator setting `max_thrust` = 0 is not allowed: must be > 0 (inf: no limit)"
        );
        let mut s = settings([0.0; 4]);
        s.tether_disturbance_walk = 0.0;
        assert!(EstimatorConfig::new(s)
            .unwrap_err()
            .to_string()
            .starts_with("estimator setting `tether_disturbance_walk` = 0"));
    }

    #[test]
    fn the_same_step_twice_is_corrected_once_and_a_long_gap_starts_again() {
        let c = EstimatorConfig::new(settings([0.01, 1e-3, 0.01, 1e-3])).unwrap();
        let mut f = Estimator::new(c);
        let mut y = [0.0; msgs::STATE_DIM];
        y[12..15].copy_from_slice(&[1.0; 3]);
        let z0 = State::new(0, 0.0, y);
        assert_eq!(f.update(&z0).y, y);
        let mut y1 = y;
        y1[0] += 0.01;
        let z1 = State::new(1, 0.01, y1);
        let e1 = *f.update(&z1);
        assert_eq!(*f.update(&z1), e1);
        assert_eq!(f.starts(), 1);
        let far = State::new(1 + MAX_GAP + 1, 1.0, y1);
        assert_eq!(f.update(&far).y, y1);
        assert_eq!(f.starts(), 2);
        let back = State::new(5, 0.05, y);
        assert_eq!(f.update(&back).y, y);
        assert_eq!(f.starts(), 3);
    }
}
