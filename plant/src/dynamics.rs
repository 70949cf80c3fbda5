//! The plant's equations of motion: Eq. (1) (typos fixed, orbital terms literal), the tether
//! tension of Eq. (2), the reel motors of Eq. (6) and the disturbances of Section VI.
//! Pure functions of state, command and time, written once over [`Real`]: one plant in `f64`
//! ([`Plant::derivative`]) or four lanes at once ([`crate::lanes`]).
use msgs::{layout, STATE_DIM, TETHER_ENDS};

use crate::params::Params;
use crate::real::Real;

/// Which terms of the model are switched on.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Switches {
    /// d_i = 0.1 [sin t, cos t] m/s^2 on every satellite.
    pub satellite_disturbance: bool,
    /// delta_i = ldot_i sin(l_i) in the reels.
    pub reel_disturbance: bool,
    /// The sign s of the reel disturbance in Eq. (6).
    pub delta_sign: f64,
    /// The orbital (Coriolis, centrifugal and gravity) terms of Eq. (1).
    pub orbit_terms: bool,
}

impl Default for Switches {
    fn default() -> Self {
        Switches {
            satellite_disturbance: true,
            reel_disturbance: true,
            delta_sign: 1.0,
            orbit_terms: true,
        }
    }
}

/// The plant: parameters, switches and the constants derived from them once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plant {
    pub params: Params,
    pub switches: Switches,
    /// Orbital rate n [rad/s].
    pub n: f64,
    /// Tether stiffness EA [N].
    pub ea: f64,
    /// Reel time constant Tm [s].
    pub tm: f64,
    /// Each reel motor's torque constant as a fraction of the nominal km (1 when healthy; a
    /// `[faults] kind = "reel_torque"` lowers one): Eq. (6)'s right-hand side of reel j
    /// scales by it, since 1/Tm and Dr/(Tm ke) are both proportional to km.
    pub torque_scale: [f64; 3],
}

/// The ZOH inputs of one period: reel voltages [V] and thrust accelerations [m/s^2].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Input {
    pub nu: [f64; 3],
    pub u: [f64; 6],
}

impl Plant {
    pub fn new(params: Params, switches: Switches) -> Plant {
        Plant {
            params,
            switches,
            n: params.orbital_rate(),
            ea: params.ea(),
            tm: params.motor_time_constant(),
            torque_scale: [1.0; 3],
        }
    }

    /// The constants the equations read, derived from this plant as it is now (its reel
    /// factors included).
    #[inline]
    pub fn coeffs(&self) -> Coeffs<f64> {
        let p = &self.params;
        Coeffs {
            ea: self.ea,
            inv_m: 1.0 / p.m,
            tm: self.tm,
            voltage_gain: p.drum / (self.tm * p.ke),
            disturbance_gain: self.switches.delta_sign * (p.drum / self.tm),
            two_n: 2.0 * self.n,
            n2: self.n * self.n,
            mu: p.mu,
            big_r: p.orbit_radius,
            satellite_disturbance: self.switches.satellite_disturbance,
            reel_disturbance: self.switches.reel_disturbance,
            orbit_terms: self.switches.orbit_terms,
            torque_scale: self.torque_scale,
        }
    }

    /// Eq. (2): the tension of tether `j` [N] for natural length `l` and satellites at `ri`,
    /// `rj`, as the force on satellite i (towards j). Zero when slack or at zero distance.
    #[inline]
    pub fn tension_on(&self, ri: [f64; 2], rj: [f64; 2], l: f64) -> [f64; 2] {
        tension(self.ea, ri, rj, l)
    }

    /// Magnitudes of the three tensions [N] (l12, l23, l13) at state `y`.
    pub fn tensions(&self, y: &[f64; STATE_DIM]) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (j, &(a, b)) in TETHER_ENDS.iter().enumerate() {
            let f = self.tension_on(pos(y, a), pos(y, b), y[layout::LENGTH + j]);
            out[j] = (f[0] * f[0] + f[1] * f[1]).sqrt();
        }
        out
    }

    /// Section VI: d_i(t) = 0.1 [sin t, cos t] [m/s^2], the same on every satellite (the
    /// plant's own sine and cosine, [`crate::trig`]).
    #[inline]
    pub fn satellite_disturbance(&self, t: f64) -> [f64; 2] {
        if self.switches.satellite_disturbance {
            let (s, c) = crate::trig::sin_cos(t);
            [0.1 * s, 0.1 * c]
        } else {
            [0.0, 0.0]
        }
    }

    /// Section VI: delta_i = ldot_i sin(l_i) (l in metres), with the plant's own sine
    /// ([`crate::trig`], which the lanes evaluate four at a time).
    #[inline]
    pub fn reel_disturbance(&self, l: f64, ldot: f64) -> f64 {
        reel_disturbance(self.switches.reel_disturbance, l, ldot)
    }

    /// Eq. (6): ldd = -ldot/Tm + Dr/(Tm ke) nu + s (Dr/Tm) delta, at the nominal torque
    /// constant.
    #[inline]
    pub fn reel_motor_accel(&self, l: f64, ldot: f64, nu: f64) -> f64 {
        let c = Coeffs {
            torque_scale: [1.0; 3],
            ..self.coeffs()
        };
        reel_accel(&c, 0, l, ldot, nu)
    }

    /// Eq. (1): the orbital acceleration of a satellite at (x, y) moving at (vx, vy), without
    /// tension, thrust or disturbance [m/s^2].
    #[inline]
    pub fn orbital_accel(&self, r: [f64; 2], v: [f64; 2]) -> [f64; 2] {
        orbital_accel(&self.coeffs(), r, v)
    }

    /// The state derivative dy/dt at time `t` under input `input`.
    pub fn derivative(&self, t: f64, y: &[f64; STATE_DIM], input: &Input) -> [f64; STATE_DIM] {
        derivative(
            &self.coeffs(),
            y,
            &input.nu,
            &input.u,
            self.satellite_disturbance(t),
        )
    }
}

