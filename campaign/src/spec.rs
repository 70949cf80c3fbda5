//! The campaign spec (TOML): a base scenario, how many samples, a seed, the dispersed keys and
//! the arms every sample flies. Everything is checked before anything runs, and every refusal
//! names the key.
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;
use toml::{Spanned, Table, Value};

use plant_sim::closed_loop::scenario::Scenario;

pub use super::arm::Arm;
use super::{invalid, CampaignError};

mod dist;
mod faults;

pub use dist::Dist;
use dist::{dist_of, RawDist};
pub use faults::FaultSpec;
use faults::RawFaultSpec;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpec {
    scenario: String,
    samples: i64,
    seed: i64,
    #[serde(default)]
    dispersion: BTreeMap<Spanned<String>, RawDist>,
    faults: Option<RawFaultSpec>,
    arms: BTreeMap<Spanned<String>, Value>,
}

/// Scenario keys that hold arrays, and their length; a distribution on one is drawn for each
/// element on its own.
const ARRAY_KEYS: [(&str, usize); 6] = [
    ("initial.position_offset", 6),
    ("initial.velocity_offset", 6),
    ("initial.position", 6),
    ("initial.velocity", 6),
    ("initial.tether_length", 3),
    ("initial.reel_speed", 3),
];

fn array_len(key: &str) -> Option<usize> {
    ARRAY_KEYS.iter().find(|(k, _)| *k == key).map(|(_, n)| *n)
}

