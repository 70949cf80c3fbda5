//! The in-process simulation loop that puts the plant beside the control core, and the
//! recorder of its trace and report.
use std::io::Write;

use controller::{Controller, Reference};
use msgs::{Command, State};

use crate::closed_loop::report::{Report, ReportBuilder};
use crate::closed_loop::scenario::Scenario;
use crate::closed_loop::sensors::Sensors;
use crate::closed_loop::trace::{Row, TraceWriter};
use crate::plant::simulation::Simulation;

/// Where and how often a run is recorded.
pub struct Recorder<W: Write> {
    trace: Option<TraceWriter<W>>,
    every_steps: u64,
    report: ReportBuilder,
    reference: controller::ReferenceParams,
    /// The run flies the navigation filter: the trace has its estimate columns and the report
    /// its estimation error.
    estimated: bool,
}

impl<W: Write> Recorder<W> {
    /// Records into `trace` (if any) every `every_steps` steps; the report takes every step.
    pub fn new(
        scenario: &Scenario,
        trace: Option<W>,
        every_steps: u64,
    ) -> std::io::Result<Recorder<W>> {
        let estimated = scenario.estimator.is_some();
        let mut report = ReportBuilder::new(scenario.settle_time, scenario.dt);
        if estimated {
            report.with_estimation();
        }
        Ok(Recorder {
            trace: trace
                .map(|w| TraceWriter::with_estimate(w, estimated))
                .transpose()?,
            every_steps: every_steps.max(1),
            report,
            reference: scenario.reference_params(),
            estimated,
        })
    }

    /// Records the state at t_k (measured as it is) and the command answering it.
    pub fn record(
        &mut self,
        sim: &Simulation,
        state: &State,
        command: &Command,
    ) -> std::io::Result<()> {
        self.record_applied(sim, state, state, command, false)
    }

    /// Records the true state at t_k, what the sensors gave the controller (`measured`) and
    /// the command the plant applies over the period (after saturation, with the estimate the
    /// controller sent in it); `clipped` says the plant clipped it.
    pub fn record_applied(
        &mut self,
        sim: &Simulation,
        state: &State,
        measured: &State,
        command: &Command,
        clipped: bool,
    ) -> std::io::Result<()> {
        let reference = Reference::at(state.t, &self.reference);
        let tensions = sim.plant().tensions(&state.y);
        // The estimate of this step: a held or safe command carries none.
        let estimate = if self.estimated {
            Some(
                command
                    .estimated()
                    .filter(|_| command.answers_step == state.step)
                    .unwrap_or(&[f64::NAN; msgs::STATE_DIM]),
            )
        } else {
            None
        };
        let row = Row {
            state,
            tensions: &tensions,
            command,
            reference: &reference,
            measured,
            estimate,
        };
        let last = state.step >= sim.scenario().steps;
        self.report.add(&row, !last);
        if clipped && !last {
            self.report.count_clipped();
        }
        if let Some(t) = self.trace.as_mut() {
            if state.step.is_multiple_of(self.every_steps) || last {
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

/// Runs plant and control core side by side, step by step, no IPC. The controller sees the
/// state through the scenario's `[sensors]`; the plant applies its command through the
/// `[actuators]` limits; the recorder takes the true state and the applied command.
pub fn run_in_process<W: Write>(
    scenario: &Scenario,
    controller: &mut Controller,
    recorder: &mut Recorder<W>,
) -> Result<(), RunError> {
    let mut sim = Simulation::new(scenario.clone());
    let mut sensors = Sensors::new(scenario.sensors);
    let mut command = Command::ZERO;
    loop {
        let state = sim.state();
        let seen = sensors.observe(&state);
        controller
            .step(&seen, &mut command)
            .map_err(|source| RunError::Control {
                step: state.step,
                source,
            })?;
        let mut applied = command;
        let clipped = sim.saturate(&mut applied);
        recorder.record_applied(&sim, &state, &seen, &applied, clipped)?;
        if sim.is_done() {
            return Ok(());
        }
        sim.advance(&applied);
    }
}

/// Runs a scenario in-process with its own controller and returns the report (no trace).
pub fn report_of(scenario: &Scenario) -> Result<Report, RunError> {
    let mut c = Controller::new(scenario.controller_config());
    let mut rec = Recorder::<std::io::Sink>::new(scenario, None, 1)?;
    run_in_process(scenario, &mut c, &mut rec)?;
    Ok(rec.finish()?.0)
}
