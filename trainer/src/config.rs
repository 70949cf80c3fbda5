//! A training run's settings (`config.toml`): the level defaults of the shipped runs, the
//! `--config` merge and the memory a run needs; the checks are in `config/validate.rs`, the
//! run's errors in `error.rs`.
use std::path::Path;

use plant_sim::closed_loop::scenario::Scenario;
use serde::{Deserialize, Serialize};

use crate::env::{EnvConfig, LevelKind, Normalisation};
use crate::error::{io, read_text};
use crate::sac::SacConfig;

pub use crate::error::RunError;

mod validate;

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

    /// Length of the trained agent's observation (the satellite agent's as
    /// `env.satellite_observation` says).
    pub fn obs_dim(&self) -> usize {
        self.level
            .obs_dim_of(self.env.satellite_observation.unwrap_or_default())
    }

    /// Bytes the replay buffer takes when full: `replay_capacity` transitions
    /// ([`crate::replay::Replay::transition_bytes`]).
    pub fn replay_bytes(&self) -> u64 {
        let t = crate::replay::Replay::transition_bytes(self.obs_dim(), self.level.act_dim());
        (self.replay_capacity as u64).saturating_mul(t)
    }

    /// Bytes one update's batch takes (an estimate from above): the sampled transitions and
    /// each layer's values and gradients ([`BATCH_FLOATS_PER_UNIT`]) for every sample.
    pub fn batch_bytes(&self) -> u64 {
        let (od, ad) = (self.obs_dim() as u64, self.level.act_dim() as u64);
        let units = od + ad + 1 + self.sac.hidden.iter().map(|&h| h as u64).sum::<u64>();
        let per_sample = crate::replay::Replay::transition_bytes(od as usize, ad as usize)
            .saturating_add(units.saturating_mul(BATCH_FLOATS_PER_UNIT * 4));
        (self.sac.batch as u64).saturating_mul(per_sample)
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
