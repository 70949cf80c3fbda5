//! Writing and reading trained policies.
use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::env::{FormationEnv, ObsMode};
use crate::frozen::FrozenPolicy;
use crate::run::RunConfig;

/// The trainer's own actor file (JSON): the weights with what produced them.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ActorFile {
    pub level: String,
    pub sizes: Vec<usize>,
    pub obs_mode: ObsMode,
    pub obs_min: Vec<f32>,
    pub obs_max: Vec<f32>,
    pub act_min: Vec<f32>,
    pub act_max: Vec<f32>,
    pub seed: u64,
    pub steps: u64,
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
}

/// Writes `policy` as `<path>` (the trainer's JSON actor file).
pub fn write_policy(path: &Path, policy: &FrozenPolicy, env: &FormationEnv, cfg: &RunConfig, steps: u64) -> Result<(), String> {
    let f = ActorFile {
        level: format!("{:?}", env.kind()).to_lowercase(),
        sizes: policy.sizes.clone(),
        obs_mode: policy.obs_mode,
        obs_min: policy.obs_min.clone(),
        obs_max: policy.obs_max.clone(),
        act_min: policy.act_min.clone(),
        act_max: policy.act_max.clone(),
        seed: cfg.seed,
        steps,
        layers: policy.layers.clone(),
    };
    let text = serde_json::to_string(&f).expect("actor serialises");
    std::fs::write(path, text).map_err(|e| format!("{}: {e}", path.display()))
}

/// Reads a policy written by [`write_policy`].
pub fn load_frozen(path: &Path) -> Result<FrozenPolicy, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let f: ActorFile = serde_json::from_str(&text)
        .map_err(|e| format!("{} is not a trainer policy file: {e}", path.display()))?;
    let act_dim = f.act_min.len();
    Ok(FrozenPolicy {
        sizes: f.sizes,
        layers: f.layers,
        act_dim,
        obs_mode: f.obs_mode,
        obs_min: f.obs_min,
        obs_max: f.obs_max,
        act_min: f.act_min,
        act_max: f.act_max,
    })
}
