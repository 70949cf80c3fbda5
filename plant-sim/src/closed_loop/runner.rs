//! The in-process simulation loop that puts the plant beside the control core, and the
//! recorder of its trace and report.
use std::io::Write;

use controller::Reference;
use msgs::{Command, State};

use crate::closed_loop::control::ControlStep;
use crate::closed_loop::period::{ClosedLoop, Pilot};
use crate::closed_loop::report::{Report, ReportBuilder};
use crate::closed_loop::runlog::{RunLog, Stamps};
use crate::closed_loop::scenario::Scenario;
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
    /// The MCAP log and the live view, when the run writes or serves them.
    log: Option<RunLog>,
    /// The reference the controller holds once a command says `DEPLOYMENT_HELD` (the triangle
    /// and the tethers' length): the run is judged against it from then on.
    held: Option<(controller::ReferenceParams, f64)>,
    /// The orbit axis the formation rides the common disturbance along, once a command says
    /// so (`command_flags::RIDES`): the run is judged against the ridden reference from then on.
    rides: Option<usize>,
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
        if let Some(f) = &scenario.faults {
            report.with_fault(f);
        }
        Ok(Recorder {
            trace: trace
                .map(|w| TraceWriter::with_estimate(w, estimated))
                .transpose()?,
            every_steps: every_steps.max(1),
            report,
            reference: scenario.reference_params(),
            estimated,
            log: None,
            held: None,
            rides: None,
        })
    }

    /// Also writes every step into `log` (`run.mcap`, the live view), right after its trace
    /// row.
    pub fn with_log(mut self, log: RunLog) -> Recorder<W> {
        self.log = Some(log);
        self
    }

    /// The live view's figures so far, when the run serves one.
    pub fn live_stats(&self) -> Option<crate::closed_loop::runlog::live::LiveFigures> {
        self.log.as_ref()?.live.as_ref().map(|l| l.stats())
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
        self.record_step(sim, state, measured, command, clipped, None)
    }

    /// [`Recorder::record_applied`] for a SIL plant, with the step's `stamps` for the log.
    pub fn record_step(
        &mut self,
        sim: &Simulation,
        state: &State,
        measured: &State,
        command: &Command,
        clipped: bool,
        stamps: Option<&Stamps>,
    ) -> std::io::Result<()> {
        let reference = Reference::at(state.t, &self.reference);
        self.record_at(sim, state, measured, command, clipped, stamps, &reference)
    }

    /// The reference parameters the recorder measures against.
    pub fn reference_params(&self) -> &controller::ReferenceParams {
        &self.reference
    }

    /// [`Recorder::record_applied`] with the reference at `state.t` given (`Reference::at` of
    /// [`Recorder::reference_params`]; lanes at one time share it).
    pub fn record_applied_at(
        &mut self,
        sim: &Simulation,
        state: &State,
        measured: &State,
        command: &Command,
        clipped: bool,
        reference: &Reference,
    ) -> std::io::Result<()> {
        self.record_at(sim, state, measured, command, clipped, None, reference)
    }

    #[allow(clippy::too_many_arguments)]
    fn record_at(
        &mut self,
        sim: &Simulation,
        state: &State,
        measured: &State,
        command: &Command,
        clipped: bool,
        stamps: Option<&Stamps>,
        reference: &Reference,
    ) -> std::io::Result<()> {
        // A held deployment (a jammed reel): from the first held command on, the reference
        // is the one the controller holds (controller::core::faults, FaultDetector::hold): the
        // triangle of the side flown then, spinning on, and every tether at the shortest flown
        // length then (its estimate when the filter is on, else what it measured).
        if self.held.is_none()
            && command.flags & msgs::command_flags::DEPLOYMENT_HELD != 0
            && command.answers_step == state.step
        {
            let flown = command.estimated().unwrap_or(&measured.y);
            let l = &flown[msgs::layout::LENGTH..msgs::layout::LENGTH + 3];
            let length = l[0].min(l[1]).min(l[2]);
            let side = controller::core::reference::desired_length(state.t, &self.reference);
            let p = controller::ReferenceParams {
                l0: side,
                a: 0.0,
                ..self.reference
            };
            self.held = Some((p, length));
            self.report.held(state.t, length);
        }
        let held;
        let reference = match &self.held {
            Some((p, length)) => {
                held = Reference {
                    l: *length,
                    ..Reference::at(state.t, p)
                };
                &held
            }
            None => reference,
        };
        // A ridden axis (controller::core::ride): from the first riding command on, every
        // satellite's reference along it moves by the formation's mean deviation from the
        // reference above, as the controller formed it from its flown state (the estimate when
        // the filter is on, else the measurement).
        let answered = command.answers_step == state.step;
        if self.rides.is_none() && answered && command.flags & msgs::command_flags::RIDES != 0 {
            let axis = usize::from(command.flags & msgs::command_flags::rides(1) != 0);
            self.rides = Some(axis);
            self.report.rides(state.t, axis);
        }
        let ridden;
        let reference = match self.rides {
            Some(a) => {
                let flown = State {
                    y: *command
                        .estimated()
                        .filter(|_| answered)
                        .unwrap_or(&measured.y),
                    ..*measured
                };
                let d = controller::core::reference::Deviation::of(&flown, reference);
                let (c, cd) = controller::core::ride::offset(&d, a);
                let mut r = *reference;
                for i in 0..3 {
                    r.r[2 * i + a] += c;
                    r.v[2 * i + a] += cd;
                }
                self.report.ride_offset(c);
                ridden = r;
                &ridden
            }
            None => reference,
        };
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
            reference,
            measured,
            estimate,
        };
        let last = state.step >= sim.setup().steps;
        self.report.add(&row, !last);
        if clipped && !last {
            self.report.count_clipped();
        }
        if let Some(t) = self.trace.as_mut() {
            if state.step.is_multiple_of(self.every_steps) || last {
                t.write(&row)?;
            }
        }
        if let Some(log) = self.log.as_mut() {
            log.step(&row, stamps)?;
        }
        Ok(())
    }

    /// Flushes the trace, closes the log (the report as its `/summary`) and returns the
    /// report.
    pub fn finish(self) -> std::io::Result<(Report, Option<W>)> {
        let sink = self.trace.map(TraceWriter::finish).transpose()?;
        let report = self.report.finish();
        if let Some(log) = self.log {
            let summary = serde_json::to_value(&report).unwrap_or_default();
            log.finish(&summary)?;
        }
        Ok((report, sink))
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
pub fn run_in_process<W: Write, C: ControlStep + ?Sized>(
    scenario: &Scenario,
    controller: &mut C,
    recorder: &mut Recorder<W>,
) -> Result<(), RunError> {
    run_in_process_observed(scenario, controller, recorder, |_| {})
}

/// One step of an in-process run, as [`run_in_process_observed`] shows it.
pub struct StepView<'a> {
    /// The plant's true state at t_k (what the trace and the report take).
    pub truth: &'a State,
    /// The state the controller saw (the truth plus the `[sensors]` noise).
    pub seen: &'a State,
    /// The command the plant applies over the period (after the `[actuators]` limits).
    pub applied: &'a Command,
}

