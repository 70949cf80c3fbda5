//! The training environments, built from the plant (`plant_sim`) and the control core
//! (`controller::core`): the same reference, PD law, normalisation (Eq. 13), de-normalisation
//! (Eq. 14) and composition (Eq. 12) that fly.
//!
//! - [`Level::Tether`]: action nu_l (3), observation s_l (18), reward Eq. (15), termination
//!   Eq. (20), reset Eq. (22). The satellites fly the PD law alone.
//! - [`Level::Satellite`]: action u_l (6), observation s_sat (36), reward Eqs. (16)-(19),
//!   termination Eq. (21), reset Eq. (23); the reels run nu_b + the frozen tether policy.
//! - [`Level::Central`]: the ablation "centralised training": one agent for both levels,
//!   observation s_l ++ s_sat (54), action nu_l ++ u_l (9), reward R_l + R_sat, either
//!   termination.
//!
//! Every level integrates the full plant (Eq. 1, 2, 6 with both disturbances) with RK4 + ZOH,
//! as `plant-sim simulate` flies a scenario: the controller sees the state through the
//! scenario's `[sensors]` (and its navigation filter), the plant applies the command through
//! its `[actuators]` limits, the rewards and terminations take the true state. With a
//! dispersion ([`crate::dispersion`]) each episode flies a sample of the spec instead of the
//! base scenario.
use std::sync::Arc;

use controller::core::envelope::{Envelope, EnvelopeConfig};
use controller::core::law;
use controller::core::normalise::{
    self, ActionBounds, ObsMargins, SatelliteObsBounds, TetherObsBounds, SATELLITE_ACT_DIM,
    SATELLITE_OBS_DIM, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use controller::core::policy::TetherMlp;
use controller::core::{AnyPolicy, Mode};
use controller::{Controller, ControllerConfig, Reference, ReferenceParams};
use msgs::policy::{Law, Role};
use msgs::{Command, State, TETHER_ENDS};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::sensors::Sensors;
use plant_sim::plant::simulation::Simulation;
use serde::{Deserialize, Serialize};

use crate::dispersion::Dispersion;
use crate::rng::Rng;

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
}

/// The level with what it needs.
#[derive(Debug, Clone)]
pub enum Level {
    Tether,
    /// The frozen tether policy (its flight `.policy` bytes) that drives the reels beside
    /// nu_b, inside the real [`Controller`].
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

/// Table 2's reward weights [a1, a2, a3, a4, b1, b2, b3], and the weight and free share of
/// the peak-thrust charge (not in the paper; off by default, see [`thrust_charge`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
    pub b1: f64,
    pub b2: f64,
    pub b3: f64,
    /// Weight c of the charge on each total thrust component above `thrust_free` of the
    /// thrust limit (satellite and central levels). 0 (the default, not written to a saved
    /// config) leaves the paper's reward.
    #[serde(skip_serializing_if = "is_zero")]
    pub thrust_charge: f64,
    /// The share f of the thrust limit (1 m/s^2) a component may reach before it is charged.
    #[serde(skip_serializing_if = "is_default_free")]
    pub thrust_free: f64,
    /// Time from the episode's start [s] before the satellite tracking terms (a3, a4) count:
    /// a campaign ranks the position and velocity errors from the settle time on, and the
    /// ISV over the whole run, so with this at the scenario's `settle_time` the closing of
    /// the initial offset is charged its thrust (energy, peak) and not its error. 0 (the
    /// default, not written to a saved config): every period, the paper's reward.
    #[serde(skip_serializing_if = "is_zero")]
    pub tracking_after: f64,
}

/// The default `thrust_free`: three quarters of the thrust limit.
pub const DEFAULT_THRUST_FREE: f64 = 0.75;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_default_free(v: &f64) -> bool {
    *v == DEFAULT_THRUST_FREE
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights {
            a1: 1.0,
            a2: 2.5,
            a3: 1.0,
            a4: 7.0,
            b1: 1.0,
            b2: 1.5,
            b3: 100.0,
            thrust_charge: 0.0,
            thrust_free: DEFAULT_THRUST_FREE,
            tracking_after: 0.0,
        }
    }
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
        }
    }
}

/// The outcome of one step.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    pub obs: Vec<f32>,
    /// The paper's reward (Eq. 15 or Eqs. 16-19).
    pub reward: f64,
    /// A termination condition (Eqs. 20-21, error part) or a non-finite state.
    pub terminated: bool,
    /// The episode reached its length or t_f (bootstrapped, not terminal).
    pub truncated: bool,
    /// The total thrust u = u_b + u_l applied during the last control period [m/s^2].
    pub thrust: [f64; 6],
    /// Control periods the step took (`action_repeat`, fewer at an episode end).
    pub periods: u64,
}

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
    match mode {
        ObsMode::Normalised => normalise::tether_observation(s, rf, &n.tether_obs),
        ObsMode::Raw => normalise::tether_observation_raw(s, rf).map(|v| v as f32),
    }
}

