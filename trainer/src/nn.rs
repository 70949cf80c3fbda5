//! Small fully connected networks on candle Vars, initialised from the trainer's own RNG (their
//! optimiser and the Polyak average of the target critics are in [`crate::optim`]).
//!
//! A network's weights and biases are one flat `Var` (layer by layer: `W` [out, in]
//! row-major, then `b` [out]), and its whole forward pass is one candle custom op with its own
//! backward ([`Mlp::forward`]; the twin critics share one op, [`twin_forward`]). The products
//! go through [`crate::gemm`]; the op keeps the hidden activations for its backward and skips
//! the gradients nobody asked for (a detached network's parameters, an input that is data).
//! With a thread pool of two ([`crate::par`]), the twin critics run one per thread, and a
//! single network splits its forward by rows and its backward into the weight and the input
//! gradient of each layer. Every split leaves each value's arithmetic as it is (the products
//! are exact under any split, `crate::gemm`), so the results do not depend on the thread
//! count.
use std::cell::RefCell;
use std::collections::HashMap;
use std::ops::Range;
use std::sync::OnceLock;

use candle_core::{
    bail, CpuStorage, CustomOp2, CustomOp3, DType, Device, Layout, Result, Shape, Storage, Tensor,
    Var,
};

use crate::error::RestoreError;
use crate::gemm::{gemm, View};
use crate::optim::Polyak;
use crate::par;
use crate::rng::Rng;

/// The f32 values of a contiguous CPU storage (every tensor these ops see is one).
pub(crate) fn values<'a>(s: &'a CpuStorage, l: &Layout, op: &str) -> Result<&'a [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&v[a..b]),
        (CpuStorage::F32(_), None) => bail!("{op}: needs a contiguous tensor"),
        _ => bail!("{op}: needs f32"),
    }
}

/// Runs `f` on the f32 values of a CPU tensor (made contiguous first if it is not).
fn with_values<R>(t: &Tensor, op: &str, f: impl FnOnce(&[f32]) -> R) -> Result<R> {
    let t = t.contiguous()?;
    let (s, l) = t.storage_and_layout();
    match &*s {
        Storage::Cpu(c) => Ok(f(values(c, l, op)?)),
        _ => bail!("{op}: needs a CPU tensor"),
    }
}

/// Layer sizes `[in, hidden.., out]` and where each layer sits in the flat parameters.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Arch {
    pub sizes: Vec<usize>,
}

impl Arch {
    pub fn new(sizes: &[usize]) -> Arch {
        assert!(
            sizes.len() >= 2,
            "a network needs an input and an output size"
        );
        Arch {
            sizes: sizes.to_vec(),
        }
    }

    pub fn layers(&self) -> usize {
        self.sizes.len() - 1
    }

    pub fn inputs(&self) -> usize {
        self.sizes[0]
    }

