//! The deployment reference, Eqs. (60)-(62), with analytic velocities, and the state's
//! deviation from it.
use msgs::State;

use super::math::{sin_cos, Fast, Real, INV_SQRT_3, SIN_120};

/// Parameters of the reference (Table 1).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct ReferenceParams {
    /// Initial tether length l0 [m].
    pub l0: Real,
    /// Deployment rate a [m/s].
    pub a: Real,
    /// Spin rate of the reference triangle omega0 [rad/s] (not the orbital rate).
    pub omega0: Real,
}

impl Default for ReferenceParams {
    fn default() -> Self {
        ReferenceParams {
            l0: 1.0,
            a: 1.0,
            omega0: 0.003,
        }
    }
}

/// The reference at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Reference {
    /// Desired positions x1, y1, .. y3 [m].
    pub r: [Real; 6],
    /// Desired velocities [m/s].
    pub v: [Real; 6],
    /// Desired tether length l_d, the same for all three [m].
    pub l: Real,
    /// Desired reel speed ldot_d = a [m/s].
    pub ldot: Real,
}

impl Reference {
    /// The reference at time `t` [s].
    pub fn at(t: Real, p: &ReferenceParams) -> Reference {
        let l = desired_length(t, p);
        let mut r = [0.0; 6];
        let mut v = [0.0; 6];
        let base = sin_cos(p.omega0 * t);
        for i in 0..3 {
            let (ri, vi) = on_triangle(i, base, l, p);
            r[2 * i..2 * i + 2].copy_from_slice(&ri);
            v[2 * i..2 * i + 2].copy_from_slice(&vi);
        }
        Reference { r, v, l, ldot: p.a }
    }

    /// The reference as a plant state vector (positions, velocities, lengths, reel speeds).
    pub fn as_state(&self) -> [Real; 18] {
        let mut y = [0.0; 18];
        y[0..6].copy_from_slice(&self.r);
        y[6..12].copy_from_slice(&self.v);
        y[12..15].copy_from_slice(&[self.l; 3]);
        y[15..18].copy_from_slice(&[self.ldot; 3]);
        y
    }
}

/// Eq. (60): l_d = l0 + a t.
pub fn desired_length(t: Real, p: &ReferenceParams) -> Real {
    p.l0 + p.a * t
}

/// Eqs. (61)-(62): position and velocity of satellite `i` (0-based) on the spinning triangle
/// of side `l` (= l_d(t)).
pub fn satellite_reference(
    i: usize,
    t: Real,
    l: Real,
    p: &ReferenceParams,
) -> ([Real; 2], [Real; 2]) {
    on_triangle(i, sin_cos(p.omega0 * t), l, p)
}

/// [`satellite_reference`] from `(sin, cos)` of satellite 0's angle `omega0 t`. Satellite `i`
/// sits `2 pi i / 3` further on: its sine and cosine are those of satellite 0 rotated with
/// cos(2 pi / 3) = -1/2 (exact) and sin(2 pi / 3) = [`SIN_120`], within an ulp or two of
/// sin and cos of the sum, and one sin/cos per step instead of three (on the Cortex-M4F, where
/// f64 is software, each costs ~3 900 instructions).
fn on_triangle(
    i: usize,
    (s0, c0): (Real, Real),
    l: Real,
    p: &ReferenceParams,
) -> ([Real; 2], [Real; 2]) {
    let (s, c) = match i {
        0 => (s0, c0),
        1 => (-0.5 * s0 + SIN_120 * c0, -0.5 * c0 - SIN_120 * s0),
        _ => (-0.5 * s0 - SIN_120 * c0, -0.5 * c0 + SIN_120 * s0),
    };
    // Times 1/sqrt(3) rather than over sqrt(3): an ulp apart, and a divide is a software
    // routine of ~200 instructions on the Cortex-M4F.
    let rho = l * INV_SQRT_3;
    let r = [rho * c, rho * s];
    let radial = p.a * INV_SQRT_3;
    let tangential = l * p.omega0 * INV_SQRT_3;
    let v = [radial * c - tangential * s, radial * s + tangential * c];
    (r, v)
}

