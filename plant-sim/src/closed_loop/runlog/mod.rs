//! The run log: every recorded step as JSON messages on named channels, written into
//! `run.mcap` (MCAP, the format Foxglove, PlotJuggler and ROS 2 bags use) and served live over
//! the Foxglove WebSocket protocol ([`live`]).
//!
//! Each channel carries a JSON Schema (`jsonschema` encoding), so a viewer reads it without a
//! plugin. Log time is the plant's simulated time in nanoseconds; SIL runs add the wall-clock
//! and monotonic stamps of each step on `/timing`. [`CHANNELS`] lists them; the step channels
//! are written by the [`crate::closed_loop::runner::Recorder`] on the thread that writes the
//! trace, between two steps, exactly as the trace is.
use std::collections::BTreeMap;
use std::io::{Seek, Write};

use controller::core::pd;
use controller::{ControllerConfig, Mode, Reference};
use msgs::{command_flags, State};
use serde_json::{json, Value};

use crate::closed_loop::scenario::Scenario;
use crate::closed_loop::trace::{Row, REQUIRED_COLUMNS};

pub mod live;

/// The state fields, in [`State::y`]'s order (the trace's column names).
pub fn state_fields() -> &'static [&'static str] {
    &REQUIRED_COLUMNS[1..19]
}

/// The command fields: reel voltages [V], then thrusts [m/s^2].
pub const COMMAND_FIELDS: [&str; 9] = [
    "nu1", "nu2", "nu3", "ux1", "uy1", "ux2", "uy2", "ux3", "uy3",
];

/// One channel of the log.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Topic {
    State,
    Measurement,
    Estimate,
    Command,
    Reference,
    Tethers,
    Tracking,
    Timing,
    Events,
    PolicySwaps,
    Summary,
}

/// Every channel, in the order of their ids (1-based in the file and on the live socket).
pub const CHANNELS: [Topic; 11] = [
    Topic::State,
    Topic::Measurement,
    Topic::Estimate,
    Topic::Command,
    Topic::Reference,
    Topic::Tethers,
    Topic::Tracking,
    Topic::Timing,
    Topic::Events,
    Topic::PolicySwaps,
    Topic::Summary,
];

