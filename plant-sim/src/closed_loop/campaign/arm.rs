//! One arm of a campaign: what flies with the PD law on every sample (the policies, a fixed
//! gain, the navigation filter switch), and its table in the spec, checked key by key.
use toml::Value;

use crate::closed_loop::control::{FixedGain, ReelLaw, SatelliteBase, SatelliteLaw, ScheduledGain};
use crate::closed_loop::policies::PolicyPlan;

use super::{invalid, CampaignError};

/// One arm: what flies with the PD law.
///
/// The rule: an arm says what it changes, level by level; a level it does not name flies what
/// the base scenario's `[policies]` says (by default the shipped policy). `pd_only = true`
/// flies PD alone on both levels; `tether_policy` / `satellite_policy` = `"default"` (the
/// shipped policy), `"none"` (PD alone on that level) or a policy file (from the spec's
/// folder); `fixed_gain = { kp, kd }` flies a fixed extra satellite gain on the thrusters in
/// place of a satellite policy, `scheduled_gain = { soft, stiff, from, to }` a gain scheduled
/// from soft to stiff over time since the start, `lqr = { position, velocity }` the LQR's
/// thrusts in place of PD's (at most one of the three); `satellite_base = { scheduled_gain =
/// { .. }, policy = "hash" }` the scheduled gain a satellite policy was trained on, under that
/// policy (the arm's `satellite_policy`, which must have that hash); `reel_law = { kp, kd, feed_forward }`
/// flies a tuned reel law on the reels in place of a tether policy; `policy_dir` is where
/// `"default"` looks; `estimator = true`
/// or `false` flies the navigation filter (the base scenario's `[estimator]` settings) or not,
/// whatever the base's `enabled` says. So PD + the tether policy alone is
/// `{ tether_policy = "..", satellite_policy = "none" }`.
#[derive(Debug, Clone)]
pub struct Arm {
    pub name: String,
    /// The policies (and the fixed gain) the arm flies.
    pub plan: PolicyPlan,
    /// The navigation filter on (`true`) or off (`false`) in this arm; `None`: as the base
    /// scenario says.
    pub estimator: Option<bool>,
    /// The planned policies' bytes, read once (tether, satellite).
    pub tether: Option<Vec<u8>>,
    pub satellite: Option<Vec<u8>>,
}

impl Arm {
    /// The same arm with `gain` as its fixed gain (what `campaign tune` flies).
    pub fn with_fixed_gain(&self, gain: FixedGain) -> Arm {
        let mut a = self.clone();
        a.plan.fixed_gain = Some(gain);
        a
    }

    /// The same arm with `law` as its reel law (what `campaign tune` flies on a reel arm).
    pub fn with_reel_law(&self, law: ReelLaw) -> Arm {
        let mut a = self.clone();
        a.plan.reel_law = Some(law);
        a
    }

    /// The same arm with `schedule` as its scheduled gain (what `campaign tune` flies on an
    /// arm with a `scheduled_gain`).
    pub fn with_scheduled_gain(&self, schedule: ScheduledGain) -> Arm {
        let mut a = self.clone();
        a.plan.satellite_law = Some(SatelliteLaw::Scheduled(schedule));
        a
    }

    /// The arm's scheduled gain, if it flies one.
    pub fn scheduled_gain(&self) -> Option<ScheduledGain> {
        match self.plan.satellite_law {
            Some(SatelliteLaw::Scheduled(g)) => Some(g),
            _ => None,
        }
    }

    /// What each level flies, by hash (the same on every machine, for `campaign.json`):
    /// `{"tether": "fbb4e645" | "none", "satellite": hash | "none", "fixed_gain": {kp, kd}}`.
    pub fn flies(&self) -> serde_json::Value {
        let slot = |p: &Option<crate::closed_loop::policies::StartPolicy>| {
            p.as_ref()
                .map_or("none".to_string(), |p| format!("{:08x}", p.hash))
        };
        let mut v = serde_json::json!({
            "tether": slot(&self.plan.tether),
            "satellite": slot(&self.plan.satellite),
        });
        if let Some(g) = self.plan.fixed_gain {
            v["fixed_gain"] = serde_json::json!({"kp": g.kp, "kd": g.kd});
        }
        if let Some(r) = self.plan.reel_law {
            v["reel_law"] =
                serde_json::json!({"kp": r.kp, "kd": r.kd, "feed_forward": r.feed_forward});
        }
        if let Some(l) = self.plan.satellite_law {
            v[l.key()] = l.to_json();
        }
        if let Some(b) = self.plan.satellite_base {
            v[SatelliteBase::KEY] = b.to_json();
        }
        if let Some(on) = self.estimator {
            v["estimator"] = serde_json::json!(on);
        }
        v
    }
}

