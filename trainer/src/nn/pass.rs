//! The forward and backward passes of one network over plain slices: the products through
//! [`crate::gemm`], the rows split in two and each layer's weight and input gradients side by
//! side when [`crate::par`] has a second thread, each value's arithmetic the same under any
//! split.
use std::cell::RefCell;

use super::Arch;
use crate::gemm::{gemm, View};
use crate::par;

/// Splits `v` into the lengths `lens` (which add up to at most `v.len()`).
fn split_mut<'a>(mut v: &'a mut [f32], lens: &[usize]) -> Vec<&'a mut [f32]> {
    let mut out = Vec::with_capacity(lens.len());
    for &n in lens {
        let (a, b) = v.split_at_mut(n);
        out.push(a);
        v = b;
    }
    out
}

/// Buffers for the forward pass of `rows` rows: one per hidden layer and the output, each row
/// holding the layer's biases (where each value's chain starts).
pub(super) fn biased_buffers(arch: &Arch, p: &[f32], rows: usize) -> (Vec<Vec<f32>>, Vec<f32>) {
    let fill = |l: usize| {
        let b = &p[arch.b(l)];
        let mut v = Vec::with_capacity(rows * b.len());
        for _ in 0..rows {
            v.extend_from_slice(b);
        }
        v
    };
    let last = arch.layers() - 1;
    ((0..last).map(fill).collect(), fill(last))
}

/// The forward pass of `rows` rows of `x` [rows, in]: the hidden layers' activations (after
/// the ReLU) into `hidden[l]` [rows, sizes[l + 1]], the output into `out` [rows, out], each
/// given holding its layer's biases ([`biased_buffers`]).
pub(super) fn forward_rows(
    arch: &Arch,
    p: &[f32],
    x: &[f32],
    rows: usize,
    hidden: &mut [&mut [f32]],
    out: &mut [f32],
) {
    let last = arch.layers() - 1;
    for l in 0..=last {
        let (inp, o) = (arch.sizes[l], arch.sizes[l + 1]);
        let (before, after) = hidden.split_at_mut(l);
        let input: &[f32] = if l == 0 { x } else { &*before[l - 1] };
        let y: &mut [f32] = if l == last { &mut *out } else { &mut *after[0] };
        // y = b + x W^T, each value one chain from its bias.
        gemm(
            y,
            o,
            View::rows(input, rows, inp),
            View::transposed(&p[arch.w(l)], o, inp),
            true,
        );
        if l < last {
            y.iter_mut().for_each(|v| *v = v.max(0.0));
        }
    }
}

/// The forward pass of one network over all rows, split into two row blocks when a second
/// thread is there to take one. Returns (hidden activations, output).
pub(super) fn forward_net(
    arch: &Arch,
    p: &[f32],
    x: &[f32],
    rows: usize,
) -> (Vec<Vec<f32>>, Vec<f32>) {
    let (mut hidden, mut out) = biased_buffers(arch, p, rows);
    let split = rows / 2;
    if par::threads() > 1 && split >= 8 {
        let (mut top, mut bottom): (Vec<&mut [f32]>, Vec<&mut [f32]>) = hidden
            .iter_mut()
            .zip(&arch.sizes[1..])
            .map(|(h, n)| h.split_at_mut(split * n))
            .unzip();
        let (out_top, out_bottom) = out.split_at_mut(split * arch.outputs());
        let (x_top, x_bottom) = x.split_at(split * arch.inputs());
        par::join(
            || forward_rows(arch, p, x_top, split, &mut top, out_top),
            || forward_rows(arch, p, x_bottom, rows - split, &mut bottom, out_bottom),
        );
    } else {
        let mut hs: Vec<&mut [f32]> = hidden.iter_mut().map(|h| &mut h[..]).collect();
        forward_rows(arch, p, x, rows, &mut hs, &mut out);
    }
    (hidden, out)
}