impl Topic {
    /// The topic name.
    pub fn name(self) -> &'static str {
        match self {
            Topic::State => "/state",
            Topic::Measurement => "/measurement",
            Topic::Estimate => "/estimate",
            Topic::Command => "/command",
            Topic::Reference => "/reference",
            Topic::Tethers => "/tethers",
            Topic::Tracking => "/tracking",
            Topic::Timing => "/timing",
            Topic::Events => "/events",
            Topic::PolicySwaps => "/policy_swaps",
            Topic::Summary => "/summary",
        }
    }

    /// The channel id (its place in [`CHANNELS`], from 1).
    pub fn id(self) -> u16 {
        CHANNELS.iter().position(|&t| t == self).unwrap_or(0) as u16 + 1
    }

    /// The schema's name. `/events` is `foxglove.Log` (with extra fields), so that Foxglove's
    /// Log panel lists the run's events.
    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::State => "ttfs.State",
            Topic::Measurement => "ttfs.Measurement",
            Topic::Estimate => "ttfs.Estimate",
            Topic::Command => "ttfs.Command",
            Topic::Reference => "ttfs.Reference",
            Topic::Tethers => "ttfs.Tethers",
            Topic::Tracking => "ttfs.Tracking",
            Topic::Timing => "ttfs.Timing",
            Topic::Events => "foxglove.Log",
            Topic::PolicySwaps => "ttfs.PolicySwap",
            Topic::Summary => "ttfs.Summary",
        }
    }

    /// Its JSON Schema.
    pub fn schema(self) -> Value {
        let numbers = |desc: &str, names: &[&str]| {
            let mut props = serde_json::Map::new();
            props.insert(
                "step".into(),
                json!({"type": "integer", "description": "control step index"}),
            );
            props.insert(
                "t".into(),
                json!({"type": "number", "description": "simulated time [s]"}),
            );
            for n in names {
                props.insert((*n).into(), json!({"type": ["number", "null"]}));
            }
            json!({"title": self.schema_name(), "description": desc, "type": "object",
                   "properties": props})
        };
        match self {
            Topic::State => numbers(
                "the plant's true state: positions [m], velocities [m/s], tether lengths [m] and rates [m/s]",
                state_fields(),
            ),
            Topic::Measurement => numbers(
                "the state the controller's sensors gave (the truth without [sensors])",
                state_fields(),
            ),
            Topic::Estimate => numbers(
                "the navigation filter's estimate (null when the applied command carried none)",
                state_fields(),
            ),
            Topic::Command => {
                let mut s = numbers(
                    "the applied command (after the plant's limits), its PD part and the rest \
                     (the learned terms: the command less PD)",
                    &COMMAND_FIELDS,
                );
                let part = |d: &str| {
                    let props: serde_json::Map<String, Value> = COMMAND_FIELDS
                        .iter()
                        .map(|n| ((*n).to_string(), json!({"type": "number"})))
                        .collect();
                    json!({"type": "object", "description": d, "properties": props})
                };
                let p = s["properties"].as_object_mut().expect("an object");
                p.insert(
                    "pd".into(),
                    part("PD law on the state the controller flew on"),
                );
                p.insert("learned".into(), part("the command less PD"));
                p.insert("flags".into(), json!({"type": "integer"}));
                p.insert(
                    "policy".into(),
                    json!({"type": "string", "description": "active policy hash"}),
                );
                for b in FLAG_NAMES {
                    p.insert(b.1.into(), json!({"type": "boolean"}));
                }
                s
            }
            Topic::Reference => numbers(
                "the reference: desired length and reel speed, positions and velocities",
                &REFERENCE_FIELDS,
            ),
            Topic::Tethers => numbers(
                "tensions [N], lengths and their error to the reference [m], elongations",
                &TETHER_FIELDS,
            ),
            Topic::Tracking => numbers(
                "position error per satellite |r_i - r_i^d| [m], the largest axis error, tether length errors",
                &TRACKING_FIELDS,
            ),
            Topic::Timing => numbers(
                "stamps of the step (CLOCK_MONOTONIC ns; wall_time_ns: UNIX time ns) and latencies [us]",
                &TIMING_FIELDS,
            ),
            Topic::Events => json!({
                "title": "foxglove.Log", "type": "object",
                "description": "a run event: envelope exits and returns, monitor trips, safe mode, policy changes and swaps",
                "properties": {
                    "timestamp": {"type": "object", "properties": {
                        "sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
                    "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error"},
                    "message": {"type": "string"}, "name": {"type": "string"},
                    "file": {"type": "string"}, "line": {"type": "integer"},
                    "step": {"type": "integer"}, "t": {"type": "number"},
                    "kind": {"type": "string"}
                }
            }),
            Topic::PolicySwaps => json!({
                "title": "ttfs.PolicySwap", "type": "object",
                "description": "a policy swap the controller saw, as summary.json's policy_swaps",
                "properties": {
                    "step": {"type": ["integer", "null"]}, "t": {"type": ["number", "null"]},
                    "file": {"type": ["string", "null"]}, "hash": {"type": ["string", "null"]},
                    "outcome": {"type": "string"}, "reason": {"type": ["string", "null"]},
                    "source": {"type": ["string", "null"]}
                }
            }),
            Topic::Summary => json!({
                "title": "ttfs.Summary", "type": "object",
                "description": "the run's summary (summary.json of a SIL run, report.json of an in-process run)",
                "properties": {"step": {"type": "integer"}, "t": {"type": "number"},
                               "summary": {"type": "object"}}
            }),
        }
    }
}

