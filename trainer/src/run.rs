//! The training loop (Algorithm 1): interaction, replay, one update per environment step,
//! deterministic evaluations on the full deployment, checkpoints with exact resume, curves and
//! a progress bar.
use std::collections::HashMap;
use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use candle_core::{Device, Tensor};
use indicatif::{ProgressBar, ProgressStyle};
use msgs::policy::Law;
use plant_sim::Scenario;
use serde::{Deserialize, Serialize};

use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;

use crate::env::{worst_reward, EnvConfig, FormationEnv, Level, LevelKind, ObsMode, ResetMode};
use crate::frozen::FrozenPolicy;
use crate::replay::{Replay, Transition};
use crate::rng::{Rng, RngState};
use crate::sac::{Sac, SacConfig, LOG_STD_MAX, LOG_STD_MIN};

/// What the warm-up steps (before the first update) act with.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WarmupMode {
    /// Uniform actions in [0, 1] (the whole action range).
    Uniform,
    /// The initial actor's stochastic actions (with `sac.near_zero_init`: the baseline plus
    /// small noise, so the replay starts with baseline-like data).
    Policy,
}

/// Which deterministic evaluation is kept as `best.actor.json`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Selection {
    /// Longest survival, then the highest reward.
    SurvivalReward,
    /// Longest survival, then the smallest reported error for t >= settle_time (the largest
    /// component |l_j - l_d| or |r_k - r^d_k|, the figure `trainer eval` reports).
    SurvivalError,
    /// Longest survival, then the highest reward among the evaluations whose reported error
    /// is at most `selection_tolerance` above the first evaluation's. With a residual actor
    /// (`sac.near_zero_init`) the first evaluation is the baseline's, so the kept policy is the
    /// best by the paper's objective among those no worse than the baseline on the reported
    /// error; an evaluation above that bound ranks below every one within it (by its error).
    RewardNoWorse,
}

/// Everything a run needs; saved as `config.toml` beside its outputs.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    pub level: LevelKind,
    pub seed: u64,
    /// Environment steps in total (= updates after the warm-up, update-to-data 1); the run
    /// stops at the first episode end at or after it.
    pub total_steps: u64,
    /// Steps with uniform random actions before the first update.
    pub warmup_steps: u64,
    pub replay_capacity: usize,
    /// A checkpoint at the first episode end after every this many steps (0: only at the end).
    pub checkpoint_every: u64,
    /// A deterministic evaluation on the full scenario every this many steps (0: never).
    pub eval_every: u64,
    /// Scenario file the environment is built on (empty: the default 100 s deployment).
    pub scenario: String,
    /// The frozen tether policy of the satellite level (a `.policy` file or a run directory).
    pub tether_policy: String,
    /// Bootstrap a failure with the worst reward forever (r_min / (1 - gamma)) instead of 0, so
    /// that ending an episode early never pays (the paper's rewards are all negative).
    pub failure_value: bool,
    /// What the warm-up acts with.
    pub warmup: WarmupMode,
    /// Updates after the warm-up in which only the critics learn (critic burn-in).
    pub actor_delay: u64,
    /// Which evaluation becomes `best.actor.json`.
    pub selection: Selection,
    /// `reward-no-worse`: how far above the first evaluation's reported error an evaluation
    /// may be and still compete on reward (0.05 = 5 %).
    pub selection_tolerance: f64,
    /// Keep every evaluated actor as `evals/step-N.actor.json`.
    pub keep_evaluated: bool,
    pub sac: SacConfig,
    pub env: EnvConfig,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            level: LevelKind::Tether,
            seed: 1,
            total_steps: 200_000,
            warmup_steps: 5_000,
            replay_capacity: 1_000_000,
            checkpoint_every: 50_000,
            eval_every: 10_000,
            scenario: String::new(),
            tether_policy: String::new(),
            failure_value: true,
            warmup: WarmupMode::Uniform,
            actor_delay: 0,
            selection: Selection::SurvivalReward,
            selection_tolerance: 0.05,
            keep_evaluated: false,
            sac: SacConfig::default(),
            env: EnvConfig::default(),
        }
    }
}

/// Why a run could not start or go on.
#[derive(Debug)]
pub enum RunError {
    /// The configuration is invalid; the text says which key and what to do.
    Config(String),
    /// A file could not be read or written.
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A checkpoint could not be used.
    Checkpoint(String),
    /// candle failed.
    Tensor(candle_core::Error),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Config(m) => write!(f, "bad training config: {m}"),
            RunError::Io { path, source } => write!(f, "{}: {source}", path.display()),
            RunError::Checkpoint(m) => write!(f, "cannot resume: {m}"),
            RunError::Tensor(e) => write!(f, "tensor computation failed: {e}"),
        }
    }
}

impl std::error::Error for RunError {}

impl From<candle_core::Error> for RunError {
    fn from(e: candle_core::Error) -> Self {
        RunError::Tensor(e)
    }
}

fn io<T>(path: &Path, r: std::io::Result<T>) -> Result<T, RunError> {
    r.map_err(|source| RunError::Io {
        path: path.to_path_buf(),
        source,
    })
}

/// The tether agent's initial mean feed-forward: nu_l = a ke / Dr = 5.5 V (the reel's
/// feed-forward for the 1 m/s ramp, which removes PD's 0.79 m ramp lag) as a share of the
/// [-8, 8] V range: (5.5 + 8) / 16. The same share under both laws (the gains law's ff has the
/// direct law's range).
pub const TETHER_FEED_FORWARD_ACTION: f64 = 0.84375;

