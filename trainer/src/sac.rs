//! Soft Actor-Critic (the paper's Algorithm 1, Eqs. 29-32): a tanh-Gaussian actor mapped to
//! [0, 1], twin critics with Polyak-averaged targets, a learned temperature with target entropy
//! -dim(a). Every random number comes from [`Rng`].
use std::collections::HashMap;

use candle_core::{DType, Device, Result, Tensor, Var};
use serde::{Deserialize, Serialize};

use crate::error::RestoreError;
use crate::nn::{twin_forward, Mlp};
use crate::optim::{polyak, Adam};
use crate::par::{self, Threads};
use crate::replay::Batch;
use crate::rng::Rng;

/// Bounds on the actor's log standard deviation (the usual SAC values).
pub const LOG_STD_MIN: f64 = -20.0;
pub const LOG_STD_MAX: f64 = 2.0;
const LN_2: f64 = std::f64::consts::LN_2;
const HALF_LN_2PI: f64 = 0.918_938_533_204_672_7;

/// SAC hyperparameters (Table 2 plus the usual defaults).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SacConfig {
    /// Hidden layer widths of actor and critics.
    pub hidden: Vec<usize>,
    /// Adam learning rate of actor, critics and temperature (Table 2: 3e-5; 3e-4 is the common
    /// default and learns faster).
    pub lr: f64,
    /// Adam learning rate of the actor alone when set (a slower actor than critics: two
    /// time scales, so the actor follows a critic that has settled).
    pub actor_lr: Option<f64>,
    /// Discount factor gamma.
    pub gamma: f64,
    /// Polyak coefficient tau of the target critics.
    pub tau: f64,
    /// Minibatch size N.
    pub batch: usize,
    /// Initial temperature.
    pub init_alpha: f64,
    /// Target entropy; `None` means -dim(a).
    pub target_entropy: Option<f64>,
    /// Residual-RL start: the actor's output layer is scaled by `init_head_scale`, its mean
    /// biases set to 0 (action 0.5, the middle of the range: u_l = 0 for the symmetric
    /// satellite range) and its log-std biases to `init_log_std`, so the first policy is
    /// the baseline plus small noise. `false`: PyTorch's default initialisation throughout.
    pub near_zero_init: bool,
    /// Log standard deviation of the initial actor when `near_zero_init`.
    pub init_log_std: f64,
    /// Scale of the initial output-layer weights when `near_zero_init`.
    pub init_head_scale: f64,
    /// The initial actor's mean action in [0, 1] per dimension when `near_zero_init`
    /// (empty: 0.5, the middle of the range). For the tether agent, 0.84375 is
    /// nu_l = +5.5 V of the [-8, 8] V range: the reel's feed-forward a ke / Dr for the
    /// 1 m/s ramp, which removes PD's 0.79 m ramp lag (docs/model.md).
    pub init_action: Vec<f64>,
}

impl Default for SacConfig {
    fn default() -> Self {
        SacConfig {
            hidden: vec![64, 64],
            lr: 3e-4,
            actor_lr: None,
            gamma: 0.99,
            tau: 0.005,
            batch: 256,
            init_alpha: 0.1,
            target_entropy: None,
            near_zero_init: false,
            init_log_std: -1.5,
            init_head_scale: 0.01,
            init_action: Vec::new(),
        }
    }
}

/// What one update measured.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct UpdateStats {
    pub critic_loss: f32,
    pub actor_loss: f32,
    pub alpha: f32,
    pub entropy: f32,
}

/// The losses of one update ([`Sac::losses`]), scalars whose backward gives the gradients.
pub struct Losses {
    /// Eq. (29) of both critics: 1/2 mean (Q1 - y)^2 + 1/2 mean (Q2 - y)^2.
    pub critic: Tensor,
    /// The actor's and the temperature's, when the update includes them.
    pub pi: Option<PolicyLosses>,
}

/// The actor's and the temperature's losses of one update.
pub struct PolicyLosses {
    /// Eq. (31): mean (alpha log pi(a~|s) - min Q(s, a~)).
    pub actor: Tensor,
    /// Eq. (32): -log_alpha mean (log pi(a~|s) + H0).
    pub alpha: Tensor,
    /// log pi(a~|s) [N, 1], detached.
    pub log_prob: Tensor,
}

/// The tanh-Gaussian actor: obs -> (mean, log_std) -> a = (tanh(mean + std eps) + 1) / 2.
#[derive(Debug)]
pub struct Actor {
    pub net: Mlp,
    pub act_dim: usize,
}