const REFERENCE_FIELDS: [&str; 14] = [
    "ld", "ldot_d", "x1", "y1", "x2", "y2", "x3", "y3", "vx1", "vy1", "vx2", "vy2", "vx3", "vy3",
];
const TETHER_FIELDS: [&str; 13] = [
    "T12", "T23", "T13", "l12", "l23", "l13", "ld", "l12_err", "l23_err", "l13_err", "elong12",
    "elong23", "elong13",
];
const TRACKING_FIELDS: [&str; 7] = [
    "sat1", "sat2", "sat3", "pos_err", "l12_err", "l23_err", "l13_err",
];
const TIMING_FIELDS: [&str; 9] = [
    "state_published_ns",
    "controller_received_ns",
    "command_published_ns",
    "plant_received_ns",
    "controller_wake_us",
    "compute_us",
    "answer_us",
    "round_trip_us",
    "wall_time_ns",
];

/// The command flags the log names (bit, field name, what an event says when it rises).
const FLAG_NAMES: [(u32, &str, &str); 5] = [
    (
        command_flags::POLICY_ACTIVE,
        "policy_active",
        "a learned term flies",
    ),
    (
        command_flags::MONITOR_TRIPPED,
        "monitor_tripped",
        "safety monitor tripped: PD alone",
    ),
    (
        command_flags::SAFE_MODE,
        "safe_mode",
        "safe mode: the plant applies the safe command",
    ),
    (
        command_flags::TETHER_OUTSIDE_ENVELOPE,
        "tether_outside_envelope",
        "tether policy outside its envelope: PD flies the tethers alone",
    ),
    (
        command_flags::SATELLITE_OUTSIDE_ENVELOPE,
        "satellite_outside_envelope",
        "satellite policy outside its envelope: PD flies the satellites alone",
    ),
];

/// The event kinds a flag's rise and fall give.
fn flag_event(bit: u32, rose: bool) -> Option<(&'static str, u8)> {
    Some(match (bit, rose) {
        (command_flags::MONITOR_TRIPPED, true) => ("monitor_trip", 3),
        (command_flags::MONITOR_TRIPPED, false) => ("monitor_clear", 2),
        (command_flags::SAFE_MODE, true) => ("safe_mode_enter", 4),
        (command_flags::SAFE_MODE, false) => ("safe_mode_exit", 2),
        (command_flags::TETHER_OUTSIDE_ENVELOPE, true) => ("tether_envelope_exit", 3),
        (command_flags::TETHER_OUTSIDE_ENVELOPE, false) => ("tether_envelope_return", 2),
        (command_flags::SATELLITE_OUTSIDE_ENVELOPE, true) => ("satellite_envelope_exit", 3),
        (command_flags::SATELLITE_OUTSIDE_ENVELOPE, false) => ("satellite_envelope_return", 2),
        _ => return None,
    })
}

/// Simulated time `t` [s] as log time [ns].
pub fn log_time(t: f64) -> u64 {
    (t.max(0.0) * 1e9).round() as u64
}

/// The stamps of a served step (SIL): what `/timing` carries.
#[derive(Debug, Clone, Copy, Default)]
pub struct Stamps {
    /// When the plant received the answer (CLOCK_MONOTONIC ns; none: no answer this step).
    pub plant_received_ns: Option<u64>,
    /// UNIX time of the step's record [ns].
    pub wall_time_ns: u64,
}

/// One encoded message.
#[derive(Debug, Clone)]
pub struct Message {
    pub topic: Topic,
    pub log_time: u64,
    pub data: Vec<u8>,
}

/// A small JSON writer over a reused buffer (numbers in the shortest round-trip form, as the
/// trace prints them; a non-finite number is `null`, which JSON needs).
struct Json<'a> {
    out: &'a mut Vec<u8>,
    fmt: &'a mut ryu::Buffer,
    first: bool,
}

