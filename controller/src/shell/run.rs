//! The controller process's loop: receive a state, run [`Controller::step`], publish the
//! command. A thin shell; the control law is the unchanged core.
use std::fmt;
use std::time::Duration;

use msgs::{state_flags, Command};

use msgs::ipc::clock::monotonic_ns;
pub use msgs::ipc::WaitMode;
use msgs::ipc::{self, LinkError, PeerState, Role};

use crate::{Controller, StepError};

/// How one controller run is set up.
#[derive(Debug, Clone)]
pub struct RunConfig {
    /// The run's service prefix (`<prefix>/state`, `<prefix>/command`).
    pub prefix: String,
    pub wait: WaitMode,
    /// Exit when no state arrived for this long, even though the plant's node is alive.
    pub stale_after: Duration,
    /// How often a silent link is checked for a vanished plant and for SIGTERM/SIGINT.
    pub check_every: Duration,
}

impl RunConfig {
    /// The default wait (a bounded spin, then the event), a plant stale after 2 s, checks
    /// every 100 ms.
    pub fn new(prefix: &str) -> RunConfig {
        RunConfig {
            prefix: prefix.to_string(),
            wait: WaitMode::default(),
            stale_after: Duration::from_secs(2),
            check_every: Duration::from_millis(100),
        }
    }
}

/// The policy-swap seam: called once per loop iteration, between two control steps, never
/// during one.
///
/// Whoever stages a new policy off the control path (the swap service on `<prefix>/policy`)
/// implements this and activates the staged policy on `controller` here, so a step always runs
/// with one policy from start to end. It runs on the control thread: keep it short, and do the
/// slow part (receiving, validating) elsewhere or in a bounded way.
pub trait BetweenSteps {
    fn between_steps(&mut self, controller: &mut Controller);
}

/// No swap: the controller runs as configured.
#[derive(Debug, Default, Clone, Copy)]
pub struct NoSwap;

impl BetweenSteps for NoSwap {
    fn between_steps(&mut self, _controller: &mut Controller) {}
}

impl<F: FnMut(&mut Controller)> BetweenSteps for F {
    fn between_steps(&mut self, controller: &mut Controller) {
        self(controller)
    }
}

/// How a run ended without error.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The plant's final state was answered.
    Finished,
    /// SIGTERM or SIGINT arrived.
    Stopped,
}

/// What the loop saw.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RunStats {
    pub outcome: Outcome,
    /// Commands published.
    pub commands: u64,
    /// States that arrived but were overtaken by a newer one before the controller woke.
    pub skipped_states: u64,
    /// States older than one already answered (not from this run's plant, or replayed):
    /// never answered.
    pub stale_states: u64,
    /// States the plant published again while their answer was on its way: not answered
    /// twice.
    pub repeated_states: u64,
    /// The step of the last state answered.
    pub last_step: Option<u64>,
}

/// Why the loop stopped with an error.
#[derive(Debug)]
pub enum RunError {
    /// The iceoryx2 link failed.
    Link(LinkError),
    /// The plant's process is gone.
    PlantVanished {
        peer: PeerState,
        last_step: Option<u64>,
    },
    /// The plant is alive but sent no state for `seconds`.
    PlantStale {
        seconds: f64,
        last_step: Option<u64>,
    },
    /// The control core refused a state.
    Control { step: u64, source: StepError },
}

impl fmt::Display for RunError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let last = |s: &Option<u64>| match s {
            Some(k) => format!("after answering step {k}"),
            None => "before any state arrived".to_string(),
        };
        match self {
            RunError::Link(e) => write!(f, "{e}"),
            RunError::PlantVanished { peer, last_step } => write!(
                f,
                "the plant vanished {} ({}); stopping. Start the pair again with `sil run`",
                last(last_step),
                match peer {
                    PeerState::Dead => "its process died without cleaning up: killed or crashed",
                    _ => "its node is gone: it exited",
                }
            ),
            RunError::PlantStale { seconds, last_step } => write!(
                f,
                "the plant is stale: no state for {seconds:.1} s {} although its node is \
                 alive; stopping (is it stopped or blocked?)",
                last(last_step)
            ),
            RunError::Control { step, source } => write!(f, "control step {step}: {source}"),
        }
    }
}

impl std::error::Error for RunError {}

impl From<LinkError> for RunError {
    fn from(e: LinkError) -> Self {
        RunError::Link(e)
    }
}

