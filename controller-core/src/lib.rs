//! The ttfs control core: the navigation filter, reference (Eqs. 60-62), PD baseline (Eqs. 34, 56)
//! and the composition of baseline and learned terms (Eq. 12), configured from the one
//! configuration message ([`configure`]). `no_std`, allocation-free in the step and free of
//! `unsafe`: no heap, no syscalls, no locks, no logging. It is what flies on the board, what
//! the controller process wraps, what the in-process simulator runs and what the trainer
//! trains around.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod configure;
pub mod envelope;
pub mod estimator;
pub mod faults;
pub mod feed_forward;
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
mod step;

use msgs::{Command, State};

use self::envelope::{Envelope, EnvelopeConfig};
use self::estimator::{Estimator, EstimatorConfig};
use self::faults::{FaultDetector, FaultDetectorConfig};
use self::feed_forward::DisturbanceFeedForward;
use self::law::{ExtraLaw, TetherLaw};
use self::monitor::{Monitor, MonitorConfig};
pub use self::pd::Gains;
use self::policy::{Activations, SatelliteMlpOf, TetherMlpOf, SATELLITE_PARAMS, TETHER_PARAMS};
pub use self::reference::{Reference, ReferenceParams};
pub use self::step::{Learned, LearnedSatellite, LearnedTether, Overrides, Prepared};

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
/// parameter capacities `TP`, `SP`). The variants hold their networks inline (the weights sit
/// behind a [`policy::Held`]; inline are the shapes and bounds, the satellite's 42 observation
/// bounds the larger): a policy moves once on activation or swap, and the bare-metal build has
/// no heap to box one on.
#[derive(Debug)]
#[allow(clippy::large_enum_variant)]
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
    /// The disturbance feed-forward, when set ([`Controller::set_disturbance_feed_forward`]).
    feed_forward: Option<DisturbanceFeedForward>,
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
            feed_forward: None,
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
    /// for the last stepped state, when the caller replaced what [`Controller::step`] wrote
    /// with a law of its own (`plant-sim/examples/lqr_flight.rs` flies an LQR schedule in
    /// PD's place): the filter predicts the next state with it. A learned term flown from
    /// outside the core goes through [`Controller::step_with`] instead, which needs no such
    /// call.
    pub fn command_sent(&mut self, command: &Command) {
        if let Some(f) = self.estimator.as_mut() {
            f.set_input(&command.nu, &command.u);
        }
        if let Some(d) = self.detector.as_mut() {
            d.set_input(&command.nu, &command.u);
        }
    }

    /// Switches the fault detector on with `config` (fresh: nothing detected) or off
    /// (`None`). Off by default. A thruster detection takes the learned term off the satellite
    /// level, a reel found failing takes it off the tether level (PD and the ramp's steady
    /// voltage fly it), for the rest of the run; a length sensor found failing is isolated and
    /// its level flies on ([`msgs::command_flags::TETHER_FAULT_DETECTED`],
    /// [`msgs::command_flags::SATELLITE_FAULT_DETECTED`]).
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
}
