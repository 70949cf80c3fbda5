//! The navigation filter's settings as they cross a process boundary: from a scenario to
//! `controller run` (the `[estimator]` table of its setup file, `controller::setup`) and to
//! the firmware over the PIL link (postcard).
//!
//! They are the numbers the control core needs to build its filter (its nominal model, the
//! measurement noise it assumes and its process noise), already in the core's units; the
//! scenario's `[estimator]` table is where a user writes them (see `docs/estimator.md`). The
//! core checks them when it builds the filter (`controller::core::estimator`).
use serde::{Deserialize, Serialize};

/// Everything the control core's navigation filter is built from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EstimatorSettings {
    /// Control period dt, the filter's step [s].
    pub dt: f64,
    /// Nominal satellite mass m [kg].
    pub mass: f64,
    /// Nominal tether stiffness EA [N].
    pub ea: f64,
    /// Nominal orbital rate n [rad/s].
    pub orbital_rate: f64,
    /// Nominal reel motor time constant Tm [s] (Eq. 3).
    pub motor_time_constant: f64,
    /// Nominal reel voltage gain Dr / (Tm ke) of Eq. (6) [m/s^2 per V].
    pub voltage_gain: f64,
    /// Thrust limit per axis the filter applies to the commanded thrust [m/s^2] (infinite:
    /// none).
    pub max_thrust: f64,
    /// Voltage limit the filter applies to the commanded voltage [V] (infinite: none).
    pub max_voltage: f64,
    /// Standard deviation of the position measurement [m] (0: taken as exact).
    pub position_noise: f64,
    /// Standard deviation of the velocity measurement [m/s].
    pub velocity_noise: f64,
    /// Standard deviation of the tether length measurement [m].
    pub length_noise: f64,
    /// Standard deviation of the reel speed measurement [m/s].
    pub length_rate_noise: f64,
    /// Satellites: white acceleration noise density, the model's error on each axis
    /// [m/s^2 per sqrt(Hz)].
    pub satellite_accel_noise: f64,
    /// Satellites: density of the random walk of the unknown acceleration b (the
    /// disturbance d and what the model misses) [m/s^3 per sqrt(Hz)].
    pub satellite_disturbance_walk: f64,
    /// Tethers: white acceleration noise density of the reel model [m/s^2 per sqrt(Hz)].
    pub tether_accel_noise: f64,
    /// Tethers: density of the random walk of the reel's unknown acceleration
    /// [m/s^3 per sqrt(Hz)].
    pub tether_disturbance_walk: f64,
}

/// The fields of [`EstimatorSettings`] by name, in declaration order.
pub const FIELDS: [&str; 16] = [
    "dt",
    "mass",
    "ea",
    "orbital_rate",
    "motor_time_constant",
    "voltage_gain",
    "max_thrust",
    "max_voltage",
    "position_noise",
    "velocity_noise",
    "length_noise",
    "length_rate_noise",
    "satellite_accel_noise",
    "satellite_disturbance_walk",
    "tether_accel_noise",
    "tether_disturbance_walk",
];

impl EstimatorSettings {
    /// The values in [`FIELDS`] order.
    pub fn values(&self) -> [f64; 16] {
        [
            self.dt,
            self.mass,
            self.ea,
            self.orbital_rate,
            self.motor_time_constant,
            self.voltage_gain,
            self.max_thrust,
            self.max_voltage,
            self.position_noise,
            self.velocity_noise,
            self.length_noise,
            self.length_rate_noise,
            self.satellite_accel_noise,
            self.satellite_disturbance_walk,
            self.tether_accel_noise,
            self.tether_disturbance_walk,
        ]
    }

    /// The settings from values in [`FIELDS`] order.
    pub fn from_values(v: [f64; 16]) -> EstimatorSettings {
        EstimatorSettings {
            dt: v[0],
            mass: v[1],
            ea: v[2],
            orbital_rate: v[3],
            motor_time_constant: v[4],
            voltage_gain: v[5],
            max_thrust: v[6],
            max_voltage: v[7],
            position_noise: v[8],
            velocity_noise: v[9],
            length_noise: v[10],
            length_rate_noise: v[11],
            satellite_accel_noise: v[12],
            satellite_disturbance_walk: v[13],
            tether_accel_noise: v[14],
            tether_disturbance_walk: v[15],
        }
    }
}
