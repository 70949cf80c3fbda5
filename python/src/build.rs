//! An environment from the Python keyword arguments, as `trainer` builds one from its options:
//! the level's shipped config (or `config=`), the options over it, validated, then
//! `trainer::training_eval::make_env`.
use std::path::{Path, PathBuf};

use campaign::spec::with_estimator;
use plant_sim::closed_loop::scenario::Scenario;
use pyo3::exceptions::{PyFileNotFoundError, PyValueError};
use pyo3::prelude::*;
use trainer::config::{RunConfig, RunError};
use trainer::env::{FormationEnv, LevelKind};
use trainer::training_eval::{make_env, make_env_with};

/// The tether policy the project ships (`policies/tether.policy`), carried by the module: the
/// satellite level's frozen tether policy when `tether_policy=` is not given, so the package
/// needs no checkout.
pub const SHIPPED_TETHER_POLICY: &[u8] = include_bytes!("../../policies/tether.policy");

/// What `tether_policy` names when the shipped one flies (in messages).
const SHIPPED_NAME: &str = "the shipped tether policy (policies/tether.policy)";

/// The keyword arguments an environment takes (the Python classes list the same names).
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// A trainer config TOML (`trainer tether --config`): keys over the level's shipped ones.
    pub config: Option<PathBuf>,
    /// The scenario TOML the environment flies (`--scenario`).
    pub scenario: Option<PathBuf>,
    /// A campaign spec whose `[dispersion]` each episode is drawn from (`--dispersion`).
    pub dispersion: Option<PathBuf>,
    /// The navigation filter on or off in every episode (`None`: as the scenario or each
    /// dispersion sample says).
    pub estimator: Option<bool>,
    /// Longest episode [control periods] (`--episode-steps`).
    pub episode_steps: Option<u64>,
    /// `direct` or `gains`.
    pub law: Option<String>,
    /// The frozen tether policy of the satellite level (`--tether-policy`).
    pub tether_policy: Option<PathBuf>,
}

/// A missing file named by its keyword, as a `FileNotFoundError`.
fn exists(keyword: &str, path: &Option<PathBuf>, what: &str) -> PyResult<()> {
    match path {
        Some(p) if !p.is_file() => Err(PyFileNotFoundError::new_err(format!(
            "{keyword}={:?}: no such file; give the path of {what}",
            p.display().to_string()
        ))),
        _ => Ok(()),
    }
}

/// A trainer error as the Python exception that says it: a missing file is a
/// `FileNotFoundError`, everything else a `ValueError`.
pub fn run_error(e: RunError) -> PyErr {
    match &e {
        RunError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound => {
            PyFileNotFoundError::new_err(e.to_string())
        }
        _ => PyValueError::new_err(e.to_string()),
    }
}

/// The levels by the names the Python side gives them (`level=`, `Env.level`).
const LEVELS: [(&str, LevelKind); 3] = [
    ("tether", LevelKind::Tether),
    ("satellite", LevelKind::Satellite),
    ("central", LevelKind::Central),
];

/// The level named `name`.
pub fn level(name: &str) -> PyResult<LevelKind> {
    LEVELS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|&(_, k)| k)
        .ok_or_else(|| {
            PyValueError::new_err(format!(
                "level {name:?} is not a ttfs level; use \"tether\", \"satellite\" or \"central\""
            ))
        })
}

/// The name of level `kind`.
pub fn level_name(kind: LevelKind) -> &'static str {
    LEVELS
        .iter()
        .find(|(_, k)| *k == kind)
        .map(|&(n, _)| n)
        .expect("every level has a name")
}