/// The gain-law agents' initial gains as a share of their ranges
/// (`controller::core::law::{TETHER,SATELLITE}_GAIN_BOUNDS`): a tenth, i.e. tether kp 10 V/m,
/// kd 1 V s/m; satellite kp 6 s^-2, kd 2 s^-1. Small enough that the first policy is a mild
/// stiffening of PD and training has to find the rest.
pub const INITIAL_GAIN_ACTION: f64 = 0.1;

/// The satellite level's position weight a3 (Table 2: 1). Eq. (16)'s `a3 (1/(1 + |e|) - 1)`
/// is about `-a3 |e|`: at a3 = 1 a millimetre costs 1e-3 per step, a hundredth of what the
/// energy term (Eq. 18) moves by, so the paper's reward is indifferent to the millimetre
/// accuracy its own claim is about (trainer/README.md).
pub const SATELLITE_POSITION_WEIGHT: f64 = 50.0;

impl RunConfig {
    /// The defaults of a level: the settings of the shipped run. The central level (an
    /// ablation) keeps the generic ones ([`RunConfig::default`], the paper's direct law).
    ///
    /// Both levels fly the gains law (`msgs::policy::Law::Gains`: a gain-scheduled residual,
    /// the feedback runs every control period) and start as a residual: a near-zero head
    /// whose mean is [`INITIAL_GAIN_ACTION`] of each gain range (the tether's feed-forward at
    /// [`TETHER_FEED_FORWARD_ACTION`]), a warm-up with that actor, 5000 updates of critic
    /// burn-in, an actor lr of 1e-4 (critics 3e-4), an evaluation every 2500 steps, every
    /// evaluated actor kept. The tether level trains 60k steps; the satellite level holds each
    /// decision for 20 control periods, draws a third of the episodes from the stiff first
    /// 10 s, and weighs position with [`SATELLITE_POSITION_WEIGHT`]. Both keep the
    /// evaluation that survives longest, then has the highest reward (the paper's objective).
    /// `trainer/configs/paper-*.toml` are the paper-faithful variants (direct law, Table 2's
    /// weights).
    pub fn default_for(level: LevelKind) -> RunConfig {
        let mut c = RunConfig {
            level,
            ..RunConfig::default()
        };
        if level == LevelKind::Tether {
            c.env.law = Law::Gains;
            c.sac.near_zero_init = true;
            c.sac.init_action = vec![
                TETHER_FEED_FORWARD_ACTION,
                INITIAL_GAIN_ACTION,
                INITIAL_GAIN_ACTION,
            ];
            c.warmup = WarmupMode::Policy;
            c.actor_delay = 5_000;
            c.sac.actor_lr = Some(1e-4);
            c.keep_evaluated = true;
            c.eval_every = 2_500;
            c.total_steps = 60_000;
        }
        if level == LevelKind::Satellite {
            c.env.law = Law::Gains;
            c.env.rewards.a3 = SATELLITE_POSITION_WEIGHT;
            c.sac.near_zero_init = true;
            c.sac.init_action = vec![INITIAL_GAIN_ACTION; 6];
            c.warmup = WarmupMode::Policy;
            c.keep_evaluated = true;
            c.env.early_fraction = 1.0 / 3.0;
            c.env.action_repeat = 20;
            c.sac.actor_lr = Some(1e-4);
            c.actor_delay = 5_000;
            c.eval_every = 2_500;
        }
        c
    }

    /// Reads a config TOML; unknown keys and bad values are refused by name.
    pub fn load(path: &Path) -> Result<RunConfig, RunError> {
        let c = RunConfig::parse(path)?;
        c.validate()?;
        Ok(c)
    }

    /// Reads a config TOML without validating it, for command-line options to complete it
    /// (e.g. `--tether-policy`); [`RunConfig::validate`] must follow.
    pub fn parse(path: &Path) -> Result<RunConfig, RunError> {
        let text = io(path, fs::read_to_string(path))?;
        toml::from_str(&text).map_err(|e| RunError::Config(format!("{}: {e}", path.display())))
    }

    /// Reads a `--config` file for `level`. A file without `level` overrides the level's
    /// defaults ([`RunConfig::default_for`]) key by key, so `[env.rewards] a3 = 5.0` changes
    /// one weight of the satellite settings. A file with `level` is a run's saved config and
    /// is read as written ([`RunConfig::parse`]: keys older trainers did not write take the
    /// values those trainers used); it must be for `level`. Not validated.
    pub fn parse_for(path: &Path, level: LevelKind) -> Result<RunConfig, RunError> {
        let text = io(path, fs::read_to_string(path))?;
        let at = |e: &dyn std::fmt::Display| RunError::Config(format!("{}: {e}", path.display()));
        let file: toml::Table = toml::from_str(&text).map_err(|e| at(&e))?;
        let cfg: RunConfig = if file.contains_key("level") {
            toml::from_str(&text).map_err(|e| at(&e))?
        } else {
            let mut base =
                toml::Table::try_from(RunConfig::default_for(level)).map_err(|e| at(&e))?;
            merge_tables(&mut base, file);
            base.try_into().map_err(|e| at(&e))?
        };
        if cfg.level != level {
            let name = |l: LevelKind| format!("{l:?}").to_lowercase();
            return Err(at(&format!(
                "is the saved config of a {} run; this command trains the {} level (drop \
                 `level` and the keys that do not apply, or use `trainer {}`)",
                name(cfg.level),
                name(level),
                name(cfg.level)
            )));
        }
        Ok(cfg)
    }

