//! The LQR law, flight side: a gain table over the tether length, its lookup, and the law
//! `u = -K(l) (x - x_ref)` on the state's deviation from the reference (docs/model.md, "The
//! LQR arm: linearisation and gains"). No heap: the table is a fixed array.
//!
//! The gains are designed on the host (`plant_sim::design::lqr`), on the model linearised about
//! the reference and expressed in the axes of the reference triangle: each satellite's
//! position and velocity deviation rotated by `-theta`, with `theta = omega0 t` the angle of
//! satellite 1 on the reference. In those axes the linearised model depends on the tether
//! length alone, so the table is indexed by length. The law rotates the deviation into the
//! triangle's axes, applies the interpolated gain, and rotates the thrust back into the orbit
//! frame.
//!
//! The state vector the gains multiply is the plant's order (msgs::layout): positions x1 .. y3,
//! velocities, natural lengths l12, l23, l13, reel speeds, each as the deviation from the
//! reference, positions and velocities in the triangle's axes. The inputs are the six thrusts
//! [m/s^2] (rows 0..6, in the triangle's axes) and the three reel voltages [V] (rows 6..9).
use super::math::{Fast, Real, SQRT_3};
use super::reference::{Deviation, Reference};

/// States the gains multiply.
pub const LQR_STATES: usize = 18;
/// Inputs the gains produce: six thrusts, then three reel voltages.
pub const LQR_INPUTS: usize = 9;
/// Row of the first reel voltage in a gain matrix.
pub const VOLTAGE_ROW: usize = 6;

/// Grid points of the deployment's table (1 m to 101 m, geometric: docs/model.md, "The LQR
/// arm: linearisation and gains", says why this many).
pub const DEPLOYMENT_TABLE_POINTS: usize = 25;

/// One gain matrix K (inputs by states).
pub type GainMatrix = [[Fast; LQR_STATES]; LQR_INPUTS];

/// Why a gain table was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ScheduleError {
    /// The table has no grid point.
    Empty,
    /// Grid length `index` is not finite and positive.
    BadLength { index: usize, value: Real },
    /// Grid length `index` does not exceed the one before it.
    NotIncreasing { index: usize, value: Real },
    /// A gain of grid point `index` is not finite.
    NonFiniteGain { index: usize },
}

impl core::fmt::Display for ScheduleError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ScheduleError::Empty => {
                write!(f, "the LQR gain table has no grid point; give at least one")
            }
            ScheduleError::BadLength { index, value } => write!(
                f,
                "LQR grid length {index} is {value} m; each must be finite and positive"
            ),
            ScheduleError::NotIncreasing { index, value } => write!(
                f,
                "LQR grid length {index} is {value} m, not above the one before it; the grid \
                 must increase strictly"
            ),
            ScheduleError::NonFiniteGain { index } => write!(
                f,
                "the LQR gain matrix at grid point {index} holds a NaN or an infinity; the \
                 design did not converge there"
            ),
        }
    }
}

impl core::error::Error for ScheduleError {}

/// The command of the LQR law: reel voltages [V] and thrusts in the orbit frame [m/s^2].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LqrCommand {
    pub nu: [Real; 3],
    pub u: [Real; 6],
}

/// The LQR gains over `N` tether lengths, linearly interpolated between them.
#[derive(Debug, Clone, PartialEq)]
pub struct LqrSchedule<const N: usize> {
    lengths: [Real; N],
    gains: [GainMatrix; N],
}

impl<const N: usize> LqrSchedule<N> {
    /// A table of the gains `gains[i]` designed at tether length `lengths[i]` [m], the lengths
    /// strictly increasing.
    pub fn new(lengths: [Real; N], gains: [GainMatrix; N]) -> Result<Self, ScheduleError> {
        if N == 0 {
            return Err(ScheduleError::Empty);
        }
        for (index, &value) in lengths.iter().enumerate() {
            if !(value.is_finite() && value > 0.0) {
                return Err(ScheduleError::BadLength { index, value });
            }
            if index > 0 && value <= lengths[index - 1] {
                return Err(ScheduleError::NotIncreasing { index, value });
            }
        }
        for (index, k) in gains.iter().enumerate() {
            if k.iter().flatten().any(|g| !g.is_finite()) {
                return Err(ScheduleError::NonFiniteGain { index });
            }
        }
        Ok(LqrSchedule { lengths, gains })
    }

