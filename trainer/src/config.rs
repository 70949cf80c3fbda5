//! A training run's settings (`config.toml`): the level defaults of the shipped runs, the
//! `--config` merge and validation with the key and what to do (the run's errors are in
//! `error.rs`).
use std::path::Path;

use msgs::policy::Law;
use plant_sim::closed_loop::scenario::Scenario;
use serde::{Deserialize, Serialize};

use crate::env::{EnvConfig, LevelKind, Normalisation};
use crate::error::{io, read_text};
use crate::sac::{SacConfig, LOG_STD_MAX, LOG_STD_MIN};

pub use crate::error::RunError;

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
    /// Longest survival, then the lowest `max(e / e_0, ISV / ISV_0)`: e the reported error
    /// (the campaign's position error at the satellite level), ISV Eq. (63)'s, `_0` the first
    /// evaluation's. The figures a campaign ranks, not the reward: an evaluation better than
    /// the first on both scores below 1, and the kept one is the evaluation that improves on
    /// the first by the largest common factor. With a residual actor started at a chosen gain
    /// (`env.satellite_initial_gains`) the first evaluation is that gain's, so the kept policy
    /// is that gain unless a later actor beats it on both figures (or on one, by more than it
    /// loses on the other).
    Front,
}

/// Training across dispersions (`--dispersion`, trainer/README.md): the campaign spec whose
/// dispersion each episode is drawn from, and how many of its samples each evaluation flies.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DispersionConfig {
    /// The campaign spec (`plant-sim campaign`'s format; its arms are not read).
    pub spec: String,
    /// Samples of the spec's evaluation stream each training-time evaluation flies (the mean
    /// of their figures ranks the evaluations).
    pub evaluation_samples: u64,
    /// `true`: every episode and evaluation sample flies the navigation filter (the base
    /// scenario's `[estimator]` settings, its noise model the sample's `[sensors]`), as the
    /// campaign arms with `estimator = true` do; `false`: none does; absent (not written, so
    /// earlier configs keep their hash): as each drawn sample says.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub estimator: Option<bool>,
}

impl Default for DispersionConfig {
    fn default() -> Self {
        DispersionConfig {
            spec: String::new(),
            evaluation_samples: 4,
            estimator: None,
        }
    }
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
    /// Environments stepped at once (a vectorised environment, as SB3's `VecEnv`): each
    /// step collects one transition from every environment, then makes one update per
    /// transition (update-to-data 1, as with one environment). Each runs its own episodes (its
    /// own dispersion draws). 1 (not written) is the single environment of before.
    #[serde(default = "one_env", skip_serializing_if = "is_one_env")]
    pub envs: usize,
    /// Episodes drawn from a dispersion spec; absent (and not written, so a run without it
    /// saves the config, and hashes, of before): every episode flies `scenario`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dispersion: Option<DispersionConfig>,
}

/// Most environments of a vectorised environment.
pub const MAX_ENVS: usize = 256;

/// The most memory a run's replay buffer and batch may take where the machine does not say
/// what it has available (no `/proc/meminfo`) [bytes]: 64 GiB.
pub const MAX_TRAINING_MEMORY: u64 = 64 << 30;

/// What a run's replay buffer and batch may take [bytes], and where that figure comes from:
/// `MemAvailable` of `/proc/meminfo` (the memory the machine can give without swapping),
/// else [`MAX_TRAINING_MEMORY`].
pub fn memory_limit() -> (u64, &'static str) {
    let available = std::fs::read_to_string("/proc/meminfo").ok().and_then(|t| {
        let line = t.lines().find(|l| l.starts_with("MemAvailable:"))?;
        let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
        Some(kb.saturating_mul(1024))
    });
    match available {
        Some(b) => (b, "MemAvailable in /proc/meminfo"),
        None => (
            MAX_TRAINING_MEMORY,
            "the stated maximum MAX_TRAINING_MEMORY",
        ),
    }
}

/// Floats each sample of a batch keeps per unit of a network layer: its value before and after
/// the activation and their two gradients, in each of the five networks (the actor, two critics
/// and their two targets).
const BATCH_FLOATS_PER_UNIT: u64 = 20;

fn one_env() -> usize {
    1
}

fn is_one_env(n: &usize) -> bool {
    *n == 1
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
            envs: 1,
            dispersion: None,
        }
    }
}

