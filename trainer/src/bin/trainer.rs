//! `trainer`: hierarchical SAC training of the ttfs compensators.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use msgs::folder::train as files;
use trainer::env::{LevelKind, ObsMode, ResetMode};
use trainer::par::Threads;
use trainer::run::{train, RunConfig, RunOptions};

/// Whatever stops a command: printed after `trainer: `, exit 2 (docs/cli.md).
type Error = Box<dyn std::error::Error>;

#[derive(Parser)]
#[command(
    name = "trainer",
    version,
    about = "Hierarchical SAC training of the ttfs compensators on the real plant"
)]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Train the tether agent (Eq. 6 level: nu_l from s_l).
    Tether(TrainArgs),
    /// Train the satellite agent (u_l from s_sat) with the reels on nu_b + a frozen tether policy.
    Satellite(TrainArgs),
    /// Ablation: one agent for both levels (centralised training, Fig. 11).
    Central(TrainArgs),
    /// Both levels in turn: tether, then satellite on the frozen tether policy, then eval.
    Pipeline(PipelineArgs),
    /// PD alone against PD + SAC on one scenario; writes DIR/eval.json and plots.
    Eval(EvalArgs),
    /// Turn a trainer actor file (best.actor.json, final.actor.json) into a flight .policy file.
    Export {
        /// The actor JSON of a run.
        actor: PathBuf,
        /// The .policy file to write.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        /// The run's config.toml: fills a provenance hash the actor file lacks (0), for actor
        /// files written before the trainer recorded them.
        #[arg(long)]
        run_config: Option<PathBuf>,
        /// Sign the policy with this secret key (`controller keys init`), for controllers
        /// that trust its public key (`controller run --trust`, `[policies] trust`).
        #[arg(long, value_name = "KEY")]
        sign: Option<PathBuf>,
        /// The signature's counter (with --sign; default: one above --out's, else 1).
        #[arg(long, value_name = "N", requires = "sign")]
        counter: Option<u64>,
    },
    /// Measure SAC updates per second and environment steps per second at a network size.
    Bench {
        #[arg(long, value_enum, default_value_t = LevelKind::Tether)]
        level: LevelKind,
        #[arg(long, value_delimiter = ',', default_value = "64,64")]
        hidden: Vec<usize>,
        #[arg(long, default_value_t = 1000)]
        updates: u64,
        /// Frozen tether policy for the satellite level.
        #[arg(long)]
        tether_policy: Option<PathBuf>,
        /// Threads of the SAC update (as for the training commands; RAYON_NUM_THREADS does
        /// not change it).
        #[arg(long, default_value_t = 1, value_name = "N")]
        threads: usize,
        /// Environments stepped at once in the environment-step figure (a vectorised
        /// environment, one batched actor forward per step).
        #[arg(long, default_value_t = 1, value_name = "K")]
        envs: usize,
    },
    /// Draw the training curves of several runs on shared axes (main run and ablations).
    Curves {
        /// name=RUN_DIR, repeatable.
        #[arg(long = "run", required = true)]
        runs: Vec<String>,
        /// The PNG file to write.
        #[arg(long, value_name = "FILE")]
        out: PathBuf,
        #[arg(long, default_value = "training")]
        title: String,
    },
}

#[derive(Args, Clone)]
struct Common {
    /// A config TOML (every key optional; see `config.toml` of any run). Options below override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Random seed (weights, noise, resets, minibatches).
    #[arg(long)]
    seed: Option<u64>,
    /// Scenario the environment is built on (default: the 100 s deployment).
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Draw each episode's plant, initial deviation, sensor noise and actuator limits from
    /// this campaign spec's dispersion (its base scenario is trained on; trainer/README.md).
    #[arg(long, value_name = "SPEC")]
    dispersion: Option<PathBuf>,
    /// Hidden layer widths, e.g. 64,64 (at most 256 each).
    #[arg(long, value_delimiter = ',')]
    hidden: Option<Vec<usize>>,
    /// Adam learning rate.
    #[arg(long)]
    lr: Option<f64>,
    /// Steps of uniform random actions before learning.
    #[arg(long)]
    warmup: Option<u64>,
    /// Longest episode [control steps].
    #[arg(long)]
    episode_steps: Option<u64>,
    /// Ablation: `fixed` starts every episode at t = 0 (the paper's comparison), `random` is Eq. 22-23.
    #[arg(long, value_enum)]
    reset: Option<ResetMode>,
    /// Ablation: `raw` feeds unnormalised observations, `normalised` is Eq. 13.
    #[arg(long, value_enum)]
    obs: Option<ObsMode>,
    /// Environments stepped at once (a vectorised environment): each step collects a
    /// transition from each, with one batched actor forward, and makes one update per
    /// transition. 1 (the default) is the single environment; a resumed run with more starts
    /// their running episodes afresh.
    #[arg(long, value_name = "K")]
    envs: Option<usize>,
    /// No progress bar or log lines.
    #[arg(long)]
    quiet: bool,
    /// Send each new best policy to the running SIL (or controller) of service prefix PREFIX
    /// (`sil run` writes it to OUT/prefix) and print its acknowledgement; a failed push is
    /// reported and training goes on.
    #[arg(long, value_name = "PREFIX")]
    push: Option<String>,
    /// Threads of the SAC update: 1 (the default) or 2, which runs the update's independent
    /// forward passes, the twin critics and the optimiser steps side by side and splits a
    /// network's work. The run learns the same bits with any count. RAYON_NUM_THREADS does not
    /// change it.
    #[arg(long, default_value_t = 1, value_name = "N")]
    threads: usize,
}

