//! An environment's settings (`[env]` of a run's config) and the level it trains.
use controller::core::normalise::{
    SATELLITE_ACT_DIM, SATELLITE_OBS_DIM, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use msgs::policy::{Law, Observation, Role};
use serde::{Deserialize, Serialize};

use super::RewardWeights;

/// Which agent an environment trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum LevelKind {
    Tether,
    Satellite,
    Central,
}

impl LevelKind {
    /// Length of the level's action.
    pub fn act_dim(self) -> usize {
        match self {
            LevelKind::Tether => TETHER_ACT_DIM,
            LevelKind::Satellite => SATELLITE_ACT_DIM,
            LevelKind::Central => TETHER_ACT_DIM + SATELLITE_ACT_DIM,
        }
    }

    /// Length of the level's observation (the satellite agent's standard one).
    pub fn obs_dim(self) -> usize {
        self.obs_dim_of(Observation::Standard)
    }

    /// Length of the level's observation with the satellite agent observing `satellite`.
    pub fn obs_dim_of(self, satellite: Observation) -> usize {
        let s = satellite.dim(Role::Satellite);
        debug_assert!(satellite != Observation::Standard || s == SATELLITE_OBS_DIM);
        match self {
            LevelKind::Tether => TETHER_OBS_DIM,
            LevelKind::Satellite => s,
            LevelKind::Central => TETHER_OBS_DIM + s,
        }
    }
}

/// The level with what it needs.
#[derive(Debug, Clone)]
pub enum Level {
    Tether,
    /// The frozen tether policy (its flight `.policy` bytes) that drives the reels beside
    /// nu_b, inside the real [`controller::Controller`].
    Satellite(Vec<u8>),
    Central,
}

/// How an episode starts (Eqs. 22-23, or the ablation).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ResetMode {
    /// A random instant of the reference plus uniform noise (the paper's).
    Random,
    /// Always t = 0 on the reference plus the same noise (the ablation of Figs. 9-10).
    Fixed,
}

/// What the agent sees.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ObsMode {
    /// Min-max normalised, Eq. (13) (the paper's).
    Normalised,
    /// The raw values in SI units (the ablation of Fig. 11).
    Raw,
}

/// The satellite gains' upper bounds of the gains law [s^-2, s^-1], the same for every
/// satellite (`[env] satellite_gain_max = { kp = 30.0, kd = 40.0 }`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SatelliteGains {
    pub kp: f64,
    pub kd: f64,
}

impl SatelliteGains {
    /// The six outputs `[kp, kd]` per satellite.
    pub fn per_output(&self) -> [f64; SATELLITE_ACT_DIM] {
        [self.kp, self.kd, self.kp, self.kd, self.kp, self.kd]
    }
}

/// The satellite law a satellite agent is trained on top of (`[env] satellite_base =
/// { scheduled_gain = { soft = { kp, kd }, stiff = { kp, kd }, from, to } }`, or the schedule
/// with the navigation filter's estimated disturbance fed forward, `satellite_base =
/// { disturbance_feed_forward = { scheduled_gain = { .. }, gain = 1.0 } }`: the keys of a
/// campaign arm's and a scenario's `scheduled_gain` and `disturbance_feed_forward`): the
/// control core flies it under the agent's term (`Controller::set_satellite_base`, and
/// `Controller::set_disturbance_feed_forward` for the feed-forward), so the agent learns a
/// residual on it. Its policy flies on the same base (a campaign arm's or a scenario's
/// `satellite_base`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", deny_unknown_fields)]
pub enum SatelliteBase {
    ScheduledGain(plant_sim::closed_loop::control::ScheduledGain),
    DisturbanceFeedForward(FeedForwardBase),
}

/// The schedule with `gain` x the filter's estimated disturbance fed forward (the core's
/// `feed_forward.rs`), the value of `satellite_base = { disturbance_feed_forward = .. }`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FeedForwardBase {
    pub scheduled_gain: plant_sim::closed_loop::control::ScheduledGain,
    pub gain: f64,
}

impl SatelliteBase {
    /// The key of the base inside `satellite_base` (for messages).
    pub fn key(&self) -> &'static str {
        match self {
            SatelliteBase::ScheduledGain(_) => "scheduled_gain",
            SatelliteBase::DisturbanceFeedForward(_) => "disturbance_feed_forward.scheduled_gain",
        }
    }

    /// The base's schedule.
    pub fn schedule(&self) -> &plant_sim::closed_loop::control::ScheduledGain {
        match self {
            SatelliteBase::ScheduledGain(g) => g,
            SatelliteBase::DisturbanceFeedForward(f) => &f.scheduled_gain,
        }
    }

    /// The base's schedule, to change it.
    pub fn schedule_mut(&mut self) -> &mut plant_sim::closed_loop::control::ScheduledGain {
        match self {
            SatelliteBase::ScheduledGain(g) => g,
            SatelliteBase::DisturbanceFeedForward(f) => &mut f.scheduled_gain,
        }
    }

    /// The control core's law of the base.
    pub fn law(&self) -> controller::core::law::ExtraLaw {
        self.schedule().law()
    }

    /// The feed-forward the base flies beside its schedule, if any; `Err` holds a gain the
    /// core refuses.
    pub fn feed_forward(
        &self,
    ) -> Result<Option<controller::core::feed_forward::DisturbanceFeedForward>, f64> {
        match self {
            SatelliteBase::ScheduledGain(_) => Ok(None),
            SatelliteBase::DisturbanceFeedForward(f) => {
                controller::core::feed_forward::DisturbanceFeedForward::checked(f.gain).map(Some)
            }
        }
    }
}

