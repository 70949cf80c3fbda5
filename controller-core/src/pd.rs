//! The PD baseline, Eqs. (34) and (56), with state - reference in the law (docs/model.md: the
//! paper's literal sign is positive feedback).
use msgs::State;

use super::math::{Fast, Real};
use super::reference::{Deviation, Reference};

/// PD gains, K1 = [kp1 I, kd1 I] (reels) and K2 = [kp2 I, kd2 I] (thrusters).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "std", derive(serde::Serialize, serde::Deserialize))]
#[cfg_attr(feature = "std", serde(deny_unknown_fields))]
pub struct Gains {
    /// Reel length gain kp1 [V/m].
    pub kp1: Real,
    /// Reel speed gain kd1 [V s/m].
    pub kd1: Real,
    /// Position gain kp2 [1/s^2].
    pub kp2: Real,
    /// Velocity gain kd2 [1/s].
    pub kd2: Real,
}

impl Default for Gains {
    fn default() -> Self {
        Gains {
            kp1: 7.0,
            kd1: 1.0,
            kp2: 1.0,
            kd2: 2.0,
        }
    }
}

/// Eq. (34): nu_b = -kp1 (l - l_d) - kd1 (ldot - a) [V].
pub fn reel_voltage(g: &Gains, s: &State, r: &Reference) -> [Real; 3] {
    reel_voltage_of(g, &Deviation::of(s, r))
}

/// [`reel_voltage`] of the state's deviation `d` from the reference (in [`Fast`]).
pub fn reel_voltage_of(g: &Gains, d: &Deviation) -> [Real; 3] {
    let (kp1, kd1) = (g.kp1 as Fast, g.kd1 as Fast);
    core::array::from_fn(|j| (-kp1 * d.length[j] - kd1 * d.reel_speed[j]) as Real)
}

/// Eq. (56): u_b = -kp2 (r - r^d) - kd2 (v - v^d) [m/s^2].
pub fn thrust(g: &Gains, s: &State, r: &Reference) -> [Real; 6] {
    thrust_of(g, &Deviation::of(s, r))
}

/// [`thrust`] of the state's deviation `d` from the reference (in [`Fast`]).
pub fn thrust_of(g: &Gains, d: &Deviation) -> [Real; 6] {
    let (kp2, kd2) = (g.kp2 as Fast, g.kd2 as Fast);
    core::array::from_fn(|k| (-kp2 * d.position[k] - kd2 * d.velocity[k]) as Real)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::reference::ReferenceParams;

    #[test]
    fn pd_pushes_back_towards_the_reference() {
        let p = ReferenceParams::default();
        let r = Reference::at(5.0, &p);
        let mut s = State::new(500, 5.0, r.as_state());
        assert_eq!(reel_voltage(&Gains::default(), &s, &r), [0.0; 3]);
        assert_eq!(thrust(&Gains::default(), &s, &r), [0.0; 6]);
        // Tether too long and reeling out too fast: the voltage must reel in (negative).
        s.y[12] += 0.1;
        s.y[15] += 0.2;
        let nu = reel_voltage(&Gains::default(), &s, &r);
        assert!((nu[0] - (-7.0 * 0.1 - 1.0 * 0.2)).abs() < 1e-12);
        assert_eq!(nu[1], 0.0);
        // Satellite 2 too far along +x: thrust along -x.
        s.y[2] += 0.5;
        s.y[8] -= 0.25;
        let u = thrust(&Gains::default(), &s, &r);
        assert!((u[2] - (-0.5 + 0.5)).abs() < 1e-12);
        s.y[8] += 0.25;
        let u = thrust(&Gains::default(), &s, &r);
        assert!((u[2] + 0.5).abs() < 1e-12);
    }
}
