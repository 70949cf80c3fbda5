//! [`TimeMode::Realtime`](super::TimeMode::Realtime): state k goes out at the absolute
//! deadline `start + k dt`, and at deadline k+1 the plant applies whatever answer to k has
//! arrived, else holds the last command, then the safe command.
use std::io::Write;

use msgs::ipc::clock::{monotonic_ns, sleep_until_ns};
use msgs::ipc::LinkError;
use msgs::{command_flags, state_flags, Command, State};

use super::{diverged, timing_row, wall_ns, Link, ServeError, ServeStats};
use crate::closed_loop::period::{ClosedLoop, Pilot};
use crate::closed_loop::runlog::Stamps;
use crate::closed_loop::runner::Recorder;
use crate::closed_loop::scenario::{SafeCommand, Scenario, SilSettings};
use crate::closed_loop::timing::Applied;
use crate::plant::simulation::Simulation;

pub(super) fn realtime<W: Write, T: Write>(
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
