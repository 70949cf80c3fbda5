//! The control core: the navigation filter, reference (Eqs. 60-62), PD baseline (Eqs. 34, 56)
//! and the composition of baseline and learned terms (Eq. 12). No heap, no syscalls, no locks,
//! no logging.

pub mod envelope;
pub mod estimator;
pub mod faults;
pub mod law;
pub mod lqr;
pub mod math;
pub mod monitor;
pub mod normalise;
pub mod pd;
pub mod policy;
pub mod reallocation;
pub mod reference;
pub mod ride;

use msgs::policy::{Law, Role};
use msgs::{command_flags, Command, State};

use self::envelope::{Envelope, EnvelopeConfig};
use self::estimator::{Estimator, EstimatorConfig};
use self::faults::{Channel, Detection, FaultDetector, FaultDetectorConfig};
use self::law::{ExtraLaw, TetherLaw};
use self::math::{Fast, Real};
use self::monitor::{Monitor, MonitorConfig};
use self::normalise::{
    satellite_observation, tether_observation_shifted, ObsBounds, SATELLITE_ACT_DIM,
    SATELLITE_OBS_DIM, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use self::pd::Gains;
use self::policy::{Activations, SatelliteMlpOf, TetherMlpOf, SATELLITE_PARAMS, TETHER_PARAMS};
use self::reference::{Deviation, Reference, ReferenceParams};

/// What the controller computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(rename_all = "lowercase"))]
pub enum Mode {
    /// PD baseline (plus the learned terms, once policies are loaded).
    Pd,
    /// Every command zero: the open-loop plant.
    None,
}

/// Everything the control law needs, fixed before the first step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerConfig {
    pub mode: Mode,
    pub gains: Gains,
    pub reference: ReferenceParams,
    /// The navigation filter, when on: every law then flies on its estimate instead of the
    /// measured state. `None` (off) flies the measurement as it comes.
    pub estimator: Option<EstimatorConfig>,
}

/// Why a control step produced no command.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StepError {
    /// The state holds a NaN or an infinity at the given index (time is index 18).
    NonFiniteState { index: usize },
    /// The navigation filter's estimate holds a NaN or an infinity at the given index (the
    /// filter starts again from the next measurement).
    NonFiniteEstimate { index: usize },
}

impl core::fmt::Display for StepError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            StepError::NonFiniteState { index } => write!(
                f,
                "state value {index} is not finite; the plant diverged or the message is corrupt, \
                 so no command was computed"
            ),
            StepError::NonFiniteEstimate { index } => write!(
                f,
                "the navigation filter's estimate of state value {index} is not finite, so no \
                 command was computed; the filter starts again from the next measurement"
            ),
        }
    }
}

impl core::error::Error for StepError {}

/// A loaded policy of either agent, on its way to or from a [`Controller`] (of the same
/// parameter capacities `TP`, `SP`).
#[derive(Debug)]
pub enum AnyPolicy<const TP: usize = TETHER_PARAMS, const SP: usize = SATELLITE_PARAMS> {
    Tether(TetherMlpOf<TP>),
    Satellite(SatelliteMlpOf<SP>),
}

impl<const TP: usize, const SP: usize> AnyPolicy<TP, SP> {
    /// The agent it drives.
    pub fn role(&self) -> msgs::policy::Role {
        match self {
            AnyPolicy::Tether(_) => msgs::policy::Role::Tether,
            AnyPolicy::Satellite(_) => msgs::policy::Role::Satellite,
        }
    }

    /// Its hash (file CRC-32); 0 when empty.
    pub fn hash(&self) -> u32 {
        match self {
            AnyPolicy::Tether(m) => m.hash(),
            AnyPolicy::Satellite(m) => m.hash(),
        }
    }
}

/// One level's learned term computed outside the core for one step: the de-normalised
/// outputs (Eq. 14) of an agent the core does not hold (the trainer's agent while it trains),
/// flown in that level's place of a policy's output by [`Controller::step_with`]. It passes
/// what a policy's term passes: the fault detector's level rule, the envelope (on the
/// observation normalised by `obs_bounds`), the law, the clamps, the thrust limit, the safety
/// monitor's effort bound and its trip rule. The outputs are not a policy's tanh outputs, so
/// the monitor's saturation and chatter watch does not see them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Learned<'a, const A: usize, const O: usize> {
    /// How the outputs become the term.
    pub law: Law,
    /// The de-normalised outputs.
    pub outputs: [Real; A],
    /// The bounds the agent's observation is normalised by (Eq. 13), which the envelope judges
    /// it on; `None`: no envelope (an agent trained on raw observations has no bounds to leave).
    pub obs_bounds: Option<&'a ObsBounds<O>>,
}