/// Serves states with `controller` until the final state, a signal, or a failed plant.
///
/// Per state: take the newest state, stamp `received_ns`, run the step (no allocation, no
/// syscall inside), stamp `compute_ns`, publish and notify. `hook` runs between steps.
pub fn run(
    controller: &mut Controller,
    config: &RunConfig,
    hook: &mut impl BetweenSteps,
) -> Result<RunStats, RunError> {
    ipc::check_prefix(&config.prefix)?;
    let node = ipc::node(&config.prefix, Role::Controller)?;
    let ports = ipc::controller_ports(&node, &config.prefix)?;
    // Installs iceoryx2's SIGTERM/SIGINT capture now, so a signal during the run is seen.
    if node.wait(Duration::ZERO).is_err() {
        return Ok(RunStats {
            outcome: Outcome::Stopped,
            commands: 0,
            skipped_states: 0,
            stale_states: 0,
            repeated_states: 0,
            last_step: None,
        });
    }
    let mut stats = RunStats {
        outcome: Outcome::Finished,
        commands: 0,
        skipped_states: 0,
        stale_states: 0,
        repeated_states: 0,
        last_step: None,
    };
    let stale_ns = config.stale_after.as_nanos() as u64;
    let mut waiter = ipc::StateWaiter::new(config.wait, config.check_every);
    let mut command = Command::ZERO;
    let finish = |mut stats: RunStats, waiter: &ipc::StateWaiter, outcome| {
        stats.outcome = outcome;
        stats.skipped_states = waiter.skipped_states;
        stats.stale_states = waiter.stale_states;
        stats.repeated_states = waiter.repeated_states;
        stats.last_step = waiter.last_step();
        stats
    };
    loop {
        hook.between_steps(controller);
        match waiter.poll(&node, &ports)? {
            ipc::Next::Idle => {}
            ipc::Next::Stop => return Ok(finish(stats, &waiter, Outcome::Stopped)),
            ipc::Next::State(state) => {
                let received_ns = monotonic_ns();
                controller
                    .step(&state, &mut command)
                    .map_err(|source| RunError::Control {
                        step: state.step,
                        source,
                    })?;
                let done_ns = monotonic_ns();
                command.state_published_ns = state.published_ns;
                command.received_ns = received_ns;
                command.compute_ns = done_ns - received_ns;
                command.published_ns = monotonic_ns();
                ipc::send(&ports.command, command)?;
                if config.wait.notifies() {
                    ports.command_event.notify().map_err(|e| {
                        RunError::Link(LinkError::ipc("notify the command event", e))
                    })?;
                }
                stats.commands += 1;
                waiter.answered(state.step, done_ns);
                if state.flags & state_flags::FINAL != 0 {
                    return Ok(finish(stats, &waiter, Outcome::Finished));
                }
                if stats.commands.is_multiple_of(64) && node.wait(Duration::ZERO).is_err() {
                    return Ok(finish(stats, &waiter, Outcome::Stopped));
                }
            }
            // The link was silent for a check period: the plant's health.
            ipc::Next::Check { silent_ns } => {
                let last_step = waiter.last_step();
                let peer = ipc::peer_state(&config.prefix, Role::Plant)?;
                let vanished = match peer {
                    PeerState::Dead => true,
                    PeerState::Absent => last_step.is_some(),
                    PeerState::Alive => false,
                };
                if vanished {
                    return Err(RunError::PlantVanished { peer, last_step });
                }
                if silent_ns >= stale_ns {
                    return Err(RunError::PlantStale {
                        seconds: silent_ns as f64 * 1e-9,
                        last_step,
                    });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{ControllerConfig, Gains, Mode, ReferenceParams};
    use msgs::command_flags;
    use msgs::State;

    fn config(mode: Mode) -> ControllerConfig {
        ControllerConfig {
            mode,
            gains: Gains::default(),
            reference: ReferenceParams::default(),
            estimator: None,
        }
    }

    /// Plays the plant for `run` in this thread: publish a state, take its answer.
    fn exchange(ports: &ipc::PlantPorts, state: State) -> Command {
        let start = monotonic_ns();
        ipc::send(&ports.state, state).unwrap();
        ports.state_event.notify().unwrap();
        loop {
            if let Some(c) = ports.command.receive().unwrap() {
                if c.answers_step == state.step {
                    return *c;
                }
            }
            assert!(
                monotonic_ns() - start < 20_000_000_000,
                "no answer (watchdog)"
            );
            let _ = ports
                .command_event
                .timed_wait(|_| {}, Duration::from_millis(10));
        }
    }

    #[test]
    fn run_answers_each_state_with_the_core_s_command_and_swaps_only_between_steps() {
        let prefix = format!("ttfs-unit-{}-run", std::process::id());
        let node = ipc::node(&prefix, Role::Plant).unwrap();
        let ports = ipc::plant_ports(&node, &prefix).unwrap();
        let p = prefix.clone();
        let served = std::thread::spawn(move || {
            let mut controller = Controller::new(config(Mode::Pd));
            let mut calls = 0u32;
            // The seam: after the second step, swap in an open-loop controller.
            let mut hook = |c: &mut Controller| {
                calls += 1;
                if calls == 3 {
                    *c = Controller::new(config(Mode::None));
                }
            };
            let stats = run(&mut controller, &RunConfig::new(&p), &mut hook);
            (stats, calls)
        });
        while !ports.controller_connected() {
            std::thread::sleep(Duration::from_millis(5));
        }
        let reference = crate::Reference::at(0.0, &ReferenceParams::default());
        let mut state = State::new(0, 0.0, reference.as_state());
        state.y[0] += 0.1; // off the reference: PD answers with a non-zero thrust
        let mut expected = Command::ZERO;
        Controller::new(config(Mode::Pd))
            .step(&state, &mut expected)
            .unwrap();
        let got = exchange(&ports, state);
        assert_eq!((got.nu, got.u, got.flags), (expected.nu, expected.u, 0));
        assert!(got.u.iter().any(|&u| u != 0.0));
        assert!(got.received_ns >= got.state_published_ns && got.published_ns >= got.received_ns);

        state.step = 1;
        state.t = 0.01;
        let got = exchange(&ports, state);
        assert_eq!(
            got.flags, 0,
            "still PD: the swap waits for the step boundary"
        );

        state.step = 2;
        state.t = 0.02;
        state.flags = state_flags::FINAL;
        let got = exchange(&ports, state);
        assert_eq!(
            got.flags,
            command_flags::OPEN_LOOP,
            "the swapped-in law answered"
        );
        assert_eq!(got.u, [0.0; 6]);

        let (stats, calls) = served.join().unwrap();
        let stats = stats.unwrap();
        assert_eq!(stats.outcome, Outcome::Finished);
        assert_eq!(stats.commands, 3);
        assert_eq!(stats.last_step, Some(2));
        assert!(calls >= 3);
    }

    /// A lockstep plant whose answer is slow publishes the same state again: the answer is
    /// already on its way, so the controller does not answer it twice (a second answer would
    /// be one more step of work, and one more command the plant throws away).
    #[test]
    fn a_state_published_again_is_not_answered_twice() {
        let prefix = format!("ttfs-unit-{}-again", std::process::id());
        let node = ipc::node(&prefix, Role::Plant).unwrap();
        let ports = ipc::plant_ports(&node, &prefix).unwrap();
        let p = prefix.clone();
        let served = std::thread::spawn(move || {
            let mut controller = Controller::new(config(Mode::Pd));
            run(&mut controller, &RunConfig::new(&p), &mut NoSwap)
        });
        while !ports.controller_connected() {
            std::thread::sleep(Duration::from_millis(5));
        }
        let reference = crate::Reference::at(0.0, &ReferenceParams::default());
        let mut state = State::new(0, 0.0, reference.as_state());
        exchange(&ports, state);
        // State 0 again, as the plant republishes it; then state 1, the final one. Every
        // command that arrives answers 0 once and 1 once.
        ipc::send(&ports.state, state).unwrap();
        ports.state_event.notify().unwrap();
        std::thread::sleep(Duration::from_millis(50));
        state.step = 1;
        state.t = 0.01;
        state.flags = state_flags::FINAL;
        let got = exchange(&ports, state);
        assert_eq!(got.answers_step, 1);
        let stats = served.join().unwrap().unwrap();
        assert_eq!(stats.outcome, Outcome::Finished);
        assert_eq!(stats.commands, 2, "{stats:?}");
        assert_eq!(stats.repeated_states, 1, "{stats:?}");
        assert_eq!(stats.last_step, Some(1));
        let extra = ports.command.receive().unwrap().map(|c| c.answers_step);
        assert_eq!(extra, None, "a second answer came");
    }

    #[test]
    fn run_refuses_a_bad_prefix_before_touching_iceoryx2() {
        let mut c = Controller::new(config(Mode::Pd));
        let err = run(&mut c, &RunConfig::new("a b"), &mut NoSwap).unwrap_err();
        assert!(
            err.to_string().starts_with("prefix \"a b\" is not allowed"),
            "{err}"
        );
    }
}
