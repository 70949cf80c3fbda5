//! A satellite policy's base ([`SatelliteBase`]): the scheduled gain the policy was trained on
//! top of, flown under its term, and the refusal when another policy flies ([`BaseMismatch`]).
use controller::core::law::ExtraLaw;

use super::{LawRefused, SatelliteLaw, ScheduledGain};

/// A satellite policy's base: the scheduled gain it was trained on top of (the trainer's
/// `[env] satellite_base`), flown under that policy's term (`Controller::set_satellite_base`),
/// and the hash of the one satellite policy it goes with. `satellite_base = { scheduled_gain
/// = { .. }, policy = "8d64ea4e" }` in a scenario's `[policies]` and a campaign arm alike: a
/// run whose satellite policy has another hash (or none) is refused before it starts, so a
/// residual never flies on a base it was not trained on. In-process runs only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SatelliteBase {
    pub schedule: ScheduledGain,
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

    /// The control core's law of the base.
    pub fn law(&self) -> ExtraLaw {
        self.schedule.law()
    }

    /// `scheduled gain .. under satellite policy 8d64ea4e`.
    pub fn label(&self) -> String {
        format!(
            "scheduled gain {} under satellite policy {:08x}",
            self.schedule.label(),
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
        serde_json::json!({
            "scheduled_gain": SatelliteLaw::Scheduled(self.schedule).to_json(),
            "policy": format!("{:08x}", self.policy),
        })
    }

    /// The value as a scenario's `[policies]` writes it (a replay's scenario file).
    pub fn to_toml(&self) -> toml::Value {
        let mut t = toml::Table::new();
        t.insert(
            "scheduled_gain".into(),
            SatelliteLaw::Scheduled(self.schedule).to_toml(),
        );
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
                       and the policy's hash)";
        let refuse = |key: String, value: &dyn std::fmt::Display, allowed: String| LawRefused {
            key,
            value: value.to_string(),
            allowed,
        };
        let toml::Value::Table(t) = v else {
            return Err(refuse(at, v, format!("must be a table, {example}")));
        };
        if let Some((k, x)) = t
            .iter()
            .find(|(k, _)| *k != "scheduled_gain" && *k != "policy")
        {
            return Err(refuse(
                format!("{at}.{k}"),
                x,
                format!("{k} is not a key of satellite_base: use scheduled_gain and policy"),
            ));
        }
        let (Some(g), Some(h)) = (t.get("scheduled_gain"), t.get("policy")) else {
            return Err(refuse(
                at,
                v,
                format!("needs scheduled_gain and policy, {example}"),
            ));
        };
        let SatelliteLaw::Scheduled(schedule) =
            SatelliteLaw::parse("scheduled_gain", &format!("{at}."), g)?
        else {
            unreachable!("scheduled_gain parses to a schedule")
        };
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
        Ok(SatelliteBase { schedule, policy })
    }
}
