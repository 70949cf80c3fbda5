//! The deployment reference, Eqs. (60)-(62), with analytic velocities.
use super::math::{sin_cos, Real, SQRT_3, TAU};

/// Parameters of the reference (Table 1).
#[derive(Debug, Clone, Copy, PartialEq)]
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
        for i in 0..3 {
            let (ri, vi) = satellite_reference(i, t, l, p);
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
    let th = p.omega0 * t + TAU * (i as Real) / 3.0;
    let (s, c) = sin_cos(th);
    let rho = l / SQRT_3;
    let r = [rho * c, rho * s];
    let radial = p.a / SQRT_3;
    let tangential = l * p.omega0 / SQRT_3;
    let v = [radial * c - tangential * s, radial * s + tangential * c];
    (r, v)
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
