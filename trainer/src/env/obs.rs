//! What each agent observes: the observation bounds of a scenario and the normalised (Eq. 13)
//! or raw observations.
use controller::core::law;
use controller::core::normalise::{
    self, ActionBounds, ObsMargins, SatelliteObsBounds, TetherObsBounds, SATELLITE_ACT_DIM,
    SATELLITE_OBS_DIM, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use controller::core::reference::Deviation;
use controller::Reference;
use msgs::policy::Law;
use msgs::State;
use plant_sim::closed_loop::scenario::Scenario;

use super::{EnvConfig, ObsMode};

/// The observation bounds and action ranges of both agents for one scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Normalisation {
    pub tether_obs: TetherObsBounds,
    pub satellite_obs: SatelliteObsBounds,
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
            satellite_obs: normalise::satellite_bounds(&p, s.duration, &m)
                .expect("scenario is valid"),
            tether_act: law::tether_action_bounds(law),
            satellite_act: law::satellite_action_bounds(law),
        }
    }

    /// [`Self::for_scenario`] with the satellite gain bounds of `config`
    /// (`satellite_gain_max`, gains law only: [`crate::config::RunConfig::validate`] refuses
    /// it under the direct law).
    pub fn for_config(s: &Scenario, config: &EnvConfig) -> Normalisation {
        let mut n = Normalisation::for_scenario(s, config.law);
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

/// The satellite observation, normalised or raw.
pub fn satellite_obs(
    n: &Normalisation,
    mode: ObsMode,
    s: &State,
    rf: &Reference,
) -> [f32; SATELLITE_OBS_DIM] {
    let d = Deviation::of(s, rf);
    match mode {
        ObsMode::Normalised => normalise::satellite_observation(s, rf, &d, &n.satellite_obs),
        ObsMode::Raw => normalise::satellite_observation_raw(s, rf, &d).map(|v| v as f32),
    }
}
