//! Actuator and sensor faults (the scenario's `[faults]` table): from a time on, a thruster
//! axis stuck at a value or lost, a reel motor whose torque constant has dropped by a fraction,
//! a tether length sensor that freezes, or a reel that jams (the TSS-1 failure: its speed is 0
//! whatever the voltage).
//!
//! Each fault is a change to what the plant applies or measures, made outside the RK4
//! derivative: a thruster fault replaces one component of the applied command
//! ([`Fault::apply_to_command`]), a reel fault scales one reel's motor by a per-reel factor of
//! the plant ([`Fault::torque_scale`], `Plant::torque_scale`), and a sensor fault holds one
//! measured length ([`Fault::frozen_tether`], applied by `closed_loop::sensors::Sensors`); a
//! jammed reel's motor factor is 0 and its speed is set to 0 at the start of every period
//! from the fault's time on ([`Fault::jammed_reel`], `Simulation::actuate`), so that its
//! length holds. A
//! fault is active at control step k when t_k = k dt >= its time.
use msgs::Command;

/// What fails.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FaultKind {
    /// Thrust axis `axis` (0..6: ux1, uy1, ux2, uy2, ux3, uy3) delivers `value` [m/s^2]
    /// whatever is commanded.
    ThrusterStuck { axis: usize, value: f64 },
    /// Thrust axis `axis` delivers nothing.
    ThrusterLost { axis: usize },
    /// The torque constant km of reel `reel` (0..3: l12, l23, l13) drops by `fraction` (in
    /// [0, 1)): Eq. (6)'s right-hand side of that reel scales by `1 - fraction`.
    ReelTorque { reel: usize, fraction: f64 },
    /// The length sensor of tether `tether` (0..3) keeps reporting the length it measured at
    /// the fault's time.
    LengthSensorFrozen { tether: usize },
    /// Reel `reel` (0..3) jams: its speed is 0 whatever the voltage, and its tether's natural
    /// length holds.
    ReelJam { reel: usize },
}

/// Every kind's name, as the `[faults] kind` key writes it.
pub const KIND_NAMES: [&str; 5] = [
    "thruster_stuck",
    "thruster_lost",
    "reel_torque",
    "length_sensor_freeze",
    "reel_jam",
];

impl FaultKind {
    /// The `[faults] kind` name.
    pub fn name(&self) -> &'static str {
        match self {
            FaultKind::ThrusterStuck { .. } => KIND_NAMES[0],
            FaultKind::ThrusterLost { .. } => KIND_NAMES[1],
            FaultKind::ReelTorque { .. } => KIND_NAMES[2],
            FaultKind::LengthSensorFrozen { .. } => KIND_NAMES[3],
            FaultKind::ReelJam { .. } => KIND_NAMES[4],
        }
    }

    /// The control level it strikes: "satellite" (thrusters) or "tether" (reels, lengths).
    pub fn level(&self) -> &'static str {
        match self {
            FaultKind::ThrusterStuck { .. } | FaultKind::ThrusterLost { .. } => "satellite",
            _ => "tether",
        }
    }

    /// The thrust axis, reel or tether it strikes.
    pub fn axis(&self) -> usize {
        match *self {
            FaultKind::ThrusterStuck { axis, .. } | FaultKind::ThrusterLost { axis } => axis,
            FaultKind::ReelTorque { reel, .. } | FaultKind::ReelJam { reel } => reel,
            FaultKind::LengthSensorFrozen { tether } => tether,
        }
    }
}

/// One fault and the time it starts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Fault {
    pub kind: FaultKind,
    /// From when [s].
    pub time: f64,
}

impl Fault {
    /// Whether the fault is active at time `t` [s] (a control step's t_k).
    pub fn active_at(&self, t: f64) -> bool {
        t >= self.time - 1e-9
    }

    /// The first control step at which it is active.
    pub fn first_step(&self, dt: f64) -> u64 {
        ((self.time - 1e-9) / dt).ceil().max(0.0) as u64
    }

    /// Replaces what a faulty thruster delivers in the command applied over the period that
    /// starts at `t` (after the `[actuators]` limits); true when it changed a component.
    pub fn apply_to_command(&self, t: f64, command: &mut Command) -> bool {
        if !self.active_at(t) {
            return false;
        }
        match self.kind {
            FaultKind::ThrusterStuck { axis, value } => {
                command.u[axis] = value;
                true
            }
            FaultKind::ThrusterLost { axis } => {
                command.u[axis] = 0.0;
                true
            }
            _ => false,
        }
    }

