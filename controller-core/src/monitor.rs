//! The safety monitor: a policy output that is not finite, that stays saturated longer than a
//! set number of steps, or that chatters (flips sign at high amplitude on most steps of a
//! window: a bang-bang effort just under saturation, which no trained policy flies), or a
//! learned term whose running effort passes a bound set from PD's (see [`MonitorConfig`]),
//! drops the controller to PD only until a new policy is activated (or [`Monitor::reset`]).
//! The trip (step and reason) is kept for the trace and the report. Allocation-free, `no_std`.
use msgs::policy::Role;

use super::math::{Fast, Real};
use super::policy::SATURATION_LEVEL;

/// An output counts toward chatter when it and the same output one step earlier are both at
/// least this far out (of the tanh range, 1) and of opposite signs.
pub const CHATTER_LEVEL: f32 = 0.9;
/// The window chatter is judged over [steps]: 1 s at the 10 ms control period.
pub const CHATTER_WINDOW: u32 = 100;
/// Most policy outputs the monitor tracks (the satellite policy's 6).
const MAX_OUTPUTS: usize = 6;
/// The running effort's time constant [steps]: 1 s at the 10 ms control period. The effort is
/// the exponentially weighted mean of ||learned term||^2 with weight 1 / EFFORT_STEPS per step,
/// and its square root (an RMS) is judged against the bound.
pub const EFFORT_STEPS: u32 = 100;
/// PD's peak running effort (the same RMS, [`EFFORT_STEPS`]) on the shipped deployment
/// (`scenarios/deployment.toml`, `plant-sim simulate --pd-only`): the reel voltages nu_b
/// [V], reached at t = 37 s.
pub const PD_TETHER_EFFORT: f64 = 9.79;
/// The same for PD's thrust u_b [m/s^2], reached at t = 1.2 s (the initial transient).
pub const PD_SATELLITE_EFFORT: f64 = 1.20;
/// The default bounds are this many times PD's peak effort. The shipped tether policy carries
/// most of the reel work itself (its peak running effort on the shipped deployment is 9.84 V,
/// PD's own peak), so the bound leaves it a quarter more; a term held at the +-8 V clamp
/// (13.9 V) passes it.
pub const EFFORT_MARGIN: f64 = 1.25;

/// When the monitor trips.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MonitorConfig {
    /// Consecutive steps an agent may keep any output saturated (|tanh output| >=
    /// [`SATURATION_LEVEL`], i.e. the action at its bound); one more trips the monitor.
    pub max_saturated_steps: u32,
    /// Bound on the tether policy's running effort, the RMS of ||nu_l|| [V] over
    /// [`EFFORT_STEPS`]; default [`EFFORT_MARGIN`] x [`PD_TETHER_EFFORT`]: the learned term
    /// may spend a quarter more than PD needs at its peak on the shipped deployment, never
    /// more. Infinite: off.
    pub max_tether_effort: f64,
    /// The same for the satellite policy's ||u_l|| [m/s^2]; off (infinite) by default: the
    /// shipped satellite policy (gains law) passes [`EFFORT_MARGIN`] x [`PD_SATELLITE_EFFORT`]
    /// where the plant's thrust saturates far below the law's range (1.504 m/s^2 at step 142
    /// of `tests/scenarios/noisy.toml`, max_thrust 0.05), and PD alone fails there; a bang-bang
    /// satellite term trips the chatter check.
    pub max_satellite_effort: f64,
}

impl MonitorConfig {
    /// A monitor that allows saturation for `seconds` at control period `dt` [s].
    pub fn from_seconds(seconds: f64, dt: f64) -> MonitorConfig {
        let steps = if seconds.is_finite() && dt > 0.0 {
            libm::round(seconds / dt).clamp(0.0, u32::MAX as f64) as u32
        } else {
            0
        };
        MonitorConfig {
            max_saturated_steps: steps,
            ..MonitorConfig::default()
        }
    }

