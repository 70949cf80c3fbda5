//! The plant as a SIL process: owns the [`Simulation`], publishes the state every period on
//! `<prefix>/state` and applies the command that answers it from `<prefix>/command`.
//!
//! Two time modes:
//! - [`TimeMode::Lockstep`]: state k is published, and the plant integrates only once the
//!   command answering k arrived. The trace is bit-identical to `plant-sim simulate`.
//! - [`TimeMode::Realtime`]: the plant publishes state k at the absolute deadline
//!   `start + k dt` (CLOCK_MONOTONIC) and, at deadline k+1, applies whatever answer to k has
//!   arrived. No answer is a missed command: the plant holds the last command, and after
//!   `[sil] silent_periods` missed periods applies the safe command (flagged in the trace).
//!   Answers that come after their deadline are counted as late and dropped.
use std::io::Write;
use std::time::Duration;

use iceoryx2::node::Node;
use iceoryx2::port::listener::ListenerWaitError;
use msgs::ipc::clock::{monotonic_ns, sleep_until_ns};
use msgs::ipc::{self, LinkError, PlantPorts, Role, WaitMode};
use msgs::{command_flags, state_flags, Command, State};
use serde::{Deserialize, Serialize};

use crate::closed_loop::period::{ClosedLoop, Pilot};
use crate::closed_loop::runlog::Stamps;
use crate::closed_loop::runner::Recorder;
use crate::closed_loop::scenario::{SafeCommand, Scenario, SilSettings};
use crate::plant::simulation::Simulation;

/// How simulated time relates to the wall clock (`--mode`; `--help` lists the choices).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum TimeMode {
    /// As fast as the pair can go, deterministic.
    Lockstep,
    /// One step per dt of wall time.
    Realtime,
}

impl TimeMode {
    /// The word `--mode` takes.
    pub fn as_str(self) -> &'static str {
        match self {
            TimeMode::Lockstep => "lockstep",
            TimeMode::Realtime => "realtime",
        }
    }
}

/// How one plant process serves.
#[derive(Debug, Clone)]
pub struct ServeConfig {
    pub prefix: String,
    pub mode: TimeMode,
    pub wait: WaitMode,
    /// How long to wait for a controller to connect before the first state [s].
    pub connect_timeout: Duration,
    /// Lockstep: publish step k no earlier than t_k / rate of wall time after the first, so
    /// that a person can watch the live view (`--live-rate`); `None`: as fast as the pair goes.
    pub pace: Option<f64>,
}

/// What the plant saw; written to `plant.json`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ServeStats {
    /// Control steps recorded (the final state included).
    pub steps: u64,
    /// Commands accepted as the answer to their state.
    pub commands: u64,
    /// Periods with no timely, finite answer (realtime; lockstep waits instead).
    pub missed_commands: u64,
    /// Answers that arrived after their deadline and were dropped.
    pub late_commands: u64,
    /// Answers holding a NaN or infinity, refused before they reached the plant.
    pub rejected_commands: u64,
    /// Commands answering a step the plant has not published yet: not from this run's
    /// controller; dropped.
    pub unexpected_commands: u64,
    /// Steps flown on the safe command.
    pub safe_mode_steps: u64,
    /// Times the plant entered safe mode.
    pub safe_mode_entries: u64,
    /// States whose answer never came while a later state's did (the controller skipped them).
    pub sequence_gaps: u64,
    /// Lockstep: states published again because their answer was slow (controller restart).
    pub republished_states: u64,
    /// Realtime: steps whose state went out more than half a period after its deadline.
    pub deadline_misses: u64,
    /// True when SIGTERM/SIGINT ended the run before its last step.
    pub stopped_by_signal: bool,
}

