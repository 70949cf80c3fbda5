//! The training loop (Algorithm 1): interaction, replay, one update per environment step,
//! deterministic evaluations on the full deployment, checkpoints with exact resume, curves and
//! a progress bar.
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};

use crate::checkpoint::{load_checkpoint, save_checkpoint, Meta};
use crate::curves::write_csvs;
use crate::env::worst_reward;
use crate::error::io;
use crate::par::Threads;
use crate::replay::{Replay, Transition};
use crate::rng::Rng;
use crate::sac::Sac;
use crate::vec_env::VecEnv;

pub use crate::bench::{bench, Bench};
pub use crate::config::{RunConfig, Selection, WarmupMode};
pub use crate::curves::{read_curves, EpisodeRow, EvalRow};
pub use crate::error::RunError;
pub use crate::training_eval::{evaluate, freeze, make_env};

/// One environment's running episode.
struct Episode {
    obs: Vec<f32>,
    t0: f64,
    reward: f64,
    length: u64,
}

/// What a finished run measured.
#[derive(Debug, Clone)]
pub struct Summary {
    pub out: PathBuf,
    pub curves: Vec<EpisodeRow>,
    pub evals: Vec<EvalRow>,
    pub updates: u64,
    pub update_seconds: f64,
    pub env_steps: u64,
    pub env_seconds: f64,
    pub wall_seconds: f64,
}

/// A log line above the bar, or on stderr when it is not a terminal (nohup, CI), where the
/// bar is hidden and would swallow the line.
fn log(bar: &ProgressBar, line: String) {
    if bar.is_hidden() {
        eprintln!("{line}");
    } else {
        bar.println(line);
    }
}

/// Called with the path of each new best policy.
pub type OnBest = Box<dyn Fn(&Path)>;

/// The files a run writes into its folder ([`train`]); a folder that holds any of them holds
/// an earlier run, refused unless `force` ([`RunOptions::force`]) or continued (`resume`).
pub const TRAIN_FILES: &[&str] = &[
    "config.toml",
    "curves.csv",
    "evals.csv",
    "curves.png",
    "checkpoint.safetensors",
    "checkpoint.safetensors.tmp",
    "checkpoint.json",
    "final.actor.json",
    "best.actor.json",
    "evals",
    "timing.txt",
];

/// Options that do not change what is learned.
#[derive(Default)]
pub struct RunOptions {
    /// Continue from `out/checkpoint.*` with the config saved in `out/config.toml`.
    pub resume: bool,
    /// Replace an earlier run's files in `out` ([`TRAIN_FILES`]) instead of refusing the
    /// folder; ignored with `resume`.
    pub force: bool,
    /// Hide the progress bar and the periodic log lines.
    pub quiet: bool,
    /// Called with each new best policy (for `--push`).
    pub on_best: Option<OnBest>,
    /// Threads of the SAC update (the same run with any count).
    pub threads: Threads,
}

