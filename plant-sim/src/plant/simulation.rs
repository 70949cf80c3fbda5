//! The plant stepped one control period at a time.
use msgs::{Command, State, STATE_DIM};

use crate::closed_loop::scenario::Scenario;
use crate::plant::dynamics::{Input, Plant};
use crate::plant::integrate::rk4_step;

/// The plant of one scenario, at control step `k`.
#[derive(Debug, Clone)]
pub struct Simulation {
    scenario: Scenario,
    plant: Plant,
    y: [f64; STATE_DIM],
    k: u64,
}

impl Simulation {
    pub fn new(scenario: Scenario) -> Simulation {
        Simulation {
            plant: scenario.plant(),
            y: scenario.initial,
            k: 0,
            scenario,
        }
    }

    /// Places the plant at step `k` in state `y`, e.g. a training episode that starts at a
    /// random instant of the reference (Eqs. 22-23). The disturbances depend on the absolute
    /// time t_k = k dt, so the run from there is the one the scenario would fly; `k` may lie
    /// past the scenario's end only for callers that stop by themselves.
    pub fn restart_at(&mut self, k: u64, y: [f64; STATE_DIM]) {
        self.k = k;
        self.y = y;
    }

    /// The plant's state vector at t_k.
    pub fn y(&self) -> &[f64; STATE_DIM] {
        &self.y
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The current step index k.
    pub fn step_index(&self) -> u64 {
        self.k
    }

    /// True once the state at t = duration is reached.
    pub fn is_done(&self) -> bool {
        self.k >= self.scenario.steps
    }

    /// The state message at t_k (flag FINAL on the last one).
    pub fn state(&self) -> State {
        let mut s = State::new(self.k, self.scenario.time_of(self.k), self.y);
        if self.is_done() {
            s.flags |= msgs::state_flags::FINAL;
        }
        s
    }

    /// Tension magnitudes at the current state [N].
    pub fn tensions(&self) -> [f64; 3] {
        self.plant.tensions(&self.y)
    }

    /// Clips `command` to the scenario's `[actuators]` limits, as the plant applies it; true
    /// when a component was clipped. Without limits the command is left as it is.
    pub fn saturate(&self, command: &mut Command) -> bool {
        self.scenario.actuators.saturate(command)
    }

    /// Integrates over [t_k, t_k + dt) holding `command` (already saturated, [`Self::saturate`]),
    /// then k += 1.
    pub fn advance(&mut self, command: &Command) {
        let input = Input {
            nu: command.nu,
            u: command.u,
        };
        let t = self.scenario.time_of(self.k);
        self.y = rk4_step(
            &self.plant,
            t,
            self.scenario.dt,
            self.scenario.substeps,
            &self.y,
            &input,
        );
        self.k += 1;
    }
}
