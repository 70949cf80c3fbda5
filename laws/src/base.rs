//! A satellite policy's base ([`SatelliteBase`]): the scheduled gain (or the scheduled gain with
//! the disturbance feed-forward) the policy was trained on top of, flown under its term, and the
//! refusal when another policy flies ([`BaseMismatch`]).
use controller::core::law::ExtraLaw;

use super::{LawRefused, SatelliteLaw};

/// A satellite policy's base: the law it was trained on top of (the trainer's `[env]
/// satellite_base`), the scheduled gain or the scheduled gain with the disturbance
/// feed-forward, flown under that policy's term (`Controller::set_satellite_base`, and
/// `Controller::set_disturbance_feed_forward` for the feed-forward), and the hash of the one
/// satellite policy it goes with. `satellite_base = { scheduled_gain = { .. }, policy =
/// "8d64ea4e" }` or `satellite_base = { disturbance_feed_forward = { scheduled_gain = { .. },
/// gain = 1.0 }, policy = ".." }` in a scenario's `[policies]` and a campaign arm alike: a run
/// whose satellite policy has another hash (or none) is refused before it starts, so a
/// residual never flies on a base it was not trained on. In-process runs only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SatelliteBase {
    /// [`SatelliteLaw::Scheduled`] or [`SatelliteLaw::FeedForward`] (never the LQR).
    pub law: SatelliteLaw,
    /// The satellite policy's hash (CRC-32, as `controller policy inspect` prints it).
    pub policy: u32,
}

/// A satellite base refused because another satellite policy (or none) flies.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BaseMismatch {
    /// The hash of the satellite policy the base goes with.
    pub base: u32,
    /// The hash of the one that flies; `None`: no satellite policy flies.
    pub flown: Option<u32>,
}

impl std::fmt::Display for BaseMismatch {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let base = self.base;
        match self.flown {
            Some(h) => write!(
                f,
                "satellite_base goes with satellite policy {base:08x}, but satellite policy \
                 {h:08x} flies: a residual flies only on the base it was trained on; fly policy \
                 {base:08x} or drop satellite_base"
            ),
            None => write!(
                f,
                "satellite_base goes with satellite policy {base:08x}, but no satellite policy \
                 flies: name that policy's file as the satellite policy, or drop satellite_base"
            ),
        }
    }
}

impl std::error::Error for BaseMismatch {}

impl SatelliteBase {
    /// The key that sets it.
    pub const KEY: &'static str = "satellite_base";

    /// The control core's law of the base (its schedule).
    pub fn law(&self) -> ExtraLaw {
        match self.law {
            SatelliteLaw::Scheduled(g) | SatelliteLaw::FeedForward(g, _) => g.law(),
            SatelliteLaw::Lqr(_) => unreachable!("a base is a schedule (SatelliteBase::parse)"),
        }
    }

    /// `scheduled gain .. under satellite policy 8d64ea4e`.
    pub fn label(&self) -> String {
        format!(
            "{} under satellite policy {:08x}",
            self.law.label(),
            self.policy
        )
    }

    /// Whether it may fly under the satellite policy of hash `flown` (`None`: no satellite
    /// policy); the refusal says what flies, what the base goes with and what to do.
    pub fn check(&self, flown: Option<u32>) -> Result<(), BaseMismatch> {
        match flown {
            Some(h) if h == self.policy => Ok(()),
            flown => Err(BaseMismatch {
                base: self.policy,
                flown,
            }),
        }
    }

    /// The value for `campaign.json` and `summary.json`.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::json!({"policy": format!("{:08x}", self.policy)});
        v[self.law.key()] = self.law.to_json();
        v
    }

    /// The value as a scenario's `[policies]` writes it (a replay's scenario file).
    pub fn to_toml(&self) -> toml::Value {
        let mut t = toml::Table::new();
        t.insert(self.law.key().into(), self.law.to_toml());
        t.insert(
            "policy".into(),
            toml::Value::String(format!("{:08x}", self.policy)),
        );
        toml::Value::Table(t)
    }

    /// Reads `v`, the value of `satellite_base` (`prefix` is the dotted path before it, for
    /// messages), checked key by key.
    pub fn parse(prefix: &str, v: &toml::Value) -> Result<SatelliteBase, LawRefused> {
        let at = format!("{prefix}{}", Self::KEY);
        let example = "e.g. { scheduled_gain = { soft = { kp = 5.0, kd = 20.0 }, stiff = { kp = \
                       160.0, kd = 15.0 }, from = 0.0, to = 4.0 }, policy = \"8d64ea4e\" } (the \
                       schedule the policy was trained on, the trainer's [env] satellite_base, \
                       and the policy's hash), or disturbance_feed_forward = { scheduled_gain = \
                       { .. }, gain = 1.0 } in place of scheduled_gain";
        let refuse = |key: String, value: &dyn std::fmt::Display, allowed: String| LawRefused {
            key,
            value: value.to_string(),
            allowed,
        };
        let toml::Value::Table(t) = v else {
            return Err(refuse(at, v, format!("must be a table, {example}")));
        };
        let laws = ["scheduled_gain", "disturbance_feed_forward"];
        if let Some((k, x)) = t
            .iter()
            .find(|(k, _)| !laws.contains(&k.as_str()) && *k != "policy")
        {
            return Err(refuse(
                format!("{at}.{k}"),
                x,
                format!(
                    "{k} is not a key of satellite_base: use scheduled_gain (or \
                     disturbance_feed_forward) and policy"
                ),
            ));
        }
        let given: Vec<&str> = laws.into_iter().filter(|k| t.contains_key(*k)).collect();
        let (&[key], Some(h)) = (given.as_slice(), t.get("policy")) else {
            return Err(refuse(
                at,
                v,
                format!("needs one of scheduled_gain and disturbance_feed_forward, and policy, {example}"),
            ));
        };
        let law = SatelliteLaw::parse(key, &format!("{at}."), &t[key])?;
        let policy = h
            .as_str()
            .filter(|s| s.len() == 8)
            .and_then(|s| u32::from_str_radix(s, 16).ok())
            .ok_or_else(|| {
                refuse(
                    format!("{at}.policy"),
                    h,
                    "must be the satellite policy's hash, 8 hex digits as `controller policy \
                     inspect` prints it, e.g. \"8d64ea4e\""
                        .into(),
                )
            })?;
        Ok(SatelliteBase { law, policy })
    }
}