/// [`run_in_process`], calling `observe` with every step (for figures beyond the report).
pub fn run_in_process_observed<W: Write, C: ControlStep + ?Sized>(
    scenario: &Scenario,
    controller: &mut C,
    recorder: &mut Recorder<W>,
    mut observe: impl FnMut(&StepView<'_>),
) -> Result<(), RunError> {
    ClosedLoop::of(scenario).run_one(&mut InProcess {
        controller,
        recorder,
        observe: &mut observe,
    })
}

/// The in-process run's part of a period: the command from the control core, the step into
/// the recorder (and to `observe`).
struct InProcess<'a, W: Write, C: ?Sized, F> {
    controller: &'a mut C,
    recorder: &'a mut Recorder<W>,
    observe: &'a mut F,
}

impl<W: Write, C: ControlStep + ?Sized, F: FnMut(&StepView<'_>)> Pilot for InProcess<'_, W, C, F> {
    type Error = RunError;

    fn command(
        &mut self,
        _: usize,
        truth: &State,
        seen: &mut State,
        out: &mut Command,
    ) -> Result<bool, RunError> {
        self.controller
            .control(seen, out)
            .map_err(|source| RunError::Control {
                step: truth.step,
                source,
            })?;
        Ok(true)
    }

    fn record(
        &mut self,
        _: usize,
        sim: &Simulation,
        truth: &State,
        seen: &State,
        applied: &Command,
        clipped: bool,
    ) -> Result<(), RunError> {
        self.recorder
            .record_applied(sim, truth, seen, applied, clipped)?;
        (self.observe)(&StepView {
            truth,
            seen,
            applied,
        });
        Ok(())
    }
}

/// What `plant-sim simulate` does once the controller is built: flies `scenario` in-process,
/// writing the trace into `trace` (when given) every `every_steps` steps, and returns the
/// report and the trace's sink.
pub fn simulate<W: Write, C: ControlStep + ?Sized>(
    scenario: &Scenario,
    controller: &mut C,
    trace: Option<W>,
    every_steps: u64,
) -> Result<(Report, Option<W>), RunError> {
    simulate_logged(scenario, controller, trace, every_steps, None)
}

/// [`simulate`], writing every step into `log` too (`run.mcap`) when given.
pub fn simulate_logged<W: Write, C: ControlStep + ?Sized>(
    scenario: &Scenario,
    controller: &mut C,
    trace: Option<W>,
    every_steps: u64,
    log: Option<RunLog>,
) -> Result<(Report, Option<W>), RunError> {
    let mut recorder = Recorder::new(scenario, trace, every_steps)?;
    if let Some(log) = log {
        recorder = recorder.with_log(log);
    }
    run_in_process(scenario, controller, &mut recorder)?;
    Ok(recorder.finish()?)
}

/// Runs a scenario in-process with its own controller and returns the report (no trace).
pub fn report_of(scenario: &Scenario) -> Result<Report, RunError> {
    let mut c = scenario.controller();
    let mut rec = Recorder::<std::io::Sink>::new(scenario, None, 1)?;
    run_in_process(scenario, &mut c, &mut rec)?;
    Ok(rec.finish()?.0)
}
