//! The filter's settings, checked, and the gains solved from them before the first step.
use msgs::estimator::EstimatorSettings;

use super::error::EstimatorError;
use super::gains::AxisGain;
use crate::math::Real;

/// Largest noise setting (a standard deviation or a noise density, SI units): beyond it the
/// Riccati iteration loses its precision, and no sensor of this formation is that poor.
pub const MAX_NOISE: Real = 1e3;

/// The checked settings of a navigation filter and the gains computed from them, fixed before
/// the first step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatorConfig {
    pub(super) settings: EstimatorSettings,
    pub(super) satellite: AxisGain,
    pub(super) tether: AxisGain,
}

impl EstimatorConfig {
    /// Checks `settings` and solves each filter's Riccati equation to its steady state.
    pub fn new(settings: EstimatorSettings) -> Result<EstimatorConfig, EstimatorError> {
        check(&settings)?;
        let s = &settings;
        let satellite = AxisGain::solve(
            "satellite",
            s.dt,
            0.0,
            [s.position_noise, s.velocity_noise],
            [s.satellite_accel_noise, s.satellite_disturbance_walk],
        )?;
        let tether = AxisGain::solve(
            "tether",
            s.dt,
            1.0 / s.motor_time_constant,
            [s.length_noise, s.length_rate_noise],
            [s.tether_accel_noise, s.tether_disturbance_walk],
        )?;
        Ok(EstimatorConfig {
            settings,
            satellite,
            tether,
        })
    }

    pub fn settings(&self) -> &EstimatorSettings {
        &self.settings
    }

    /// The gain of every satellite axis.
    pub fn satellite(&self) -> &AxisGain {
        &self.satellite
    }

    /// The gain of every tether.
    pub fn tether(&self) -> &AxisGain {
        &self.tether
    }
}

fn check(s: &EstimatorSettings) -> Result<(), EstimatorError> {
    let bad = |field, value, allowed| {
        Err(EstimatorError::Invalid {
            field,
            value,
            allowed,
        })
    };
    let positive = [
        ("dt", s.dt, "must be finite and > 0 [s]"),
        ("mass", s.mass, "must be finite and > 0 [kg]"),
        ("ea", s.ea, "must be finite and > 0 [N]"),
        (
            "motor_time_constant",
            s.motor_time_constant,
            "must be finite and > 0 [s]",
        ),
        (
            "voltage_gain",
            s.voltage_gain,
            "must be finite and > 0 [m/s^2 per V]",
        ),
        (
            "satellite_disturbance_walk",
            s.satellite_disturbance_walk,
            "must be finite and > 0 [m/s^3 per sqrt(Hz)]",
        ),
        (
            "tether_disturbance_walk",
            s.tether_disturbance_walk,
            "must be finite and > 0 [m/s^3 per sqrt(Hz)]",
        ),
    ];
    for (field, v, allowed) in positive {
        if !(v.is_finite() && v > 0.0) {
            return bad(field, v, allowed);
        }
    }
    let noises = [
        ("position_noise", s.position_noise),
        ("velocity_noise", s.velocity_noise),
        ("length_noise", s.length_noise),
        ("length_rate_noise", s.length_rate_noise),
        ("satellite_accel_noise", s.satellite_accel_noise),
        ("satellite_disturbance_walk", s.satellite_disturbance_walk),
        ("tether_accel_noise", s.tether_accel_noise),
        ("tether_disturbance_walk", s.tether_disturbance_walk),
    ];
    for (field, v) in noises {
        if v > MAX_NOISE {
            return bad(field, v, "must be at most 1000 (SI units)");
        }
    }
    let non_negative = [
        (
            "orbital_rate",
            s.orbital_rate,
            "must be finite and >= 0 [rad/s]",
        ),
        (
            "position_noise",
            s.position_noise,
            "must be finite and >= 0 [m, a standard deviation]",
        ),
        (
            "velocity_noise",
            s.velocity_noise,
            "must be finite and >= 0 [m/s, a standard deviation]",
        ),
        (
            "length_noise",
            s.length_noise,
            "must be finite and >= 0 [m, a standard deviation]",
        ),
        (
            "length_rate_noise",
            s.length_rate_noise,
            "must be finite and >= 0 [m/s, a standard deviation]",
        ),
        (
            "satellite_accel_noise",
            s.satellite_accel_noise,
            "must be finite and >= 0 [m/s^2 per sqrt(Hz)]",
        ),
        (
            "tether_accel_noise",
            s.tether_accel_noise,
            "must be finite and >= 0 [m/s^2 per sqrt(Hz)]",
        ),
    ];
    for (field, v, allowed) in non_negative {
        if !(v.is_finite() && v >= 0.0) {
            return bad(field, v, allowed);
        }
    }
    for (field, v) in [("max_thrust", s.max_thrust), ("max_voltage", s.max_voltage)] {
        if v.is_nan() || v <= 0.0 {
            return bad(field, v, "must be > 0 (inf: no limit)");
        }
    }
    Ok(())
}