impl<'a> Json<'a> {
    fn object(out: &'a mut Vec<u8>, fmt: &'a mut ryu::Buffer, step: u64, t: f64) -> Json<'a> {
        out.clear();
        out.push(b'{');
        let mut j = Json {
            out,
            fmt,
            first: true,
        };
        j.int("step", step);
        j.num("t", t);
        j
    }
    fn key(&mut self, k: &str) {
        if !self.first {
            self.out.push(b',');
        }
        self.first = false;
        self.out.push(b'"');
        self.out.extend_from_slice(k.as_bytes());
        self.out.extend_from_slice(b"\":");
    }
    fn num(&mut self, k: &str, v: f64) {
        self.key(k);
        if v.is_finite() {
            self.out
                .extend_from_slice(self.fmt.format_finite(v).as_bytes());
        } else {
            self.out.extend_from_slice(b"null");
        }
    }
    fn nums(&mut self, ks: &[&str], vs: &[f64]) {
        for (k, &v) in ks.iter().zip(vs) {
            self.num(k, v);
        }
    }
    fn int(&mut self, k: &str, v: u64) {
        self.key(k);
        let _ = write!(self.out, "{v}");
    }
    fn raw(&mut self, k: &str, v: &str) {
        self.key(k);
        self.out.extend_from_slice(v.as_bytes());
    }
    fn open(&mut self, k: &str) {
        self.key(k);
        self.out.push(b'{');
        self.first = true;
    }
    fn close(&mut self) {
        self.out.push(b'}');
        self.first = false;
    }
    fn end(self) {
        self.out.push(b'}');
    }
}

/// Turns each recorded step into the messages of the step channels and the events.
pub struct Encoder {
    config: ControllerConfig,
    estimated: bool,
    served: bool,
    fmt: ryu::Buffer,
    last_flags: u32,
    last_policy: Option<u32>,
    /// The step's messages, reused from step to step (only `len` of them are this step's).
    pub messages: Vec<Message>,
    pub len: usize,
}

impl Encoder {
    /// An encoder for a run flying `config`; `estimated`: the run flies the navigation filter
    /// (`/estimate`), `served`: a SIL plant (`/timing`).
    pub fn new(config: ControllerConfig, estimated: bool, served: bool) -> Encoder {
        Encoder {
            config,
            estimated,
            served,
            fmt: ryu::Buffer::new(),
            last_flags: 0,
            last_policy: None,
            messages: Vec::new(),
            len: 0,
        }
    }

    /// The channels this run writes.
    pub fn topics(&self) -> Vec<Topic> {
        CHANNELS
            .iter()
            .copied()
            .filter(|t| match t {
                Topic::Estimate => self.estimated,
                Topic::Timing => self.served,
                _ => true,
            })
            .collect()
    }

    fn slot(&mut self, topic: Topic, log_time: u64) -> (&mut Vec<u8>, &mut ryu::Buffer) {
        if self.messages.len() == self.len {
            self.messages.push(Message {
                topic,
                log_time,
                data: Vec::with_capacity(1024),
            });
        }
        let m = &mut self.messages[self.len];
        m.topic = topic;
        m.log_time = log_time;
        self.len += 1;
        (&mut m.data, &mut self.fmt)
    }

