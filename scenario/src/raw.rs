//! The scenario file as TOML gives it, before validation: every key optional, unknown keys
//! refused.
use serde::Deserialize;

use plant::params::Params;

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawScenario {
    pub(super) name: Option<String>,
    pub(super) description: Option<String>,
    pub(super) duration: Option<f64>,
    pub(super) dt: Option<f64>,
    pub(super) controller: Option<String>,
    pub(super) settle_time: Option<f64>,
    #[serde(default)]
    pub(super) gains: RawGains,
    #[serde(default)]
    pub(super) disturbances: RawDisturbances,
    #[serde(default)]
    pub(super) model: RawModel,
    #[serde(default)]
    pub(super) initial: RawInitial,
    #[serde(default)]
    pub(super) plant: Params,
    #[serde(default)]
    pub(super) pass: RawPass,
    #[serde(default)]
    pub(super) sil: RawSil,
    #[serde(default)]
    pub(super) policies: RawPolicies,
    #[serde(default)]
    pub(super) sensors: RawSensors,
    #[serde(default)]
    pub(super) actuators: RawActuators,
    #[serde(default)]
    pub(super) estimator: RawEstimator,
    #[serde(default)]
    pub(super) faults: RawFaults,
    #[serde(default)]
    pub(super) fault_detection: RawFaultDetection,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFaults {
    pub(super) kind: Option<String>,
    pub(super) axis: Option<i64>,
    pub(super) time: Option<f64>,
    pub(super) value: Option<f64>,
    pub(super) fraction: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFaultDetection {
    pub(super) enabled: Option<bool>,
    pub(super) reallocation_gain: Option<f64>,
    pub(super) reallocation_max_shift: Option<f64>,
    pub(super) ride: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSensors {
    pub(super) position_noise: Option<f64>,
    pub(super) velocity_noise: Option<f64>,
    pub(super) length_noise: Option<f64>,
    pub(super) length_rate_noise: Option<f64>,
    pub(super) seed: Option<i64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawActuators {
    pub(super) max_thrust: Option<f64>,
    pub(super) max_voltage: Option<f64>,
    pub(super) latch_valves: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPolicies {
    pub(super) tether: Option<String>,
    pub(super) satellite: Option<String>,
    pub(super) fixed_gain: Option<RawFixedGain>,
    pub(super) reel_law: Option<RawReelLaw>,
    /// Checked key by key by `SatelliteLaw::parse`.
    pub(super) scheduled_gain: Option<toml::Value>,
    pub(super) lqr: Option<toml::Value>,
    pub(super) disturbance_feed_forward: Option<toml::Value>,
    /// Checked key by key by `SatelliteBase::parse`.
    pub(super) satellite_base: Option<toml::Value>,
    pub(super) trust: Option<String>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawReelLaw {
    pub(super) kp: Option<f64>,
    pub(super) kd: Option<f64>,
    pub(super) feed_forward: Option<bool>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFixedGain {
    pub(super) kp: Option<f64>,
    pub(super) kd: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawPass {
    pub(super) max_position_error: Option<f64>,
    pub(super) max_tether_length_error: Option<f64>,
    pub(super) max_peak_tension: Option<f64>,
    pub(super) min_peak_tension: Option<f64>,
    pub(super) max_missed_commands: Option<i64>,
    pub(super) max_safe_mode_steps: Option<i64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSil {
    pub(super) silent_periods: Option<i64>,
    pub(super) safe_command: Option<String>,
    pub(super) max_restarts: Option<i64>,
    pub(super) lockstep_timeout: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawGains {
    pub(super) kp1: Option<f64>,
    pub(super) kd1: Option<f64>,
    pub(super) kp2: Option<f64>,
    pub(super) kd2: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDisturbances {
    pub(super) satellites: Option<bool>,
    pub(super) reels: Option<bool>,
    pub(super) delta_sign: Option<f64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawModel {
    pub(super) orbit_terms: Option<bool>,
    pub(super) substeps: Option<i64>,
}

#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawInitial {
    pub(super) start: Option<String>,
    pub(super) position_offset: Option<Vec<f64>>,
    pub(super) velocity_offset: Option<Vec<f64>>,
    pub(super) position: Option<Vec<f64>>,
    pub(super) velocity: Option<Vec<f64>>,
    pub(super) tether_length: Option<Vec<f64>>,
    pub(super) reel_speed: Option<Vec<f64>>,
}

/// `[estimator]`: the navigation filter (checked in `estimator.rs`).
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEstimator {
    pub(super) enabled: Option<bool>,
    pub(super) position_noise: Option<toml::Value>,
    pub(super) velocity_noise: Option<toml::Value>,
    pub(super) length_noise: Option<toml::Value>,
    pub(super) length_rate_noise: Option<toml::Value>,
    pub(super) satellite_accel_noise: Option<f64>,
    pub(super) satellite_disturbance_walk: Option<f64>,
    pub(super) tether_accel_noise: Option<f64>,
    pub(super) tether_disturbance_walk: Option<f64>,
    #[serde(default)]
    pub(super) model: RawEstimatorModel,
}

/// `[estimator.model]`: the nominal plant of the navigation filter's model, by the `[plant]`
/// names.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEstimatorModel {
    pub(super) m: Option<f64>,
    #[serde(rename = "R")]
    pub(super) orbit_radius: Option<f64>,
    pub(super) mu: Option<f64>,
    #[serde(rename = "E")]
    pub(super) youngs_modulus: Option<f64>,
    #[serde(rename = "A")]
    pub(super) area: Option<f64>,
    #[serde(rename = "Dr")]
    pub(super) drum: Option<f64>,
    #[serde(rename = "Ra")]
    pub(super) armature_resistance: Option<f64>,
    pub(super) ke: Option<f64>,
    pub(super) km: Option<f64>,
    #[serde(rename = "J")]
    pub(super) inertia: Option<f64>,
}