/// The tether level's [`Learned`] term: nu_l [V] from 3 outputs, 18 observations.
pub type LearnedTether<'a> = Learned<'a, TETHER_ACT_DIM, TETHER_OBS_DIM>;
/// The satellite level's [`Learned`] term: u_l [m/s^2] from 6 outputs, 36 observations.
pub type LearnedSatellite<'a> = Learned<'a, SATELLITE_ACT_DIM, SATELLITE_OBS_DIM>;

/// The per-step input of [`Controller::step_with`]: for each level, a learned term that flies
/// in place of the active policy's output (`None`: the policy's, if any).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Overrides<'a> {
    pub tether: Option<LearnedTether<'a>>,
    pub satellite: Option<LearnedSatellite<'a>>,
}

impl Overrides<'_> {
    /// No override: every level flies its policy (or PD alone).
    pub const NONE: Overrides<'static> = Overrides {
        tether: None,
        satellite: None,
    };
}

/// The control law as a plain struct: one [`Controller::step`] per control period.
///
/// The learned compensator (Eq. 12) runs when policies are activated
/// ([`Controller::activate`]); every method other than `step` runs between two steps, so a
/// policy is swapped at a step boundary by construction.
///
/// `TP` and `SP` are the parameter capacities of the tether and satellite policies it can fly
/// (the full 256-256 networks by default; a small part picks less, see
/// [`Controller::with_capacity`]).
#[derive(Debug)]
pub struct Controller<const TP: usize = TETHER_PARAMS, const SP: usize = SATELLITE_PARAMS> {
    config: ControllerConfig,
    last_reference: Reference,
    /// The PD part (nu_b, u_b) of the last command [`Controller::complete`] wrote.
    last_baseline: ([f64; 3], [f64; 6]),
    tether: Option<TetherMlpOf<TP>>,
    satellite: Option<SatelliteMlpOf<SP>>,
    /// The extra law flown on the satellite level in place of a satellite policy, when set
    /// ([`Controller::set_extra_law`]), or under it as its base
    /// ([`Controller::set_satellite_base`]).
    extra: Option<ExtraLaw>,
    /// The extra law is the satellite policy's base: it flies under the learned satellite
    /// term instead of in its place.
    extra_is_base: bool,
    /// The law flown on the tether level in place of a tether policy, when set
    /// ([`Controller::set_tether_law`]).
    tether_law: Option<TetherLaw>,
    monitor: Monitor,
    envelope: Envelope,
    /// The navigation filter, when the configuration has one.
    estimator: Option<Estimator>,
    /// The fault detector, when set ([`Controller::set_fault_detector`]).
    detector: Option<FaultDetector>,
    policy_hash: u32,
    /// The step index of the last state stepped.
    last_step: Option<u64>,
    /// The policies' layer buffers, kept so that a step does not clear them.
    activations: Activations,
}

impl Controller {
    /// A controller for policies of up to the full capacities, PD only until one is activated.
    pub fn new(config: ControllerConfig) -> Controller {
        Controller::with_capacity(config)
    }
}

impl<const TP: usize, const SP: usize> Controller<TP, SP> {
    /// A controller for policies of up to `TP` (tether) and `SP` (satellite) parameters, PD
    /// only until one is activated.
    pub fn with_capacity(config: ControllerConfig) -> Controller<TP, SP> {
        Controller {
            config,
            last_reference: Reference::at(0.0, &config.reference),
            last_baseline: ([0.0; 3], [0.0; 6]),
            tether: None,
            satellite: None,
            extra: None,
            extra_is_base: false,
            tether_law: None,
            monitor: Monitor::new(MonitorConfig::default()),
            envelope: Envelope::new(EnvelopeConfig::default()),
            estimator: config.estimator.map(Estimator::new),
            detector: None,
            policy_hash: 0,
            last_step: None,
            activations: Activations::new(),
        }
    }

    /// Switches the navigation filter on with `config` (a fresh filter, started by the next
    /// state) or off (`None`).
    pub fn set_estimator(&mut self, config: Option<EstimatorConfig>) {
        self.config.estimator = config;
        self.estimator = config.map(Estimator::new);
    }

    /// The navigation filter, when it is on.
    pub fn estimator(&self) -> Option<&Estimator> {
        self.estimator.as_ref()
    }