    /// The step's messages: `row` as the trace has it, `stamps` of a served step.
    pub fn encode(&mut self, row: &Row<'_>, stamps: Option<&Stamps>) {
        self.len = 0;
        let s = row.state;
        let (k, t) = (s.step, s.t);
        let lt = log_time(t);
        let state_msg = |enc: &mut Encoder, topic: Topic, y: &[f64]| {
            let (out, fmt) = enc.slot(topic, lt);
            let mut j = Json::object(out, fmt, k, t);
            j.nums(state_fields(), y);
            j.end();
        };
        state_msg(self, Topic::State, &s.y);
        state_msg(self, Topic::Measurement, &row.measured.y);
        if self.estimated {
            let e = row.estimate.copied().unwrap_or([f64::NAN; msgs::STATE_DIM]);
            state_msg(self, Topic::Estimate, &e);
        }
        // PD on the state the controller flew on: the estimate with the filter, else the
        // measurement.
        let flown = match row.estimate {
            Some(e) if e.iter().all(|v| v.is_finite()) => State {
                y: *e,
                ..*row.measured
            },
            _ => *row.measured,
        };
        let mut pd_cmd = [0.0; 9];
        if self.config.mode == Mode::Pd {
            let r = Reference::at(flown.t, &self.config.reference);
            pd_cmd[..3].copy_from_slice(&pd::reel_voltage(&self.config.gains, &flown, &r));
            pd_cmd[3..].copy_from_slice(&pd::thrust(&self.config.gains, &flown, &r));
        }
        let c = row.command;
        let mut applied = [0.0; 9];
        applied[..3].copy_from_slice(&c.nu);
        applied[3..].copy_from_slice(&c.u);
        let learned: [f64; 9] = std::array::from_fn(|i| applied[i] - pd_cmd[i]);
        {
            let (out, fmt) = self.slot(Topic::Command, lt);
            let mut j = Json::object(out, fmt, k, t);
            j.nums(&COMMAND_FIELDS, &applied);
            j.open("pd");
            j.nums(&COMMAND_FIELDS, &pd_cmd);
            j.close();
            j.open("learned");
            j.nums(&COMMAND_FIELDS, &learned);
            j.close();
            j.int("flags", c.flags as u64);
            j.raw("policy", &format!("\"{:08x}\"", c.policy_hash));
            for (bit, name, _) in FLAG_NAMES {
                j.raw(name, if c.flags & bit != 0 { "true" } else { "false" });
            }
            j.end();
        }
        let r = row.reference;
        {
            let (out, fmt) = self.slot(Topic::Reference, lt);
            let mut j = Json::object(out, fmt, k, t);
            j.nums(&REFERENCE_FIELDS[..2], &[r.l, r.ldot]);
            j.nums(&REFERENCE_FIELDS[2..8], &r.r);
            j.nums(&REFERENCE_FIELDS[8..], &r.v);
            j.end();
        }
        let lerr: [f64; 3] = std::array::from_fn(|j| s.tether_length(j) - r.l);
        {
            let el = row.elongations();
            let (out, fmt) = self.slot(Topic::Tethers, lt);
            let mut j = Json::object(out, fmt, k, t);
            j.nums(&TETHER_FIELDS[..3], row.tensions);
            j.nums(&TETHER_FIELDS[3..6], &s.y[12..15]);
            j.num("ld", r.l);
            j.nums(&TETHER_FIELDS[7..10], &lerr);
            j.nums(&TETHER_FIELDS[10..], &el);
            j.end();
        }
        {
            let pos = s.positions();
            let sat: [f64; 3] = std::array::from_fn(|i| {
                ((pos[2 * i] - r.r[2 * i]).powi(2) + (pos[2 * i + 1] - r.r[2 * i + 1]).powi(2))
                    .sqrt()
            });
            let pe = row.position_error();
            let (out, fmt) = self.slot(Topic::Tracking, lt);
            let mut j = Json::object(out, fmt, k, t);
            j.nums(&TRACKING_FIELDS[..3], &sat);
            j.num("pos_err", pe);
            j.nums(&TRACKING_FIELDS[4..], &lerr);
            j.end();
        }
        if let (true, Some(st)) = (self.served, stamps) {
            let us = |a: u64, b: u64| {
                if a > 0 && b >= a {
                    (b - a) as f64 * 1e-3
                } else {
                    f64::NAN
                }
            };
            let answered = c.answers_step == k && c.published_ns > 0;
            let pub_ns = row.measured.published_ns;
            let recv = st.plant_received_ns.unwrap_or(0);
            let (out, fmt) = self.slot(Topic::Timing, lt);
            let mut j = Json::object(out, fmt, k, t);
            j.int("state_published_ns", pub_ns);
            j.int(
                "controller_received_ns",
                if answered { c.received_ns } else { 0 },
            );
            j.int(
                "command_published_ns",
                if answered { c.published_ns } else { 0 },
            );
            j.int("plant_received_ns", recv);
            if answered {
                j.num("controller_wake_us", us(pub_ns, c.received_ns));
                j.num("compute_us", c.compute_ns as f64 * 1e-3);
                j.num("answer_us", us(pub_ns, c.published_ns));
            } else {
                j.nums(&TIMING_FIELDS[4..7], &[f64::NAN; 3]);
            }
            j.num("round_trip_us", us(pub_ns, recv));
            j.int("wall_time_ns", st.wall_time_ns);
            j.end();
        }
        // Events: flag edges and policy changes, at the step where they show in the trace.
        for (bit, _, _) in FLAG_NAMES {
            let (was, is) = (self.last_flags & bit != 0, c.flags & bit != 0);
            if was != is {
                if let Some((kind, level)) = flag_event(bit, is) {
                    let text = match FLAG_NAMES.iter().find(|f| f.0 == bit) {
                        Some(f) if is => f.2.to_string(),
                        Some(f) => format!("{} ended", f.1.replace('_', " ")),
                        None => String::new(),
                    };
                    self.event(k, t, kind, level, &text);
                }
            }
        }
        if self.last_policy.is_some_and(|p| p != c.policy_hash) {
            let text = format!(
                "active policy {:08x} -> {:08x}",
                self.last_policy.unwrap_or(0),
                c.policy_hash
            );
            self.event(k, t, "policy_change", 2, &text);
        }
        self.last_flags = c.flags;
        self.last_policy = Some(c.policy_hash);
    }

