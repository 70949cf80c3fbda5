//! Step records as protobuf messages: the encoder of every channel, with the reused buffers
//! of one run.
use controller::core::pd;
use controller::{ControllerConfig, Mode, Reference};
use msgs::{command_flags, Command, State};

use super::channels::{flag_event, Topic, CHANNELS, FLAG_NAMES};
use super::schema::Pb;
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

/// Turns each recorded step into the messages of the step channels and the events.
pub struct Encoder {
    config: ControllerConfig,
    estimated: bool,
    served: bool,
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

    /// The buffer of the step's next message, on `topic` at `log_time`.
    fn slot(&mut self, topic: Topic, log_time: u64) -> &mut Vec<u8> {
        if self.messages.len() == self.len {
            self.messages.push(Message {
                topic,
                log_time,
                data: Vec::with_capacity(512),
            });
        }
        let m = &mut self.messages[self.len];
        m.topic = topic;
        m.log_time = log_time;
        self.len += 1;
        &mut m.data
    }

    /// The step's messages: `row` as the trace has it, `stamps` of a served step.
    pub fn encode(&mut self, row: &Row<'_>, stamps: Option<&Stamps>) {
        self.len = 0;
        let s = row.state;
        let (k, t) = (s.step, s.t);
        let lt = log_time(t);
        let state_msg = |enc: &mut Encoder, topic: Topic, y: &[f64]| {
            let mut p = Pb::stepped(enc.slot(topic, lt), k, t);
            p.doubles(y);
        };
        state_msg(self, Topic::State, &s.y);
        state_msg(self, Topic::Measurement, &row.measured.y);
        if self.estimated {
            let e = row.estimate.copied().unwrap_or([f64::NAN; msgs::STATE_DIM]);
            state_msg(self, Topic::Estimate, &e);
        }
        self.command(row, lt);
        let r = row.reference;
        {
            let mut p = Pb::stepped(self.slot(Topic::Reference, lt), k, t);
            p.doubles(&[r.l, r.ldot]);
            p.doubles(&r.r);
            p.doubles(&r.v);
        }
        let lerr: [f64; 3] = std::array::from_fn(|j| s.tether_length(j) - r.l);
        {
            let el = row.elongations();
            let mut p = Pb::stepped(self.slot(Topic::Tethers, lt), k, t);
            p.doubles(row.tensions);
            p.doubles(&s.y[12..15]);
            p.double(r.l);
            p.doubles(&lerr);
            p.doubles(&el);
        }
        {
            let pos = s.positions();
            let sat: [f64; 3] = std::array::from_fn(|i| {
                ((pos[2 * i] - r.r[2 * i]).powi(2) + (pos[2 * i + 1] - r.r[2 * i + 1]).powi(2))
                    .sqrt()
            });
            let mut p = Pb::stepped(self.slot(Topic::Tracking, lt), k, t);
            p.doubles(&sat);
            p.double(row.position_error());
            p.doubles(&lerr);
        }
        if let (true, Some(st)) = (self.served, stamps) {
            self.timing(row, st, lt);
        }
        self.events(k, t, row.command);
    }

    /// `/command`: the applied command, its PD part on the state the controller flew on (the
    /// estimate with the filter, else the measurement) and the rest, the flags and the policy.
    fn command(&mut self, row: &Row<'_>, lt: u64) {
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
        let mut p = Pb::stepped(self.slot(Topic::Command, lt), row.state.step, row.state.t);
        p.doubles(&applied);
        p.nested(|q| q.doubles(&pd_cmd));
        p.nested(|q| q.doubles(&learned));
        p.uint64(c.flags as u64);
        p.hash(c.policy_hash);
        for (bit, _, _) in FLAG_NAMES {
            p.bool(c.flags & bit != 0);
        }
    }

    /// `/timing` of a served step: its stamps (0: the step had none), then its latencies [us]
    /// (NaN: the step had no answer).
    fn timing(&mut self, row: &Row<'_>, st: &Stamps, lt: u64) {
        let us = |a: u64, b: u64| {
            if a > 0 && b >= a {
                (b - a) as f64 * 1e-3
            } else {
                f64::NAN
            }
        };
        let c = row.command;
        let k = row.state.step;
        let answered = c.answers_step == k && c.published_ns > 0;
        let pub_ns = row.measured.published_ns;
        let recv = st.plant_received_ns.unwrap_or(0);
        let mut p = Pb::stepped(self.slot(Topic::Timing, lt), k, row.state.t);
        p.time(pub_ns);
        p.time(if answered { c.received_ns } else { 0 });
        p.time(if answered { c.published_ns } else { 0 });
        p.time(recv);
        p.time(st.wall_time_ns);
        if answered {
            p.double(us(pub_ns, c.received_ns));
            p.double(c.compute_ns as f64 * 1e-3);
            p.double(us(pub_ns, c.published_ns));
        } else {
            p.doubles(&[f64::NAN; 3]);
        }
        p.double(us(pub_ns, recv));
    }

    /// Events: flag edges, latch valves closing and policy changes, at the step where they
    /// show in the trace.
    fn events(&mut self, k: u64, t: f64, c: &Command) {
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
        write_event(
            self.slot(Topic::Events, log_time(t)),
            step,
            t,
            kind,
            level,
            text,
        );
    }
}

/// An `/events` message (foxglove.Log's fields, then ours) into `out`.
pub fn write_event(out: &mut Vec<u8>, step: u64, t: f64, kind: &str, level: u8, text: &str) {
    let mut p = Pb::new(out);
    p.time(log_time(t));
    p.uint64(level as u64);
    p.string(&format!("step {step}, t = {t} s: {text}"));
    p.string("ttfs");
    p.string("");
    p.fixed32(0);
    p.uint64(step);
    p.double(t);
    p.string(kind);
}

/// An `/events` message (foxglove.Log's fields, then ours).
pub fn event_message(step: u64, t: f64, kind: &str, level: u8, text: &str) -> Vec<u8> {
    let mut out = Vec::new();
    write_event(&mut out, step, t, kind, level, text);
    out
}

#[cfg(test)]
mod tests {
    use super::super::schema::{descriptor_set, to_json};
    use super::*;
    use serde_json::Value;

    /// `/timing` of a served step: every stamp a time {seconds, nanos} whose two integers are
    /// exact in a JavaScript number (a UNIX time in ns is above 2^53) and give back the
    /// nanoseconds; a stamp the step did not have is time 0, a latency it did not have NaN.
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
        let v = to_json(&descriptor_set(), "ttfs.Timing", &m.data).unwrap();
        let ns = |k: &str| {
            let t = &v[k];
            let (sec, nsec) = (t["seconds"].as_u64().unwrap(), t["nanos"].as_u64().unwrap());
            assert!(sec < 1 << 53 && nsec < 1_000_000_000, "{k}: {t}");
            sec * 1_000_000_000 + nsec
        };
        assert_eq!(ns("wall_time"), wall);
        assert_eq!(ns("state_published"), 123_456_789_012);
        assert_eq!(ns("controller_received"), 123_456_790_000);
        assert_eq!(ns("command_published"), 123_456_799_999);
        assert_eq!(ns("plant_received"), 0, "{v}");
        assert!(v["round_trip_us"].is_null(), "NaN: {v}");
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
                    events.push(to_json(&descriptor_set(), "foxglove.Log", &m.data).unwrap());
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