    pub fn outputs(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// Offset of layer `l`'s weights in the flat parameters.
    fn offset(&self, l: usize) -> usize {
        self.sizes
            .windows(2)
            .take(l)
            .map(|w| w[0] * w[1] + w[1])
            .sum()
    }

    /// Layer `l`'s weights `W` [out, in] in the flat parameters.
    pub fn w(&self, l: usize) -> Range<usize> {
        let o = self.offset(l);
        o..o + self.sizes[l] * self.sizes[l + 1]
    }

    /// Layer `l`'s biases `b` [out] in the flat parameters.
    pub fn b(&self, l: usize) -> Range<usize> {
        let e = self.w(l).end;
        e..e + self.sizes[l + 1]
    }

    /// Number of parameters.
    pub fn param_count(&self) -> usize {
        self.offset(self.layers())
    }

    /// The lengths of the tensors the parameters are saved as: W0, b0, W1, b1, ...
    pub fn parts(&self) -> Vec<usize> {
        (0..self.layers())
            .flat_map(|l| [self.w(l).len(), self.b(l).len()])
            .collect()
    }
}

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
fn biased_buffers(arch: &Arch, p: &[f32], rows: usize) -> (Vec<Vec<f32>>, Vec<f32>) {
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
fn forward_rows(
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
fn forward_net(arch: &Arch, p: &[f32], x: &[f32], rows: usize) -> (Vec<Vec<f32>>, Vec<f32>) {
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
struct Net<'a> {
    arch: &'a Arch,
    p: &'a [f32],
    x: &'a [f32],
    rows: usize,
}

/// The backward pass of one network from the output gradient `g_out` [rows, out] and the
/// hidden activations of its forward: the parameter gradient into `dp` (when given) and the
/// input gradient (when `need_dx`).
fn backward_net(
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

/// The shape and row count of an input `x` [rows, in] for `arch`, or an error naming the op.
fn rows_of(l: &Layout, arch: &Arch, op: &str) -> Result<usize> {
    let (rows, cols) = l.shape().dims2()?;
    if cols != arch.inputs() {
        bail!(
            "{op}: input has {cols} columns, the network takes {}",
            arch.inputs()
        );
    }
    Ok(rows)
}

fn check_params(p: &[f32], arch: &Arch, op: &str) -> Result<()> {
    if p.len() != arch.param_count() {
        bail!(
            "{op}: {} parameters for a {:?} network of {}",
            p.len(),
            arch.sizes,
            arch.param_count()
        );
    }
    Ok(())
}

/// What the forward pass keeps for the backward.
type Saved = Vec<Vec<f32>>;

/// One network's forward pass `(x [rows, in], params [P]) -> [rows, out]`.
struct MlpOp {
    arch: Arch,
    need_dx: bool,
    need_dp: bool,
    saved: OnceLock<Saved>,
}

impl CustomOp2 for MlpOp {
    fn name(&self) -> &'static str {
        "ttfs-mlp"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, p) = (values(s1, l1, self.name())?, values(s2, l2, self.name())?);
        let rows = rows_of(l1, &self.arch, self.name())?;
        check_params(p, &self.arch, self.name())?;
        let (hidden, out) = forward_net(&self.arch, p, x, rows);
        if self.need_dx || self.need_dp {
            let _ = self.saved.set(hidden);
        }
        Ok((
            CpuStorage::F32(out),
            Shape::from((rows, self.arch.outputs())),
        ))
    }

    fn bwd(
        &self,
        x: &Tensor,
        p: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let Some(hidden) = self.saved.get() else {
            bail!("{}: backward without a forward", self.name());
        };
        let rows = x.dims2()?.0;
        let mut dp = self.need_dp.then(|| vec![0.0f32; self.arch.param_count()]);
        let dx = with_values(x, self.name(), |x| {
            with_values(p, self.name(), |p| {
                with_values(grad, self.name(), |g| {
                    let net = Net {
                        arch: &self.arch,
                        p,
                        x,
                        rows,
                    };
                    backward_net(net, hidden, g, dp.as_deref_mut(), self.need_dx)
                })
            })
        })???;
        let dev = x.device();
        Ok((
            dx.map(|d| Tensor::from_vec(d, (rows, self.arch.inputs()), dev))
                .transpose()?,
            dp.map(|d| Tensor::from_vec(d, self.arch.param_count(), dev))
                .transpose()?,
        ))
    }
}

/// Two networks of one architecture on one input: `(x, p1, p2) -> [2, rows, out]`, each
/// network on its own thread when there are two.
struct TwinOp {
    arch: Arch,
    need_dx: bool,
    need_dp: bool,
    saved: OnceLock<[Saved; 2]>,
}

impl CustomOp3 for TwinOp {
    fn name(&self) -> &'static str {
        "ttfs-twin-mlp"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let x = values(s1, l1, self.name())?;
        let (p1, p2) = (values(s2, l2, self.name())?, values(s3, l3, self.name())?);
        let rows = rows_of(l1, &self.arch, self.name())?;
        check_params(p1, &self.arch, self.name())?;
        check_params(p2, &self.arch, self.name())?;
        let one = |p: &[f32]| {
            let (mut hs, mut out) = biased_buffers(&self.arch, p, rows);
            let mut refs: Vec<&mut [f32]> = hs.iter_mut().map(|h| &mut h[..]).collect();
            forward_rows(&self.arch, p, x, rows, &mut refs, &mut out);
            (hs, out)
        };
        let ((h1, o1), (h2, o2)) = par::join(|| one(p1), || one(p2));
        if self.need_dx || self.need_dp {
            let _ = self.saved.set([h1, h2]);
        }
        let mut out = o1;
        out.extend_from_slice(&o2);
        Ok((
            CpuStorage::F32(out),
            Shape::from((2, rows, self.arch.outputs())),
        ))
    }

    fn bwd(
        &self,
        x: &Tensor,
        p1: &Tensor,
        p2: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let Some([h1, h2]) = self.saved.get() else {
            bail!("{}: backward without a forward", self.name());
        };
        let rows = x.dims2()?.0;
        let n = rows * self.arch.outputs();
        let (mut dp1, mut dp2) = (
            self.need_dp.then(|| vec![0.0f32; self.arch.param_count()]),
            self.need_dp.then(|| vec![0.0f32; self.arch.param_count()]),
        );
        let (dx1, dx2) = with_values(x, self.name(), |x| {
            with_values(p1, self.name(), |p1| {
                with_values(p2, self.name(), |p2| {
                    with_values(grad, self.name(), |g| {
                        let (g1, g2) = g.split_at(n);
                        let (d1, d2) = (dp1.as_deref_mut(), dp2.as_deref_mut());
                        let net = |p| Net {
                            arch: &self.arch,
                            p,
                            x,
                            rows,
                        };
                        par::join(
                            || backward_net(net(p1), h1, g1, d1, self.need_dx),
                            || backward_net(net(p2), h2, g2, d2, self.need_dx),
                        )
                    })
                })
            })
        })????;
        let dev = x.device();
        let dx = match (dx1, dx2) {
            (Some(mut a), Some(b)) => {
                a.iter_mut().zip(&b).for_each(|(a, b)| *a += b);
                Some(Tensor::from_vec(a, (rows, self.arch.inputs()), dev)?)
            }
            _ => None,
        };
        let t = |d: Option<Vec<f32>>| {
            d.map(|d| Tensor::from_vec(d, self.arch.param_count(), dev))
                .transpose()
        };
        Ok((dx, t(dp1)?, t(dp2)?))
    }
}

/// A ReLU multilayer perceptron with a linear output layer, its parameters one flat Var.
#[derive(Debug)]
pub struct Mlp {
    pub arch: Arch,
    pub params: Var,
}

impl Mlp {
    /// `sizes` = [in, hidden.., out]; layer by layer, W then b uniform in +-1/sqrt(in)
    /// (PyTorch's default initialisation), drawn in that order from `rng`.
    pub fn new(sizes: &[usize], rng: &mut Rng, dev: &Device) -> Result<Mlp> {
        let arch = Arch::new(sizes);
        let mut p = Vec::with_capacity(arch.param_count());
        for w in sizes.windows(2) {
            let k = 1.0 / (w[0] as f64).sqrt();
            p.extend((0..w[0] * w[1] + w[1]).map(|_| rng.range(-k, k) as f32));
        }
        let n = p.len();
        Ok(Mlp {
            arch,
            params: Var::from_vec(p, n, dev)?,
        })
    }