#[derive(Args)]
struct TrainArgs {
    /// Output directory (config, curves, checkpoints, policies; created if need be; one with
    /// an earlier run's files is refused unless --resume or --force).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Replace an earlier run's files in --out (start over there).
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Environment steps.
    #[arg(long)]
    steps: Option<u64>,
    /// Frozen tether policy (satellite level).
    #[arg(long)]
    tether_policy: Option<PathBuf>,
    /// Continue from OUT/checkpoint.* (same options as the interrupted run).
    #[arg(long)]
    resume: bool,
    #[command(flatten)]
    common: Common,
}

#[derive(Args)]
struct PipelineArgs {
    /// Output directory: OUT/tether/, OUT/satellite/, OUT/eval/, OUT/tether.policy,
    /// OUT/satellite.policy (one holding any of them is refused unless --force).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Replace an earlier pipeline's results in --out.
    #[arg(long)]
    force: bool,
    /// Tether-level steps (the shipped run's).
    #[arg(long, default_value_t = 60_000)]
    tether_steps: u64,
    /// Satellite-level decisions (the shipped run's).
    #[arg(long, default_value_t = 30_000)]
    satellite_steps: u64,
    #[command(flatten)]
    common: Common,
}

#[derive(Args)]
struct EvalArgs {
    #[arg(long)]
    tether_policy: PathBuf,
    /// Without it the thrusters fly PD alone (the tether level's effect on its own).
    #[arg(long)]
    satellite_policy: Option<PathBuf>,
    #[arg(long)]
    scenario: Option<PathBuf>,
    /// Folder to write eval.json, the figures and run.mcap into (created if need be; one with
    /// an earlier evaluation's files is refused unless --force).
    #[arg(long, value_name = "DIR", default_value = "out/eval")]
    out: PathBuf,
    /// Replace an earlier evaluation's files in --out.
    #[arg(long)]
    force: bool,
    /// Do not write run.mcap (the PD + SAC run's log, for Foxglove and PlotJuggler).
    #[arg(long)]
    no_mcap: bool,
}

/// What `trainer pipeline` writes into its `--out` folder (`--force` replaces these).
const PIPELINE_FILES: &[&str] = &[
    files::PIPELINE_TETHER,
    files::PIPELINE_SATELLITE,
    files::PIPELINE_EVAL,
    files::PIPELINE_TETHER_POLICY,
    files::PIPELINE_SATELLITE_POLICY,
];

fn build_config(
    level: LevelKind,
    c: &Common,
    steps: Option<u64>,
    tether: Option<&Path>,
) -> Result<RunConfig, Error> {
    let mut cfg = match &c.config {
        Some(p) => RunConfig::parse_for(p, level)?,
        None => RunConfig::default_for(level),
    };
    cfg.level = level;
    if let Some(s) = c.seed {
        cfg.seed = s;
    }
    if let Some(s) = &c.scenario {
        cfg.scenario = s.display().to_string();
    }
    if let Some(d) = &c.dispersion {
        let mut dc = cfg.dispersion.take().unwrap_or_default();
        dc.spec = d.display().to_string();
        cfg.dispersion = Some(dc);
    }
    if let Some(h) = &c.hidden {
        cfg.sac.hidden = h.clone();
    }
    if let Some(lr) = c.lr {
        cfg.sac.lr = lr;
    }
    if let Some(w) = c.warmup {
        cfg.warmup_steps = w;
    }
    if let Some(e) = c.episode_steps {
        cfg.env.episode_steps = e;
    }
    if let Some(r) = c.reset {
        cfg.env.reset = r;
    }
    if let Some(o) = c.obs {
        cfg.env.observation = o;
    }
    if let Some(k) = c.envs {
        cfg.envs = k;
    }
    if let Some(s) = steps {
        cfg.total_steps = s;
    }
    if let Some(t) = tether {
        cfg.tether_policy = t.display().to_string();
    }
    cfg.validate()?;
    Ok(cfg)
}