    pub fn validate(&self) -> Result<(), RunError> {
        let bad =
            |k: &str, v: String, what: &str| Err(RunError::Config(format!("`{k}` = {v} {what}")));
        if self.total_steps == 0 {
            return bad("total_steps", "0".into(), "must be > 0");
        }
        if !(self.selection_tolerance.is_finite() && self.selection_tolerance >= 0.0) {
            return bad(
                "selection_tolerance",
                self.selection_tolerance.to_string(),
                "must be a finite share >= 0 (0.05 = 5 % above the first evaluation's error)",
            );
        }
        if self.sac.batch == 0 {
            return bad("sac.batch", "0".into(), "must be > 0 (the paper uses 256)");
        }
        if self.replay_capacity < self.sac.batch {
            return bad(
                "replay_capacity",
                self.replay_capacity.to_string(),
                "must hold at least one batch (sac.batch)",
            );
        }
        if self.warmup_steps < self.sac.batch as u64 {
            return bad(
                "warmup_steps",
                self.warmup_steps.to_string(),
                &format!(
                    "must be at least sac.batch = {} (the first update samples a batch)",
                    self.sac.batch
                ),
            );
        }
        if !(self.sac.lr > 0.0 && self.sac.lr.is_finite()) {
            return bad(
                "sac.lr",
                self.sac.lr.to_string(),
                "must be finite and > 0 (e.g. 3e-4)",
            );
        }
        if let Some(lr) = self.sac.actor_lr {
            if !(lr > 0.0 && lr.is_finite()) {
                return bad(
                    "sac.actor_lr",
                    lr.to_string(),
                    "must be finite and > 0 (e.g. 3e-5), or left out to use sac.lr",
                );
            }
        }
        if !(0.0..1.0).contains(&self.sac.gamma) {
            return bad(
                "sac.gamma",
                self.sac.gamma.to_string(),
                "must be in [0, 1) (the paper: 0.99)",
            );
        }
        if !(self.sac.tau > 0.0 && self.sac.tau <= 1.0) {
            return bad(
                "sac.tau",
                self.sac.tau.to_string(),
                "must be in (0, 1] (e.g. 0.005)",
            );
        }
        if self.sac.hidden.is_empty() || self.sac.hidden.iter().any(|&h| h == 0 || h > 256) {
            return bad(
                "sac.hidden",
                format!("{:?}", self.sac.hidden),
                "must be one or more widths in 1..=256 (the controller's inference capacity)",
            );
        }
        if !(self.sac.init_alpha > 0.0 && self.sac.init_alpha.is_finite()) {
            return bad(
                "sac.init_alpha",
                self.sac.init_alpha.to_string(),
                "must be > 0",
            );
        }
        if !(LOG_STD_MIN..=LOG_STD_MAX).contains(&self.sac.init_log_std) {
            return bad(
                "sac.init_log_std",
                self.sac.init_log_std.to_string(),
                &format!("must be in [{LOG_STD_MIN}, {LOG_STD_MAX}] (e.g. -1.5)"),
            );
        }
        let act_dim = self.level.act_dim();
        if !self.sac.init_action.is_empty()
            && (self.sac.init_action.len() != act_dim
                || self.sac.init_action.iter().any(|a| !(*a > 0.0 && *a < 1.0)))
        {
            return bad(
                "sac.init_action",
                format!("{:?}", self.sac.init_action),
                &format!(
                    "must be empty or {act_dim} values strictly inside (0, 1) for the {:?} level \
                     (normalised actions: 0.5 is the middle of the range)",
                    self.level
                ),
            );
        }
        if !(self.sac.init_head_scale >= 0.0 && self.sac.init_head_scale.is_finite()) {
            return bad(
                "sac.init_head_scale",
                self.sac.init_head_scale.to_string(),
                "must be finite and >= 0 (e.g. 0.01)",
            );
        }
        if !(0.0..=1.0).contains(&self.env.early_fraction) {
            return bad(
                "env.early_fraction",
                self.env.early_fraction.to_string(),
                "must be in [0, 1] (a share of the episodes)",
            );
        }
        if !(self.env.early_window > 0.0 && self.env.early_window.is_finite()) {
            return bad(
                "env.early_window",
                self.env.early_window.to_string(),
                "must be finite and > 0 [s]",
            );
        }
        if self.env.action_repeat == 0 || self.env.action_repeat > 1000 {
            return bad(
                "env.action_repeat",
                self.env.action_repeat.to_string(),
                "must be in 1..=1000 control periods",
            );
        }
        if self.env.episode_steps == 0 {
            return bad("env.episode_steps", "0".into(), "must be > 0");
        }
        if self.level == LevelKind::Satellite && self.tether_policy.is_empty() {
            return Err(RunError::Config(
                "the satellite level needs a frozen tether policy: pass --tether-policy FILE \
                 (train one first with `trainer tether`)"
                    .into(),
            ));
        }
        Ok(())
    }

    pub fn scenario(&self) -> Result<Scenario, RunError> {
        if self.scenario.is_empty() {
            Ok(Scenario::default())
        } else {
            Scenario::load(Path::new(&self.scenario)).map_err(|e| RunError::Config(e.to_string()))
        }
    }
}