    /// The state the control law flies for the measured `state`: the navigation filter's
    /// estimate when it is on (the filter takes `state` in once: stepping the same state
    /// afterwards reuses this estimate), else `state` itself.
    ///
    /// [`Controller::step`] calls it; call it before to time the filter alone, or to see what
    /// the law will see.
    pub fn estimate_state(&mut self, state: &State) -> Result<State, StepError> {
        if !state.t.is_finite() {
            return Err(StepError::NonFiniteState { index: 18 });
        }
        if let Some(index) = state.y.iter().position(|v| !v.is_finite()) {
            return Err(StepError::NonFiniteState { index });
        }
        let Some(f) = self.estimator.as_mut() else {
            return Ok(*state);
        };
        let est = *f.update(state);
        if let Some(index) = est.y.iter().position(|v| !v.is_finite()) {
            f.reset();
            return Err(StepError::NonFiniteEstimate { index });
        }
        Ok(est)
    }

    /// Tells the navigation filter (and the fault detector) the command that is finally sent
    /// for the last stepped state, when the caller changed the one [`Controller::step`] wrote
    /// (the trainer adds its agent's term): the filter predicts the next state with it.
    pub fn command_sent(&mut self, command: &Command) {
        if let Some(f) = self.estimator.as_mut() {
            f.set_input(&command.nu, &command.u);
        }
        if let Some(d) = self.detector.as_mut() {
            d.set_input(&command.nu, &command.u);
        }
    }

    /// Switches the fault detector on with `config` (fresh: nothing detected) or off
    /// (`None`). Off by default. A detection takes the learned term off its level for the
    /// rest of the run ([`command_flags::TETHER_FAULT_DETECTED`],
    /// [`command_flags::SATELLITE_FAULT_DETECTED`]).
    pub fn set_fault_detector(&mut self, config: Option<FaultDetectorConfig>) {
        self.detector = config.map(FaultDetector::new);
    }

    /// The fault detector, when it is on.
    pub fn fault_detector(&self) -> Option<&FaultDetector> {
        self.detector.as_ref()
    }

    /// Activates a loaded policy in its agent's slot and returns what the slot held (reuse its
    /// buffer for the next load). Clears a monitor trip: the new policy starts afresh. An
    /// empty network is not activated and comes straight back.
    pub fn activate(&mut self, policy: AnyPolicy<TP, SP>) -> Option<AnyPolicy<TP, SP>> {
        let loaded = match &policy {
            AnyPolicy::Tether(m) => m.is_loaded(),
            AnyPolicy::Satellite(m) => m.is_loaded(),
        };
        if !loaded {
            return Some(policy);
        }
        // One forward on a canned observation here, between steps, pulls the new weights into
        // this core's caches (they were decoded and checked on another thread, maybe another
        // core), so the first step after a swap does not pay for cold weights.
        let old = match policy {
            AnyPolicy::Tether(m) => {
                core::hint::black_box(m.forward(&policy::canned_observation(0)));
                self.tether.replace(m).map(AnyPolicy::Tether)
            }
            AnyPolicy::Satellite(m) => {
                core::hint::black_box(m.forward(&policy::canned_observation(0)));
                self.satellite.replace(m).map(AnyPolicy::Satellite)
            }
        };
        self.monitor.reset();
        self.update_hash();
        old
    }

    /// Removes both policies (PD only from the next step); returns them.
    pub fn deactivate(&mut self) -> (Option<TetherMlpOf<TP>>, Option<SatelliteMlpOf<SP>>) {
        let out = (self.tether.take(), self.satellite.take());
        self.update_hash();
        out
    }

    fn update_hash(&mut self) {
        self.policy_hash = msgs::policy::pair_hash(
            self.tether.as_ref().map(TetherMlpOf::hash),
            self.satellite.as_ref().map(SatelliteMlpOf::hash),
        );
    }

    /// The active tether policy.
    pub fn tether_policy(&self) -> Option<&TetherMlpOf<TP>> {
        self.tether.as_ref()
    }

    /// The active satellite policy.
    pub fn satellite_policy(&self) -> Option<&SatelliteMlpOf<SP>> {
        self.satellite.as_ref()
    }

    /// [`msgs::policy::pair_hash`] of the active policies (0 with none), as commands carry it.
    pub fn policy_hash(&self) -> u32 {
        self.policy_hash
    }

    /// Sets when the safety monitor trips (and clears a trip).
    pub fn set_monitor(&mut self, config: MonitorConfig) {
        self.monitor = Monitor::new(config);
    }

    /// The safety monitor (its trip says when and why the controller fell back to PD).
    pub fn monitor(&self) -> &Monitor {
        &self.monitor
    }

    /// Sets where the learned terms may fly (and forgets the envelope record).
    pub fn set_envelope(&mut self, config: EnvelopeConfig) {
        self.envelope = Envelope::new(config);
    }

    /// The learned terms' operating envelope and what it saw (steps outside, exits, the
    /// first exit and why).
    pub fn envelope(&self) -> &Envelope {
        &self.envelope
    }