/// A sampled action with its log-density in the [0, 1] action space.
pub struct Sampled {
    /// [batch, act_dim], in [0, 1].
    pub action: Tensor,
    /// [batch, 1].
    pub log_prob: Tensor,
}

impl Actor {
    pub fn new(
        obs_dim: usize,
        act_dim: usize,
        hidden: &[usize],
        rng: &mut Rng,
        dev: &Device,
    ) -> Result<Actor> {
        let mut sizes = vec![obs_dim];
        sizes.extend_from_slice(hidden);
        sizes.push(2 * act_dim);
        Ok(Actor {
            net: Mlp::new(&sizes, rng, dev)?,
            act_dim,
        })
    }

    /// (mean, log_std), each [batch, act_dim].
    pub fn heads(&self, obs: &Tensor, detached: bool) -> Result<(Tensor, Tensor)> {
        let out = self.net.forward(obs, detached)?;
        let mean = out.narrow(1, 0, self.act_dim)?;
        let log_std = out
            .narrow(1, self.act_dim, self.act_dim)?
            .clamp(LOG_STD_MIN, LOG_STD_MAX)?;
        Ok((mean, log_std))
    }

    /// Reparameterised sample with `eps` ~ N(0, I) of shape [batch, act_dim] (row-major).
    ///
    /// log pi(a) = sum_j [ log N(eps_j) - log std_j - log(1 - tanh(z_j)^2) + log 2 ], the last two
    /// terms being the change of variables z -> tanh z -> (tanh z + 1) / 2; log(1 - tanh^2 z) is
    /// computed stably as 2 (log 2 - z - softplus(-2 z)).
    pub fn sample(&self, obs: &Tensor, eps: &[f32], detached: bool) -> Result<Sampled> {
        let (mean, log_std) = self.heads(obs, detached)?;
        let (b, a) = mean.dims2()?;
        let eps_t = Tensor::from_slice(eps, (b, a), obs.device())?;
        let z = (&mean + log_std.exp()?.mul(&eps_t)?)?;
        let action = z.tanh()?.affine(0.5, 0.5)?;
        // Gaussian part that does not depend on the parameters, per row.
        let gauss: Vec<f32> = eps
            .chunks(a)
            .map(|row| {
                (row.iter()
                    .map(|e| -0.5 * (*e as f64) * (*e as f64))
                    .sum::<f64>()
                    - a as f64 * HALF_LN_2PI
                    + a as f64 * LN_2) as f32
            })
            .collect();
        let gauss = Tensor::from_vec(gauss, (b, 1), obs.device())?;
        let m2z = z.affine(-2.0, 0.0)?;
        let softplus = (m2z.relu()? + m2z.abs()?.neg()?.exp()?.affine(1.0, 1.0)?.log()?)?;
        let log_1m_t2 = (z + softplus)?.affine(-2.0, 2.0 * LN_2)?;
        let log_prob = ((gauss - log_std.sum_keepdim(1)?)? - log_1m_t2.sum_keepdim(1)?)?;
        Ok(Sampled { action, log_prob })
    }

    /// The deterministic test-time action (tanh(mean) + 1) / 2 of one observation.
    pub fn mean_action(&self, obs: &[f32]) -> Result<Vec<f32>> {
        let x = Tensor::from_slice(obs, (1, obs.len()), &Device::Cpu)?;
        let (mean, _) = self.heads(&x, true)?;
        mean.tanh()?
            .affine(0.5, 0.5)?
            .flatten_all()?
            .to_vec1::<f32>()
    }
}

/// The SAC agent: actor, twin critics, their targets, temperature and optimisers.
pub struct Sac {
    pub config: SacConfig,
    pub obs_dim: usize,
    pub act_dim: usize,
    pub actor: Actor,
    pub q1: Mlp,
    pub q2: Mlp,
    pub q1_target: Mlp,
    pub q2_target: Mlp,
    pub log_alpha: Var,
    pub actor_opt: Adam,
    pub critic_opt: Adam,
    pub alpha_opt: Adam,
    pub updates: u64,
    /// The threads of [`Sac::update`] (results do not depend on them).
    pub threads: Threads,
    device: Device,
}

