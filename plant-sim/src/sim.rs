//! The plant stepped one control period at a time, and the in-process simulation loop that puts
//! it beside the control core.
use std::io::Write;

use controller::{Controller, Reference};
use msgs::{Command, State, STATE_DIM};

use crate::dynamics::{Input, Plant};
use crate::integrate::rk4_step;
use crate::report::{Report, ReportBuilder};
use crate::scenario::Scenario;
use crate::trace::{Row, TraceWriter};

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

    /// Integrates over [t_k, t_k + dt) holding `command`, then k += 1.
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

/// Where and how often a run is recorded.
pub struct Recorder<W: Write> {
    trace: Option<TraceWriter<W>>,
    every_steps: u64,
    report: ReportBuilder,
    reference: controller::ReferenceParams,
}

impl<W: Write> Recorder<W> {
    /// Records into `trace` (if any) every `every_steps` steps; the report takes every step.
    pub fn new(
        scenario: &Scenario,
        trace: Option<W>,
        every_steps: u64,
    ) -> std::io::Result<Recorder<W>> {
        Ok(Recorder {
            trace: trace.map(TraceWriter::new).transpose()?,
            every_steps: every_steps.max(1),
            report: ReportBuilder::new(scenario.settle_time, scenario.dt),
            reference: scenario.reference_params(),
        })
    }

    /// Records the state at t_k and the command answering it.
    pub fn record(
        &mut self,
        sim: &Simulation,
        state: &State,
        command: &Command,
    ) -> std::io::Result<()> {
        let reference = Reference::at(state.t, &self.reference);
        let tensions = sim.plant().tensions(&state.y);
        let row = Row {
            state,
            tensions: &tensions,
            command,
            reference: &reference,
        };
        let last = state.step >= sim.scenario().steps;
        self.report.add(&row, !last);
        if let Some(t) = self.trace.as_mut() {
            if state.step % self.every_steps == 0 || last {
                t.write(&row)?;
            }
        }
        Ok(())
    }

    /// Flushes the trace and returns the report.
    pub fn finish(self) -> std::io::Result<(Report, Option<W>)> {
        let sink = self.trace.map(TraceWriter::finish).transpose()?;
        Ok((self.report.finish(), sink))
    }
}

/// Why an in-process run stopped early.
#[derive(Debug)]
pub enum RunError {
    /// The control core refused a state (it diverged).
    Control {
        step: u64,
        source: controller::StepError,
    },
    /// The trace could not be written.
    Io(std::io::Error),
}

impl std::fmt::Display for RunError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            RunError::Control { step, source } => write!(f, "control step {step} failed: {source}"),
            RunError::Io(e) => write!(f, "writing the trace failed: {e}"),
        }
    }
}

impl std::error::Error for RunError {}

impl From<std::io::Error> for RunError {
    fn from(e: std::io::Error) -> Self {
        RunError::Io(e)
    }
}

/// Runs plant and control core side by side, step by step, no IPC.
pub fn run_in_process<W: Write>(
    scenario: &Scenario,
    controller: &mut Controller,
    recorder: &mut Recorder<W>,
) -> Result<(), RunError> {
    let mut sim = Simulation::new(scenario.clone());
    let mut command = Command::ZERO;
    loop {
        let state = sim.state();
        controller
            .step(&state, &mut command)
            .map_err(|source| RunError::Control {
                step: state.step,
                source,
            })?;
        recorder.record(&sim, &state, &command)?;
        if sim.is_done() {
            return Ok(());
        }
        sim.advance(&command);
    }
}

/// Runs a scenario in-process with its own controller and returns the report (no trace).
pub fn report_of(scenario: &Scenario) -> Result<Report, RunError> {
    let mut c = Controller::new(scenario.controller_config());
    let mut rec = Recorder::<std::io::Sink>::new(scenario, None, 1)?;
    run_in_process(scenario, &mut c, &mut rec)?;
    Ok(rec.finish()?.0)
}
