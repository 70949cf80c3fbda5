//! The LQR of the formation, designed on the host: the plant linearised about the deployment
//! reference, in the axes of the reference triangle, discretised with the control period's
//! zero-order hold, a discrete algebraic Riccati equation solved per tether length, and the
//! gain table the control core flies (`controller::core::lqr::LqrSchedule`).
//!
//! docs/model.md, "The LQR arm: linearisation and gains", states the coordinates, the
//! linearisation and its caveat at the tension's switch, the weights and the grid.
use controller::core::lqr::{
    GainMatrix, LqrSchedule, ScheduleError, DEPLOYMENT_TABLE_POINTS, LQR_INPUTS, LQR_STATES,
};
use controller::core::math::Fast;
use controller::{Gains, Reference, ReferenceParams};
use msgs::{layout, STATE_DIM, TETHER_ENDS};
use nalgebra::{DMatrix, DVector};

use plant::dynamics::{Plant, Switches};
use plant::params::Params;

/// Thrust inputs (the first six columns of B, rows of K).
pub const THRUSTS: usize = 6;
/// Reel voltage inputs (the last three).
pub const VOLTAGES: usize = 3;

/// How Eq. (2)'s switched tension is linearised. On the reference every tether has
/// `dist = l` exactly, the switch itself: the tension's slope is `EA/l` on the taut side and 0
/// on the slack side, and the derivative does not exist there.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TensionModel {
    /// The taut side's slope (the one-sided derivative towards `dist > l`): every tether a
    /// spring of stiffness EA/l. Right where the tethers fly taut.
    Taut,
    /// The slack side's: no tether force at all.
    Slack,
}

/// What drives the reels in the design model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reels {
    /// The LQR computes the voltages too (one design over all nine inputs).
    Lqr,
    /// PD's reel law (Eq. 34, gains kp1 and kd1) closes the reel loop inside the model, and the
    /// LQR computes the thrusts only: the satellite level's LQR beside PD's tether level. The
    /// table's voltage rows are then PD's law.
    Pd(Gains),
}

/// Bryson's rule: each state's and each input's largest acceptable value; Q and R are the
/// diagonals of their inverse squares.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Weights {
    /// Position deviation, per axis [m].
    pub position: f64,
    /// Velocity deviation, per axis [m/s].
    pub velocity: f64,
    /// Tether length deviation [m].
    pub length: f64,
    /// Reel speed deviation [m/s].
    pub reel_speed: f64,
    /// Thrust, per axis [m/s^2].
    pub thrust: f64,
    /// Reel voltage [V].
    pub voltage: f64,
}

impl Weights {
    /// Bryson's rule on the mission's limits: the termination limits (1 m position, 2 m tether
    /// length, Eqs. 20-21), the observation margins of the velocity and the reel speed
    /// (0.5 m/s, 1 m/s), the thrust range (1 m/s^2) and the learned voltage's range (8 V).
    pub const LIMITS: Weights = Weights {
        position: 1.0,
        velocity: 0.5,
        length: 2.0,
        reel_speed: 1.0,
        thrust: 1.0,
        voltage: 8.0,
    };

    /// The state weight Q (18 x 18, diagonal).
    pub fn q(&self) -> DMatrix<f64> {
        let mut q = DVector::zeros(STATE_DIM);
        for k in 0..6 {
            q[layout::POSITION + k] = self.position.powi(-2);
            q[layout::VELOCITY + k] = self.velocity.powi(-2);
        }
        for j in 0..3 {
            q[layout::LENGTH + j] = self.length.powi(-2);
            q[layout::REEL_SPEED + j] = self.reel_speed.powi(-2);
        }
        DMatrix::from_diagonal(&q)
    }

    /// The input weight R (9 x 9, diagonal; thrusts then voltages).
    pub fn r(&self) -> DMatrix<f64> {
        let mut r = DVector::zeros(LQR_INPUTS);
        for k in 0..THRUSTS {
            r[k] = self.thrust.powi(-2);
        }
        for j in 0..VOLTAGES {
            r[THRUSTS + j] = self.voltage.powi(-2);
        }
        DMatrix::from_diagonal(&r)
    }

