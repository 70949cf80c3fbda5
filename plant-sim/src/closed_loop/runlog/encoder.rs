//! Step records as JSON messages: the encoder of every channel, with the reused buffers of one run.
use std::io::Write;

use controller::core::pd;
use controller::{ControllerConfig, Mode, Reference};
use msgs::{command_flags, State};
use serde_json::{json, Value};

use super::channels::{
    flag_event, state_fields, Topic, CHANNELS, COMMAND_FIELDS, FLAG_NAMES, REFERENCE_FIELDS,
    TETHER_FIELDS, TIMING_LATENCIES, TRACKING_FIELDS,
};
use crate::closed_loop::trace::Row;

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

/// A small JSON writer over a reused buffer (numbers in the shortest form that reads back
/// the same, the trace's numbers bit for bit, written by `zmij`, the formatter serde_json uses,
/// faster than the trace's `ryu`; a non-finite number is `null`, which JSON needs).
struct Json<'a> {
    out: &'a mut Vec<u8>,
    fmt: &'a mut zmij::Buffer,
    first: bool,
}

impl<'a> Json<'a> {
    fn object(out: &'a mut Vec<u8>, fmt: &'a mut zmij::Buffer, step: u64, t: f64) -> Json<'a> {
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
    /// A time of `ns` nanoseconds as {"sec", "nsec"} (each exact in a JavaScript number,
    /// which `ns` above 2^53 is not); 0, no stamp, is null.
    fn time(&mut self, k: &str, ns: u64) {
        self.key(k);
        if ns == 0 {
            self.out.extend_from_slice(b"null");
        } else {
            let _ = write!(
                self.out,
                "{{\"sec\":{},\"nsec\":{}}}",
                ns / 1_000_000_000,
                ns % 1_000_000_000
            );
        }
    }
    /// A policy hash as its 8 hex digits, a string.
    fn hash(&mut self, k: &str, v: u32) {
        self.key(k);
        let _ = write!(self.out, "\"{v:08x}\"");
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
    fmt: zmij::Buffer,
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
            fmt: zmij::Buffer::new(),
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

    fn slot(&mut self, topic: Topic, log_time: u64) -> (&mut Vec<u8>, &mut zmij::Buffer) {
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
            j.hash("policy", c.policy_hash);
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
            j.time("state_published", pub_ns);
            j.time(
                "controller_received",
                if answered { c.received_ns } else { 0 },
            );
            j.time(
                "command_published",
                if answered { c.published_ns } else { 0 },
            );
            j.time("plant_received", recv);
            if answered {
                j.num("controller_wake_us", us(pub_ns, c.received_ns));
                j.num("compute_us", c.compute_ns as f64 * 1e-3);
                j.num("answer_us", us(pub_ns, c.published_ns));
            } else {
                j.nums(&TIMING_LATENCIES[..3], &[f64::NAN; 3]);
            }
            j.num("round_trip_us", us(pub_ns, recv));
            j.time("wall_time", st.wall_time_ns);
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
        // An isolation: a latch valve closed (it stays closed, so each bit rises once).
        let closed = c.flags & !self.last_flags & command_flags::VALVES_CLOSED;
        for axis in (0..6).filter(|&k| closed & command_flags::valve_closed(k) != 0) {
            let text = format!(
                "latch valve of thrust axis {axis} ({}) closed: a lost thruster from now on",
                crate::plant::faults::AXIS_NAMES[axis]
            );
            self.event(k, t, "thruster_isolated", 3, &text);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// `/timing` of a served step: every stamp a time {sec, nsec} whose two integers are exact
    /// in a JavaScript number (a UNIX time in ns is above 2^53) and give back the nanoseconds;
    /// a stamp the step did not have is null.
    #[test]
    fn timing_stamps_are_times_that_javascript_keeps_exact() {
        let s = crate::closed_loop::scenario::Scenario::default();
        let mut enc = Encoder::new(s.controller_config(), false, true);
        let state = State {
            published_ns: 123_456_789_012,
            ..State::new(7, 0.07, [1.0; msgs::STATE_DIM])
        };
        let command = msgs::Command {
            answers_step: 7,
            received_ns: 123_456_790_000,
            published_ns: 123_456_799_999,
            ..msgs::Command::default()
        };
        let reference = Reference::at(0.07, &s.controller_config().reference);
        let row = Row {
            state: &state,
            tensions: &[0.0; 3],
            command: &command,
            reference: &reference,
            measured: &state,
            estimate: None,
        };
        let wall = 1_798_000_000_123_456_789_u64;
        assert!(wall > 1 << 53);
        let stamps = Stamps {
            plant_received_ns: None,
            wall_time_ns: wall,
        };
        enc.encode(&row, Some(&stamps));
        let m = enc.messages[..enc.len]
            .iter()
            .find(|m| m.topic == Topic::Timing)
            .expect("a /timing message");
        let v: Value = serde_json::from_slice(&m.data).unwrap();
        let ns = |k: &str| {
            let t = &v[k];
            let (sec, nsec) = (t["sec"].as_u64().unwrap(), t["nsec"].as_u64().unwrap());
            assert!(sec < 1 << 53 && nsec < 1_000_000_000, "{k}: {t}");
            sec * 1_000_000_000 + nsec
        };
        assert_eq!(ns("wall_time"), wall);
        assert_eq!(ns("state_published"), 123_456_789_012);
        assert_eq!(ns("controller_received"), 123_456_790_000);
        assert_eq!(ns("command_published"), 123_456_799_999);
        assert!(v["plant_received"].is_null(), "{v}");
        assert!(
            (v["answer_us"].as_f64().unwrap() - 10.987).abs() < 1e-9,
            "{v}"
        );
        // No field is an integer past 2^53.
        fn check(v: &Value) {
            match v {
                Value::Number(n) => assert!(n.as_u64().is_none_or(|x| x < 1 << 53), "{n}"),
                Value::Object(o) => o.values().for_each(check),
                _ => {}
            }
        }
        check(&v);
    }

    /// A closed latch valve is an `/events` message at the step whose command first carries
    /// it, and only there.
    #[test]
    fn a_closed_latch_valve_is_one_isolation_event() {
        let s = crate::closed_loop::scenario::Scenario::default();
        let mut enc = Encoder::new(s.controller_config(), false, false);
        let reference = Reference::at(0.0, &s.controller_config().reference);
        let mut events = Vec::new();
        for (k, flags) in [
            0,
            command_flags::SATELLITE_FAULT_DETECTED | command_flags::valve_closed(3),
            command_flags::SATELLITE_FAULT_DETECTED | command_flags::valve_closed(3),
        ]
        .into_iter()
        .enumerate()
        {
            let state = State::new(k as u64, k as f64 * 0.01, [1.0; msgs::STATE_DIM]);
            let command = msgs::Command {
                answers_step: k as u64,
                flags,
                ..msgs::Command::default()
            };
            let row = Row {
                state: &state,
                tensions: &[0.0; 3],
                command: &command,
                reference: &reference,
                measured: &state,
                estimate: None,
            };
            enc.encode(&row, None);
            for m in enc.messages[..enc.len].iter() {
                if m.topic == Topic::Events {
                    events.push(serde_json::from_slice::<Value>(&m.data).unwrap());
                }
            }
        }
        assert_eq!(events.len(), 1, "{events:?}");
        assert_eq!(events[0]["kind"], "thruster_isolated");
        assert_eq!(events[0]["step"], 1);
        assert!(
            events[0]["message"]
                .as_str()
                .unwrap()
                .contains("thrust axis 3 (uy2) closed"),
            "{}",
            events[0]
        );
    }
}
