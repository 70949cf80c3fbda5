//! The plant's equations of motion: Eq. (1) (typos fixed, orbital terms literal), the tether
//! tension of Eq. (2), the reel motors of Eq. (6) and the disturbances of Section VI.
//! Pure functions of state, command and time.
use msgs::{layout, STATE_DIM, TETHER_ENDS};

use crate::plant::params::Params;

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

    /// Eq. (2): the tension of tether `j` [N] for natural length `l` and satellites at `ri`,
    /// `rj`, as the force on satellite i (towards j). Zero when slack or at zero distance.
    #[inline]
    pub fn tension_on(&self, ri: [f64; 2], rj: [f64; 2], l: f64) -> [f64; 2] {
        let dx = rj[0] - ri[0];
        let dy = rj[1] - ri[1];
        let dist = (dx * dx + dy * dy).sqrt();
        if dist > l && dist > 0.0 {
            let mag = self.ea / l * (dist - l);
            [mag * dx / dist, mag * dy / dist]
        } else {
            [0.0, 0.0]
        }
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
    /// plant's own sine and cosine, [`crate::plant::trig`]).
    #[inline]
    pub fn satellite_disturbance(&self, t: f64) -> [f64; 2] {
        if self.switches.satellite_disturbance {
            let (s, c) = crate::plant::trig::sin_cos(t);
            [0.1 * s, 0.1 * c]
        } else {
            [0.0, 0.0]
        }
    }

    /// Section VI: delta_i = ldot_i sin(l_i) (l in metres), with the plant's own sine
    /// ([`crate::plant::trig`], which the lanes evaluate four at a time).
    #[inline]
    pub fn reel_disturbance(&self, l: f64, ldot: f64) -> f64 {
        if self.switches.reel_disturbance {
            ldot * crate::plant::trig::sin(l)
        } else {
            0.0
        }
    }

    /// Eq. (6): ldd = -ldot/Tm + Dr/(Tm ke) nu + s (Dr/Tm) delta.
    #[inline]
    pub fn reel_motor_accel(&self, l: f64, ldot: f64, nu: f64) -> f64 {
        let p = &self.params;
        -ldot / self.tm
            + p.drum / (self.tm * p.ke) * nu
            + self.switches.delta_sign * (p.drum / self.tm) * self.reel_disturbance(l, ldot)
    }

    /// Eq. (1): the orbital acceleration of a satellite at (x, y) moving at (vx, vy), without
    /// tension, thrust or disturbance [m/s^2].
    #[inline]
    pub fn orbital_accel(&self, r: [f64; 2], v: [f64; 2]) -> [f64; 2] {
        if !self.switches.orbit_terms {
            return [0.0, 0.0];
        }
        let (n, mu, big_r) = (self.n, self.params.mu, self.params.orbit_radius);
        let (x, y) = (r[0], r[1]);
        let ry = big_r + y;
        let rho2 = x * x + ry * ry;
        let rho3 = rho2 * rho2.sqrt();
        [
            2.0 * n * v[1] + n * n * x - mu * x / rho3,
            -2.0 * n * v[0] + n * n * ry - mu * ry / rho3,
        ]
    }

    /// The state derivative dy/dt at time `t` under input `input`.
    pub fn derivative(&self, t: f64, y: &[f64; STATE_DIM], input: &Input) -> [f64; STATE_DIM] {
        let mut dy = [0.0; STATE_DIM];
        // Positions change with velocities.
        dy[layout::POSITION..layout::POSITION + 6]
            .copy_from_slice(&y[layout::VELOCITY..layout::VELOCITY + 6]);
        // Tensions, equal and opposite on the two ends of each tether.
        let mut force = [[0.0f64; 2]; 3];
        for (j, &(a, b)) in TETHER_ENDS.iter().enumerate() {
            let f = self.tension_on(pos(y, a), pos(y, b), y[layout::LENGTH + j]);
            force[a][0] += f[0];
            force[a][1] += f[1];
            force[b][0] -= f[0];
            force[b][1] -= f[1];
        }
        let d = self.satellite_disturbance(t);
        let inv_m = 1.0 / self.params.m;
        for (i, f) in force.iter().enumerate() {
            let r = pos(y, i);
            let v = [y[layout::VELOCITY + 2 * i], y[layout::VELOCITY + 2 * i + 1]];
            let g = self.orbital_accel(r, v);
            for k in 0..2 {
                dy[layout::VELOCITY + 2 * i + k] = g[k] + f[k] * inv_m + input.u[2 * i + k] + d[k];
            }
        }
        for j in 0..3 {
            let l = y[layout::LENGTH + j];
            let ldot = y[layout::REEL_SPEED + j];
            dy[layout::LENGTH + j] = ldot;
            dy[layout::REEL_SPEED + j] =
                self.torque_scale[j] * self.reel_motor_accel(l, ldot, input.nu[j]);
        }
        dy
    }
}

#[inline]
fn pos(y: &[f64; STATE_DIM], i: usize) -> [f64; 2] {
    [y[2 * i], y[2 * i + 1]]
}
