//! The safety monitor: a policy output that is not finite, or that stays saturated longer than a
//! set number of steps, drops the controller to PD only until a new policy is activated (or
//! [`Monitor::reset`]). The trip (step and reason) is kept for the trace and the report.
use msgs::policy::Role;

use super::policy::SATURATION_LEVEL;

/// When the monitor trips.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MonitorConfig {
    /// Consecutive steps an agent may keep any output saturated (|tanh output| >=
    /// [`SATURATION_LEVEL`], i.e. the action at its bound); one more trips the monitor.
    pub max_saturated_steps: u32,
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
        }
    }
}

impl Default for MonitorConfig {
    /// 100 steps: 1 s at the 10 ms control period.
    fn default() -> Self {
        MonitorConfig {
            max_saturated_steps: 100,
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
        }
    }
}

/// Watches the policies' outputs, step by step.
#[derive(Debug, Clone, PartialEq)]
pub struct Monitor {
    config: MonitorConfig,
    /// Consecutive saturated steps per agent (tether, satellite) and the output that saturated.
    saturated: [(u32, usize); 2],
    trip: Option<Trip>,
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
        self.trip = None;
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
}
