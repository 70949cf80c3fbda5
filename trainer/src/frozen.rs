//! A trained actor frozen into plain f32 arrays with the bounds it was trained with: the
//! deterministic mean action (tanh(mean) + 1) / 2, de-normalised (Eq. 14), computed on the host
//! as the controller's inference does.
use controller::core::normalise;
use controller::Reference;
use msgs::State;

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

    /// Eq. (13) with this policy's bounds (or the raw values for the raw-observation ablation).
    pub fn observe(&self, raw: &[f64]) -> Vec<f32> {
        match self.obs_mode {
            ObsMode::Raw => raw.iter().map(|v| *v as f32).collect(),
            ObsMode::Normalised => raw
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    let (lo, hi) = (self.obs_min[i] as f64, self.obs_max[i] as f64);
                    ((x - lo) / (hi - lo)) as f32
                })
                .collect(),
        }
    }

    /// Eq. (14): the physical action of a normalised one.
    pub fn denormalise(&self, a: &[f32]) -> Vec<f64> {
        a.iter()
            .enumerate()
            .map(|(i, x)| {
                let (lo, hi) = (self.act_min[i] as f64, self.act_max[i] as f64);
                lo + *x as f64 * (hi - lo)
            })
            .collect()
    }

    /// nu_l [V] of a frozen tether policy at `s`.
    pub fn tether_action(&self, s: &State, rf: &Reference) -> [f64; 3] {
        let raw = normalise::tether_observation_raw(s, rf);
        let a = self.denormalise(&self.mean_action(&self.observe(&raw)));
        [a[0], a[1], a[2]]
    }

    /// u_l [m/s^2] of a frozen satellite policy at `s`.
    pub fn satellite_action(&self, s: &State, rf: &Reference) -> [f64; 6] {
        let raw = normalise::satellite_observation_raw(s, rf);
        let a = self.denormalise(&self.mean_action(&self.observe(&raw)));
        [a[0], a[1], a[2], a[3], a[4], a[5]]
    }
}
