//! A vectorised environment (as SB3's `VecEnv`): K [`FormationEnv`]s stepped at once, each with
//! its own action, episode and dispersion draws, so that the actor samples the K actions in one
//! batched forward ([`crate::sac::Sac::sample_actions`]) and dispersion training collects K
//! transitions per step. With K = 1 it is the single environment, step for step.
use crate::env::{FormationEnv, Step};

/// K environments stepped together.
#[derive(Debug)]
pub struct VecEnv {
    envs: Vec<FormationEnv>,
}

impl VecEnv {
    /// `n` (>= 1) copies of `env`: the same level, scenario, config and dispersion; each
    /// draws its own episodes from its resets.
    pub fn new(env: FormationEnv, n: usize) -> VecEnv {
        let mut envs = Vec::with_capacity(n.max(1));
        for _ in 1..n.max(1) {
            envs.push(env.clone());
        }
        envs.insert(0, env);
        VecEnv { envs }
    }

    /// Number of environments.
    pub fn len(&self) -> usize {
        self.envs.len()
    }

    /// Never true (at least one environment).
    pub fn is_empty(&self) -> bool {
        self.envs.is_empty()
    }

    /// The first environment (what evaluations and exports are built on).
    pub fn first(&self) -> &FormationEnv {
        &self.envs[0]
    }

    /// Environment `i`.
    pub fn env_mut(&mut self, i: usize) -> &mut FormationEnv {
        &mut self.envs[i]
    }

    /// Steps environment `i` with `actions[i]`, for every `i`, in order.
    pub fn step(&mut self, actions: &[Vec<f32>]) -> Vec<Step> {
        assert_eq!(actions.len(), self.envs.len(), "one action per environment");
        self.envs
            .iter_mut()
            .zip(actions)
            .map(|(e, a)| e.step(a))
            .collect()
    }
}