    /// Each value finite and positive, or which is not.
    pub fn check(&self) -> Result<(), DesignError> {
        for (name, value) in [
            ("position", self.position),
            ("velocity", self.velocity),
            ("length", self.length),
            ("reel_speed", self.reel_speed),
            ("thrust", self.thrust),
            ("voltage", self.voltage),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(DesignError::BadWeight { name, value });
            }
        }
        Ok(())
    }
}

/// One LQR design: the weights, the tension's linearisation and the reels' law.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Design {
    pub weights: Weights,
    pub tension: TensionModel,
    pub reels: Reels,
}

/// Why a design failed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DesignError {
    /// A Bryson value is not finite and positive.
    BadWeight { name: &'static str, value: f64 },
    /// A grid length is not finite and positive.
    BadLength { value: f64 },
    /// The Riccati iteration met a singular matrix (the pair is not stabilisable, or the
    /// weights are degenerate) at the given iteration.
    Singular { iteration: usize },
    /// The Riccati iteration did not converge within its iterations.
    NoConvergence { iterations: usize, change: f64 },
    /// The design gave `points` gain points for a flight table of `table`.
    TablePoints { points: usize, table: usize },
    /// The flight side refused the designed table.
    Table(ScheduleError),
}

impl std::fmt::Display for DesignError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DesignError::BadWeight { name, value } => write!(
                f,
                "LQR weight {name} is {value}; each Bryson value must be finite and positive"
            ),
            DesignError::BadLength { value } => {
                write!(f, "LQR design length {value} m must be finite and positive")
            }
            DesignError::Singular { iteration } => write!(
                f,
                "the Riccati doubling met a singular matrix at iteration {iteration}; the model \
                 is not stabilisable with these inputs, or the weights are degenerate"
            ),
            DesignError::NoConvergence { iterations, change } => write!(
                f,
                "the Riccati doubling did not converge in {iterations} iterations (last \
                 relative change {change:e}); check the model and the weights"
            ),
            DesignError::TablePoints { points, table } => write!(
                f,
                "{points} design points for a table of {table}: design on the table's grid \
                 (deployment_grid)"
            ),
            DesignError::Table(e) => write!(f, "the flight table is refused: {e}"),
        }
    }
}

impl std::error::Error for DesignError {}

/// The nominal model the design linearises: the plant of `params` with both disturbances off
/// (the controller does not know them) and the orbital terms on.
pub fn nominal_plant(params: &Params) -> Plant {
    Plant::new(
        *params,
        Switches {
            satellite_disturbance: false,
            reel_disturbance: false,
            delta_sign: 1.0,
            orbit_terms: true,
        },
    )
}