/// Puts every key of `over` into `base`, descending into tables present in both.
fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// One finished episode, a row of `curves.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpisodeRow {
    pub episode: u64,
    /// Environment steps taken when the episode ended.
    pub total_steps: u64,
    /// Sum of the paper's rewards.
    pub reward: f64,
    pub length: u64,
    /// Start time on the reference [s].
    pub t0: f64,
    pub terminated: bool,
}

/// One deterministic evaluation on the full scenario, a row of `evals.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EvalRow {
    pub total_steps: u64,
    /// Sum of the paper's rewards over the full scenario from the reference at t = 0.
    pub reward: f64,
    /// Steps survived (= scenario steps when never terminated).
    pub length: u64,
    /// Largest ||l - l_d|| (tether) or ||r - r^d|| (satellite) for t >= settle_time [m].
    pub ss_error: f64,
    /// Largest component |l_j - l_d| (tether) or |r_k - r^d_k| (satellite) for
    /// t >= settle_time [m]: the figure `trainer eval` reports (infinite after a failure).
    #[serde(default)]
    pub ss_max_abs: f64,
    /// Integral of the squared total thrust over the run (Eq. 63) [m^2/s^3].
    #[serde(default)]
    pub isv: f64,
}

impl EvalRow {
    /// One number that orders evaluations by survival first, then reward (rewards are
    /// bounded by a few per step, so 1e6 per step survived dominates).
    pub fn score(&self) -> f64 {
        self.length as f64 * 1e6 + self.reward
    }

    /// The reported error, capped at 1e3 m (errors are well under that when the run
    /// survives: the limits are 1-2 m); a failed run's infinite error is the cap.
    fn capped_error(&self) -> f64 {
        if self.ss_max_abs.is_finite() {
            self.ss_max_abs.min(1e3)
        } else {
            1e3
        }
    }

    /// The order of `selection`: larger is better. `first` is the run's first evaluation
    /// and `tolerance` the config's `selection_tolerance` (both used by `reward-no-worse`).
    pub fn score_by(&self, selection: Selection, first: &EvalRow, tolerance: f64) -> f64 {
        match selection {
            Selection::SurvivalReward => self.score(),
            Selection::SurvivalError => self.length as f64 * 1e6 - self.capped_error() * 1e3,
            // Rewards over a whole evaluation are above -2e5 (at most ~16 per step, 1e4
            // steps), so the offset of 1e6 puts every eligible one above every other, and
            // 1e7 per step survived above both.
            Selection::RewardNoWorse => {
                let survival = self.length as f64 * 1e7;
                if self.capped_error() <= first.capped_error() * (1.0 + tolerance) {
                    survival + 1e6 + self.reward.max(-9e5)
                } else {
                    survival - self.capped_error() * 1e3
                }
            }
        }
    }

    /// The evaluation `selection` keeps among `rows` (the first row is the reference of
    /// `reward-no-worse`).
    pub fn best_of(rows: &[EvalRow], selection: Selection, tolerance: f64) -> Option<&EvalRow> {
        let first = rows.first()?;
        rows.iter().max_by(|a, b| {
            a.score_by(selection, first, tolerance)
                .total_cmp(&b.score_by(selection, first, tolerance))
        })
    }
}

/// The state a checkpoint carries besides the tensors.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Meta {
    total_steps: u64,
    episode: u64,
    rng_seed: Vec<u8>,
    rng_stream: u64,
    rng_word_pos: String,
    opt_steps: u64,
    /// Actor and temperature optimiser steps (absent in checkpoints from before the critic
    /// burn-in existed: then equal to `opt_steps`).
    #[serde(default)]
    actor_opt_steps: Option<u64>,
    updates: u64,
    replay_head: usize,
    replay_len: usize,
    curves: Vec<EpisodeRow>,
    evals: Vec<EvalRow>,
    best_reward: Option<f64>,
    update_seconds: f64,
    env_seconds: f64,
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

/// Builds the environment of a config (loading the frozen tether policy if needed).
pub fn make_env(cfg: &RunConfig) -> Result<FormationEnv, RunError> {
    let scenario = cfg.scenario()?;
    let level = match cfg.level {
        LevelKind::Tether => Level::Tether,
        LevelKind::Central => Level::Central,
        LevelKind::Satellite => {
            let path = Path::new(&cfg.tether_policy);
            let p = crate::export::load_frozen(path).map_err(RunError::Config)?;
            if p.act_dim != 3 || p.sizes[0] != 18 {
                return Err(RunError::Config(format!(
                    "{} is not a tether policy (sizes {:?}; a tether policy maps 18 -> 3)",
                    cfg.tether_policy, p.sizes
                )));
            }
            Level::Satellite(crate::export::policy_bytes(path).map_err(RunError::Config)?)
        }
    };
    FormationEnv::new(scenario, level, cfg.env.clone())
        .map_err(|e| RunError::Config(format!("{}: {e}", cfg.tether_policy)))
}