impl Sac {
    pub fn new(obs_dim: usize, act_dim: usize, config: SacConfig, rng: &mut Rng) -> Result<Sac> {
        let dev = Device::Cpu;
        let actor = Actor::new(obs_dim, act_dim, &config.hidden, rng, &dev)?;
        if config.near_zero_init {
            // After the default draw, so the RNG stream (and every other network) is the same
            // with and without it.
            let last = actor.net.arch.layers() - 1;
            actor.net.edit_layer(last, |w, b| {
                let scale = config.init_head_scale as f32;
                w.iter_mut().for_each(|w| *w *= scale);
                for (i, b) in b.iter_mut().enumerate() {
                    *b = if i < act_dim {
                        // The mean z with (tanh z + 1) / 2 = the initial action.
                        config
                            .init_action
                            .get(i)
                            .map_or(0.0, |a| (2.0 * a - 1.0).atanh() as f32)
                    } else {
                        config.init_log_std as f32
                    };
                }
            })?;
        }
        let mut qs = vec![obs_dim + act_dim];
        qs.extend_from_slice(&config.hidden);
        qs.push(1);
        let q1 = Mlp::new(&qs, rng, &dev)?;
        let q2 = Mlp::new(&qs, rng, &dev)?;
        let q1_target = Mlp::new(&qs, rng, &dev)?;
        let q2_target = Mlp::new(&qs, rng, &dev)?;
        q1_target.copy_from(&q1)?;
        q2_target.copy_from(&q2)?;
        let log_alpha = Var::from_vec(vec![config.init_alpha.ln() as f32], 1, &dev)?;
        let actor_opt = Adam::for_networks(&[&actor.net], config.actor_lr.unwrap_or(config.lr));
        let critic_opt = Adam::for_networks(&[&q1, &q2], config.lr);
        let alpha_opt = Adam::new(&[&log_alpha], config.lr);
        Ok(Sac {
            config,
            obs_dim,
            act_dim,
            actor,
            q1,
            q2,
            q1_target,
            q2_target,
            log_alpha,
            actor_opt,
            critic_opt,
            alpha_opt,
            updates: 0,
            threads: Threads::default(),
            device: dev,
        })
    }

    /// Runs the updates on `threads` from now on.
    pub fn set_threads(&mut self, threads: Threads) {
        self.threads = threads;
    }

    pub fn target_entropy(&self) -> f64 {
        self.config.target_entropy.unwrap_or(-(self.act_dim as f64))
    }

    pub fn alpha(&self) -> Result<f32> {
        Ok(self.log_alpha.as_tensor().exp()?.to_vec1::<f32>()?[0])
    }

    /// A stochastic action in [0, 1] for one observation (exploration).
    pub fn sample_action(&self, obs: &[f32], rng: &mut Rng) -> Result<Vec<f32>> {
        let eps: Vec<f32> = (0..self.act_dim).map(|_| rng.normal() as f32).collect();
        let x = Tensor::from_slice(obs, (1, obs.len()), &self.device)?;
        self.actor
            .sample(&x, &eps, true)?
            .action
            .flatten_all()?
            .to_vec1::<f32>()
    }

    /// [`Sac::sample_action`] for the observations of many environments at once (a vectorised
    /// environment): the noise drawn environment by environment, in order, then one forward of
    /// the whole batch. One observation is exactly [`Sac::sample_action`].
    pub fn sample_actions(&self, obs: &[&[f32]], rng: &mut Rng) -> Result<Vec<Vec<f32>>> {
        if let [one] = obs {
            return Ok(vec![self.sample_action(one, rng)?]);
        }
        let n = obs.len();
        let eps: Vec<f32> = (0..n * self.act_dim).map(|_| rng.normal() as f32).collect();
        let flat: Vec<f32> = obs.concat();
        let x = Tensor::from_vec(flat, (n, self.obs_dim), &self.device)?;
        self.actor.sample(&x, &eps, true)?.action.to_vec2::<f32>()
    }

    /// (Q1, Q2) of the critics `a` and `b` at (obs, act), each [batch, 1].
    fn twin_q(
        a: &Mlp,
        b: &Mlp,
        obs: &Tensor,
        act: &Tensor,
        detached: bool,
    ) -> Result<(Tensor, Tensor)> {
        twin_forward(a, b, &Tensor::cat(&[obs, act], 1)?, detached)
    }

    /// One gradient step of critics, actor and temperature on `batch`, then the Polyak update.
    /// The three losses touch disjoint parameters (targets and cross terms use detached
    /// weights), so one backward pass serves all three.
    pub fn update(&mut self, batch: &Batch, rng: &mut Rng) -> Result<UpdateStats> {
        self.update_parts(batch, rng, true)
    }

    /// [`Sac::update`], or with `actor = false` the critics alone (a critic burn-in: the
    /// actor and the temperature stay as they are while the critics learn the initial
    /// policy's values, so a random critic never drags a residual actor off the baseline).
    pub fn update_parts(
        &mut self,
        batch: &Batch,
        rng: &mut Rng,
        actor: bool,
    ) -> Result<UpdateStats> {
        let threads = self.threads.clone();
        threads.install(|| self.update_on_threads(batch, rng, actor))
    }