    /// The bound on `agent`'s running effort.
    pub fn max_effort(&self, agent: Role) -> f64 {
        match agent {
            Role::Tether => self.max_tether_effort,
            Role::Satellite => self.max_satellite_effort,
        }
    }
}

impl Default for MonitorConfig {
    /// 100 steps (1 s at the 10 ms control period) of saturation; the effort bounds at
    /// [`EFFORT_MARGIN`] x PD's peak effort on the shipped deployment.
    fn default() -> Self {
        MonitorConfig {
            max_saturated_steps: 100,
            max_tether_effort: EFFORT_MARGIN * PD_TETHER_EFFORT,
            max_satellite_effort: f64::INFINITY,
        }
    }
}

/// Why the monitor tripped.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TripReason {
    /// An output of `agent`'s policy was NaN or infinite.
    NonFinite { agent: Role, output: usize },
    /// An output of `agent`'s policy stayed saturated for `steps` consecutive steps.
    Saturated {
        agent: Role,
        output: usize,
        steps: u32,
    },
    /// `agent`'s policy output `output` flipped sign at high amplitude ([`CHATTER_LEVEL`]) on
    /// `flips` of the last `steps` steps (more than half): bang-bang chatter.
    Chatter {
        agent: Role,
        output: usize,
        flips: u32,
        steps: u32,
    },
    /// `agent`'s learned term ran at `effort` (RMS over [`EFFORT_STEPS`], V or m/s^2), above
    /// the bound `bound`.
    Effort {
        agent: Role,
        effort: f64,
        bound: f64,
    },
}

/// A trip: the step whose command fell back to PD first, and why.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Trip {
    pub step: u64,
    pub reason: TripReason,
}

impl core::fmt::Display for Trip {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self.reason {
            TripReason::NonFinite { agent, output } => write!(
                f,
                "safety monitor tripped at step {}: {agent} policy output {output} is not finite; \
                 running PD only",
                self.step
            ),
            TripReason::Saturated {
                agent,
                output,
                steps,
            } => write!(
                f,
                "safety monitor tripped at step {}: {agent} policy output {output} saturated for \
                 {steps} steps; running PD only",
                self.step
            ),
            TripReason::Chatter {
                agent,
                output,
                flips,
                steps,
            } => write!(
                f,
                "safety monitor tripped at step {}: {agent} policy output {output} chattered, its \
                 sign flipping at |y| >= {CHATTER_LEVEL} on {flips} of {steps} steps; running PD \
                 only",
                self.step
            ),
            TripReason::Effort {
                agent,
                effort,
                bound,
            } => {
                let unit = match agent {
                    Role::Tether => "V",
                    Role::Satellite => "m/s^2",
                };
                write!(
                    f,
                    "safety monitor tripped at step {}: the {agent} policy's learned term ran at \
                     {effort:.3} {unit} RMS over the last {EFFORT_STEPS} steps, above the bound \
                     {bound:.3} {unit} (by default {EFFORT_MARGIN} x PD's peak effort on the \
                     shipped deployment); running PD only",
                    self.step
                )
            }
        }
    }
}

/// Watches the policies' outputs, step by step.
#[derive(Debug, Clone, PartialEq)]
pub struct Monitor {
    config: MonitorConfig,
    /// Consecutive saturated steps per agent (tether, satellite) and the output that saturated.
    saturated: [(u32, usize); 2],
    /// Per agent: chatter over the current window.
    chatter: [Chatter; 2],
    /// Per agent: the running mean of ||learned term||^2 ([`EFFORT_STEPS`]).
    /// The running mean of ||term||^2 per agent, in [`Fast`] like the terms' laws.
    effort: [Fast; 2],
    trip: Option<Trip>,
}

/// One agent's chatter count over the current window of [`CHATTER_WINDOW`] steps.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Chatter {
    /// The outputs one step earlier (0 before the first).
    last: [f32; MAX_OUTPUTS],
    /// Steps of the window so far.
    steps: u32,
    /// Per output, the steps of the window on which it flipped at high amplitude.
    flips: [u32; MAX_OUTPUTS],
}

