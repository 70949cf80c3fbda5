use super::*;
use crate::replay::{Replay, Transition};

/// 300 one-step transitions of the 1-D toy problem (reward -x), drawn from `rng`.
fn toy_replay(rng: &mut Rng) -> Replay {
    let mut replay = Replay::new(1, 1, 1000);
    for _ in 0..300 {
        let x = [rng.uniform() as f32];
        let act = [rng.uniform() as f32];
        replay.push(&Transition {
            obs: &x,
            act: &act,
            rew: -x[0],
            next_obs: &x,
            done: 0.0,
        });
    }
    replay
}

fn small(hidden: usize, seed: u64) -> (Sac, Rng) {
    let mut rng = Rng::seeded(seed);
    let cfg = SacConfig {
        hidden: vec![hidden, hidden],
        batch: 64,
        lr: 1e-3,
        ..SacConfig::default()
    };
    (Sac::new(1, 1, cfg, &mut rng).unwrap(), rng)
}

/// log pi(a) must be the density of a = (tanh z + 1)/2 on [0, 1]: it integrates to one, and
/// matches log N(z) - log|da/dz| with the derivative taken numerically.
#[test]
fn log_prob_is_the_density_of_the_squashed_action_on_0_1() {
    let (sac, _) = small(8, 1);
    let obs = Tensor::from_slice(&[0.3f32], (1, 1), &Device::Cpu).unwrap();
    let (mean, log_std) = sac.actor.heads(&obs, true).unwrap();
    let mu = mean.to_vec2::<f32>().unwrap()[0][0] as f64;
    let sd = log_std.exp().unwrap().to_vec2::<f32>().unwrap()[0][0] as f64;
    // Integral over a in (0, 1) by the midpoint rule on z = atanh(2a - 1).
    let n = 4000;
    let mut integral = 0.0;
    for i in 0..n {
        let a = (i as f64 + 0.5) / n as f64;
        let z = (2.0 * a - 1.0).atanh();
        let eps = ((z - mu) / sd) as f32;
        let s = sac.actor.sample(&obs, &[eps], true).unwrap();
        let lp = s.log_prob.to_vec2::<f32>().unwrap()[0][0] as f64;
        let got_a = s.action.to_vec2::<f32>().unwrap()[0][0] as f64;
        assert!((got_a - a).abs() < 1e-4, "{got_a} vs {a}");
        integral += lp.exp() / n as f64;
        // Numeric change of variables at this z.
        let h = 1e-5;
        let dadz = (((z + h).tanh() + 1.0) / 2.0 - ((z - h).tanh() + 1.0) / 2.0) / (2.0 * h);
        let log_n = -0.5 * ((z - mu) / sd).powi(2) - sd.ln() - HALF_LN_2PI;
        if a > 0.01 && a < 0.99 {
            assert!(
                (lp - (log_n - dadz.ln())).abs() < 2e-3,
                "a={a}: {lp} vs {}",
                log_n - dadz.ln()
            );
        }
    }
    assert!(
        (integral - 1.0).abs() < 0.01,
        "density integrates to {integral}"
    );
}

/// A one-step problem: observe x in [0, 1], reward -(a - x)^2; SAC must learn a = x.
#[test]
fn sac_solves_a_one_dimensional_tracking_problem() {
    let (mut sac, mut rng) = small(32, 5);
    let mut replay = Replay::new(1, 1, 10_000);
    for step in 0..2500 {
        let x = [rng.uniform() as f32];
        let a = if step < 256 {
            vec![rng.uniform() as f32]
        } else {
            sac.sample_action(&x, &mut rng).unwrap()
        };
        let r = -10.0 * (a[0] - x[0]).powi(2);
        replay.push(&Transition {
            obs: &x,
            act: &a,
            rew: r,
            next_obs: &x,
            done: 1.0,
        });
        if step >= 256 {
            let b = replay.sample(64, &mut rng);
            sac.update(&b, &mut rng).unwrap();
        }
    }
    for x in [0.2f32, 0.5, 0.8] {
        let a = sac.actor.mean_action(&[x]).unwrap()[0];
        assert!((a - x).abs() < 0.08, "x={x}: mean action {a}");
    }
}

