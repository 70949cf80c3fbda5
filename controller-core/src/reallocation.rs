//! A lost thruster's command through the tethers.
//!
//! After a thrust detection on axis `a` of satellite `i`, that thruster no longer delivers PD's
//! command `u` for the axis. The satellite's two tethers can still act across it: raising the
//! tension of one by `dT` and lowering the other's by as much pulls the satellite by
//! `(dT / m) (e_a - e_b)`, where `e_a`, `e_b` are the unit vectors from it along its tethers.
//! That is a force across the bisector of the two tethers (for the spinning triangle, along the
//! tangent), which leaves the pull towards the other two satellites unchanged. The tension
//! difference is asked of the reels through the tethers' reference lengths: by Hooke's law
//! (Eq. 2) `dT = EA s / l` for a reference `s` shorter, so `s = (dT / m) l / (EA / m)`.
//!
//! The tethers are soft (EA / l is 6 N/m at 50 m), so a command of a few cm/s^2 already asks
//! for tens of centimetres: the shift is bounded by [`Reallocation::max_shift`], well inside the
//! 2 m tether termination limit (Eq. 21) with both tethers shifted. Most of the time after a
//! loss the bound holds it, and the tension difference is a bang-bang push across the lost axis
//! whose sign is PD's. See docs/model.md, "The fault detector", for the figures it was chosen
//! by.

use super::math::{Fast, Real};
use msgs::TETHER_ENDS;

/// How much of the lost axis's PD command the tethers take over.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct Reallocation {
    /// The share of PD's command on the lost axis asked of the tethers (0: off).
    pub gain: Real,
    /// The largest shift of a tether's reference length from l_d [m].
    pub max_shift: Real,
}

impl Reallocation {
    /// The shipped setting: all of PD's command, at most 0.6 m on a tether.
    pub const DEFAULT: Reallocation = Reallocation {
        gain: 1.0,
        max_shift: 0.6,
    };

    /// Nothing asked of the tethers.
    pub const OFF: Reallocation = Reallocation {
        gain: 0.0,
        max_shift: 0.0,
    };

    /// Whether it asks anything of the tethers.
    pub fn is_on(&self) -> bool {
        self.gain > 0.0 && self.max_shift > 0.0
    }

