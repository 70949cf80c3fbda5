//! The channels of the log: their topics, messages and field names.
use msgs::command_flags;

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