/// The keys an arm may have.
pub(super) const ARM_KEYS: &str =
    "pd_only, tether_policy, satellite_policy, policy_dir, fixed_gain, scheduled_gain, lqr, \
     disturbance_feed_forward, satellite_base, reel_law or estimator";

/// An arm's table as the spec writes it, each key checked for its type.
#[derive(Debug, Default)]
pub(super) struct RawArm {
    pub(super) pd_only: bool,
    pub(super) tether_policy: Option<String>,
    pub(super) satellite_policy: Option<String>,
    pub(super) policy_dir: Option<String>,
    pub(super) fixed_gain: Option<FixedGain>,
    pub(super) reel_law: Option<ReelLaw>,
    pub(super) satellite_law: Option<SatelliteLaw>,
    pub(super) satellite_base: Option<SatelliteBase>,
    pub(super) estimator: Option<bool>,
}

pub(super) fn parse_arm(name: &str, v: &Value) -> Result<RawArm, CampaignError> {
    let key = |k: &str| format!("arms.{name}.{k}");
    let Value::Table(t) = v else {
        return Err(invalid(
            &format!("arms.{name}"),
            format!(
                "= {v} is not an arm: write a table, e.g. {name} = {{ pd_only = true }} or \
                 {name} = {{ tether_policy = \"default\", satellite_policy = \"none\" }}"
            ),
        ));
    };
    let mut arm = RawArm::default();
    let text = |k: &str, x: &Value, what: &str| -> Result<String, CampaignError> {
        match x {
            Value::String(s) if !s.is_empty() => Ok(s.clone()),
            other => Err(invalid(
                &key(k),
                format!("= {other} is not allowed: must be {what}"),
            )),
        }
    };
    for (k, x) in t {
        match k.as_str() {
            "pd_only" => {
                arm.pd_only = x.as_bool().ok_or_else(|| {
                    invalid(
                        &key(k),
                        format!("= {x} is not allowed: must be true or false"),
                    )
                })?
            }
            "tether_policy" | "satellite_policy" => {
                let level = if k == "tether_policy" {
                    "reels"
                } else {
                    "thrusters"
                };
                let s = text(
                    k,
                    x,
                    &format!(
                        "\"default\" (the shipped policy), \"none\" (PD alone on the {level}) \
                         or a policy file"
                    ),
                )?;
                if k == "tether_policy" {
                    arm.tether_policy = Some(s);
                } else {
                    arm.satellite_policy = Some(s);
                }
            }
            "policy_dir" => {
                arm.policy_dir = Some(text(
                    k,
                    x,
                    "a folder of tether.policy and satellite.policy",
                )?)
            }
            "fixed_gain" => arm.fixed_gain = Some(parse_fixed_gain(&key(k), x)?),
            "reel_law" => arm.reel_law = Some(parse_reel_law(&key(k), x)?),
            "scheduled_gain" | "lqr" | "disturbance_feed_forward" => {
                let law = SatelliteLaw::parse(k, &format!("arms.{name}."), x).map_err(|e| {
                    invalid(
                        &e.key,
                        format!("= {} is not allowed: {}", e.value, e.allowed),
                    )
                })?;
                if let Some(other) = arm.satellite_law {
                    return Err(invalid(
                        &key(k),
                        format!(
                            "is not allowed with {}: one law flies on the thrusters in place of \
                             a satellite policy; keep one of them",
                            other.key()
                        ),
                    ));
                }
                arm.satellite_law = Some(law);
            }
            "satellite_base" => {
                arm.satellite_base = Some(
                    SatelliteBase::parse(&format!("arms.{name}."), x).map_err(|e| {
                        invalid(
                            &e.key,
                            format!("= {} is not allowed: {}", e.value, e.allowed),
                        )
                    })?,
                )
            }
            "estimator" => {
                arm.estimator = Some(x.as_bool().ok_or_else(|| {
                    invalid(
                        &key(k),
                        format!(
                            "= {x} is not allowed: must be true (fly the navigation filter, with \
                             the base scenario's [estimator] settings) or false (fly the \
                             measurement)"
                        ),
                    )
                })?)
            }
            _ => {
                return Err(invalid(
                    &key(k),
                    format!("is not a key of an arm: use {ARM_KEYS}"),
                ))
            }
        }
    }
    Ok(arm)
}