/// The Jacobians `A = df/dy` (18 x 18) and `B = df/d(u, nu)` (18 x 9: thrusts, then voltages)
/// of [`Plant::derivative`] at state `y`, in the orbit frame, analytic. The tension terms are
/// Eq. (2)'s taut branch wherever `tension` is [`TensionModel::Taut`] (exact where
/// `dist > l`, the taut side's one-sided derivative at `dist = l`), zero for
/// [`TensionModel::Slack`]. The reel disturbance's terms are included when the plant has it
/// on; the satellite disturbance does not depend on the state.
pub fn jacobians(
    plant: &Plant,
    y: &[f64; STATE_DIM],
    tension: TensionModel,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let mut a = DMatrix::zeros(STATE_DIM, STATE_DIM);
    let mut b = DMatrix::zeros(STATE_DIM, LQR_INPUTS);
    let p = &plant.params;
    for k in 0..6 {
        a[(layout::POSITION + k, layout::VELOCITY + k)] = 1.0;
        b[(layout::VELOCITY + k, k)] = 1.0;
    }
    // Eq. (1)'s orbital terms, literal: Coriolis 2n and the gravity gradient (to first order in
    // r/R the Hill-Clohessy-Wiltshire terms, 0 along x and 3 n^2 along y).
    if plant.switches.orbit_terms {
        let (n, mu) = (plant.n, p.mu);
        for i in 0..3 {
            let (x, ry) = (y[2 * i], p.orbit_radius + y[2 * i + 1]);
            let rho2 = x * x + ry * ry;
            let rho3 = rho2 * rho2.sqrt();
            let rho5 = rho3 * rho2;
            let (vx, vy) = (layout::VELOCITY + 2 * i, layout::VELOCITY + 2 * i + 1);
            a[(vx, 2 * i)] = n * n - mu * (1.0 / rho3 - 3.0 * x * x / rho5);
            a[(vx, 2 * i + 1)] = 3.0 * mu * x * ry / rho5;
            a[(vy, 2 * i)] = 3.0 * mu * x * ry / rho5;
            a[(vy, 2 * i + 1)] = n * n - mu * (1.0 / rho3 - 3.0 * ry * ry / rho5);
            a[(vx, vy)] = 2.0 * n;
            a[(vy, vx)] = -2.0 * n;
        }
    }
    // Eq. (2): F on i = EA/l (|d| - l) d/|d|, d = r_j - r_i; dF/dd = EA/l [e e^T + (|d| - l)/|d|
    // (I - e e^T)], dF/dl = -EA |d| / l^2 e; on j the opposite.
    if tension == TensionModel::Taut {
        let inv_m = 1.0 / p.m;
        for (t, &(i, j)) in TETHER_ENDS.iter().enumerate() {
            let l = y[layout::LENGTH + t];
            let d = [y[2 * j] - y[2 * i], y[2 * j + 1] - y[2 * i + 1]];
            let dist = (d[0] * d[0] + d[1] * d[1]).sqrt();
            let e = [d[0] / dist, d[1] / dist];
            let k = plant.ea / l;
            let geo = (dist - l) / dist;
            for r in 0..2 {
                for c in 0..2 {
                    let delta = if r == c { 1.0 } else { 0.0 };
                    let dfd = k * (e[r] * e[c] + geo * (delta - e[r] * e[c])) * inv_m;
                    // On i: d depends on r_j (+) and r_i (-); on j the force is opposite.
                    a[(layout::VELOCITY + 2 * i + r, 2 * j + c)] += dfd;
                    a[(layout::VELOCITY + 2 * i + r, 2 * i + c)] -= dfd;
                    a[(layout::VELOCITY + 2 * j + r, 2 * j + c)] -= dfd;
                    a[(layout::VELOCITY + 2 * j + r, 2 * i + c)] += dfd;
                }
                let dfl = -plant.ea * dist / (l * l) * e[r] * inv_m;
                a[(layout::VELOCITY + 2 * i + r, layout::LENGTH + t)] += dfl;
                a[(layout::VELOCITY + 2 * j + r, layout::LENGTH + t)] -= dfl;
            }
        }
    }
    // Eq. (6): ldd = ts (-ldot/Tm + Dr/(Tm ke) nu + s (Dr/Tm) ldot sin l).
    for j in 0..3 {
        let (l, ldot) = (y[layout::LENGTH + j], y[layout::REEL_SPEED + j]);
        let ts = plant.torque_scale[j];
        let (row, lc, sc) = (
            layout::REEL_SPEED + j,
            layout::LENGTH + j,
            layout::REEL_SPEED + j,
        );
        a[(layout::LENGTH + j, sc)] = 1.0;
        a[(row, sc)] = -ts / plant.tm;
        if plant.switches.reel_disturbance {
            let g = ts * plant.switches.delta_sign * p.drum / plant.tm;
            a[(row, lc)] = g * ldot * l.cos();
            a[(row, sc)] += g * l.sin();
        }
        b[(row, THRUSTS + j)] = ts * p.drum / (plant.tm * p.ke);
    }
    (a, b)
}

