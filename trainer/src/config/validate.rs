//! A run config's checks ([`RunConfig::validate`]): each refusal names the key, its value and
//! what to give.
use msgs::policy::{Law, Observation};

use super::{memory_limit, RunConfig, MAX_ENVS};
use crate::env::LevelKind;
use crate::error::RunError;
use crate::sac::{LOG_STD_MAX, LOG_STD_MIN};

/// A refusal of key `k` with value `v`: `` `k` = v what ``.
fn bad(k: &str, v: String, what: &str) -> Result<(), RunError> {
    Err(RunError::Config(format!("`{k}` = {v} {what}")))
}

impl RunConfig {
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
                / crate::replay::Replay::transition_bytes(self.obs_dim(), self.level.act_dim());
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

    /// Refuses a config a run cannot start with, by the first key that is wrong, its value and
    /// what to give: the run's own keys, then `sac`, `env`, `dispersion` and the satellite
    /// level's frozen tether policy.
    pub fn validate(&self) -> Result<(), RunError> {
        self.validate_run()?;
        self.validate_sac()?;
        self.validate_env()?;
        self.validate_dispersion()?;
        if self.level == LevelKind::Satellite && self.tether_policy.is_empty() {
            return Err(RunError::Config(
                "the satellite level needs a frozen tether policy: pass --tether-policy FILE \
                 (train one first with `trainer tether`)"
                    .into(),
            ));
        }
        Ok(())
    }

    /// The run's own keys: steps, selection, batch, environments, replay and its memory.
    fn validate_run(&self) -> Result<(), RunError> {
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
        Ok(())
    }

    /// `sac`: learning rates, discount, Polyak step, widths and the initial actor.
    fn validate_sac(&self) -> Result<(), RunError> {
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
        Ok(())
    }

    /// `env`: early starts, the action repeat, episode length, the satellite gains and base,
    /// and the reward weights.
    fn validate_env(&self) -> Result<(), RunError> {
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
        self.validate_satellite_thrust()?;
        self.validate_satellite_base()?;
        self.validate_satellite_observation()?;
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
        if !(w.slack_charge >= 0.0 && w.slack_charge.is_finite()) {
            return bad(
                "env.rewards.slack_charge",
                w.slack_charge.to_string(),
                "must be finite and >= 0 (0 turns the slack charge off; e.g. 0.005)",
            );
        }
        if let Some(f) = w.tension_floor {
            if !(f > 0.0 && f.is_finite()) {
                return bad(
                    "env.rewards.tension_floor",
                    f.to_string(),
                    "must be a finite tension > 0 [N] (or absent: the scenario's [pass] \
                     min_peak_tension)",
                );
            }
        }
        if !(w.slack_until >= 0.0 && w.slack_until.is_finite()) {
            return bad(
                "env.rewards.slack_until",
                w.slack_until.to_string(),
                "must be finite and >= 0 [s of the deployment] (0: every period; e.g. 10.0, \
                 the deployment's settle_time)",
            );
        }
        if w.slack_charge > 0.0 && self.level == LevelKind::Satellite {
            return bad(
                "env.rewards.slack_charge",
                w.slack_charge.to_string(),
                "charges the tether reward, which the satellite level does not train on: \
                 remove it, or train the tether or central level",
            );
        }
        if !(0.0..1.0).contains(&w.thrust_free) {
            return bad(
                "env.rewards.thrust_free",
                w.thrust_free.to_string(),
                "must be a share of the thrust limit in [0, 1) (e.g. 0.75: charged above 0.75 m/s^2)",
            );
        }
        Ok(())
    }

    /// `[dispersion]`: a spec, a sample count, and no `scenario` beside it.
    fn validate_dispersion(&self) -> Result<(), RunError> {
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

    /// `env.satellite_thrust_max`: the direct law, a satellite agent, a bound in (0, 1] m/s^2
    /// (the learned thrust's clamp, `controller::core::law`).
    fn validate_satellite_thrust(&self) -> Result<(), RunError> {
        let Some(u) = self.env.satellite_thrust_max else {
            return Ok(());
        };
        let top = controller::core::law::THRUST_LIMIT;
        let fail = |what: &str| {
            Err(RunError::Config(format!(
                "`env.satellite_thrust_max` = {u} {what}"
            )))
        };
        if self.env.law != Law::Direct {
            return fail(
                "needs the direct law (`env.law = \"direct\"`): under the gains law the \
                 outputs are gains (bound them with `env.satellite_gain_max`)",
            );
        }
        if self.level != LevelKind::Satellite {
            return fail("applies to the satellite level only (`trainer satellite`)");
        }
        if !(u > 0.0 && u <= top) {
            return fail(&format!(
                "must be in (0, {top}] m/s^2 (the learned thrust's range per axis, e.g. 0.05)"
            ));
        }
        Ok(())
    }

    /// `env.satellite_base`: a satellite agent, a schedule whose gains and times can fly
    /// (the checks of a campaign arm's `scheduled_gain`), and for the feed-forward a gain the
    /// core takes (the environment checks that the filter it flies on is on).
    /// `env.satellite_observation`: an observation other than the standard one is the
    /// satellite agent's, and `with_disturbance` needs the navigation filter whose estimate
    /// it observes.
    fn validate_satellite_observation(&self) -> Result<(), RunError> {
        let o = self.env.satellite_observation.unwrap_or_default();
        if o == Observation::Standard {
            return Ok(());
        }
        if self.level != LevelKind::Satellite {
            return Err(RunError::Config(format!(
                "`env.satellite_observation` = \"{o}\" is set for a tether or central run: it \
                 is what a satellite agent observes (`trainer satellite`); remove it"
            )));
        }
        let filter = match self.dispersion.as_ref().and_then(|d| d.estimator) {
            Some(on) => on,
            None => self.scenario()?.estimator.is_some(),
        };
        if !filter {
            return Err(RunError::Config(format!(
                "`env.satellite_observation` = \"{o}\" observes the navigation filter's \
                 estimated disturbance, and this run flies no filter: set `[dispersion] \
                 estimator = true` or train on a scenario with `[estimator] enabled = true`"
            )));
        }
        Ok(())
    }

    fn validate_satellite_base(&self) -> Result<(), RunError> {
        let Some(b) = self.env.satellite_base else {
            return Ok(());
        };
        let g = *b.schedule();
        if self.level != LevelKind::Satellite {
            return Err(RunError::Config(
                "`env.satellite_base` is set for a tether or central run: it is the law a \
                 satellite agent is trained on top of (`trainer satellite`); remove it"
                    .into(),
            ));
        }
        if let Err(gain) = b.feed_forward() {
            return Err(RunError::Config(
                crate::env::EnvError::FeedForwardGain(gain).to_string(),
            ));
        }
        let key = format!("env.satellite_base.{}", b.key());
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
}