/// Trains one agent into directory `out`: `config.toml`, `curves.csv`, `evals.csv`,
/// `curves.png`, `checkpoint.*`, `final.actor.json` and `best.actor.json` (the best
/// deterministic evaluation so far). The folder is taken as every command takes its `--out`
/// ([`msgs::file::take_out_folder`]): locked while the run goes, and one that holds an earlier
/// run's files ([`TRAIN_FILES`]) is refused unless `resume` continues that run or `force`
/// replaces its files.
pub fn train(cfg: &RunConfig, out: &Path, opts: &RunOptions) -> Result<Summary, RunError> {
    cfg.validate()?;
    // The environment first: a spec or policy it refuses leaves nothing written.
    let env = make_env(cfg)?;
    let earlier: &[&str] = if opts.resume { &[] } else { TRAIN_FILES };
    let _lock = msgs::file::take_out_folder(out, earlier, opts.force && !opts.resume).map_err(
        |e| match e {
            // Resuming, only a link can be in the way, and --force does not go with --resume.
            msgs::file::OutFolderError::Holds { path, found } if opts.resume => {
                RunError::Checkpoint(format!(
                    "{} holds {} (a link is never followed or written through); remove it \
                     and resume again",
                    path.display(),
                    found.join(", ")
                ))
            }
            e => RunError::Out(e),
        },
    )?;
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let mut rng = Rng::seeded(cfg.seed);
    let mut sac = Sac::new(od, ad, cfg.sac_config(), &mut rng)?;
    sac.set_threads(opts.threads.clone());
    let mut replay = Replay::new(od, ad, cfg.replay_capacity);
    let cfg_path = out.join("config.toml");
    let mut meta = Meta {
        total_steps: 0,
        episode: 0,
        rng_seed: vec![],
        rng_stream: 0,
        rng_word_pos: String::new(),
        opt_steps: 0,
        actor_opt_steps: None,
        updates: 0,
        replay_head: 0,
        replay_len: 0,
        curves: vec![],
        evals: vec![],
        best_reward: None,
        update_seconds: 0.0,
        env_seconds: 0.0,
    };
    if opts.resume {
        let saved = RunConfig::load(&cfg_path)?;
        if saved.seed != cfg.seed
            || saved.level != cfg.level
            || saved.sac != cfg.sac
            || saved.env != cfg.env
            || saved.dispersion != cfg.dispersion
        {
            return Err(RunError::Checkpoint(format!(
                "{} was made with another config (seed, level, sac, env or dispersion differ); \
                 resume with the same options or start a new --out directory",
                cfg_path.display()
            )));
        }
        let (m, r) = load_checkpoint(out, &mut sac, &mut replay)?;
        meta = m;
        rng = r;
    }
    let text = toml::to_string(cfg).expect("config serialises");
    io(&cfg_path, fs::write(&cfg_path, text))?;

    let gamma = cfg.sac.gamma;
    let fail_bootstrap = if cfg.failure_value {
        gamma * worst_reward(&cfg.env.rewards, cfg.level) / (1.0 - gamma)
    } else {
        0.0
    };
    let bar = if opts.quiet {
        ProgressBar::hidden()
    } else {
        let b = ProgressBar::new(cfg.total_steps);
        b.set_style(
            ProgressStyle::with_template(
                "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} steps ({per_sec}, eta {eta}) {msg}",
            )
            .expect("template is valid"),
        );
        b.set_prefix(format!("{:?}", cfg.level).to_lowercase());
        b.set_position(meta.total_steps);
        b
    };
    let wall = Instant::now();
    let next_multiple = |every: u64| {
        meta.total_steps
            .checked_div(every)
            .map_or(u64::MAX, |k| (k + 1) * every)
    };
    let mut next_ckpt = next_multiple(cfg.checkpoint_every);
    let mut next_eval = next_multiple(cfg.eval_every);
    let mut next_log = meta.total_steps + 10_000;
    // K environments (`envs`); each runs its own episode. With one, an episode runs to its
    // end before the loop looks at `total_steps`, as the single environment always did.
    let n_envs = cfg.envs.max(1);
    let mut envs = VecEnv::new(env, n_envs);
    let mut running: Vec<Option<Episode>> = (0..n_envs).map(|_| None).collect();
    let (mut ep_reward, mut ep_len) = (0.0, 0u64);
    loop {
        let idle = running.iter().all(Option::is_none);
        if meta.total_steps >= cfg.total_steps && (n_envs > 1 || idle) {
            break;
        }
        for (i, slot) in running.iter_mut().enumerate() {
            if slot.is_none() {
                let e = envs.env_mut(i);
                let obs = e.try_reset(&mut rng).map_err(RunError::Env)?;
                *slot = Some(Episode {
                    t0: e.state().t,
                    obs,
                    reward: 0.0,
                    length: 0,
                });
            }
        }
        let te = Instant::now();
        let actions: Vec<Vec<f32>> =
            if meta.total_steps < cfg.warmup_steps && cfg.warmup == WarmupMode::Uniform {
                (0..n_envs)
                    .map(|_| (0..ad).map(|_| rng.uniform() as f32).collect())
                    .collect()
            } else {
                let obs: Vec<&[f32]> = running
                    .iter()
                    .map(|e| e.as_ref().map_or(&[][..], |e| &e.obs[..]))
                    .collect();
                sac.sample_actions(&obs, &mut rng)?
            };
        let steps = envs.step(&actions);
        meta.env_seconds += te.elapsed().as_secs_f64();
        let mut ended = false;
        for (i, (st, a)) in steps.into_iter().zip(&actions).enumerate() {
            let te = Instant::now();
            let Some(ep) = running[i].as_mut() else {
                continue;
            };
            ep.reward += st.reward;
            ep.length += st.periods;
            meta.total_steps += 1;
            // The agent learns the mean reward per control period of its decision, so the
            // reward scale (and the failure value) is independent of the action repeat.
            let r = st.reward / st.periods as f64;
            let (rew, done) = if st.terminated {
                ((r + fail_bootstrap) as f32, 1.0)
            } else {
                (r as f32, 0.0)
            };
            replay.push(&Transition {
                obs: &ep.obs,
                act: a,
                rew,
                next_obs: &st.obs,
                done,
            });
            ep.obs = st.obs;
            meta.env_seconds += te.elapsed().as_secs_f64();
            if meta.total_steps >= cfg.warmup_steps {
                let tu = Instant::now();
                let batch = replay.sample(cfg.sac.batch, &mut rng);
                let actor = sac.updates >= cfg.actor_delay;
                sac.update_parts(&batch, &mut rng, actor)?;
                meta.update_seconds += tu.elapsed().as_secs_f64();
            }
            // With one environment `total_steps` is reached at an episode end, never inside
            // one, so a run stopped there and resumed continues exactly as one that never
            // stopped.
            if st.terminated || st.truncated {
                let ep = running[i].take().expect("a running episode");
                (ep_reward, ep_len) = (ep.reward, ep.length);
                meta.episode += 1;
                meta.curves.push(EpisodeRow {
                    episode: meta.episode,
                    total_steps: meta.total_steps,
                    reward: ep.reward,
                    length: ep.length,
                    t0: ep.t0,
                    terminated: st.terminated,
                });
                bar.set_position(meta.total_steps);
                bar.set_message(format!(
                    "episode {} reward {:.1} len {}",
                    meta.episode, ep.reward, ep.length
                ));
                ended = true;
            }
        }
        // Evaluations and checkpoints come at episode ends; with several environments also at
        // the end of the run (which several environments reach mid-episode).
        let last = n_envs > 1 && meta.total_steps >= cfg.total_steps;
        if !(ended || last) {
            continue;
        }
        let env = envs.first();
        if meta.total_steps >= next_eval || meta.total_steps >= cfg.total_steps {
            next_eval = (meta.total_steps / cfg.eval_every.max(1) + 1) * cfg.eval_every.max(1);
            let policy = freeze(&sac, env)?;
            let row = evaluate(env, &policy, meta.total_steps);
            meta.evals.push(row);
            write_csvs(out, &meta.curves, &meta.evals)?;
            // Best = survives longest, then the highest reward: a policy that fails early
            // collects fewer (negative) rewards and must not win on that.
            if cfg.keep_evaluated {
                let d = out.join("evals");
                io(&d, fs::create_dir_all(&d))?;
                let p = d.join(format!("step-{}.actor.json", meta.total_steps));
                crate::export::write_policy(&p, &policy, env, cfg, meta.total_steps)
                    .map_err(RunError::Policy)?;
            }
            let score = row.score_by(cfg.selection, &meta.evals[0], cfg.selection_tolerance);
            if meta.best_reward.is_none_or(|b| score > b) {
                meta.best_reward = Some(score);
                let p = out.join("best.actor.json");
                crate::export::write_policy(&p, &policy, env, cfg, meta.total_steps)
                    .map_err(RunError::Policy)?;
                if let Some(f) = &opts.on_best {
                    f(&p);
                }
            }
        }
        if !opts.quiet && meta.total_steps >= next_log {
            next_log = meta.total_steps + 10_000;
            let last = meta.evals.last();
            log(
                &bar,
                format!(
                "[{:?}] step {} episode {} reward {:.1} len {} | updates/s {:.0} env steps/s {:.0} \
                 alpha {:.4} | last eval reward {:.1} len {} ss error {:.4} m (max abs {:.4} m) ISV {:.2}",
                cfg.level,
                meta.total_steps,
                meta.episode,
                ep_reward,
                ep_len,
                sac.updates as f64 / meta.update_seconds.max(1e-9),
                meta.total_steps as f64 / meta.env_seconds.max(1e-9),
                sac.alpha()?,
                last.map_or(f64::NAN, |e| e.reward),
                last.map_or(0, |e| e.length),
                last.map_or(f64::NAN, |e| e.ss_error),
                last.map_or(f64::NAN, |e| e.ss_max_abs),
                last.map_or(f64::NAN, |e| e.isv),
            ),
            );
        }
        if meta.total_steps >= next_ckpt || meta.total_steps >= cfg.total_steps {
            next_ckpt =
                (meta.total_steps / cfg.checkpoint_every.max(1) + 1) * cfg.checkpoint_every.max(1);
            meta.opt_steps = sac.critic_opt.t;
            meta.actor_opt_steps = Some(sac.actor_opt.t);
            meta.updates = sac.updates;
            meta.replay_head = replay.head;
            meta.replay_len = replay.len;
            save_checkpoint(out, &sac, &replay, &rng, &meta)?;
            write_csvs(out, &meta.curves, &meta.evals)?;
        }
    }
    bar.finish_and_clear();
    let env = envs.first();
    let policy = freeze(&sac, env)?;
    crate::export::write_policy(
        &out.join("final.actor.json"),
        &policy,
        env,
        cfg,
        meta.total_steps,
    )
    .map_err(RunError::Policy)?;
    write_csvs(out, &meta.curves, &meta.evals)?;
    if let Err(e) = crate::plot::curves_png(
        &out.join("curves.png"),
        &format!("{:?}", cfg.level),
        &meta.curves,
    ) {
        eprintln!("warning: curves.png not drawn: {e}");
    }
    let summary = Summary {
        out: out.to_path_buf(),
        curves: meta.curves,
        evals: meta.evals,
        updates: sac.updates,
        update_seconds: meta.update_seconds,
        env_steps: meta.total_steps,
        env_seconds: meta.env_seconds,
        wall_seconds: wall.elapsed().as_secs_f64(),
    };
    let p = out.join("timing.txt");
    let mut f = io(&p, fs::File::create(&p))?;
    let _ = writeln!(
        f,
        "updates {} in {:.1} s ({:.1}/s); env steps {} in {:.1} s incl. action sampling ({:.0}/s); wall {:.1} s",
        summary.updates,
        summary.update_seconds,
        summary.updates as f64 / summary.update_seconds.max(1e-9),
        summary.env_steps,
        summary.env_seconds,
        summary.env_steps as f64 / summary.env_seconds.max(1e-9),
        summary.wall_seconds
    );
    Ok(summary)
}