    /// The grid lengths [m].
    pub fn lengths(&self) -> &[Real; N] {
        &self.lengths
    }

    /// The gains at grid point `i`, as designed.
    pub fn gains(&self, i: usize) -> &GainMatrix {
        &self.gains[i]
    }

    /// The grid interval for `length` and the weight of its upper end: `(i, w)` with the gain
    /// `K_i + w (K_{i+1} - K_i)`, `w` in [0, 1). At a grid length `w` is 0 (that point's
    /// gains exactly); below the first and above the last grid length the end's gains (no
    /// extrapolation). A NaN length takes the first point's.
    pub fn interval(&self, length: Real) -> (usize, Fast) {
        let l = &self.lengths;
        if length.is_nan() || length <= l[0] {
            return (0, 0.0);
        }
        if length >= l[N - 1] {
            return (N - 1, 0.0);
        }
        // The last grid length at or below `length` (l[0] < length < l[N-1], so 0 <= i < N-1).
        let i = l.partition_point(|&g| g <= length) - 1;
        let w = (length - l[i]) / (l[i + 1] - l[i]);
        (i, w as Fast)
    }

    /// Gain (`row`, `col`) interpolated at `(i, w)` of [`LqrSchedule::interval`].
    #[inline]
    fn gain(&self, i: usize, w: Fast, row: usize, col: usize) -> Fast {
        let k = self.gains[i][row][col];
        if w == 0.0 {
            k
        } else {
            k + w * (self.gains[i + 1][row][col] - k)
        }
    }

    /// The gain matrix at tether length `length` [m] (see [`LqrSchedule::interval`]).
    pub fn gains_at(&self, length: Real) -> GainMatrix {
        let (i, w) = self.interval(length);
        core::array::from_fn(|r| core::array::from_fn(|c| self.gain(i, w, r, c)))
    }

    /// The law `u = -K(length) (x - x_ref)` for the deviation `d` from `reference` (whose
    /// satellite-1 position gives the triangle's angle), scheduled on `length` [m] (the mean
    /// of the three natural lengths of the state the law flies: [`scheduling_length`]).
    pub fn command(&self, d: &Deviation, reference: &Reference, length: Real) -> LqrCommand {
        let (c, s) = triangle_axes(reference);
        let x = to_triangle_axes(d, c, s);
        let (i, w) = self.interval(length);
        let mut out = [0.0 as Fast; LQR_INPUTS];
        for (row, o) in out.iter_mut().enumerate() {
            let mut acc = 0.0 as Fast;
            for (col, xc) in x.iter().enumerate() {
                acc += self.gain(i, w, row, col) * xc;
            }
            *o = -acc;
        }
        let mut cmd = LqrCommand::default();
        for sat in 0..3 {
            let (ux, uy) = (out[2 * sat], out[2 * sat + 1]);
            cmd.u[2 * sat] = (c * ux - s * uy) as Real;
            cmd.u[2 * sat + 1] = (s * ux + c * uy) as Real;
        }
        for j in 0..3 {
            cmd.nu[j] = out[VOLTAGE_ROW + j] as Real;
        }
        cmd
    }
}

/// The length the law is scheduled on: the mean of the three natural tether lengths of
/// `state` [m].
pub fn scheduling_length(state: &msgs::State) -> Real {
    (state.tether_length(0) + state.tether_length(1) + state.tether_length(2)) / 3.0
}

/// `(cos theta, sin theta)` of the reference triangle's angle (satellite 1's direction from
/// the centroid), from its position `(l / sqrt 3) [cos theta, sin theta]`.
pub fn triangle_axes(reference: &Reference) -> (Fast, Fast) {
    let k = SQRT_3 / reference.l;
    ((reference.r[0] * k) as Fast, (reference.r[1] * k) as Fast)
}

