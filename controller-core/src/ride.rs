//! The formation rides the common disturbance along a lost thrust axis.
//!
//! The disturbance d = 0.1 [sin t, cos t] m/s^2 is the same on all three satellites
//! (docs/model.md, "Limits that physics sets"). A satellite that has lost thrust axis `a` (x or
//! y of the orbit frame) cannot cancel d's component along `a` (5 N on 50 kg), and its two
//! tethers cannot carry it for long: a tension difference inside the 2 m length limit gives at
//! most about 6 N at 50 m and 3 N at 100 m across the tethers' bisector, and nothing outward
//! beyond PD's pretension, which itself pulls the satellite inwards. The other two satellites need not cancel that component on
//! themselves: if all three move with it, no tether has to carry it. After a thrust detection
//! the controller re-plans the reference along `a` (docs/model.md, "What the tethers can
//! carry across a lost axis, and the ride"):
//! - the reference of every satellite along `a` moves by the formation's mean deviation along
//!   `a` ([`offset`]), so that PD flies the shape (each satellite against the others) and not
//!   the common motion, which the disturbance then drives on all three alike;
//! - the reels get the ramp's steady voltage ([`ramp_voltage`]): PD's ramp lag keeps every
//!   tether 0.786 m short of l_d and taut, and that pretension pulls the failing satellite
//!   towards the others with nothing on the lost axis to hold it;
//! - the lost axis's command is not asked of the tethers ([`super::reallocation`]): without
//!   the pretension a tension difference only pulls, towards the shortened tether's far end;
//! - the two healthy satellites hold the common motion with a slow PD of their own,
//!   [`RIDE_KP`] and [`RIDE_KD`] (the common mode's poles at -0.1 rad/s, double: the disturbance's
//!   1 rad/s rides through, a drift does not), each thrusting 3/2 of it so that the three
//!   masses get it on average, when it moves them away from the failing satellite along `a`
//!   ([`common_thrust`]). A tether only pulls, so where the failing satellite cannot be
//!   pulled back along `a`, it does not come along, and the formation follows it: the ridden
//!   reference moves off the planned one.
//!
//! Commands carry [`msgs::command_flags::rides`] of the axis from then on, and the run is
//! judged against the reference flown: the recorder rebuilds it from the flown state in the
//! command with [`offset`].

use super::faults::FaultDetectorConfig;
use super::math::{Fast, Real};
use super::reference::Deviation;

/// Stiffness of the common motion's slow PD along a lost axis [s^-2].
pub const RIDE_KP: Fast = 0.01;
/// Damping of the common motion's slow PD along a lost axis [s^-1].
pub const RIDE_KD: Fast = 0.2;

/// The formation's mean deviation along orbit axis `axis` (0: x, 1: y): position [m] and
/// velocity [m/s], the amount the ride moves every satellite's reference along it.
pub fn offset(d: &Deviation, axis: usize) -> (Fast, Fast) {
    let a = axis.min(1);
    let mean = |v: &[Fast; 6]| (v[a] + v[2 + a] + v[4 + a]) / 3.0;
    (mean(&d.position), mean(&d.velocity))
}

/// Moves `d` onto the ridden reference along `axis` (each satellite's deviation less the
/// formation's mean, [`offset`]) and returns the offset taken out.
pub fn ride(d: &mut Deviation, axis: usize) -> (Fast, Fast) {
    let (c, cd) = offset(d, axis);
    let a = axis.min(1);
    for i in 0..3 {
        d.position[2 * i + a] -= c;
        d.velocity[2 * i + a] -= cd;
    }
    (c, cd)
}

/// The slow PD's thrust on the common motion `(c, cd)` that each healthy satellite adds along
/// the lost axis [m/s^2]: 3/2 of `-(RIDE_KP c + RIDE_KD cd)`, so that the two healthy masses
/// give the three its value on average, when it moves them away from the failing satellite.
/// `away` is the healthy pair's mean position less the failing satellite's along the axis
/// [m]. The pair moves the failing satellite only through its two tethers, and a tether only
/// pulls: a thrust towards it (`u away <= 0`) slackens them and carries none of the common
/// motion, only squeezes the triangle, by `3 |u| / kp2` on the failing satellite along the
/// axis, growing with the common offset c for as long as the formation rides. It is not
/// given.
pub fn common_thrust(c: Fast, cd: Fast, away: Fast) -> Fast {
    let u = -1.5 * (RIDE_KP * c + RIDE_KD * cd);
    if u * away > 0.0 {
        u
    } else {
        0.0
    }
}

/// The reel voltage that holds the reference's reel speed `ldot` [m/s] steadily on the
/// detector's nominal model (Eq. 6 without its disturbance: `ldot = Dr nu / ke`, and
/// `Dr / ke = voltage_gain Tm`) [V]. Added to PD's reel command after a thrust detection, it
/// takes PD's ramp lag (0.786 m at 1 m/s with kp1 = 7 V/m) and the pretension it gives out of
/// the tethers: on the reference they are then slack-free and tension-free, and pull the
/// failing satellite nowhere.
pub fn ramp_voltage(ldot: Real, config: &FaultDetectorConfig) -> Real {
    let gain = config.voltage_gain * config.motor_time_constant;
    if gain > 0.0 {
        ldot / gain
    } else {
        0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn deviation(position: [Fast; 6], velocity: [Fast; 6]) -> Deviation {
        Deviation {
            length: [0.0; 3],
            reel_speed: [0.0; 3],
            position,
            velocity,
        }
    }

    #[test]
    fn the_ride_takes_the_mean_out_of_one_axis_and_leaves_the_other() {
        let mut d = deviation(
            [0.3, 1.0, 0.6, 2.0, 0.0, 3.0],
            [0.03, 0.1, 0.06, 0.2, 0.0, 0.3],
        );
        let (c, cd) = ride(&mut d, 0);
        assert!((c - 0.3).abs() < 1e-12 && (cd - 0.03).abs() < 1e-12);
        let x: Fast = [0, 2, 4].iter().map(|&k| d.position[k]).sum();
        assert!(x.abs() < 1e-12, "the shape along x sums to 0");
        assert_eq!(
            [d.position[1], d.position[3], d.position[5]],
            [1.0, 2.0, 3.0]
        );
        assert!(offset(&d, 0).0.abs() < 1e-12);
        // The common motion is pushed back: a positive offset or drift asks for negative thrust,
        // given when it moves the healthy pair away from the failing satellite (the pair on its
        // negative side), not when it would push the pair into it.
        assert!(common_thrust(c, cd, -1.0) < 0.0);
        assert_eq!(common_thrust(c, cd, 1.0), 0.0);
        assert_eq!(common_thrust(0.0, 0.0, -1.0), 0.0);
    }
}
