//! Every type that crosses a process boundary or a file in ttfs.
//!
//! The plant publishes a [`State`] every control period; the controller answers with a
//! [`Command`]. Both are fixed-size `#[repr(C)]` values with no pointers, so they can be
//! placed in iceoryx2 shared memory as they are (enable the `ipc` feature for the
//! `ZeroCopySend` derive) and copied bit for bit. With `ipc`, [`ipc`] declares the services
//! they travel on, once for every process.
//!
//! Index conventions (docs/model.md, "Frame and state"): satellites 1..3 are indices 0..3;
//! tethers are `l1 = l12`, `l2 = l23`, `l3 = l13`.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

#[cfg(feature = "alloc")]
extern crate alloc;

pub mod config;
pub mod estimator;
#[cfg(feature = "std")]
pub mod exit;
#[cfg(feature = "std")]
pub mod file;
#[cfg(feature = "std")]
pub mod folder;
pub mod frame;
#[cfg(feature = "ipc")]
pub mod ipc;
pub mod policy;

#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;

/// Number of plant state values: 6 positions, 6 velocities, 3 tether lengths, 3 reel speeds.
pub const STATE_DIM: usize = 18;
/// Number of satellites.
pub const SATELLITES: usize = 3;
/// Number of tethers.
pub const TETHERS: usize = 3;
/// The satellite pair joined by each tether, in tether order (l12, l23, l13).
pub const TETHER_ENDS: [(usize, usize); TETHERS] = [(0, 1), (1, 2), (0, 2)];

/// Offsets of each block inside [`State::y`].
pub mod layout {
    /// x1, y1, x2, y2, x3, y3 [m]
    pub const POSITION: usize = 0;
    /// vx1, vy1, vx2, vy2, vx3, vy3 [m/s]
    pub const VELOCITY: usize = 6;
    /// l12, l23, l13 [m]
    pub const LENGTH: usize = 12;
    /// l12dot, l23dot, l13dot [m/s]
    pub const REEL_SPEED: usize = 15;
}

/// Bits of [`State::flags`].
pub mod state_flags {
    /// This is the last state of the run; no command is needed after it.
    pub const FINAL: u32 = 1 << 0;
    /// The plant applied a safe command over the previous period (controller silent).
    pub const SAFE_MODE: u32 = 1 << 1;
}

/// Bits of [`Command::flags`].
pub mod command_flags {
    /// A learned compensator contributed to this command.
    pub const POLICY_ACTIVE: u32 = 1 << 0;
    /// The safety monitor holds the controller at PD only.
    pub const MONITOR_TRIPPED: u32 = 1 << 1;
    /// Every output is zero because the controller runs in "none" mode.
    pub const OPEN_LOOP: u32 = 1 << 2;
    /// The plant substituted this command (safe mode); it did not come from the controller.
    pub const SAFE_MODE: u32 = 1 << 3;
    /// The tether policy is outside its operating envelope: PD flies the reels alone.
    pub const TETHER_OUTSIDE_ENVELOPE: u32 = 1 << 4;
    /// The satellite policy is outside its operating envelope: PD flies the thrusters alone.
    pub const SATELLITE_OUTSIDE_ENVELOPE: u32 = 1 << 5;
    /// The navigation filter is on: the command was computed from [`crate::Command::estimate`],
    /// which holds the filter's estimate of the answered state.
    pub const ESTIMATED: u32 = 1 << 6;
    /// The fault detector found a reel or a length sensor failing: PD alone flies the reels
    /// from then on (no tether policy term).
    pub const TETHER_FAULT_DETECTED: u32 = 1 << 7;
    /// The fault detector found a thruster failing: PD alone flies the thrusters from then on
    /// (no satellite policy term).
    pub const SATELLITE_FAULT_DETECTED: u32 = 1 << 8;
    /// The fault detector found a reel jammed: the deployment is held from then on (every
    /// tether's reference at the jammed side's length, the triangle spinning on).
    pub const DEPLOYMENT_HELD: u32 = 1 << 9;
    /// The controller closed the latch valve of thrust axis k (bit `10 + k`, k = 0..6: ux1,
    /// uy1, .. uy3) after a thrust detection on it: a plant that carries latch valves delivers
    /// nothing on that axis from then on ([`valve_closed`]). Every bit of [`VALVES_CLOSED`]
    /// is an isolation.
    pub const VALVES_CLOSED: u32 = 0x3f << 10;

