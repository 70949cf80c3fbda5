//! One control step: [`Controller::prepare`] (the estimate, the reference, the fault
//! detector, PD and the policies' observations), the policies' forwards, and
//! [`Controller::complete`] (Eq. 12 composed under the envelope, the limits and the safety
//! monitor). [`Controller::step`] is the three in a row.
use msgs::policy::{Law, Observation, Role, DISTURBANCE_DIM};
use msgs::{command_flags, Command, State};

use super::faults::{Channel, Detection};
use super::law;
use super::math::{Fast, Real};
use super::monitor::Monitor;
use super::normalise::{
    satellite_policy_observation, tether_observation_shifted, ObsBounds, SATELLITE_ACT_DIM,
    SATELLITE_OBS_MAX, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use super::reference::{Deviation, Reference, ReferenceParams};
use super::{pd, ride, Controller, Mode, StepError};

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
    /// What the agent observes (the envelope judges that many values of it).
    pub observation: Observation,
}

/// The tether level's [`Learned`] term: nu_l [V] from 3 outputs, 18 observations.
pub type LearnedTether<'a> = Learned<'a, TETHER_ACT_DIM, TETHER_OBS_DIM>;
/// The satellite level's [`Learned`] term: u_l [m/s^2] from 6 outputs, 36 observations (42
/// with the disturbance: its bounds are [`SATELLITE_OBS_MAX`] long).
pub type LearnedSatellite<'a> = Learned<'a, SATELLITE_ACT_DIM, SATELLITE_OBS_MAX>;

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

