//! The plant as a SIL process: owns the [`Simulation`](crate::plant::simulation::Simulation), publishes the state every period on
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
use msgs::ipc::clock::monotonic_ns;
use msgs::ipc::{self, LinkError, PlantPorts, Role, WaitMode};
use msgs::{Command, State};
use serde::{Deserialize, Serialize};

use crate::closed_loop::runner::Recorder;
use crate::closed_loop::scenario::Scenario;

mod lockstep;
mod realtime;

use lockstep::lockstep;
use realtime::realtime;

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
