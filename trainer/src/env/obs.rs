//! What each agent observes: the observation bounds of a scenario and the normalised (Eq. 13)
//! or raw observations.
use controller::core::law;
use controller::core::normalise::{
    self, ActionBounds, ObsBounds, ObsMargins, TetherObsBounds, SATELLITE_ACT_DIM,
    SATELLITE_OBS_MAX, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use controller::core::reference::Deviation;
use controller::Reference;
use msgs::policy::{Law, Observation, Role, DISTURBANCE_DIM};
use msgs::State;
use plant_sim::closed_loop::scenario::Scenario;

use super::{EnvConfig, ObsMode};

/// The observation bounds and action ranges of both agents for one scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalisation {
    pub tether_obs: TetherObsBounds,
    /// The satellite observation's bounds, full length
    /// ([`normalise::satellite_policy_bounds`]): its first
    /// `satellite_observation.dim(Role::Satellite)` are the observation's.
    pub satellite_obs: ObsBounds<SATELLITE_OBS_MAX>,
    /// What the satellite agent observes (`[env] satellite_observation`).
    pub satellite_observation: Observation,
    pub tether_act: ActionBounds<TETHER_ACT_DIM>,
    pub satellite_act: ActionBounds<SATELLITE_ACT_DIM>,
}

impl Normalisation {
    /// docs/model.md's bounds: reference ranges over [0, t_f] plus the termination margins; the
    /// action ranges of `law`.
    pub fn for_scenario(s: &Scenario, law: Law) -> Normalisation {
        let p = s.reference_params();
        let m = ObsMargins::default();
        Normalisation {
            tether_obs: normalise::tether_bounds(&p, s.duration, &m).expect("scenario is valid"),
            satellite_obs: normalise::satellite_policy_bounds(
                &normalise::satellite_bounds(&p, s.duration, &m).expect("scenario is valid"),
            ),
            satellite_observation: Observation::Standard,
            tether_act: law::tether_action_bounds(law),
            satellite_act: law::satellite_action_bounds(law),
        }
    }

    /// [`Self::for_scenario`] with the satellite gain bounds of `config`
    /// (`satellite_gain_max`, gains law only: [`crate::config::RunConfig::validate`] refuses
    /// it under the direct law).
    pub fn for_config(s: &Scenario, config: &EnvConfig) -> Normalisation {
        let mut n = Normalisation::for_scenario(s, config.law);
        n.satellite_observation = config.satellite_observation.unwrap_or_default();
        if let (Law::Gains, Some(g)) = (config.law, config.satellite_gain_max) {
            n.satellite_act.max = g.per_output().map(|v| v as f32);
        }
        if let (Law::Direct, Some(u)) = (config.law, config.satellite_thrust_max) {
            n.satellite_act.min = [-u as f32; SATELLITE_ACT_DIM];
            n.satellite_act.max = [u as f32; SATELLITE_ACT_DIM];
        }
        n
    }
}

/// The tether observation, normalised or raw.
pub fn tether_obs(
    n: &Normalisation,
    mode: ObsMode,
    s: &State,
    rf: &Reference,
) -> [f32; TETHER_OBS_DIM] {
    let d = Deviation::of(s, rf);
    match mode {
        ObsMode::Normalised => normalise::tether_observation(s, rf, &d, &n.tether_obs),
        ObsMode::Raw => normalise::tether_observation_raw(s, rf, &d).map(|v| v as f32),
    }
}

impl Normalisation {
    /// Length of the satellite agent's observation.
    pub fn satellite_obs_len(&self) -> usize {
        self.satellite_observation.dim(Role::Satellite)
    }
}

/// The satellite observation, normalised or raw, of [`Normalisation::satellite_obs_len`]
/// values: the control core's ([`normalise::satellite_policy_observation`]) with the
/// filter's unknown accelerations `b` (`Controller::satellite_disturbance`).
pub fn satellite_obs(
    n: &Normalisation,
    mode: ObsMode,
    s: &State,
    rf: &Reference,
    b: &[f64; DISTURBANCE_DIM],
) -> Vec<f32> {
    let d = Deviation::of(s, rf);
    let o = n.satellite_observation;
    let len = n.satellite_obs_len();
    match mode {
        ObsMode::Normalised => {
            normalise::satellite_policy_observation(s, rf, &d, o, b, &n.satellite_obs)[..len]
                .to_vec()
        }
        ObsMode::Raw => normalise::satellite_policy_observation_raw(s, rf, &d, o, b)[..len]
            .iter()
            .map(|&v| v as f32)
            .collect(),
    }
}
