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

use controller::core::normalise::{
    SATELLITE_ACT_DIM, SATELLITE_OBS_DIM, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use controller::core::policy::TetherMlp;
use controller::core::{AnyPolicy, LearnedSatellite, LearnedTether, Mode, Overrides};
use controller::{Controller, ControllerConfig, Reference, ReferenceParams};
use msgs::policy::Law;
use msgs::{Command, State};
use plant_sim::closed_loop::period::{ClosedLoop, Pilot};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::plant::simulation::Simulation;
use serde::{Deserialize, Serialize};

use crate::dispersion::Dispersion;

pub use crate::error::EnvError;
use crate::rng::Rng;

mod obs;
mod reward;

pub use obs::{satellite_obs, tether_obs, Normalisation};
pub use reward::{
    length_error, position_error, satellite_reward, satellite_reward_tracking, tether_reward,
    thrust_charge, worst_reward, RewardWeights, DEFAULT_THRUST_FREE,
};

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

    /// Length of the level's observation.
    pub fn obs_dim(self) -> usize {
        match self {
            LevelKind::Tether => TETHER_OBS_DIM,
            LevelKind::Satellite => SATELLITE_OBS_DIM,
            LevelKind::Central => TETHER_OBS_DIM + SATELLITE_OBS_DIM,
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
/// { scheduled_gain = { soft = { kp, kd }, stiff = { kp, kd }, from, to } }`, the key of a
/// campaign arm's and a scenario's `scheduled_gain`): the control core flies it under the
/// agent's term (`Controller::set_satellite_base`), so the agent learns a residual on it. Its
/// policy flies on the same base (a campaign arm's or a scenario's `satellite_base`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SatelliteBase {
    pub scheduled_gain: plant_sim::closed_loop::control::ScheduledGain,
}

impl SatelliteBase {
    /// The control core's law of the base.
    pub fn law(&self) -> controller::core::law::ExtraLaw {
        self.scheduled_gain.law()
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
    /// The satellite law the satellite agent's term flies on top of ([`SatelliteBase`]).
    /// Absent (the default, not written to a saved config): PD alone under the term.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub satellite_base: Option<SatelliteBase>,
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
            satellite_base: None,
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
    /// term flies in its level's place ([`Controller::step_with`]), inside the controller's
    /// envelope and under its safety monitor.
    controller: Controller,
    /// The scenario the current episode flies (a dispersion's draw, or the base one).
    episode: Scenario,
    /// The plant of the episode's scenario and what the controller's sensors report of it
    /// (the episode's `[sensors]`), flown one period at a time like every other run of it.
    closed: ClosedLoop,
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
        env.closed = self.closed.clone();
        env.episode = self.episode.clone();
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
    ) -> Result<FormationEnv, EnvError> {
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
            m.load_bytes(bytes).map_err(EnvError::TetherPolicy)?;
            controller.activate(AnyPolicy::Tether(m));
        }
        // The base flies under the agent's term in the core's one composition.
        controller.set_satellite_base(config.satellite_base.map(|b| b.law()));
        Ok(FormationEnv {
            norm: Normalisation::for_config(&scenario, &config),
            controller,
            closed: ClosedLoop::of(&scenario),
            episode: scenario.clone(),
            dispersion: None,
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
        self.kind().obs_dim()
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
        let sim = self.closed.sim();
        let k = sim.step_index();
        State::new(k, self.scenario.time_of(k), *sim.y())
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
        self.closed.sensors_mut(0).observe(&s)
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
        (self.closed.sim().step_index(), self.end)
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
    pub fn try_reset(&mut self, rng: &mut Rng) -> Result<Vec<f32>, EnvError> {
        let sample = match &self.dispersion {
            Some(d) => Some(d.episode(rng).map_err(|source| EnvError::Dispersion {
                spec: d.spec.path.clone(),
                source,
            })?),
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
        let monitor = *self.controller.monitor().config();
        self.controller.set_monitor(monitor);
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
        self.closed.sim_mut().restart_at(k, y);
        self.closed.resume(0);
        let seen = self.seen();
        Ok(self.observe(&seen, &rf))
    }

    /// Flies `scenario` (a dispersion sample) from step `k` in state `y`: its plant, sensors,
    /// actuator limits and navigation filter (started afresh by the first state).
    fn start(&mut self, scenario: Scenario, k: u64, y: [f64; msgs::STATE_DIM]) {
        self.controller.set_estimator(scenario.estimator);
        self.controller.set_fault_detector(scenario.fault_detection);
        self.closed = ClosedLoop::of(&scenario);
        self.closed.sim_mut().restart_at(k, y);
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
            let truncated = !failed && self.closed.sim().step_index() >= self.end;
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
        // Eq. (12) as it flies: the control core composes the controller's command (nu_b, u_b,
        // plus the frozen tether policy's nu_l at the satellite level) with the trained
        // agent's term in its level's place, made by the core's law from this period's state
        // (the filter's estimate of it when the scenario flies the filter), inside the same
        // envelope and under the same safety monitor: a trip flies PD alone from this step
        // on, as it does in flight. The envelope applies to normalised observations only (the
        // raw-observation ablation has no trained bounds to leave).
        let normalised = self.config.observation == ObsMode::Normalised;
        let law = self.config.law;
        let overrides = Overrides {
            tether: g_tether.map(|g| LearnedTether {
                law,
                outputs: *g,
                obs_bounds: normalised.then_some(&self.norm.tether_obs),
            }),
            satellite: g_sat.map(|g| LearnedSatellite {
                law,
                outputs: *g,
                obs_bounds: normalised.then_some(&self.norm.satellite_obs),
            }),
        };
        // The plant applies the command within its [actuators] limits, and its [faults]; the
        // episode ends before the scenario's last state, so every period advances the plant.
        let mut agent = Agent {
            controller: &mut self.controller,
            overrides,
        };
        self.closed.period(&mut agent, &mut [None]);
        let cmd = *self.closed.applied(0);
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

/// The environment's part of a period: the command from the control core, with the trained
/// agent's term in its level's place; nothing is recorded (the reward takes the state the
/// period ends in).
struct Agent<'a> {
    controller: &'a mut Controller,
    overrides: Overrides<'a>,
}

impl Pilot for Agent<'_> {
    type Error = std::convert::Infallible;

    fn command(
        &mut self,
        _: usize,
        _: &State,
        measured: &mut State,
        out: &mut Command,
    ) -> Result<bool, Self::Error> {
        *out = Command::ZERO;
        if self
            .controller
            .step_with(measured, &self.overrides, out)
            .is_err()
        {
            // A non-finite state: the plant diverged; the period's reward ends the episode.
            out.nu = [f64::NAN; 3];
            out.u = [f64::NAN; 6];
        }
        Ok(true)
    }

    fn record(
        &mut self,
        _: usize,
        _: &Simulation,
        _: &State,
        _: &State,
        _: &Command,
        _: bool,
    ) -> Result<(), Self::Error> {
        Ok(())
    }
}

#[cfg(test)]
mod tests;
