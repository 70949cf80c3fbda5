//! The channels of the log: their topics, JSON Schemas and field names.
use msgs::command_flags;
use serde_json::{json, Value};

use crate::closed_loop::trace::REQUIRED_COLUMNS;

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

    /// Its JSON Schema: every field is required and no other is allowed, so a message either
    /// validates or says what is wrong.
    pub fn schema(self) -> Value {
        let numbers = |desc: &str, names: &[&str]| {
            let mut props = serde_json::Map::new();
            props.insert(
                "step".into(),
                json!({"type": "integer", "minimum": 0, "description": "control step index"}),
            );
            props.insert(
                "t".into(),
                json!({"type": "number", "description": "simulated time [s]"}),
            );
            for n in names {
                props.insert((*n).into(), json!({"type": ["number", "null"]}));
            }
            strict(
                json!({"title": self.schema_name(), "description": desc, "type": "object",
                          "properties": props}),
            )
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
                        .map(|n| ((*n).to_string(), json!({"type": ["number", "null"]})))
                        .collect();
                    strict(json!({"type": "object", "description": d, "properties": props}))
                };
                let p = s["properties"].as_object_mut().expect("an object");
                p.insert(
                    "pd".into(),
                    part("PD law on the state the controller flew on"),
                );
                p.insert("learned".into(), part("the command less PD"));
                p.insert("flags".into(), json!({"type": "integer", "minimum": 0}));
                p.insert(
                    "policy".into(),
                    json!({"type": "string", "description": "active policy hash"}),
                );
                for b in FLAG_NAMES {
                    p.insert(b.1.into(), json!({"type": "boolean"}));
                }
                strict(s)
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
            Topic::Timing => {
                let mut s = numbers(
                    "stamps of the step as times {sec, nsec}, exact in a JavaScript number \
                     (CLOCK_MONOTONIC; wall_time: UNIX time; null: the step had none), and \
                     latencies [us]",
                    &TIMING_LATENCIES,
                );
                let p = s["properties"].as_object_mut().expect("an object");
                for n in TIMING_STAMPS {
                    p.insert(n.into(), time_schema(true));
                }
                strict(s)
            }
            Topic::Events => strict(json!({
                "title": "foxglove.Log", "type": "object",
                "description": "a run event: envelope exits and returns, monitor trips, safe mode, policy changes and swaps",
                "properties": {
                    "timestamp": time_schema(false),
                    "level": {"type": "integer", "description": "1 debug, 2 info, 3 warning, 4 error"},
                    "message": {"type": "string"}, "name": {"type": "string"},
                    "file": {"type": "string"}, "line": {"type": "integer"},
                    "step": {"type": "integer", "minimum": 0}, "t": {"type": "number"},
                    "kind": {"type": "string"}
                }
            })),
            Topic::PolicySwaps => strict(json!({
                "title": "ttfs.PolicySwap", "type": "object",
                "description": "a policy swap the controller saw, as summary.json's policy_swaps",
                "properties": {
                    "step": {"type": ["integer", "null"]}, "t": {"type": ["number", "null"]},
                    "file": {"type": ["string", "null"]}, "hash": {"type": ["string", "null"]},
                    "outcome": {"type": "string"}, "reason": {"type": ["string", "null"]},
                    "source": {"type": ["string", "null"]}
                }
            })),
            Topic::Summary => strict(json!({
                "title": "ttfs.Summary", "type": "object",
                "description": "the run's summary (summary.json of a SIL run, report.json of an \
                    in-process run) at the run's last log time",
                "properties": {"t": {"type": "number", "description": "simulated time [s]"},
                               "summary": {"type": "object"}}
            })),
        }
    }
}

/// `schema` (an object schema) with every property it names required and no other allowed.
fn strict(mut schema: Value) -> Value {
    let names: Vec<Value> = schema["properties"]
        .as_object()
        .map(|p| p.keys().map(|k| Value::String(k.clone())).collect())
        .unwrap_or_default();
    if let Some(o) = schema.as_object_mut() {
        o.insert("required".into(), Value::Array(names));
        o.insert("additionalProperties".into(), Value::Bool(false));
    }
    schema
}

/// The schema of a time {sec, nsec} (Foxglove's `time`): nanoseconds as two integers, each
/// exact in a JavaScript number; `nullable`: null where there is no stamp.
fn time_schema(nullable: bool) -> Value {
    let ty = if nullable {
        json!(["object", "null"])
    } else {
        json!("object")
    };
    strict(json!({
        "title": "time", "type": ty,
        "properties": {
            "sec": {"type": "integer", "minimum": 0},
            "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}
        }
    }))
}

/// The fields of `/reference`: l_d, ldot_d, then the reference positions and velocities.
pub const REFERENCE_FIELDS: [&str; 14] = [
    "ld", "ldot_d", "x1", "y1", "x2", "y2", "x3", "y3", "vx1", "vy1", "vx2", "vy2", "vx3", "vy3",
];
pub(super) const TETHER_FIELDS: [&str; 13] = [
    "T12", "T23", "T13", "l12", "l23", "l13", "ld", "l12_err", "l23_err", "l13_err", "elong12",
    "elong23", "elong13",
];
pub(super) const TRACKING_FIELDS: [&str; 7] = [
    "sat1", "sat2", "sat3", "pos_err", "l12_err", "l23_err", "l13_err",
];
/// The stamps of `/timing`, each a time {sec, nsec}.
pub(super) const TIMING_STAMPS: [&str; 5] = [
    "state_published",
    "controller_received",
    "command_published",
    "plant_received",
    "wall_time",
];
/// The latencies of `/timing` [us].
pub(super) const TIMING_LATENCIES: [&str; 4] = [
    "controller_wake_us",
    "compute_us",
    "answer_us",
    "round_trip_us",
];

/// The command flags the log names (bit, field name, what an event says when it rises).
pub(super) const FLAG_NAMES: [(u32, &str, &str); 5] = [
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
pub(super) fn flag_event(bit: u32, rose: bool) -> Option<(&'static str, u8)> {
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
