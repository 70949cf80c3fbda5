//! The training loop (Algorithm 1): interaction, replay, one update per environment step,
//! deterministic evaluations on the full deployment, checkpoints with exact resume, curves and
//! a progress bar.
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressStyle};
use msgs::folder::train as files;

use crate::checkpoint::{load_checkpoint, save_checkpoint, Meta};
use crate::curves::write_csvs;
use crate::env::{worst_reward, FormationEnv, Step};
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
    files::CONFIG,
    files::CURVES,
    files::EVALS,
    files::CURVES_PLOT,
    files::CHECKPOINT,
    files::CHECKPOINT_TMP,
    files::CHECKPOINT_META,
    files::FINAL_ACTOR,
    files::BEST_ACTOR,
    files::EVALS_DIR,
    files::TIMING,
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
    let _lock = take_folder(out, opts)?;
    let mut run = Training::start(cfg, out, opts, env)?;
    let wall = Instant::now();
    while !run.done() {
        run.step()?;
    }
    run.finish(wall)
}

/// Takes `out` for the run ([`msgs::file::take_out_folder`]): refused if it holds an earlier
/// run's files, unless resuming or `force`.
fn take_folder(out: &Path, opts: &RunOptions) -> Result<fs::File, RunError> {
    let earlier: &[&str] = if opts.resume { &[] } else { TRAIN_FILES };
    msgs::file::take_out_folder(out, earlier, opts.force && !opts.resume).map_err(|e| match e {
        // Resuming, only a link can be in the way, and --force does not go with --resume.
        msgs::file::OutFolderError::Holds { path, found } if opts.resume => {
            RunError::Checkpoint(format!(
                "{} holds {} (a link is never followed or written through); remove it and \
                 resume again",
                path.display(),
                found.join(", ")
            ))
        }
        e => RunError::Out(e),
    })
}

/// The progress of a run that has not started: no steps, episodes, updates or evaluations.
fn fresh_meta() -> Meta {
    Meta {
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
    }
}

/// The progress bar of a run at step `position` (hidden when `quiet`).
fn progress_bar(cfg: &RunConfig, quiet: bool, position: u64) -> ProgressBar {
    if quiet {
        return ProgressBar::hidden();
    }
    let b = ProgressBar::new(cfg.total_steps);
    b.set_style(
        ProgressStyle::with_template(
            "{prefix} [{elapsed_precise}] {wide_bar} {pos}/{len} steps ({per_sec}, eta {eta}) {msg}",
        )
        .expect("template is valid"),
    );
    b.set_prefix(format!("{:?}", cfg.level).to_lowercase());
    b.set_position(position);
    b
}

/// A run in progress: the agent, its replay buffer and RNG, the progress a checkpoint keeps,
/// the environments with their running episodes, and when the next evaluation, log line and
/// checkpoint are due.
struct Training<'a> {
    cfg: &'a RunConfig,
    out: &'a Path,
    opts: &'a RunOptions,
    sac: Sac,
    replay: Replay,
    rng: Rng,
    meta: Meta,
    bar: ProgressBar,
    /// K environments (`envs`); each runs its own episode. With one, an episode runs to its
    /// end before the loop looks at `total_steps`, as the single environment always did.
    envs: VecEnv,
    running: Vec<Option<Episode>>,
    /// What a terminated transition bootstraps with ([`RunConfig::failure_value`]).
    fail_bootstrap: f64,
    next_ckpt: u64,
    next_eval: u64,
    next_log: u64,
    /// Reward and length of the last finished episode (for the log line).
    last_episode: (f64, u64),
}

