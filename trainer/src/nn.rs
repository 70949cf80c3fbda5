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
use std::collections::HashMap;
use std::ops::Range;
use std::sync::OnceLock;

use candle_core::{bail, CpuStorage, DType, Device, Layout, Result, Storage, Tensor, Var};

use crate::error::RestoreError;
use crate::rng::Rng;

mod op;
mod pass;

use op::{MlpOp, TwinOp};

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