/// The constants of Eqs. (1), (2) and (6), as [`Plant::coeffs`] derives them: of one plant in
/// `f64`, or of four lanes' plants in [`crate::real::F4`].
#[derive(Debug, Clone, Copy)]
pub struct Coeffs<T: Real> {
    /// EA [N].
    pub ea: T,
    /// 1 / m.
    pub inv_m: T,
    /// Tm [s].
    pub tm: T,
    /// Dr / (Tm ke).
    pub voltage_gain: T,
    /// s Dr / Tm.
    pub disturbance_gain: T,
    /// 2 n.
    pub two_n: T,
    /// n n.
    pub n2: T,
    pub mu: T,
    /// The orbit radius R.
    pub big_r: T,
    pub satellite_disturbance: T::Mask,
    pub reel_disturbance: T::Mask,
    pub orbit_terms: T::Mask,
    /// Each reel's torque constant as a fraction of the nominal ([`Plant::torque_scale`]).
    pub torque_scale: [T; 3],
}

/// Eq. (2) on satellite i at `ri` from the tether of natural length `l` to `rj`; zero where
/// slack or at zero distance.
#[inline(always)]
pub fn tension<T: Real>(ea: T, ri: [T; 2], rj: [T; 2], l: T) -> [T; 2] {
    let dx = rj[0] - ri[0];
    let dy = rj[1] - ri[1];
    let dist = (dx * dx + dy * dy).sqrt();
    let mag = ea / l * (dist - l);
    let taut = T::taut(dist, l);
    [
        T::select(taut, mag * dx / dist),
        T::select(taut, mag * dy / dist),
    ]
}

/// delta = ldot sin(l) where switched `on`, else zero.
#[inline(always)]
pub fn reel_disturbance<T: Real>(on: T::Mask, l: T, ldot: T) -> T {
    T::select(on, ldot * l.sin())
}

/// Eq. (6) of reel `j`, scaled by its torque factor.
#[inline(always)]
pub fn reel_accel<T: Real>(c: &Coeffs<T>, j: usize, l: T, ldot: T, nu: T) -> T {
    let delta = reel_disturbance(c.reel_disturbance, l, ldot);
    c.torque_scale[j] * (-ldot / c.tm + c.voltage_gain * nu + c.disturbance_gain * delta)
}

/// Eq. (1)'s orbital terms (Coriolis, centrifugal, gravity) where switched on, else zero.
#[inline(always)]
pub fn orbital_accel<T: Real>(c: &Coeffs<T>, r: [T; 2], v: [T; 2]) -> [T; 2] {
    let ry = c.big_r + r[1];
    let rho2 = r[0] * r[0] + ry * ry;
    let rho3 = rho2 * rho2.sqrt();
    let gx = c.two_n * v[1] + c.n2 * r[0] - c.mu * r[0] / rho3;
    let gy = -c.two_n * v[0] + c.n2 * ry - c.mu * ry / rho3;
    [T::select(c.orbit_terms, gx), T::select(c.orbit_terms, gy)]
}

/// The state derivative dy/dt under reel voltages `nu`, thrusts `u` and the satellites'
/// disturbance `d` (evaluated at the stage's time).
#[inline(always)]
pub fn derivative<T: Real>(
    c: &Coeffs<T>,
    y: &[T; STATE_DIM],
    nu: &[T; 3],
    u: &[T; 6],
    d: [T; 2],
) -> [T; STATE_DIM] {
    let zero = T::splat(0.0);
    let mut dy = [zero; STATE_DIM];
    // Positions change with velocities.
    dy[layout::POSITION..layout::POSITION + 6]
        .copy_from_slice(&y[layout::VELOCITY..layout::VELOCITY + 6]);
    // Tensions, equal and opposite on the two ends of each tether.
    let mut force = [[zero; 2]; 3];
    for (j, &(a, b)) in TETHER_ENDS.iter().enumerate() {
        let f = tension(c.ea, pos(y, a), pos(y, b), y[layout::LENGTH + j]);
        for k in 0..2 {
            force[a][k] = force[a][k] + f[k];
            force[b][k] = force[b][k] - f[k];
        }
    }
    for (i, f) in force.iter().enumerate() {
        let v = [y[layout::VELOCITY + 2 * i], y[layout::VELOCITY + 2 * i + 1]];
        let g = orbital_accel(c, pos(y, i), v);
        for k in 0..2 {
            dy[layout::VELOCITY + 2 * i + k] = g[k] + f[k] * c.inv_m + u[2 * i + k] + d[k];
        }
    }
    for j in 0..3 {
        let l = y[layout::LENGTH + j];
        let ldot = y[layout::REEL_SPEED + j];
        dy[layout::LENGTH + j] = ldot;
        dy[layout::REEL_SPEED + j] = reel_accel(c, j, l, ldot, nu[j]);
    }
    dy
}

#[inline(always)]
fn pos<T: Real>(y: &[T; STATE_DIM], i: usize) -> [T; 2] {
    [y[2 * i], y[2 * i + 1]]
}