/// Why serving stopped with an error.
#[derive(Debug)]
pub enum ServeError {
    Link(LinkError),
    /// No controller connected within the timeout.
    NoController {
        seconds: f64,
    },
    /// Lockstep: the answer to `step` did not come within `[sil] lockstep_timeout`.
    ControllerSilent {
        step: u64,
        seconds: f64,
    },
    /// Lockstep: the answer to `step` held a NaN or an infinity.
    NonFiniteCommand {
        step: u64,
    },
    /// The trace or the timing file could not be written.
    Io(std::io::Error),
    /// The plant's own state became non-finite: the model diverged (absurd parameters, a
    /// step too long for the stiffness), not the controller.
    Diverged {
        step: u64,
        index: usize,
    },
}

impl std::fmt::Display for ServeError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ServeError::Link(e) => write!(f, "{e}"),
            ServeError::NoController { seconds } => write!(
                f,
                "no controller connected within {seconds:.1} s; start `controller run --prefix \
                 <the same prefix>` (sil does) or check that it did not fail at start"
            ),
            ServeError::ControllerSilent { step, seconds } => write!(
                f,
                "lockstep: no command answering step {step} within {seconds:.1} s \
                 ([sil] lockstep_timeout); the controller is gone or stuck"
            ),
            ServeError::NonFiniteCommand { step } => write!(
                f,
                "lockstep: the command answering step {step} holds a NaN or an infinity; it was \
                 refused and the run stopped (no NaN reaches the plant)"
            ),
            ServeError::Io(e) => write!(f, "writing the trace or timing failed: {e}"),
            ServeError::Diverged { step, index } => write!(
                f,
                "the plant diverged at step {step}: state value {index} is not finite; the \
                 scenario's model does not hold (check [plant] m, E, A and dt against \
                 scenarios/deployment.toml); the run stopped there"
            ),
        }
    }
}

impl std::error::Error for ServeError {}

impl From<LinkError> for ServeError {
    fn from(e: LinkError) -> Self {
        ServeError::Link(e)
    }
}

impl From<std::io::Error> for ServeError {
    fn from(e: std::io::Error) -> Self {
        ServeError::Io(e)
    }
}

/// UNIX time [ns], for the log's wall-clock stamps.
fn wall_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// [`ServeError::Diverged`] when the plant's state is not finite.
fn diverged(state: &State) -> Result<(), ServeError> {
    match state.y.iter().position(|v| !v.is_finite()) {
        Some(index) => Err(ServeError::Diverged {
            step: state.step,
            index,
        }),
        None => Ok(()),
    }
}

pub use crate::closed_loop::timing::TIMING_HEADER;
use crate::closed_loop::timing::{Applied, TimingRow};

struct Link {
    node: Node<ipc::Ipc>,
    ports: PlantPorts,
    wait: WaitMode,
    /// The bounded spin before the sleep ([`WaitMode::Spin`]).
    spinner: std::cell::RefCell<ipc::Spinner>,
    /// A wait was cut short by SIGTERM/SIGINT.
    interrupted: std::cell::Cell<bool>,
}

impl Link {
    fn publish(&self, state: &mut State) -> Result<(), ServeError> {
        state.published_ns = monotonic_ns();
        ipc::send(&self.ports.state, *state)?;
        if self.wait.notifies() {
            self.ports
                .state_event
                .notify()
                .map_err(|e| ServeError::Link(LinkError::ipc("notify the state event", e)))?;
        }
        Ok(())
    }

    /// Waits for a command until `deadline_ns` at most: spins on the subscriber for a while
    /// (spin mode) and sleeps on the command event (spin and event modes), or returns at once
    /// (busy-poll).
    fn wait_until(&self, deadline_ns: u64) -> Result<(), ServeError> {
        let arrived = self.wait == WaitMode::Spin
            && self
                .spinner
                .borrow_mut()
                .spin(|| self.ports.command.has_samples().unwrap_or(true));
        if self.wait != WaitMode::BusyPoll && !arrived {
            let left = deadline_ns.saturating_sub(monotonic_ns());
            if left > 0 {
                match self
                    .ports
                    .command_event
                    .timed_wait(|_| {}, Duration::from_nanos(left))
                {
                    Ok(_) => {}
                    Err(ListenerWaitError::InterruptSignal) => self.interrupted.set(true),
                    Err(e) => {
                        return Err(ServeError::Link(LinkError::ipc(
                            "wait for the command event",
                            e,
                        )))
                    }
                }
            }
        } else {
            std::hint::spin_loop();
        }
        Ok(())
    }