/// The reference at the instant its tethers are `length` long, `t = (length - l0) / a`, and
/// its triangle's angle `theta = omega0 t`.
pub fn reference_at_length(params: &Params, length: f64) -> (Reference, f64) {
    let rp = ReferenceParams {
        l0: params.l0,
        a: params.a,
        omega0: params.omega0,
    };
    let t = (length - params.l0) / params.a;
    (Reference::at(t, &rp), params.omega0 * t)
}

/// `(A, B)` of the orbit frame expressed in the axes of the reference triangle at angle
/// `theta`, turning at `omega0`: each satellite's position and velocity deviation `S e`,
/// `S v` with `S = R(-theta)`, each thrust `S u`. `d/dt (S e) = S de/dt - omega0 J S e` with `J`
/// the quarter turn, so `A' = T A T^T - omega0 J` on every position and velocity pair, and
/// `B' = T B T_u^T`.
pub fn in_triangle_axes(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    theta: f64,
    omega0: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (s, c) = theta.sin_cos();
    let mut t = DMatrix::identity(STATE_DIM, STATE_DIM);
    let mut tu = DMatrix::identity(LQR_INPUTS, LQR_INPUTS);
    for base in [0, 2, 4, 6, 8, 10] {
        t[(base, base)] = c;
        t[(base, base + 1)] = s;
        t[(base + 1, base)] = -s;
        t[(base + 1, base + 1)] = c;
        if base < THRUSTS {
            tu[(base, base)] = c;
            tu[(base, base + 1)] = s;
            tu[(base + 1, base)] = -s;
            tu[(base + 1, base + 1)] = c;
        }
    }
    let mut a2 = &t * a * t.transpose();
    for base in [0, 2, 4, 6, 8, 10] {
        a2[(base, base + 1)] += omega0;
        a2[(base + 1, base)] -= omega0;
    }
    let b2 = &t * b * tu.transpose();
    (a2, b2)
}

/// The zero-order-hold discretisation over `dt`: `Ad = e^{A dt}`, `Bd = int_0^dt e^{A s} ds B`,
/// from the exponential of the block matrix `[[A, B], [0, 0]] dt`.
pub fn zero_order_hold(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    dt: f64,
) -> (DMatrix<f64>, DMatrix<f64>) {
    let (n, m) = (a.nrows(), b.ncols());
    let mut big = DMatrix::zeros(n + m, n + m);
    big.view_mut((0, 0), (n, n)).copy_from(&(a * dt));
    big.view_mut((0, n), (n, m)).copy_from(&(b * dt));
    let e = big.exp();
    (
        e.view((0, 0), (n, n)).into_owned(),
        e.view((0, n), (n, m)).into_owned(),
    )
}

/// The stabilising solution P of the discrete algebraic Riccati equation
/// `P = A^T P A - A^T P B (R + B^T P B)^-1 B^T P A + Q`, by the structured doubling algorithm,
/// and how it got there.
#[derive(Debug, Clone)]
pub struct Riccati {
    pub p: DMatrix<f64>,
    /// Doubling steps taken (each doubles the horizon: k steps cover 2^k periods).
    pub iterations: usize,
    /// `||residual||_F / ||P||_F` of the equation at P.
    pub residual: f64,
}

/// Doubling steps allowed (2^60 periods: far beyond any convergence of a stabilisable pair).
const DOUBLING_STEPS: usize = 60;
/// Relative change of P at which the doubling stops.
const DOUBLING_TOLERANCE: f64 = 1e-14;

