//! The deterministic evaluation of an actor during training, on the controller's own flight
//! network, and the environment a config builds.
use std::path::Path;
use std::sync::Arc;

use controller::core::normalise::SATELLITE_OBS_MAX;
use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;

use crate::config::RunConfig;
use crate::curves::EvalRow;
use crate::dispersion::Dispersion;
use crate::env::{EnvError, FormationEnv, Level, LevelKind, ObsMode, ResetMode};
use crate::error::{ExportError, RunError};
use crate::frozen::FrozenPolicy;
use crate::rng::Rng;
use crate::sac::Sac;

/// Builds the environment of a config (loading the frozen tether policy if needed).
pub fn make_env(cfg: &RunConfig) -> Result<FormationEnv, RunError> {
    make_env_with(cfg, || {
        let path = Path::new(&cfg.tether_policy);
        let p = crate::export::load_frozen(path).map_err(RunError::Policy)?;
        if p.act_dim != 3 || p.sizes[0] != 18 {
            return Err(RunError::Config(format!(
                "{} is not a tether policy (sizes {:?}; a tether policy maps 18 -> 3)",
                cfg.tether_policy, p.sizes
            )));
        }
        crate::export::policy_bytes(path).map_err(RunError::Policy)
    })
}

/// [`make_env`] with the satellite level's frozen tether policy (its flight `.policy` bytes)
/// from `tether_policy` instead of the file `cfg.tether_policy` names; called at the satellite
/// level only, after the dispersion and the scenario loaded. `cfg.tether_policy` names the
/// policy in the error of one the controller refuses.
pub fn make_env_with(
    cfg: &RunConfig,
    tether_policy: impl FnOnce() -> Result<Vec<u8>, RunError>,
) -> Result<FormationEnv, RunError> {
    let dispersion = cfg
        .dispersion
        .as_ref()
        .map(|d| Dispersion::load(Path::new(&d.spec), d.evaluation_samples, d.estimator))
        .transpose()?;
    let scenario = match &dispersion {
        Some(d) => d.base()?,
        None => cfg.scenario()?,
    };
    // The feed-forward base flies the filter's estimate: every episode flies the filter.
    let filtered = match &dispersion {
        Some(d) => d.estimator == Some(true),
        None => scenario.estimator.is_some(),
    };
    let ff = cfg.env.satellite_base.map(|b| b.feed_forward());
    if matches!(ff, Some(Ok(Some(_)))) && !filtered {
        return Err(RunError::Config(
            EnvError::FeedForwardWithoutFilter.to_string(),
        ));
    }
    let level = match cfg.level {
        LevelKind::Tether => Level::Tether,
        LevelKind::Central => Level::Central,
        LevelKind::Satellite => Level::Satellite(tether_policy()?),
    };
    let env = FormationEnv::new(scenario, level, cfg.env.clone()).map_err(|e| match e {
        EnvError::TetherPolicy(_) => RunError::Config(format!("{}: {e}", cfg.tether_policy)),
        e => RunError::Config(e.to_string()),
    })?;
    Ok(match dispersion {
        Some(d) => env.with_dispersion(Arc::new(d)),
        None => env,
    })
}

/// The deterministic policy run over the whole scenario from the reference at t = 0, no
/// reset noise (the scenario's own sensor noise, if any). With a dispersion, the run of each
/// of its evaluation samples from the sample's own initial state: the reward and the figures
/// are the samples' means, the length the shortest.
///
/// The actions come from the controller's own flight network (`controller::core::policy`,
/// the kernel that flies) loaded from the policy's flight bytes, so the policy is selected on
/// the forward it will fly with; the env then applies Eq. (14) and the policy's law through
/// the core, as the controller does. The ablations without a flight format (the central
/// agent, raw observations) use the host forward of [`FrozenPolicy`]. An actor the flight
/// loader refuses (e.g. non-finite weights) scores as a failure at step 0.
pub fn evaluate(env_template: &FormationEnv, policy: &FrozenPolicy, total_steps: u64) -> EvalRow {
    let Some(d) = env_template.dispersion.clone() else {
        return evaluate_one(env_template, None, policy, total_steps);
    };
    let n = d.evaluation_samples;
    let rows: Vec<EvalRow> = (0..n)
        .map(|i| {
            // Drawn once already when the spec was loaded.
            let s = d
                .evaluation(i)
                .expect("the evaluation samples were checked at load");
            evaluate_one(env_template, Some(s), policy, total_steps)
        })
        .collect();
    let mean = |f: fn(&EvalRow) -> f64| rows.iter().map(f).sum::<f64>() / n as f64;
    EvalRow {
        total_steps,
        reward: mean(|r| r.reward),
        length: rows.iter().map(|r| r.length).min().unwrap_or(0),
        ss_error: mean(|r| r.ss_error),
        ss_max_abs: mean(|r| r.ss_max_abs),
        isv: mean(|r| r.isv),
    }
}

/// One deterministic run: of the environment's own scenario from the reference at t = 0, or
/// of `sample` from its initial state.
fn evaluate_one(
    env_template: &FormationEnv,
    sample: Option<plant_sim::closed_loop::scenario::Scenario>,
    policy: &FrozenPolicy,
    total_steps: u64,
) -> EvalRow {
    let mut env = env_template.clone();
    env.config.reset = ResetMode::Fixed;
    env.config.episode_steps = env.scenario.steps;
    // The policy acts every control period, as it flies.
    env.config.action_repeat = 1;
    env.config.tether_noise = [0.0; 2];
    env.config.satellite_noise = [0.0; 2];
    // The evaluation flies the fault detector as in flight, whatever the episodes do.
    env.config.fault_detection = true;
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
            Some(AnyPolicy::Satellite(m)) => {
                // The observation's values at the front of the network's input array.
                let mut x = [0.0f32; SATELLITE_OBS_MAX];
                x[..obs.len()].copy_from_slice(obs);
                m.forward(&x).to_vec()
            }
            None => policy.mean_action(obs),
        }
    };
    let mut obs = match sample {
        Some(s) => env.start_scenario(s),
        None => {
            // The evaluation's own reset: no draw from a dispersion.
            env.dispersion = None;
            env.reset(&mut Rng::seeded(0))
        }
    };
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
fn flight_network(policy: &FrozenPolicy, kind: LevelKind) -> Result<AnyPolicy, ExportError> {
    let bytes = crate::export::flight_bytes(policy, kind)?;
    match kind {
        LevelKind::Tether => {
            let mut m = TetherMlp::boxed();
            m.load_bytes(&bytes).map_err(ExportError::Load)?;
            Ok(AnyPolicy::Tether(m))
        }
        LevelKind::Satellite => {
            let mut m = SatelliteMlp::boxed();
            m.load_bytes(&bytes).map_err(ExportError::Load)?;
            Ok(AnyPolicy::Satellite(m))
        }
        LevelKind::Central => Err(ExportError::Central),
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
