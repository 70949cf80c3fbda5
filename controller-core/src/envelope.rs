//! The learned terms' operating envelope: a policy flies only where it was trained. The
//! baseline is the proven-stable part of Eq. (12); a learned term is an extrapolation outside
//! the states its training saw. So each agent's term disengages, and PD flies that level
//! alone, while
//!
//! - a component of its normalised observation (Eq. 13) leaves `[-margin, 1 + margin]` (the
//!   bounds in the policy file are the reference's ranges over the training horizon plus the
//!   termination margins, so this is "outside the training envelope" by construction), or
//! - its tracking error passes the training termination limit (Eqs. 20-21:
//!   `||l - l_d|| > 2 m`, `||r - r^d|| > 1 m`),
//!
//! and re-engages at the first step back inside. Unlike a monitor trip, an excursion is not a
//! fault of the policy and does not latch. What happened is kept for the report: the steps
//! outside, the number of exits, and the first exit with its reason.
use msgs::policy::Role;

use super::math::{Fast, Real};
use super::reference::Deviation;

/// Where the learned terms may fly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EnvelopeConfig {
    /// How far beyond [0, 1] a normalised observation component may go, as a share of its
    /// range (0.1: 10 % beyond the training bounds).
    pub obs_margin: f32,
    /// `||l - l_d||` above which the tether term disengages [m] (Eq. 20's limit).
    pub tether_limit: Real,
    /// `||r - r^d||` above which the satellite term disengages [m] (Eq. 21's limit).
    pub satellite_limit: Real,
}

impl Default for EnvelopeConfig {
    fn default() -> Self {
        EnvelopeConfig {
            obs_margin: 0.1,
            tether_limit: 2.0,
            satellite_limit: 1.0,
        }
    }
}

/// Why a learned term is outside its envelope.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Excursion {
    /// Normalised observation component `index` is `value` (outside `[-margin, 1 + margin]`).
    Observation { index: usize, value: f32 },
    /// The tracking error norm is `value`, above `limit` [m].
    Error { value: Real, limit: Real },
}

/// The first exit of a run: the step, the agent and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Exit {
    pub step: u64,
    pub agent: Role,
    pub why: Excursion,
}

impl core::fmt::Display for Exit {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.why {
            Excursion::Observation { index, value } => write!(
                f,
                "step {}: {} observation {index} normalised to {value}, outside the policy's \
                 training bounds; PD flies that level alone until it is back",
                self.step, self.agent
            ),
            Excursion::Error { value, limit } => write!(
                f,
                "step {}: {} tracking error {value:.3} m above the {limit} m training limit; PD \
                 flies that level alone until it is back",
                self.step, self.agent
            ),
        }
    }
}

/// Per-agent envelope state and what happened so far.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Envelope {
    config: EnvelopeConfig,
    outside: [bool; 2],
    steps_outside: [u64; 2],
    exits: [u64; 2],
    first_exit: Option<Exit>,
}

fn slot(agent: Role) -> usize {
    match agent {
        Role::Tether => 0,
        Role::Satellite => 1,
    }
}

impl Envelope {
    pub fn new(config: EnvelopeConfig) -> Envelope {
        Envelope {
            config,
            outside: [false; 2],
            steps_outside: [0; 2],
            exits: [0; 2],
            first_exit: None,
        }
    }

    pub fn config(&self) -> &EnvelopeConfig {
        &self.config
    }

    /// Whether `agent`'s term may fly at `step` with normalised observation `obs`; updates
    /// the record. Call once per agent with a policy, every step.
    pub fn admits(&mut self, step: u64, agent: Role, obs: &[f32], d: &Deviation) -> bool {
        let why = self.excursion(agent, obs, d);
        let k = slot(agent);
        match why {
            None => {
                self.outside[k] = false;
                true
            }
            Some(why) => {
                if !self.outside[k] {
                    self.exits[k] += 1;
                    if self.first_exit.is_none() {
                        self.first_exit = Some(Exit { step, agent, why });
                    }
                }
                self.outside[k] = true;
                self.steps_outside[k] += 1;
                false
            }
        }
    }

    fn excursion(&self, agent: Role, obs: &[f32], d: &Deviation) -> Option<Excursion> {
        let m = self.config.obs_margin;
        if let Some((index, &value)) = obs
            .iter()
            .enumerate()
            .find(|(_, v)| !(**v >= -m && **v <= 1.0 + m))
        {
            return Some(Excursion::Observation { index, value });
        }
        let (sq, limit) = match agent {
            Role::Tether => (
                d.length.iter().map(|&e| e * e).sum::<Fast>(),
                self.config.tether_limit,
            ),
            Role::Satellite => (
                d.position.iter().map(|&e| e * e).sum::<Fast>(),
                self.config.satellite_limit,
            ),
        };
        if sq > (limit * limit) as Fast {
            return Some(Excursion::Error {
                value: libm::sqrt(sq as Real),
                limit,
            });
        }
        None
    }

    /// Whether `agent`'s term was outside at the last step checked.
    pub fn is_outside(&self, agent: Role) -> bool {
        self.outside[slot(agent)]
    }

    /// Steps `agent`'s term spent outside.
    pub fn steps_outside(&self, agent: Role) -> u64 {
        self.steps_outside[slot(agent)]
    }

    /// How often `agent`'s term left the envelope.
    pub fn exits(&self, agent: Role) -> u64 {
        self.exits[slot(agent)]
    }

    /// The first exit of any agent.
    pub fn first_exit(&self) -> Option<Exit> {
        self.first_exit
    }

    /// Forgets the record and the current state (a new policy, a new run).
    pub fn reset(&mut self) {
        *self = Envelope::new(self.config);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::{Reference, ReferenceParams};
    use msgs::State;

    #[test]
    fn an_agent_leaves_on_an_observation_or_an_error_and_comes_back() {
        let rf = Reference::at(20.0, &ReferenceParams::default());
        let on_ref = State::new(2000, 20.0, rf.as_state());
        let mut e = Envelope::new(EnvelopeConfig::default());
        assert!(e.admits(
            2000,
            Role::Tether,
            &[0.5, 1.05, -0.05],
            &Deviation::of(&on_ref, &rf)
        ));
        assert!(!e.admits(
            2001,
            Role::Tether,
            &[0.5, 1.2, 0.0],
            &Deviation::of(&on_ref, &rf)
        ));
        assert!(!e.admits(
            2002,
            Role::Tether,
            &[f32::NAN, 0.5, 0.0],
            &Deviation::of(&on_ref, &rf)
        ));
        assert!(e.is_outside(Role::Tether));
        assert!(e.admits(2003, Role::Tether, &[0.5; 3], &Deviation::of(&on_ref, &rf)));
        assert_eq!(
            (e.exits(Role::Tether), e.steps_outside(Role::Tether)),
            (1, 2)
        );
        assert_eq!(
            e.first_exit().unwrap().to_string(),
            "step 2001: tether observation 1 normalised to 1.2, outside the policy's training \
             bounds; PD flies that level alone until it is back"
        );
        let mut y = rf.as_state();
        y[0] += 0.8;
        y[1] += 0.8;
        let off = State::new(2004, 20.0, y);
        assert!(!e.admits(2004, Role::Satellite, &[0.5; 6], &Deviation::of(&off, &rf)));
        assert!(e.admits(2004, Role::Tether, &[0.5; 3], &Deviation::of(&off, &rf)));
        assert_eq!(e.exits(Role::Satellite), 1);
        e.reset();
        assert_eq!(e.first_exit(), None);
    }
}