    /// Per tether (l12, l23, l13), how much shorter than l_d its reference is to be made
    /// (negative: longer) to carry `u` [m/s^2], PD's command for axis `axis` (0: x, 1: y) of
    /// satellite `sat` (0-based), with the formation at `positions` (x1, y1, .. y3 [m]), the
    /// reference length `l` [m] and the nominal EA / m [N/kg]. Zero on the other tether, and
    /// everywhere when the two tethers are (nearly) in line.
    pub fn shortening(
        &self,
        positions: &[f64],
        sat: usize,
        axis: usize,
        u: Real,
        l: Real,
        ea_over_m: Real,
    ) -> [Fast; 3] {
        let mut out = [0.0; 3];
        if !self.is_on() || sat > 2 || axis > 1 || positions.len() < 6 || ea_over_m <= 0.0 {
            return out;
        }
        let attached = |j: usize| TETHER_ENDS[j].0 == sat || TETHER_ENDS[j].1 == sat;
        let (Some(ja), Some(jb)) = (
            (0..3).find(|&j| attached(j)),
            (0..3).rev().find(|&j| attached(j)),
        ) else {
            return out;
        };
        let unit = |j: usize| {
            let (a, b) = TETHER_ENDS[j];
            let other = if a == sat { b } else { a };
            let dx = positions[2 * other] - positions[2 * sat];
            let dy = positions[2 * other + 1] - positions[2 * sat + 1];
            let n = libm::sqrt(dx * dx + dy * dy).max(1e-6);
            [dx / n, dy / n]
        };
        let (ea, eb) = (unit(ja), unit(jb));
        let w = [ea[0] - eb[0], ea[1] - eb[1]];
        let ww = w[0] * w[0] + w[1] * w[1];
        if ww < 1e-6 {
            return out;
        }
        // The tension difference per mass whose pull along `w` comes nearest to `u` on the
        // axis (least squares), a share `gain` of it.
        let dt_over_m = u * self.gain * w[axis] / ww;
        let s = (dt_over_m * l / ea_over_m).clamp(-self.max_shift, self.max_shift);
        out[ja] = s as Fast;
        out[jb] = -s as Fast;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The reference triangle of side `l` at spin angle 0: satellite 1 on the +x axis.
    fn triangle(l: f64) -> [f64; 6] {
        let r = l / 3f64.sqrt();
        let mut p = [0.0; 6];
        for i in 0..3 {
            let th = 2.0 * core::f64::consts::PI * i as f64 / 3.0;
            p[2 * i] = r * th.cos();
            p[2 * i + 1] = r * th.sin();
        }
        p
    }

    /// The pull of tension changes `dt` [N] (l12, l23, l13) on satellite `sat`, per mass.
    fn pull(p: &[f64; 6], sat: usize, dt: [f64; 3], m: f64) -> [f64; 2] {
        let mut f = [0.0; 2];
        for (j, &(a, b)) in TETHER_ENDS.iter().enumerate() {
            let other = if a == sat {
                b
            } else if b == sat {
                a
            } else {
                continue;
            };
            let (dx, dy) = (p[2 * other] - p[2 * sat], p[2 * other + 1] - p[2 * sat + 1]);
            let n = (dx * dx + dy * dy).sqrt();
            f[0] += dt[j] / m * dx / n;
            f[1] += dt[j] / m * dy / n;
        }
        f
    }

    #[test]
    fn a_lost_tangential_axis_is_carried_by_a_tension_difference_across_it() {
        let (l, ea, m) = (50.0, 300.0, 50.0);
        let p = triangle(l);
        let r = Reallocation {
            gain: 1.0,
            max_shift: 10.0,
        };
        // Satellite 1 sits on +x: its y axis is the tangent, which its tethers l12 and l13
        // reach only through a difference of tension.
        let s = r.shortening(&p, 0, 1, 0.01, l, ea / m);
        assert_eq!(s[1], 0.0, "the tether between the other two is left alone");
        assert!(
            (s[0] + s[2]).abs() < 1e-12,
            "one tighter by what the other loosens: {s:?}"
        );
        let dt = s.map(|x| ea * x / l);
        let a = pull(&p, 0, dt, m);
        assert!(
            (a[1] - 0.01).abs() < 1e-9,
            "the whole command along the tangent: {a:?}"
        );
        assert!(a[0].abs() < 1e-9, "nothing along the radius: {a:?}");
    }

    #[test]
    fn the_share_and_the_bound_hold_and_off_asks_nothing() {
        let (l, ea_m) = (50.0, 6.0);
        let p = triangle(l);
        let full = Reallocation {
            gain: 1.0,
            max_shift: 10.0,
        };
        let fifth = Reallocation {
            gain: 0.2,
            max_shift: 10.0,
        };
        let a = full.shortening(&p, 2, 0, 0.02, l, ea_m);
        let b = fifth.shortening(&p, 2, 0, 0.02, l, ea_m);
        for j in 0..3 {
            assert!((b[j] - 0.2 * a[j]).abs() < 1e-12, "{a:?} {b:?}");
        }
        let bounded = Reallocation::DEFAULT.shortening(&p, 2, 0, 5.0, l, ea_m);
        assert_eq!(
            bounded.iter().map(|x| x.abs()).fold(0.0, Fast::max),
            Reallocation::DEFAULT.max_shift as Fast
        );
        assert_eq!(
            Reallocation::OFF.shortening(&p, 2, 0, 5.0, l, ea_m),
            [0.0; 3]
        );
        // Tethers in line (all three satellites on one point): nothing to act across.
        assert_eq!(full.shortening(&[0.0; 6], 0, 1, 1.0, l, ea_m), [0.0; 3]);
    }
}
