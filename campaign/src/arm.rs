//! One arm of a campaign: what flies with the PD law on every sample (the policies, a fixed
//! gain, the navigation filter switch), and its table in the spec, checked key by key.
use std::path::{Path, PathBuf};

use toml::Value;

use plant_sim::closed_loop::control::{
    FixedGain, LawRefused, ReelLaw, SatelliteBase, SatelliteLaw, ScheduledGain,
};
use plant_sim::closed_loop::policies::{
    plan_policies_in_process, PolicyArgs, PolicyPlan, StartPolicy,
};
use plant_sim::closed_loop::scenario::{PolicySource, Scenario};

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
        let slot = |p: &Option<plant_sim::closed_loop::policies::StartPolicy>| {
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
struct RawArm {
    pd_only: bool,
    tether_policy: Option<String>,
    satellite_policy: Option<String>,
    policy_dir: Option<String>,
    fixed_gain: Option<FixedGain>,
    reel_law: Option<ReelLaw>,
    satellite_law: Option<SatelliteLaw>,
    satellite_base: Option<SatelliteBase>,
    estimator: Option<bool>,
}

/// An arm's table `arms.NAME = { .. }`, each key parsed on its own.
fn parse_arm(name: &str, v: &Value) -> Result<RawArm, CampaignError> {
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
    let prefix = format!("arms.{name}.");
    for (k, x) in t {
        let at = format!("{prefix}{k}");
        match k.as_str() {
            "pd_only" => arm.pd_only = boolean(&at, x, "true or false")?,
            "tether_policy" => arm.tether_policy = Some(policy_text(&at, x, "reels")?),
            "satellite_policy" => arm.satellite_policy = Some(policy_text(&at, x, "thrusters")?),
            "policy_dir" => {
                arm.policy_dir = Some(text(
                    &at,
                    x,
                    "a folder of tether.policy and satellite.policy",
                )?)
            }
            "fixed_gain" => arm.fixed_gain = Some(parse_fixed_gain(&at, x)?),
            "reel_law" => arm.reel_law = Some(parse_reel_law(&at, x)?),
            "scheduled_gain" | "lqr" | "disturbance_feed_forward" => {
                let law = SatelliteLaw::parse(k, &prefix, x).map_err(law_refused)?;
                if let Some(other) = arm.satellite_law {
                    return Err(invalid(
                        &at,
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
                arm.satellite_base = Some(SatelliteBase::parse(&prefix, x).map_err(law_refused)?)
            }
            "estimator" => {
                arm.estimator = Some(boolean(
                    &at,
                    x,
                    "true (fly the navigation filter, with the base scenario's [estimator] \
                     settings) or false (fly the measurement)",
                )?)
            }
            _ => {
                return Err(invalid(
                    &at,
                    format!("is not a key of an arm: use {ARM_KEYS}"),
                ))
            }
        }
    }
    Ok(arm)
}

/// A refusal of `SatelliteLaw::parse` or `SatelliteBase::parse`, as the spec's error.
fn law_refused(e: LawRefused) -> CampaignError {
    invalid(
        &e.key,
        format!("= {} is not allowed: {}", e.value, e.allowed),
    )
}

/// The boolean at `at`, which `must` be (`true or false`, with what each means).
fn boolean(at: &str, x: &Value, must: &str) -> Result<bool, CampaignError> {
    x.as_bool()
        .ok_or_else(|| invalid(at, format!("= {x} is not allowed: must be {must}")))
}

/// The text at `at`, not empty: `what` it must be.
fn text(at: &str, x: &Value, what: &str) -> Result<String, CampaignError> {
    match x {
        Value::String(s) if !s.is_empty() => Ok(s.clone()),
        other => Err(invalid(
            at,
            format!("= {other} is not allowed: must be {what}"),
        )),
    }
}

/// `tether_policy` or `satellite_policy` at `at`, the level flying on the `reels` or the
/// `thrusters`.
fn policy_text(at: &str, x: &Value, level: &str) -> Result<String, CampaignError> {
    text(
        at,
        x,
        &format!(
            "\"default\" (the shipped policy), \"none\" (PD alone on the {level}) or a policy file"
        ),
    )
}

/// The number (float or integer) at `at`.
fn number(at: &str, x: &Value) -> Result<f64, CampaignError> {
    match x {
        Value::Float(f) => Ok(*f),
        Value::Integer(i) => Ok(*i as f64),
        other => Err(invalid(
            at,
            format!("= {other} is not allowed: must be a number"),
        )),
    }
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
        *slot = Some(number(&format!("{key}.{k}"), x)?);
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
                *(if k == "kp" { &mut kp } else { &mut kd }) = Some(number(&at, x)?);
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

impl RawArm {
    /// Refuses the keys of arm `name` that cannot fly together.
    fn check_together(&self, name: &str) -> Result<(), CampaignError> {
        if self.pd_only
            && (self.tether_policy.is_some()
                || self.satellite_policy.is_some()
                || self.policy_dir.is_some()
                || self.fixed_gain.is_some()
                || self.satellite_law.is_some()
                || self.satellite_base.is_some()
                || self.reel_law.is_some())
        {
            return Err(invalid(
                &format!("arms.{name}"),
                "pd_only = true flies no policy, no fixed gain and no reel law: drop the \
                 other keys or pd_only",
            ));
        }
        if let (Some(_), Some(t)) = (&self.reel_law, &self.tether_policy) {
            if t != "none" {
                return Err(invalid(
                    &format!("arms.{name}.tether_policy"),
                    format!(
                        "= \"{t}\" is not allowed with reel_law: the reel law flies on the \
                         reels in place of a tether policy; drop tether_policy or set it to \
                         \"none\""
                    ),
                ));
            }
        }
        if let (Some(_), Some(law)) = (&self.fixed_gain, &self.satellite_law) {
            return Err(invalid(
                &format!("arms.{name}.{}", law.key()),
                "is not allowed with fixed_gain: one law flies on the thrusters in place of \
                 a satellite policy; keep one of them",
            ));
        }
        let law_key = self
            .fixed_gain
            .map(|_| "fixed_gain")
            .or(self.satellite_law.map(|l| l.key()));
        if let (Some(_), Some(law)) = (&self.satellite_base, law_key) {
            return Err(invalid(
                &format!("arms.{name}.satellite_base"),
                format!(
                    "is not allowed with {law}: {law} flies in place of a satellite policy, \
                     a base flies under one; keep one of them"
                ),
            ));
        }
        if self.satellite_base.is_some()
            && self.satellite_policy.as_deref().is_none_or(|s| s == "none")
        {
            return Err(invalid(
                &format!("arms.{name}.satellite_base"),
                "needs the satellite policy it flies under: add satellite_policy = \"FILE\" \
                 (the policy trained on that base, of the base's hash)",
            ));
        }
        if let (Some(law), Some(sat)) = (law_key, &self.satellite_policy) {
            if sat != "none" {
                return Err(invalid(
                    &format!("arms.{name}.satellite_policy"),
                    format!(
                        "= \"{sat}\" is not allowed with {law}: the {} flies on the \
                         thrusters in place of a satellite policy; drop satellite_policy or \
                         set it to \"none\"",
                        if law == "fixed_gain" {
                            "fixed gain"
                        } else {
                            law
                        }
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The base scenario with this arm's levels laid over its `[policies]`; `source` resolves
    /// the value of a policy key (`tether_policy`, `satellite_policy`).
    fn over(
        &self,
        base: &Scenario,
        source: impl Fn(&str, &str) -> Result<PolicySource, CampaignError>,
    ) -> Result<Scenario, CampaignError> {
        // The arm's levels over the base scenario's [policies]. Everything an arm may change
        // is laid over the base here, one key at a time; the arm's navigation filter switch
        // is laid over each sample ([`Sample::scenario_for`]).
        let mut scenario = base.clone();
        if let Some(t) = &self.tether_policy {
            scenario.policies.tether = source("tether_policy", t)?;
        }
        if let Some(sp) = &self.satellite_policy {
            scenario.policies.satellite = source("satellite_policy", sp)?;
            scenario.policies.fixed_gain = None;
            scenario.policies.satellite_law = None;
            scenario.policies.satellite_base = self.satellite_base;
        }
        if let Some(g) = self.fixed_gain {
            scenario.policies.satellite = PolicySource::None;
            scenario.policies.fixed_gain = Some(g);
            scenario.policies.satellite_law = None;
            scenario.policies.satellite_base = None;
        }
        if let Some(l) = self.satellite_law {
            scenario.policies.satellite = PolicySource::None;
            scenario.policies.fixed_gain = None;
            scenario.policies.satellite_law = Some(l);
            scenario.policies.satellite_base = None;
        }
        if let Some(t) = &self.tether_policy {
            if t != "none" {
                scenario.policies.reel_law = None;
            }
        }
        if let Some(r) = self.reel_law {
            scenario.policies.tether = PolicySource::None;
            scenario.policies.reel_law = Some(r);
        }
        Ok(scenario)
    }
}

impl Arm {
    /// Arm `name` of the spec in `dir` from its table `v`: parsed key by key, the keys that
    /// cannot fly together refused, laid over the base scenario's `[policies]`, its policies
    /// planned and read.
    pub(super) fn from_table(
        name: String,
        v: &Value,
        base: &Scenario,
        dir: &Path,
    ) -> Result<Arm, CampaignError> {
        let a = parse_arm(&name, v)?;
        a.check_together(&name)?;
        let file = |key: &str, v: &str| spec_file(dir, &name, key, v);
        let source = |key: &str, v: &str| -> Result<PolicySource, CampaignError> {
            Ok(match v {
                "default" => PolicySource::Default,
                "none" => PolicySource::None,
                f => PolicySource::File(file(key, f)?),
            })
        };
        let scenario = a.over(base, source)?;
        let args = PolicyArgs {
            pd_only: a.pd_only,
            policy_dir: a
                .policy_dir
                .as_deref()
                .map(|d| file("policy_dir", d))
                .transpose()?,
            ..PolicyArgs::default()
        };
        let plan = plan_policies_in_process(&args, &scenario)
            .map_err(|e| invalid(&format!("arms.{name}"), e))?;
        let read = |p: &Option<StartPolicy>| {
            p.as_ref()
                .map(|p| {
                    msgs::file::read_bounded(&p.file, msgs::policy::MAX_FILE_LEN as u64).map_err(
                        |e| {
                            invalid(
                                &format!("arms.{name}"),
                                format!("{}: {e}", p.file.display()),
                            )
                        },
                    )
                })
                .transpose()
        };
        // The law in place of a satellite policy, or the one under it (a base).
        let laws = [
            plan.satellite_law.map(|l| (l, l.key().to_string())),
            plan.satellite_base
                .map(|b| (b.law, format!("{}.{}", SatelliteBase::KEY, b.law.key()))),
        ];
        for (l, key) in laws.into_iter().flatten() {
            let on = a.estimator.unwrap_or(base.estimator.is_some());
            l.needs_filter(on).map_err(|e| {
                invalid(
                    &format!("arms.{name}.{key}"),
                    format!("is not allowed: {e}"),
                )
            })?;
        }
        Ok(Arm {
            tether: read(&plan.tether)?,
            satellite: read(&plan.satellite)?,
            name,
            plan,
            estimator: a.estimator,
        })
    }
}

/// The file or folder `v` of arm `name`'s key `key`, taken from the spec's folder `dir`;
/// refused when it is not there.
fn spec_file(dir: &Path, name: &str, key: &str, v: &str) -> Result<PathBuf, CampaignError> {
    let p = dir.join(v);
    if !p.exists() {
        return Err(invalid(
            &format!("arms.{name}.{key}"),
            format!(
                "= \"{v}\": no such file or folder ({}; paths are taken from the \
                 spec's folder)",
                p.display()
            ),
        ));
    }
    Ok(p)
}
