//! The `[gains]`, `[disturbances]`, `[model]` and `[plant]` tables, checked: PD's gains, the
//! plant's switches and RK4 substeps, and its parameters.
use controller::Gains;

use super::raw::{RawDisturbances, RawGains, RawModel};
use super::validate::{finite_non_negative, invalid};
use super::ScenarioError;
use plant::dynamics::Switches;
use plant::params::Params;

/// PD's gains (`[gains]`), each finite and >= 0, the controller's defaults where not given.
pub(super) fn gains(raw: &RawGains) -> Result<Gains, ScenarioError> {
    let d = Gains::default();
    Ok(Gains {
        kp1: finite_non_negative("gains.kp1", raw.kp1.unwrap_or(d.kp1), "V/m")?,
        kd1: finite_non_negative("gains.kd1", raw.kd1.unwrap_or(d.kd1), "V s/m")?,
        kp2: finite_non_negative("gains.kp2", raw.kp2.unwrap_or(d.kp2), "1/s^2")?,
        kd2: finite_non_negative("gains.kd2", raw.kd2.unwrap_or(d.kd2), "1/s")?,
    })
}

/// The plant's switches: the disturbances (`[disturbances]`, on by default, delta's sign
/// finite) and the orbit terms (`[model] orbit_terms`, on by default).
pub(super) fn switches(
    disturbances: &RawDisturbances,
    model: &RawModel,
) -> Result<Switches, ScenarioError> {
    let delta_sign = disturbances.delta_sign.unwrap_or(1.0);
    if !delta_sign.is_finite() {
        return Err(invalid(
            "disturbances.delta_sign",
            delta_sign,
            "must be finite (1.0 as Eq. 6 prints it, -1.0 as Eq. 3 rearranged gives)",
        ));
    }
    Ok(Switches {
        satellite_disturbance: disturbances.satellites.unwrap_or(true),
        reel_disturbance: disturbances.reels.unwrap_or(true),
        delta_sign,
        orbit_terms: model.orbit_terms.unwrap_or(true),
    })
}

/// `[model] substeps`: RK4 steps per control period, 1 (the default) to 1000.
pub(super) fn substeps(model: &RawModel) -> Result<u32, ScenarioError> {
    let substeps = model.substeps.unwrap_or(1);
    if !(1..=1000).contains(&substeps) {
        return Err(invalid(
            "model.substeps",
            substeps,
            "must be a whole number from 1 to 1000 (RK4 steps per control period)",
        ));
    }
    Ok(substeps as u32)
}

/// The `[plant]` table: every parameter finite, the physical quantities > 0.
pub(super) fn plant(params: Params) -> Result<Params, ScenarioError> {
    for (name, v) in params.named() {
        let key = format!("plant.{name}");
        if !v.is_finite() {
            return Err(invalid(&key, v, "must be finite"));
        }
        if Params::must_be_positive(name) && v <= 0.0 {
            return Err(invalid(&key, v, "must be > 0 (a physical quantity)"));
        }
    }
    Ok(params)
}
