//! `trainer bench`: SAC updates per second and environment steps per second of one config.
use std::time::Instant;

use crate::config::RunConfig;
use crate::error::RunError;
use crate::par::Threads;
use crate::replay::{Replay, Transition};
use crate::rng::Rng;
use crate::sac::Sac;
use crate::training_eval::make_env;
use crate::vec_env::VecEnv;

/// Throughput of one configuration.
#[derive(Debug, Clone, Copy)]
pub struct Bench {
    pub updates_per_s: f64,
    pub env_steps: u64,
    pub env_steps_per_s: f64,
    pub plant_steps_per_s: f64,
}

/// Measures SAC updates per second (batch from a replay filled with `updates` random
/// transitions, timed after 20 warm-up updates) and environment steps per second (with the
/// actor sampling each action). The updates run on `threads`.
pub fn bench(cfg: &RunConfig, updates: u64, threads: &Threads) -> Result<Bench, RunError> {
    let mut env = make_env(cfg)?;
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let mut rng = Rng::seeded(cfg.seed);
    let mut sac = Sac::new(od, ad, cfg.sac.clone(), &mut rng)?;
    sac.set_threads(threads.clone());
    let mut replay = Replay::new(od, ad, cfg.replay_capacity);
    // Plant + PD alone (random actions, no network).
    let n = updates.max(cfg.sac.batch as u64);
    let mut obs = env.reset(&mut rng);
    let t = Instant::now();
    for _ in 0..n {
        let a: Vec<f32> = (0..ad).map(|_| rng.uniform() as f32).collect();
        let st = env.step(&a);
        replay.push(&Transition {
            obs: &obs,
            act: &a,
            rew: st.reward as f32,
            next_obs: &st.obs,
            done: st.terminated as u8 as f32,
        });
        obs = if st.terminated || st.truncated {
            env.reset(&mut rng)
        } else {
            st.obs
        };
    }
    let plant_steps_per_s = n as f64 / t.elapsed().as_secs_f64();
    // Environment steps with the actor choosing the actions, `envs` environments at once
    // (one batched actor forward per step of them all).
    let k = cfg.envs.max(1);
    let mut vec = VecEnv::new(env, k);
    let mut all: Vec<Vec<f32>> = vec![obs];
    for i in 1..k {
        all.push(vec.env_mut(i).reset(&mut rng));
    }
    let rounds = n.div_ceil(k as u64);
    let t = Instant::now();
    for _ in 0..rounds {
        let views: Vec<&[f32]> = all.iter().map(|o| &o[..]).collect();
        let a = sac.sample_actions(&views, &mut rng)?;
        for (i, st) in vec.step(&a).into_iter().enumerate() {
            all[i] = if st.terminated || st.truncated {
                vec.env_mut(i).reset(&mut rng)
            } else {
                st.obs
            };
        }
    }
    let env_steps_per_s = (rounds * k as u64) as f64 / t.elapsed().as_secs_f64();
    // Updates, after 20 to warm the buffers and threads (as the PyTorch side does).
    for _ in 0..20 {
        let b = replay.sample(cfg.sac.batch, &mut rng);
        sac.update(&b, &mut rng)?;
    }
    let t = Instant::now();
    for _ in 0..updates {
        let b = replay.sample(cfg.sac.batch, &mut rng);
        sac.update(&b, &mut rng)?;
    }
    Ok(Bench {
        updates_per_s: updates as f64 / t.elapsed().as_secs_f64(),
        env_steps: n,
        env_steps_per_s,
        plant_steps_per_s,
    })
}