/// The satellite observation, normalised or raw.
pub fn satellite_obs(
    n: &Normalisation,
    mode: ObsMode,
    s: &State,
    rf: &Reference,
) -> [f32; SATELLITE_OBS_DIM] {
    match mode {
        ObsMode::Normalised => normalise::satellite_observation(s, rf, &n.satellite_obs),
        ObsMode::Raw => normalise::satellite_observation_raw(s, rf).map(|v| v as f32),
    }
}

fn norm3(v: impl Iterator<Item = f64>) -> f64 {
    v.map(|x| x * x).sum::<f64>().sqrt()
}

/// ||l - l_d|| over the three tethers [m].
pub fn length_error(s: &State, rf: &Reference) -> f64 {
    norm3((0..3).map(|j| s.tether_length(j) - rf.l))
}

/// ||r - r^d|| over the six position components [m].
pub fn position_error(s: &State, rf: &Reference) -> f64 {
    norm3((0..6).map(|k| s.positions()[k] - rf.r[k]))
}

/// Eq. (15): R_l = a1 (1 / (1 + ||H1 e_l||) - 1) + a2 tanh(-||H2 e_l||).
pub fn tether_reward(w: &RewardWeights, s: &State, rf: &Reference) -> f64 {
    let el = length_error(s, rf);
    let ev = norm3((0..3).map(|j| s.reel_speed(j) - rf.ldot));
    w.a1 * (1.0 / (1.0 + el) - 1.0) + w.a2 * (-ev).tanh()
}

/// Eqs. (16)-(19): tracking + energy (total thrust u) + tether term (l / dist - 1).
pub fn satellite_reward(w: &RewardWeights, s: &State, rf: &Reference, u: &[f64; 6]) -> f64 {
    satellite_reward_tracking(w, s, rf, u, true)
}

/// [`satellite_reward`], with the tracking terms (a3, a4) only when `tracking` (see
/// `RewardWeights::tracking_after`).
pub fn satellite_reward_tracking(
    w: &RewardWeights,
    s: &State,
    rf: &Reference,
    u: &[f64; 6],
    tracking: bool,
) -> f64 {
    let ep = position_error(s, rf);
    let ev = norm3((0..6).map(|k| s.velocities()[k] - rf.v[k]));
    let tracking = if tracking {
        w.a3 * (1.0 / (1.0 + ep) - 1.0) + w.a4 * (-ev).tanh()
    } else {
        0.0
    };
    let un = norm3(u.iter().copied());
    let energy = w.b1 * (1.0 / (1.0 + w.b2 * un) - 1.0);
    let mut dis = -3.0;
    for (j, &(a, b)) in TETHER_ENDS.iter().enumerate() {
        let (ra, rb) = (s.position(a), s.position(b));
        let dist = ((ra[0] - rb[0]).powi(2) + (ra[1] - rb[1]).powi(2)).sqrt();
        let x = s.tether_length(j) / dist.max(1e-9) - 1.0;
        dis += 1.0 / (1.0 + w.b3 * x * x);
    }
    tracking + energy + dis + thrust_charge(w, u)
}

/// The peak-thrust charge (not in the paper; `thrust_charge` = 0 turns it off):
/// `-c sum_k min(1, max(0, |u_k| - f u_max) / ((1 - f) u_max))` over the six total thrust
/// components, with u_max the thrust limit ([`law::THRUST_LIMIT`], 1 m/s^2), c
/// `thrust_charge` and f `thrust_free`. Nothing below f u_max, c per component at the limit
/// (bounded by 6 c per period). What it charges is what a campaign ranks and Eqs. (16)-(19)
/// miss: a stiff gain spending the whole thrust authority on the initial offset.
pub fn thrust_charge(w: &RewardWeights, u: &[f64; 6]) -> f64 {
    if w.thrust_charge == 0.0 {
        return 0.0;
    }
    let free = w.thrust_free * law::THRUST_LIMIT;
    let span = (1.0 - w.thrust_free) * law::THRUST_LIMIT;
    let over: f64 = u
        .iter()
        .map(|v| ((v.abs() - free).max(0.0) / span).min(1.0))
        .sum();
    -w.thrust_charge * over
}

/// The worst reward one step can give at `level` (each term is bounded below).
pub fn worst_reward(w: &RewardWeights, level: LevelKind) -> f64 {
    let tether = -(w.a1 + w.a2);
    let sat = -(w.a3 + w.a4 + w.b1 + 3.0 + 6.0 * w.thrust_charge);
    match level {
        LevelKind::Tether => tether,
        LevelKind::Satellite => sat,
        LevelKind::Central => tether + sat,
    }
}