/// `{ kp = .., kd = .. }` at `key`.
fn parse_fixed_gain(key: &str, v: &Value) -> Result<FixedGain, CampaignError> {
    let example = "e.g. { kp = 10.0, kd = 4.0 } (kp [s^-2], kd [s^-1])";
    let Value::Table(t) = v else {
        return Err(invalid(
            key,
            format!("= {v} is not allowed: must be a table, {example}"),
        ));
    };
    let (mut kp, mut kd) = (None, None);
    for (k, x) in t {
        let slot = match k.as_str() {
            "kp" => &mut kp,
            "kd" => &mut kd,
            _ => {
                return Err(invalid(
                    &format!("{key}.{k}"),
                    "is not a key of a fixed gain: use kp [s^-2] and kd [s^-1]",
                ))
            }
        };
        let n = match x {
            Value::Float(f) => *f,
            Value::Integer(i) => *i as f64,
            other => {
                return Err(invalid(
                    &format!("{key}.{k}"),
                    format!("= {other} is not allowed: must be a number"),
                ))
            }
        };
        *slot = Some(n);
    }
    let (Some(kp), Some(kd)) = (kp, kd) else {
        return Err(invalid(
            key,
            format!("= {v} needs both kp and kd, {example}"),
        ));
    };
    FixedGain::checked(kp, kd).map_err(|e| {
        invalid(
            &format!("{key}.{}", e.name),
            format!("= {} is not allowed: {}", e.value, e.allowed()),
        )
    })
}

/// `{ kp = .., kd = .., feed_forward = .. }` at `key`, each key checked.
fn parse_reel_law(key: &str, v: &Value) -> Result<ReelLaw, CampaignError> {
    let example = "e.g. { kp = 20.0, kd = 1.0, feed_forward = true } (kp [V/m], kd [V s/m] on top \
                   of PD's kp1, kd1; feed_forward: the ramp's voltage (ke / Dr) a of the nominal \
                   model)";
    let Value::Table(t) = v else {
        return Err(invalid(
            key,
            format!("= {v} is not allowed: must be a table, {example}"),
        ));
    };
    let (mut kp, mut kd, mut ff) = (None, None, None);
    for (k, x) in t {
        let at = format!("{key}.{k}");
        match k.as_str() {
            "kp" | "kd" => {
                let n = match x {
                    Value::Float(f) => *f,
                    Value::Integer(i) => *i as f64,
                    other => {
                        return Err(invalid(
                            &at,
                            format!("= {other} is not allowed: must be a number"),
                        ))
                    }
                };
                *(if k == "kp" { &mut kp } else { &mut kd }) = Some(n);
            }
            "feed_forward" => {
                ff = Some(x.as_bool().ok_or_else(|| {
                    invalid(
                        &at,
                        format!(
                            "= {x} is not allowed: must be true (add the ramp's voltage) or false"
                        ),
                    )
                })?)
            }
            _ => {
                return Err(invalid(
                    &at,
                    "is not a key of a reel law: use kp [V/m], kd [V s/m] and feed_forward",
                ))
            }
        }
    }
    let (Some(kp), Some(kd), Some(ff)) = (kp, kd, ff) else {
        return Err(invalid(
            key,
            format!("= {v} needs kp, kd and feed_forward, {example}"),
        ));
    };
    ReelLaw::checked(kp, kd, ff).map_err(|e| {
        invalid(
            &format!("{key}.{}", e.name),
            format!("= {} is not allowed: {}", e.value, e.allowed()),
        )
    })
}