    fn update_on_threads(
        &mut self,
        batch: &Batch,
        rng: &mut Rng,
        actor: bool,
    ) -> Result<UpdateStats> {
        // The noise is drawn first, in the order it always was (next, then now).
        let n_eps = batch.len * self.act_dim;
        let eps_next: Vec<f32> = (0..n_eps).map(|_| rng.normal() as f32).collect();
        let eps_now: Option<Vec<f32>> =
            actor.then(|| (0..n_eps).map(|_| rng.normal() as f32).collect());
        self.update_with_noise(batch, &eps_next, eps_now.as_deref())
    }

    /// One update ([`Sac::update_parts`]) with the noise given, as [`Sac::losses`] takes it
    /// (`eps_now = None`: the critics alone).
    pub fn update_with_noise(
        &mut self,
        batch: &Batch,
        eps_next: &[f32],
        eps_now: Option<&[f32]>,
    ) -> Result<UpdateStats> {
        let alpha = self.alpha()?;
        let losses = self.losses(batch, eps_next, eps_now)?;
        let critic_loss = losses.critic;

        let Some(pi) = losses.pi else {
            let grads = critic_loss.backward()?;
            self.critic_opt
                .step(&[&self.q1.params, &self.q2.params], &grads)?;
            self.polyak()?;
            self.updates += 1;
            return Ok(UpdateStats {
                critic_loss: critic_loss.to_scalar::<f32>()?,
                actor_loss: f32::NAN,
                alpha,
                entropy: f32::NAN,
            });
        };

        let total = ((&critic_loss + &pi.actor)? + &pi.alpha)?;
        let grads = total.backward()?;
        let (critic_vars, actor_vars) =
            ([&self.q1.params, &self.q2.params], [&self.actor.net.params]);
        let (critic_opt, actor_opt) = (&mut self.critic_opt, &mut self.actor_opt);
        let (c, a) = par::join(
            || critic_opt.step(&critic_vars, &grads),
            || actor_opt.step(&actor_vars, &grads),
        );
        c?;
        a?;
        self.alpha_opt.step(&[&self.log_alpha], &grads)?;
        self.polyak()?;
        self.updates += 1;
        Ok(UpdateStats {
            critic_loss: critic_loss.to_scalar::<f32>()?,
            actor_loss: pi.actor.to_scalar::<f32>()?,
            alpha,
            entropy: -pi.log_prob.mean_all()?.to_scalar::<f32>()?,
        })
    }