impl Chatter {
    const NEW: Chatter = Chatter {
        last: [0.0; MAX_OUTPUTS],
        steps: 0,
        flips: [0; MAX_OUTPUTS],
    };

    /// Adds a step's outputs; at the end of a window returns the output that flipped on more
    /// than half of its steps (and how often), and starts the next window.
    fn add(&mut self, y: &[f32]) -> Option<(usize, u32, u32)> {
        for (k, &v) in y.iter().enumerate().take(MAX_OUTPUTS) {
            let w = self.last[k];
            if v.abs() >= CHATTER_LEVEL && w.abs() >= CHATTER_LEVEL && (v > 0.0) != (w > 0.0) {
                self.flips[k] += 1;
            }
            self.last[k] = v;
        }
        self.steps += 1;
        if self.steps < CHATTER_WINDOW {
            return None;
        }
        let worst = (0..MAX_OUTPUTS).max_by_key(|&k| self.flips[k]).unwrap_or(0);
        let found =
            (2 * self.flips[worst] > self.steps).then_some((worst, self.flips[worst], self.steps));
        self.steps = 0;
        self.flips = [0; MAX_OUTPUTS];
        found
    }
}

fn slot(agent: Role) -> usize {
    match agent {
        Role::Tether => 0,
        Role::Satellite => 1,
    }
}

impl Monitor {
    pub fn new(config: MonitorConfig) -> Monitor {
        Monitor {
            config,
            saturated: [(0, 0); 2],
            chatter: [Chatter::NEW; 2],
            effort: [0.0; 2],
            trip: None,
        }
    }

    pub fn config(&self) -> &MonitorConfig {
        &self.config
    }

    /// The trip, if the monitor holds the controller at PD only.
    pub fn trip(&self) -> Option<&Trip> {
        self.trip.as_ref()
    }

    /// True while the controller runs PD only because of a trip.
    pub fn is_tripped(&self) -> bool {
        self.trip.is_some()
    }

    /// Clears a trip and the saturation counts (a new policy was activated).
    pub fn reset(&mut self) {
        self.saturated = [(0, 0); 2];
        self.chatter = [Chatter::NEW; 2];
        self.effort = [0.0; 2];
        self.trip = None;
    }

    /// `agent`'s running effort: the RMS of its learned term over [`EFFORT_STEPS`].
    pub fn effort(&self, agent: Role) -> f64 {
        libm::sqrt(self.effort[slot(agent)] as Real)
    }

    /// Adds `agent`'s learned term `term` (nu_l [V] or u_l [m/s^2], as it would fly) at `step`
    /// to its running effort; returns false (and records the trip) when the effort passes the
    /// bound, so the term must not fly. The policy's outputs passed [`Monitor::check`] (or
    /// [`Monitor::check_finite`]) first.
    pub fn check_effort(&mut self, step: u64, agent: Role, term: &[f64]) -> bool {
        if self.trip.is_some() {
            return false;
        }
        let e = &mut self.effort[slot(agent)];
        let sq: Fast = term.iter().map(|&v| v as Fast * v as Fast).sum();
        *e += (sq - *e) / EFFORT_STEPS as Fast;
        let bound = self.config.max_effort(agent);
        // Well under the bound the RMS cannot pass it: `e <= b^2 (1 - 4 eps)`, as computed,
        // puts sqrt(e) below b(1 - eps), so the rounded root is at most b. Then the square root
        // (in software on the Cortex-M4F, hundreds of instructions) is not taken; otherwise
        // the decision is the root's, as always. A NaN fails the `<=`.
        let b = bound as Fast;
        if *e <= b * b * (1.0 - 4.0 * Fast::EPSILON) {
            return true;
        }
        let effort = libm::sqrt(*e as Real);
        // A non-finite effort cannot come from finite outputs, but it never flies either.
        if effort.is_nan() || effort > bound {
            self.trip = Some(Trip {
                step,
                reason: TripReason::Effort {
                    agent,
                    effort,
                    bound,
                },
            });
            return false;
        }
        true
    }

