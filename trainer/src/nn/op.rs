//! The candle custom ops of a network's forward pass with their own backward: one network
//! ([`MlpOp`]) and the twin critics on one input ([`TwinOp`]), which keep the hidden
//! activations for the backward and skip the gradients nobody asked for.
use std::sync::OnceLock;

use candle_core::{bail, CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};

use super::pass::{backward_net, biased_buffers, forward_net, forward_rows, Net};
use super::{values, with_values, Arch};
use crate::par;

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
pub(super) struct MlpOp {
    pub(super) arch: Arch,
    pub(super) need_dx: bool,
    pub(super) need_dp: bool,
    pub(super) saved: OnceLock<Saved>,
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
pub(super) struct TwinOp {
    pub(super) arch: Arch,
    pub(super) need_dx: bool,
    pub(super) need_dp: bool,
    pub(super) saved: OnceLock<[Saved; 2]>,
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