/// The deterministic policy run over the whole scenario from the reference at t = 0, no noise.
///
/// The actions come from the controller's own flight network (`controller::core::policy`,
/// the kernel that flies) loaded from the policy's flight bytes, so the policy is selected on
/// the forward it will fly with; the env then applies Eq. (14) and the policy's law through
/// the core, as the controller does. The ablations without a flight format (the central
/// agent, raw observations) use the host forward of [`FrozenPolicy`]. An actor the flight
/// loader refuses (e.g. non-finite weights) scores as a failure at step 0.
pub fn evaluate(env_template: &FormationEnv, policy: &FrozenPolicy, total_steps: u64) -> EvalRow {
    let mut env = env_template.clone();
    env.config.reset = ResetMode::Fixed;
    env.config.episode_steps = env.scenario.steps;
    // The policy acts every control period, as it flies.
    env.config.action_repeat = 1;
    env.config.tether_noise = [0.0; 2];
    env.config.satellite_noise = [0.0; 2];
    let flight = match (env.kind(), policy.obs_mode) {
        (LevelKind::Central, _) | (_, ObsMode::Raw) => None,
        (kind, ObsMode::Normalised) => match flight_network(policy, kind) {
            Ok(m) => Some(m),
            Err(_) => {
                return EvalRow {
                    total_steps,
                    reward: f64::NEG_INFINITY,
                    length: 0,
                    ss_error: f64::INFINITY,
                    ss_max_abs: f64::INFINITY,
                    isv: f64::INFINITY,
                }
            }
        },
    };
    let act = |obs: &[f32]| -> Vec<f32> {
        match &flight {
            Some(AnyPolicy::Tether(m)) => m.forward(obs.try_into().expect("18 values")).to_vec(),
            Some(AnyPolicy::Satellite(m)) => m.forward(obs.try_into().expect("36 values")).to_vec(),
            None => policy.mean_action(obs),
        }
    };
    let mut rng = Rng::seeded(0);
    let mut obs = env.reset(&mut rng);
    let (mut reward, mut length, mut ss, mut ss_abs, mut isv) = (0.0, 0, 0.0f64, 0.0f64, 0.0);
    let settle = env.scenario.settle_time;
    let rp = env.scenario.reference_params();
    loop {
        let a = act(&obs);
        let st = env.step(&a);
        reward += st.reward;
        length += 1;
        isv += st.thrust.iter().map(|v| v * v).sum::<f64>() * env.scenario.dt;
        let s = env.state();
        if s.t >= settle - 1e-9 && s.is_finite() {
            let rf = controller::Reference::at(s.t, &rp);
            let (e, abs) = match env.kind() {
                LevelKind::Tether => (
                    crate::env::length_error(&s, &rf),
                    (0..3).fold(0.0f64, |m, j| m.max((s.tether_length(j) - rf.l).abs())),
                ),
                _ => (
                    crate::env::position_error(&s, &rf),
                    (0..6).fold(0.0f64, |m, k| m.max((s.positions()[k] - rf.r[k]).abs())),
                ),
            };
            ss = ss.max(e);
            ss_abs = ss_abs.max(abs);
        }
        obs = st.obs;
        if st.terminated {
            ss = f64::INFINITY;
            ss_abs = f64::INFINITY;
        }
        if st.terminated || st.truncated {
            break;
        }
    }
    EvalRow {
        total_steps,
        reward,
        length,
        ss_error: ss,
        ss_max_abs: ss_abs,
        isv,
    }
}

/// The controller's flight network of a frozen tether or satellite actor.
fn flight_network(policy: &FrozenPolicy, kind: LevelKind) -> Result<AnyPolicy, String> {
    let bytes = crate::export::flight_bytes(policy, kind)?;
    match kind {
        LevelKind::Tether => {
            let mut m = TetherMlp::boxed();
            m.load_bytes(&bytes).map_err(|e| e.to_string())?;
            Ok(AnyPolicy::Tether(m))
        }
        LevelKind::Satellite => {
            let mut m = SatelliteMlp::boxed();
            m.load_bytes(&bytes).map_err(|e| e.to_string())?;
            Ok(AnyPolicy::Satellite(m))
        }
        LevelKind::Central => Err("the central ablation has no flight format".into()),
    }
}

/// The actor of `sac` frozen for inference.
pub fn freeze(sac: &Sac, env: &FormationEnv) -> Result<FrozenPolicy, RunError> {
    let (obs_min, obs_max, act_min, act_max) = env.bounds();
    Ok(FrozenPolicy {
        sizes: sac.actor.net.sizes(),
        layers: sac.actor.net.export()?,
        act_dim: sac.act_dim,
        obs_mode: env.config.observation,
        obs_min,
        obs_max,
        act_min,
        act_max,
        law: env.config.law,
    })
}

fn write_csvs(out: &Path, curves: &[EpisodeRow], evals: &[EvalRow]) -> Result<(), RunError> {
    let p = out.join("curves.csv");
    let mut s = String::from("episode,total_steps,reward,length,t0,terminated\n");
    for r in curves {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.episode, r.total_steps, r.reward, r.length, r.t0, r.terminated as u8
        ));
    }
    io(&p, fs::write(&p, s))?;
    let p = out.join("evals.csv");
    let mut s = String::from("total_steps,reward,length,ss_error,ss_max_abs,isv\n");
    for r in evals {
        s.push_str(&format!(
            "{},{},{},{},{},{}\n",
            r.total_steps, r.reward, r.length, r.ss_error, r.ss_max_abs, r.isv
        ));
    }
    io(&p, fs::write(&p, s))
}

