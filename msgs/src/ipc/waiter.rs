//! How the controller side waits for the plant's states ([`StateWaiter`]).
use iceoryx2::prelude::*;

use super::ports::ControllerPorts;
use super::{clock, Ipc, LinkError, Spinner, WaitMode};
use crate::State;

/// What [`StateWaiter::poll`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Next {
    /// The newest state, to be answered (never one older than a state already answered).
    State(State),
    /// Nothing yet; poll again.
    Idle,
    /// The link was silent for a check period: look after the peer's health, then poll again.
    Check {
        /// How long no state has been answered [ns].
        silent_ns: u64,
    },
    /// SIGINT or SIGTERM: stop.
    Stop,
}

/// The controller side's wait for states, shared by every process that stands where the
/// controller stands (`controller run`, `pil-bridge run`): spin briefly on the state
/// subscriber, then sleep on the state event (or only sleep, or only spin: [`WaitMode`]),
/// take the newest state, count the ones overtaken and the stale ones, tell a termination
/// request from any other signal (SIGCONT after a SIGSTOP only interrupts the wait), and say
/// when a silent period calls for a health check.
#[derive(Debug)]
pub struct StateWaiter {
    wait: WaitMode,
    /// The bounded spin before the sleep ([`WaitMode::Spin`]).
    pub spinner: Spinner,
    check_ns: u64,
    last_state_ns: u64,
    next_check_ns: u64,
    last_step: Option<u64>,
    /// States overtaken by a newer one before the waiter woke.
    pub skipped_states: u64,
    /// States older than one already answered (not this run's plant, or replayed).
    pub stale_states: u64,
    /// States published again by a lockstep plant whose answer was slow to come (the answer
    /// was already sent): not answered twice.
    pub repeated_states: u64,
}

impl StateWaiter {
    pub fn new(wait: WaitMode, check_every: std::time::Duration) -> StateWaiter {
        let now = clock::monotonic_ns();
        let check_ns = check_every.as_nanos() as u64;
        StateWaiter {
            wait,
            spinner: Spinner::new(),
            check_ns,
            last_state_ns: now,
            next_check_ns: now + check_ns,
            last_step: None,
            skipped_states: 0,
            stale_states: 0,
            repeated_states: 0,
        }
    }

    /// The step of the last state answered ([`StateWaiter::answered`]).
    pub fn last_step(&self) -> Option<u64> {
        self.last_step
    }

    /// Records that `step` was answered (or given up on) at `done_ns`.
    pub fn answered(&mut self, step: u64, done_ns: u64) {
        self.last_step = Some(step);
        self.served(done_ns);
    }

    /// Restarts the silence clock at `done_ns` without answering (a state that got no answer).
    pub fn served(&mut self, done_ns: u64) {
        self.last_state_ns = done_ns;
        self.next_check_ns = done_ns + self.check_ns;
    }

    /// One round of waiting on `ports` of `node`.
    pub fn poll(&mut self, node: &Node<Ipc>, ports: &ControllerPorts) -> Result<Next, LinkError> {
        use iceoryx2::port::listener::ListenerWaitError;
        // Spin mode: the newest state is often a few microseconds away; watch for it first.
        let arrived = self.wait == WaitMode::Spin
            && self
                .spinner
                .spin(|| ports.state.has_samples().unwrap_or(true));
        if self.wait != WaitMode::BusyPoll && !arrived {
            // A zero timeout would block for good in iceoryx2: wait only while time is left.
            let left = self.next_check_ns.saturating_sub(clock::monotonic_ns());
            if left > 0 {
                match ports
                    .state_event
                    .timed_wait(|_| {}, std::time::Duration::from_nanos(left))
                {
                    Ok(_) => {}
                    Err(ListenerWaitError::InterruptSignal) => {
                        // Any signal interrupts the wait, SIGCONT after a SIGSTOP too; only a
                        // termination request (SIGINT, SIGTERM) stops.
                        if node.wait(std::time::Duration::ZERO).is_err() {
                            return Ok(Next::Stop);
                        }
                    }
                    Err(e) => return Err(LinkError::ipc("wait for the state event", e)),
                }
            }
        }
        let mut newest: Option<State> = None;
        loop {
            match ports.state.receive() {
                Ok(Some(sample)) => {
                    if newest.is_some() {
                        self.skipped_states += 1;
                    }
                    newest = Some(*sample);
                }
                Ok(None) => break,
                Err(e) => return Err(LinkError::ipc("receive a state", e)),
            }
        }
        if let Some(state) = newest {
            if self.last_step.is_some_and(|l| state.step < l) {
                // Older than a state already answered: not this run's plant (or a replay).
                self.stale_states += 1;
            } else if self.last_step == Some(state.step) {
                // The lockstep plant publishes a state again when its answer is slow (it
                // cannot tell a slow controller from a restarted one); the answer is on its
                // way, and a second one would only cost a step.
                self.repeated_states += 1;
            } else {
                return Ok(Next::State(state));
            }
        }
        let now = clock::monotonic_ns();
        if now < self.next_check_ns {
            if self.wait == WaitMode::BusyPoll {
                std::hint::spin_loop();
            }
            return Ok(Next::Idle);
        }
        self.next_check_ns = now + self.check_ns;
        if node.wait(std::time::Duration::ZERO).is_err() {
            return Ok(Next::Stop);
        }
        Ok(Next::Check {
            silent_ns: now.saturating_sub(self.last_state_ns),
        })
    }
}
