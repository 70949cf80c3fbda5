//! The detector's residuals and its constants in [`Fast`]: each satellite axis's nominal acceleration and the thrust, reel and
//! length-rate residuals of one period, with the median across satellites or tethers that takes
//! the common part out.
use msgs::{layout, TETHER_ENDS};

use super::{FaultDetector, CHANNELS};
use crate::math::{Fast, Real};

impl FaultDetector {
    /// The nominal acceleration of each satellite axis at state `y` without thrust, and the
    /// tensions' part of it. A tether's span and its stretch past its length are f64 (two
    /// numbers of up to 100 m whose difference is millimetres), the rest [`Fast`].
    pub(super) fn satellite_accel(&self, y: &[Real; msgs::STATE_DIM]) -> Accel {
        let n = self.k.orbital_rate;
        let mut a: [Fast; 6] = [0.0; 6];
        let mut t: [Fast; 6] = [0.0; 6];
        let v: [Fast; 6] = core::array::from_fn(|k| y[layout::VELOCITY + k] as Fast);
        for i in 0..3 {
            let (vx, vy) = (v[2 * i], v[2 * i + 1]);
            a[2 * i] = 2.0 * n * vy;
            a[2 * i + 1] = -2.0 * n * vx + 3.0 * n * n * y[2 * i + 1] as Fast;
        }
        for (j, &(p, q)) in TETHER_ENDS.iter().enumerate() {
            let dx = y[2 * q] - y[2 * p];
            let dy = y[2 * q + 1] - y[2 * p + 1];
            let l = y[layout::LENGTH + j];
            if let Some((stretch, dist)) = taut(dx, dy, l) {
                let k = self.k.ea_over_m * stretch / (l as Fast * dist);
                let (dx, dy) = (dx as Fast, dy as Fast);
                t[2 * p] += k * dx;
                t[2 * p + 1] += k * dy;
                t[2 * q] -= k * dx;
                t[2 * q + 1] -= k * dy;
            }
        }
        for (a, t) in a.iter_mut().zip(t) {
            *a += t;
        }
        Accel { a, t, v }
    }

    /// The thrust residuals of the period from `last` to `now` (the flown states) into `r`,
    /// the largest tension acceleration over both ends, and the nominal accelerations of `now`
    /// (kept for the next period, whose `last` it is).
    pub(super) fn thrust_residuals(
        &self,
        last: &[Real; msgs::STATE_DIM],
        now: &[Real; msgs::STATE_DIM],
        r: &mut [Fast; CHANNELS],
    ) -> (Fast, Accel) {
        let before = match self.accel {
            Some(at) => at,
            None => self.satellite_accel(last),
        };
        let after = self.satellite_accel(now);
        let (a0, t0, a1, t1) = (&before.a, &before.t, &after.a, &after.t);
        let mut tension: Fast = 0.0;
        for k in 0..6 {
            tension = tension.max(t0[k].abs()).max(t1[k].abs());
        }
        let dt = self.k.dt;
        let mut e: [Fast; 6] = [0.0; 6];
        for k in 0..6 {
            // On the target two f32 velocities (of at most metres per second: f32 rounds them
            // to 5e-7 m/s, 5e-5 m/s^2 after the division, 0.2 % of the 0.03 m/s^2 threshold)
            // cost less than an f64 difference and its conversion; each is converted once.
            #[cfg(not(feature = "f32-fpu"))]
            let dv = (now[layout::VELOCITY + k] - last[layout::VELOCITY + k]) as Fast;
            #[cfg(feature = "f32-fpu")]
            let dv = after.v[k] - before.v[k];
            let measured = dv / dt;
            e[k] = measured - (0.5 * (a0[k] + a1[k]) + self.input_u[k]);
        }
        for axis in 0..2 {
            let m = median3(e[axis], e[2 + axis], e[4 + axis]);
            for i in 0..3 {
                r[2 * i + axis] = e[2 * i + axis] - m;
            }
        }
        (tension, after)
    }