    /// True when SIGTERM or SIGINT arrived.
    fn signalled(&self) -> bool {
        self.interrupted.get() || self.node.wait(Duration::ZERO).is_err()
    }
}

/// Serves `scenario` until its last step or a signal, recording every step into `recorder`
/// and one timing row per step into `timing`.
pub fn serve<W: Write, T: Write>(
    scenario: &Scenario,
    config: &ServeConfig,
    recorder: &mut Recorder<W>,
    timing: &mut T,
) -> Result<ServeStats, ServeError> {
    let node = ipc::node(&config.prefix, Role::Plant)?;
    let ports = ipc::plant_ports(&node, &config.prefix)?;
    let link = Link {
        node,
        ports,
        wait: config.wait,
        spinner: std::cell::RefCell::new(ipc::Spinner::new()),
        interrupted: std::cell::Cell::new(false),
    };
    let mut stats = ServeStats::default();
    writeln!(timing, "{TIMING_HEADER}")?;
    // Wait for the controller, so that state 0 is not published to nobody.
    let t0 = monotonic_ns();
    while !link.ports.controller_connected() {
        if link.signalled() {
            stats.stopped_by_signal = true;
            return Ok(stats);
        }
        let waited = (monotonic_ns() - t0) as f64 * 1e-9;
        if waited > config.connect_timeout.as_secs_f64() {
            return Err(ServeError::NoController { seconds: waited });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    match config.mode {
        TimeMode::Lockstep => lockstep(scenario, &link, recorder, timing, &mut stats, config.pace)?,
        TimeMode::Realtime => realtime(scenario, &link, recorder, timing, &mut stats)?,
    }
    Ok(stats)
}

fn timing_row<T: Write>(
    timing: &mut T,
    deadline_ns: u64,
    state: &State,
    answer: Option<(&Command, u64)>,
    applied: Applied,
) -> std::io::Result<()> {
    TimingRow::of(deadline_ns, state, answer, applied).write(timing)
}

fn lockstep<W: Write, T: Write>(
    scenario: &Scenario,
    link: &Link,
    recorder: &mut Recorder<W>,
    timing: &mut T,
    stats: &mut ServeStats,
    pace: Option<f64>,
) -> Result<(), ServeError> {
    ClosedLoop::of(scenario).run_one(&mut Lockstep {
        link,
        recorder,
        timing,
        stats,
        pace,
        paced_from: monotonic_ns(),
        timeout_ns: (scenario.sil.lockstep_timeout * 1e9) as u64,
        answer: (Command::ZERO, 0),
    })
}

/// A lockstep plant's part of a period: state k is published (the controller sees it through
/// the sensors; the trace keeps the truth), and the plant integrates only once the command
/// answering k arrived.
struct Lockstep<'a, W: Write, T: Write> {
    link: &'a Link,
    recorder: &'a mut Recorder<W>,
    timing: &'a mut T,
    stats: &'a mut ServeStats,
    pace: Option<f64>,
    paced_from: u64,
    timeout_ns: u64,
    /// The answer to this period's state, and when it was received.
    answer: (Command, u64),
}

impl<W: Write, T: Write> Pilot for Lockstep<'_, W, T> {
    type Error = ServeError;

    fn sense(&mut self, _: usize, truth: &mut State) -> Result<(), ServeError> {
        diverged(truth)
    }

    fn command(
        &mut self,
        _: usize,
        truth: &State,
        state: &mut State,
        out: &mut Command,
    ) -> Result<bool, ServeError> {
        const REPUBLISH_NS: u64 = 100_000_000;
        let (link, stats) = (self.link, &mut *self.stats);
        let k = state.step;
        if let Some(rate) = self.pace {
            sleep_until_ns(self.paced_from + (truth.t / rate * 1e9) as u64);
        }
        link.publish(state)?;
        let since = monotonic_ns();
        let mut republish_at = since + REPUBLISH_NS;
        let (command, received) = 'wait: loop {
            while let Some(sample) = link
                .ports
                .command
                .receive()
                .map_err(|e| ServeError::Link(LinkError::ipc("receive a command", e)))?
            {
                if sample.answers_step == k {
                    break 'wait (*sample, monotonic_ns());
                }
                if sample.answers_step > k {
                    stats.unexpected_commands += 1;
                }
            }
            let now = monotonic_ns();
            if now >= republish_at {
                // A restarted controller never saw state k: send it again.
                if link.signalled() {
                    stats.stopped_by_signal = true;
                    return Ok(false);
                }
                if now.saturating_sub(since) > self.timeout_ns {
                    return Err(ServeError::ControllerSilent {
                        step: k,
                        seconds: (now - since) as f64 * 1e-9,
                    });
                }
                link.publish(state)?;
                stats.republished_states += 1;
                republish_at = now + REPUBLISH_NS;
            }
            link.wait_until(republish_at)?;
            if link.interrupted.get() {
                stats.stopped_by_signal = true;
                return Ok(false);
            }
        };
        if !command.is_finite() {
            stats.rejected_commands += 1;
            return Err(ServeError::NonFiniteCommand { step: k });
        }
        stats.commands += 1;
        self.answer = (command, received);
        *out = command;
        Ok(true)
    }

    fn record(
        &mut self,
        _: usize,
        sim: &Simulation,
        truth: &State,
        state: &State,
        applied: &Command,
        clipped: bool,
    ) -> Result<(), ServeError> {
        let (command, received) = &self.answer;
        let stamps = Stamps {
            plant_received_ns: Some(*received),
            wall_time_ns: wall_ns(),
        };
        self.recorder
            .record_step(sim, truth, state, applied, clipped, Some(&stamps))?;
        self.stats.steps += 1;
        timing_row(
            self.timing,
            0,
            state,
            Some((command, *received)),
            Applied::Answer,
        )?;
        Ok(())
    }

    fn advanced(&mut self, _: usize, sim: &Simulation) -> Result<bool, ServeError> {
        let k = sim.step_index() - 1;
        if (self.pace.is_some() || k % 256 == 255) && self.link.signalled() {
            self.stats.stopped_by_signal = true;
            return Ok(false);
        }
        Ok(true)
    }
}