/// Layer `l`'s weight and bias gradients from the gradient `g` [rows, out] of its
/// pre-activations and its input `a` [rows, in]: `dW = g^T a` (all rows at once: one chain per
/// weight over the batch in order) and `db` = the column sums of `g` in row order.
fn layer_param_grads(
    g: &[f32],
    a: &[f32],
    rows: usize,
    inp: usize,
    o: usize,
    dw: &mut [f32],
    db: &mut [f32],
) {
    gemm(
        dw,
        inp,
        View::transposed(g, rows, o),
        View::rows(a, rows, inp),
        false,
    );
    db.fill(0.0);
    for row in g.chunks_exact(o) {
        for (s, v) in db.iter_mut().zip(row) {
            *s += v;
        }
    }
}

/// One network's parameters `p` and input `x` [rows, in].
#[derive(Clone, Copy)]
pub(super) struct Net<'a> {
    pub(super) arch: &'a Arch,
    pub(super) p: &'a [f32],
    pub(super) x: &'a [f32],
    pub(super) rows: usize,
}

/// The backward pass of one network from the output gradient `g_out` [rows, out] and the
/// hidden activations of its forward: the parameter gradient into `dp` (when given) and the
/// input gradient (when `need_dx`).
pub(super) fn backward_net(
    net: Net,
    hidden: &[Vec<f32>],
    g_out: &[f32],
    dp: Option<&mut [f32]>,
    need_dx: bool,
) -> Option<Vec<f32>> {
    let Net { arch, p, x, rows } = net;
    let mut parts = dp.map(|dp| split_mut(dp, &arch.parts()));
    // The gradient of the current layer's pre-activations: g_out, then each layer's input
    // gradient through the ReLU (the first rows * sizes[l + 1] values of a spare buffer).
    let mut g: Option<Vec<f32>> = None;
    for l in (0..arch.layers()).rev() {
        let (inp, o) = (arch.sizes[l], arch.sizes[l + 1]);
        let g_ref: &[f32] = g.as_deref().map_or(g_out, |g| &g[..rows * o]);
        let a: &[f32] = if l == 0 { x } else { &hidden[l - 1] };
        let want_input = l > 0 || need_dx;
        // Every value is written (accumulate = false): only the returned input gradient
        // needs a buffer of its own.
        let mut d_in = match (want_input, l) {
            (false, _) => Vec::new(),
            (true, 0) => vec![0.0f32; rows * inp],
            (true, _) => scratch(rows * inp),
        };
        let w = &p[arch.w(l)];
        let input_grad = |d_in: &mut Vec<f32>| {
            let d_in = &mut d_in[..if want_input { rows * inp } else { 0 }];
            if want_input {
                gemm(
                    d_in,
                    inp,
                    View::rows(g_ref, rows, o),
                    View::rows(w, o, inp),
                    false,
                );
                if l > 0 {
                    // Through the ReLU: its output is positive where its input was.
                    for (d, h) in d_in.iter_mut().zip(a) {
                        if *h <= 0.0 {
                            *d = 0.0;
                        }
                    }
                }
            }
        };
        match parts.as_mut() {
            Some(parts) => {
                let (dws, dbs) = parts.split_at_mut(2 * l + 1);
                let (dw, db) = (&mut *dws[2 * l], &mut *dbs[0]);
                par::join(
                    || layer_param_grads(g_ref, a, rows, inp, o, dw, db),
                    || input_grad(&mut d_in),
                );
            }
            None => input_grad(&mut d_in),
        }
        if let Some(done) = g.take() {
            recycle(done);
        }
        if l == 0 {
            return need_dx.then_some(d_in);
        }
        g = Some(d_in);
    }
    unreachable!("the loop returns at layer 0")
}

thread_local! {
    /// Gradient buffers of finished backward layers, for the next ones on this thread.
    static SPARE: RefCell<Vec<Vec<f32>>> = const { RefCell::new(Vec::new()) };
}

/// A buffer of at least `n` values whose first `n` the caller overwrites (a spare one when
/// there is; never shortened, so a spare is zeroed only where it grows).
fn scratch(n: usize) -> Vec<f32> {
    let mut v = SPARE.with(|s| s.borrow_mut().pop()).unwrap_or_default();
    if v.len() < n {
        v.resize(n, 0.0);
    }
    v
}

/// Hands a buffer back for [`scratch`].
fn recycle(v: Vec<f32>) {
    SPARE.with(|s| {
        let mut s = s.borrow_mut();
        if s.len() < 8 {
            s.push(v);
        }
    });
}