/// The shipped settings of the tether level (`trainer/configs/tether.toml`, built in): the one
/// place they are written.
const TETHER_DEFAULTS: &str = include_str!("../configs/tether.toml");
/// The shipped settings of the satellite level (`trainer/configs/satellite.toml`, built in).
const SATELLITE_DEFAULTS: &str = include_str!("../configs/satellite.toml");

impl RunConfig {
    /// The defaults of a level: the paper's (Table 2: [`RunConfig::default`]) with the
    /// shipped run's settings of the level over them, key by key: `trainer/configs/tether.toml`
    /// and `trainer/configs/satellite.toml`, carried by the binary. The central level (an
    /// ablation) keeps the paper's, with the direct law. `trainer/configs/paper-*.toml` are
    /// the paper-faithful variants of the two levels (direct law, Table 2's weights).
    pub fn default_for(level: LevelKind) -> RunConfig {
        let shipped = match level {
            LevelKind::Tether => TETHER_DEFAULTS,
            LevelKind::Satellite => SATELLITE_DEFAULTS,
            LevelKind::Central => "",
        };
        let mut base = toml::Table::try_from(RunConfig {
            level,
            ..RunConfig::default()
        })
        .expect("a config is a TOML table");
        let over: toml::Table = toml::from_str(shipped).expect("the built-in level settings parse");
        merge_tables(&mut base, over);
        base.try_into()
            .expect("the built-in level settings are a config")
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
        let text = io(path, read_text(path, msgs::file::MAX_TEXT_LEN))?;
        toml::from_str(&text).map_err(|e| RunError::Config(format!("{}: {e}", path.display())))
    }