    /// The step index of the last state stepped, if any.
    pub fn last_step(&self) -> Option<u64> {
        self.last_step
    }

    pub fn config(&self) -> &ControllerConfig {
        &self.config
    }

    /// The reference evaluated at the last stepped state's time.
    pub fn last_reference(&self) -> &Reference {
        &self.last_reference
    }

    /// The PD part (nu_b, u_b) of the last command [`Controller::step`] wrote (zero outside
    /// `Mode::Pd`).
    pub fn last_baseline(&self) -> ([f64; 3], [f64; 6]) {
        self.last_baseline
    }

    /// Judges a learned term flown outside the core (the trainer adds its agent's term to the
    /// command [`Controller::step`] wrote) against the safety monitor's effort bound, as the
    /// core judges its own policies' terms ([`Monitor::check_effort`]); false: the monitor is
    /// tripped (now or before) and the command must be PD alone.
    pub fn check_learned_effort(&mut self, step: u64, agent: Role, term: &[f64]) -> bool {
        self.monitor.check_effort(step, agent, term)
    }

    /// Sets the extra law (`None`: none) the satellite level flies on top of PD in place of
    /// a satellite policy ([`ExtraLaw`]): from the next step, [`Controller::complete`] composes
    /// it under the thrust limit, the safety monitor (its effort bound and its trip rule: a
    /// trip flies PD alone) and the fault detector's level rule, as a learned satellite term.
    /// While it is set the satellite policy, if one is active, is not flown. The envelope does
    /// not judge it: the envelope is a policy's training data, and a law that was not trained
    /// has none.
    pub fn set_extra_law(&mut self, law: Option<ExtraLaw>) {
        self.extra = law;
        self.extra_is_base = false;
    }

    /// The extra law, when one is set (in place of the satellite policy, or as its base).
    pub fn extra_law(&self) -> Option<&ExtraLaw> {
        self.extra.as_ref()
    }

    /// Sets the extra law (`None`: none) as the satellite level's base: the law a satellite
    /// policy (or a satellite override) was trained on top of. From the next step
    /// [`Controller::complete`] composes `u = u_b + u_x + u_l`: the base's thrust `u_x` as an
    /// extra law's (the thrust limit around PD's `u_b`, the safety monitor, the fault
    /// detector's level rule), then the learned term `u_l` (its envelope, the thrust limit
    /// around `u_b + u_x`, the monitor). Outside the policy's envelope the base flies alone; a
    /// trip flies PD alone, as ever. Replaces an extra law set by
    /// [`Controller::set_extra_law`].
    pub fn set_satellite_base(&mut self, law: Option<ExtraLaw>) {
        self.extra = law;
        self.extra_is_base = law.is_some();
    }

    /// The satellite level's base ([`Controller::set_satellite_base`]), when one is set.
    pub fn satellite_base(&self) -> Option<&ExtraLaw> {
        self.extra.as_ref().filter(|_| self.extra_is_base)
    }

    /// Sets the law (`None`: none) the tether level flies on top of PD in place of a tether
    /// policy ([`TetherLaw`]): from the next step, [`Controller::complete`] composes it as a
    /// learned tether term, under the +-8 V clamp, the safety monitor (its effort bound and
    /// its trip rule: a trip flies PD alone) and the fault detector's level rule. While it is
    /// set the tether policy, if one is active, is not flown. The envelope does not judge it
    /// (as [`Controller::set_extra_law`] says).
    pub fn set_tether_law(&mut self, law: Option<TetherLaw>) {
        self.tether_law = law;
    }

    /// The tether law, when one is set.
    pub fn tether_law(&self) -> Option<&TetherLaw> {
        self.tether_law.as_ref()
    }

    /// Computes the command answering the measured `state` into `out`.
    ///
    /// With the navigation filter on, everything below flies on its estimate
    /// ([`Controller::estimate_state`]), which `out.estimate` then holds (flag
    /// [`command_flags::ESTIMATED`]); the command is the filter's input for the next
    /// prediction.
    ///
    /// Only the control fields of `out` (`answers_step`, `nu`, `u`, `flags`, `policy_hash`,
    /// and `estimate` when the filter is on) are written; time stamps belong to the caller. On
    /// error `out` is left untouched.
    pub fn step(&mut self, measured: &State, out: &mut Command) -> Result<(), StepError> {
        self.step_with(measured, &Overrides::NONE, out)
    }