fn realtime<W: Write, T: Write>(
    scenario: &Scenario,
    link: &Link,
    recorder: &mut Recorder<W>,
    timing: &mut T,
    stats: &mut ServeStats,
) -> Result<(), ServeError> {
    let period = (scenario.dt * 1e9).round() as u64;
    ClosedLoop::of(scenario).run_one(&mut Realtime {
        link,
        recorder,
        timing,
        stats,
        period,
        sil: scenario.sil,
        start: monotonic_ns() + period,
        deadline: 0,
        last: Command::ZERO,
        silent: 0,
        in_safe_mode: false,
        last_answered: None,
        answer: None,
        applied: Applied::Answer,
    })
}

/// A realtime plant's part of a period: state k goes out at the absolute deadline
/// `start + k dt`, and at deadline k+1 the plant applies whatever answer to k has arrived (or
/// holds the last command, then the safe command).
struct Realtime<'a, W: Write, T: Write> {
    link: &'a Link,
    recorder: &'a mut Recorder<W>,
    timing: &'a mut T,
    stats: &'a mut ServeStats,
    period: u64,
    sil: SilSettings,
    start: u64,
    /// This period's deadline.
    deadline: u64,
    last: Command,
    silent: u64,
    in_safe_mode: bool,
    last_answered: Option<u64>,
    /// This period's answer and when it was received, if one came.
    answer: Option<(Command, u64)>,
    /// What this period applies.
    applied: Applied,
}