fn save_checkpoint(
    out: &Path,
    sac: &Sac,
    replay: &Replay,
    rng: &Rng,
    meta: &Meta,
) -> Result<(), RunError> {
    let mut t = sac.tensors()?;
    let dev = Device::Cpu;
    let n = replay.len;
    let (od, ad) = (replay.obs_dim, replay.act_dim);
    t.insert(
        "replay.obs".into(),
        Tensor::from_slice(&replay.obs, (n, od), &dev)?,
    );
    t.insert(
        "replay.act".into(),
        Tensor::from_slice(&replay.act, (n, ad), &dev)?,
    );
    t.insert(
        "replay.rew".into(),
        Tensor::from_slice(&replay.rew, n, &dev)?,
    );
    t.insert(
        "replay.next_obs".into(),
        Tensor::from_slice(&replay.next_obs, (n, od), &dev)?,
    );
    t.insert(
        "replay.done".into(),
        Tensor::from_slice(&replay.done, n, &dev)?,
    );
    let st = rng.state();
    let mut meta = meta.clone();
    meta.rng_seed = st.seed.to_vec();
    meta.rng_stream = st.stream;
    meta.rng_word_pos = st.word_pos.to_string();
    // Write-then-rename so an interrupted save never leaves a torn checkpoint.
    let tmp = out.join("checkpoint.safetensors.tmp");
    candle_core::safetensors::save(&t, &tmp)?;
    let p = out.join("checkpoint.safetensors");
    io(&p, fs::rename(&tmp, &p))?;
    let p = out.join("checkpoint.json");
    let text = serde_json::to_string(&meta).expect("meta serialises");
    io(&p, fs::write(&p, text))
}