/// One training environment.
#[derive(Debug)]
pub struct FormationEnv {
    pub config: EnvConfig,
    pub level: Level,
    /// The base scenario: the reference, the observation bounds, the controller's PD gains
    /// and time grid. Without a dispersion, also what every episode flies.
    pub scenario: Scenario,
    /// Where each episode's scenario is drawn from, if anywhere.
    pub dispersion: Option<Arc<Dispersion>>,
    pub norm: Normalisation,
    /// The flight control law: PD (Eq. 12 with no learned terms) at the tether and central
    /// levels, PD + the frozen tether policy at the satellite level. The trained agent's
    /// term is added to its command.
    controller: Controller,
    /// The operating envelope of the trained agent's term, as the controller applies it to
    /// every policy in flight (`controller::core::envelope`).
    envelope: Envelope,
    /// The scenario the current episode flies (a dispersion's draw, or the base one).
    episode: Scenario,
    /// The plant of the episode's scenario, stepped by [`Simulation::advance`] like every
    /// other run of it.
    sim: Simulation,
    /// What the controller's sensors report (the episode's `[sensors]`).
    sensors: Sensors,
    rp: ReferenceParams,
    end: u64,
    /// The step the episode started at.
    begin: u64,
}

impl Clone for FormationEnv {
    fn clone(&self) -> Self {
        let mut env = FormationEnv::new(
            self.scenario.clone(),
            self.level.clone(),
            self.config.clone(),
        )
        .expect("the policy loaded once already");
        env.dispersion = self.dispersion.clone();
        env.sim = self.sim.clone();
        env.episode = self.episode.clone();
        env.sensors = self.sensors.clone();
        env.controller.set_estimator(self.episode.estimator);
        env.controller
            .set_fault_detector(self.episode.fault_detection);
        env.end = self.end;
        env.begin = self.begin;
        env
    }
}

impl FormationEnv {
    /// The environment of `level` on `scenario`; fails when the frozen tether policy of the
    /// satellite level is not a flight tether policy the controller loads.
    pub fn new(
        scenario: Scenario,
        level: Level,
        config: EnvConfig,
    ) -> Result<FormationEnv, String> {
        let mut controller = Controller::new(ControllerConfig {
            mode: Mode::Pd,
            gains: scenario.gains,
            reference: scenario.reference_params(),
            estimator: scenario.estimator,
        });
        // The fault detector flies as in flight (`Scenario::controller`).
        controller.set_fault_detector(scenario.fault_detection);
        if let Level::Satellite(bytes) = &level {
            let mut m = TetherMlp::boxed();
            m.load_bytes(bytes)
                .map_err(|e| format!("the frozen tether policy: {e}"))?;
            controller.activate(AnyPolicy::Tether(m));
        }
        Ok(FormationEnv {
            norm: Normalisation::for_config(&scenario, &config),
            controller,
            sim: scenario.simulation(),
            episode: scenario.clone(),
            sensors: Sensors::new(scenario.sensors)
                .with_fault(scenario.faults.as_ref(), scenario.dt),
            dispersion: None,
            envelope: Envelope::new(EnvelopeConfig::default()),
            rp: scenario.reference_params(),
            end: scenario.steps,
            begin: 0,
            config,
            level,
            scenario,
        })
    }

    pub fn kind(&self) -> LevelKind {
        match self.level {
            Level::Tether => LevelKind::Tether,
            Level::Satellite(_) => LevelKind::Satellite,
            Level::Central => LevelKind::Central,
        }
    }

    pub fn obs_dim(&self) -> usize {
        match self.kind() {
            LevelKind::Tether => TETHER_OBS_DIM,
            LevelKind::Satellite => SATELLITE_OBS_DIM,
            LevelKind::Central => TETHER_OBS_DIM + SATELLITE_OBS_DIM,
        }
    }

    pub fn act_dim(&self) -> usize {
        self.kind().act_dim()
    }