fn options(c: &Common, resume: bool, force: bool) -> Result<RunOptions, Error> {
    let on_best: Option<trainer::run::OnBest> = c.push.clone().map(|prefix| {
        let pusher = trainer::push::Pusher::new(prefix);
        Box::new(move |p: &Path| pusher.send(p)) as trainer::run::OnBest
    });
    Ok(RunOptions {
        resume,
        force,
        quiet: c.quiet,
        on_best,
        threads: Threads::new(c.threads)?,
    })
}

fn report(s: &trainer::run::Summary, selection: trainer::run::Selection, tolerance: f64) {
    println!(
        "{}: {} env steps, {} updates; {:.1} updates/s, {:.0} env steps/s (incl. action sampling); wall {:.0} s",
        s.out.display(),
        s.env_steps,
        s.updates,
        s.updates as f64 / s.update_seconds.max(1e-9),
        s.env_steps as f64 / s.env_seconds.max(1e-9),
        s.wall_seconds
    );
    if let Some(e) = trainer::run::EvalRow::best_of(&s.evals, selection, tolerance) {
        println!(
            "  best deterministic eval at step {}: reward {:.1}, length {}, steady-state error {:.4} m (largest component {:.4} m), ISV {:.2}",
            e.total_steps, e.reward, e.length, e.ss_error, e.ss_max_abs, e.isv
        );
    }
}

fn run(cli: Cli) -> Result<(), Error> {
    match cli.cmd {
        Cmd::Tether(a) => {
            let cfg = build_config(LevelKind::Tether, &a.common, a.steps, None)?;
            let s = train(&cfg, &a.out, &options(&a.common, a.resume, a.force)?)?;
            report(&s, cfg.selection, cfg.selection_tolerance);
        }
        Cmd::Central(a) => {
            let cfg = build_config(LevelKind::Central, &a.common, a.steps, None)?;
            let s = train(&cfg, &a.out, &options(&a.common, a.resume, a.force)?)?;
            report(&s, cfg.selection, cfg.selection_tolerance);
        }
        Cmd::Satellite(a) => {
            let tp = a.tether_policy.as_deref().ok_or(
                "the satellite level needs --tether-policy FILE (train one first with `trainer tether`)",
            )?;
            let cfg = build_config(LevelKind::Satellite, &a.common, a.steps, Some(tp))?;
            let s = train(&cfg, &a.out, &options(&a.common, a.resume, a.force)?)?;
            report(&s, cfg.selection, cfg.selection_tolerance);
        }
        Cmd::Pipeline(a) => pipeline(&a)?,
        Cmd::Export {
            actor,
            out,
            run_config,
            sign,
            counter,
        } => match sign {
            None => {
                let h = trainer::export::export_with(&actor, &out, run_config.as_deref())?;
                println!("wrote {} (hash {h:08x}, unsigned)", out.display());
            }
            Some(key) => {
                let s = trainer::export::export_signed(
                    &actor,
                    &out,
                    run_config.as_deref(),
                    &key,
                    counter,
                )?;
                println!(
                    "wrote {} (hash {:08x}, signed by key {} for the {} slot, counter {})",
                    out.display(),
                    s.hash,
                    s.signer,
                    s.role,
                    s.counter
                );
            }
        },
        Cmd::Bench {
            level,
            hidden,
            updates,
            tether_policy,
            threads,
            envs,
        } => bench(level, hidden, updates, tether_policy, threads, envs)?,
        Cmd::Curves { runs, out, title } => {
            let mut all = Vec::new();
            for r in &runs {
                let (name, dir) = r
                    .split_once('=')
                    .ok_or_else(|| format!("--run {r}: expected NAME=RUN_DIR"))?;
                let rows = trainer::run::read_curves(&Path::new(dir).join(files::CURVES))?;
                all.push((name.to_string(), rows));
            }
            trainer::plot::curves_compare_png(&out, &title, &all)?;
            println!("wrote {}", out.display());
        }
        Cmd::Eval(a) => eval(&a)?,
    }
    Ok(())
}