/// Solves the DARE of `(a, b, q, r)` by structured doubling: with `G = B R^-1 B^T`, `H = Q`,
/// `A_{k+1} = A_k W^-1 A_k`, `G_{k+1} = G_k + A_k W^-1 G_k A_k^T`, `H_{k+1} = H_k + A_k^T H_k
/// W^-1 A_k`, `W = I + G_k H_k`; `H_k` converges quadratically to P.
pub fn solve_dare(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
) -> Result<Riccati, DesignError> {
    let n = a.nrows();
    let r_inv = r
        .clone()
        .try_inverse()
        .ok_or(DesignError::Singular { iteration: 0 })?;
    let mut ak = a.clone();
    let mut g = b * r_inv * b.transpose();
    let mut h = q.clone();
    let eye = DMatrix::<f64>::identity(n, n);
    let mut change = f64::INFINITY;
    for iteration in 1..=DOUBLING_STEPS {
        let w = (&eye + &g * &h).lu();
        let wa = w.solve(&ak).ok_or(DesignError::Singular { iteration })?;
        let wg = w.solve(&g).ok_or(DesignError::Singular { iteration })?;
        let h_next = &h + ak.transpose() * &h * &wa;
        let g_next = &g + &ak * wg * ak.transpose();
        ak = &ak * wa;
        let h_next = (&h_next + h_next.transpose()) * 0.5;
        g = (&g_next + g_next.transpose()) * 0.5;
        change = (&h_next - &h).norm() / h_next.norm();
        h = h_next;
        if change <= DOUBLING_TOLERANCE {
            let residual = riccati_residual(a, b, q, r, &h);
            return Ok(Riccati {
                p: h,
                iterations: iteration,
                residual,
            });
        }
    }
    Err(DesignError::NoConvergence {
        iterations: DOUBLING_STEPS,
        change,
    })
}