/// The deviation as the gains' state vector: each satellite's position and velocity deviation
/// rotated by `-theta` (`c`, `s` its cosine and sine), then the lengths and reel speeds.
pub fn to_triangle_axes(d: &Deviation, c: Fast, s: Fast) -> [Fast; LQR_STATES] {
    let mut x = [0.0 as Fast; LQR_STATES];
    for sat in 0..3 {
        let (px, py) = (d.position[2 * sat], d.position[2 * sat + 1]);
        let (vx, vy) = (d.velocity[2 * sat], d.velocity[2 * sat + 1]);
        x[2 * sat] = c * px + s * py;
        x[2 * sat + 1] = -s * px + c * py;
        x[6 + 2 * sat] = c * vx + s * vy;
        x[6 + 2 * sat + 1] = -s * vx + c * vy;
    }
    x[12..15].copy_from_slice(&d.length);
    x[15..18].copy_from_slice(&d.reel_speed);
    x
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::ReferenceParams;

    fn table() -> LqrSchedule<3> {
        let mut g = [[[0.0 as Fast; LQR_STATES]; LQR_INPUTS]; 3];
        for (p, k) in g.iter_mut().enumerate() {
            for (r, row) in k.iter_mut().enumerate() {
                for (c, v) in row.iter_mut().enumerate() {
                    *v = (p + 1) as Fast * (r as Fast + 0.1 * c as Fast);
                }
            }
        }
        LqrSchedule::new([1.0, 2.0, 4.0], g).unwrap()
    }

    #[test]
    fn a_bad_grid_is_refused_with_its_index() {
        let g = [[[0.0 as Fast; LQR_STATES]; LQR_INPUTS]; 2];
        assert_eq!(
            LqrSchedule::new([2.0, 2.0], g),
            Err(ScheduleError::NotIncreasing {
                index: 1,
                value: 2.0
            })
        );
        assert_eq!(
            LqrSchedule::new([0.0, 2.0], g),
            Err(ScheduleError::BadLength {
                index: 0,
                value: 0.0
            })
        );
        let mut bad = g;
        bad[1][3][4] = Fast::NAN;
        assert_eq!(
            LqrSchedule::new([1.0, 2.0], bad),
            Err(ScheduleError::NonFiniteGain { index: 1 })
        );
        assert_eq!(LqrSchedule::<0>::new([], []), Err(ScheduleError::Empty));
    }

    #[test]
    fn the_lookup_is_exact_at_grid_points_linear_between_and_held_outside() {
        let t = table();
        for i in 0..3 {
            assert_eq!(t.gains_at(t.lengths()[i]), *t.gains(i));
        }
        assert_eq!(t.gains_at(0.5), *t.gains(0));
        assert_eq!(t.gains_at(9.0), *t.gains(2));
        assert_eq!(t.gains_at(Real::NAN), *t.gains(0));
        // A quarter of the way from 2 m to 4 m.
        let k = t.gains_at(2.5);
        let want = t.gains(1)[5][7] + 0.25 * (t.gains(2)[5][7] - t.gains(1)[5][7]);
        assert_eq!(k[5][7], want);
    }

    #[test]
    fn the_law_rotates_into_the_triangle_and_back() {
        // A gain that only couples satellite 1's x deviation (triangle axes) into its x thrust:
        // the orbit-frame thrust must be -k times the deviation's projection on the triangle's
        // x axis, along that axis.
        let mut g = [[[0.0 as Fast; LQR_STATES]; LQR_INPUTS]; 1];
        g[0][0][0] = 2.0;
        g[0][VOLTAGE_ROW + 1][13] = 3.0;
        let t = LqrSchedule::new([10.0], g).unwrap();
        let p = ReferenceParams::default();
        let r = Reference::at(200.0, &p); // theta = 0.6 rad
        let mut d = Deviation {
            length: [0.0; 3],
            reel_speed: [0.0; 3],
            position: [0.0; 6],
            velocity: [0.0; 6],
        };
        d.position[0] = 0.1;
        d.position[1] = -0.2;
        d.length[1] = 0.5;
        let th = 0.6 as Real;
        let (s, c) = (libm::sin(th), libm::cos(th));
        let along = c * 0.1 + s * -0.2;
        let cmd = t.command(&d, &r, 10.0);
        assert!((cmd.u[0] - (-2.0 * along * c)).abs() < 1e-12);
        assert!((cmd.u[1] - (-2.0 * along * s)).abs() < 1e-12);
        assert_eq!(&cmd.u[2..], &[0.0; 4]);
        assert_eq!(cmd.nu, [0.0, -1.5, 0.0]);
    }
}
