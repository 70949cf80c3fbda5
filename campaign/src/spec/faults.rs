//! The spec's `[faults]` table and the fault each sample draws from it.
use std::path::Path;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use toml::{Table, Value};

use super::dist::{dist_of, unit, Dist, RawDist};
use super::{set, stream_seed};
use crate::{invalid, CampaignError};
use plant_sim::closed_loop::scenario::Scenario;

/// The spec's `[faults]` table: which kind each sample flies (in turn), and how its time, its
/// stuck thrust and its torque drop are drawn.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFaultSpec {
    kinds: Vec<String>,
    time: RawDist,
    value: Option<RawDist>,
    fraction: Option<RawDist>,
}

/// How a campaign disperses faults: sample i flies `kinds[i mod kinds.len()]` ("none": no
/// fault), on an axis drawn uniformly among that kind's, from a drawn time; a stuck thruster
/// at a drawn magnitude of either sign, a reel whose torque constant drops by a drawn fraction.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultSpec {
    pub kinds: Vec<String>,
    pub time: Dist,
    /// |stuck thrust| [m/s^2] (needed with "thruster_stuck").
    pub value: Option<Dist>,
    /// Torque-constant drop (needed with "reel_torque").
    pub fraction: Option<Dist>,
}

impl FaultSpec {
    /// The scenario keys of sample `index`'s fault (none for a "none" sample), drawn from the
    /// stream of (seed, index, "faults").
    pub(super) fn draw(&self, seed: u64, index: u64) -> Vec<(String, Value)> {
        let kind = &self.kinds[(index % self.kinds.len() as u64) as usize];
        if kind == "none" {
            return Vec::new();
        }
        let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(seed, index, "faults"));
        let axes: i64 = if kind.starts_with("thruster") { 6 } else { 3 };
        let axis = ((unit(&mut rng) * axes as f64) as i64).min(axes - 1);
        let time = self.time.draw(&mut rng);
        let mut v = vec![
            ("faults.kind".to_string(), Value::String(kind.clone())),
            ("faults.axis".to_string(), Value::Integer(axis)),
            ("faults.time".to_string(), time),
        ];
        match kind.as_str() {
            "thruster_stuck" => {
                let sign = if unit(&mut rng) < 0.5 { -1.0 } else { 1.0 };
                let m = self.value.as_ref().map(|d| d.draw(&mut rng));
                let m = m.and_then(|m| m.as_float()).unwrap_or(0.0);
                v.push(("faults.value".into(), Value::Float(sign * m)));
            }
            "reel_torque" => {
                if let Some(d) = &self.fraction {
                    v.push(("faults.fraction".into(), d.draw(&mut rng)));
                }
            }
            _ => {}
        }
        v
    }

    /// Checks the kinds and each distribution: every kind known, the ones a kind needs given,
    /// and every probe of each (both ends of a uniform, ..) a fault the base scenario accepts.
    pub(super) fn check(
        raw: RawFaultSpec,
        base: &Table,
        base_path: &Path,
    ) -> Result<FaultSpec, CampaignError> {
        use plant::faults::KIND_NAMES;
        if raw.kinds.is_empty() {
            return Err(invalid("faults.kinds", "needs at least one kind"));
        }
        for k in &raw.kinds {
            if k != "none" && !KIND_NAMES.contains(&k.as_str()) {
                return Err(invalid(
                    "faults.kinds",
                    format!(
                        "\"{k}\" is not a fault kind: use \"none\" or one of {}",
                        KIND_NAMES.join(", ")
                    ),
                ));
            }
        }
        let spec = FaultSpec {
            time: dist_of("faults.time", raw.time)?,
            value: raw.value.map(|d| dist_of("faults.value", d)).transpose()?,
            fraction: raw
                .fraction
                .map(|d| dist_of("faults.fraction", d))
                .transpose()?,
            kinds: raw.kinds,
        };
        let has = |k: &str| spec.kinds.iter().any(|x| x == k);
        for (kind, key, given) in [
            ("thruster_stuck", "faults.value", spec.value.is_some()),
            ("reel_torque", "faults.fraction", spec.fraction.is_some()),
        ] {
            if has(kind) != given {
                return Err(invalid(
                    key,
                    if given {
                        format!("is drawn for kind {kind} only, which faults.kinds does not name")
                    } else {
                        format!("is needed: faults.kinds names {kind}")
                    },
                ));
            }
        }
        let probe = |key: &str, d: &Dist, fixed: &[(&str, Value)]| -> Result<(), CampaignError> {
            for p in d.probes() {
                let mut t = base.clone();
                for (k, v) in fixed {
                    set(&mut t, k, v.clone()).map_err(|e| invalid(key, e))?;
                }
                set(&mut t, key, p.clone()).map_err(|e| invalid(key, e))?;
                let text = toml::to_string(&t).map_err(|e| invalid(key, e))?;
                Scenario::from_toml_str_at(&text, base_path).map_err(|e| {
                    invalid(
                        key,
                        format!("= {}: at {p} the scenario is refused: {e}", d.shown()),
                    )
                })?;
            }
            Ok(())
        };
        let kind = |k: &str| ("faults.kind", Value::String(k.into()));
        let axis = ("faults.axis", Value::Integer(0));
        let time0 = ("faults.time", Value::Float(0.0));
        let first = spec.kinds.iter().find(|k| *k != "none");
        if let Some(k) = first {
            let mut fixed = vec![kind(k), axis.clone()];
            if k == "thruster_stuck" {
                fixed.push(("faults.value", Value::Float(0.0)));
            }
            if k == "reel_torque" {
                fixed.push(("faults.fraction", Value::Float(0.0)));
            }
            probe("faults.time", &spec.time, &fixed)?;
        }
        if let Some(d) = &spec.value {
            probe(
                "faults.value",
                d,
                &[kind("thruster_stuck"), axis.clone(), time0.clone()],
            )?;
            let neg = match d {
                Dist::Uniform(lo, hi) => Dist::Uniform(-hi, -lo),
                other => other.clone(),
            };
            probe(
                "faults.value",
                &neg,
                &[kind("thruster_stuck"), axis.clone(), time0.clone()],
            )?;
        }
        if let Some(d) = &spec.fraction {
            probe("faults.fraction", d, &[kind("reel_torque"), axis, time0])?;
        }
        Ok(spec)
    }
}