/// The environment's settings (saved in the run's config).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EnvConfig {
    /// Longest episode [control steps]; an episode also ends at t_f (Eqs. 20-21).
    pub episode_steps: u64,
    pub reset: ResetMode,
    pub observation: ObsMode,
    pub rewards: RewardWeights,
    /// Termination threshold on ||l - l_d|| [m] (Eq. 20).
    pub tether_limit: f64,
    /// Termination threshold on ||r - r^d|| [m] (Eq. 21).
    pub satellite_limit: f64,
    /// Reset noise (Eq. 22): tether length [m] and reel speed [m/s], uniform +-.
    pub tether_noise: [f64; 2],
    /// Reset noise (Eq. 23): position [m] and velocity [m/s], uniform +-.
    pub satellite_noise: [f64; 2],
    /// Share of the random resets drawn from t in [0, early_window) instead of the whole
    /// reference: the stiff start of the deployment (ramp, largest errors) is where a
    /// deterministic run from t = 0 fails, and uniform starts visit it ~10 % of the time.
    pub early_fraction: f64,
    /// The early window [s] of `early_fraction`.
    pub early_window: f64,
    /// Control periods each action is held for (the control law itself runs every period).
    /// A longer hold makes each decision's effect on the slow satellite motion visible to
    /// the critic and stretches the discount horizon (gamma per decision) to match.
    pub action_repeat: u64,
    /// How the trained agent's outputs become its learned term (`msgs::policy::Law`):
    /// `direct` (the paper's: the outputs are nu_l / u_l) or `gains` (a gain-scheduled
    /// residual: gains on the tracking error, applied every control period).
    pub law: Law,
    /// Under the gains law, the satellite gains' upper bounds (the lower ones stay 0); the
    /// exported policy declares them. Absent (the default, not written to a saved config):
    /// `controller::core::law::SATELLITE_GAIN_BOUNDS` (kp 60 s^-2, kd 20 s^-1). Whatever the
    /// bounds, the controller clamps the learned thrust to +-1 m/s^2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub satellite_gain_max: Option<SatelliteGains>,
    /// Under the gains law, the satellite agent's initial gains (the mean of its near-zero
    /// start, `sac.near_zero_init`), e.g. a point of the fixed-gain front; they set
    /// `sac.init_action`'s satellite shares within the bounds. Absent: `sac.init_action` as
    /// given.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub satellite_initial_gains: Option<SatelliteGains>,
    /// Under the direct law, the satellite agent's thrust bound [m/s^2]: its outputs range
    /// over +-this per axis (the exported policy declares it), a small residual on its base.
    /// Absent (the default, not written to a saved config): the paper's +-1 m/s^2.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub satellite_thrust_max: Option<f64>,
    /// The satellite law the satellite agent's term flies on top of ([`SatelliteBase`]).
    /// Absent (the default, not written to a saved config): PD alone under the term.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub satellite_base: Option<SatelliteBase>,
    /// Whether the controller's fault detector flies in the training episodes, as the
    /// scenario sets it (`true`), or is off (`false`, the default, not written to a saved
    /// config). On, an exploring agent's commands trip it within an episode (reel commands
    /// that drive the three reels apart trip the reel residual, which assumes they run
    /// together), the learned term is taken off that level for the rest of the episode and PD
    /// flies it: the transitions after the trip say nothing of the agent's actions. Turn it on
    /// for episodes with faults, where what the level does after a detection is the point.
    /// The training's evaluations fly the detector as the scenario sets it, as in flight.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub fault_detection: bool,
    /// What the satellite agent observes (`msgs::policy::Observation`): `standard` (the
    /// paper's 36 values) or `with_disturbance` (those and the navigation filter's estimated
    /// unknown acceleration b of each satellite axis, 6 more: what the filter knows of the
    /// disturbance; needs the filter, `[dispersion] estimator = true` or the scenario's
    /// `[estimator]`). The exported policy declares it. Absent (the default, not written to a
    /// saved config): `standard`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub satellite_observation: Option<Observation>,
}

impl Default for EnvConfig {
    fn default() -> Self {
        EnvConfig {
            episode_steps: 1000,
            reset: ResetMode::Random,
            observation: ObsMode::Normalised,
            rewards: RewardWeights::default(),
            tether_limit: 2.0,
            satellite_limit: 1.0,
            tether_noise: [0.05, 0.05],
            satellite_noise: [0.05, 0.01],
            early_fraction: 0.0,
            early_window: 10.0,
            action_repeat: 1,
            law: Law::Direct,
            satellite_gain_max: None,
            satellite_initial_gains: None,
            satellite_thrust_max: None,
            satellite_base: None,
            fault_detection: false,
            satellite_observation: None,
        }
    }
}