/// The state's deviation from the reference, `state - reference`: tether lengths, reel speeds,
/// positions and velocities. Each difference is formed in f64, where the values (lengths and
/// positions up to ~100 m) hold their centimetres, and is then kept in [`Fast`]: everything
/// that flies on it (the PD laws, the learned terms, the observations' error blocks, the
/// envelope) is formed from it once per step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Deviation {
    /// l_j - l_d [m].
    pub length: [Fast; 3],
    /// ldot_j - a [m/s].
    pub reel_speed: [Fast; 3],
    /// r_k - r^d_k [m], x1, y1, .. y3.
    pub position: [Fast; 6],
    /// v_k - v^d_k [m/s].
    pub velocity: [Fast; 6],
}

impl Deviation {
    /// `state - reference`.
    pub fn of(state: &State, reference: &Reference) -> Deviation {
        let (pos, vel) = (state.positions(), state.velocities());
        Deviation {
            length: core::array::from_fn(|j| (state.tether_length(j) - reference.l) as Fast),
            reel_speed: core::array::from_fn(|j| (state.reel_speed(j) - reference.ldot) as Fast),
            position: core::array::from_fn(|k| (pos[k] - reference.r[k]) as Fast),
            velocity: core::array::from_fn(|k| (vel[k] - reference.v[k]) as Fast),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dist(r: &[f64; 6], i: usize, j: usize) -> f64 {
        let dx = r[2 * i] - r[2 * j];
        let dy = r[2 * i + 1] - r[2 * j + 1];
        (dx * dx + dy * dy).sqrt()
    }

    #[test]
    fn every_side_equals_the_desired_length() {
        let p = ReferenceParams::default();
        for &t in &[0.0, 1.0, 37.5, 100.0] {
            let rf = Reference::at(t, &p);
            for (i, j) in [(0, 1), (1, 2), (0, 2)] {
                assert!((dist(&rf.r, i, j) - rf.l).abs() < 1e-12 * rf.l.max(1.0));
            }
        }
    }

    #[test]
    fn the_rotated_satellites_are_within_a_few_ulps_of_their_own_sin_and_cos() {
        let p = ReferenceParams::default();
        let mut worst = 0.0f64;
        for k in 0..=100_000 {
            let t = k as f64 * 0.01;
            let rf = Reference::at(t, &p);
            for i in 1..3 {
                let th = p.omega0 * t + core::f64::consts::TAU * (i as f64) / 3.0;
                let (s, c) = sin_cos(th);
                let rho = rf.l * INV_SQRT_3;
                for (got, want) in [(rf.r[2 * i], rho * c), (rf.r[2 * i + 1], rho * s)] {
                    worst = worst.max((got - want).abs() / rho);
                }
            }
        }
        // Both sides round: the rotation (about 2 ulps) and the direct angle itself, whose sum
        // omega0 t + 2 pi i / 3 is rounded to an ulp of ~4 rad (up to 2 ulps of the sine).
        assert!(
            worst <= 8.0 * f64::EPSILON,
            "worst relative difference {worst:e}"
        );
    }

    #[test]
    fn velocities_are_the_time_derivative_of_positions() {
        let p = ReferenceParams::default();
        let h = 1e-5;
        for &t in &[0.5, 20.0, 90.0] {
            let a = Reference::at(t - h, &p);
            let b = Reference::at(t + h, &p);
            let rf = Reference::at(t, &p);
            for k in 0..6 {
                let fd = (b.r[k] - a.r[k]) / (2.0 * h);
                assert!(
                    (fd - rf.v[k]).abs() < 1e-7,
                    "t={t} k={k}: fd {fd} vs {}",
                    rf.v[k]
                );
            }
        }
    }
}