impl<'a> Training<'a> {
    /// The agent of `cfg` (its seed), or the one `out`'s checkpoint holds with `resume`;
    /// writes `config.toml`.
    fn start(
        cfg: &'a RunConfig,
        out: &'a Path,
        opts: &'a RunOptions,
        env: FormationEnv,
    ) -> Result<Training<'a>, RunError> {
        let (od, ad) = (env.obs_dim(), env.act_dim());
        let mut rng = Rng::seeded(cfg.seed);
        let mut sac = Sac::new(od, ad, cfg.sac_config(), &mut rng)?;
        sac.set_threads(opts.threads.clone());
        let mut replay = Replay::new(od, ad, cfg.replay_capacity);
        let cfg_path = out.join(files::CONFIG);
        let mut meta = fresh_meta();
        if opts.resume {
            let saved = RunConfig::load(&cfg_path)?;
            if saved.seed != cfg.seed
                || saved.level != cfg.level
                || saved.sac != cfg.sac
                || saved.env != cfg.env
                || saved.dispersion != cfg.dispersion
            {
                return Err(RunError::Checkpoint(format!(
                    "{} was made with another config (seed, level, sac, env or dispersion \
                     differ); resume with the same options or start a new --out directory",
                    cfg_path.display()
                )));
            }
            (meta, rng) = load_checkpoint(out, &mut sac, &mut replay)?;
        }
        let text = toml::to_string(cfg).expect("config serialises");
        io(&cfg_path, fs::write(&cfg_path, text))?;
        let gamma = cfg.sac.gamma;
        let fail_bootstrap = if cfg.failure_value {
            gamma * worst_reward(&cfg.env.rewards, cfg.level) / (1.0 - gamma)
        } else {
            0.0
        };
        let bar = progress_bar(cfg, opts.quiet, meta.total_steps);
        let next_multiple = |every: u64| {
            meta.total_steps
                .checked_div(every)
                .map_or(u64::MAX, |k| (k + 1) * every)
        };
        let n_envs = cfg.envs.max(1);
        Ok(Training {
            next_ckpt: next_multiple(cfg.checkpoint_every),
            next_eval: next_multiple(cfg.eval_every),
            next_log: meta.total_steps + 10_000,
            cfg,
            out,
            opts,
            sac,
            replay,
            rng,
            meta,
            bar,
            envs: VecEnv::new(env, n_envs),
            running: (0..n_envs).map(|_| None).collect(),
            fail_bootstrap,
            last_episode: (0.0, 0),
        })
    }

    /// `total_steps` reached: with one environment at an episode end, with several at once.
    fn done(&self) -> bool {
        let idle = self.running.iter().all(Option::is_none);
        self.meta.total_steps >= self.cfg.total_steps && (self.envs.len() > 1 || idle)
    }

    /// One step of every environment (starting the episodes that ended), a transition and an
    /// update for each, then the evaluation, log line and checkpoint that are due.
    fn step(&mut self) -> Result<(), RunError> {
        for (i, slot) in self.running.iter_mut().enumerate() {
            if slot.is_none() {
                let e = self.envs.env_mut(i);
                let obs = e.try_reset(&mut self.rng).map_err(RunError::Env)?;
                *slot = Some(Episode {
                    t0: e.state().t,
                    obs,
                    reward: 0.0,
                    length: 0,
                });
            }
        }
        let te = Instant::now();
        let actions = self.actions()?;
        let steps = self.envs.step(&actions);
        self.meta.env_seconds += te.elapsed().as_secs_f64();
        let mut ended = false;
        for (i, (st, a)) in steps.into_iter().zip(&actions).enumerate() {
            ended |= self.learn(i, st, a)?;
        }
        // Evaluations and checkpoints come at episode ends; with several environments also at
        // the end of the run (which several environments reach mid-episode).
        let last = self.envs.len() > 1 && self.meta.total_steps >= self.cfg.total_steps;
        if !(ended || last) {
            return Ok(());
        }
        self.evaluate_if_due()?;
        self.log_if_due()?;
        self.checkpoint_if_due()
    }

    /// The actions of every environment: uniform during a uniform warm-up, else the actor's
    /// stochastic ones, sampled in one batch.
    fn actions(&mut self) -> Result<Vec<Vec<f32>>, RunError> {
        let (cfg, ad) = (self.cfg, self.envs.first().act_dim());
        if self.meta.total_steps < cfg.warmup_steps && cfg.warmup == WarmupMode::Uniform {
            let rng = &mut self.rng;
            return Ok((0..self.envs.len())
                .map(|_| (0..ad).map(|_| rng.uniform() as f32).collect())
                .collect());
        }
        let obs: Vec<&[f32]> = self
            .running
            .iter()
            .map(|e| e.as_ref().map_or(&[][..], |e| &e.obs[..]))
            .collect();
        Ok(self.sac.sample_actions(&obs, &mut self.rng)?)
    }

    /// Environment `i`'s step `st` (taken with action `a`): its transition into the replay
    /// buffer, an update after the warm-up, and the episode's row when it ended (`true`).
    fn learn(&mut self, i: usize, st: Step, a: &[f32]) -> Result<bool, RunError> {
        let te = Instant::now();
        let Some(ep) = self.running[i].as_mut() else {
            return Ok(false);
        };
        ep.reward += st.reward;
        ep.length += st.periods;
        self.meta.total_steps += 1;
        // The agent learns the mean reward per control period of its decision, so the
        // reward scale (and the failure value) is independent of the action repeat.
        let r = st.reward / st.periods as f64;
        let (rew, done) = if st.terminated {
            ((r + self.fail_bootstrap) as f32, 1.0)
        } else {
            (r as f32, 0.0)
        };
        self.replay.push(&Transition {
            obs: &ep.obs,
            act: a,
            rew,
            next_obs: &st.obs,
            done,
        });
        ep.obs = st.obs;
        self.meta.env_seconds += te.elapsed().as_secs_f64();
        if self.meta.total_steps >= self.cfg.warmup_steps {
            let tu = Instant::now();
            let batch = self.replay.sample(self.cfg.sac.batch, &mut self.rng);
            let actor = self.sac.updates >= self.cfg.actor_delay;
            self.sac.update_parts(&batch, &mut self.rng, actor)?;
            self.meta.update_seconds += tu.elapsed().as_secs_f64();
        }
        // With one environment `total_steps` is reached at an episode end, never inside
        // one, so a run stopped there and resumed continues exactly as one that never
        // stopped.
        if !(st.terminated || st.truncated) {
            return Ok(false);
        }
        let ep = self.running[i].take().expect("a running episode");
        let meta = &mut self.meta;
        self.last_episode = (ep.reward, ep.length);
        meta.episode += 1;
        meta.curves.push(EpisodeRow {
            episode: meta.episode,
            total_steps: meta.total_steps,
            reward: ep.reward,
            length: ep.length,
            t0: ep.t0,
            terminated: st.terminated,
        });
        self.bar.set_position(meta.total_steps);
        self.bar.set_message(format!(
            "episode {} reward {:.1} len {}",
            meta.episode, ep.reward, ep.length
        ));
        Ok(true)
    }

    /// The deterministic evaluation when one is due (and at the end): its row, the evaluated
    /// actor with `keep_evaluated`, and `best.actor.json` when it ranks first.
    fn evaluate_if_due(&mut self) -> Result<(), RunError> {
        let (cfg, out, meta) = (self.cfg, self.out, &mut self.meta);
        if !(meta.total_steps >= self.next_eval || meta.total_steps >= cfg.total_steps) {
            return Ok(());
        }
        self.next_eval = (meta.total_steps / cfg.eval_every.max(1) + 1) * cfg.eval_every.max(1);
        let env = self.envs.first();
        let policy = freeze(&self.sac, env)?;
        let row = evaluate(env, &policy, meta.total_steps);
        meta.evals.push(row);
        write_csvs(out, &meta.curves, &meta.evals)?;
        // Best = survives longest, then the highest reward: a policy that fails early
        // collects fewer (negative) rewards and must not win on that.
        if cfg.keep_evaluated {
            let d = out.join(files::EVALS_DIR);
            io(&d, fs::create_dir_all(&d))?;
            let p = d.join(format!("step-{}.actor.json", meta.total_steps));
            crate::export::write_policy(&p, &policy, env, cfg, meta.total_steps)
                .map_err(RunError::Policy)?;
        }
        let score = row.score_by(cfg.selection, &meta.evals[0], cfg.selection_tolerance);
        if meta.best_reward.is_none_or(|b| score > b) {
            meta.best_reward = Some(score);
            let p = out.join(files::BEST_ACTOR);
            crate::export::write_policy(&p, &policy, env, cfg, meta.total_steps)
                .map_err(RunError::Policy)?;
            if let Some(f) = &self.opts.on_best {
                f(&p);
            }
        }
        Ok(())
    }

    /// The periodic log line (every 10 000 steps, not when quiet).
    fn log_if_due(&mut self) -> Result<(), RunError> {
        let meta = &self.meta;
        if self.opts.quiet || meta.total_steps < self.next_log {
            return Ok(());
        }
        self.next_log = meta.total_steps + 10_000;
        let last = meta.evals.last();
        let (ep_reward, ep_len) = self.last_episode;
        log(
            &self.bar,
            format!(
                "[{:?}] step {} episode {} reward {:.1} len {} | updates/s {:.0} env steps/s {:.0} \
                 alpha {:.4} | last eval reward {:.1} len {} ss error {:.4} m (max abs {:.4} m) ISV {:.2}",
                self.cfg.level,
                meta.total_steps,
                meta.episode,
                ep_reward,
                ep_len,
                self.sac.updates as f64 / meta.update_seconds.max(1e-9),
                meta.total_steps as f64 / meta.env_seconds.max(1e-9),
                self.sac.alpha()?,
                last.map_or(f64::NAN, |e| e.reward),
                last.map_or(0, |e| e.length),
                last.map_or(f64::NAN, |e| e.ss_error),
                last.map_or(f64::NAN, |e| e.ss_max_abs),
                last.map_or(f64::NAN, |e| e.isv),
            ),
        );
        Ok(())
    }

    /// The checkpoint and curves when one is due (and at the end).
    fn checkpoint_if_due(&mut self) -> Result<(), RunError> {
        let (cfg, meta) = (self.cfg, &mut self.meta);
        if !(meta.total_steps >= self.next_ckpt || meta.total_steps >= cfg.total_steps) {
            return Ok(());
        }
        self.next_ckpt =
            (meta.total_steps / cfg.checkpoint_every.max(1) + 1) * cfg.checkpoint_every.max(1);
        meta.opt_steps = self.sac.critic_opt.t;
        meta.actor_opt_steps = Some(self.sac.actor_opt.t);
        meta.updates = self.sac.updates;
        meta.replay_head = self.replay.head;
        meta.replay_len = self.replay.len;
        save_checkpoint(self.out, &self.sac, &self.replay, &self.rng, meta)?;
        write_csvs(self.out, &meta.curves, &meta.evals)
    }

    /// The end of the run (`wall`: when its loop started): `final.actor.json`, the curves and
    /// their plot, `timing.txt`, and what the run measured.
    fn finish(self, wall: Instant) -> Result<Summary, RunError> {
        let (cfg, out, meta) = (self.cfg, self.out, self.meta);
        self.bar.finish_and_clear();
        let env = self.envs.first();
        let policy = freeze(&self.sac, env)?;
        crate::export::write_policy(
            &out.join(files::FINAL_ACTOR),
            &policy,
            env,
            cfg,
            meta.total_steps,
        )
        .map_err(RunError::Policy)?;
        write_csvs(out, &meta.curves, &meta.evals)?;
        if let Err(e) = crate::plot::curves_png(
            &out.join(files::CURVES_PLOT),
            &format!("{:?}", cfg.level),
            &meta.curves,
        ) {
            eprintln!("warning: curves.png not drawn: {e}");
        }
        let summary = Summary {
            out: out.to_path_buf(),
            curves: meta.curves,
            evals: meta.evals,
            updates: self.sac.updates,
            update_seconds: meta.update_seconds,
            env_steps: meta.total_steps,
            env_seconds: meta.env_seconds,
            wall_seconds: wall.elapsed().as_secs_f64(),
        };
        let p = out.join(files::TIMING);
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
}