    /// `x`: [batch, in] -> [batch, out]; `detached` cuts the weights out of the gradient graph.
    pub fn forward(&self, x: &Tensor, detached: bool) -> Result<Tensor> {
        let p = self.param_tensor(detached);
        let op = MlpOp {
            arch: self.arch.clone(),
            need_dx: x.track_op(),
            need_dp: !detached,
            saved: OnceLock::new(),
        };
        x.contiguous()?.apply_op2(&p, op)
    }

    fn param_tensor(&self, detached: bool) -> Tensor {
        if detached {
            self.params.as_detached_tensor()
        } else {
            self.params.as_tensor().clone()
        }
    }

    /// The parameters as one host vector.
    pub fn values(&self) -> Result<Vec<f32>> {
        self.params.as_tensor().to_vec1::<f32>()
    }

    /// Changes layer `l`'s weights and biases with `f(w, b)`.
    pub fn edit_layer(&self, l: usize, f: impl FnOnce(&mut [f32], &mut [f32])) -> Result<()> {
        let mut p = self.values()?;
        let (w, b) = (self.arch.w(l), self.arch.b(l));
        let (head, tail) = p.split_at_mut(b.start);
        f(&mut head[w], &mut tail[..b.len()]);
        self.params.set(&Tensor::from_vec(
            p,
            self.arch.param_count(),
            self.params.device(),
        )?)
    }

