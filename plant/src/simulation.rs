//! The plant stepped one control period at a time.
use msgs::{command_flags, layout, Command, State, STATE_DIM};

use crate::actuators::ActuatorLimits;
use crate::dynamics::{Input, Plant};
use crate::faults::Fault;
use crate::integrate::rk4_step;

/// What the plant of one run is made of: the dynamics, where they start, how a control period
/// is integrated, how long the run lasts and what the actuators saturate at. A scenario gives
/// one (`Scenario::plant_setup`); nothing here knows the controller.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlantSetup {
    pub plant: Plant,
    /// The state at t = 0.
    pub initial: [f64; STATE_DIM],
    /// Control period [s]; t_k = k dt.
    pub dt: f64,
    /// RK4 steps per control period.
    pub substeps: u32,
    /// Control periods in the run: the state at t = steps dt is the last one.
    pub steps: u64,
    /// Saturation applied to every command.
    pub actuators: ActuatorLimits,
    /// A fault from a time on (`[faults]`), applied to the command and the plant.
    pub fault: Option<Fault>,
}

impl PlantSetup {
    /// t_k = k dt, as a product (never accumulated).
    pub fn time_of(&self, step: u64) -> f64 {
        step as f64 * self.dt
    }
}

/// The plant of one run, at control step `k`.
#[derive(Debug, Clone)]
pub struct Simulation {
    setup: PlantSetup,
    y: [f64; STATE_DIM],
    k: u64,
    /// The latch valves closed so far (`command_flags::VALVES_CLOSED` bits), with
    /// `actuators.latch_valves`.
    valves_closed: u32,
}

impl Simulation {
    pub fn new(setup: PlantSetup) -> Simulation {
        Simulation {
            y: setup.initial,
            k: 0,
            valves_closed: 0,
            setup,
        }
    }

    /// Places the plant at step `k` in state `y`, e.g. a training episode that starts at a
    /// random instant of the reference (Eqs. 22-23). The disturbances depend on the absolute
    /// time t_k = k dt, so the run from there is the one the setup would fly; `k` may lie
    /// past the run's end only for callers that stop by themselves.
    pub fn restart_at(&mut self, k: u64, y: [f64; STATE_DIM]) {
        self.k = k;
        self.y = y;
    }

    /// The plant's state vector at t_k.
    pub fn y(&self) -> &[f64; STATE_DIM] {
        &self.y
    }

    pub fn setup(&self) -> &PlantSetup {
        &self.setup
    }

    pub fn plant(&self) -> &Plant {
        &self.setup.plant
    }

    /// The current step index k.
    pub fn step_index(&self) -> u64 {
        self.k
    }

    /// True once the state at t = duration is reached.
    pub fn is_done(&self) -> bool {
        self.k >= self.setup.steps
    }

    /// The state message at t_k (flag FINAL on the last one).
    pub fn state(&self) -> State {
        let mut s = State::new(self.k, self.setup.time_of(self.k), self.y);
        if self.is_done() {
            s.flags |= msgs::state_flags::FINAL;
        }
        s
    }

    /// Tension magnitudes at the current state [N].
    pub fn tensions(&self) -> [f64; 3] {
        self.setup.plant.tensions(&self.y)
    }

    /// Clips `command` to the actuator limits, as the plant applies it; true when a
    /// component was clipped. Without limits the command is left as it is.
    pub fn saturate(&self, command: &mut Command) -> bool {
        self.setup.actuators.saturate(command)
    }

    /// What the actuators deliver over [t_k, t_k + dt) for `command`: clipped to the actuator
    /// limits ([`Self::saturate`]), then changed by an active thruster fault; a reel fault takes
    /// effect in the plant from its time on (a jammed reel's speed is set to 0 here). With
    /// latch valves (`actuators.latch_valves`), a valve the command closes stays closed, and
    /// its axis delivers 0 from this period on, stuck or not. Returns whether the limits
    /// clipped a component (a fault's or a valve's change is not a clip).
    pub fn actuate(&mut self, command: &mut Command) -> bool {
        let clipped = self.saturate(command);
        if let Some(f) = self.setup.fault {
            let t = self.setup.time_of(self.k);
            f.apply_to_command(t, command);
            self.setup.plant.torque_scale = f.torque_scale(t);
            if let Some(j) = f.jammed_reel(t) {
                self.y[layout::REEL_SPEED + j] = 0.0;
            }
        }
        if self.setup.actuators.latch_valves {
            self.valves_closed |= command.flags & command_flags::VALVES_CLOSED;
            for (k, u) in command.u.iter_mut().enumerate() {
                if self.valves_closed & command_flags::valve_closed(k) != 0 {
                    *u = 0.0;
                }
            }
        }
        clipped
    }

    /// The latch valves closed so far, by thrust axis (all open without
    /// `actuators.latch_valves`).
    pub fn valves_closed(&self) -> [bool; 6] {
        std::array::from_fn(|k| self.valves_closed & command_flags::valve_closed(k) != 0)
    }

    /// The run's fault, if any.
    pub fn fault(&self) -> Option<&Fault> {
        self.setup.fault.as_ref()
    }

    /// Integrates over [t_k, t_k + dt) holding `command` (as the actuators deliver it,
    /// [`Self::actuate`]), then k += 1.
    pub fn advance(&mut self, command: &Command) {
        let input = Input {
            nu: command.nu,
            u: command.u,
        };
        let t = self.setup.time_of(self.k);
        self.y = rk4_step(
            &self.setup.plant,
            t,
            self.setup.dt,
            self.setup.substeps,
            &self.y,
            &input,
        );
        self.k += 1;
    }
}
