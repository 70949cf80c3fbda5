//! The records a campaign writes into its folder, as serde structs: `campaign.json`
//! ([`CampaignMeta`]) and each line of `samples.jsonl` ([`SampleLine`]); `summary.json` is
//! [`super::summary::Summary`]. Fields are declared in the order of their names, so the files
//! read as they did when they were built from `serde_json::Value` (whose maps sort their keys).
use std::collections::BTreeMap;
use std::fmt;

use serde::{Deserialize, Serialize};
use serde_json::{Map, Value};

/// The version of the records of a campaign folder: `campaign.json`, each line of
/// `samples.jsonl` and `summary.json` carry it as `version` (a file without one reads as 0,
/// written before they carried it).
pub const VERSION: u32 = 1;

/// A record of another version than [`VERSION`].
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VersionError {
    /// What was read (`campaign.json`, a line of `samples.jsonl`).
    pub what: &'static str,
    pub found: u32,
}

impl fmt::Display for VersionError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let when = if self.found == 0 {
            " (no version: written before the campaign files carried one)".to_string()
        } else {
            String::new()
        };
        write!(
            f,
            "is a {} of version {}{when}; this plant-sim reads version {VERSION}: fly the campaign \
             (or that shard) again with it",
            self.what, self.found
        )
    }
}

impl std::error::Error for VersionError {}

/// `Ok` when `found` is [`VERSION`].
fn check_version(what: &'static str, found: u32) -> Result<(), VersionError> {
    if found == VERSION {
        Ok(())
    } else {
        Err(VersionError { what, found })
    }
}

/// What identifies a campaign in every folder it writes (`campaign.json`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CampaignMeta {
    /// Per arm, what it flies (`Arm::flies`: the policies' hashes, the laws and their gains).
    pub arm_flies: BTreeMap<String, Value>,
    /// The arm names in the spec's order (the first is the reference of the comparison).
    pub arms: Vec<String>,
    /// The dispersed keys, in the spec's order.
    pub dispersion: Vec<String>,
    pub samples: u64,
    pub seed: u64,
    pub shard: ShardRecord,
    /// The spec file as the user named it.
    pub spec: String,
    /// The spec's hash (`Spec::hash`) in 16 hex digits: shards of one campaign agree.
    pub spec_hash: String,
    /// [`VERSION`].
    #[serde(default)]
    pub version: u32,
}

impl CampaignMeta {
    /// `Ok` when this `campaign.json` is of [`VERSION`].
    pub fn check_version(&self) -> Result<(), VersionError> {
        check_version(msgs::folder::campaign::META, self.version)
    }
}

/// The shard a folder holds: shard `index` of `count`, the samples `first..end`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardRecord {
    pub count: u64,
    pub end: u64,
    pub first: u64,
    pub index: u64,
}

impl ShardRecord {
    /// The whole campaign of `samples` samples (what a merge writes).
    pub fn whole(samples: u64) -> ShardRecord {
        ShardRecord {
            count: 1,
            end: samples,
            first: 0,
            index: 0,
        }
    }
}

/// One line of `samples.jsonl` (before its checksum, [`super::line::seal`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleLine {
    /// Per arm, the figures of its report (`fly::Outcome::to_json`), by name.
    pub arms: BTreeMap<String, Map<String, Value>>,
    /// On a sample with a fault: the fault against what physics allows inside the limits.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault_bound: Option<FaultBoundLine>,
    pub index: u64,
    /// The drawn values by dotted key (an array key holds one value per element).
    pub params: Map<String, Value>,
    /// The seed of this sample's sensor noise (`sensors.seed`).
    pub sensor_seed: u64,
    /// [`VERSION`].
    #[serde(default)]
    pub version: u32,
}

impl SampleLine {
    /// `Ok` when this line is of [`VERSION`].
    pub fn check_version(&self) -> Result<(), VersionError> {
        check_version("line of samples.jsonl", self.version)
    }
}

/// A sample's fault bound ([`crate::fault_bound::FaultBound`]) as its line holds it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultBoundLine {
    /// None where it is not finite (no limit: `null` in the line).
    pub have: Option<f64>,
    /// `need <= have`: the fault leaves the formation inside the termination limits.
    pub inside: bool,
    /// None where it is not finite (`null` in the line).
    pub need: Option<f64>,
    pub unit: String,
    pub what: String,
}

impl From<crate::fault_bound::FaultBound> for FaultBoundLine {
    fn from(b: crate::fault_bound::FaultBound) -> FaultBoundLine {
        FaultBoundLine {
            have: super::stats::num(b.have),
            inside: b.inside(),
            need: super::stats::num(b.need),
            unit: b.unit.into(),
            what: b.what.into(),
        }
    }
}

/// What the summary and the report read of a line of `samples.jsonl`: the typed
/// [`SampleLine`], or the line as JSON (as the report's plots take it).
pub trait LineRead {
    /// The figures of `arm`, when the line has that arm.
    fn arm(&self, arm: &str) -> Option<&Map<String, Value>>;
    /// The drawn value of the dotted key `key`, when the line has it.
    fn param(&self, key: &str) -> Option<&Value>;
}

impl LineRead for SampleLine {
    fn arm(&self, arm: &str) -> Option<&Map<String, Value>> {
        self.arms.get(arm)
    }
    fn param(&self, key: &str) -> Option<&Value> {
        self.params.get(key)
    }
}

impl LineRead for Value {
    fn arm(&self, arm: &str) -> Option<&Map<String, Value>> {
        self["arms"].get(arm)?.as_object()
    }
    fn param(&self, key: &str) -> Option<&Value> {
        self["params"].get(key)
    }
}

/// One figure of an arm's entry by its dotted name (`position_error.ss_max_abs` is the field
/// `ss_max_abs` of `position_error`); NaN where absent or not a number.
pub fn figure_of(entry: Option<&Map<String, Value>>, figure: &str) -> f64 {
    let Some(e) = entry else { return f64::NAN };
    match figure.split_once('.') {
        Some((a, b)) => e.get(a).and_then(|v| v.get(b)),
        None => e.get(figure),
    }
    .and_then(Value::as_f64)
    .unwrap_or(f64::NAN)
}

/// What the summary and the report read of `campaign.json`: the typed [`CampaignMeta`], or the
/// file as JSON (as the report takes it).
pub trait MetaRead {
    /// The arm names in the spec's order.
    fn arm_names(&self) -> Vec<String>;
    /// The dispersed keys, in the spec's order.
    fn dispersion_keys(&self) -> Vec<String>;
}

impl MetaRead for CampaignMeta {
    fn arm_names(&self) -> Vec<String> {
        self.arms.clone()
    }
    fn dispersion_keys(&self) -> Vec<String> {
        self.dispersion.clone()
    }
}

impl MetaRead for Value {
    fn arm_names(&self) -> Vec<String> {
        strings(&self["arms"])
    }
    fn dispersion_keys(&self) -> Vec<String> {
        strings(&self["dispersion"])
    }
}

/// The strings of a JSON array (none when it is not one).
fn strings(v: &Value) -> Vec<String> {
    v.as_array()
        .map(|a| {
            a.iter()
                .filter_map(|x| x.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}
