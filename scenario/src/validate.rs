//! The checks of single values and of the `[pass]` and `[sil]` tables; each refusal names the
//! key, the value and what is allowed.
use std::fmt;

use super::raw::{RawActuators, RawFaultDetection, RawFaults, RawPass, RawSensors, RawSil};
use super::{PassCriteria, SafeCommand, SilSettings};
use super::{ScenarioError, SensorNoise};
use controller::core::faults::FaultDetectorConfig;
use msgs::estimator::EstimatorSettings;
use plant::actuators::ActuatorLimits;
use plant::faults::{Fault, FaultKind, KIND_NAMES};

pub(super) fn invalid(key: &str, value: impl fmt::Display, allowed: &str) -> ScenarioError {
    ScenarioError::Invalid {
        key: key.to_string(),
        value: value.to_string(),
        allowed: allowed.to_string(),
    }
}

pub(super) fn finite_positive(key: &str, v: f64, unit: &str) -> Result<f64, ScenarioError> {
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(key, v, &format!("must be finite and > 0 [{unit}]")))
    }
}

pub(super) fn finite_non_negative(key: &str, v: f64, unit: &str) -> Result<f64, ScenarioError> {
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(
            key,
            v,
            &format!("must be finite and >= 0 [{unit}]"),
        ))
    }
}

pub(super) fn array<const N: usize>(
    key: &str,
    v: &[f64],
    names: &str,
) -> Result<[f64; N], ScenarioError> {
    if v.len() != N {
        return Err(invalid(
            key,
            format!("{v:?}"),
            &format!("needs exactly {N} values ({names}), got {}", v.len()),
        ));
    }
    if let Some(i) = v.iter().position(|x| !x.is_finite()) {
        return Err(invalid(
            key,
            format!("{v:?}"),
            &format!("every value must be finite (value {} is {})", i + 1, v[i]),
        ));
    }
    let mut out = [0.0; N];
    out.copy_from_slice(v);
    Ok(out)
}

pub(super) const POS_NAMES: &str = "x1, y1, x2, y2, x3, y3";
pub(super) const VEL_NAMES: &str = "vx1, vy1, vx2, vy2, vx3, vy3";
pub(super) const TETHER_NAMES: &str = "l12, l23, l13";

pub(super) fn count(
    key: &str,
    v: Option<i64>,
    lo: i64,
    hi: i64,
    what: &str,
) -> Result<Option<u64>, ScenarioError> {
    match v {
        None => Ok(None),
        Some(n) if (lo..=hi).contains(&n) => Ok(Some(n as u64)),
        Some(n) => Err(invalid(
            key,
            n,
            &format!("must be a whole number from {lo} to {hi} ({what})"),
        )),
    }
}

pub(super) fn pass_criteria(raw: &RawPass) -> Result<PassCriteria, ScenarioError> {
    let limit = |key: &str, v: Option<f64>, unit: &str| -> Result<Option<f64>, ScenarioError> {
        v.map(|v| finite_positive(key, v, unit)).transpose()
    };
    Ok(PassCriteria {
        max_position_error: limit("pass.max_position_error", raw.max_position_error, "m")?,
        max_tether_length_error: limit(
            "pass.max_tether_length_error",
            raw.max_tether_length_error,
            "m",
        )?,
        max_peak_tension: limit("pass.max_peak_tension", raw.max_peak_tension, "N")?,
        min_peak_tension: limit("pass.min_peak_tension", raw.min_peak_tension, "N")?,
        max_missed_commands: count(
            "pass.max_missed_commands",
            raw.max_missed_commands,
            0,
            i64::MAX,
            "control periods",
        )?,
        max_safe_mode_steps: count(
            "pass.max_safe_mode_steps",
            raw.max_safe_mode_steps,
            0,
            i64::MAX,
            "control steps",
        )?,
    })
}

pub(super) fn sil_settings(raw: &RawSil) -> Result<SilSettings, ScenarioError> {
    let d = SilSettings::default();
    let safe_command =
        match raw.safe_command.as_deref() {
            None => d.safe_command,
            Some("zero") => SafeCommand::Zero,
            Some("hold") => SafeCommand::Hold,
            Some(other) => return Err(invalid(
                "sil.safe_command",
                format!("\"{other}\""),
                "must be \"zero\" (every voltage and thrust zero) or \"hold\" (the last command)",
            )),
        };
    let lockstep_timeout = raw.lockstep_timeout.unwrap_or(d.lockstep_timeout);
    if !(lockstep_timeout.is_finite() && (0.1..=3600.0).contains(&lockstep_timeout)) {
        return Err(invalid(
            "sil.lockstep_timeout",
            lockstep_timeout,
            "must be from 0.1 to 3600 [s]",
        ));
    }
    Ok(SilSettings {
        silent_periods: count(
            "sil.silent_periods",
            raw.silent_periods,
            1,
            1_000_000,
            "control periods without a command before the safe command",
        )?
        .unwrap_or(d.silent_periods),
        safe_command,
        max_restarts: count(
            "sil.max_restarts",
            raw.max_restarts,
            0,
            100,
            "controller restarts",
        )?
        .map_or(d.max_restarts, |n| n as u32),
        lockstep_timeout,
    })
}

