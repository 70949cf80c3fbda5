//! Small fully connected networks on candle Vars, initialised from the trainer's own RNG, and
//! an Adam optimiser whose moments are plain vectors (so a checkpoint can hold them exactly).
use std::collections::HashMap;

use candle_core::{
    bail, CpuStorage, CustomOp1, CustomOp2, DType, Device, Layout, Result, Shape, Tensor, Var,
};

use crate::rng::Rng;

/// The f32 values of a contiguous CPU tensor (every tensor these ops see is one).
fn values<'a>(s: &'a CpuStorage, l: &Layout, op: &str) -> Result<&'a [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&v[a..b]),
        (CpuStorage::F32(_), None) => bail!("{op}: needs a contiguous tensor"),
        _ => bail!("{op}: needs f32"),
    }
}

/// `max(x, 0)` with a one-pass gradient. candle's own ReLU backward builds a zero tensor,
/// a comparison, a cast and a product (a sixth of a SAC update at hidden 64, by perf).
struct Relu;

impl CustomOp1 for Relu {
    fn name(&self) -> &'static str {
        "ttfs-relu"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let x = values(s, l, self.name())?;
        let y = x.iter().map(|v| if *v > 0.0 { *v } else { 0.0 }).collect();
        Ok((CpuStorage::F32(y), l.shape().clone()))
    }

    fn bwd(&self, _arg: &Tensor, res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        Ok(Some(grad.contiguous()?.apply_op2_no_bwd(res, &ReluGrad)?))
    }
}

/// `grad * (y > 0)` for [`Relu`]'s output `y`.
struct ReluGrad;

impl CustomOp2 for ReluGrad {
    fn name(&self) -> &'static str {
        "ttfs-relu-grad"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (g, y) = (values(s1, l1, self.name())?, values(s2, l2, self.name())?);
        if g.len() != y.len() {
            bail!(
                "{}: {} gradients for {} values",
                self.name(),
                g.len(),
                y.len()
            );
        }
        let out = g
            .iter()
            .zip(y)
            .map(|(g, y)| if *y > 0.0 { *g } else { 0.0 })
            .collect();
        Ok((CpuStorage::F32(out), l1.shape().clone()))
    }
}

/// `x + b` for `x` [batch, out] and `b` [out], whose bias gradient is one pass of column sums
/// (candle's broadcast-add backward goes through a generic reduction: another sixth).
struct BiasAdd;

impl CustomOp2 for BiasAdd {
    fn name(&self) -> &'static str {
        "ttfs-bias-add"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (x, b) = (values(s1, l1, self.name())?, values(s2, l2, self.name())?);
        let (_, out) = l1.shape().dims2()?;
        if b.len() != out {
            bail!("{}: {} biases for {} outputs", self.name(), b.len(), out);
        }
        let mut y = x.to_vec();
        for row in y.chunks_exact_mut(out) {
            for (v, b) in row.iter_mut().zip(b) {
                *v += b;
            }
        }
        Ok((CpuStorage::F32(y), l1.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        _b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let grad = grad.contiguous()?;
        let db = grad.apply_op1_no_bwd(&ColumnSums)?;
        Ok((Some(grad), Some(db)))
    }
}

/// Column sums of a [rows, cols] tensor: [cols].
struct ColumnSums;

impl CustomOp1 for ColumnSums {
    fn name(&self) -> &'static str {
        "ttfs-column-sums"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let g = values(s, l, self.name())?;
        let (_, cols) = l.shape().dims2()?;
        let mut sums = vec![0.0f32; cols];
        for row in g.chunks_exact(cols) {
            for (s, v) in sums.iter_mut().zip(row) {
                *s += v;
            }
        }
        Ok((CpuStorage::F32(sums), Shape::from(cols)))
    }
}

/// One dense layer: `y = x W^T + b`, `W` is [out, in], `b` is [out].
#[derive(Debug)]
pub struct Linear {
    pub w: Var,
    pub b: Var,
}

impl Linear {
    /// PyTorch's default initialisation: W and b uniform in +-1/sqrt(in).
    pub fn new(inp: usize, out: usize, rng: &mut Rng, dev: &Device) -> Result<Linear> {
        let k = 1.0 / (inp as f64).sqrt();
        let w: Vec<f32> = (0..inp * out).map(|_| rng.range(-k, k) as f32).collect();
        let b: Vec<f32> = (0..out).map(|_| rng.range(-k, k) as f32).collect();
        Ok(Linear {
            w: Var::from_vec(w, (out, inp), dev)?,
            b: Var::from_vec(b, out, dev)?,
        })
    }

    /// `x`: [batch, in] -> [batch, out]; `detached` cuts the weights out of the gradient graph.
    pub fn forward(&self, x: &Tensor, detached: bool) -> Result<Tensor> {
        let (w, b) = if detached {
            (self.w.as_detached_tensor(), self.b.as_detached_tensor())
        } else {
            (self.w.as_tensor().clone(), self.b.as_tensor().clone())
        };
        x.matmul(&w.t()?)?.apply_op2(&b, BiasAdd)
    }
}

