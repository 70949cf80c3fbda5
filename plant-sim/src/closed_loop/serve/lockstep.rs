//! [`TimeMode::Lockstep`](super::TimeMode::Lockstep): state k is published, and the plant
//! integrates only once the command answering k arrived (optionally paced to a rate of real
//! time for the live view).
use std::io::Write;

use msgs::ipc::clock::{monotonic_ns, sleep_until_ns};
use msgs::ipc::LinkError;
use msgs::{Command, State};

use super::{diverged, timing_row, wall_ns, Link, ServeError, ServeStats};
use crate::closed_loop::period::{ClosedLoop, Pilot};
use crate::closed_loop::runlog::Stamps;
use crate::closed_loop::runner::Recorder;
use crate::closed_loop::scenario::Scenario;
use crate::closed_loop::timing::Applied;
use crate::plant::simulation::Simulation;

pub(super) fn lockstep<W: Write, T: Write>(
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