/// A checked campaign spec.
#[derive(Debug, Clone)]
pub struct Spec {
    /// The spec file as the user named it (the replay commands repeat it).
    pub path: PathBuf,
    /// FNV-1a 64 of the spec text and the base scenario text: shards of one campaign agree.
    pub hash: u64,
    /// The base scenario file and its text as a TOML table.
    pub base_path: PathBuf,
    base: Table,
    /// The base scenario's `[plant]` values by name: the nominal plant of the navigation
    /// filter's model in every sample.
    nominal: Vec<(&'static str, f64)>,
    pub samples: u64,
    pub seed: u64,
    /// The dispersed keys, in the spec's order.
    pub dispersion: Vec<(String, Dist)>,
    /// How the samples' faults are drawn (`[faults]`), when the spec has them.
    pub faults: Option<FaultSpec>,
    /// The arms, in the spec's order; the first is the one the others are compared against.
    pub arms: Vec<Arm>,
}

/// One drawn sample: its index, the drawn values by key, its scenario.
#[derive(Debug, Clone)]
pub struct Sample {
    pub index: u64,
    /// Drawn values by dotted key (an array key holds one value per element).
    pub params: Vec<(String, Value)>,
    /// The seed of this sample's sensor noise (`sensors.seed`).
    pub sensor_seed: u64,
    /// The sample's scenario as TOML text (what `campaign replay` writes).
    pub toml: String,
    pub scenario: Scenario,
    /// The same sample with the navigation filter switched the other way (`[estimator]
    /// enabled` flipped), drawn when an arm of the spec asks for it.
    pub flipped: Option<Scenario>,
}

impl Sample {
    /// The scenario `arm` flies on this sample: the sample's, with the arm's filter switch.
    pub fn scenario_for(&self, arm: &Arm) -> &Scenario {
        match (arm.estimator, &self.flipped) {
            (Some(on), Some(f)) if on != self.scenario.estimator.is_some() => f,
            _ => &self.scenario,
        }
    }
}

/// `toml` (a scenario's text) with `[estimator] enabled = on`.
pub fn with_estimator(toml: &str, on: bool) -> Result<String, String> {
    let mut table: toml::Table = toml::from_str(toml).map_err(|e| e.to_string())?;
    let entry = table
        .entry("estimator")
        .or_insert_with(|| Value::Table(toml::Table::new()));
    let Value::Table(t) = entry else {
        return Err("[estimator] is not a table".into());
    };
    t.insert("enabled".into(), Value::Boolean(on));
    toml::to_string(&table).map_err(|e| e.to_string())
}

pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The 64-bit seed of the stream for `key` of sample `index` (SplitMix64 finaliser over the
/// campaign seed, the index and the key's hash): independent of the shard split, the job
/// count and the other keys.
pub(super) fn stream_seed(seed: u64, index: u64, key: &str) -> u64 {
    let mut z =
        seed ^ index.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ fnv1a(key.as_bytes()).rotate_left(17);
    for _ in 0..2 {
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
    }
    z
}

/// Sets the dotted `key` of `table` to `value`, creating tables on the way.
pub(super) fn set(table: &mut Table, key: &str, value: Value) -> Result<(), String> {
    let mut t = table;
    let parts: Vec<&str> = key.split('.').collect();
    for p in &parts[..parts.len() - 1] {
        let entry = t
            .entry(p.to_string())
            .or_insert_with(|| Value::Table(Table::new()));
        t = match entry {
            Value::Table(t) => t,
            other => return Err(format!("`{p}` is a {}, not a table", other.type_str())),
        };
    }
    t.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

fn by_span<T>(m: BTreeMap<Spanned<String>, T>) -> Vec<(String, T)> {
    let mut v: Vec<(usize, String, T)> = m
        .into_iter()
        .map(|(k, t)| (k.span().start, k.into_inner(), t))
        .collect();
    v.sort_by_key(|(s, _, _)| *s);
    v.into_iter().map(|(_, k, t)| (k, t)).collect()
}

/// The spec without its arms: what a training run draws its episodes from (`trainer
/// --dispersion`), which flies its own agent instead of the arms.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawDispersionSpec {
    scenario: String,
    samples: i64,
    seed: i64,
    #[serde(default)]
    dispersion: BTreeMap<Spanned<String>, RawDist>,
    faults: Option<RawFaultSpec>,
    /// Read by `campaign run`, not here.
    #[serde(default, rename = "arms")]
    _arms: Option<Value>,
}

/// What both loaders check: the base scenario, the sample count, the seed, the dispersion.
struct Checked {
    base_path: PathBuf,
    base_text: String,
    base: Table,
    base_scenario: Scenario,
    samples: u64,
    seed: u64,
    dispersion: Vec<(String, Dist)>,
    faults: Option<FaultSpec>,
}

fn read_spec(path: &Path) -> Result<String, CampaignError> {
    msgs::file::read_bounded_text(path, msgs::file::MAX_TEXT_LEN).map_err(|e| CampaignError::Io {
        what: format!("cannot read the campaign spec {}", path.display()),
        error: e.to_string(),
    })
}

fn parse_error(path: &Path) -> impl FnOnce(toml::de::Error) -> CampaignError + '_ {
    move |e| CampaignError::Parse {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// A distribution as the spec writes it, checked; `k` names it in messages.
/// Reads the base scenario and checks the sample count, the seed and each distribution
/// against its key's valid range.
fn check(
    path: &Path,
    scenario: &str,
    samples: i64,
    seed: i64,
    raw_dispersion: BTreeMap<Spanned<String>, RawDist>,
    raw_faults: Option<RawFaultSpec>,
) -> Result<Checked, CampaignError> {
    let dir = path.parent().unwrap_or(Path::new(""));
    let base_path = dir.join(scenario);
    let base_text =
        msgs::file::read_bounded_text(&base_path, msgs::file::MAX_TEXT_LEN).map_err(|e| {
            invalid(
                "scenario",
                format!(
                    "= \"{}\": cannot read {} ({e}); the path is taken from the spec's folder",
                    scenario,
                    base_path.display()
                ),
            )
        })?;
    let base: Table = toml::from_str(&base_text)
        .map_err(|e| invalid("scenario", format!("{}: {e}", base_path.display())))?;
    let base_scenario =
        Scenario::from_toml_str_at(&base_text, &base_path).map_err(|e| invalid("scenario", e))?;
    if !(1..=1_000_000_000).contains(&samples) {
        return Err(invalid(
            "samples",
            format!("= {samples} is not allowed: must be from 1 to 1e9"),
        ));
    }
    if seed < 0 {
        return Err(invalid(
            "seed",
            format!("= {seed} is not allowed: must be a whole number >= 0"),
        ));
    }
    let mut dispersion = Vec::new();
    for (key, d) in by_span(raw_dispersion) {
        let k = format!("dispersion.\"{key}\"");
        let dist = dist_of(&k, d)?;
        if key.starts_with("policies.") || key == "name" || key.starts_with("faults.") {
            return Err(invalid(
                &k,
                "cannot be dispersed: the arms say what flies, the name is the sample's, and the \
                 spec's [faults] table draws the faults",
            ));
        }
        // Every probe value alone on the base must give a valid scenario.
        for probe in dist.probes() {
            let value = match array_len(&key) {
                Some(n) => Value::Array(vec![probe.clone(); n]),
                None => probe.clone(),
            };
            let mut t = base.clone();
            set(&mut t, &key, value).map_err(|e| invalid(&k, e))?;
            let text = toml::to_string(&t).map_err(|e| invalid(&k, e))?;
            Scenario::from_toml_str_at(&text, &base_path).map_err(|e| {
                invalid(
                    &k,
                    format!(
                        "= {}: at {probe} the scenario is refused: {e}",
                        dist.shown()
                    ),
                )
            })?;
        }
        dispersion.push((key, dist));
    }
    let faults = raw_faults
        .map(|f| FaultSpec::check(f, &base, &base_path))
        .transpose()?;
    Ok(Checked {
        base_path,
        base_text,
        base,
        base_scenario,
        samples: samples as u64,
        seed: seed as u64,
        dispersion,
        faults,
    })
}

impl Spec {
    /// Reads and checks a spec: the base scenario, each distribution against its key's valid
    /// range, each arm's policies.
    pub fn load(path: &Path) -> Result<Spec, CampaignError> {
        let text = read_spec(path)?;
        let raw: RawSpec = toml::from_str(&text).map_err(parse_error(path))?;
        let dir = path.parent().unwrap_or(Path::new(""));
        let Checked {
            base_path,
            base_text,
            base,
            base_scenario,
            samples,
            seed,
            dispersion,
            faults,
        } = check(
            path,
            &raw.scenario,
            raw.samples,
            raw.seed,
            raw.dispersion,
            raw.faults,
        )?;
        let mut arms = Vec::new();
        for (name, v) in by_span(raw.arms) {
            let arm = Arm::from_table(name, &v, &base_scenario, dir)?;
            super::fly::load_policies(&arm)
                .map_err(|e| invalid(&format!("arms.{}", arm.name), e))?;
            arms.push(arm);
        }
        if arms.is_empty() {
            return Err(invalid(
                "arms",
                "needs at least one arm, e.g. pd = { pd_only = true }",
            ));
        }
        let mut h = text.into_bytes();
        h.extend_from_slice(base_text.as_bytes());
        Ok(Spec {
            path: path.to_path_buf(),
            hash: fnv1a(&h),
            base_path,
            base,
            nominal: base_scenario.params.named().to_vec(),
            samples,
            seed,
            dispersion,
            faults,
            arms,
        })
    }

    /// Reads and checks a spec's base scenario, sample count, seed and dispersion as
    /// [`Spec::load`] does, without its arms (which need not be there): the spec a training
    /// run draws its episodes from. The arms table, if any, is left to `campaign run`.
    pub fn load_dispersion(path: &Path) -> Result<Spec, CampaignError> {
        let text = read_spec(path)?;
        let raw: RawDispersionSpec = toml::from_str(&text).map_err(parse_error(path))?;
        let c = check(
            path,
            &raw.scenario,
            raw.samples,
            raw.seed,
            raw.dispersion,
            raw.faults,
        )?;
        let mut h = text.into_bytes();
        h.extend_from_slice(c.base_text.as_bytes());
        Ok(Spec {
            path: path.to_path_buf(),
            hash: fnv1a(&h),
            base_path: c.base_path,
            base: c.base,
            nominal: c.base_scenario.params.named().to_vec(),
            samples: c.samples,
            seed: c.seed,
            dispersion: c.dispersion,
            faults: c.faults,
            arms: Vec::new(),
        })
    }

    /// Sample `index`'s scenario (its TOML text `toml`) with the navigation filter switched on
    /// or off (`[estimator] enabled = on`): what an arm with `estimator` flies, and a training
    /// run with `[dispersion] estimator`.
    pub fn with_filter(&self, index: u64, toml: &str, on: bool) -> Result<Scenario, CampaignError> {
        let text = with_estimator(toml, on).map_err(|e| invalid("estimator", e))?;
        Scenario::from_toml_str_at(&text, &self.base_path).map_err(|e| {
            invalid(
                "estimator",
                format!(
                    "sample {index} with the navigation filter {}: {e}",
                    if on { "on" } else { "off" }
                ),
            )
        })
    }

    /// Sample `index`: its draws depend on (seed, index, key) only.
    pub fn sample(&self, index: u64) -> Result<Sample, CampaignError> {
        let mut table = self.base.clone();
        let mut params = Vec::new();
        for (key, dist) in &self.dispersion {
            let mut rng = ChaCha8Rng::seed_from_u64(stream_seed(self.seed, index, key));
            let value = match array_len(key) {
                Some(n) => Value::Array((0..n).map(|_| dist.draw(&mut rng)).collect()),
                None => dist.draw(&mut rng),
            };
            set(&mut table, key, value.clone()).map_err(|e| invalid(key, e))?;
            params.push((key.clone(), value));
        }
        if let Some(f) = &self.faults {
            for (key, value) in f.draw(self.seed, index) {
                set(&mut table, &key, value.clone()).map_err(|e| invalid(&key, e))?;
                params.push((key, value));
            }
        }
        // The flight computer knows only the nominal plant: where the spec disperses a `[plant]`
        // key that the navigation filter's model takes, the sample's filter keeps the base's
        // value (unless the spec or the base sets `estimator.model.<key>` itself).
        for (name, value) in &self.nominal {
            let (plant_key, model_key) =
                (format!("plant.{name}"), format!("estimator.model.{name}"));
            let dispersed = |k: &str| self.dispersion.iter().any(|(d, _)| d == k);
            let in_base = self
                .base
                .get("estimator")
                .and_then(|e| e.get("model"))
                .and_then(|m| m.get(*name))
                .is_some();
            if plant_sim::closed_loop::scenario::estimator::MODEL_KEYS.contains(name)
                && dispersed(&plant_key)
                && !dispersed(&model_key)
                && !in_base
            {
                set(&mut table, &model_key, Value::Float(*value))
                    .map_err(|e| invalid(&model_key, e))?;
            }
        }
        let dispersed_seed = self.dispersion.iter().any(|(k, _)| k == "sensors.seed");
        let sensor_seed = if dispersed_seed {
            match params.iter().find(|(k, _)| k == "sensors.seed") {
                Some((_, Value::Integer(n))) => *n as u64,
                _ => 0,
            }
        } else {
            let s = stream_seed(self.seed, index, "sensors.seed") >> 1;
            set(&mut table, "sensors.seed", Value::Integer(s as i64))
                .map_err(|e| invalid("sensors.seed", e))?;
            s
        };
        let base_name = table
            .get("name")
            .and_then(Value::as_str)
            .map(str::to_string)
            .or_else(|| {
                self.base_path
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
            })
            .unwrap_or_default();
        table.insert(
            "name".into(),
            Value::String(format!("{base_name} sample {index}")),
        );
        let toml = toml::to_string(&table).map_err(|e| invalid("scenario", e))?;
        let scenario = Scenario::from_toml_str_at(&toml, &self.base_path).map_err(|e| {
            let key = params
                .iter()
                .map(|(k, _)| k.as_str())
                .find(|k| e.to_string().contains(*k))
                .unwrap_or("dispersion");
            invalid(key, format!("sample {index} draws a refused scenario: {e}"))
        })?;
        let base_on = scenario.estimator.is_some();
        let flipped = if self
            .arms
            .iter()
            .any(|a| a.estimator.is_some_and(|on| on != base_on))
        {
            Some(self.with_filter(index, &toml, !base_on)?)
        } else {
            None
        };
        Ok(Sample {
            index,
            params,
            sensor_seed,
            toml,
            scenario,
            flipped,
        })
    }
}