impl<W: Write, T: Write> Pilot for Realtime<'_, W, T> {
    type Error = ServeError;

    fn sense(&mut self, _: usize, truth: &mut State) -> Result<(), ServeError> {
        self.deadline = self.start + truth.step * self.period;
        sleep_until_ns(self.deadline);
        diverged(truth)?;
        if self.in_safe_mode {
            truth.flags |= state_flags::SAFE_MODE;
        }
        Ok(())
    }

    fn command(
        &mut self,
        _: usize,
        _: &State,
        state: &mut State,
        out: &mut Command,
    ) -> Result<bool, ServeError> {
        let (link, stats, period) = (self.link, &mut *self.stats, self.period);
        let k = state.step;
        let next = self.deadline + period;
        link.publish(state)?;
        if state.published_ns.saturating_sub(self.deadline) > period / 2 {
            stats.deadline_misses += 1;
        }
        // Collect the answer to k until the next deadline; when the plant itself woke late,
        // the controller still gets half a period (the miss is the plant's, counted above).
        let next = next.max(state.published_ns + period / 2);
        let mut answer: Option<(Command, u64)> = None;
        loop {
            while let Some(sample) = link
                .ports
                .command
                .receive()
                .map_err(|e| ServeError::Link(LinkError::ipc("receive a command", e)))?
            {
                let c = *sample;
                if c.answers_step == k && answer.is_none() {
                    if c.is_finite() {
                        answer = Some((c, monotonic_ns()));
                    } else {
                        // Refused here, so it cannot displace a finite answer behind it.
                        stats.rejected_commands += 1;
                    }
                } else if c.answers_step < k {
                    stats.late_commands += 1;
                } else if c.answers_step > k {
                    stats.unexpected_commands += 1;
                }
            }
            if answer.is_some() || monotonic_ns() >= next {
                break;
            }
            link.wait_until(next)?;
        }
        let (command, applied) = match &answer {
            Some((c, _)) => {
                if let Some(prev) = self.last_answered {
                    stats.sequence_gaps += k.saturating_sub(prev + 1);
                }
                self.last_answered = Some(k);
                stats.commands += 1;
                self.silent = 0;
                self.in_safe_mode = false;
                self.last = *c;
                (*c, Applied::Answer)
            }
            None => {
                stats.missed_commands += 1;
                self.silent += 1;
                if self.silent >= self.sil.silent_periods {
                    if !self.in_safe_mode {
                        stats.safe_mode_entries += 1;
                    }
                    self.in_safe_mode = true;
                    stats.safe_mode_steps += 1;
                    let mut c = match self.sil.safe_command {
                        SafeCommand::Zero => Command::ZERO,
                        SafeCommand::Hold => self.last,
                    };
                    c.answers_step = k;
                    c.flags = command_flags::SAFE_MODE;
                    c.policy_hash = 0;
                    (c, Applied::Safe)
                } else {
                    (self.last, Applied::Hold)
                }
            }
        };
        self.answer = answer;
        self.applied = applied;
        *out = command;
        Ok(true)
    }

    fn record(
        &mut self,
        _: usize,
        sim: &Simulation,
        truth: &State,
        state: &State,
        saturated: &Command,
        clipped: bool,
    ) -> Result<(), ServeError> {
        let stamps = Stamps {
            plant_received_ns: self.answer.as_ref().map(|(_, r)| *r),
            wall_time_ns: wall_ns(),
        };
        self.recorder
            .record_step(sim, truth, state, saturated, clipped, Some(&stamps))?;
        self.stats.steps += 1;
        timing_row(
            self.timing,
            self.deadline,
            state,
            self.answer.as_ref().map(|(c, r)| (c, *r)),
            self.applied,
        )?;
        Ok(())
    }

    fn advanced(&mut self, _: usize, _: &Simulation) -> Result<bool, ServeError> {
        if self.link.signalled() {
            self.stats.stopped_by_signal = true;
            return Ok(false);
        }
        Ok(true)
    }
}