    /// The bit of [`VALVES_CLOSED`] that closes the latch valve of thrust axis `axis` (0..6).
    pub const fn valve_closed(axis: usize) -> u32 {
        1 << (10 + axis)
    }

    /// After a thrust detection the formation rides the common disturbance along orbit axis
    /// x (bit 16) or y (bit 17): every satellite's reference along it is moved by the
    /// formation's mean deviation ([`rides`]; controller::core::ride).
    pub const RIDES: u32 = 0b11 << 16;

    /// The bit of [`RIDES`] of orbit axis `axis` (0: x, 1: y).
    pub const fn rides(axis: usize) -> u32 {
        1 << (16 + axis)
    }
}

/// The plant's state at step `step`, time `t = step * dt`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[cfg_attr(feature = "ipc", type_name("ttfs::State"))]
#[repr(C)]
pub struct State {
    /// Control step index k.
    pub step: u64,
    /// Simulated time t_k = k * dt [s].
    pub t: f64,
    /// The 18 state values, laid out as [`layout`] says.
    pub y: [f64; STATE_DIM],
    /// Monotonic clock when the plant published this state [ns]; 0 in-process.
    pub published_ns: u64,
    /// [`state_flags`] bits.
    pub flags: u32,
    /// Reserved, zero.
    pub reserved: u32,
}

/// The controller's answer to one [`State`]: held over `[t_k, t_k + dt)`.
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[cfg_attr(feature = "ipc", type_name("ttfs::Command"))]
#[repr(C)]
pub struct Command {
    /// The step index of the state this command answers.
    pub answers_step: u64,
    /// Reel voltages nu1, nu2, nu3 [V] (tethers l12, l23, l13).
    pub nu: [f64; TETHERS],
    /// Thrust accelerations ux1, uy1, ux2, uy2, ux3, uy3 [m/s^2].
    pub u: [f64; 2 * SATELLITES],
    /// Echo of [`State::published_ns`] of the answered state [ns].
    pub state_published_ns: u64,
    /// Monotonic clock when the controller started handling the state [ns].
    pub received_ns: u64,
    /// Time spent in the control step [ns].
    pub compute_ns: u64,
    /// Monotonic clock when the controller published this command [ns].
    pub published_ns: u64,
    /// [`command_flags`] bits.
    pub flags: u32,
    /// Short hash of the active policy pair (0 with PD only).
    pub policy_hash: u32,
    /// The navigation filter's estimate of the answered state, laid out as [`State::y`]
    /// (valid when `flags` has [`command_flags::ESTIMATED`]; zero otherwise). It travels
    /// with the command so that the plant, which writes the trace, records it.
    pub estimate: [f64; STATE_DIM],
}

const _: () = assert!(core::mem::size_of::<State>() == 8 + 8 + 8 * STATE_DIM + 8 + 4 + 4);
const _: () = assert!(core::mem::align_of::<State>() == 8);
const _: () = assert!(core::mem::size_of::<Command>() == 8 + 8 * 9 + 4 * 8 + 4 + 4 + 8 * STATE_DIM);
const _: () = assert!(core::mem::align_of::<Command>() == 8);

impl State {
    /// A state with every value zero.
    pub const ZERO: State = State {
        step: 0,
        t: 0.0,
        y: [0.0; STATE_DIM],
        published_ns: 0,
        flags: 0,
        reserved: 0,
    };

    /// A state at step `step`, time `t`, with values `y` and no flags.
    pub const fn new(step: u64, t: f64, y: [f64; STATE_DIM]) -> State {
        State {
            step,
            t,
            y,
            published_ns: 0,
            flags: 0,
            reserved: 0,
        }
    }

    /// Position of satellite `i` (0-based) [m].
    pub fn position(&self, i: usize) -> [f64; 2] {
        let o = layout::POSITION + 2 * i;
        [self.y[o], self.y[o + 1]]
    }