    fn event(&mut self, step: u64, t: f64, kind: &str, level: u8, text: &str) {
        let lt = log_time(t);
        let (out, _) = self.slot(Topic::Events, lt);
        out.clear();
        let v = event_json(step, t, kind, level, text);
        serde_json::to_writer(&mut *out, &v).expect("JSON into memory");
    }
}

/// An `/events` message (foxglove.Log fields, then ours).
pub fn event_json(step: u64, t: f64, kind: &str, level: u8, text: &str) -> Value {
    let lt = log_time(t);
    json!({
        "timestamp": {"sec": lt / 1_000_000_000, "nsec": lt % 1_000_000_000},
        "level": level, "message": format!("step {step}, t = {t} s: {text}"),
        "name": "ttfs", "file": "", "line": 0,
        "step": step, "t": t, "kind": kind,
    })
}

/// A sink the MCAP writer takes: a file, or memory in the benches.
pub trait WriteSeek: Write + Seek + Send {}
impl<T: Write + Seek + Send> WriteSeek for T {}

/// The name of the log beside `trace.csv`.
pub const FILE_NAME: &str = "run.mcap";

fn mcap_err(e: mcap::McapError) -> std::io::Error {
    std::io::Error::other(format!("writing the MCAP log: {e}"))
}

/// `run.mcap` being written.
pub struct McapLog {
    writer: mcap::Writer<Box<dyn WriteSeek>>,
    seq: u32,
    last_time: u64,
}

impl McapLog {
    /// Starts a log with `topics` in `sink`.
    pub fn new(sink: Box<dyn WriteSeek>, topics: &[Topic]) -> std::io::Result<McapLog> {
        let opts = mcap::WriteOptions::new()
            .profile("")
            .compression(Some(mcap::Compression::Lz4))
            .library(format!("ttfs {}", env!("CARGO_PKG_VERSION")));
        let mut writer = opts.create(sink).map_err(mcap_err)?;
        for &t in topics {
            let schema = serde_json::to_vec(&t.schema()).expect("JSON into memory");
            let sid = writer
                .add_schema_with_id(t.id(), t.schema_name(), "jsonschema", &schema)
                .map_err(mcap_err)?;
            writer
                .add_channel_with_id(t.id(), sid, t.name(), "json", &BTreeMap::new())
                .map_err(mcap_err)?;
        }
        Ok(McapLog {
            writer,
            seq: 0,
            last_time: 0,
        })
    }

    /// Creates `path` and starts a log in it.
    pub fn create(path: &std::path::Path, topics: &[Topic]) -> std::io::Result<McapLog> {
        let f = std::fs::File::create(path).map_err(|e| {
            std::io::Error::new(e.kind(), format!("cannot create {}: {e}", path.display()))
        })?;
        McapLog::new(
            Box::new(std::io::BufWriter::with_capacity(1 << 16, f)),
            topics,
        )
    }

