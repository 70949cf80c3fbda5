//! Classical RK4 with the command held over the period (zero-order hold), written once over
//! [`Real`]: [`rk4_step`] for one plant, and the lanes' chunks ([`crate::lanes`]) call
//! [`rk4`] with four lanes at once.
use msgs::STATE_DIM;

use crate::dynamics::{derivative, Coeffs, Input, Plant};
use crate::real::Real;

/// Advances `y` from `t` by `dt` with `substeps` equal RK4 steps under the held `input`.
/// The disturbances are evaluated at every stage time.
pub fn rk4_step(
    plant: &Plant,
    t: f64,
    dt: f64,
    substeps: u32,
    y: &[f64; STATE_DIM],
    input: &Input,
) -> [f64; STATE_DIM] {
    let c = plant.coeffs();
    let h = dt / substeps as f64;
    let mut y = *y;
    for s in 0..substeps {
        let ts = t + h * s as f64;
        y = rk4(&c, ts, h, &y, &input.nu, &input.u, |t| {
            plant.satellite_disturbance(t)
        });
    }
    y
}

/// One RK4 step of length `h` from `t`, the inputs held; `disturbance(t)` gives the
/// satellites' disturbance at a stage time (evaluated at `t`, `t + h/2` and `t + h`).
#[inline(always)]
pub fn rk4<T: Real>(
    c: &Coeffs<T>,
    t: T,
    h: T,
    y: &[T; STATE_DIM],
    nu: &[T; 3],
    u: &[T; 6],
    disturbance: impl Fn(T) -> [T; 2],
) -> [T; STATE_DIM] {
    let half_h = T::splat(0.5) * h;
    let d_mid = disturbance(t + half_h);
    let k1 = derivative(c, y, nu, u, disturbance(t));
    let k2 = derivative(c, &axpy(y, half_h, &k1), nu, u, d_mid);
    let k3 = derivative(c, &axpy(y, half_h, &k2), nu, u, d_mid);
    let k4 = derivative(c, &axpy(y, h, &k3), nu, u, disturbance(t + h));
    let (two, h6) = (T::splat(2.0), h / T::splat(6.0));
    let mut out = *y;
    for i in 0..STATE_DIM {
        out[i] = y[i] + h6 * (k1[i] + two * k2[i] + two * k3[i] + k4[i]);
    }
    out
}

#[inline(always)]
fn axpy<T: Real>(y: &[T; STATE_DIM], a: T, k: &[T; STATE_DIM]) -> [T; STATE_DIM] {
    let mut out = *y;
    for i in 0..STATE_DIM {
        out[i] = y[i] + a * k[i];
    }
    out
}