/// The residual start: the initial actor's mean is the middle of the range (u_l = 0 on
/// a symmetric range) and its log-std the configured one, whatever the observation.
#[test]
fn a_near_zero_actor_starts_at_the_middle_of_the_range_with_the_initial_log_std() {
    let mut rng = Rng::seeded(4);
    let cfg = SacConfig {
        near_zero_init: true,
        init_log_std: -1.5,
        ..SacConfig::default()
    };
    let sac = Sac::new(36, 6, cfg, &mut rng).unwrap();
    for x in [0.0f32, 0.3, 1.0] {
        let obs = Tensor::from_vec(vec![x; 36], (1, 36), &Device::Cpu).unwrap();
        let (mean, log_std) = sac.actor.heads(&obs, true).unwrap();
        for m in mean.to_vec2::<f32>().unwrap()[0].iter() {
            assert!(m.abs() < 0.05, "mean {m} at obs {x}");
        }
        for l in log_std.to_vec2::<f32>().unwrap()[0].iter() {
            assert!((l + 1.5).abs() < 0.05, "log std {l} at obs {x}");
        }
        for a in sac.actor.mean_action(&[x; 36]).unwrap() {
            assert!((a - 0.5).abs() < 0.03, "action {a}");
        }
    }
    // Without it, the default initialisation (the heads are not near zero everywhere).
    let mut rng = Rng::seeded(4);
    let plain = Sac::new(36, 6, SacConfig::default(), &mut rng).unwrap();
    let ones = Tensor::from_vec(vec![1.0f32; 36], (1, 36), &Device::Cpu).unwrap();
    let (_, ls) = plain.actor.heads(&ones, true).unwrap();
    assert!(ls.to_vec2::<f32>().unwrap()[0]
        .iter()
        .any(|l| (l + 1.5).abs() > 0.05));
}

/// A critic burn-in update moves the critics and nothing else.
#[test]
fn a_critic_only_update_leaves_the_actor_and_the_temperature_alone() {
    let (mut sac, mut rng) = small(16, 3);
    let replay = toy_replay(&mut rng);
    let (actor0, q0, alpha0) = (
        sac.actor.net.export().unwrap(),
        sac.q1.export().unwrap(),
        sac.alpha().unwrap(),
    );
    for _ in 0..5 {
        let b = replay.sample(64, &mut rng);
        sac.update_parts(&b, &mut rng, false).unwrap();
    }
    assert_eq!(sac.actor.net.export().unwrap(), actor0);
    assert_eq!(sac.alpha().unwrap(), alpha0);
    assert_ne!(sac.q1.export().unwrap(), q0);
    assert_eq!((sac.critic_opt.t, sac.actor_opt.t, sac.updates), (5, 0, 5));
    let b = replay.sample(64, &mut rng);
    sac.update(&b, &mut rng).unwrap();
    assert_ne!(sac.actor.net.export().unwrap(), actor0);
    assert_eq!((sac.critic_opt.t, sac.actor_opt.t), (6, 1));
}

/// The update learns the same bits on one thread and on two, at the shipped sizes'
/// shapes (a 64-wide critic on 21 inputs, batch 256) as on the small test networks.
#[test]
fn two_threads_learn_exactly_what_one_thread_learns() {
    for (od, ad, hidden, batch) in [(1, 1, 16, 64), (18, 3, 64, 256)] {
        let run = |threads: usize| {
            let mut rng = Rng::seeded(21);
            let cfg = SacConfig {
                hidden: vec![hidden, hidden],
                batch,
                ..SacConfig::default()
            };
            let mut sac = Sac::new(od, ad, cfg, &mut rng).unwrap();
            sac.set_threads(Threads::new(threads).unwrap());
            let mut replay = Replay::new(od, ad, 2000);
            for _ in 0..600 {
                let obs: Vec<f32> = (0..od).map(|_| rng.uniform() as f32).collect();
                let act: Vec<f32> = (0..ad).map(|_| rng.uniform() as f32).collect();
                replay.push(&Transition {
                    obs: &obs,
                    act: &act,
                    rew: -obs[0],
                    next_obs: &obs,
                    done: 0.0,
                });
            }
            let mut stats = Vec::new();
            for i in 0..8 {
                let b = replay.sample(batch, &mut rng);
                let st = sac.update_parts(&b, &mut rng, i >= 2).unwrap();
                // Bits: the critic-only updates report NaN actor figures.
                stats.push([st.critic_loss, st.actor_loss, st.alpha, st.entropy].map(f32::to_bits));
            }
            (
                stats,
                sac.actor.net.values().unwrap(),
                sac.q2.values().unwrap(),
                sac.q1_target.values().unwrap(),
                sac.critic_opt.v.clone(),
            )
        };
        let (one, two) = (run(1), run(2));
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(one.0, two.0, "update stats at hidden {hidden}");
        assert_eq!(bits(&one.1), bits(&two.1), "actor at hidden {hidden}");
        assert_eq!(bits(&one.2), bits(&two.2), "critic 2 at hidden {hidden}");
        assert_eq!(bits(&one.3), bits(&two.3), "target 1 at hidden {hidden}");
        assert_eq!(one.4, two.4, "critic moments at hidden {hidden}");
    }
}