    /// [`Controller::step`] with `overrides`: a level given a [`Learned`] term flies it in
    /// place of its policy's output (that policy's forward is not run).
    pub fn step_with(
        &mut self,
        measured: &State,
        overrides: &Overrides,
        out: &mut Command,
    ) -> Result<(), StepError> {
        let p = self.prepare(measured, out)?;
        let tether = match (&p.tether_obs, self.tether.as_ref(), &overrides.tether) {
            (Some(obs), Some(m), None) => Some(m.forward_tanh_in(obs, &mut self.activations)),
            _ => None,
        };
        let satellite = match (
            &p.satellite_obs,
            self.satellite.as_ref(),
            &overrides.satellite,
        ) {
            (Some(obs), Some(m), None) => Some(m.forward_tanh_in(obs, &mut self.activations)),
            _ => None,
        };
        self.complete(&p, tether, satellite, overrides, out);
        Ok(())
    }

    /// The first half of [`Controller::step`]: the estimate, the reference, the PD terms and,
    /// for each active policy whose envelope admits the state, its observation
    /// ([`Prepared::tether_obs`], [`Prepared::satellite_obs`]). The caller runs the policies'
    /// forwards ([`policy::Mlp::forward_tanh`], or a batched forward of many controllers'
    /// observations that gives the same outputs) and hands their outputs to
    /// [`Controller::complete`]. `step` is exactly `prepare`, the forwards, `complete`.
    ///
    /// On error `out` is left untouched and nothing is to be completed.
    pub fn prepare(&mut self, measured: &State, out: &mut Command) -> Result<Prepared, StepError> {
        self.prepare_with(measured, out, Reference::at)
    }

