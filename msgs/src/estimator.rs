//! The navigation filter's settings as they cross a process boundary: from a scenario to
//! `controller run` (one command-line argument, [`EstimatorSettings::write_arg`] /
//! [`EstimatorSettings::parse_arg`]) and to the firmware over the PIL link (postcard).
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

/// The fields of [`EstimatorSettings`] by name, in declaration order (the command-line form).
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

/// Why a command-line form of [`EstimatorSettings`] was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ArgError<'a> {
    /// An item is not `name=value`.
    NotAPair { item: &'a str },
    /// A name that is not one of [`FIELDS`].
    UnknownField { name: &'a str },
    /// A value that does not parse as a number.
    NotANumber { name: &'a str, value: &'a str },
    /// A field given twice.
    Repeated { name: &'a str },
    /// A field not given.
    Missing { name: &'static str },
}

impl core::fmt::Display for ArgError<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ArgError::NotAPair { item } => {
                write!(f, "`{item}` is not name=value (e.g. dt=0.01)")
            }
            ArgError::UnknownField { name } => write!(
                f,
                "`{name}` is not an estimator setting; they are {}",
                FieldList
            ),
            ArgError::NotANumber { name, value } => {
                write!(f, "{name}={value}: `{value}` is not a number")
            }
            ArgError::Repeated { name } => write!(f, "{name} is given twice"),
            ArgError::Missing { name } => write!(
                f,
                "{name} is missing; every one of {} must be given",
                FieldList
            ),
        }
    }
}

struct FieldList;

impl core::fmt::Display for FieldList {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        for (i, n) in FIELDS.iter().enumerate() {
            if i > 0 {
                f.write_str(", ")?;
            }
            f.write_str(n)?;
        }
        Ok(())
    }
}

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

    /// Writes the command-line form `dt=0.01,mass=50,..` (every field, each number in the
    /// shortest form that parses back to the same f64).
    pub fn write_arg(&self, f: &mut impl core::fmt::Write) -> core::fmt::Result {
        for (i, (name, v)) in FIELDS.iter().zip(self.values()).enumerate() {
            if i > 0 {
                f.write_char(',')?;
            }
            write!(f, "{name}={v}")?;
        }
        Ok(())
    }

    /// Parses the command-line form [`EstimatorSettings::write_arg`] writes: every field
    /// exactly once, in any order. Whether the values make a filter is the core's check.
    pub fn parse_arg(text: &str) -> Result<EstimatorSettings, ArgError<'_>> {
        let mut values = [f64::NAN; 16];
        let mut seen = [false; 16];
        for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
            let (name, value) = item.split_once('=').ok_or(ArgError::NotAPair { item })?;
            let (name, value) = (name.trim(), value.trim());
            let i = FIELDS
                .iter()
                .position(|n| *n == name)
                .ok_or(ArgError::UnknownField { name })?;
            if seen[i] {
                return Err(ArgError::Repeated { name });
            }
            values[i] = value
                .parse::<f64>()
                .map_err(|_| ArgError::NotANumber { name, value })?;
            seen[i] = true;
        }
        if let Some(i) = seen.iter().position(|s| !s) {
            return Err(ArgError::Missing { name: FIELDS[i] });
        }
        Ok(EstimatorSettings::from_values(values))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> EstimatorSettings {
        let mut v = [0.0; 16];
        for (i, x) in v.iter_mut().enumerate() {
            *x = 0.1 * (i as f64 + 1.0) / 3.0;
        }
        v[6] = f64::INFINITY;
        EstimatorSettings::from_values(v)
    }

    #[test]
    fn the_command_line_form_round_trips_bit_for_bit() {
        let s = sample();
        let mut text = std::string::String::new();
        s.write_arg(&mut text).unwrap();
        assert!(text.starts_with("dt=0.03333333333333333,mass="), "{text}");
        assert!(text.contains("max_thrust=inf,"), "{text}");
        let back = EstimatorSettings::parse_arg(&text).unwrap();
        for (a, b) in s.values().iter().zip(back.values()) {
            assert_eq!(a.to_bits(), b.to_bits());
        }
    }

    #[test]
    fn a_bad_command_line_form_is_refused_naming_the_field() {
        let mut text = std::string::String::new();
        sample().write_arg(&mut text).unwrap();
        let msg = |t: &str| EstimatorSettings::parse_arg(t).unwrap_err().to_string();
        assert_eq!(
            msg(&text.replace("mass=", "masse=")),
            format!(
                "`masse` is not an estimator setting; they are {}",
                FIELDS.join(", ")
            )
        );
        assert_eq!(
            msg(&text.replace("dt=0.03333333333333333", "dt=fast")),
            "dt=fast: `fast` is not a number"
        );
        assert_eq!(msg(&format!("{text},dt=0.01")), "dt is given twice");
        assert_eq!(
            msg("dt=0.01"),
            format!(
                "mass is missing; every one of {} must be given",
                FIELDS.join(", ")
            )
        );
        assert_eq!(msg("dt"), "`dt` is not name=value (e.g. dt=0.01)");
    }
}