    /// The reel residuals into `r`: each measured reel speed against its prediction (f64: two
    /// speeds of about 1 m/s a few um/s apart), as an acceleration.
    pub(super) fn reel_residuals(
        &self,
        last: &[Real; msgs::STATE_DIM],
        now: &[Real; msgs::STATE_DIM],
        r: &mut [Fast; CHANNELS],
    ) {
        let phi1 = self.k.phi1;
        let mut e: [Fast; 3] = [0.0; 3];
        #[cfg(feature = "f32-fpu")]
        let (keep, gain) = (self.k.keep, self.k.gain);
        for (j, e) in e.iter_mut().enumerate() {
            let (ld0, ld1) = (last[layout::REEL_SPEED + j], now[layout::REEL_SPEED + j]);
            #[cfg(not(feature = "f32-fpu"))]
            let miss = ld1 - (self.decay * ld0 + self.phi1_gain * self.input_nu[j] as Real);
            // On the target the speed's change over the period is the one f64 difference:
            // ld1 - decay ld0 = (ld1 - ld0) + (1 - decay) ld0, and (1 - decay) ld0 and the
            // voltage's share (both about 0.1 m/s) are f32 within 1e-8 m/s, 0.2 % of the
            // threshold's 5 um/s.
            #[cfg(feature = "f32-fpu")]
            let miss = (ld1 - ld0) as Fast + keep * ld0 as Fast - gain * self.input_nu[j];
            *e = miss as Fast / phi1;
        }
        let m = median3(e[0], e[1], e[2]);
        for j in 0..3 {
            r[6 + j] = e[j] - m;
        }
    }

    /// The length-rate residuals into `r` (the length's change f64: two lengths of up to
    /// 100 m a centimetre apart).
    pub(super) fn length_rate_residuals(
        &self,
        last: &[Real; msgs::STATE_DIM],
        now: &[Real; msgs::STATE_DIM],
        sums: &[Fast; 3],
        r: &mut [Fast; CHANNELS],
    ) {
        let dt = self.k.dt;
        for j in 0..3 {
            let l = layout::LENGTH + j;
            r[9 + j] = (now[l] - last[l]) as Fast / dt - 0.5 * sums[j];
        }
    }
}

/// The detector's constants in [`Fast`], converted once (an f64 to f32 conversion is a
/// software routine on the target).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Constants {
    pub(super) dt: Fast,
    /// The low-pass's weight per step, dt / time_constant (at most 1).
    pub(super) alpha: Fast,
    pub(super) orbital_rate: Fast,
    pub(super) ea_over_m: Fast,
    pub(super) max_thrust: Fast,
    pub(super) max_voltage: Fast,
    pub(super) thrust_threshold: Fast,
    pub(super) tension_uncertainty: Fast,
    pub(super) reel_threshold: Fast,
    pub(super) length_rate_threshold: Fast,
    pub(super) phi1: Fast,
    /// The reel speed below which a tripped reel is jammed.
    pub(super) jam_speed: Fast,
    /// 1 - decay and phi1 times the voltage gain, the target's reel prediction.
    #[cfg(feature = "f32-fpu")]
    pub(super) keep: Fast,
    #[cfg(feature = "f32-fpu")]
    pub(super) gain: Fast,
}

/// A flown state's nominal acceleration without thrust per satellite axis (`a`), the tensions'
/// part of it (`t`) and its velocities (`v`), all [`Fast`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Accel {
    a: [Fast; 6],
    t: [Fast; 6],
    v: [Fast; 6],
}

/// A tether's stretch past its length `l` [m] and its span [m], from the span's components
/// `dx`, `dy`, when it is taut (`None`: slack). The stretch is millimetres of up to 100 m, so
/// the difference is f64: on the host the span's root, then `span - l`; on the target (where
/// an f64 root is a long software routine) `(span^2 - l^2) / (span + l)`, the f64 difference
/// of the squares over an f32 sum, within f32 rounding of the same stretch.
#[cfg(not(feature = "f32-fpu"))]
fn taut(dx: Real, dy: Real, l: Real) -> Option<(Fast, Fast)> {
    let dist = libm::sqrt(dx * dx + dy * dy);
    (dist > l && dist > 0.0).then_some(((dist - l) as Fast, dist as Fast))
}

/// See the host's definition.
#[cfg(feature = "f32-fpu")]
fn taut(dx: Real, dy: Real, l: Real) -> Option<(Fast, Fast)> {
    let s2 = dx * dx + dy * dy;
    // Its sign is exact: positive when s2 > l^2 (>= 0), so when dist > l and dist > 0.
    let excess = (s2 - l * l) as f32;
    if !(excess > 0.0) {
        return None;
    }
    // The span from the components in f32 (the caller converts them too, once): within f32
    // rounding of the root of s2, without its conversion.
    let (fx, fy) = (dx as f32, dy as f32);
    let dist = libm::sqrtf(fx * fx + fy * fy);
    Some((excess / (dist + l as f32), dist))
}

/// The median of three values.
fn median3(a: Fast, b: Fast, c: Fast) -> Fast {
    a.max(b).min(a.min(b).max(c))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_median_of_three_is_the_middle_one() {
        assert_eq!(median3(1.0, 2.0, 3.0), 2.0);
        assert_eq!(median3(3.0, 1.0, 2.0), 2.0);
        assert_eq!(median3(2.0, 3.0, 1.0), 2.0);
        assert_eq!(median3(5.0, 5.0, -1.0), 5.0);
    }
}