    /// [`Controller::prepare`] with the reference given by `reference(t, params)`, which must
    /// be [`Reference::at`]'s value (a caller stepping many controllers at one time computes it
    /// once for them all).
    pub fn prepare_with(
        &mut self,
        measured: &State,
        out: &mut Command,
        reference: impl FnOnce(f64, &ReferenceParams) -> Reference,
    ) -> Result<Prepared, StepError> {
        // An isolated length sensor's reading is replaced by its tether's length carried on the
        // reel speeds (faults.rs) before anything flies on it; the detector judges the reading.
        let isolated = self.detector.as_ref().and_then(|d| d.isolated(measured));
        let seen = self.estimate_state(isolated.as_ref().unwrap_or(measured))?;
        let state = seen;
        let mut reference = reference(state.t, &self.config.reference);
        self.last_reference = reference;
        out.answers_step = state.step;
        out.policy_hash = self.policy_hash;
        self.last_step = Some(state.step);
        let mut p = Prepared {
            state,
            deviation: Deviation {
                length: [0.0; 3],
                reel_speed: [0.0; 3],
                position: [0.0; 6],
                velocity: [0.0; 6],
            },
            nu_b: [0.0; 3],
            u_b: [0.0; 6],
            tether_obs: None,
            satellite_obs: None,
            shortening: [0.0; 3],
            outside: 0,
            tether_faulty: false,
            satellite_faulty: false,
            rides: false,
        };
        if self.config.mode == Mode::Pd {
            let state = &p.state;
            // The detector judges the last period before the learned terms are flown.
            let mut lost_axis = None;
            if let Some(d) = self.detector.as_mut() {
                d.update(measured, state);
                // A jammed reel holds the deployment (faults.rs, FaultDetector::hold).
                if let Some((l0, length)) = d.hold(state, reference.l) {
                    let held = ReferenceParams {
                        l0,
                        a: 0.0,
                        ..self.config.reference
                    };
                    reference = Reference {
                        l: length,
                        ..Reference::at(state.t, &held)
                    };
                    self.last_reference = reference;
                    p.outside |= command_flags::DEPLOYMENT_HELD;
                }
                p.tether_faulty = d.tether().is_some();
                p.satellite_faulty = d.satellite().is_some();
                if let Some(Detection {
                    channel: Channel::Thrust(axis),
                    ..
                }) = d.satellite()
                {
                    lost_axis = Some(*axis as usize);
                    // A stuck thruster is isolated by closing its axis's latch valve: the axis
                    // is a lost thruster from then on, which the reallocation below carries.
                    if d.config().latch_valves {
                        p.outside |= command_flags::valve_closed(*axis as usize);
                    }
                }
            }
            // A detection takes the learned term off its own level only. Taking both off (each
            // policy was trained with the other level healthy) was flown on
            // campaigns/faults.toml and is worse with a lost thruster: the tethers then lag
            // taut under PD, as with PD alone, and PD + SAC ended past a termination limit in
            // 189 of 200 samples instead of 134 (PD alone: 194), past one that PD alone kept in
            // 2 samples instead of 1. See docs/model.md, "The fault detector".
            // The deviation from the reference is formed once, in f64, and everything below
            // flies on it (math::Fast: f32 on the Cortex-M4F).
            let mut d = Deviation::of(state, &reference);
            // Along a lost axis the formation rides the common disturbance (ride.rs): PD flies
            // the shape along it, and the healthy satellites hold the common motion slowly.
            let ride = lost_axis
                .filter(|_| self.detector.as_ref().is_some_and(|d| d.config().ride))
                .map(|k| {
                    p.outside |= command_flags::rides(k % 2);
                    (k, ride::ride(&mut d, k % 2))
                });
            // While the formation rides, the reels fly PD and the ramp's steady voltage alone
            // (below): a tether policy's or tether law's term on top would feed the ramp
            // forward twice and run every tether long and slack, loosening the failing
            // satellite from the formation that follows it (docs/model.md, "What the tethers
            // can carry across a lost axis, and the ride").
            p.rides = ride.is_some();
            p.u_b = pd::thrust_of(&self.config.gains, &d);
            if let Some((k, (c, cd))) = ride {
                let u = ride::common_thrust(c, cd) as Real;
                for i in (0..3).filter(|&i| i != k / 2) {
                    p.u_b[2 * i + k % 2] += u;
                }
            }
            // A lost thruster's PD command (the share `reallocation.gain`) through its
            // satellite's two tethers: their reference lengths move apart by a tension
            // difference across the lost axis (reallocation.rs). PD's reel law and the tether
            // policy see the moved references.
            let mut shortening = [0.0; 3];
            // The ride takes the tethers' pretension out, and with it what a tension
            // difference could push with: a tether only pulls, so the shortened one would drag
            // the failing satellite towards its other end (ride.rs). It flies without.
            if let (Some(k), Some(det), None) = (lost_axis, self.detector.as_ref(), ride) {
                let c = det.config();
                shortening = c.reallocation.shortening(
                    state.positions(),
                    k / 2,
                    k % 2,
                    p.u_b[k] as Real,
                    reference.l,
                    c.ea_over_m,
                );
                for (e, s) in d.length.iter_mut().zip(shortening) {
                    *e += s;
                }
            }
            p.deviation = d;
            p.shortening = shortening;
            p.nu_b = pd::reel_voltage_of(&self.config.gains, &d);
            // The ride relieves the tethers' pretension (ride.rs): the reels get the ramp's
            // steady voltage, so that PD's lag, which keeps every tether taut and pulls the
            // failing satellite inwards where it cannot thrust, goes.
            if let (Some(_), Some(det)) = (ride, self.detector.as_ref()) {
                let v = ride::ramp_voltage(reference.ldot, det.config());
                for nu in p.nu_b.iter_mut() {
                    *nu += v;
                }
            }
            // A tether law flies the tether level in place of a tether policy.
            let tether = self.tether.as_ref().filter(|_| self.tether_law.is_none());
            if let Some(m) = tether.filter(|_| !p.tether_faulty && !p.rides) {
                let obs =
                    tether_observation_shifted(state, &reference, &d, &shortening, m.obs_bounds());
                if self.envelope.admits(state.step, Role::Tether, &obs, &d) {
                    p.tether_obs = Some(obs);
                } else {
                    p.outside |= command_flags::TETHER_OUTSIDE_ENVELOPE;
                }
            }
            // An extra law flies the satellite level in place of a satellite policy; a base
            // flies under it.
            let satellite = self
                .satellite
                .as_ref()
                .filter(|_| self.extra.is_none() || self.extra_is_base);
            if let Some(m) = satellite.filter(|_| !p.satellite_faulty) {
                let obs = satellite_observation(state, &reference, &d, m.obs_bounds());
                if self.envelope.admits(state.step, Role::Satellite, &obs, &d) {
                    p.satellite_obs = Some(obs);
                } else {
                    p.outside |= command_flags::SATELLITE_OUTSIDE_ENVELOPE;
                }
            }
        }
        Ok(p)
    }

