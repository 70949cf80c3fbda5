//! The batched forward of many observations at once (host only, feature `alloc`).
use super::kernels::{activate, affine_output_major, madd, TILE};
use super::{Mlp, MAX_WIDTH};

/// Lanes of one register tile of the batched forward ([`Mlp::forward_tanh_lanes`]).
const LANE_TILE: usize = 4;
/// Outputs of one register tile of the batched forward: two 256-bit registers per lane.
const OUT_TILE: usize = 16;

/// The activations of a batched forward, kept between calls so that a step allocates nothing
/// once the lane count is reached.
#[derive(Debug, Default, Clone)]
pub struct LaneScratch {
    a: alloc::vec::Vec<f32>,
    b: alloc::vec::Vec<f32>,
}

impl<const IN: usize, const OUT: usize, const P: usize> Mlp<IN, OUT, P> {
    /// [`Mlp::forward_tanh`] of many observations at once (host only): `out[l]` is the tanh
    /// output for `obs[l]`.
    ///
    /// The wide layers run as a small matrix product: a tile of [`OUT_TILE`] outputs times
    /// [`LANE_TILE`] lanes stays in registers while each weight row is loaded once for all the
    /// tile's lanes. Every output sums the same terms in the same order, with the same
    /// multiply-add, as the single forward; the single forward skips zero inputs (ReLU's),
    /// this one adds every input (a test per input and lane costs more than the multiply-adds
    /// it saves in a register tile), and `a + w * 0` is `a` except that an exact zero may
    /// change sign.
    /// So every output equals the single forward's in value, bit for bit unless it is an exact
    /// zero (whose sign [`Mlp::forward`]'s `(y + 1) / 2` and every use of it remove). The narrow
    /// layers (the output) run lane by lane through the same kernel as the single forward.
    pub fn forward_tanh_lanes(
        &self,
        obs: &[[f32; IN]],
        out: &mut [[f32; OUT]],
        scratch: &mut LaneScratch,
    ) {
        assert_eq!(obs.len(), out.len(), "one output per observation");
        let lanes = obs.len();
        if self.n_layers == 0 {
            out.iter_mut().for_each(|o| *o = [0.0; OUT]);
            return;
        }
        let need = lanes * MAX_WIDTH;
        scratch.a.resize(need.max(scratch.a.len()), 0.0);
        scratch.b.resize(need.max(scratch.b.len()), 0.0);
        let (mut a, mut b) = (&mut scratch.a[..need], &mut scratch.b[..need]);
        for (l, o) in obs.iter().enumerate() {
            a[l * MAX_WIDTH..l * MAX_WIDTH + IN].copy_from_slice(o);
        }
        let params: &[f32; P] = &self.params;
        for l in &self.layers[..self.n_layers] {
            let w = &params[l.offset..l.offset + l.inputs * l.outputs];
            let bias =
                &params[l.offset + l.inputs * l.outputs..l.offset + (l.inputs + 1) * l.outputs];
            if l.transposed {
                affine_input_major_lanes(w, bias, l.inputs, l.outputs, a, b, lanes);
            } else {
                for k in 0..lanes {
                    let x = &a[k * MAX_WIDTH..k * MAX_WIDTH + l.inputs];
                    let y = &mut b[k * MAX_WIDTH..k * MAX_WIDTH + l.outputs];
                    affine_output_major(w, bias, x, y);
                }
            }
            for k in 0..lanes {
                activate(
                    l.activation,
                    &mut b[k * MAX_WIDTH..k * MAX_WIDTH + l.outputs],
                );
            }
            core::mem::swap(&mut a, &mut b);
        }
        for (k, o) in out.iter_mut().enumerate() {
            o.copy_from_slice(&a[k * MAX_WIDTH..k * MAX_WIDTH + OUT]);
        }
    }
}

/// `y_l = W x_l + b` for every lane `l` (activations `[lane][MAX_WIDTH]`), `W` stored in panels
/// ([`panel_index`]): within a panel, the weights of one input for consecutive outputs are
/// contiguous, so a tile reads one row slice per input and uses it for all its lanes.
fn affine_input_major_lanes(
    w: &[f32],
    bias: &[f32],
    inputs: usize,
    outputs: usize,
    x: &[f32],
    y: &mut [f32],
    lanes: usize,
) {
    let mut p = 0;
    while p < outputs {
        let width = TILE.min(outputs - p);
        let panel = &w[p * inputs..(p + width) * inputs];
        let mut o0 = 0;
        while o0 < width {
            let ow = OUT_TILE.min(width - o0);
            let mut l0 = 0;
            while l0 < lanes {
                let lw = LANE_TILE.min(lanes - l0);
                if ow == OUT_TILE && lw == LANE_TILE {
                    let mut acc = [[0.0f32; OUT_TILE]; LANE_TILE];
                    for row in acc.iter_mut() {
                        row.copy_from_slice(&bias[p + o0..p + o0 + OUT_TILE]);
                    }
                    let rows: [&[f32]; LANE_TILE] = core::array::from_fn(|k| {
                        let at = (l0 + k) * MAX_WIDTH;
                        &x[at..at + inputs]
                    });
                    for (i, w_in) in panel.chunks_exact(width).take(inputs).enumerate() {
                        let Some(wr) = w_in[o0..].first_chunk::<OUT_TILE>() else {
                            continue;
                        };
                        for (row, xr) in acc.iter_mut().zip(&rows) {
                            let xv = xr[i];
                            for (a, &wv) in row.iter_mut().zip(wr) {
                                *a = madd(*a, wv, xv);
                            }
                        }
                    }
                    for (k, row) in acc.iter().enumerate() {
                        let at = (l0 + k) * MAX_WIDTH + p + o0;
                        y[at..at + OUT_TILE].copy_from_slice(row);
                    }
                } else {
                    for k in l0..l0 + lw {
                        let at = k * MAX_WIDTH + p + o0;
                        let yo = &mut y[at..at + ow];
                        yo.copy_from_slice(&bias[p + o0..p + o0 + ow]);
                        for i in 0..inputs {
                            let xv = x[k * MAX_WIDTH + i];
                            let wr = &panel[i * width + o0..i * width + o0 + ow];
                            for (a, &wv) in yo.iter_mut().zip(wr) {
                                *a = madd(*a, wv, xv);
                            }
                        }
                    }
                }
                l0 += lw;
            }
            o0 += ow;
        }
        p += width;
    }
}