    /// Velocity of satellite `i` (0-based) [m/s].
    pub fn velocity(&self, i: usize) -> [f64; 2] {
        let o = layout::VELOCITY + 2 * i;
        [self.y[o], self.y[o + 1]]
    }

    /// The six positions x1, y1, .. y3 [m].
    pub fn positions(&self) -> &[f64] {
        &self.y[layout::POSITION..layout::POSITION + 6]
    }

    /// The six velocities vx1, vy1, .. vy3 [m/s].
    pub fn velocities(&self) -> &[f64] {
        &self.y[layout::VELOCITY..layout::VELOCITY + 6]
    }

    /// Natural length of tether `j` (0 = l12, 1 = l23, 2 = l13) [m].
    pub fn tether_length(&self, j: usize) -> f64 {
        self.y[layout::LENGTH + j]
    }

    /// Reel speed of tether `j` [m/s].
    pub fn reel_speed(&self, j: usize) -> f64 {
        self.y[layout::REEL_SPEED + j]
    }

    /// The three natural lengths [m].
    pub fn tether_lengths(&self) -> &[f64] {
        &self.y[layout::LENGTH..layout::LENGTH + 3]
    }

    /// The three reel speeds [m/s].
    pub fn reel_speeds(&self) -> &[f64] {
        &self.y[layout::REEL_SPEED..layout::REEL_SPEED + 3]
    }

    /// True when every state value and the time are finite.
    pub fn is_finite(&self) -> bool {
        self.t.is_finite() && self.y.iter().all(|v| v.is_finite())
    }
}

impl Command {
    /// The zero command (all voltages and thrusts zero) answering step 0.
    pub const ZERO: Command = Command {
        answers_step: 0,
        nu: [0.0; TETHERS],
        u: [0.0; 2 * SATELLITES],
        state_published_ns: 0,
        received_ns: 0,
        compute_ns: 0,
        published_ns: 0,
        flags: 0,
        policy_hash: 0,
        estimate: [0.0; STATE_DIM],
    };

    /// Thrust acceleration of satellite `i` (0-based) [m/s^2].
    pub fn thrust(&self, i: usize) -> [f64; 2] {
        [self.u[2 * i], self.u[2 * i + 1]]
    }

    /// Reel voltage of tether `j` [V].
    pub fn voltage(&self, j: usize) -> f64 {
        self.nu[j]
    }

    /// True when every voltage and thrust is finite.
    pub fn is_finite(&self) -> bool {
        self.nu.iter().chain(self.u.iter()).all(|v| v.is_finite())
    }

    /// The navigation filter's estimate of the answered state, when the filter computed one.
    pub fn estimated(&self) -> Option<&[f64; STATE_DIM]> {
        (self.flags & command_flags::ESTIMATED != 0).then_some(&self.estimate)
    }
}

impl Default for State {
    fn default() -> Self {
        State::ZERO
    }
}

impl Default for Command {
    fn default() -> Self {
        Command::ZERO
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accessors_follow_the_layout() {
        let mut y = [0.0; STATE_DIM];
        for (i, v) in y.iter_mut().enumerate() {
            *v = i as f64;
        }
        let s = State::new(3, 0.03, y);
        assert_eq!(s.position(1), [2.0, 3.0]);
        assert_eq!(s.velocity(2), [10.0, 11.0]);
        assert_eq!(s.tether_length(0), 12.0);
        assert_eq!(s.tether_length(2), 14.0);
        assert_eq!(s.reel_speed(1), 16.0);
        assert_eq!(s.positions().len(), 6);
        assert_eq!(s.reel_speeds(), &[15.0, 16.0, 17.0]);
    }

    #[test]
    fn non_finite_values_are_detected() {
        let mut s = State::ZERO;
        assert!(s.is_finite());
        s.y[7] = f64::NAN;
        assert!(!s.is_finite());
        let mut c = Command::ZERO;
        assert!(c.is_finite());
        c.u[5] = f64::INFINITY;
        assert!(!c.is_finite());
    }
}