    /// The second half of [`Controller::step`], and the one place Eq. (12) is composed: the
    /// learned terms from the policies' tanh outputs (`tether`, `satellite`: given exactly
    /// where [`Prepared`] holds an observation) or from `overrides` (in their level's place),
    /// the extra law ([`Controller::set_extra_law`]), the tether law
    /// ([`Controller::set_tether_law`]), the envelope, the thrust limit, the
    /// safety monitor and its trip rule, and the filter's input, into `out`.
    pub fn complete(
        &mut self,
        p: &Prepared,
        tether: Option<[f32; TETHER_ACT_DIM]>,
        satellite: Option<[f32; SATELLITE_ACT_DIM]>,
        overrides: &Overrides,
        out: &mut Command,
    ) {
        let state = &p.state;
        match self.config.mode {
            Mode::None => {
                out.nu = [0.0; 3];
                out.u = [0.0; 6];
                out.flags = command_flags::OPEN_LOOP;
            }
            Mode::Pd => {
                // Eq. (12): nu = nu_b + nu_l, u = u_b + u_l; the learned terms (under each
                // policy's law, clamped to the paper's ranges) are zero without policies,
                // while an agent is outside its envelope, and while the safety monitor holds
                // the controller at PD only. An extra law's thrust u_x is added last, under
                // the same thrust limit and monitor: u = u_b + u_l + u_x; a tether law's
                // voltage nu_x likewise, under the same clamp and monitor: nu = nu_b + nu_x.
                // A satellite base (an extra law the satellite policy was trained on) is
                // composed before the learned term, which is then limited around u_b + u_x.
                let (nu_b, u_b) = (&p.nu_b, &p.u_b);
                self.last_baseline = (*nu_b, *u_b);
                let mut nu_l = [0.0; 3];
                let mut u_l = [0.0; 6];
                let mut u_x = None;
                let mut nu_x = None;
                let mut contributed = false;
                let mut outside = p.outside;
                let step = state.step;
                if let Some(term) = self.tether_term(p, tether, overrides, &mut outside) {
                    if self.monitor.check_effort(step, Role::Tether, &term) {
                        nu_l = term;
                        contributed = true;
                    }
                }
                let extra = self.extra.filter(|_| {
                    (self.extra_is_base || overrides.satellite.is_none()) && !p.satellite_faulty
                });
                // A base flies first: the learned satellite term corrects around u_b + u_x.
                let mut u_bx = *u_b;
                if let Some(x) = extra.filter(|_| self.extra_is_base) {
                    let mut term = x.satellite_term(state, &self.last_reference, &p.deviation, u_b);
                    law::within_thrust_limit(u_b, &mut term);
                    if self.monitor.check_effort(step, Role::Satellite, &term) {
                        for (b, x) in u_bx.iter_mut().zip(term) {
                            *b += x;
                        }
                        u_x = Some(term);
                    }
                }
                if let Some(mut term) = self.satellite_term(p, satellite, overrides, &mut outside) {
                    law::within_thrust_limit(&u_bx, &mut term);
                    if self.monitor.check_effort(step, Role::Satellite, &term) {
                        u_l = term;
                        contributed = true;
                    }
                }
                let tether_law = self
                    .tether_law
                    .filter(|_| overrides.tether.is_none() && !p.tether_faulty && !p.rides);
                if let Some(x) = tether_law {
                    let term = x.tether_term(&p.deviation, self.last_reference.ldot);
                    if self.monitor.check_effort(step, Role::Tether, &term) {
                        nu_x = Some(term);
                    }
                }
                if let Some(x) = extra.filter(|_| !self.extra_is_base) {
                    let mut term = x.satellite_term(state, &self.last_reference, &p.deviation, u_b);
                    law::within_thrust_limit(u_b, &mut term);
                    if self.monitor.check_effort(step, Role::Satellite, &term) {
                        u_x = Some(term);
                    }
                }
                if self.monitor.is_tripped() {
                    // A trip in this step discards the other agent's term too: PD only.
                    nu_l = [0.0; 3];
                    u_l = [0.0; 6];
                    u_x = None;
                    nu_x = None;
                    contributed = false;
                }
                for j in 0..3 {
                    out.nu[j] = nu_b[j] + nu_l[j];
                }
                for k in 0..6 {
                    out.u[k] = u_b[k] + u_l[k];
                }
                if let Some(nu_x) = nu_x {
                    for (nu, x) in out.nu.iter_mut().zip(nu_x) {
                        *nu += x;
                    }
                }
                if let Some(u_x) = u_x {
                    for (u, x) in out.u.iter_mut().zip(u_x) {
                        *u += x;
                    }
                }
                out.flags = outside;
                if contributed {
                    out.flags |= command_flags::POLICY_ACTIVE;
                }
                if self.monitor.is_tripped() {
                    out.flags |= command_flags::MONITOR_TRIPPED;
                }
                if p.tether_faulty {
                    out.flags |= command_flags::TETHER_FAULT_DETECTED;
                }
                if p.satellite_faulty {
                    out.flags |= command_flags::SATELLITE_FAULT_DETECTED;
                }
            }
        }
        if let Some(d) = self.detector.as_mut() {
            d.set_input(&out.nu, &out.u);
        }
        if let Some(f) = self.estimator.as_mut() {
            f.set_input(&out.nu, &out.u);
            out.estimate = state.y;
            out.flags |= command_flags::ESTIMATED;
        }
    }

