//! Actuator saturation: the plant applies at most `max_thrust` per thrust axis and
//! `max_voltage` per reel; a command beyond either is clipped before it is held over the period.
use msgs::Command;

/// The `[actuators]` table: what the thrusters and reel motors can deliver. `None` is no limit.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorLimits {
    /// Largest thrust acceleration per axis, |u_x|, |u_y| of each satellite [m/s^2].
    pub max_thrust: Option<f64>,
    /// Largest reel voltage |nu| [V].
    pub max_voltage: Option<f64>,
    /// A latch valve per thrust axis, upstream of its thruster, as propulsion systems carry
    /// one: the controller closes it (`command_flags::valve_closed`) and it stays closed for
    /// the rest of the run, the axis delivering nothing whatever is commanded or stuck
    /// (`Simulation::actuate`). Off by default: without valves the bits are ignored.
    pub latch_valves: bool,
}

impl ActuatorLimits {
    /// True when neither limit is set (every command is applied as sent).
    pub fn is_none(&self) -> bool {
        self.max_thrust.is_none() && self.max_voltage.is_none()
    }

    /// Clips `command` to the limits in place; true when any component was clipped.
    pub fn saturate(&self, command: &mut Command) -> bool {
        let mut clipped = false;
        let mut clip = |v: &mut f64, limit: Option<f64>| {
            if let Some(m) = limit {
                if v.abs() > m {
                    *v = m.copysign(*v);
                    clipped = true;
                }
            }
        };
        for u in command.u.iter_mut() {
            clip(u, self.max_thrust);
        }
        for nu in command.nu.iter_mut() {
            clip(nu, self.max_voltage);
        }
        clipped
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn components_beyond_a_limit_are_clipped_keeping_their_sign_and_counted() {
        let mut c = Command::ZERO;
        c.u = [0.5, -1.5, 2.0, 0.0, -0.99, 1.0];
        c.nu = [9.0, -3.0, -12.0];
        let limits = ActuatorLimits {
            max_thrust: Some(1.0),
            max_voltage: Some(8.0),
            latch_valves: false,
        };
        assert!(limits.saturate(&mut c));
        assert_eq!(c.u, [0.5, -1.0, 1.0, 0.0, -0.99, 1.0]);
        assert_eq!(c.nu, [8.0, -3.0, -8.0]);
        assert!(
            !limits.saturate(&mut c),
            "a second pass finds nothing to clip"
        );
        let before = c;
        assert!(!ActuatorLimits::default().saturate(&mut c));
        assert_eq!(c.u, before.u);
    }
}
