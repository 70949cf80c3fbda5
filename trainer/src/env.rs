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

use controller::core::faults::FaultDetectorConfig;
use controller::core::policy::TetherMlp;
use controller::core::{AnyPolicy, LearnedSatellite, LearnedTether, Mode, Overrides};
use controller::{Controller, ControllerConfig, Reference, ReferenceParams};
use msgs::policy::Observation;
use msgs::{Command, State};
use plant_sim::closed_loop::period::{ClosedLoop, Pilot};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::plant::simulation::Simulation;

use crate::dispersion::Dispersion;
use crate::rng::Rng;

mod obs;
mod reward;
mod settings;

pub use crate::error::EnvError;
pub use obs::{satellite_obs, tether_obs, Normalisation};
pub use reward::{
    length_error, position_error, satellite_reward, satellite_reward_tracking, slack_charge,
    tether_reward, thrust_charge, worst_reward, RewardWeights, DEFAULT_THRUST_FREE,
};
pub use settings::{
    EnvConfig, FeedForwardBase, Level, LevelKind, ObsMode, ResetMode, SatelliteBase, SatelliteGains,
};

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
            .set_fault_detector(env.detector(&self.episode));
        env.end = self.end;
        env.begin = self.begin;
        env
    }
}

/// The fault detector an environment of `config` flies on `scenario`: the scenario's when
/// `config.fault_detection` asks for it, else none ([`EnvConfig::fault_detection`]).
fn detector(config: &EnvConfig, scenario: &Scenario) -> Option<FaultDetectorConfig> {
    scenario.fault_detection.filter(|_| config.fault_detection)
}

/// The tension floor of the slack charge ([`RewardWeights::tension_floor`]): the configured
/// one, else the scenario's `[pass] min_peak_tension`.
fn tension_floor(config: &EnvConfig, scenario: &Scenario) -> Option<f64> {
    config
        .rewards
        .tension_floor
        .or(scenario.pass.min_peak_tension)
}

impl FormationEnv {
    /// The fault detector this environment flies on `scenario` ([`detector`]).
    fn detector(&self, scenario: &Scenario) -> Option<FaultDetectorConfig> {
        detector(&self.config, scenario)
    }

    /// The environment of `level` on `scenario`; fails when the frozen tether policy of the
    /// satellite level is not a flight tether policy the controller loads.
    pub fn new(
        scenario: Scenario,
        level: Level,
        config: EnvConfig,
    ) -> Result<FormationEnv, EnvError> {
        if config.rewards.slack_charge > 0.0 && tension_floor(&config, &scenario).is_none() {
            return Err(EnvError::NoTensionFloor {
                slack_charge: config.rewards.slack_charge,
            });
        }
        let mut controller = Controller::new(ControllerConfig {
            mode: Mode::Pd,
            gains: scenario.gains,
            reference: scenario.reference_params(),
            estimator: scenario.estimator,
        });
        // The fault detector flies as in flight (`Scenario::controller`) only when the
        // environment asks for it (`EnvConfig::fault_detection`).
        controller.set_fault_detector(detector(&config, &scenario));
        if let Level::Satellite(bytes) = &level {
            let mut m = TetherMlp::boxed();
            m.load_bytes(bytes).map_err(EnvError::TetherPolicy)?;
            controller.activate(AnyPolicy::Tether(m));
        }
        // The base flies under the agent's term in the core's one composition.
        controller.set_satellite_base(config.satellite_base.map(|b| b.law()));
        let ff = config.satellite_base.map(|b| b.feed_forward()).transpose();
        let ff = ff.map_err(EnvError::FeedForwardGain)?.flatten();
        controller.set_disturbance_feed_forward(ff);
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
        self.kind().obs_dim_of(self.norm.satellite_observation)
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
                s.min[..n.satellite_obs_len()].to_vec(),
                s.max[..n.satellite_obs_len()].to_vec(),
                sa.min.to_vec(),
                sa.max.to_vec(),
            ),
            LevelKind::Central => (
                [&t.min[..], &s.min[..n.satellite_obs_len()]].concat(),
                [&t.max[..], &s.max[..n.satellite_obs_len()]].concat(),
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
        let b = self.controller.satellite_disturbance();
        match self.kind() {
            LevelKind::Tether => tether_obs(&self.norm, mode, s, rf).to_vec(),
            LevelKind::Satellite => satellite_obs(&self.norm, mode, s, rf, &b),
            LevelKind::Central => {
                let mut o = tether_obs(&self.norm, mode, s, rf).to_vec();
                o.extend_from_slice(&satellite_obs(&self.norm, mode, s, rf, &b));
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
            .set_fault_detector(self.detector(&self.scenario));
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
        self.controller.set_fault_detector(self.detector(&scenario));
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
                observation: Observation::Standard,
            }),
            satellite: g_sat.map(|g| LearnedSatellite {
                law,
                outputs: *g,
                obs_bounds: normalised.then_some(&self.norm.satellite_obs),
                observation: self.norm.satellite_observation,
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
            // The slack charge takes the true tensions of the episode's plant (its EA),
            // before `slack_until` of the deployment; off (0), no tension is computed.
            let charged = w.slack_until == 0.0 || s.t < w.slack_until - 1e-9;
            let slack = if w.slack_charge == 0.0 || !charged || self.kind() == LevelKind::Satellite
            {
                0.0
            } else {
                let floor = tension_floor(&self.config, &self.scenario)
                    .expect("checked when the environment was built");
                slack_charge(w, floor, &self.closed.sim().tensions())
            };
            match self.kind() {
                LevelKind::Tether => (tether_reward(w, &s, &rf) + slack, tether_failed),
                LevelKind::Satellite => (
                    satellite_reward_tracking(w, &s, &rf, &cmd.u, tracking),
                    sat_failed,
                ),
                LevelKind::Central => (
                    tether_reward(w, &s, &rf)
                        + slack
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