    /// Eq. (13) bounds and Eq. (14) ranges of this level's observation and action, in order.
    pub fn bounds(&self) -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
        let n = &self.norm;
        let (t, s) = (&n.tether_obs, &n.satellite_obs);
        let (ta, sa) = (&n.tether_act, &n.satellite_act);
        match self.kind() {
            LevelKind::Tether => (
                t.min.to_vec(),
                t.max.to_vec(),
                ta.min.to_vec(),
                ta.max.to_vec(),
            ),
            LevelKind::Satellite => (
                s.min.to_vec(),
                s.max.to_vec(),
                sa.min.to_vec(),
                sa.max.to_vec(),
            ),
            LevelKind::Central => (
                [&t.min[..], &s.min[..]].concat(),
                [&t.max[..], &s.max[..]].concat(),
                [&ta.min[..], &sa.min[..]].concat(),
                [&ta.max[..], &sa.max[..]].concat(),
            ),
        }
    }

    /// The plant state message at the current step.
    pub fn state(&self) -> State {
        let k = self.sim.step_index();
        State::new(k, self.scenario.time_of(k), *self.sim.y())
    }

    /// Draws each episode's scenario from `dispersion` from the next reset on.
    pub fn with_dispersion(mut self, dispersion: Arc<Dispersion>) -> FormationEnv {
        self.dispersion = Some(dispersion);
        self
    }

    /// The scenario the current episode flies (the base one without a dispersion).
    pub fn episode_scenario(&self) -> &Scenario {
        &self.episode
    }

    /// What the sensors report at the current step (the episode's `[sensors]` noise on the
    /// plant's state; the state itself without noise).
    fn measured(&mut self) -> State {
        let s = self.state();
        self.sensors.observe(&s)
    }

    /// The state the control law and the agent see at the current step: the navigation
    /// filter's estimate of the measurement when the scenario flies it (`[estimator]`), else
    /// the measurement.
    fn seen(&mut self) -> State {
        let s = self.measured();
        self.controller.estimate_state(&s).unwrap_or(s)
    }

    /// Current step index and the step at which the episode ends.
    pub fn steps(&self) -> (u64, u64) {
        (self.sim.step_index(), self.end)
    }

    fn observe(&self, s: &State, rf: &Reference) -> Vec<f32> {
        let mode = self.config.observation;
        match self.kind() {
            LevelKind::Tether => tether_obs(&self.norm, mode, s, rf).to_vec(),
            LevelKind::Satellite => satellite_obs(&self.norm, mode, s, rf).to_vec(),
            LevelKind::Central => {
                let mut o = tether_obs(&self.norm, mode, s, rf).to_vec();
                o.extend_from_slice(&satellite_obs(&self.norm, mode, s, rf));
                o
            }
        }
    }

    /// Eqs. (22)-(23): a point of the reference (random instant, or t = 0 for the ablation)
    /// plus uniform noise on the trained level's states. With a dispersion the episode first
    /// draws its sample (its index from `rng`), flies its plant, sensors, actuators and
    /// filter, and starts with the sample's initial deviation from the reference in place of
    /// the reset noise. Panics on a sample the scenario checks refuse; [`Self::try_reset`]
    /// returns it.
    pub fn reset(&mut self, rng: &mut Rng) -> Vec<f32> {
        self.try_reset(rng).unwrap_or_else(|e| panic!("{e}"))
    }

    /// [`Self::reset`], with a refused dispersion sample as an error.
    pub fn try_reset(&mut self, rng: &mut Rng) -> Result<Vec<f32>, String> {
        let sample = match &self.dispersion {
            Some(d) => Some(
                d.episode(rng)
                    .map_err(|e| format!("--dispersion {}: {e}", d.spec.path.display()))?,
            ),
            None => None,
        };
        let steps = self.scenario.steps;
        let k = match self.config.reset {
            ResetMode::Random => {
                // The extra draw only when asked, so the default stream is unchanged.
                let early =
                    self.config.early_fraction > 0.0 && rng.uniform() < self.config.early_fraction;
                let window = if early {
                    let w = (self.config.early_window / self.scenario.dt).round() as u64;
                    w.clamp(1, steps)
                } else {
                    steps
                };
                rng.below(window as usize) as u64
            }
            ResetMode::Fixed => 0,
        };
        self.end = (k + self.config.episode_steps).min(steps);
        self.begin = k;
        let t = self.scenario.time_of(k);
        let rf = Reference::at(t, &self.rp);
        let mut y = rf.as_state();
        // A new episode: the safety monitor starts afresh, as after a policy activation.
        if let (Some(m), _) = self.controller.deactivate() {
            self.controller.activate(AnyPolicy::Tether(m));
        }
        if let Some(sample) = sample {
            // The sample's deviation from the reference at t = 0, placed at this start.
            let at0 = Reference::at(0.0, &self.rp).as_state();
            for (i, v) in y.iter_mut().enumerate() {
                *v += sample.initial[i] - at0[i];
            }
            self.start(sample, k, y);
            let seen = self.seen();
            return Ok(self.observe(&seen, &rf));
        }
        // And the navigation filter, started by the episode's first state.
        self.controller.set_estimator(self.scenario.estimator);
        self.controller
            .set_fault_detector(self.scenario.fault_detection);
        let kind = self.kind();
        if kind != LevelKind::Satellite {
            let [dl, dv] = self.config.tether_noise;
            for j in 0..3 {
                y[12 + j] += rng.range(-dl, dl);
                y[15 + j] += rng.range(-dv, dv);
            }
        }
        if kind != LevelKind::Tether {
            let [dr, dv] = self.config.satellite_noise;
            for k in 0..6 {
                y[k] += rng.range(-dr, dr);
                y[6 + k] += rng.range(-dv, dv);
            }
        }
        self.sim.restart_at(k, y);
        let seen = self.seen();
        Ok(self.observe(&seen, &rf))
    }

    /// Flies `scenario` (a dispersion sample) from step `k` in state `y`: its plant, sensors,
    /// actuator limits and navigation filter (started afresh by the first state).
    fn start(&mut self, scenario: Scenario, k: u64, y: [f64; msgs::STATE_DIM]) {
        self.controller.set_estimator(scenario.estimator);
        self.controller.set_fault_detector(scenario.fault_detection);
        self.sensors =
            Sensors::new(scenario.sensors).with_fault(scenario.faults.as_ref(), scenario.dt);
        self.sim = scenario.simulation();
        self.sim.restart_at(k, y);
        self.episode = scenario;
    }

    /// Starts a deterministic run of the whole of `scenario` (an evaluation sample) from
    /// t = 0 in its own initial state; the episode lasts `config.episode_steps`.
    pub fn start_scenario(&mut self, scenario: Scenario) -> Vec<f32> {
        if let (Some(m), _) = self.controller.deactivate() {
            self.controller.activate(AnyPolicy::Tether(m));
        }
        self.end = self.config.episode_steps.min(self.scenario.steps);
        self.begin = 0;
        let y = scenario.initial;
        self.start(scenario, 0, y);
        let seen = self.seen();
        let rf = Reference::at(seen.t, &self.rp);
        self.observe(&seen, &rf)
    }

    /// Applies the normalised action `a` (in [0, 1]) for `action_repeat` control periods
    /// (fewer when the episode ends first): the control law runs every period, the trained
    /// agent's outputs are held (under the gains law the gains are held and the feedback they
    /// give runs every period). The reward is the sum of the periods' rewards.
    pub fn step(&mut self, a: &[f32]) -> Step {
        assert_eq!(a.len(), self.act_dim(), "action length");
        let (g_tether, g_sat): (Option<[f64; 3]>, Option<[f64; 6]>) = match &self.level {
            Level::Tether => (
                Some(self.norm.tether_act.denormalise(&[a[0], a[1], a[2]])),
                None,
            ),
            Level::Satellite(_) => (
                None,
                Some(
                    self.norm
                        .satellite_act
                        .denormalise(&[a[0], a[1], a[2], a[3], a[4], a[5]]),
                ),
            ),
            Level::Central => (
                Some(self.norm.tether_act.denormalise(&[a[0], a[1], a[2]])),
                Some(
                    self.norm
                        .satellite_act
                        .denormalise(&[a[3], a[4], a[5], a[6], a[7], a[8]]),
                ),
            ),
        };
        let (mut reward, mut periods) = (0.0, 0u64);
        loop {
            let (r, failed, u) = self.control_period(g_tether.as_ref(), g_sat.as_ref());
            reward += r;
            periods += 1;
            let truncated = !failed && self.sim.step_index() >= self.end;
            if failed || truncated || periods >= self.config.action_repeat.max(1) {
                let s = self.seen();
                let obs = if s.is_finite() {
                    let rf = Reference::at(s.t, &self.rp);
                    self.observe(&s, &rf)
                } else {
                    vec![0.0; self.obs_dim()]
                };
                return Step {
                    obs,
                    reward,
                    terminated: failed,
                    truncated,
                    thrust: u,
                    periods,
                };
            }
        }
    }

    /// One control period with the trained agent's de-normalised outputs (reward, failed,
    /// total u).
    fn control_period(
        &mut self,
        g_tether: Option<&[f64; 3]>,
        g_sat: Option<&[f64; 6]>,
    ) -> (f64, bool, [f64; 6]) {
        let measured = self.measured();
        // Eq. (12) as it flies: the controller's command (nu_b, u_b, plus the frozen tether
        // policy's nu_l at the satellite level), then the trained agent's term on top, made by
        // the core's law from this period's state (the filter's estimate of it when the
        // scenario flies the filter), inside the same envelope.
        let mut cmd = Command::ZERO;
        if self.controller.step(&measured, &mut cmd).is_ok() {
            let s = match cmd.estimated() {
                Some(y) => State::new(measured.step, measured.t, *y),
                None => measured,
            };
            let rf = *self.controller.last_reference();
            let law = self.config.law;
            // The envelope applies to normalised observations only (the raw-observation
            // ablation has no trained bounds to leave).
            let normalised = self.config.observation == ObsMode::Normalised;
            let k = s.step;
            let g_tether = g_tether.filter(|_| {
                !normalised || {
                    let obs = normalise::tether_observation(&s, &rf, &self.norm.tether_obs);
                    self.envelope.admits(k, Role::Tether, &obs, &s, &rf)
                }
            });
            let g_sat = g_sat.filter(|_| {
                !normalised || {
                    let obs = normalise::satellite_observation(&s, &rf, &self.norm.satellite_obs);
                    self.envelope.admits(k, Role::Satellite, &obs, &s, &rf)
                }
            });
            if let Some(g) = g_tether {
                for (j, l) in law::tether_term(law, g, &s, &rf).iter().enumerate() {
                    cmd.nu[j] += l;
                }
            }
            if let Some(g) = g_sat {
                let mut u_l = law::satellite_term(law, g, &s, &rf);
                law::within_thrust_limit(&cmd.u, &mut u_l);
                for (u, l) in cmd.u.iter_mut().zip(u_l) {
                    *u += l;
                }
            }
            self.controller.command_sent(&cmd);
        } else {
            // A non-finite state: the plant diverged; the step below ends the episode.
            cmd.nu = [f64::NAN; 3];
            cmd.u = [f64::NAN; 6];
        }
        // The plant applies the command within its [actuators] limits, and its [faults].
        self.sim.actuate(&mut cmd);
        self.sim.advance(&cmd);
        let s = self.state();
        let rf = Reference::at(s.t, &self.rp);
        let w = &self.config.rewards;
        let tracking = w.tracking_after == 0.0
            || (s.step - self.begin) as f64 * self.scenario.dt >= w.tracking_after - 1e-9;
        let (reward, failed) = if !s.is_finite() {
            (worst_reward(w, self.kind()), true)
        } else {
            let tether_failed = length_error(&s, &rf) > self.config.tether_limit;
            let sat_failed = position_error(&s, &rf) > self.config.satellite_limit;
            match self.kind() {
                LevelKind::Tether => (tether_reward(w, &s, &rf), tether_failed),
                LevelKind::Satellite => (
                    satellite_reward_tracking(w, &s, &rf, &cmd.u, tracking),
                    sat_failed,
                ),
                LevelKind::Central => (
                    tether_reward(w, &s, &rf)
                        + satellite_reward_tracking(w, &s, &rf, &cmd.u, tracking),
                    tether_failed || sat_failed,
                ),
            }
        };
        (reward, failed, cmd.u)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tether_env(cfg: EnvConfig) -> FormationEnv {
        FormationEnv::new(Scenario::default(), Level::Tether, cfg).unwrap()
    }

    /// Runs `steps` steps from the reference at t = 10 s holding the normalised action `a`;
    /// returns the largest |l - l_d| seen over the last half.
    fn hold(env: &mut FormationEnv, a: &[f32], steps: usize) -> f64 {
        let mut rng = Rng::seeded(0);
        env.config.reset = ResetMode::Fixed;
        env.config.tether_noise = [0.0; 2];
        env.config.satellite_noise = [0.0; 2];
        env.config.episode_steps = steps as u64;
        env.reset(&mut rng);
        let mut worst: f64 = 0.0;
        for k in 0..steps {
            let st = env.step(a);
            assert!(!st.terminated);
            if k >= steps / 2 {
                let s = env.state();
                let rf = Reference::at(s.t, &env.scenario.reference_params());
                for j in 0..3 {
                    worst = worst.max((s.tether_length(j) - rf.l).abs());
                }
            }
        }
        worst
    }

    /// The composition nu = nu_b + nu_l acts on the real reels: PD alone lags the ramp by
    /// about a ke / (Dr kp1) = 0.786 m, and the feed-forward a ke / Dr = 5.5 V that the tether
    /// agent has to learn removes the lag (what remains is the reel disturbance).
    #[test]
    fn the_tether_action_is_added_to_the_pd_voltage_and_the_feed_forward_removes_the_lag() {
        let mut env = tether_env(EnvConfig::default());
        let pd_only = hold(&mut env, &[0.5; 3], 1000);
        assert!((pd_only - 0.786).abs() < 0.15, "PD lag {pd_only}");
        let ff = (0.5 + 5.5 / 16.0) as f32;
        let with_ff = hold(&mut env, &[ff; 3], 1000);
        assert!(
            with_ff < 0.1,
            "with the feed-forward the error is {with_ff} m"
        );
    }

    /// Under the gains law the held action is a set of gains whose feedback runs every
    /// period: the same feed-forward with kp = 100 V/m, kd = 5 V s/m on top holds the tether
    /// lengths several times closer than the feed-forward alone, even with a 20-period hold.
    #[test]
    fn the_gains_law_closes_a_feedback_loop_every_period_under_a_held_action() {
        let cfg = EnvConfig {
            law: Law::Gains,
            action_repeat: 20,
            ..EnvConfig::default()
        };
        let mut env = tether_env(cfg);
        let ff = (0.5 + 5.5 / 16.0) as f32;
        let ff_only = hold(&mut env, &[ff, 0.0, 0.0], 50);
        let stiff = hold(&mut env, &[ff, 1.0, 0.5], 50);
        assert!(
            stiff < ff_only / 4.0 && stiff < 0.01,
            "feed-forward alone {ff_only} m, with the gains {stiff} m"
        );
    }

    #[test]
    fn rewards_are_zero_on_the_reference_and_bounded_by_the_worst_value() {
        let w = RewardWeights::default();
        let rp = ReferenceParams::default();
        let rf = Reference::at(30.0, &rp);
        let mut s = State::new(3000, 30.0, rf.as_state());
        assert!(tether_reward(&w, &s, &rf).abs() < 1e-12);
        // On the reference every tether is exactly at l = dist: the tether term is 0 as well.
        assert!(satellite_reward(&w, &s, &rf, &[0.0; 6]).abs() < 1e-9);
        s.y[12] += 1e3;
        s.y[15] += 1e3;
        s.y[0] += 1e3;
        s.y[6] += 1e3;
        let rt = tether_reward(&w, &s, &rf);
        let rs = satellite_reward(&w, &s, &rf, &[1e3; 6]);
        assert!(
            rt < -3.4 && rt >= worst_reward(&w, LevelKind::Tether),
            "{rt}"
        );
        assert!(
            rs < -8.5 && rs >= worst_reward(&w, LevelKind::Satellite),
            "{rs}"
        );
        // Eq. (18) uses the total thrust: more thrust, lower reward.
        let rf2 = Reference::at(30.0, &rp);
        let s2 = State::new(3000, 30.0, rf2.as_state());
        assert!(
            satellite_reward(&w, &s2, &rf2, &[0.1; 6]) < satellite_reward(&w, &s2, &rf2, &[0.0; 6])
        );
    }

    /// The peak-thrust charge: nothing at or below `thrust_free` of the limit, linear above
    /// it, `thrust_charge` per component at the limit and no more beyond it, within the worst
    /// reward; off (0) it leaves the paper's reward bit for bit.
    #[test]
    fn the_thrust_charge_charges_only_thrust_above_the_free_share() {
        let rp = ReferenceParams::default();
        let rf = Reference::at(30.0, &rp);
        let s = State::new(3000, 30.0, rf.as_state());
        let off = RewardWeights::default();
        let on = RewardWeights {
            thrust_charge: 2.0,
            thrust_free: 0.5,
            ..off
        };
        for u in [[0.0; 6], [0.3; 6], [0.9, -0.2, 1.0, 0.0, -1.5, 0.6]] {
            assert_eq!(thrust_charge(&off, &u), 0.0);
        }
        assert_eq!(thrust_charge(&on, &[0.5, -0.5, 0.2, 0.0, -0.1, 0.4]), 0.0);
        // 0.75 is half-way from 0.5 to the limit; -1.0 at the limit; 1.5 beyond it counts as 1.
        let c = thrust_charge(&on, &[0.75, 0.0, -1.0, 0.0, 1.5, 0.0]);
        assert!((c - -2.0 * (0.5 + 1.0 + 1.0)).abs() < 1e-12, "{c}");
        let u = [0.9, -0.8, 0.2, 0.0, 0.7, 1.0];
        let plain = satellite_reward(&off, &s, &rf, &u);
        let charged = satellite_reward(&on, &s, &rf, &u);
        assert!((charged - plain - thrust_charge(&on, &u)).abs() < 1e-12);
        assert!(charged < plain);
        let worst = satellite_reward(&on, &s, &rf, &[1e3; 6]);
        assert!(worst >= worst_reward(&on, LevelKind::Satellite), "{worst}");
        assert!(worst_reward(&on, LevelKind::Satellite) < worst_reward(&off, LevelKind::Satellite));
    }

    /// `tracking_after`: the satellite tracking terms count from that long after the
    /// episode's start on; before it the reward is the rest of Eqs. (16)-(19) alone (the same
    /// flight, so from then on the rewards are equal step for step).
    #[test]
    fn tracking_after_charges_the_tracking_terms_only_from_then_on() {
        let run = |after: f64| {
            let mut cfg = EnvConfig {
                reset: ResetMode::Fixed,
                episode_steps: 300,
                ..EnvConfig::default()
            };
            cfg.rewards.tracking_after = after;
            let mut env = FormationEnv::new(Scenario::default(), Level::Central, cfg).unwrap();
            env.reset(&mut Rng::seeded(3));
            (0..300)
                .map(|_| env.step(&[0.5; 9]).reward)
                .collect::<Vec<_>>()
        };
        let (always, late) = (run(0.0), run(1.0));
        // Periods 1..=99 end before 1 s: charged less (the reset noise is a tracking error).
        for k in 0..99 {
            assert!(
                late[k] > always[k] + 1e-6,
                "period {k}: {} {}",
                late[k],
                always[k]
            );
        }
        for k in 99..300 {
            assert_eq!(late[k], always[k], "period {k}");
        }
    }

    /// `satellite_gain_max` sets the gains law's satellite bounds (what the policy declares);
    /// without it they are the law's defaults, and the direct law ignores it.
    #[test]
    fn the_satellite_gain_bounds_come_from_the_config() {
        let sc = Scenario::default();
        let mut c = EnvConfig {
            law: Law::Gains,
            ..EnvConfig::default()
        };
        assert_eq!(
            Normalisation::for_config(&sc, &c).satellite_act,
            law::SATELLITE_GAIN_BOUNDS
        );
        c.satellite_gain_max = Some(SatelliteGains { kp: 30.0, kd: 40.0 });
        let b = Normalisation::for_config(&sc, &c).satellite_act;
        assert_eq!(b.min, [0.0; 6]);
        assert_eq!(b.max, [30.0, 40.0, 30.0, 40.0, 30.0, 40.0]);
        // The middle of the range is half of each bound.
        assert_eq!(
            b.denormalise(&[0.5; 6]),
            [15.0, 20.0, 15.0, 20.0, 15.0, 20.0]
        );
    }

    #[test]
    fn an_error_beyond_the_limit_terminates_and_t_f_truncates() {
        let mut env = tether_env(EnvConfig {
            tether_limit: 0.05,
            ..EnvConfig::default()
        });
        let mut rng = Rng::seeded(1);
        env.reset(&mut rng);
        // Full reel-in voltage: the tethers fall behind the ramp fast.
        let mut ended = None;
        for k in 0..500 {
            let st = env.step(&[0.0; 3]);
            if st.terminated || st.truncated {
                ended = Some((k, st.terminated));
                break;
            }
        }
        assert!(matches!(ended, Some((_, true))), "{ended:?}");
        let mut env = tether_env(EnvConfig::default());
        env.reset(&mut rng);
        let (k, end) = env.steps();
        assert!(end - k <= 1000 && end <= env.scenario.steps);
        let mut last = None;
        for _ in 0..(end - k) {
            last = Some(env.step(&[0.5 + 5.5 / 16.0; 3]));
        }
        let last = last.unwrap();
        assert!(last.truncated && !last.terminated);
    }

    #[test]
    fn resets_are_random_points_of_the_reference_with_bounded_noise_or_t_0_for_the_ablation() {
        let mut env = tether_env(EnvConfig::default());
        let mut rng = Rng::seeded(2);
        let mut starts = Vec::new();
        for _ in 0..20 {
            let obs = env.reset(&mut rng);
            assert_eq!(obs.len(), 18);
            let s = env.state();
            let rf = Reference::at(s.t, &env.scenario.reference_params());
            for j in 0..3 {
                assert!((s.tether_length(j) - rf.l).abs() <= 0.05);
                assert!((s.reel_speed(j) - rf.ldot).abs() <= 0.05);
            }
            // The satellites start on the reference in the tether environment.
            assert_eq!(&s.y[0..12], &rf.as_state()[0..12]);
            starts.push(s.t);
        }
        starts.sort_by(f64::total_cmp);
        assert!(starts[19] - starts[0] > 20.0, "{starts:?}");
        env.config.reset = ResetMode::Fixed;
        env.reset(&mut rng);
        assert_eq!(env.state().t, 0.0);
    }

    /// `early_fraction` sends that share of the random starts into the early window.
    #[test]
    fn the_early_share_of_resets_starts_in_the_early_window() {
        let mut env = tether_env(EnvConfig {
            early_fraction: 1.0,
            early_window: 10.0,
            ..EnvConfig::default()
        });
        let mut rng = Rng::seeded(5);
        for _ in 0..50 {
            env.reset(&mut rng);
            assert!(env.state().t < 10.0, "{}", env.state().t);
        }
        env.config.early_fraction = 0.5;
        let early = (0..400)
            .filter(|_| {
                env.reset(&mut rng);
                env.state().t < 10.0
            })
            .count();
        // 50 % drawn early plus 10 % of the uniform half: about 55 %.
        assert!((180..260).contains(&early), "{early} of 400 early");
    }

    /// With an action repeat of n, one step holds the learned term for n control periods
    /// (the PD law still runs every period) and returns the sum of their rewards.
    #[test]
    fn an_action_repeat_holds_the_learned_term_and_sums_the_rewards() {
        let cfg = EnvConfig {
            reset: ResetMode::Fixed,
            tether_noise: [0.0; 2],
            ..EnvConfig::default()
        };
        let mut one = tether_env(cfg.clone());
        let mut ten = tether_env(EnvConfig {
            action_repeat: 10,
            ..cfg
        });
        let mut rng = Rng::seeded(6);
        one.reset(&mut rng);
        ten.reset(&mut rng);
        let a = [0.7f32, 0.6, 0.8];
        let mut sum = 0.0;
        for _ in 0..10 {
            sum += one.step(&a).reward;
        }
        let st = ten.step(&a);
        assert_eq!(st.periods, 10);
        assert_eq!(ten.steps().0, 10);
        assert!((st.reward - sum).abs() < 1e-9, "{} vs {sum}", st.reward);
        assert_eq!(ten.state().y, one.state().y);
        // The episode end cuts the last hold short.
        ten.config.episode_steps = 15;
        ten.reset(&mut rng);
        assert_eq!(ten.step(&a).periods, 10);
        let last = ten.step(&a);
        assert!(last.truncated && last.periods == 5, "{last:?}");
    }

    #[test]
    fn observations_are_the_control_cores_normalised_ones_or_raw_for_the_ablation() {
        let mut env = tether_env(EnvConfig::default());
        let mut rng = Rng::seeded(3);
        let obs = env.reset(&mut rng);
        let s = env.state();
        let rf = Reference::at(s.t, &env.scenario.reference_params());
        assert_eq!(
            obs,
            normalise::tether_observation(&s, &rf, &env.norm.tether_obs).to_vec()
        );
        env.config.observation = ObsMode::Raw;
        let obs = env.reset(&mut rng);
        let s = env.state();
        let rf = Reference::at(s.t, &env.scenario.reference_params());
        assert_eq!(obs[0] as f64, rf.l as f32 as f64);
    }
}