/// A ReLU multilayer perceptron with a linear output layer.
#[derive(Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
}

impl Mlp {
    /// `sizes` = [in, hidden.., out].
    pub fn new(sizes: &[usize], rng: &mut Rng, dev: &Device) -> Result<Mlp> {
        let layers = sizes
            .windows(2)
            .map(|w| Linear::new(w[0], w[1], rng, dev))
            .collect::<Result<Vec<_>>>()?;
        Ok(Mlp { layers })
    }

    pub fn forward(&self, x: &Tensor, detached: bool) -> Result<Tensor> {
        let mut h = x.clone();
        let last = self.layers.len() - 1;
        for (i, l) in self.layers.iter().enumerate() {
            h = l.forward(&h, detached)?;
            if i < last {
                h = h.apply_op1(Relu)?;
            }
        }
        Ok(h)
    }

    /// All parameters in a fixed order: l0.w, l0.b, l1.w, ...
    pub fn vars(&self) -> Vec<&Var> {
        self.layers.iter().flat_map(|l| [&l.w, &l.b]).collect()
    }

    /// Copies every parameter of `other` (same shapes) into `self`.
    pub fn copy_from(&self, other: &Mlp) -> Result<()> {
        for (a, b) in self.vars().into_iter().zip(other.vars()) {
            a.set(&b.as_detached_tensor().copy()?)?;
        }
        Ok(())
    }

    /// Polyak averaging: `self <- tau * src + (1 - tau) * self`.
    pub fn polyak_from(&self, src: &Mlp, tau: f64) -> Result<()> {
        for (t, s) in self.vars().into_iter().zip(src.vars()) {
            let new = (s.as_detached_tensor().affine(tau, 0.0)?
                + t.as_detached_tensor().affine(1.0 - tau, 0.0)?)?;
            t.set(&new)?;
        }
        Ok(())
    }

    /// Layer sizes [in, hidden.., out].
    pub fn sizes(&self) -> Vec<usize> {
        let mut s = vec![self.layers[0].w.dims()[1]];
        s.extend(self.layers.iter().map(|l| l.w.dims()[0]));
        s
    }

    /// Weights and biases as row-major f32 vectors, layer by layer.
    pub fn export(&self) -> Result<Vec<(Vec<f32>, Vec<f32>)>> {
        self.layers
            .iter()
            .map(|l| {
                Ok((
                    l.w.as_tensor().flatten_all()?.to_vec1::<f32>()?,
                    l.b.as_tensor().to_vec1::<f32>()?,
                ))
            })
            .collect()
    }

    /// Adds this network's tensors to a safetensors map under `prefix`.
    pub fn save_into(&self, prefix: &str, map: &mut HashMap<String, Tensor>) {
        for (i, l) in self.layers.iter().enumerate() {
            map.insert(format!("{prefix}.l{i}.weight"), l.w.as_detached_tensor());
            map.insert(format!("{prefix}.l{i}.bias"), l.b.as_detached_tensor());
        }
    }

    /// Fills this network from a safetensors map written by [`Mlp::save_into`].
    pub fn load_from(
        &self,
        prefix: &str,
        map: &HashMap<String, Tensor>,
    ) -> std::result::Result<(), String> {
        for (i, l) in self.layers.iter().enumerate() {
            for (name, var) in [("weight", &l.w), ("bias", &l.b)] {
                let key = format!("{prefix}.l{i}.{name}");
                let t = map
                    .get(&key)
                    .ok_or_else(|| format!("checkpoint has no tensor `{key}`"))?;
                if t.dims() != var.dims() {
                    return Err(format!(
                        "checkpoint tensor `{key}` is {:?}, the network expects {:?} (another \
                         network size? use the config saved beside the checkpoint)",
                        t.dims(),
                        var.dims()
                    ));
                }
                var.set(t).map_err(|e| e.to_string())?;
            }
        }
        Ok(())
    }
}

/// Adam (Kingma & Ba, as PyTorch computes it), no weight decay, moments kept as host vectors.
#[derive(Debug, Clone)]
pub struct Adam {
    pub lr: f64,
    pub beta1: f64,
    pub beta2: f64,
    pub eps: f64,
    /// Steps taken.
    pub t: u64,
    /// First moments, one vector per parameter.
    pub m: Vec<Vec<f32>>,
    /// Second moments, one vector per parameter.
    pub v: Vec<Vec<f32>>,
}