fn load_checkpoint(
    out: &Path,
    sac: &mut Sac,
    replay: &mut Replay,
) -> Result<(Meta, Rng), RunError> {
    let p = out.join("checkpoint.json");
    let text = io(&p, fs::read_to_string(&p))?;
    let meta: Meta = serde_json::from_str(&text)
        .map_err(|e| RunError::Checkpoint(format!("{}: {e}", p.display())))?;
    let p = out.join("checkpoint.safetensors");
    let t: HashMap<String, Tensor> = candle_core::safetensors::load(&p, &Device::Cpu)
        .map_err(|e| RunError::Checkpoint(format!("{}: {e}", p.display())))?;
    sac.restore(
        &t,
        meta.opt_steps,
        meta.actor_opt_steps.unwrap_or(meta.opt_steps),
        meta.updates,
    )
    .map_err(RunError::Checkpoint)?;
    let get = |k: &str| -> Result<Vec<f32>, RunError> {
        t.get(k)
            .ok_or_else(|| RunError::Checkpoint(format!("no `{k}` in {}", p.display())))?
            .flatten_all()
            .and_then(|x| x.to_vec1::<f32>())
            .map_err(RunError::Tensor)
    };
    replay.obs = get("replay.obs")?;
    replay.act = get("replay.act")?;
    replay.rew = get("replay.rew")?;
    replay.next_obs = get("replay.next_obs")?;
    replay.done = get("replay.done")?;
    replay.len = meta.replay_len;
    replay.head = meta.replay_head;
    if replay.rew.len() != replay.len || replay.obs.len() != replay.len * replay.obs_dim {
        return Err(RunError::Checkpoint(
            "the replay buffer in the checkpoint does not match its metadata or the config's \
             observation size"
                .into(),
        ));
    }
    let seed: [u8; 32] = meta
        .rng_seed
        .clone()
        .try_into()
        .map_err(|_| RunError::Checkpoint("rng seed must be 32 bytes".into()))?;
    let word_pos = meta
        .rng_word_pos
        .parse::<u128>()
        .map_err(|e| RunError::Checkpoint(format!("rng position: {e}")))?;
    let rng = Rng::from_state(&RngState {
        seed,
        stream: meta.rng_stream,
        word_pos,
    });
    Ok((meta, rng))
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

/// Options that do not change what is learned.
#[derive(Default)]
pub struct RunOptions {
    /// Continue from `out/checkpoint.*` with the config saved in `out/config.toml`.
    pub resume: bool,
    /// Hide the progress bar and the periodic log lines.
    pub quiet: bool,
    /// Called with each new best policy (for `--push`).
    pub on_best: Option<OnBest>,
}

/// Trains one agent into directory `out`: `config.toml`, `curves.csv`, `evals.csv`,
/// `curves.png`, `checkpoint.*`, `final.actor.json` and `best.actor.json` (the best
/// deterministic evaluation so far).
pub fn train(cfg: &RunConfig, out: &Path, opts: &RunOptions) -> Result<Summary, RunError> {
    cfg.validate()?;
    io(out, fs::create_dir_all(out))?;
    let mut env = make_env(cfg)?;
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let mut rng = Rng::seeded(cfg.seed);
    let mut sac = Sac::new(od, ad, cfg.sac.clone(), &mut rng)?;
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
        {
            return Err(RunError::Checkpoint(format!(
                "{} was made with another config (seed, level, sac or env differ); resume with \
                 the same options or start a new --out directory",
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
    while meta.total_steps < cfg.total_steps {
        let mut obs = env.reset(&mut rng);
        let t0 = env.state().t;
        let (mut ep_reward, mut ep_len) = (0.0, 0u64);
        let terminated = loop {
            let te = Instant::now();
            let a = if meta.total_steps < cfg.warmup_steps && cfg.warmup == WarmupMode::Uniform {
                (0..ad).map(|_| rng.uniform() as f32).collect()
            } else {
                sac.sample_action(&obs, &mut rng)?
            };
            let st = env.step(&a);
            ep_reward += st.reward;
            ep_len += st.periods;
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
                obs: &obs,
                act: &a,
                rew,
                next_obs: &st.obs,
                done,
            });
            obs = st.obs;
            meta.env_seconds += te.elapsed().as_secs_f64();
            if meta.total_steps >= cfg.warmup_steps {
                let tu = Instant::now();
                let batch = replay.sample(cfg.sac.batch, &mut rng);
                let actor = sac.updates >= cfg.actor_delay;
                sac.update_parts(&batch, &mut rng, actor)?;
                meta.update_seconds += tu.elapsed().as_secs_f64();
            }
            // `total_steps` is reached at an episode end, never inside one, so a run stopped
            // there and resumed continues exactly as one that never stopped.
            if st.terminated || st.truncated {
                break st.terminated;
            }
        };
        meta.episode += 1;
        meta.curves.push(EpisodeRow {
            episode: meta.episode,
            total_steps: meta.total_steps,
            reward: ep_reward,
            length: ep_len,
            t0,
            terminated,
        });
        bar.set_position(meta.total_steps);
        bar.set_message(format!(
            "episode {} reward {:.1} len {}",
            meta.episode, ep_reward, ep_len
        ));
        if meta.total_steps >= next_eval || meta.total_steps >= cfg.total_steps {
            next_eval = (meta.total_steps / cfg.eval_every.max(1) + 1) * cfg.eval_every.max(1);
            let policy = freeze(&sac, &env)?;
            let row = evaluate(&env, &policy, meta.total_steps);
            meta.evals.push(row);
            write_csvs(out, &meta.curves, &meta.evals)?;
            // Best = survives longest, then the highest reward: a policy that fails early
            // collects fewer (negative) rewards and must not win on that.
            if cfg.keep_evaluated {
                let d = out.join("evals");
                io(&d, fs::create_dir_all(&d))?;
                let p = d.join(format!("step-{}.actor.json", meta.total_steps));
                crate::export::write_policy(&p, &policy, &env, cfg, meta.total_steps)
                    .map_err(RunError::Config)?;
            }
            let score = row.score_by(cfg.selection, &meta.evals[0], cfg.selection_tolerance);
            if meta.best_reward.is_none_or(|b| score > b) {
                meta.best_reward = Some(score);
                let p = out.join("best.actor.json");
                crate::export::write_policy(&p, &policy, &env, cfg, meta.total_steps)
                    .map_err(RunError::Config)?;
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
    let policy = freeze(&sac, &env)?;
    crate::export::write_policy(
        &out.join("final.actor.json"),
        &policy,
        &env,
        cfg,
        meta.total_steps,
    )
    .map_err(RunError::Config)?;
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
        "updates {} in {:.1} s ({:.1}/s); env steps {} in {:.1} s incl. action sampling ({:.0}/s); wall {:.1} s (this session)",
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

/// Throughput of one configuration.
#[derive(Debug, Clone, Copy)]
pub struct Bench {
    pub updates_per_s: f64,
    pub env_steps: u64,
    pub env_steps_per_s: f64,
    pub plant_steps_per_s: f64,
}

/// Measures SAC updates per second (batch from a replay filled with `updates` random
/// transitions) and environment steps per second (with the actor sampling each action).
pub fn bench(cfg: &RunConfig, updates: u64) -> Result<Bench, RunError> {
    let mut env = make_env(cfg)?;
    let (od, ad) = (env.obs_dim(), env.act_dim());
    let mut rng = Rng::seeded(cfg.seed);
    let mut sac = Sac::new(od, ad, cfg.sac.clone(), &mut rng)?;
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
    // Environment steps with the actor choosing the action.
    let t = Instant::now();
    for _ in 0..n {
        let a = sac.sample_action(&obs, &mut rng)?;
        let st = env.step(&a);
        obs = if st.terminated || st.truncated {
            env.reset(&mut rng)
        } else {
            st.obs
        };
    }
    let env_steps_per_s = n as f64 / t.elapsed().as_secs_f64();
    // Updates.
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

/// Reads a run's `curves.csv`.
pub fn read_curves(path: &Path) -> Result<Vec<EpisodeRow>, RunError> {
    let text = io(path, fs::read_to_string(path))?;
    let mut rows = Vec::new();
    for (i, line) in text.lines().enumerate().skip(1) {
        let f: Vec<&str> = line.split(',').collect();
        let bad = || {
            RunError::Config(format!(
                "{}:{}: not a curves.csv row: {line}",
                path.display(),
                i + 1
            ))
        };
        if f.len() != 6 {
            return Err(bad());
        }
        rows.push(EpisodeRow {
            episode: f[0].parse().map_err(|_| bad())?,
            total_steps: f[1].parse().map_err(|_| bad())?,
            reward: f[2].parse().map_err(|_| bad())?,
            length: f[3].parse().map_err(|_| bad())?,
            t0: f[4].parse().map_err(|_| bad())?,
            terminated: f[5] == "1",
        });
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(length: u64, reward: f64, err: f64) -> EvalRow {
        EvalRow {
            total_steps: 0,
            reward,
            length,
            ss_error: err,
            ss_max_abs: err,
            isv: 0.0,
        }
    }

    /// The kept policy survives longest; among survivors, `survival-error` keeps the smallest
    /// reported error even at a lower reward, `survival-reward` the highest reward.
    #[test]
    fn selection_puts_survival_first_then_the_chosen_figure() {
        let (low_err, high_reward, died) = (
            row(10_000, -9000.0, 0.03),
            row(10_000, -4000.0, 0.12),
            row(9_000, -100.0, f64::INFINITY),
        );
        let best =
            |sel: Selection| *EvalRow::best_of(&[low_err, high_reward, died], sel, 0.05).unwrap();
        assert_eq!(best(Selection::SurvivalError), low_err);
        assert_eq!(best(Selection::SurvivalReward), high_reward);
    }

    /// `reward-no-worse` keeps the highest reward among survivors whose error is within the
    /// tolerance of the first evaluation's (the baseline's), and never a policy that left the
    /// limit, whatever its reward.
    #[test]
    fn reward_no_worse_keeps_the_best_reward_within_the_baselines_error() {
        let baseline = row(10_000, -9000.0, 0.064);
        let slightly_worse = row(10_000, -5000.0, 0.066); // within 5 %
        let better_reward_worse_error = row(10_000, -4000.0, 0.10);
        let died = row(9_000, -100.0, f64::INFINITY);
        let rows = [baseline, better_reward_worse_error, slightly_worse, died];
        let sel = Selection::RewardNoWorse;
        assert_eq!(*EvalRow::best_of(&rows, sel, 0.05).unwrap(), slightly_worse);
        // With no tolerance only the baseline itself qualifies.
        assert_eq!(*EvalRow::best_of(&rows, sel, 0.0).unwrap(), baseline);
        // When nothing else qualifies the smallest error wins, and survival comes first.
        let rows = [baseline, better_reward_worse_error, died];
        assert_eq!(*EvalRow::best_of(&rows, sel, 0.05).unwrap(), baseline);
        let rows = [
            row(9_000, -9000.0, f64::INFINITY),
            died,
            row(10_000, -9e4, 0.5),
        ];
        assert_eq!(EvalRow::best_of(&rows, sel, 0.05).unwrap().length, 10_000);
    }

    /// A `--config` file without `level` changes only the keys it names, on top of the
    /// level's own defaults; a saved config of another level and an unknown key are refused
    /// by name.
    #[test]
    fn a_config_file_overrides_the_levels_defaults_key_by_key() {
        let dir = std::env::temp_dir().join(format!("ttfs-parse-for-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let write = |name: &str, text: &str| {
            let p = dir.join(name);
            fs::write(&p, text).unwrap();
            p
        };
        let p = write("a3.toml", "seed = 3\n[env.rewards]\na3 = 5.0\n");
        let c = RunConfig::parse_for(&p, LevelKind::Satellite).unwrap();
        let mut want = RunConfig::default_for(LevelKind::Satellite);
        want.seed = 3;
        want.env.rewards.a3 = 5.0;
        assert_eq!(c, want);
        // A saved tether config is read as written, and only for the tether level.
        let saved = toml::to_string(&RunConfig::default()).unwrap();
        let p = write("saved.toml", &saved);
        assert_eq!(
            RunConfig::parse_for(&p, LevelKind::Tether).unwrap(),
            RunConfig::default()
        );
        let e = RunConfig::parse_for(&p, LevelKind::Satellite)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("tether run") && e.contains("satellite level"),
            "{e}"
        );
        let p = write("typo.toml", "[env]\nacton_repeat = 5\n");
        let e = RunConfig::parse_for(&p, LevelKind::Tether)
            .unwrap_err()
            .to_string();
        assert!(e.contains("acton_repeat"), "{e}");
        fs::remove_dir_all(&dir).unwrap();
    }

    /// The tether agent's initial action is the reel's ramp feed-forward a ke / Dr of the
    /// default plant, de-normalised by the flight action bounds (Eq. 14).
    #[test]
    fn the_tether_start_is_the_ramps_feed_forward_voltage() {
        let s = Scenario::default();
        let p = plant_sim::Params::default();
        let ff = s.reference_params().a * p.ke / p.drum;
        assert!((ff - 5.5).abs() < 1e-12, "{ff}");
        for law in [Law::Direct, Law::Gains] {
            let bounds = controller::core::law::tether_action_bounds(law);
            let nu = bounds.denormalise(&[TETHER_FEED_FORWARD_ACTION as f32; 3]);
            assert!((nu[0] - ff).abs() < 1e-6, "{} V against {ff} V", nu[0]);
        }
    }

    #[test]
    fn both_levels_default_to_residual_starts_and_the_ablation_levels_do_not() {
        assert_eq!(
            RunConfig::default_for(LevelKind::Central),
            RunConfig {
                level: LevelKind::Central,
                ..RunConfig::default()
            }
        );
        let t = RunConfig::default_for(LevelKind::Tether);
        assert!(t.sac.near_zero_init && t.warmup == WarmupMode::Policy);
        assert_eq!(
            t.sac.init_action,
            vec![
                TETHER_FEED_FORWARD_ACTION,
                INITIAL_GAIN_ACTION,
                INITIAL_GAIN_ACTION
            ]
        );
        assert_eq!(t.env.law, Law::Gains);
        assert_eq!(
            (t.env.action_repeat, t.selection),
            (1, Selection::SurvivalReward)
        );
        t.validate().unwrap();
        let s = RunConfig::default_for(LevelKind::Satellite);
        assert!(s.sac.near_zero_init && s.warmup == WarmupMode::Policy);
        assert_eq!(s.env.action_repeat, 20);
        assert_eq!(s.selection, Selection::SurvivalReward);
        assert_eq!((s.env.law, s.env.rewards.a3), (Law::Gains, 50.0));
        RunConfig {
            tether_policy: "tether.policy".into(),
            ..s
        }
        .validate()
        .unwrap();
        let bad = RunConfig {
            env: EnvConfig {
                early_fraction: 1.5,
                ..EnvConfig::default()
            },
            ..RunConfig::default()
        };
        let e = bad.validate().unwrap_err().to_string();
        assert!(e.contains("env.early_fraction"), "{e}");
    }
}