/// Saving the agent and restoring it into a fresh one continues bit for bit.
#[test]
fn a_restored_agent_updates_exactly_as_the_original() {
    let (mut a, mut rng) = small(16, 9);
    let replay = toy_replay(&mut rng);
    for _ in 0..5 {
        let b = replay.sample(64, &mut rng);
        a.update(&b, &mut rng).unwrap();
    }
    let saved = a.tensors().unwrap();
    let (mut b, _) = small(16, 1234);
    b.restore(&saved, a.critic_opt.t, a.actor_opt.t, a.updates)
        .unwrap();
    let mut rng_b = Rng::from_state(&rng.state());
    for _ in 0..5 {
        let ba = replay.sample(64, &mut rng);
        let bb = replay.sample(64, &mut rng_b);
        let sa = a.update(&ba, &mut rng).unwrap();
        let sb = b.update(&bb, &mut rng_b).unwrap();
        assert_eq!(sa, sb);
    }
    let (ea, eb) = (a.actor.net.export().unwrap(), b.actor.net.export().unwrap());
    assert_eq!(ea, eb);
    assert_eq!(a.q2_target.export().unwrap(), b.q2_target.export().unwrap());
}

/// The largest difference of `ours` from `theirs` relative to the largest value of `theirs`.
fn rel_diff(ours: &[f32], theirs: &[f64]) -> f64 {
    assert_eq!(ours.len(), theirs.len(), "lengths differ");
    let scale = theirs.iter().fold(1e-6f64, |m, v| m.max(v.abs()));
    ours.iter()
        .zip(theirs)
        .map(|(a, b)| (*a as f64 - b).abs())
        .fold(0.0, f64::max)
        / scale
}

fn f64s(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .expect("an array")
        .iter()
        .map(|x| x.as_f64().expect("a number"))
        .collect()
}

fn f32s(v: &serde_json::Value) -> Vec<f32> {
    f64s(v).iter().map(|x| *x as f32).collect()
}

/// The agent, the batch and the noise (next, now) of a file of `scripts/match/fixed_batch.py`.
fn fixture(p: &serde_json::Value) -> (Sac, Batch, Vec<f32>, Vec<f32>) {
    let us = |k: &str| p[k].as_u64().expect("a size") as usize;
    let (od, ad) = (us("obs_dim"), us("act_dim"));
    let hidden: Vec<usize> = f64s(&p["hidden"]).iter().map(|h| *h as usize).collect();
    let cfg = SacConfig {
        hidden,
        gamma: p["gamma"].as_f64().unwrap(),
        target_entropy: Some(p["target_entropy"].as_f64().unwrap()),
        ..SacConfig::default()
    };
    let sac = Sac::new(od, ad, cfg, &mut Rng::seeded(0)).unwrap();
    for (net, key) in [
        (&sac.actor.net, "actor"),
        (&sac.q1, "q1"),
        (&sac.q2, "q2"),
        (&sac.q1_target, "q1_target"),
        (&sac.q2_target, "q2_target"),
    ] {
        let v = f32s(&p[key]);
        let n = v.len();
        net.params
            .set(&Tensor::from_vec(v, n, &Device::Cpu).unwrap())
            .unwrap();
    }
    let la = p["log_alpha"].as_f64().unwrap() as f32;
    sac.log_alpha
        .set(&Tensor::from_vec(vec![la], 1, &Device::Cpu).unwrap())
        .unwrap();
    let b = &p["batch"];
    let batch = Batch {
        len: b["rew"].as_array().unwrap().len(),
        obs: f32s(&b["obs"]),
        act: f32s(&b["act"]),
        rew: f32s(&b["rew"]),
        next_obs: f32s(&b["next_obs"]),
        done: f32s(&b["done"]),
    };
    (sac, batch, f32s(&p["eps_next"]), f32s(&p["eps_now"]))
}

