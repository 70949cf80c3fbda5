//! In-place parameter updates on candle Vars, each one custom op over the flat parameter
//! vector: Polyak averaging (the target critics) and Adam, whose moments are plain vectors so a
//! checkpoint holds them exactly.
use std::cell::RefCell;
use std::collections::HashMap;

use candle_core::{bail, CpuStorage, DType, Device, InplaceOp2, Layout, Result, Tensor, Var};

use crate::error::RestoreError;
use crate::nn::{values, Mlp};
use crate::par;

/// The f32 values an in-place op `op` writes (`what` it calls them in its error).
fn values_mut<'a>(
    s: &'a mut CpuStorage,
    l: &Layout,
    op: &str,
    what: &str,
) -> Result<&'a mut [f32]> {
    match (s, l.contiguous_offsets()) {
        (CpuStorage::F32(v), Some((a, b))) => Ok(&mut v[a..b]),
        _ => bail!("{op}: needs a contiguous f32 {what}"),
    }
}

/// Polyak averaging in place (the target critics): `target <- tau * src + (1 - tau) * target`.
pub fn polyak(target: &Mlp, src: &Mlp, tau: f64) -> Result<()> {
    target
        .params
        .as_tensor()
        .inplace_op2(&src.params.as_detached_tensor(), &Polyak { tau })
}

/// `target <- tau * src + (1 - tau) * target`, element by element, in place.
struct Polyak {
    tau: f64,
}

impl InplaceOp2 for Polyak {
    fn name(&self) -> &'static str {
        "ttfs-polyak"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<()> {
        let src = values(s2, l2, self.name())?;
        let t = values_mut(s1, l1, self.name(), "target")?;
        if t.len() != src.len() {
            bail!(
                "{}: {} targets for {} sources",
                self.name(),
                t.len(),
                src.len()
            );
        }
        let (tau, keep) = (self.tau as f32, (1.0 - self.tau) as f32);
        for (t, s) in t.iter_mut().zip(src) {
            *t = tau * s + keep * *t;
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
    /// First moments, one vector per Var.
    pub m: Vec<Vec<f32>>,
    /// Second moments, one vector per Var.
    pub v: Vec<Vec<f32>>,
    /// How each Var's moments are saved: the lengths of its tensors (a network's layers), so
    /// the checkpoint names `m0, m1, ..`, one per layer weight and bias, although a network's
    /// parameters are one Var.
    pub parts: Vec<Vec<usize>>,
}

/// One Adam step of one Var, in place: the step's constants and the Var's moments.
struct AdamStep<'a> {
    step: f32,
    sq_bc2: f32,
    b1: f32,
    b2: f32,
    eps: f32,
    moments: RefCell<(&'a mut [f32], &'a mut [f32])>,
}

impl InplaceOp2 for AdamStep<'_> {
    fn name(&self) -> &'static str {
        "ttfs-adam"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<()> {
        let g = values(s2, l2, self.name())?;
        let w = values_mut(s1, l1, self.name(), "parameter")?;
        let mut mv = self.moments.borrow_mut();
        let (m, v) = &mut *mv;
        if w.len() != g.len() || m.len() != g.len() || v.len() != g.len() {
            bail!(
                "{}: {} parameters, {} gradients, {} and {} moments",
                self.name(),
                w.len(),
                g.len(),
                m.len(),
                v.len()
            );
        }
        let (b1, b2, eps, step, sq_bc2) = (self.b1, self.b2, self.eps, self.step, self.sq_bc2);
        for (((w, m), v), g) in w.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(g) {
            *m = b1 * *m + (1.0 - b1) * g;
            *v = b2 * *v + (1.0 - b2) * g * g;
            *w -= step * *m / (v.sqrt() / sq_bc2 + eps);
        }
        Ok(())
    }
}

impl Adam {
    /// Moments for `vars`, each saved as one tensor.
    pub fn new(vars: &[&Var], lr: f64) -> Adam {
        let parts = vars.iter().map(|v| vec![v.elem_count()]).collect();
        Adam::with_parts(vars, parts, lr)
    }