    /// The tether level's learned term nu_l before the effort bound: `overrides.tether`'s
    /// (inside its envelope, on a healthy level), else the tether policy's from its tanh
    /// output `y` (which the monitor watches); `None`: none flies. An override outside its
    /// envelope sets its flag in `outside`.
    fn tether_term(
        &mut self,
        p: &Prepared,
        y: Option<[f32; TETHER_ACT_DIM]>,
        overrides: &Overrides,
        outside: &mut u32,
    ) -> Option<[Real; TETHER_ACT_DIM]> {
        let step = p.state.step;
        if let Some(o) = &overrides.tether {
            if p.tether_faulty || p.rides {
                return None;
            }
            if let Some(bounds) = o.obs_bounds {
                let (rf, d) = (&self.last_reference, &p.deviation);
                let obs = tether_observation_shifted(&p.state, rf, d, &p.shortening, bounds);
                if !self.envelope.admits(step, Role::Tether, &obs, d) {
                    *outside |= command_flags::TETHER_OUTSIDE_ENVELOPE;
                    return None;
                }
            }
            return Some(law::tether_term(o.law, &o.outputs, &p.deviation));
        }
        let (m, y) = (self.tether.as_ref()?, y?);
        if !watch(&mut self.monitor, m.law(), step, Role::Tether, &y) {
            return None;
        }
        let g = m.action_bounds().denormalise(&to_unit(y));
        Some(law::tether_term(m.law(), &g, &p.deviation))
    }

    /// The satellite level's learned term u_l before the thrust limit and the effort bound,
    /// as [`Controller::tether_term`] for the tether level.
    fn satellite_term(
        &mut self,
        p: &Prepared,
        y: Option<[f32; SATELLITE_ACT_DIM]>,
        overrides: &Overrides,
        outside: &mut u32,
    ) -> Option<[Real; SATELLITE_ACT_DIM]> {
        let step = p.state.step;
        if let Some(o) = &overrides.satellite {
            if p.satellite_faulty {
                return None;
            }
            if let Some(bounds) = o.obs_bounds {
                let (rf, d) = (&self.last_reference, &p.deviation);
                let obs = satellite_observation(&p.state, rf, d, bounds);
                if !self.envelope.admits(step, Role::Satellite, &obs, d) {
                    *outside |= command_flags::SATELLITE_OUTSIDE_ENVELOPE;
                    return None;
                }
            }
            return Some(law::satellite_term(o.law, &o.outputs, &p.deviation));
        }
        let (m, y) = (self.satellite.as_ref()?, y?);
        if !watch(&mut self.monitor, m.law(), step, Role::Satellite, &y) {
            return None;
        }
        let g = m.action_bounds().denormalise(&to_unit(y));
        Some(law::satellite_term(m.law(), &g, &p.deviation))
    }
}

/// What [`Controller::prepare`] computed for one step, for [`Controller::complete`].
#[derive(Debug, Clone, Copy)]
pub struct Prepared {
    /// The state the law flies (the filter's estimate when it is on).
    state: State,
    /// `state - reference`, which the laws fly on.
    deviation: Deviation,
    nu_b: [f64; 3],
    u_b: [f64; 6],
    /// The tether policy's normalised observation, when it is active and inside its envelope:
    /// its forward is to run.
    pub tether_obs: Option<[f32; TETHER_OBS_DIM]>,
    /// The same for the satellite policy.
    pub satellite_obs: Option<[f32; SATELLITE_OBS_DIM]>,
    /// How far a lost thruster's reallocation moved each tether's reference length [m].
    shortening: [Fast; 3],
    /// The flags prepare sets: an agent outside its envelope, a held deployment, a closed latch
    /// valve, a ridden axis.
    outside: u32,
    /// The fault detector found the tether (reel) level failing: it flies PD alone.
    tether_faulty: bool,
    /// The same for the satellite (thrust) level.
    satellite_faulty: bool,
    /// The formation rides a lost thrust axis (`ride`): the tether level flies PD and the
    /// ramp's steady voltage alone.
    rides: bool,
}

/// The safety monitor's verdict on one policy output: saturation counts only for the direct
/// law (see [`Monitor::check_finite`]).
fn watch(monitor: &mut Monitor, law: Law, step: u64, agent: Role, y: &[f32]) -> bool {
    match law {
        Law::Direct => monitor.check(step, agent, y),
        Law::Gains => monitor.check_finite(step, agent, y),
    }
}

/// The normalised action `(y + 1) / 2` in [0, 1] from a tanh output.
fn to_unit<const N: usize>(mut y: [f32; N]) -> [f32; N] {
    for v in y.iter_mut() {
        *v = (*v + 1.0) * 0.5;
    }
    y
}