impl<const TP: usize, const SP: usize> Controller<TP, SP> {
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
            ramp_reels: false,
        };
        if self.config.mode == Mode::Pd {
            // The detector judges the last period before the learned terms are flown.
            let lost_axis = self.detect(measured, &mut p, &mut reference);
            // A detection takes the learned term off its own level only. Taking both off (each
            // policy was trained with the other level healthy) was flown on
            // campaigns/faults.toml and is worse with a lost thruster: the tethers then lag
            // taut under PD, as with PD alone, and PD + SAC ended past a termination limit in
            // 189 of 200 samples instead of 134 (PD alone: 194), past one that PD alone kept in
            // 2 samples instead of 1. See docs/model.md, "The fault detector".
            self.pd_terms(&mut p, &reference, lost_axis);
            self.observe(&mut p, &reference);
        }
        Ok(p)
    }

    /// The fault detector's judgement of the last period (in `Mode::Pd`, with a detector): a
    /// jammed reel holds the deployment (`reference` and the last reference move to the held
    /// one), a failing level is marked in `p`, a stuck thruster's latch valve closes. Returns
    /// the lost thrust axis, if any.
    fn detect(
        &mut self,
        measured: &State,
        p: &mut Prepared,
        reference: &mut Reference,
    ) -> Option<usize> {
        let state = &p.state;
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
                *reference = Reference {
                    l: length,
                    ..Reference::at(state.t, &held)
                };
                self.last_reference = *reference;
                p.outside |= command_flags::DEPLOYMENT_HELD;
            }
            p.tether_faulty = d.tether().is_some();
            // A reel found failing flies PD and the ramp's steady voltage (below); a length
            // sensor found failing is isolated, and the tether level flies on as before.
            p.ramp_reels = d.reel_failing();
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
        lost_axis
    }

    /// PD's terms (Eqs. 34, 56) on the deviation from `reference`, formed once, in f64, into
    /// `p`: with a lost thrust axis, the ride along it or the reallocation of its command
    /// through the tethers.
    fn pd_terms(&self, p: &mut Prepared, reference: &Reference, lost_axis: Option<usize>) {
        let state = &p.state;
        // The deviation from the reference is formed once, in f64, and everything below
        // flies on it (math::Fast: f32 on the Cortex-M4F).
        let mut d = Deviation::of(state, reference);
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
        p.ramp_reels |= ride.is_some();
        p.u_b = pd::thrust_of(&self.config.gains, &d);
        if let Some((k, (c, cd))) = ride {
            let (i, a, r) = (k / 2, k % 2, state.positions());
            let pair: Real = (0..3).filter(|&j| j != i).map(|j| r[2 * j + a]).sum();
            let away = (0.5 * pair - r[2 * i + a]) as Fast;
            let u = ride::common_thrust(c, cd, away) as Real;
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
        // failing satellite inwards where it cannot thrust, goes. A reel found failing gets
        // it too: its torque drop scales the whole of Eq. (6), so the steady speed per volt,
        // and the voltage the ramp needs, stay the nominal model's, and PD flies on it without
        // its ramp lag (docs/faults.md, "A failing reel flies PD and the ramp's voltage").
        if let (true, Some(det)) = (p.ramp_reels, self.detector.as_ref()) {
            let v = ride::ramp_voltage(reference.ldot, det.config());
            for nu in p.nu_b.iter_mut() {
                *nu += v;
            }
        }
    }

    /// The navigation filter's estimated unknown accelerations b of the six satellite axes
    /// (x1..y3) [m/s^2] after its last update, as the disturbance feed-forward flies them back
    /// ([`super::estimator::Estimator::unknown_accelerations`]); zero without the filter.
    /// What [`Observation::WithDisturbance`] adds to a satellite policy's observation.
    pub fn satellite_disturbance(&self) -> [Real; DISTURBANCE_DIM] {
        let mut b = [0.0; DISTURBANCE_DIM];
        if let Some(e) = self.estimator.as_ref() {
            b.copy_from_slice(&e.unknown_accelerations()[..DISTURBANCE_DIM]);
        }
        b
    }

    /// The observation of each active policy whose envelope admits the state, into `p` (its
    /// forward is to run); a policy outside its envelope sets its flag instead.
    fn observe(&mut self, p: &mut Prepared, reference: &Reference) {
        let (state, d, shortening) = (&p.state, &p.deviation, &p.shortening);
        // A tether law flies the tether level in place of a tether policy.
        let tether = self.tether.as_ref().filter(|_| self.tether_law.is_none());
        if let Some(m) = tether.filter(|_| !p.ramp_reels) {
            let obs = tether_observation_shifted(state, reference, d, shortening, m.obs_bounds());
            if self.envelope.admits(state.step, Role::Tether, &obs, d) {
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
            let b = self.satellite_disturbance();
            let o = m.observation();
            let obs = satellite_policy_observation(state, reference, d, o, &b, m.obs_bounds());
            let seen = &obs[..o.dim(Role::Satellite)];
            if self.envelope.admits(state.step, Role::Satellite, seen, d) {
                p.satellite_obs = Some(obs);
            } else {
                p.outside |= command_flags::SATELLITE_OUTSIDE_ENVELOPE;
            }
        }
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
                    .filter(|_| overrides.tether.is_none() && !p.ramp_reels);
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
                // The disturbance feed-forward on top of the rest (feed_forward.rs).
                let u_f = self.feed_forward_term(
                    p.satellite_faulty,
                    &core::array::from_fn(|k| u_b[k] + u_l[k] + u_x.map_or(0.0, |x| x[k])),
                );
                if self.monitor.is_tripped() {
                    // A trip in this step discards the other agent's term too: PD only.
                    nu_l = [0.0; 3];
                    u_l = [0.0; 6];
                    u_x = None;
                    nu_x = None;
                    contributed = false;
                }
                let u_f = u_f.filter(|_| !self.monitor.is_tripped());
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
                if let Some(u_f) = u_f {
                    for (u, f) in out.u.iter_mut().zip(u_f) {
                        *u += f;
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
            if p.ramp_reels {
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
                let b = self.satellite_disturbance();
                let obs = satellite_policy_observation(&p.state, rf, d, o.observation, &b, bounds);
                let seen = &obs[..o.observation.dim(Role::Satellite)];
                if !self.envelope.admits(step, Role::Satellite, seen, d) {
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
    pub satellite_obs: Option<[f32; SATELLITE_OBS_MAX]>,
    /// How far a lost thruster's reallocation moved each tether's reference length [m].
    shortening: [Fast; 3],
    /// The flags prepare sets: an agent outside its envelope, a held deployment, a closed latch
    /// valve, a ridden axis.
    outside: u32,
    /// The fault detector made a tether-level detection (the command's flag).
    tether_faulty: bool,
    /// The same for the satellite (thrust) level.
    satellite_faulty: bool,
    /// The tether level flies PD and the ramp's steady voltage alone: the formation rides a
    /// lost thrust axis (`ride`), or a reel was found failing
    /// ([`super::faults::FaultDetector::reel_failing`]).
    ramp_reels: bool,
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
