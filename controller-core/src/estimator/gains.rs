//! Each filter's model and its gains: the transition and process noise of `[q, qdot, b]` over
//! one period, the Kalman update, and the steady-state solution of the discrete Riccati
//! equation (with the start-up that leads to it), solved once in double precision.
use super::error::EstimatorError;
use crate::math::Real;

/// Most Riccati iterations tried before a configuration is refused.
pub const MAX_RICCATI_ITERATIONS: u32 = 1_000_000;

/// Subintervals of the Simpson rule that integrates the process noise over one period.
const NOISE_QUADRATURE: usize = 256;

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
    /// What a step computes with, in single precision (see [`super::Estimator`]).
    pub(super) step: Step32,
}

/// One filter's model in single precision, as the step uses it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Step32 {
    pub(super) transition: [f32; 4],
    pub(super) gain: Gain32,
    pub(super) f: M3f,
    pub(super) q: M3f,
    /// Measurement variances of q and qdot.
    pub(super) r: [f32; 2],
    /// The covariance the filter starts with: the measurement's on q and qdot, b's spread.
    pub(super) p0: M3f,
    /// q, qdot measured without noise (zero variance): the estimate is the measurement.
    pub(super) exact: [bool; 2],
}

pub(super) type Gain32 = [[f32; 2]; 3];
pub(super) type M3f = [[f32; 3]; 3];

pub(super) fn to_f32<const R: usize, const C: usize>(m: &[[Real; C]; R]) -> [[f32; C]; R] {
    let mut out = [[0.0f32; C]; R];
    for (o, row) in out.iter_mut().zip(m) {
        for (v, x) in o.iter_mut().zip(row) {
            *v = *x as f32;
        }
    }
    out
}
pub(super) type M3 = [[Real; 3]; 3];

/// `[phi1(s), phi2(s), e(s)]` of `qddot = -alpha qdot + w`: over a time s, a held w moves
/// qdot by phi1 w and q by phi2 w, and qdot decays by e.
pub(super) fn phi(alpha: Real, s: Real) -> [Real; 3] {
    if alpha == 0.0 {
        [s, 0.5 * s * s, 1.0]
    } else {
        let e = libm::exp(-alpha * s);
        let p1 = -libm::expm1(-alpha * s) / alpha;
        [p1, (s - p1) / alpha, e]
    }
}

/// The transition of `[q, qdot, b]` over a time s.
pub(super) fn transition(alpha: Real, s: Real) -> M3 {
    let [p1, p2, e] = phi(alpha, s);
    [[1.0, p1, p2], [0.0, e, p1], [0.0, 0.0, 1.0]]
}

/// The process noise over one period: the integral over [0, dt] of F(s) G Qc G' F(s)', with
/// white noise of density `qa` on qddot and `qb` on bdot (Simpson's rule).
pub(super) fn process_noise(alpha: Real, dt: Real, qa: Real, qb: Real) -> M3 {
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
pub(super) trait Float:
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
pub(super) fn kalman_update<T: Float>(
    m: &[[T; 3]; 3],
    r: &[T; 2],
) -> Option<([[T; 2]; 3], [[T; 3]; 3])> {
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
pub(super) fn predict_covariance<T: Float>(
    f: &[[T; 3]; 3],
    p: &[[T; 3]; 3],
    q: &[[T; 3]; 3],
) -> [[T; 3]; 3] {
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
pub(super) fn relative_distance(a: &Gain, b: &Gain) -> Real {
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
pub(super) fn near(a: &Gain, b: &Gain, tol: Real) -> bool {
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
    pub(super) fn solve(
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