pub(super) fn sensor_noise(raw: &RawSensors) -> Result<SensorNoise, ScenarioError> {
    let sd = |key: &str, v: Option<f64>, unit: &str| {
        finite_non_negative(
            key,
            v.unwrap_or(0.0),
            &format!("{unit}, a standard deviation"),
        )
    };
    let seed = match raw.seed {
        None => 0,
        Some(n) if n >= 0 => n as u64,
        Some(n) => {
            return Err(invalid(
                "sensors.seed",
                n,
                "must be a whole number >= 0 (the seed of the noise streams)",
            ))
        }
    };
    Ok(SensorNoise {
        position_noise: sd("sensors.position_noise", raw.position_noise, "m")?,
        velocity_noise: sd("sensors.velocity_noise", raw.velocity_noise, "m/s")?,
        length_noise: sd("sensors.length_noise", raw.length_noise, "m")?,
        length_rate_noise: sd("sensors.length_rate_noise", raw.length_rate_noise, "m/s")?,
        seed,
    })
}

pub(super) fn actuator_limits(raw: &RawActuators) -> Result<ActuatorLimits, ScenarioError> {
    Ok(ActuatorLimits {
        max_thrust: raw
            .max_thrust
            .map(|v| finite_positive("actuators.max_thrust", v, "m/s^2 per axis"))
            .transpose()?,
        max_voltage: raw
            .max_voltage
            .map(|v| finite_positive("actuators.max_voltage", v, "V"))
            .transpose()?,
        latch_valves: raw.latch_valves.unwrap_or(false),
    })
}

/// The `[fault_detection]` table: the detector on unless `enabled = false`, on the nominal
/// model `nominal`, with the lost-thrust reallocation's share in [0, 1] and its largest length
/// shift in [0, 2] m (the tether termination limit is 2 m).
pub(super) fn fault_detection(
    raw: &RawFaultDetection,
    nominal: &EstimatorSettings,
    actuators: &ActuatorLimits,
) -> Result<Option<FaultDetectorConfig>, ScenarioError> {
    let bounded = |key: &str, v: Option<f64>, hi: f64, unit: &str| match v {
        Some(x) if !(x.is_finite() && (0.0..=hi).contains(&x)) => {
            Err(invalid(key, x, &format!("must be within [0, {hi}]{unit}")))
        }
        _ => Ok(v),
    };
    let gain = bounded(
        "fault_detection.reallocation_gain",
        raw.reallocation_gain,
        1.0,
        " (0: a lost thruster's command is not asked of the tethers)",
    )?;
    let shift = bounded(
        "fault_detection.reallocation_max_shift",
        raw.reallocation_max_shift,
        2.0,
        " m",
    )?;
    if !raw.enabled.unwrap_or(true) {
        if let Some(key) = [
            ("fault_detection.reallocation_gain", gain.is_some()),
            ("fault_detection.reallocation_max_shift", shift.is_some()),
            ("fault_detection.ride", raw.ride.is_some()),
        ]
        .iter()
        .find_map(|(k, set)| set.then_some(*k))
        {
            return Err(invalid(
                key,
                "(set)",
                "acts on a detection: it needs the detector (drop it, or enabled = true)",
            ));
        }
        return Ok(None);
    }
    let mut config = FaultDetectorConfig::from_model(nominal);
    if let Some(g) = gain {
        config.reallocation.gain = g;
    }
    if let Some(s) = shift {
        config.reallocation.max_shift = s;
    }
    // The controller closes a failing axis's latch valve when the plant carries them.
    config.latch_valves = actuators.latch_valves;
    config.ride = raw.ride.unwrap_or(false);
    Ok(Some(config))
}

/// The `[faults]` table: no fault without it (or with `kind = "none"`); otherwise one fault of
/// a known kind, on an axis that exists, from a time within the run, with the value its kind
/// needs and no key another kind takes.
pub(super) fn fault(
    raw: &RawFaults,
    duration: f64,
    actuators: &ActuatorLimits,
) -> Result<Option<Fault>, ScenarioError> {
    let Some(kind) = fault_kind_name(raw)? else {
        return Ok(None);
    };
    let axis = fault_axis(raw, kind)?;
    let time = fault_time(raw, duration)?;
    let unused = |key: &str, given: bool, owner: &str| -> Result<(), ScenarioError> {
        if given {
            Err(invalid(
                key,
                "(set)",
                &format!("applies to kind \"{owner}\" only, not \"{kind}\""),
            ))
        } else {
            Ok(())
        }
    };
    if kind != "thruster_stuck" {
        unused("faults.value", raw.value.is_some(), "thruster_stuck")?;
    }
    if kind != "reel_torque" {
        unused("faults.fraction", raw.fraction.is_some(), "reel_torque")?;
    }
    let kind = fault_kind(raw, kind, axis, actuators)?;
    Ok(Some(Fault { kind, time }))
}

