//! The run log: every recorded step as protobuf messages on named channels, written into
//! `run.mcap` (MCAP, the format Foxglove, PlotJuggler and ROS 2 bags use) and served live over
//! the Foxglove WebSocket protocol ([`live`]).
//!
//! Each channel's schema is the `FileDescriptorSet` of its message ([`schema`]), so a viewer
//! decodes it without a plugin. Log time is the plant's simulated time in nanoseconds; SIL runs add the wall-clock
//! and monotonic stamps of each step on `/timing`. [`CHANNELS`] lists them; the step channels
//! are written by the [`crate::closed_loop::runner::Recorder`] on the thread that writes the
//! trace, between two steps, exactly as the trace is.
use serde_json::Value;

use crate::closed_loop::scenario::Scenario;
use crate::closed_loop::trace::Row;

mod channels;
mod encoder;
pub mod live;
pub mod schema;
mod writer;

pub use channels::{state_fields, Topic, CHANNELS, COMMAND_FIELDS, REFERENCE_FIELDS};
pub use encoder::{event_message, log_time, Encoder, Message, Stamps};
use schema::Pb;
pub use writer::{McapLog, Sink, CHUNK_SIZE};

/// The name of the log beside `trace.csv`.
pub const FILE_NAME: &str = "run.mcap";

/// A `/summary` message at log time `lt` (the run's, not a step's: it has no `step`): `summary`
/// as JSON text.
pub fn summary_message(lt: u64, summary: &Value) -> Vec<u8> {
    let mut out = Vec::new();
    let mut p = Pb::new(&mut out);
    p.double(lt as f64 * 1e-9);
    p.string(&summary.to_string());
    out
}

/// What the recorder writes each step into: `run.mcap`, the live view, or both.
pub struct RunLog {
    pub encoder: Encoder,
    pub mcap: Option<McapLog>,
    pub live: Option<live::Feed>,
    /// The last step's log time.
    last_time: u64,
}

impl RunLog {
    /// A log of `scenario`'s run, writing nowhere yet; `served`: a SIL plant (with `/timing`).
    pub fn new(scenario: &Scenario, served: bool) -> RunLog {
        RunLog {
            encoder: Encoder::new(
                scenario.controller_config(),
                scenario.estimator.is_some(),
                served,
            ),
            mcap: None,
            live: None,
            last_time: 0,
        }
    }

    /// Writes the log into `sink` (MCAP).
    pub fn with_mcap(mut self, sink: Box<dyn Sink>) -> std::io::Result<RunLog> {
        self.mcap = Some(McapLog::new(sink, &self.encoder.topics())?);
        Ok(self)
    }

    /// Writes the log into the file `path` (MCAP).
    pub fn with_mcap_file(mut self, path: &std::path::Path) -> std::io::Result<RunLog> {
        self.mcap = Some(McapLog::create(path, &self.encoder.topics())?);
        Ok(self)
    }

    /// Serves the log live on `addr` (loopback only).
    pub fn with_live(mut self, addr: std::net::SocketAddr) -> Result<RunLog, live::LiveError> {
        self.live = Some(live::Feed::start(addr, &self.encoder.topics())?);
        Ok(self)
    }

    /// Encodes the step and hands its messages to the sinks.
    pub fn step(&mut self, row: &Row<'_>, stamps: Option<&Stamps>) -> std::io::Result<()> {
        self.encoder.encode(row, stamps);
        let msgs = &self.encoder.messages[..self.encoder.len];
        if let Some(m) = self.mcap.as_mut() {
            for msg in msgs {
                m.write(msg.topic, msg.log_time, &msg.data)?;
            }
        }
        self.last_time = log_time(row.state.t);
        if let Some(l) = self.live.as_mut() {
            l.send(self.last_time, msgs);
        }
        Ok(())
    }

    /// Closes the MCAP file with `summary` (the live view ends with the process).
    pub fn finish(self, summary: &Value) -> std::io::Result<()> {
        if let Some(mut l) = self.live {
            // The plant's report, at the last step (a SIL run's summary.json comes later, in
            // the file only).
            let lt = self.last_time;
            let data = summary_message(lt, summary);
            l.send(
                lt,
                &[Message {
                    topic: Topic::Summary,
                    log_time: lt,
                    data,
                }],
            );
            l.finish();
        }
        match self.mcap {
            Some(m) => m.finish(summary),
            None => Ok(()),
        }
    }
}