    /// [`Monitor::check`] for a policy under the gains law (`msgs::policy::Law::Gains`): only
    /// a non-finite output trips. A gain at its bound is a validated, bounded choice (the
    /// learned term it gives is clamped to the paper's range), not a policy stuck at its
    /// limit, so saturation is not counted.
    pub fn check_finite(&mut self, step: u64, agent: Role, y: &[f32]) -> bool {
        if self.trip.is_some() {
            return false;
        }
        self.saturated[slot(agent)] = (0, 0);
        if let Some(output) = y.iter().position(|v| !v.is_finite()) {
            self.trip = Some(Trip {
                step,
                reason: TripReason::NonFinite { agent, output },
            });
            return false;
        }
        true
    }

    /// Checks `agent`'s tanh outputs `y` at `step`; returns false (and records the trip) when
    /// the output must not be used.
    pub fn check(&mut self, step: u64, agent: Role, y: &[f32]) -> bool {
        if self.trip.is_some() {
            return false;
        }
        if let Some(output) = y.iter().position(|v| !v.is_finite()) {
            self.trip = Some(Trip {
                step,
                reason: TripReason::NonFinite { agent, output },
            });
            return false;
        }
        let s = &mut self.saturated[slot(agent)];
        match y.iter().position(|v| v.abs() >= SATURATION_LEVEL) {
            Some(output) => {
                s.0 = s.0.saturating_add(1);
                s.1 = output;
            }
            None => *s = (0, 0),
        }
        if s.0 > self.config.max_saturated_steps {
            self.trip = Some(Trip {
                step,
                reason: TripReason::Saturated {
                    agent,
                    output: s.1,
                    steps: s.0,
                },
            });
            return false;
        }
        if let Some((output, flips, steps)) = self.chatter[slot(agent)].add(y) {
            self.trip = Some(Trip {
                step,
                reason: TripReason::Chatter {
                    agent,
                    output,
                    flips,
                    steps,
                },
            });
            return false;
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_non_finite_output_trips_at_once_and_stays_tripped() {
        let mut m = Monitor::new(MonitorConfig::default());
        assert!(m.check(7, Role::Tether, &[0.1, 0.2, 0.3]));
        assert!(!m.check(8, Role::Satellite, &[0.0, f32::NAN, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(
            m.trip().unwrap().to_string(),
            "safety monitor tripped at step 8: satellite policy output 1 is not finite; running \
             PD only"
        );
        assert!(!m.check(9, Role::Tether, &[0.1, 0.2, 0.3]));
        m.reset();
        assert!(m.check(10, Role::Tether, &[0.1, 0.2, 0.3]));
    }

    #[test]
    fn saturation_trips_only_after_the_allowed_steps_in_a_row() {
        let mut m = Monitor::new(MonitorConfig::from_seconds(0.05, 0.01));
        assert_eq!(m.config().max_saturated_steps, 5);
        // Saturated 5 steps, then a clean step resets the count.
        for k in 0..5 {
            assert!(m.check(k, Role::Tether, &[0.0, -0.995, 0.0]));
        }
        assert!(m.check(5, Role::Tether, &[0.0, 0.5, 0.0]));
        for k in 6..11 {
            assert!(m.check(k, Role::Tether, &[0.0, 0.0, 1.0]));
            // A gain-law policy at its bound is not counted, but it still trips on NaN below.
            assert!(m.check_finite(k, Role::Satellite, &[1.0; 6]));
        }
        // The sixth saturated step in a row trips.
        assert!(!m.check(11, Role::Tether, &[0.0, 0.0, 1.0]));
        assert_eq!(
            m.trip().unwrap().to_string(),
            "safety monitor tripped at step 11: tether policy output 2 saturated for 6 steps; \
             running PD only"
        );
    }

    #[test]
    fn bang_bang_chatter_just_under_saturation_trips_and_a_smooth_or_small_output_does_not() {
        let mut m = Monitor::new(MonitorConfig::default());
        // A satellite output flipping +-0.985 (under the saturation level) every step.
        let w = CHATTER_WINDOW as u64;
        for k in 0..w - 1 {
            let v = if k % 2 == 0 { 0.985 } else { -0.985 };
            assert!(m.check(k, Role::Satellite, &[0.1, v, 0.0, 0.0, 0.0, 0.0]));
        }
        assert!(!m.check(w - 1, Role::Satellite, &[0.1, -0.985, 0.0, 0.0, 0.0, 0.0]));
        assert_eq!(
            m.trip().unwrap().to_string(),
            format!(
                "safety monitor tripped at step {}: satellite policy output 1 chattered, its sign \
                 flipping at |y| >= 0.9 on 99 of 100 steps; running PD only",
                w - 1
            )
        );
        // The same flips at a small amplitude, or a large output that flips on less than half
        // of the steps, fly on (the effort bound is off here: only chatter is judged).
        for (amp, period) in [(0.5f32, 1u64), (0.985, 3)] {
            let mut m = Monitor::new(MonitorConfig::default());
            for k in 0..10 * w {
                let v = if (k / period) % 2 == 0 { amp } else { -amp };
                assert!(
                    m.check(k, Role::Tether, &[v, 0.0, 0.0]),
                    "{amp} {period} {k}"
                );
            }
        }
    }

    #[test]
    fn a_learned_term_whose_running_effort_passes_pds_trips_and_one_within_it_does_not() {
        let d = MonitorConfig::default();
        assert_eq!(d.max_tether_effort, 1.25 * PD_TETHER_EFFORT);
        assert_eq!(d.max_satellite_effort, f64::INFINITY);
        // A tether feed-forward holding 8 V on every reel (13.9 V RMS) passes the 12.24 V
        // bound after about 1.5 time constants: the mean square 192 (1 - 0.99^n) passes
        // 12.24^2 = 149.8 at n = 151.
        let mut m = Monitor::new(d);
        let held = [8.0; 3];
        let mut k = 0;
        while m.check_effort(k, Role::Tether, &held) {
            k += 1;
            assert!(k < 1000, "never tripped");
        }
        assert!((145..155).contains(&k), "{k}");
        assert_eq!(
            m.trip().unwrap().to_string(),
            format!(
                "safety monitor tripped at step {k}: the tether policy's learned term ran at \
                 {:.3} V RMS over the last 100 steps, above the bound 12.237 V (by default 1.25 \
                 x PD's peak effort on the shipped deployment); running PD only",
                m.effort(Role::Tether)
            )
        );
        assert!(m.effort(Role::Tether) > d.max_tether_effort);
        // Tripped: nothing flies until a reset.
        assert!(!m.check_effort(69, Role::Satellite, &[0.0; 6]));
        m.reset();
        assert_eq!(m.effort(Role::Tether), 0.0);
        // A satellite term at 0.985 of its range on every axis, flipping sign each step (the
        // chatter the saturation count misses), trips a satellite bound of 1.25 x PD's peak
        // effort too; a term at PD's peak level held for ten time constants does not.
        let d = MonitorConfig {
            max_satellite_effort: EFFORT_MARGIN * PD_SATELLITE_EFFORT,
            ..d
        };
        let mut m = Monitor::new(d);
        let tripped = (0..1000u64).find(|&k| {
            let v = if k % 2 == 0 { 0.985 } else { -0.985 };
            !m.check_effort(k, Role::Satellite, &[v; 6])
        });
        assert!(tripped.is_some_and(|k| k < 200), "{tripped:?}");
        let mut m = Monitor::new(d);
        let at_pd = PD_SATELLITE_EFFORT / 6f64.sqrt();
        for k in 0..10 * EFFORT_STEPS as u64 {
            assert!(m.check_effort(k, Role::Satellite, &[at_pd; 6]), "{k}");
        }
        assert!(m.effort(Role::Satellite) < PD_SATELLITE_EFFORT);
        // An infinite bound turns the check off.
        let mut m = Monitor::new(MonitorConfig {
            max_tether_effort: f64::INFINITY,
            ..d
        });
        assert!((0..1000).all(|k| m.check_effort(k, Role::Tether, &held)));
    }
}