    /// The losses of one update on `batch` with the noise given: `eps_next` [N, act] for the
    /// target's a' ~ pi(.|s'), `eps_now` [N, act] for the actor's a~ ~ pi(.|s) (`None`: the
    /// critics alone). The three touch disjoint parameters (targets and cross terms use
    /// detached weights), so one backward pass of their sum serves all three.
    pub fn losses(
        &self,
        batch: &Batch,
        eps_next: &[f32],
        eps_now: Option<&[f32]>,
    ) -> Result<Losses> {
        let (n, od, ad) = (batch.len, self.obs_dim, self.act_dim);
        for (what, eps) in [("eps_next", Some(eps_next)), ("eps_now", eps_now)] {
            if let Some(eps) = eps {
                if eps.len() != n * ad {
                    candle_core::bail!(
                        "{what} holds {} values; a batch of {n} with {ad} actions needs {}",
                        eps.len(),
                        n * ad
                    );
                }
            }
        }
        let dev = &self.device;
        let obs = Tensor::from_slice(&batch.obs, (n, od), dev)?; // [N, obs]
        let act = Tensor::from_slice(&batch.act, (n, ad), dev)?; // [N, act]
        let rew = Tensor::from_slice(&batch.rew, (n, 1), dev)?; // [N, 1]
        let next_obs = Tensor::from_slice(&batch.next_obs, (n, od), dev)?; // [N, obs]
        let not_done: Vec<f32> = batch.done.iter().map(|d| 1.0 - d).collect();
        let not_done = Tensor::from_vec(not_done, (n, 1), dev)?; // [N, 1]
        let alpha = self.alpha()? as f64;
        let gamma = self.config.gamma;

        // The three forward passes below depend only on the batch and the current weights,
        // so they run side by side when there is a second thread.
        let (y, (q, now)) = par::join(
            // Eq. (30): y = r + gamma (1 - done) (min Q_target(s', a') - alpha log pi(a'|s')).
            || -> Result<Tensor> {
                let next = self.actor.sample(&next_obs, eps_next, true)?;
                let (q1t, q2t) = Sac::twin_q(
                    &self.q1_target,
                    &self.q2_target,
                    &next_obs,
                    &next.action,
                    true,
                )?;
                let soft_v = (q1t.minimum(&q2t)? - next.log_prob.affine(alpha, 0.0)?)?;
                Ok((rew + (soft_v * not_done)?.affine(gamma, 0.0)?)?.detach()) // [N, 1]
            },
            || {
                par::join(
                    || Sac::twin_q(&self.q1, &self.q2, &obs, &act, false),
                    // Eq. (31)'s terms: a~ ~ pi(.|s) and the detached critics at (s, a~).
                    || -> Result<Option<(Sampled, Tensor, Tensor)>> {
                        let Some(eps_now) = eps_now else {
                            return Ok(None);
                        };
                        let now = self.actor.sample(&obs, eps_now, false)?;
                        let (q1p, q2p) = Sac::twin_q(&self.q1, &self.q2, &obs, &now.action, true)?;
                        Ok(Some((now, q1p, q2p)))
                    },
                )
            },
        );
        let (y, (q1, q2), now) = (y?, q?, now?);

        // Eq. (29): 1/2 (Q - y)^2 for each critic.
        let critic =
            ((q1 - &y)?.sqr()?.mean_all()? + (q2 - &y)?.sqr()?.mean_all()?)?.affine(0.5, 0.0)?;
        let Some((now, q1p, q2p)) = now else {
            return Ok(Losses { critic, pi: None });
        };

        // Eq. (31): alpha log pi(a~|s) - min Q(s, a~), critics detached.
        let actor = (now.log_prob.affine(alpha, 0.0)? - q1p.minimum(&q2p)?)?.mean_all()?;

        // Eq. (32): -log_alpha (log pi + H0), log pi detached.
        let log_prob = now.log_prob.detach();
        let lp_plus_h0 = log_prob.affine(1.0, self.target_entropy())?.mean_all()?;
        let alpha = (self.log_alpha.as_tensor() * lp_plus_h0.reshape(1)?)?
            .neg()?
            .sum_all()?;
        Ok(Losses {
            critic,
            pi: Some(PolicyLosses {
                actor,
                alpha,
                log_prob,
            }),
        })
    }

    /// The Polyak step of both target critics, side by side when there are two threads.
    fn polyak(&self) -> Result<()> {
        let tau = self.config.tau;
        let (a, b) = par::join(
            || polyak(&self.q1_target, &self.q1, tau),
            || polyak(&self.q2_target, &self.q2, tau),
        );
        a.and(b)
    }

    /// All networks, the temperature and the optimiser moments as safetensors.
    pub fn tensors(&self) -> Result<HashMap<String, Tensor>> {
        let mut m = HashMap::new();
        self.actor.net.save_into("actor", &mut m)?;
        self.q1.save_into("q1", &mut m)?;
        self.q2.save_into("q2", &mut m)?;
        self.q1_target.save_into("q1_target", &mut m)?;
        self.q2_target.save_into("q2_target", &mut m)?;
        m.insert("log_alpha".into(), self.log_alpha.as_detached_tensor());
        self.actor_opt.save_into("opt_actor", &mut m)?;
        self.critic_opt.save_into("opt_critic", &mut m)?;
        self.alpha_opt.save_into("opt_alpha", &mut m)?;
        Ok(m)
    }

    /// Restores what [`Sac::tensors`] wrote; the step counters come from the checkpoint's meta
    /// (`opt_steps` of the critics, `actor_opt_steps` of the actor and temperature, which lag
    /// after a critic burn-in).
    pub fn restore(
        &mut self,
        m: &HashMap<String, Tensor>,
        opt_steps: u64,
        actor_opt_steps: u64,
        updates: u64,
    ) -> std::result::Result<(), RestoreError> {
        self.actor.net.load_from("actor", m)?;
        self.q1.load_from("q1", m)?;
        self.q2.load_from("q2", m)?;
        self.q1_target.load_from("q1_target", m)?;
        self.q2_target.load_from("q2_target", m)?;
        let la = m.get("log_alpha").ok_or(RestoreError::NoTemperature)?;
        self.log_alpha.set(&la.to_dtype(DType::F32)?)?;
        self.actor_opt.load_from("opt_actor", m)?;
        self.critic_opt.load_from("opt_critic", m)?;
        self.alpha_opt.load_from("opt_alpha", m)?;
        self.actor_opt.t = actor_opt_steps;
        self.critic_opt.t = opt_steps;
        self.alpha_opt.t = actor_opt_steps;
        self.updates = updates;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
