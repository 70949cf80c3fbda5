//! Classical RK4 with the command held over the period (zero-order hold).
use msgs::STATE_DIM;

use crate::plant::dynamics::{Input, Plant};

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
    let h = dt / substeps as f64;
    let mut y = *y;
    for s in 0..substeps {
        let ts = t + h * s as f64;
        y = rk4(plant, ts, h, &y, input);
    }
    y
}

#[inline]
fn rk4(plant: &Plant, t: f64, h: f64, y: &[f64; STATE_DIM], input: &Input) -> [f64; STATE_DIM] {
    let k1 = plant.derivative(t, y, input);
    let k2 = plant.derivative(t + 0.5 * h, &axpy(y, 0.5 * h, &k1), input);
    let k3 = plant.derivative(t + 0.5 * h, &axpy(y, 0.5 * h, &k2), input);
    let k4 = plant.derivative(t + h, &axpy(y, h, &k3), input);
    let mut out = [0.0; STATE_DIM];
    for i in 0..STATE_DIM {
        out[i] = y[i] + h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    out
}

#[inline]
fn axpy(y: &[f64; STATE_DIM], a: f64, k: &[f64; STATE_DIM]) -> [f64; STATE_DIM] {
    let mut out = [0.0; STATE_DIM];
    for i in 0..STATE_DIM {
        out[i] = y[i] + a * k[i];
    }
    out
}