/// The `[faults]` table's kind: `None` without one (or with `kind = "none"`, and then no other
/// key), else a known kind's name.
fn fault_kind_name(raw: &RawFaults) -> Result<Option<&str>, ScenarioError> {
    let kinds = || {
        format!(
            "must be \"none\" or one of {}",
            KIND_NAMES
                .iter()
                .map(|k| format!("\"{k}\""))
                .collect::<Vec<_>>()
                .join(", ")
        )
    };
    let kind = match raw.kind.as_deref() {
        None | Some("none") => {
            let given = [
                ("faults.axis", raw.axis.is_some()),
                ("faults.time", raw.time.is_some()),
                ("faults.value", raw.value.is_some()),
                ("faults.fraction", raw.fraction.is_some()),
            ];
            if let Some((key, _)) = given.iter().find(|(_, g)| *g) {
                return Err(invalid(
                    key,
                    "(set)",
                    &format!("needs faults.kind: {}", kinds()),
                ));
            }
            return Ok(None);
        }
        Some(k) => k,
    };
    if !KIND_NAMES.contains(&kind) {
        return Err(invalid("faults.kind", format!("\"{kind}\""), &kinds()));
    }
    Ok(Some(kind))
}

/// The `[faults]` table's axis: a thrust axis 0..5 for a thruster kind, else a reel or tether
/// 0..2.
fn fault_axis(raw: &RawFaults, kind: &str) -> Result<usize, ScenarioError> {
    let thruster = kind.starts_with("thruster");
    let (hi, names) = if thruster {
        (5, "a thrust axis 0..5: ux1, uy1, ux2, uy2, ux3, uy3")
    } else {
        (2, "a reel or tether 0..2: l12, l23, l13")
    };
    match raw.axis {
        None => Err(invalid(
            "faults.axis",
            "(missing)",
            &format!("is required: {names}"),
        )),
        Some(a) if (0..=hi).contains(&a) => Ok(a as usize),
        Some(a) => Err(invalid(
            "faults.axis",
            a,
            &format!("is out of range for kind \"{kind}\": {names}"),
        )),
    }
}

/// The `[faults]` table's time: within the run.
fn fault_time(raw: &RawFaults, duration: f64) -> Result<f64, ScenarioError> {
    match raw.time {
        None => Err(invalid(
            "faults.time",
            "(missing)",
            "is required: when the fault starts [s]",
        )),
        Some(t) if t.is_finite() && (0.0..duration).contains(&t) => Ok(t),
        Some(t) => Err(invalid(
            "faults.time",
            t,
            &format!(
                "must be within [0, duration = {duration}) [s]: a fault past the run never happens"
            ),
        )),
    }
}

/// The fault of the known kind `kind` on `axis`, with the value or fraction it needs.
fn fault_kind(
    raw: &RawFaults,
    kind: &str,
    axis: usize,
    actuators: &ActuatorLimits,
) -> Result<FaultKind, ScenarioError> {
    Ok(match kind {
        "thruster_stuck" => {
            let limit = actuators.max_thrust.unwrap_or(f64::INFINITY);
            let value = match raw.value {
                Some(v) if v.is_finite() && v.abs() <= limit => v,
                Some(v) => {
                    return Err(invalid(
                        "faults.value",
                        v,
                        &format!(
                            "must be finite and within the thrust limit +-{limit} [m/s^2] \
                             ([actuators] max_thrust)"
                        ),
                    ))
                }
                None => return Err(invalid(
                    "faults.value",
                    "(missing)",
                    "is required with kind \"thruster_stuck\": the thrust it is stuck at [m/s^2]",
                )),
            };
            FaultKind::ThrusterStuck { axis, value }
        }
        "thruster_lost" => FaultKind::ThrusterLost { axis },
        "reel_torque" => {
            let fraction = match raw.fraction {
                Some(f) if f.is_finite() && (0.0..1.0).contains(&f) => f,
                Some(f) => {
                    return Err(invalid(
                        "faults.fraction",
                        f,
                        "must be within [0, 1): the share of the torque constant lost",
                    ))
                }
                None => {
                    return Err(invalid(
                        "faults.fraction",
                        "(missing)",
                        "is required with kind \"reel_torque\": the share of the torque \
                         constant lost, in [0, 1)",
                    ))
                }
            };
            FaultKind::ReelTorque {
                reel: axis,
                fraction,
            }
        }
        "reel_jam" => FaultKind::ReelJam { reel: axis },
        _ => FaultKind::LengthSensorFrozen { tether: axis },
    })
}
