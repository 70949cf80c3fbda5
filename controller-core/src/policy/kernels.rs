//! The forward's kernels: `y = W x + b` over panel-stored (wide) and row-major (narrow)
//! layers, and the activations. Every output sums the same terms in the same order whatever
//! the target, so results do not depend on the tile.
use msgs::policy::Activation;

/// Outputs accumulated in registers at once by [`affine_input_major`]: eight vector registers
/// (eight ymm with AVX, eight xmm with plain SSE2), so that no partial sum goes through memory.
/// A Cortex-M4F has 32 scalar single-precision registers: 16 partial sums leave room for the
/// weights and the input (32 spilled to the stack and cost ~2x the instructions). The tile
/// sets only the storage order: each output sums the same terms in the same order whatever it
/// is, so results do not depend on it.
pub(super) const TILE: usize = if cfg!(target_feature = "avx") {
    64
} else if cfg!(target_arch = "arm") {
    16
} else {
    32
};

/// `a + w x`, fused into one instruction where the target has FMA (x86-64-v3, the shipped
/// build; `core` has no `mul_add`, so this needs `std`). Elsewhere a multiply and an add.
#[inline(always)]
pub(super) fn madd(a: f32, w: f32, x: f32) -> f32 {
    #[cfg(all(feature = "std", target_feature = "fma"))]
    {
        w.mul_add(x, a)
    }
    #[cfg(not(all(feature = "std", target_feature = "fma")))]
    {
        a + w * x
    }
}

/// Where weight `W[o][i]` of a panel-stored layer lives. The outputs are cut into panels of
/// [`TILE`] (the last one narrower); the panel of outputs `[p, p + width)` starts at
/// `p * inputs` and holds `[inputs][width]`. So one panel's weights for consecutive inputs are
/// `width` values apart in one block: the kernel streams through it front to back.
#[inline]
pub(super) fn panel_index(inputs: usize, outputs: usize, i: usize, o: usize) -> usize {
    let p = o - o % TILE;
    let width = TILE.min(outputs - p);
    p * inputs + i * width + (o - p)
}

/// `y = W x + b` with `W` stored in panels ([`panel_index`]).
///
/// The non-zero inputs are gathered first without a branch (half of a ReLU layer's outputs are
/// zero, so this halves the work of the hidden layers). Then, for each panel of [`TILE`]
/// outputs, the partial sums stay in registers while every non-zero input adds `w_i x_i` to
/// them: one load and one multiply-add per weight, no loads or stores of `y` inside the loop,
/// and the weights read in ascending order within the panel's block.
#[cfg(not(target_arch = "arm"))]
#[inline]
pub(super) fn affine_input_major(w: &[f32], bias: &[f32], x: &[f32], y: &mut [f32]) {
    use msgs::policy::MAX_WIDTH;
    let n = y.len();
    let inputs = x.len();
    let mut idx = [0usize; MAX_WIDTH];
    let mut vals = [0.0f32; MAX_WIDTH];
    let mut nz = 0;
    for (i, &xi) in x.iter().enumerate() {
        idx[nz] = i;
        vals[nz] = xi;
        nz += usize::from(xi != 0.0);
    }
    let (idx, vals) = (&idx[..nz], &vals[..nz]);
    let mut o = 0;
    while o + TILE <= n {
        let panel = &w[o * inputs..(o + TILE) * inputs];
        let mut acc = [0.0f32; TILE];
        acc.copy_from_slice(&bias[o..o + TILE]);
        for (&i, &xi) in idx.iter().zip(vals) {
            if let Some(wr) = panel[i * TILE..].first_chunk::<TILE>() {
                for (a, &wv) in acc.iter_mut().zip(wr) {
                    *a = madd(*a, wv, xi);
                }
            }
        }
        y[o..o + TILE].copy_from_slice(&acc);
        o += TILE;
    }
    if o < n {
        let width = n - o;
        let panel = &w[o * inputs..n * inputs];
        let tail = &mut y[o..];
        tail.copy_from_slice(&bias[o..]);
        for (&i, &xi) in idx.iter().zip(vals) {
            for (a, &wv) in tail.iter_mut().zip(&panel[i * width..(i + 1) * width]) {
                *a = madd(*a, wv, xi);
            }
        }
    }
}

/// [`affine_input_major`] on the Cortex-M4F: each input is tested for zero where it is used
/// instead of gathered first. On that in-order core without SIMD a predicted branch costs a
/// cycle or two, while the gather costs a dozen instructions per input and two 1 KB index
/// buffers cleared per layer; the panels are walked as fixed-size rows, so no bounds check is
/// left in the loop (`firmware`'s instructions per step fell by ~8k of ~78k). The same terms
/// are summed in the same order (zero inputs skipped either way), so the outputs are the
/// host's bit for bit.
#[cfg(target_arch = "arm")]
#[inline]
pub(super) fn affine_input_major(w: &[f32], bias: &[f32], x: &[f32], y: &mut [f32]) {
    let n = y.len();
    let inputs = x.len();
    let mut o = 0;
    while o + TILE <= n {
        let (rows, _) = w[o * inputs..(o + TILE) * inputs].as_chunks::<TILE>();
        let mut acc = [0.0f32; TILE];
        acc.copy_from_slice(&bias[o..o + TILE]);
        for (wr, &xi) in rows.iter().zip(x) {
            if xi != 0.0 {
                for (a, &wv) in acc.iter_mut().zip(wr) {
                    *a = madd(*a, wv, xi);
                }
            }
        }
        y[o..o + TILE].copy_from_slice(&acc);
        o += TILE;
    }
    if o < n {
        let width = n - o;
        let panel = &w[o * inputs..n * inputs];
        let tail = &mut y[o..];
        tail.copy_from_slice(&bias[o..]);
        for (wr, &xi) in panel.chunks_exact(width).zip(x) {
            if xi != 0.0 {
                for (a, &wv) in tail.iter_mut().zip(wr) {
                    *a = madd(*a, wv, xi);
                }
            }
        }
    }
}

/// `y = W x + b` with `W` stored `[outputs][inputs]`: dot products with eight partial sums.
#[inline]
pub(super) fn affine_output_major(w: &[f32], bias: &[f32], x: &[f32], y: &mut [f32]) {
    let n = x.len();
    for (o, yo) in y.iter_mut().enumerate() {
        let row = &w[o * n..(o + 1) * n];
        let mut acc = [0.0f32; 8];
        let mut rc = row.chunks_exact(8);
        let mut xc = x.chunks_exact(8);
        for (r, xs) in (&mut rc).zip(&mut xc) {
            for l in 0..8 {
                acc[l] = madd(acc[l], r[l], xs[l]);
            }
        }
        let mut s = 0.0f32;
        for (r, xs) in rc.remainder().iter().zip(xc.remainder()) {
            s += r * xs;
        }
        let lanes =
            ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        *yo = bias[o] + lanes + s;
    }
}

#[inline]
pub(super) fn activate(a: Activation, y: &mut [f32]) {
    match a {
        Activation::Identity => {}
        Activation::Relu => {
            for v in y.iter_mut() {
                *v = v.max(0.0);
            }
        }
        Activation::Tanh => {
            for v in y.iter_mut() {
                *v = libm::tanhf(*v);
            }
        }
    }
}
