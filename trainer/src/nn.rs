//! Small fully connected networks on candle Vars, initialised from the trainer's own RNG, and
//! an Adam optimiser whose moments are plain vectors (so a checkpoint can hold them exactly).
use std::collections::HashMap;

use candle_core::{DType, Device, Result, Tensor, Var};

use crate::rng::Rng;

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
        x.matmul(&w.t()?)?.broadcast_add(&b)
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
                h = h.relu()?;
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