    /// Each reel motor's torque-constant factor over the period that starts at `t` (1 when
    /// healthy; 0 for a jammed reel, whose speed [`Fault::jammed_reel`] also sets to 0).
    pub fn torque_scale(&self, t: f64) -> [f64; 3] {
        let mut s = [1.0; 3];
        if self.active_at(t) {
            match self.kind {
                FaultKind::ReelTorque { reel, fraction } => s[reel] = 1.0 - fraction,
                FaultKind::ReelJam { reel } => s[reel] = 0.0,
                _ => {}
            }
        }
        s
    }

    /// The reel that is jammed over the period that starts at `t`, if any: its speed is 0 from
    /// the start of the period on.
    pub fn jammed_reel(&self, t: f64) -> Option<usize> {
        match self.kind {
            FaultKind::ReelJam { reel } if self.active_at(t) => Some(reel),
            _ => None,
        }
    }

    /// The tether whose length sensor freezes, if this is a sensor fault.
    pub fn frozen_tether(&self) -> Option<usize> {
        match self.kind {
            FaultKind::LengthSensorFrozen { tether } => Some(tether),
            _ => None,
        }
    }

    /// `thruster_stuck on axis 2 at 0.5 m/s^2 from 40 s`, for logs and reports.
    pub fn describe(&self) -> String {
        let what = match self.kind {
            FaultKind::ThrusterStuck { axis, value } => {
                format!(
                    "thrust axis {axis} ({}) stuck at {value} m/s^2",
                    AXIS_NAMES[axis]
                )
            }
            FaultKind::ThrusterLost { axis } => {
                format!("thrust axis {axis} ({}) lost", AXIS_NAMES[axis])
            }
            FaultKind::ReelTorque { reel, fraction } => format!(
                "reel {reel} ({}) torque constant down by {fraction}",
                TETHER_NAMES[reel]
            ),
            FaultKind::LengthSensorFrozen { tether } => {
                format!("length sensor {tether} ({}) frozen", TETHER_NAMES[tether])
            }
            FaultKind::ReelJam { reel } => format!("reel {reel} ({}) jammed", TETHER_NAMES[reel]),
        };
        format!("{what} from {} s", self.time)
    }
}

/// The thrust axes by index.
pub const AXIS_NAMES: [&str; 6] = ["ux1", "uy1", "ux2", "uy2", "ux3", "uy3"];
/// The reels and tethers by index.
pub const TETHER_NAMES: [&str; 3] = ["l12", "l23", "l13"];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_thruster_fault_replaces_one_axis_from_its_time_on() {
        let f = Fault {
            kind: FaultKind::ThrusterStuck {
                axis: 3,
                value: -0.4,
            },
            time: 0.5,
        };
        let mut c = Command::ZERO;
        c.u = [0.1; 6];
        assert!(!f.apply_to_command(0.49, &mut c));
        assert_eq!(c.u, [0.1; 6]);
        assert!(f.apply_to_command(0.5, &mut c));
        assert_eq!(c.u, [0.1, 0.1, 0.1, -0.4, 0.1, 0.1]);
        assert_eq!(f.first_step(0.01), 50);
        let lost = Fault {
            kind: FaultKind::ThrusterLost { axis: 0 },
            time: 0.0,
        };
        assert!(lost.apply_to_command(0.0, &mut c));
        assert_eq!(c.u[0], 0.0);
        assert_eq!(lost.torque_scale(1.0), [1.0; 3]);
    }

    #[test]
    fn a_reel_fault_scales_one_reel_and_touches_no_command() {
        let f = Fault {
            kind: FaultKind::ReelTorque {
                reel: 1,
                fraction: 0.25,
            },
            time: 2.0,
        };
        assert_eq!(f.torque_scale(1.99), [1.0; 3]);
        assert_eq!(f.torque_scale(2.0), [1.0, 0.75, 1.0]);
        let mut c = Command::ZERO;
        c.nu = [5.0; 3];
        assert!(!f.apply_to_command(3.0, &mut c));
        assert_eq!(c.nu, [5.0; 3]);
        assert_eq!(f.frozen_tether(), None);
        assert_eq!(f.kind.level(), "tether");
    }

    #[test]
    fn a_jammed_reel_stops_from_its_time_on_and_touches_no_command() {
        let f = Fault {
            kind: FaultKind::ReelJam { reel: 2 },
            time: 3.0,
        };
        assert_eq!(f.jammed_reel(2.99), None);
        assert_eq!(f.torque_scale(2.99), [1.0; 3]);
        assert_eq!(f.jammed_reel(3.0), Some(2));
        assert_eq!(f.torque_scale(3.0), [1.0, 1.0, 0.0]);
        let mut c = Command::ZERO;
        c.nu = [5.0; 3];
        assert!(!f.apply_to_command(4.0, &mut c));
        assert_eq!(c.nu, [5.0; 3]);
        assert_eq!(f.kind.level(), "tether");
        assert_eq!(f.kind.name(), "reel_jam");
        assert_eq!(f.describe(), "reel 2 (l13) jammed from 3 s");
    }
}