/// Completes a SIL run's `run.mcap` (written by the plant) with what only the end of the run
/// knows: each entry of `swaps` (summary.json's `policy_swaps`) on `/policy_swaps` and
/// `/events` at its step (`dt` apart), among the messages in log-time order, and `summary`
/// (summary.json) on `/summary` in place of the plant's report. The file is rewritten beside and renamed over, so a failure leaves
/// the plant's file as it was. A file cut short (a killed plant) keeps every message up to
/// the cut, and the returned note says where it stopped.
pub fn complete_sil(
    path: &std::path::Path,
    swaps: &[Value],
    summary: &Value,
    dt: f64,
) -> Result<Option<String>, CompleteError> {
    let err = |step: CompleteStep| {
        let path = path.to_path_buf();
        move |e: &dyn std::fmt::Display| CompleteError {
            step,
            path,
            error: e.to_string(),
        }
    };
    let bytes = std::fs::read(path).map_err(|e| err(CompleteStep::Read)(&e))?;
    let tmp = path.with_extension("mcap.tmp");
    let mut seen: Vec<u16> = match mcap::Summary::read(&bytes) {
        Ok(Some(s)) => s.channels.keys().copied().collect(),
        _ => Vec::new(),
    };
    let mut note = None;
    let mut messages = Vec::new();
    match mcap::MessageStream::new(&bytes) {
        Ok(stream) => {
            for m in stream {
                match m {
                    Ok(m) => {
                        if !seen.contains(&m.channel.id) {
                            seen.push(m.channel.id);
                        }
                        messages.push(m);
                    }
                    Err(e) => {
                        note = Some(format!(
                            "{} was cut short ({e}); kept its {} messages up to there",
                            path.display(),
                            messages.len()
                        ));
                        break;
                    }
                }
            }
        }
        Err(e) => return Err(err(CompleteStep::Decode)(&e)),
    }
    let mut topics: Vec<Topic> = CHANNELS
        .iter()
        .copied()
        .filter(|t| seen.contains(&t.id()))
        .collect();
    for t in [Topic::Events, Topic::PolicySwaps, Topic::Summary] {
        if !topics.contains(&t) {
            topics.push(t);
        }
    }
    topics.sort_by_key(|t| t.id());
    // The swaps' messages, each at its step's log time (after that step's own messages), in
    // log-time order: the file stays in log-time order for a streaming reader.
    let last = messages.iter().map(|m| m.log_time).max().unwrap_or(0);
    let mut swap_msgs: Vec<(u64, Topic, Vec<u8>)> = Vec::new();
    for s in swaps {
        let at_step = s.get("at_step").and_then(Value::as_u64);
        let lt = at_step.map_or(last, |k| log_time(k as f64 * dt));
        let t = lt as f64 * 1e-9;
        // A swap that landed at no step sits at the run's last step.
        let step = at_step.unwrap_or_else(|| (t / dt).round() as u64);
        let text_of = |k: &str| s.get(k).and_then(Value::as_str);
        let (hash, file, reason) = (text_of("hash"), text_of("file"), text_of("reason"));
        let outcome = text_of("outcome").unwrap_or("unknown");
        let mut msg = Vec::new();
        let mut p = Pb::new(&mut msg);
        p.uint64(step);
        p.double(t);
        p.bool(at_step.is_some());
        for v in [file, hash, Some(outcome), reason, text_of("source")] {
            p.string(v.unwrap_or(""));
        }
        swap_msgs.push((lt, Topic::PolicySwaps, msg));
        let text = format!(
            "policy swap {}: {}{}{}",
            hash.unwrap_or("-"),
            outcome,
            file.map(|f| format!(" ({f})")).unwrap_or_default(),
            reason.map(|r| format!(": {r}")).unwrap_or_default(),
        );
        let level = if outcome == "accepted" { 2 } else { 3 };
        let ev = event_message(step, t, "policy_swap", level, &text);
        swap_msgs.push((lt, Topic::Events, ev));
    }
    // Stable: the swaps of one step keep summary.json's order.
    swap_msgs.sort_by_key(|m| m.0);
    let write = || -> std::io::Result<()> {
        let mut log = McapLog::create(&tmp, &topics)?;
        let mut pending = swap_msgs.iter().peekable();
        for m in &messages {
            if m.channel.id == Topic::Summary.id() {
                continue;
            }
            while let Some((lt, topic, data)) = pending.next_if(|s| s.0 < m.log_time) {
                log.write(*topic, *lt, data)?;
            }
            if let Some(t) = CHANNELS.iter().find(|t| t.id() == m.channel.id) {
                log.write(*t, m.log_time, &m.data)?;
            }
        }
        for (lt, topic, data) in pending {
            log.write(*topic, *lt, data)?;
        }
        log.finish(summary)
    };
    write().map_err(|e| err(CompleteStep::Write)(&e))?;
    std::fs::rename(&tmp, path).map_err(|e| err(CompleteStep::Replace)(&e))?;
    Ok(note)
}

/// Why [`complete_sil`] could not complete a run's log; the log at `path` is left as the plant
/// wrote it (or, after [`CompleteStep::Replace`], beside its completed copy).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CompleteError {
    pub step: CompleteStep,
    pub path: std::path::PathBuf,
    /// What the file system or the MCAP reader said.
    pub error: String,
}

/// Where [`complete_sil`] stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CompleteStep {
    /// The log could not be read.
    Read,
    /// The log is not an MCAP file the reader takes.
    Decode,
    /// The completed copy (`.mcap.tmp` beside it) could not be written.
    Write,
    /// The completed copy could not replace the log.
    Replace,
}

impl std::fmt::Display for CompleteError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let (p, e) = (self.path.display(), &self.error);
        match self.step {
            CompleteStep::Read => write!(f, "cannot read {p}: {e} (is the run folder readable?)"),
            CompleteStep::Decode => write!(
                f,
                "cannot read the MCAP log {p}: {e} (the plant did not finish it; its trace.csv \
                 holds the run)"
            ),
            CompleteStep::Write => write!(
                f,
                "cannot complete {p}: {e} (is there room in the run folder?)"
            ),
            CompleteStep::Replace => write!(
                f,
                "cannot replace {p}: {e} (the completed log is beside it, with the extension \
                 .mcap.tmp)"
            ),
        }
    }
}

impl std::error::Error for CompleteError {}