    /// All parameters (one Var).
    pub fn vars(&self) -> Vec<&Var> {
        vec![&self.params]
    }

    /// Copies every parameter of `other` (same architecture) into `self`.
    pub fn copy_from(&self, other: &Mlp) -> Result<()> {
        self.params.set(&other.params.as_detached_tensor().copy()?)
    }

    /// Polyak averaging in place: `self <- tau * src + (1 - tau) * self`.
    pub fn polyak_from(&self, src: &Mlp, tau: f64) -> Result<()> {
        self.params
            .as_tensor()
            .inplace_op2(&src.params.as_detached_tensor(), &Polyak { tau })
    }

    /// Layer sizes [in, hidden.., out].
    pub fn sizes(&self) -> Vec<usize> {
        self.arch.sizes.clone()
    }

    /// Weights and biases as row-major f32 vectors, layer by layer.
    pub fn export(&self) -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
        let p = self.values()?;
        Ok((0..self.arch.layers())
            .map(|l| (p[self.arch.w(l)].to_vec(), p[self.arch.b(l)].to_vec()))
            .collect())
    }

    /// Adds this network's tensors to a safetensors map under `prefix`: `l{i}.weight`
    /// [out, in] and `l{i}.bias` [out] per layer.
    pub fn save_into(&self, prefix: &str, map: &mut HashMap<String, Tensor>) -> Result<()> {
        for (i, (w, b)) in self.export()?.into_iter().enumerate() {
            let (inp, o) = (self.arch.sizes[i], self.arch.sizes[i + 1]);
            map.insert(
                format!("{prefix}.l{i}.weight"),
                Tensor::from_vec(w, (o, inp), &Device::Cpu)?,
            );
            map.insert(
                format!("{prefix}.l{i}.bias"),
                Tensor::from_vec(b, o, &Device::Cpu)?,
            );
        }
        Ok(())
    }

    /// Fills this network from a safetensors map written by [`Mlp::save_into`].
    pub fn load_from(
        &self,
        prefix: &str,
        map: &HashMap<String, Tensor>,
    ) -> std::result::Result<(), RestoreError> {
        let mut p = vec![0.0f32; self.arch.param_count()];
        for i in 0..self.arch.layers() {
            let (inp, o) = (self.arch.sizes[i], self.arch.sizes[i + 1]);
            for (name, dims, range) in [
                ("weight", vec![o, inp], self.arch.w(i)),
                ("bias", vec![o], self.arch.b(i)),
            ] {
                let key = format!("{prefix}.l{i}.{name}");
                let Some(t) = map.get(&key) else {
                    return Err(RestoreError::NoTensor { key });
                };
                if t.dims() != dims {
                    return Err(RestoreError::Shape {
                        found: t.dims().to_vec(),
                        expected: dims,
                        key,
                    });
                }
                let v = t.to_dtype(DType::F32)?.flatten_all()?.to_vec1::<f32>()?;
                p[range].copy_from_slice(&v);
            }
        }
        let t = Tensor::from_vec(p, self.arch.param_count(), &Device::Cpu)?;
        Ok(self.params.set(&t)?)
    }
}

/// The twin networks `a` and `b` (one architecture) on one input `x` [batch, in]: their
/// outputs, each [batch, out], from one op that runs them side by side.
pub fn twin_forward(a: &Mlp, b: &Mlp, x: &Tensor, detached: bool) -> Result<(Tensor, Tensor)> {
    if a.arch != b.arch {
        bail!(
            "twin networks differ: {:?} and {:?}",
            a.arch.sizes,
            b.arch.sizes
        );
    }
    let op = TwinOp {
        arch: a.arch.clone(),
        need_dx: x.track_op(),
        need_dp: !detached,
        saved: OnceLock::new(),
    };
    let both =
        x.contiguous()?
            .apply_op3(&a.param_tensor(detached), &b.param_tensor(detached), op)?;
    Ok((both.get(0)?, both.get(1)?))
}

#[cfg(test)]
mod tests;