    /// Moments for the parameters of `nets`, saved per layer weight and bias.
    pub fn for_networks(nets: &[&Mlp], lr: f64) -> Adam {
        let vars: Vec<&Var> = nets.iter().map(|n| &n.params).collect();
        let parts = nets.iter().map(|n| n.arch.parts()).collect();
        Adam::with_parts(&vars, parts, lr)
    }

    fn with_parts(vars: &[&Var], parts: Vec<Vec<usize>>, lr: f64) -> Adam {
        let zeros = |v: &&Var| vec![0.0f32; v.elem_count()];
        Adam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            t: 0,
            m: vars.iter().map(zeros).collect(),
            v: vars.iter().map(zeros).collect(),
            parts,
        }
    }

    /// One step on `vars` with gradients `grads` (a Var without a gradient is left alone),
    /// the Vars two at a time when a second thread is there.
    pub fn step(&mut self, vars: &[&Var], grads: &candle_core::backprop::GradStore) -> Result<()> {
        self.t += 1;
        let bc1 = 1.0 - self.beta1.powi(self.t as i32);
        let bc2 = 1.0 - self.beta2.powi(self.t as i32);
        let (step, sq_bc2) = ((self.lr / bc1) as f32, bc2.sqrt() as f32);
        let (b1, b2, eps) = (self.beta1 as f32, self.beta2 as f32, self.eps as f32);
        let mut jobs: Vec<(&Var, &Tensor, AdamStep)> = vars
            .iter()
            .zip(self.m.iter_mut().zip(self.v.iter_mut()))
            .filter_map(|(var, (m, v))| {
                grads.get(var.as_tensor()).map(|g| {
                    (
                        *var,
                        g,
                        AdamStep {
                            step,
                            sq_bc2,
                            b1,
                            b2,
                            eps,
                            moments: RefCell::new((&mut m[..], &mut v[..])),
                        },
                    )
                })
            })
            .collect();
        par::for_each_mut(&mut jobs, |(var, g, op)| {
            var.as_tensor().inplace_op2(&g.contiguous()?, &*op)
        })
    }

    /// Adds the moments to a safetensors map under `prefix` (the step count goes in the config):
    /// `m{j}`, `v{j}` for the j-th saved part over all Vars in order.
    pub fn save_into(&self, prefix: &str, map: &mut HashMap<String, Tensor>) -> Result<()> {
        let mut j = 0;
        for ((m, v), parts) in self.m.iter().zip(&self.v).zip(&self.parts) {
            let mut off = 0;
            for &n in parts {
                for (name, data) in [("m", m), ("v", v)] {
                    map.insert(
                        format!("{prefix}.{name}{j}"),
                        Tensor::from_slice(&data[off..off + n], n, &Device::Cpu)?,
                    );
                }
                off += n;
                j += 1;
            }
        }
        Ok(())
    }

    pub fn load_from(
        &mut self,
        prefix: &str,
        map: &HashMap<String, Tensor>,
    ) -> std::result::Result<(), RestoreError> {
        let mut j = 0;
        for i in 0..self.m.len() {
            let mut off = 0;
            for &n in &self.parts[i] {
                for name in ["m", "v"] {
                    let key = format!("{prefix}.{name}{j}");
                    let Some(t) = map.get(&key) else {
                        return Err(RestoreError::NoOptimiserTensor { key });
                    };
                    let data = t.to_dtype(DType::F32)?.to_vec1::<f32>()?;
                    if data.len() != n {
                        return Err(RestoreError::Length {
                            key,
                            found: data.len(),
                            expected: n,
                        });
                    }
                    let slot = if name == "m" {
                        &mut self.m[i]
                    } else {
                        &mut self.v[i]
                    };
                    slot[off..off + n].copy_from_slice(&data);
                }
                off += n;
                j += 1;
            }
        }
        Ok(())
    }
}