/// `trainer pipeline`: the tether level, the satellite level on its best policy, both
/// exported, then `trainer eval` on them.
fn pipeline(a: &PipelineArgs) -> Result<(), Error> {
    let t0 = std::time::Instant::now();
    let cfg = build_config(LevelKind::Tether, &a.common, Some(a.tether_steps), None)?;
    // The whole folder is refused (or its results replaced) before anything runs.
    let _lock = msgs::file::take_out_folder(&a.out, PIPELINE_FILES, a.force)?;
    let tdir = a.out.join(files::PIPELINE_TETHER);
    let s = train(&cfg, &tdir, &options(&a.common, false, false)?)?;
    report(&s, cfg.selection, cfg.selection_tolerance);
    let tp = tdir.join(files::BEST_ACTOR);
    let cfg = build_config(
        LevelKind::Satellite,
        &a.common,
        Some(a.satellite_steps),
        Some(&tp),
    )?;
    let sdir = a.out.join(files::PIPELINE_SATELLITE);
    let s = train(&cfg, &sdir, &options(&a.common, false, false)?)?;
    report(&s, cfg.selection, cfg.selection_tolerance);
    let tpol = a.out.join(files::PIPELINE_TETHER_POLICY);
    let spol = a.out.join(files::PIPELINE_SATELLITE_POLICY);
    let th = trainer::export::export(&tp, &tpol)?;
    let sh = trainer::export::export(&sdir.join(files::BEST_ACTOR), &spol)?;
    println!(
        "exported {} (hash {th:08x}) and {} (hash {sh:08x})",
        tpol.display(),
        spol.display()
    );
    let scenario = build_config(LevelKind::Tether, &a.common, None, None)?.scenario()?;
    let policies = trainer::eval::Policies {
        tether: controller::policy_cli::read_policy_file(&tpol)?,
        satellite: Some(controller::policy_cli::read_policy_file(&spol)?),
    };
    let table = trainer::eval::eval(&scenario, &policies, &a.out.join(files::PIPELINE_EVAL))?;
    print!("{table}");
    println!(
        "pipeline finished in {:.1} min",
        t0.elapsed().as_secs_f64() / 60.0
    );
    Ok(())
}

/// `trainer eval`: PD alone against PD + SAC on one scenario.
fn eval(a: &EvalArgs) -> Result<(), Error> {
    let scenario = match &a.scenario {
        Some(p) => plant_sim::closed_loop::scenario::Scenario::load(p)?,
        None => plant_sim::closed_loop::scenario::Scenario::default(),
    };
    let policies = trainer::eval::Policies {
        tether: trainer::export::policy_bytes(&a.tether_policy)?,
        satellite: a
            .satellite_policy
            .as_deref()
            .map(trainer::export::policy_bytes)
            .transpose()?,
    };
    let table = trainer::eval::eval_logged(&scenario, &policies, &a.out, !a.no_mcap, a.force)?;
    println!(
        "scenario {:?}, {} s; written {}/eval.json{} and fig4-8 PNGs",
        scenario.name,
        scenario.duration,
        a.out.display(),
        if a.no_mcap {
            ""
        } else {
            ", run.mcap (PD + SAC)"
        }
    );
    print!("{table}");
    Ok(())
}

/// `trainer bench`: SAC updates and environment steps per second at a network size.
fn bench(
    level: LevelKind,
    hidden: Vec<usize>,
    updates: u64,
    tether_policy: Option<PathBuf>,
    threads: usize,
    envs: usize,
) -> Result<(), Error> {
    let kind = level;
    let mut cfg = RunConfig {
        level: kind,
        envs,
        ..RunConfig::default()
    };
    cfg.sac.hidden = hidden;
    if let Some(t) = tether_policy {
        cfg.tether_policy = t.display().to_string();
    }
    cfg.validate()?;
    let threads = Threads::new(threads)?;
    let b = trainer::run::bench(&cfg, updates, &threads)?;
    println!(
        "{:?} hidden {:?} batch {}, {} update thread(s): {:.1} SAC updates/s ({} updates), {:.0} env steps/s with stochastic actions ({} steps, {} env(s) at once), {:.0} env steps/s plant + PD alone (one control period per env step: no action hold)",
        kind, cfg.sac.hidden, cfg.sac.batch, threads.count(), b.updates_per_s, updates, b.env_steps_per_s, b.env_steps, cfg.envs, b.plant_steps_per_s
    );
    Ok(())
}

fn main() -> ExitCode {
    trainer::setup_process();
    msgs::exit::exit("trainer", run(Cli::parse()).map(|()| true))
}
