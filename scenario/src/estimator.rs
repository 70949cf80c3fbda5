//! The `[estimator]` table: the control core's navigation filter, off by default. Its
//! measurement-noise model per group is "the [sensors] value" or a number, its process noise
//! has defaults, and its nominal model (`[estimator.model]`) takes each value from `[plant]`
//! unless the table sets it (a campaign pins it to the base scenario's value when it disperses
//! the plant: the flight computer knows only the nominal plant).
use controller::core::estimator::{EstimatorConfig, MAX_NOISE};
use msgs::estimator::EstimatorSettings;
use toml::Value;

use super::raw::RawEstimator;
use super::validate::{finite_positive, invalid};
use super::ScenarioError;
use super::SensorNoise;
use plant::actuators::ActuatorLimits;
use plant::dynamics::Switches;
use plant::params::Params;

/// Default process noise: white acceleration noise on each satellite axis [m/s^2/sqrt(Hz)].
pub const SATELLITE_ACCEL_NOISE: f64 = 0.001;
/// Default random walk of each satellite axis's unknown acceleration [m/s^3/sqrt(Hz)].
pub const SATELLITE_DISTURBANCE_WALK: f64 = 0.03;
/// Default white acceleration noise of each reel [m/s^2/sqrt(Hz)].
pub const TETHER_ACCEL_NOISE: f64 = 0.001;
/// Default random walk of each reel's unknown acceleration [m/s^3/sqrt(Hz)].
pub const TETHER_DISTURBANCE_WALK: f64 = 0.3;

/// The `[plant]` keys the filter's nominal model takes (each `[estimator.model]` key).
pub const MODEL_KEYS: [&str; 10] = ["m", "R", "mu", "E", "A", "Dr", "Ra", "ke", "km", "J"];

/// One group's measurement noise: "sensors" or a standard deviation.
fn noise(group: &str, v: &Option<Value>, sensors: f64, unit: &str) -> Result<f64, ScenarioError> {
    let key = format!("estimator.{group}");
    let allowed = format!(
        "must be \"sensors\" (the [sensors] value, {sensors} {unit}) or a standard deviation \
         from 0 to {MAX_NOISE} [{unit}]"
    );
    match v {
        None => Ok(sensors),
        Some(Value::String(s)) if s == "sensors" => Ok(sensors),
        Some(Value::Float(x)) if x.is_finite() && (0.0..=MAX_NOISE).contains(x) => Ok(*x),
        Some(Value::Integer(n)) if (0..=MAX_NOISE as i64).contains(n) => Ok(*n as f64),
        Some(Value::Float(x)) => Err(invalid(&key, x, &allowed)),
        Some(other) => Err(invalid(&key, other, &allowed)),
    }
}

/// The nominal plant the flight computer knows: `[plant]` with each `[estimator.model]` key
/// over it (a campaign keeps the base's value there where it disperses `[plant]`). The
/// navigation filter's model and the LQR's design take it.
pub(super) fn nominal_params(raw: &RawEstimator, plant: &Params) -> Result<Params, ScenarioError> {
    let m = &raw.model;
    let nominal = |name: &str, v: Option<f64>, dflt: f64, unit: &str| match v {
        Some(v) => finite_positive(&format!("estimator.model.{name}"), v, unit),
        None => Ok(dflt),
    };
    Ok(Params {
        m: nominal("m", m.m, plant.m, "kg")?,
        orbit_radius: nominal("R", m.orbit_radius, plant.orbit_radius, "m")?,
        mu: nominal("mu", m.mu, plant.mu, "m^3/s^2")?,
        youngs_modulus: nominal("E", m.youngs_modulus, plant.youngs_modulus, "Pa")?,
        area: nominal("A", m.area, plant.area, "m^2")?,
        drum: nominal("Dr", m.drum, plant.drum, "m")?,
        armature_resistance: nominal(
            "Ra",
            m.armature_resistance,
            plant.armature_resistance,
            "Ohm",
        )?,
        ke: nominal("ke", m.ke, plant.ke, "V s/rad")?,
        km: nominal("km", m.km, plant.km, "N m/A")?,
        inertia: nominal("J", m.inertia, plant.inertia, "kg m^2")?,
        ..*plant
    })
}

/// The filter's settings (its nominal model, which the fault detector takes too) and the filter
/// the scenario flies: `None` unless `[estimator] enabled = true`. Every key is checked whether
/// or not the filter is on.
pub(super) fn estimator(
    raw: &RawEstimator,
    dt: f64,
    plant: &Params,
    switches: &Switches,
    sensors: &SensorNoise,
    actuators: &ActuatorLimits,
) -> Result<(EstimatorSettings, Option<EstimatorConfig>), ScenarioError> {
    let p = nominal_params(raw, plant)?;
    let process = |name: &str, v: Option<f64>, dflt: f64, unit: &str, zero_ok: bool| {
        let key = format!("estimator.{name}");
        let v = v.unwrap_or(dflt);
        let ok = v.is_finite() && v <= MAX_NOISE && (v > 0.0 || (zero_ok && v == 0.0));
        if ok {
            Ok(v)
        } else {
            let lo = if zero_ok { ">= 0" } else { "> 0" };
            Err(invalid(
                &key,
                v,
                &format!("must be finite, {lo} and at most {MAX_NOISE} [{unit}]"),
            ))
        }
    };
    let tm = p.motor_time_constant();
    let settings = EstimatorSettings {
        dt,
        mass: p.m,
        ea: p.ea(),
        orbital_rate: if switches.orbit_terms {
            p.orbital_rate()
        } else {
            0.0
        },
        motor_time_constant: tm,
        voltage_gain: p.drum / (tm * p.ke),
        max_thrust: actuators.max_thrust.unwrap_or(f64::INFINITY),
        max_voltage: actuators.max_voltage.unwrap_or(f64::INFINITY),
        position_noise: noise(
            "position_noise",
            &raw.position_noise,
            sensors.position_noise,
            "m",
        )?,
        velocity_noise: noise(
            "velocity_noise",
            &raw.velocity_noise,
            sensors.velocity_noise,
            "m/s",
        )?,
        length_noise: noise("length_noise", &raw.length_noise, sensors.length_noise, "m")?,
        length_rate_noise: noise(
            "length_rate_noise",
            &raw.length_rate_noise,
            sensors.length_rate_noise,
            "m/s",
        )?,
        satellite_accel_noise: process(
            "satellite_accel_noise",
            raw.satellite_accel_noise,
            SATELLITE_ACCEL_NOISE,
            "m/s^2 per sqrt(Hz)",
            true,
        )?,
        satellite_disturbance_walk: process(
            "satellite_disturbance_walk",
            raw.satellite_disturbance_walk,
            SATELLITE_DISTURBANCE_WALK,
            "m/s^3 per sqrt(Hz)",
            false,
        )?,
        tether_accel_noise: process(
            "tether_accel_noise",
            raw.tether_accel_noise,
            TETHER_ACCEL_NOISE,
            "m/s^2 per sqrt(Hz)",
            true,
        )?,
        tether_disturbance_walk: process(
            "tether_disturbance_walk",
            raw.tether_disturbance_walk,
            TETHER_DISTURBANCE_WALK,
            "m/s^3 per sqrt(Hz)",
            false,
        )?,
    };
    if !raw.enabled.unwrap_or(false) {
        return Ok((settings, None));
    }
    let config = EstimatorConfig::new(settings).map_err(|e| {
        invalid(
            "estimator",
            "(this table)",
            &format!("does not make a filter: {e}"),
        )
    })?;
    Ok((settings, Some(config)))
}