    /// Writes one message.
    pub fn write(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> std::io::Result<()> {
        self.seq = self.seq.wrapping_add(1);
        self.last_time = self.last_time.max(log_time);
        self.writer
            .write_to_known_channel(
                &mcap::records::MessageHeader {
                    channel_id: topic.id(),
                    sequence: self.seq,
                    log_time,
                    publish_time: log_time,
                },
                data,
            )
            .map_err(mcap_err)
    }

    /// Writes `summary` on `/summary` at the last log time and closes the file.
    pub fn finish(mut self, summary: &Value) -> std::io::Result<()> {
        let last = self.last_time;
        let msg = summary_json(last, summary);
        self.write(Topic::Summary, last, &msg)?;
        self.writer.finish().map_err(mcap_err)?;
        let mut sink = self.writer.into_inner();
        sink.flush()
    }
}

/// A `/summary` message at log time `lt`.
pub fn summary_json(lt: u64, summary: &Value) -> Vec<u8> {
    serde_json::to_vec(&json!({"step": Value::Null, "t": lt as f64 * 1e-9, "summary": summary}))
        .expect("JSON into memory")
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
    pub fn with_mcap(mut self, sink: Box<dyn WriteSeek>) -> std::io::Result<RunLog> {
        self.mcap = Some(McapLog::new(sink, &self.encoder.topics())?);
        Ok(self)
    }

    /// Writes the log into the file `path` (MCAP).
    pub fn with_mcap_file(mut self, path: &std::path::Path) -> std::io::Result<RunLog> {
        self.mcap = Some(McapLog::create(path, &self.encoder.topics())?);
        Ok(self)
    }

    /// Serves the log live on `addr` (loopback only).
    pub fn with_live(mut self, addr: std::net::SocketAddr) -> Result<RunLog, String> {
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
            let data = summary_json(lt, summary);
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
/// `/events` at its step (`dt` apart), and `summary` (summary.json) on `/summary` in place
/// of the plant's report. The file is rewritten beside and renamed over, so a failure leaves
/// the plant's file as it was. A file cut short (a killed plant) keeps every message up to
/// the cut, and the returned note says where it stopped.
pub fn complete_sil(
    path: &std::path::Path,
    swaps: &[Value],
    summary: &Value,
    dt: f64,
) -> Result<Option<String>, String> {
    let err = |what: &str, e: &dyn std::fmt::Display| format!("{what} {}: {e}", path.display());
    let bytes = std::fs::read(path).map_err(|e| err("cannot read", &e))?;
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
        Err(e) => return Err(err("cannot read the MCAP log", &e)),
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
    let write = || -> std::io::Result<()> {
        let mut log = McapLog::create(&tmp, &topics)?;
        for m in &messages {
            if m.channel.id == Topic::Summary.id() {
                continue;
            }
            if let Some(t) = CHANNELS.iter().find(|t| t.id() == m.channel.id) {
                log.write(*t, m.log_time, &m.data)?;
            }
        }
        for s in swaps {
            let step = s.get("at_step").and_then(Value::as_u64);
            let lt = step.map_or(log.last_time, |k| log_time(k as f64 * dt));
            let t = lt as f64 * 1e-9;
            let hash = s.get("hash").and_then(Value::as_str);
            let outcome = s
                .get("outcome")
                .and_then(Value::as_str)
                .unwrap_or("unknown");
            let reason = s.get("reason").and_then(Value::as_str);
            let file = s.get("file").and_then(Value::as_str);
            let source = s.get("source").and_then(Value::as_str);
            let msg = json!({
                "step": step, "t": t, "file": file, "hash": hash, "outcome": outcome,
                "reason": reason, "source": source,
            });
            log.write(Topic::PolicySwaps, lt, &serde_json::to_vec(&msg)?)?;
            let text = format!(
                "policy swap {}: {}{}{}",
                hash.unwrap_or("-"),
                outcome,
                file.map(|f| format!(" ({f})")).unwrap_or_default(),
                reason.map(|r| format!(": {r}")).unwrap_or_default(),
            );
            let level = if outcome == "accepted" { 2 } else { 3 };
            let ev = event_json(step.unwrap_or(0), t, "policy_swap", level, &text);
            log.write(Topic::Events, lt, &serde_json::to_vec(&ev)?)?;
        }
        log.finish(summary)
    };
    write().map_err(|e| err("cannot complete", &e))?;
    std::fs::rename(&tmp, path).map_err(|e| err("cannot replace", &e))?;
    Ok(note)
}
