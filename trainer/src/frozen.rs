//! A trained actor frozen into plain f32 arrays with the bounds and the law it was trained
//! with: what the trainer writes (`export`) and what its flight file is made of. Inference on
//! it goes through the controller's own network (`training_eval::evaluate` loads the flight bytes);
//! [`FrozenPolicy::mean_action`] is the host forward for the ablations that have no flight
//! format (the central agent, raw observations).
use msgs::policy::Law;

use crate::env::ObsMode;

/// Dense layers (row-major [out, in] weights and [out] biases), ReLU between, linear last
/// layer giving [mean (act_dim), log_std (act_dim)].
#[derive(Debug, Clone, PartialEq)]
pub struct FrozenPolicy {
    pub sizes: Vec<usize>,
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
    pub act_dim: usize,
    /// The observation the policy was trained on.
    pub obs_mode: ObsMode,
    /// Eq. (13) bounds of each observation component (unused for raw observations).
    pub obs_min: Vec<f32>,
    pub obs_max: Vec<f32>,
    /// Eq. (14) action range of each component.
    pub act_min: Vec<f32>,
    pub act_max: Vec<f32>,
    /// How the de-normalised outputs become the learned term.
    pub law: Law,
}

impl FrozenPolicy {
    /// The mean action in [0, 1] for one (already normalised) observation.
    pub fn mean_action(&self, obs: &[f32]) -> Vec<f32> {
        let mut h: Vec<f32> = obs.to_vec();
        let last = self.layers.len() - 1;
        for (i, (w, b)) in self.layers.iter().enumerate() {
            let inp = h.len();
            let mut out = b.clone();
            for (o, v) in out.iter_mut().enumerate() {
                let row = &w[o * inp..(o + 1) * inp];
                *v += row.iter().zip(&h).map(|(a, x)| a * x).sum::<f32>();
            }
            if i < last {
                out.iter_mut().for_each(|v| *v = v.max(0.0));
            }
            h = out;
        }
        h[..self.act_dim]
            .iter()
            .map(|m| (m.tanh() + 1.0) * 0.5)
            .collect()
    }
}