    /// Reads a `--config` file for `level`. A file without `level` overrides the level's
    /// defaults ([`RunConfig::default_for`]) key by key, so `[env.rewards] a3 = 5.0` changes
    /// one weight of the satellite settings. A file with `level` is a run's saved config and
    /// is read as written ([`RunConfig::parse`]: keys older trainers did not write take the
    /// values those trainers used); it must be for `level`. Not validated.
    pub fn parse_for(path: &Path, level: LevelKind) -> Result<RunConfig, RunError> {
        let text = io(path, read_text(path, msgs::file::MAX_TEXT_LEN))?;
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

    /// Bytes the replay buffer takes when full: `replay_capacity` transitions
    /// ([`crate::replay::Replay::transition_bytes`]).
    pub fn replay_bytes(&self) -> u64 {
        let t = crate::replay::Replay::transition_bytes(self.level.obs_dim(), self.level.act_dim());
        (self.replay_capacity as u64).saturating_mul(t)
    }

    /// Bytes one update's batch takes (an estimate from above): the sampled transitions and
    /// each layer's values and gradients ([`BATCH_FLOATS_PER_UNIT`]) for every sample.
    pub fn batch_bytes(&self) -> u64 {
        let (od, ad) = (self.level.obs_dim() as u64, self.level.act_dim() as u64);
        let units = od + ad + 1 + self.sac.hidden.iter().map(|&h| h as u64).sum::<u64>();
        let per_sample = crate::replay::Replay::transition_bytes(od as usize, ad as usize)
            .saturating_add(units.saturating_mul(BATCH_FLOATS_PER_UNIT * 4));
        (self.sac.batch as u64).saturating_mul(per_sample)
    }

    /// Refuses a replay capacity or batch whose memory is more than `limit` ([`memory_limit`]:
    /// bytes, and where the figure comes from), before anything runs.
    pub fn check_memory(&self, (limit, source): (u64, &str)) -> Result<(), RunError> {
        let gib = |b: u64| b as f64 / (1u64 << 30) as f64;
        let (batch, replay) = (self.batch_bytes(), self.replay_bytes());
        if batch > limit {
            return Err(RunError::Config(format!(
                "`sac.batch` = {} is not allowed: one update's batch needs about {batch} bytes \
                 ({:.2} GiB) and the limit is {limit} bytes ({:.2} GiB, {source}); give a \
                 smaller batch (the paper uses 256)",
                self.sac.batch,
                gib(batch),
                gib(limit)
            )));
        }
        let need = replay.saturating_add(batch);
        if need > limit {
            let fits = (limit - batch)
                / crate::replay::Replay::transition_bytes(
                    self.level.obs_dim(),
                    self.level.act_dim(),
                );
            return Err(RunError::Config(format!(
                "`replay_capacity` = {} is not allowed: the full replay buffer needs {replay} \
                 bytes ({:.2} GiB; with the batch {need} bytes) and the limit is {limit} bytes \
                 ({:.2} GiB, {source}); give at most {fits} transitions (the paper uses \
                 1000000)",
                self.replay_capacity,
                gib(replay),
                gib(limit)
            )));
        }
        Ok(())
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
        if !(1..=MAX_ENVS).contains(&self.envs) {
            return bad(
                "envs",
                self.envs.to_string(),
                &format!("must be 1 to {MAX_ENVS} (environments stepped at once)"),
            );
        }
        if self.replay_capacity < self.sac.batch {
            return bad(
                "replay_capacity",
                self.replay_capacity.to_string(),
                "must hold at least one batch (sac.batch)",
            );
        }
        self.check_memory(memory_limit())?;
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
        self.validate_satellite_gains()?;
        self.validate_satellite_base()?;
        let w = &self.env.rewards;
        if !(w.thrust_charge >= 0.0 && w.thrust_charge.is_finite()) {
            return bad(
                "env.rewards.thrust_charge",
                w.thrust_charge.to_string(),
                "must be finite and >= 0 (0 turns the peak-thrust charge off; e.g. 1.0)",
            );
        }
        if !(w.tracking_after >= 0.0 && w.tracking_after.is_finite()) {
            return bad(
                "env.rewards.tracking_after",
                w.tracking_after.to_string(),
                "must be finite and >= 0 [s from the episode's start] (0: every period; e.g. \
                 10.0, the deployment's settle_time)",
            );
        }
        if !(0.0..1.0).contains(&w.thrust_free) {
            return bad(
                "env.rewards.thrust_free",
                w.thrust_free.to_string(),
                "must be a share of the thrust limit in [0, 1) (e.g. 0.75: charged above 0.75 m/s^2)",
            );
        }
        if let Some(d) = &self.dispersion {
            if d.spec.is_empty() {
                return bad(
                    "dispersion.spec",
                    "\"\"".into(),
                    "must name a campaign spec (e.g. campaigns/training.toml), or drop [dispersion]",
                );
            }
            if !(1..=100).contains(&d.evaluation_samples) {
                return bad(
                    "dispersion.evaluation_samples",
                    d.evaluation_samples.to_string(),
                    "must be in 1..=100 (samples each training-time evaluation flies)",
                );
            }
            if !self.scenario.is_empty() {
                return Err(RunError::Config(format!(
                    "`scenario` = \"{}\" and `dispersion.spec` = \"{}\" are both set: with a \
                     dispersion the spec's base scenario is the one trained on; drop --scenario \
                     (or the spec's `scenario` names the base)",
                    self.scenario, d.spec
                )));
            }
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

    /// `env.satellite_gain_max` and `env.satellite_initial_gains`: the gains law, a satellite
    /// agent, finite gains, bounds > 0 and initial gains strictly inside them.
    fn validate_satellite_gains(&self) -> Result<(), RunError> {
        let (max, init) = (
            self.env.satellite_gain_max,
            self.env.satellite_initial_gains,
        );
        for (key, g) in [
            ("env.satellite_gain_max", max),
            ("env.satellite_initial_gains", init),
        ] {
            let Some(g) = g else { continue };
            let shown = format!("{{ kp = {}, kd = {} }}", g.kp, g.kd);
            let fail = |what: String| Err(RunError::Config(format!("`{key}` = {shown} {what}")));
            if self.env.law != Law::Gains {
                return fail(
                    "needs the gains law (`env.law = \"gains\"`): the direct law's outputs are \
                     thrusts, not gains"
                        .into(),
                );
            }
            if self.level == LevelKind::Tether {
                return fail("applies to the satellite and central levels, not the tether".into());
            }
            if !(g.kp.is_finite() && g.kd.is_finite() && g.kp >= 0.0 && g.kd >= 0.0) {
                return fail("must be finite gains >= 0 [kp in s^-2, kd in s^-1]".into());
            }
        }
        if let Some(g) = max {
            // The flight format's intervals (`msgs::policy::Law::bound_interval`): a policy
            // declaring more would be refused by every loader, the trainer's evaluation too.
            let (_, kp_top) = Law::Gains.bound_interval(msgs::policy::Role::Satellite, 0);
            let (_, kd_top) = Law::Gains.bound_interval(msgs::policy::Role::Satellite, 1);
            if !(g.kp > 0.0 && g.kd > 0.0 && g.kp <= kp_top as f64 && g.kd <= kd_top as f64) {
                return Err(RunError::Config(format!(
                    "`env.satellite_gain_max` = {{ kp = {}, kd = {} }} must be in (0, {kp_top}] \
                     s^-2 and (0, {kd_top}] s^-1 (the lower bounds are 0; the flight format \
                     refuses larger gain bounds, docs/policy-format.md)",
                    g.kp, g.kd
                )));
            }
        }
        if let Some(g) = init {
            let b = self.satellite_gain_bounds();
            let (kp_max, kd_max) = (b.max[0] as f64, b.max[1] as f64);
            if !(g.kp > 0.0 && g.kp < kp_max && g.kd > 0.0 && g.kd < kd_max) {
                return Err(RunError::Config(format!(
                    "`env.satellite_initial_gains` = {{ kp = {}, kd = {} }} must lie strictly \
                     inside the gain bounds (0, {kp_max}) s^-2 and (0, {kd_max}) s^-1 (raise \
                     `env.satellite_gain_max`, or choose a gain inside)",
                    g.kp, g.kd
                )));
            }
            if !self.sac.near_zero_init {
                return Err(RunError::Config(
                    "`env.satellite_initial_gains` needs `sac.near_zero_init = true` (the \
                     initial gains are the near-zero actor's mean)"
                        .into(),
                ));
            }
        }
        Ok(())
    }

    /// `env.satellite_base`: a satellite agent, a schedule whose gains and times can fly
    /// (the checks of a campaign arm's `scheduled_gain`).
    fn validate_satellite_base(&self) -> Result<(), RunError> {
        let Some(b) = self.env.satellite_base else {
            return Ok(());
        };
        let g = b.scheduled_gain;
        if self.level != LevelKind::Satellite {
            return Err(RunError::Config(
                "`env.satellite_base` is set for a tether or central run: it is the law a \
                 satellite agent is trained on top of (`trainer satellite`); remove it"
                    .into(),
            ));
        }
        let key = "env.satellite_base.scheduled_gain";
        for (k, gain) in [("soft", g.soft), ("stiff", g.stiff)] {
            plant_sim::closed_loop::control::FixedGain::checked(gain.kp, gain.kd).map_err(|e| {
                RunError::Config(format!(
                    "`{key}.{k}.{}` = {} is not allowed: {}",
                    e.name,
                    e.value,
                    e.allowed()
                ))
            })?;
        }
        plant_sim::closed_loop::control::ScheduledGain::checked(g.soft, g.stiff, g.from, g.to)
            .map_err(|e| {
                RunError::Config(format!(
                    "`{key}.{}` = {} is not allowed: {}",
                    e.name, e.value, e.allowed
                ))
            })?;
        Ok(())
    }

    /// The satellite gain bounds the run trains in (and its policy declares).
    fn satellite_gain_bounds(&self) -> controller::core::normalise::ActionBounds<6> {
        Normalisation::for_config(&Scenario::default(), &self.env).satellite_act
    }

    /// The SAC settings the run's agent starts from: `sac` with `sac.init_action`'s satellite
    /// shares set by `env.satellite_initial_gains` when it is given (normalised within the
    /// run's gain bounds).
    pub fn sac_config(&self) -> crate::sac::SacConfig {
        let mut sac = self.sac.clone();
        if let Some(g) = self.env.satellite_initial_gains {
            let b = self.satellite_gain_bounds();
            let share: Vec<f64> = g
                .per_output()
                .iter()
                .zip(b.min.iter().zip(&b.max))
                .map(|(v, (lo, hi))| (v - *lo as f64) / (*hi as f64 - *lo as f64))
                .collect();
            let offset = match self.level {
                LevelKind::Central => LevelKind::Tether.act_dim(),
                _ => 0,
            };
            if sac.init_action.len() != self.level.act_dim() {
                sac.init_action = vec![0.5; self.level.act_dim()];
            }
            sac.init_action[offset..offset + share.len()].copy_from_slice(&share);
        }
        sac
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

#[cfg(test)]
mod tests;