/// `||A^T P A - P - A^T P B (R + B^T P B)^-1 B^T P A + Q||_F / ||P||_F`.
pub fn riccati_residual(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    q: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> f64 {
    let k = lqr_gain(a, b, r, p);
    let res = a.transpose() * p * a - p - a.transpose() * p * b * k + q;
    res.norm() / p.norm()
}

/// `K = (R + B^T P B)^-1 B^T P A`, the gain of `u = -K x`.
pub fn lqr_gain(
    a: &DMatrix<f64>,
    b: &DMatrix<f64>,
    r: &DMatrix<f64>,
    p: &DMatrix<f64>,
) -> DMatrix<f64> {
    let s = r + b.transpose() * p * b;
    let rhs = b.transpose() * p * a;
    s.lu()
        .solve(&rhs)
        .expect("R + B^T P B is positive definite for R > 0, P >= 0")
}

/// Largest modulus of the eigenvalues of `m`.
pub fn spectral_radius(m: &DMatrix<f64>) -> f64 {
    m.complex_eigenvalues()
        .iter()
        .map(|z| z.norm())
        .fold(0.0, f64::max)
}

/// The design at one tether length.
#[derive(Debug, Clone)]
pub struct GainPoint {
    /// Tether length [m].
    pub length: f64,
    /// K (9 x 18: thrusts then voltages, by the state in the triangle's axes).
    pub gains: DMatrix<f64>,
    /// The discrete model in the triangle's axes, `x+ = Ad x + Bd u`.
    pub ad: DMatrix<f64>,
    pub bd: DMatrix<f64>,
    /// The Riccati solution of the design (the thrusts' alone when PD drives the reels).
    pub riccati: Riccati,
    /// Largest |eigenvalue| of `Ad - Bd K`.
    pub closed_loop_radius: f64,
}

/// The LQR at tether length `length` for the plant `params` sampled every `dt`: the nominal
/// model's Jacobians at the reference of that length, in the triangle's axes, held over `dt`.
pub fn design_at(
    params: &Params,
    design: &Design,
    length: f64,
    dt: f64,
) -> Result<GainPoint, DesignError> {
    design.weights.check()?;
    if !(length.is_finite() && length > 0.0) {
        return Err(DesignError::BadLength { value: length });
    }
    let plant = nominal_plant(params);
    let (reference, theta) = reference_at_length(params, length);
    let (a, b) = jacobians(&plant, &reference.as_state(), design.tension);
    let (a, b) = in_triangle_axes(&a, &b, theta, params.omega0);
    let (ad, bd) = zero_order_hold(&a, &b, dt);
    let q = design.weights.q();
    let r = design.weights.r();
    let (gains, riccati) = match design.reels {
        Reels::Lqr => {
            let ric = solve_dare(&ad, &bd, &q, &r)?;
            (lqr_gain(&ad, &bd, &r, &ric.p), ric)
        }
        Reels::Pd(g) => {
            let mut k_pd = DMatrix::zeros(VOLTAGES, STATE_DIM);
            for j in 0..VOLTAGES {
                k_pd[(j, layout::LENGTH + j)] = g.kp1;
                k_pd[(j, layout::REEL_SPEED + j)] = g.kd1;
            }
            let bu = bd.columns(0, THRUSTS).into_owned();
            let a_pd = &ad - bd.columns(THRUSTS, VOLTAGES) * &k_pd;
            let ru = r.view((0, 0), (THRUSTS, THRUSTS)).into_owned();
            let ric = solve_dare(&a_pd, &bu, &q, &ru)?;
            let ku = lqr_gain(&a_pd, &bu, &ru, &ric.p);
            let mut k = DMatrix::zeros(LQR_INPUTS, STATE_DIM);
            k.rows_mut(0, THRUSTS).copy_from(&ku);
            k.rows_mut(THRUSTS, VOLTAGES).copy_from(&k_pd);
            (k, ric)
        }
    };
    let closed_loop_radius = spectral_radius(&(&ad - &bd * &gains));
    Ok(GainPoint {
        length,
        gains,
        ad,
        bd,
        riccati,
        closed_loop_radius,
    })
}

/// `n` tether lengths from `l_min` to `l_max` in geometric progression (equal ratios: the
/// tethers' stiffness EA/l, which the gains follow, changes by the same factor over each
/// interval).
pub fn geometric_grid(l_min: f64, l_max: f64, n: usize) -> Vec<f64> {
    assert!(
        n >= 2 && l_min > 0.0 && l_max > l_min,
        "a grid needs n >= 2 and 0 < l_min < l_max"
    );
    let ratio = (l_max / l_min).powf(1.0 / (n - 1) as f64);
    let mut g: Vec<f64> = (0..n).map(|i| l_min * ratio.powi(i as i32)).collect();
    g[n - 1] = l_max;
    g
}

/// The deployment's grid: [`DEPLOYMENT_TABLE_POINTS`] lengths from 1 m to 101 m, geometric.
pub fn deployment_grid() -> Vec<f64> {
    geometric_grid(1.0, 101.0, DEPLOYMENT_TABLE_POINTS)
}

/// The design at every length of `grid`.
pub fn schedule(
    params: &Params,
    design: &Design,
    grid: &[f64],
    dt: f64,
) -> Result<Vec<GainPoint>, DesignError> {
    grid.iter()
        .map(|&l| design_at(params, design, l, dt))
        .collect()
}

/// The gains of `point` as the flight table holds them.
pub fn flight_gains(point: &GainPoint) -> GainMatrix {
    std::array::from_fn(|r| std::array::from_fn(|c| point.gains[(r, c)] as Fast))
}

/// The flight table of `points` (`N` of them, in increasing length).
pub fn flight_schedule<const N: usize>(
    points: &[GainPoint],
) -> Result<LqrSchedule<N>, DesignError> {
    if points.len() != N {
        return Err(DesignError::TablePoints {
            points: points.len(),
            table: N,
        });
    }
    let lengths = std::array::from_fn(|i| points[i].length);
    let gains = std::array::from_fn(|i| flight_gains(&points[i]));
    LqrSchedule::new(lengths, gains).map_err(DesignError::Table)
}

/// The number of states and inputs agree with the flight side's.
const _: () = assert!(LQR_STATES == STATE_DIM && LQR_INPUTS == THRUSTS + VOLTAGES);
