//! The `[policies]` table, checked: where each level's start policy comes from, the classical
//! law flown in place of one (at most one on the thrusters, one on the reels), the base a
//! satellite policy flies on, and the key its signatures are checked with.
use std::path::PathBuf;

use super::raw::{RawFixedGain, RawPolicies, RawReelLaw};
use super::validate::invalid;
use super::{PolicySource, ScenarioError, ScenarioPolicies};
use laws::{FixedGain, ReelLaw, SatelliteBase, SatelliteLaw};

/// The `[policies]` table, checked key by key in the table's order.
pub(super) fn policies(raw: &RawPolicies) -> Result<ScenarioPolicies, ScenarioError> {
    let mut policies = ScenarioPolicies {
        tether: source("policies.tether", &raw.tether)?,
        satellite: source("policies.satellite", &raw.satellite)?,
        fixed_gain: None,
        reel_law: None,
        satellite_law: None,
        satellite_base: None,
        trust: trust(&raw.trust)?,
    };
    if let Some(g) = &raw.fixed_gain {
        let gain = fixed_gain(g)?;
        in_place_of_satellite_policy(raw, "fixed_gain")?;
        policies.satellite = PolicySource::None;
        policies.fixed_gain = Some(gain);
    }
    if let Some(r) = &raw.reel_law {
        policies.reel_law = Some(reel_law(r)?);
        if let Some(t) = raw.tether.as_deref().filter(|s| *s != "none") {
            return Err(invalid(
                "policies.tether",
                format!("\"{t}\""),
                "policies.reel_law flies on the reels in place of a tether policy: drop \
                 policies.tether or set it to \"none\"",
            ));
        }
        policies.tether = PolicySource::None;
    }
    for (key, v) in [
        ("scheduled_gain", &raw.scheduled_gain),
        ("lqr", &raw.lqr),
        ("disturbance_feed_forward", &raw.disturbance_feed_forward),
    ] {
        let Some(v) = v else { continue };
        let law = SatelliteLaw::parse(key, "policies.", v)
            .map_err(|e| invalid(&e.key, e.value, &e.allowed))?;
        if let Some(other) = thruster_law(&policies) {
            return Err(invalid(
                &format!("policies.{key}"),
                v,
                &format!(
                    "policies.{other} is set too: one law flies on the thrusters in place of \
                     a satellite policy; keep one of them"
                ),
            ));
        }
        in_place_of_satellite_policy(raw, key)?;
        policies.satellite = PolicySource::None;
        policies.satellite_law = Some(law);
    }
    if let Some(v) = &raw.satellite_base {
        let base = SatelliteBase::parse("policies.", v)
            .map_err(|e| invalid(&e.key, e.value, &e.allowed))?;
        if let Some(other) = thruster_law(&policies) {
            return Err(invalid(
                "policies.satellite_base",
                v,
                &format!(
                    "policies.{other} flies in place of a satellite policy, and a base \
                     flies under one: keep one of them"
                ),
            ));
        }
        policies.satellite_base = Some(base);
    }
    Ok(policies)
}

/// `tether = ..` or `satellite = ..`: `"default"` (or no key), `"none"` or a policy file.
fn source(key: &str, v: &Option<String>) -> Result<PolicySource, ScenarioError> {
    match v.as_deref() {
        None | Some("default") => Ok(PolicySource::Default),
        Some("none") => Ok(PolicySource::None),
        Some("") => Err(invalid(
            key,
            "\"\"",
            "use \"default\" (the shipped policy), \"none\" (PD alone) or a policy file",
        )),
        Some(f) => Ok(PolicySource::File(PathBuf::from(f))),
    }
}

/// `trust = ..`: a public key file, not empty.
fn trust(v: &Option<String>) -> Result<Option<PathBuf>, ScenarioError> {
    match v.as_deref() {
        None => Ok(None),
        Some("") => Err(invalid(
            "policies.trust",
            "\"\"",
            "name a public key file (`controller keys init` writes \
             policy-signing.pub), or drop the key to fly unsigned policies",
        )),
        Some(f) => Ok(Some(PathBuf::from(f))),
    }
}

/// The `fixed_gain` table, checked: both kp and kd, each finite and >= 0.
fn fixed_gain(g: &RawFixedGain) -> Result<FixedGain, ScenarioError> {
    let (Some(kp), Some(kd)) = (g.kp, g.kd) else {
        return Err(invalid(
            "policies.fixed_gain",
            format!(
                "{{ {}}}",
                [("kp", g.kp), ("kd", g.kd)]
                    .iter()
                    .filter_map(|(n, v)| v.map(|v| format!("{n} = {v} ")))
                    .collect::<String>()
            ),
            "needs both kp [s^-2] and kd [s^-1], e.g. { kp = 10.0, kd = 4.0 }",
        ));
    };
    FixedGain::checked(kp, kd).map_err(|e| {
        invalid(
            &format!("policies.fixed_gain.{}", e.name),
            e.value,
            &e.allowed(),
        )
    })
}

/// The `[policies] reel_law` table, checked: kp and kd finite and >= 0, feed_forward given.
fn reel_law(r: &RawReelLaw) -> Result<ReelLaw, ScenarioError> {
    let (Some(kp), Some(kd), Some(ff)) = (r.kp, r.kd, r.feed_forward) else {
        let given: String = [
            r.kp.map(|v| format!("kp = {v} ")),
            r.kd.map(|v| format!("kd = {v} ")),
            r.feed_forward.map(|v| format!("feed_forward = {v} ")),
        ]
        .into_iter()
        .flatten()
        .collect();
        return Err(invalid(
            "policies.reel_law",
            format!("{{ {given}}}"),
            "needs kp [V/m], kd [V s/m] and feed_forward (true or false), e.g. \
             { kp = 20.0, kd = 1.0, feed_forward = true }",
        ));
    };
    ReelLaw::checked(kp, kd, ff).map_err(|e| {
        invalid(
            &format!("policies.reel_law.{}", e.name),
            e.value,
            &e.allowed(),
        )
    })
}

/// The law set so far that flies on the thrusters in place of a satellite policy: its key.
fn thruster_law(policies: &ScenarioPolicies) -> Option<&'static str> {
    if policies.fixed_gain.is_some() {
        Some("fixed_gain")
    } else {
        policies.satellite_law.map(|l| l.key())
    }
}

/// Refuses a satellite policy beside the law `key`, which flies in its place.
fn in_place_of_satellite_policy(raw: &RawPolicies, key: &str) -> Result<(), ScenarioError> {
    if let Some(sat) = raw.satellite.as_deref().filter(|s| *s != "none") {
        return Err(invalid(
            "policies.satellite",
            format!("\"{sat}\""),
            &format!(
                "policies.{key} flies on the thrusters in place of a satellite policy: \
                 drop policies.satellite or set it to \"none\""
            ),
        ));
    }
    Ok(())
}