/// The run config of `level` with `o` over it, validated.
pub fn config(level: LevelKind, o: &Options) -> PyResult<RunConfig> {
    exists("config", &o.config, "a trainer config TOML")?;
    exists(
        "scenario",
        &o.scenario,
        "a scenario TOML (e.g. scenarios/deployment.toml)",
    )?;
    exists(
        "dispersion",
        &o.dispersion,
        "a campaign spec with a [dispersion] table",
    )?;
    exists("tether_policy", &o.tether_policy, "a tether .policy file")?;
    if o.tether_policy.is_some() && level != LevelKind::Satellite {
        return Err(PyValueError::new_err(format!(
            "tether_policy= is the satellite level's frozen tether policy; the {} level has none \
             (drop it, or make ttfs/Satellite-v0)",
            level_name(level)
        )));
    }
    let mut cfg = match &o.config {
        Some(p) => RunConfig::parse_for(p, level).map_err(run_error)?,
        None => RunConfig::default_for(level),
    };
    cfg.level = level;
    if let Some(s) = &o.scenario {
        cfg.scenario = s.display().to_string();
    }
    if let Some(d) = &o.dispersion {
        let mut dc = cfg.dispersion.take().unwrap_or_default();
        dc.spec = d.display().to_string();
        cfg.dispersion = Some(dc);
    }
    if let (Some(on), Some(dc)) = (o.estimator, cfg.dispersion.as_mut()) {
        dc.estimator = Some(on);
    }
    if let Some(e) = o.episode_steps {
        if e == 0 {
            return Err(PyValueError::new_err(
                "episode_steps=0: an episode needs at least one control period; give a positive count \
                 (the shipped configs use 1000)",
            ));
        }
        cfg.env.episode_steps = e;
    }
    if let Some(l) = &o.law {
        cfg.env.law = msgs::policy::Law::from_name(l).ok_or_else(|| {
            PyValueError::new_err(format!(
                "law={l:?} is not an output law; use \"direct\" (the paper's) or \"gains\""
            ))
        })?;
    }
    if level == LevelKind::Satellite {
        cfg.tether_policy = match &o.tether_policy {
            Some(p) => p.display().to_string(),
            None => SHIPPED_NAME.into(),
        };
    }
    cfg.validate().map_err(run_error)?;
    Ok(cfg)
}

/// The environment of `cfg` (`o` gives the tether policy and the filter switch).
pub fn environment(cfg: &RunConfig, o: &Options) -> PyResult<FormationEnv> {
    let env = match (&o.tether_policy, cfg.level) {
        (None, LevelKind::Satellite) => make_env_with(cfg, || Ok(SHIPPED_TETHER_POLICY.to_vec())),
        _ => make_env(cfg),
    }
    .map_err(run_error)?;
    // Without a dispersion the switch goes onto the scenario itself (with one, each drawn
    // sample gets it: `DispersionConfig::estimator`).
    match o.estimator {
        Some(on) if cfg.dispersion.is_none() && env.scenario.estimator.is_some() != on => {
            let scenario = filter_switched(&cfg.scenario, env.scenario.clone(), on)?;
            FormationEnv::new(scenario, env.level.clone(), env.config.clone())
                .map_err(|e| PyValueError::new_err(e.to_string()))
        }
        _ => Ok(env),
    }
}

/// `scenario` (read from `path`, or the built-in deployment when `path` is empty) with its
/// navigation filter on or off: the file's `[estimator]` settings with `enabled` set, as a
/// campaign arm switches it; the built-in deployment's default settings.
fn filter_switched(path: &str, mut scenario: Scenario, on: bool) -> PyResult<Scenario> {
    let bad = |e: String| PyValueError::new_err(format!("estimator={on}: {e}"));
    if !on {
        scenario.estimator = None;
        return Ok(scenario);
    }
    if path.is_empty() {
        let filter = Scenario::from_toml_str("[estimator]\nenabled = true\n", "<defaults>")
            .map_err(|e| bad(e.to_string()))?;
        scenario.estimator = filter.estimator;
        return Ok(scenario);
    }
    let p = Path::new(path);
    let text = std::fs::read_to_string(p).map_err(|e| bad(format!("{path}: {e}")))?;
    let text = with_estimator(&text, on).map_err(|e| bad(format!("{path}: {e}")))?;
    Scenario::from_toml_str_at(&text, p).map_err(|e| bad(e.to_string()))
}