impl Adam {
    pub fn new(vars: &[&Var], lr: f64) -> Adam {
        let zeros = |v: &&Var| vec![0.0f32; v.elem_count()];
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vars.iter().map(zeros).collect(),
            v: vars.iter().map(zeros).collect(),
        }
    }

    /// One step on `vars` with gradients `grads` (a Var without a gradient is left alone).
    pub fn step(&mut self, vars: &[&Var], grads: &candle_core::backprop::GradStore) -> Result<()> {
        self.t += 1;
        let bc1 = 1.0 - self.beta1.powi(self.t as i32);
        let bc2 = 1.0 - self.beta2.powi(self.t as i32);
        let step = (self.lr / bc1) as f32;
        let sq_bc2 = bc2.sqrt() as f32;
        let (b1, b2, eps) = (self.beta1 as f32, self.beta2 as f32, self.eps as f32);
        for (i, var) in vars.iter().enumerate() {
            let Some(g) = grads.get(var.as_tensor()) else {
                continue;
            };
            let g = g.flatten_all()?.to_vec1::<f32>()?;
            let mut w = var.as_tensor().flatten_all()?.to_vec1::<f32>()?;
            let (m, v) = (&mut self.m[i], &mut self.v[i]);
            for (((w, m), v), g) in w.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(&g) {
                *m = b1 * *m + (1.0 - b1) * g;
                *v = b2 * *v + (1.0 - b2) * g * g;
                *w -= step * *m / (v.sqrt() / sq_bc2 + eps);
            }
            var.set(&Tensor::from_vec(w, var.shape(), var.device())?)?;
        }
        Ok(())
    }

    /// Adds the moments to a safetensors map under `prefix` (the step count goes in the config).
    pub fn save_into(&self, prefix: &str, map: &mut HashMap<String, Tensor>) -> Result<()> {
        for (i, (m, v)) in self.m.iter().zip(&self.v).enumerate() {
            map.insert(
                format!("{prefix}.m{i}"),
                Tensor::from_slice(m, m.len(), &Device::Cpu)?,
            );
            map.insert(
                format!("{prefix}.v{i}"),
                Tensor::from_slice(v, v.len(), &Device::Cpu)?,
            );
        }
        Ok(())
    }

    pub fn load_from(
        &mut self,
        prefix: &str,
        map: &HashMap<String, Tensor>,
    ) -> std::result::Result<(), String> {
        for i in 0..self.m.len() {
            for (name, slot) in [("m", &mut self.m[i]), ("v", &mut self.v[i])] {
                let key = format!("{prefix}.{name}{i}");
                let t = map
                    .get(&key)
                    .ok_or_else(|| format!("checkpoint has no optimiser tensor `{key}`"))?;
                let data = t
                    .to_dtype(DType::F32)
                    .and_then(|t| t.to_vec1::<f32>())
                    .map_err(|e| e.to_string())?;
                if data.len() != slot.len() {
                    return Err(format!(
                        "optimiser tensor `{key}` has {} values, expected {}",
                        data.len(),
                        slot.len()
                    ));
                }
                *slot = data;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The custom ReLU and bias ops give the values and gradients of candle's own ops: an MLP
    /// built on them learns exactly what the textbook layer would.
    #[test]
    fn the_fused_relu_and_bias_ops_match_candles_values_and_gradients() {
        let dev = Device::Cpu;
        let mut rng = Rng::seeded(7);
        let net = Mlp::new(&[5, 8, 8, 3], &mut rng, &dev).unwrap();
        // Inputs that put some pre-activations below zero.
        let x: Vec<f32> = (0..11 * 5).map(|_| rng.range(-2.0, 2.0) as f32).collect();
        let x = Tensor::from_vec(x, (11, 5), &dev).unwrap();
        let ours = net.forward(&x, false).unwrap();
        let mut h = x.clone();
        for (i, l) in net.layers.iter().enumerate() {
            h = h
                .matmul(&l.w.as_tensor().t().unwrap())
                .unwrap()
                .broadcast_add(l.b.as_tensor())
                .unwrap();
            if i + 1 < net.layers.len() {
                h = h.relu().unwrap();
            }
        }
        let close = |a: &Tensor, b: &Tensor, what: &str| {
            let (a, b) = (
                a.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
                b.flatten_all().unwrap().to_vec1::<f32>().unwrap(),
            );
            assert_eq!(a.len(), b.len(), "{what}");
            for (i, (a, b)) in a.iter().zip(&b).enumerate() {
                assert!(
                    (a - b).abs() <= 1e-6 * (1.0 + b.abs()),
                    "{what}[{i}]: {a} vs {b}"
                );
            }
        };
        close(&ours, &h, "outputs");
        // A loss that weighs every output differently, so every gradient entry matters.
        let wts = Tensor::from_vec(
            (0..33).map(|i| i as f32 * 0.1 - 1.0).collect(),
            (11, 3),
            &dev,
        )
        .unwrap();
        let g_ours = (ours * &wts)
            .unwrap()
            .sum_all()
            .unwrap()
            .backward()
            .unwrap();
        let g_ref = (h * &wts).unwrap().sum_all().unwrap().backward().unwrap();
        let mut zero_grads = 0;
        for (k, v) in net.vars().into_iter().enumerate() {
            let (a, b) = (g_ours.get(v).unwrap(), g_ref.get(v).unwrap());
            close(a, b, &format!("gradient of parameter {k}"));
            zero_grads += a
                .flatten_all()
                .unwrap()
                .to_vec1::<f32>()
                .unwrap()
                .iter()
                .filter(|g| **g == 0.0)
                .count();
        }
        // The ReLUs cut some paths (the comparison exercises both branches) but not all.
        assert!(zero_grads > 0 && zero_grads < 40 + 72 + 27, "{zero_grads}");
    }
}