/// Loads a file of `scripts/match/fixed_batch.py` into an agent and a batch, computes our
/// losses and gradients on them and holds them to PyTorch's (CleanRL's formulas), then runs
/// the file's number of updates on that batch and noise and holds the weights to PyTorch's
/// after as many (its Adam, the Polyak step); returns the largest relative difference of each,
/// by name.
fn check_against_pytorch(text: &str) -> Vec<(&'static str, f64)> {
    let p: serde_json::Value = serde_json::from_str(text).expect("a fixed_batch.py file");
    let (mut sac, batch, eps_next, eps_now) = fixture(&p);
    let losses = sac.losses(&batch, &eps_next, Some(&eps_now)).unwrap();
    let pi = losses.pi.expect("the actor's losses");
    let e = &p["expected"];
    let scalar = |t: &Tensor| vec![t.to_scalar::<f32>().unwrap()];
    let one = |k: &str| vec![e[k].as_f64().unwrap()];
    let grad = |loss: &Tensor, var: &Var| -> Vec<f32> {
        loss.backward()
            .unwrap()
            .get(var.as_tensor())
            .expect("a gradient")
            .flatten_all()
            .unwrap()
            .to_vec1::<f32>()
            .unwrap()
    };
    let lp: Vec<f32> = pi.log_prob.flatten_all().unwrap().to_vec1().unwrap();
    let mut diffs = vec![
        ("log_prob", rel_diff(&lp, &f64s(&e["log_prob"]))),
        (
            "critic_loss",
            rel_diff(&scalar(&losses.critic), &one("critic_loss")),
        ),
        (
            "actor_loss",
            rel_diff(&scalar(&pi.actor), &one("actor_loss")),
        ),
        (
            "alpha_loss",
            rel_diff(&scalar(&pi.alpha), &one("alpha_loss")),
        ),
        (
            "grad_q1",
            rel_diff(&grad(&losses.critic, &sac.q1.params), &f64s(&e["grad_q1"])),
        ),
        (
            "grad_q2",
            rel_diff(&grad(&losses.critic, &sac.q2.params), &f64s(&e["grad_q2"])),
        ),
        (
            "grad_actor",
            rel_diff(
                &grad(&pi.actor, &sac.actor.net.params),
                &f64s(&e["grad_actor"]),
            ),
        ),
        (
            "grad_log_alpha",
            rel_diff(&grad(&pi.alpha, &sac.log_alpha), &one("grad_log_alpha")),
        ),
    ];
    let after = &p["after"];
    assert_eq!(
        after["lr"].as_f64(),
        Some(sac.config.lr),
        "the fixture's learning rate"
    );
    assert_eq!(
        after["tau"].as_f64(),
        Some(sac.config.tau),
        "the fixture's tau"
    );
    for _ in 0..after["updates"].as_u64().expect("a number of updates") {
        sac.update_with_noise(&batch, &eps_next, Some(&eps_now))
            .unwrap();
    }
    for (name, net) in [
        ("after.actor", &sac.actor.net),
        ("after.q1", &sac.q1),
        ("after.q2", &sac.q2),
        ("after.q1_target", &sac.q1_target),
        ("after.q2_target", &sac.q2_target),
    ] {
        let key = name.trim_start_matches("after.");
        diffs.push((name, rel_diff(&net.values().unwrap(), &f64s(&after[key]))));
    }
    let la = sac.log_alpha.as_tensor().to_vec1::<f32>().unwrap();
    diffs.push((
        "after.log_alpha",
        rel_diff(&la, &[after["log_alpha"].as_f64().unwrap()]),
    ));
    diffs
}

fn assert_agreement(diffs: &[(&str, f64)], tolerance: f64) {
    // A NaN is a difference too.
    let bad: Vec<_> = diffs
        .iter()
        .filter(|(_, d)| d.is_nan() || *d > tolerance)
        .collect();
    assert!(
        bad.is_empty(),
        "relative differences from PyTorch above {tolerance}: {bad:?} (all: {diffs:?})"
    );
}

/// Our critic, actor and temperature losses and their gradients are PyTorch's (CleanRL's
/// formulas, SB3's scale of the critic and temperature losses) on one fixed batch with the
/// same weights and noise, and so are the weights after 20 updates on it (PyTorch's Adam, the
/// Polyak step): trainer/src/sac/fixed_batch.json, written by
/// `python scripts/match/fixed_batch.py` (its `command` says with which torch).
#[test]
fn losses_and_gradients_match_pytorch_on_a_fixed_batch() {
    let diffs = check_against_pytorch(include_str!("fixed_batch.json"));
    assert_agreement(&diffs, 1e-5);
}

/// The same on any file of `scripts/match/fixed_batch.py` named by `TTFS_FIXED_BATCH` (a
/// run's checkpoint: `--checkpoint RUN_DIR --out FILE`); prints the differences.
#[test]
#[ignore = "needs TTFS_FIXED_BATCH=FILE from scripts/match/fixed_batch.py"]
fn losses_and_gradients_match_the_fixture_in_ttfs_fixed_batch() {
    let path = std::env::var("TTFS_FIXED_BATCH").expect("TTFS_FIXED_BATCH=FILE");
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let diffs = check_against_pytorch(&text);
    println!("{path}: {diffs:?}");
    assert_agreement(&diffs, 1e-4);
}
