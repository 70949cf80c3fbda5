//! The plant state at t = 0 from the `[initial]` table.
use controller::{Reference, ReferenceParams};
use msgs::STATE_DIM;

use super::raw::RawInitial;
use super::validate::*;
use crate::ScenarioError;
use plant::params::Params;

pub(super) fn initial_state(
    raw: &RawInitial,
    params: &Params,
) -> Result<[f64; STATE_DIM], ScenarioError> {
    let start = raw.start.as_deref().unwrap_or("reference");
    let mut y = match start {
        "reference" => {
            let rp = ReferenceParams {
                l0: params.l0,
                a: params.a,
                omega0: params.omega0,
            };
            Reference::at(0.0, &rp).as_state()
        }
        "explicit" => {
            for (key, v) in [
                ("initial.position", &raw.position),
                ("initial.velocity", &raw.velocity),
                ("initial.tether_length", &raw.tether_length),
                ("initial.reel_speed", &raw.reel_speed),
            ] {
                if v.is_none() {
                    return Err(invalid(
                        key,
                        "(missing)",
                        "is required with start = \"explicit\" (or use start = \"reference\")",
                    ));
                }
            }
            for (key, v) in [
                ("initial.position_offset", &raw.position_offset),
                ("initial.velocity_offset", &raw.velocity_offset),
            ] {
                if let Some(v) = v {
                    return Err(invalid(
                        key,
                        format!("{v:?}"),
                        "offsets apply to start = \"reference\" only; put the values in position/velocity",
                    ));
                }
            }
            [0.0; STATE_DIM]
        }
        other => {
            return Err(invalid(
                "initial.start",
                format!("\"{other}\""),
                "must be \"reference\" (on the reference at t = 0) or \"explicit\"",
            ))
        }
    };
    if let Some(v) = &raw.position {
        y[0..6].copy_from_slice(&array::<6>("initial.position", v, POS_NAMES)?);
    }
    if let Some(v) = &raw.velocity {
        y[6..12].copy_from_slice(&array::<6>("initial.velocity", v, VEL_NAMES)?);
    }
    if let Some(v) = &raw.tether_length {
        let l = array::<3>("initial.tether_length", v, TETHER_NAMES)?;
        if l.iter().any(|&x| x <= 0.0) {
            return Err(invalid(
                "initial.tether_length",
                format!("{v:?}"),
                "every natural length must be > 0 [m]",
            ));
        }
        y[12..15].copy_from_slice(&l);
    }
    if let Some(v) = &raw.reel_speed {
        y[15..18].copy_from_slice(&array::<3>("initial.reel_speed", v, TETHER_NAMES)?);
    }
    if let Some(v) = &raw.position_offset {
        let off = array::<6>("initial.position_offset", v, POS_NAMES)?;
        for k in 0..6 {
            y[k] += off[k];
        }
    }
    if let Some(v) = &raw.velocity_offset {
        let off = array::<6>("initial.velocity_offset", v, VEL_NAMES)?;
        for k in 0..6 {
            y[6 + k] += off[k];
        }
    }
    Ok(y)
}
