//! Writing trained policies in the flight format (`msgs::policy`, with provenance) and reading
//! them back; the trainer's JSON actor files stay readable for resuming pipelines.
use std::path::Path;

use msgs::policy::{self, Activation, Law, PolicyHeader, Provenance, Role};
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;
use crate::env::{FormationEnv, LevelKind, ObsMode};
use crate::frozen::FrozenPolicy;

pub use crate::error::ExportError;

fn write(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    msgs::file::write_atomic(path, bytes).map_err(|source| ExportError::Write {
        path: path.to_path_buf(),
        source,
    })
}

/// The trainer's own actor file (JSON): the full actor (mean and log-std heads) with what
/// produced it. `export` turns it into a flight `.policy` file.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ActorFile {
    pub level: LevelKind,
    pub sizes: Vec<usize>,
    pub obs_mode: ObsMode,
    pub obs_min: Vec<f32>,
    pub obs_max: Vec<f32>,
    pub act_min: Vec<f32>,
    pub act_max: Vec<f32>,
    pub seed: u64,
    pub steps: u64,
    /// FNV-1a of the run's config TOML (0: unknown).
    #[serde(default)]
    pub config_hash: u64,
    /// FNV-1a of the plant parameters and switches trained against (0: unknown).
    #[serde(default)]
    pub plant_hash: u64,
    pub layers: Vec<(Vec<f32>, Vec<f32>)>,
    /// How the outputs become the learned term (files without it: the paper's direct law).
    #[serde(default = "direct_law")]
    pub law: Law,
}

fn direct_law() -> Law {
    Law::Direct
}

/// 64-bit FNV-1a.
pub fn fnv1a(bytes: &[u8]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in bytes {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

/// The provenance hash of a run's config: FNV-1a of its TOML, with the frozen tether policy
/// named by its content (`crc32:H`, the CRC-32 of its flight bytes) instead of its path, so
/// the same run gives the same hash wherever its files live (a pipeline into another `--out`
/// writes byte-identical policy files). A dispersion spec is named by its content in the same
/// way (`fnv:H`, the hash of the spec and its base scenario, as `campaign.json` gives it). A
/// file that cannot be read keeps its path.
pub fn config_hash(cfg: &RunConfig) -> u64 {
    let mut c = cfg.clone();
    if let Some(d) = c.dispersion.as_mut() {
        if let Ok(spec) = campaign::Spec::load_dispersion(Path::new(&d.spec)) {
            d.spec = format!("fnv:{:016x}", spec.hash);
        }
    }
    if !c.tether_policy.is_empty() {
        if let Ok(bytes) = policy_bytes(Path::new(&c.tether_policy)) {
            c.tether_policy = format!("crc32:{:08x}", policy::crc32(&bytes));
        }
    }
    fnv1a(toml::to_string(&c).expect("config serialises").as_bytes())
}

/// Writes `policy` as the trainer's JSON actor file at `path`.
pub fn write_policy(
    path: &Path,
    policy: &FrozenPolicy,
    env: &FormationEnv,
    cfg: &RunConfig,
    steps: u64,
) -> Result<(), ExportError> {
    let f = ActorFile {
        level: env.kind(),
        sizes: policy.sizes.clone(),
        obs_mode: policy.obs_mode,
        obs_min: policy.obs_min.clone(),
        obs_max: policy.obs_max.clone(),
        act_min: policy.act_min.clone(),
        act_max: policy.act_max.clone(),
        seed: cfg.seed,
        steps,
        config_hash: config_hash(cfg),
        plant_hash: fnv1a(
            format!("{:?}{:?}", env.scenario.params, env.scenario.switches).as_bytes(),
        ),
        layers: policy.layers.clone(),
        law: policy.law,
    };
    let text = serde_json::to_string(&f).expect("actor serialises");
    write(path, text.as_bytes())
}

/// The flight `.policy` bytes of a frozen actor of `level` (no provenance): what the
/// training-time evaluation loads into the controller's own network.
pub fn flight_bytes(policy: &FrozenPolicy, level: LevelKind) -> Result<Vec<u8>, ExportError> {
    to_policy_bytes(&ActorFile {
        level,
        sizes: policy.sizes.clone(),
        obs_mode: policy.obs_mode,
        obs_min: policy.obs_min.clone(),
        obs_max: policy.obs_max.clone(),
        act_min: policy.act_min.clone(),
        act_max: policy.act_max.clone(),
        seed: 0,
        steps: 0,
        config_hash: 0,
        plant_hash: 0,
        layers: policy.layers.clone(),
        law: policy.law,
    })
}

/// Largest actor JSON or policy file read [bytes] (a 256-256 actor is about 2 MB of JSON).
const ACTOR_LIMIT: u64 = 256 << 20;

fn read_actor(path: &Path) -> Result<ActorFile, ExportError> {
    let text = msgs::file::read_bounded_text(path, ACTOR_LIMIT).map_err(ExportError::Read)?;
    serde_json::from_str(&text).map_err(|source| ExportError::NotActor {
        path: path.to_path_buf(),
        source,
    })
}

/// The flight file of an actor file: ReLU hidden layers, the mean head with tanh, its bounds
/// (identity bounds 0..1 for the raw-observation ablation) and provenance.
pub fn to_policy_bytes(a: &ActorFile) -> Result<Vec<u8>, ExportError> {
    let role = match a.level {
        LevelKind::Tether => Role::Tether,
        LevelKind::Satellite => Role::Satellite,
        LevelKind::Central => return Err(ExportError::Central),
    };
    let act_dim = a.act_min.len();
    let n = a.layers.len();
    let mut params = Vec::new();
    for (i, (w, b)) in a.layers.iter().enumerate() {
        if i + 1 < n {
            params.extend_from_slice(w);
            params.extend_from_slice(b);
        } else {
            // The mean head: the first act_dim rows of the last layer.
            let inp = w.len() / b.len();
            params.extend_from_slice(&w[..act_dim * inp]);
            params.extend_from_slice(&b[..act_dim]);
        }
    }
    // A subnormal weight changes no output and slows every flight step: write it as 0 (the
    // controller refuses files that hold one).
    for p in params.iter_mut() {
        if p.is_subnormal() {
            *p = 0.0;
        }
    }
    let (omin, omax) = match a.obs_mode {
        ObsMode::Normalised => (a.obs_min.clone(), a.obs_max.clone()),
        ObsMode::Raw => (vec![0.0; a.obs_min.len()], vec![1.0; a.obs_min.len()]),
    };
    let mut version = heapless::String::<64>::new();
    let _ = version.push_str(concat!("trainer ", env!("CARGO_PKG_VERSION")));
    let prov = Provenance {
        trainer_version: version,
        config_hash: a.config_hash,
        seed: a.seed,
        steps: a.steps,
        plant_params_hash: a.plant_hash,
    };
    let hidden = &a.sizes[1..a.sizes.len() - 1];
    let header = PolicyHeader::mlp(
        role,
        hidden,
        Activation::Relu,
        (&omin, &omax),
        (&a.act_min, &a.act_max),
        prov,
    )
    .map_err(ExportError::Header)?
    .with_law(a.law)
    // The observation whose length the bounds have (the encoder's check refuses any other).
    .with_observation(policy::Observation::of_inputs(role, omin.len()).unwrap_or_default());
    policy::encode(&header, &params).map_err(ExportError::Encode)
}

/// `trainer export`: actor JSON -> flight `.policy`.
pub fn export(actor: &Path, out: &Path) -> Result<u32, ExportError> {
    export_with(actor, out, None)
}

/// [`export`], completing the provenance of an actor file written before the hashes existed
/// (0) from the `config.toml` its run saved: the config hash is FNV-1a of that file (what the
/// trainer hashes: the run's config serialised as TOML), the plant hash that of the config's
/// scenario. Hashes the actor file already carries are kept.
pub fn export_with(
    actor: &Path,
    out: &Path,
    run_config: Option<&Path>,
) -> Result<u32, ExportError> {
    let bytes = exported_bytes(actor, run_config)?;
    write(out, &bytes)?;
    Ok(policy::decode(&bytes).map_err(ExportError::Decode)?.hash())
}

/// `trainer export --sign KEY`: [`export_with`], signed with the secret key `key`
/// (`controller keys init`) for the policy's role, with `counter` or by default one above the
/// counter of the `out` already there (when signed), else 1. A controller with the public key
/// (`controller run --trust`) flies it.
pub fn export_signed(
    actor: &Path,
    out: &Path,
    run_config: Option<&Path>,
    key: &Path,
    counter: Option<u64>,
) -> Result<controller::keys::Signed, ExportError> {
    let bytes = exported_bytes(actor, run_config)?;
    let previous = [controller::keys::signed_counter(out)];
    let (signed, s) = controller::keys::sign_file(&bytes, key, counter, &previous)
        .map_err(|e| ExportError::Sign(e.to_string()))?;
    write(out, &signed)?;
    Ok(s)
}

/// The flight file of an actor JSON, its provenance completed from `run_config`.
fn exported_bytes(actor: &Path, run_config: Option<&Path>) -> Result<Vec<u8>, ExportError> {
    let mut a = read_actor(actor)?;
    if let Some(p) = run_config {
        let text =
            msgs::file::read_bounded(p, msgs::file::MAX_TEXT_LEN).map_err(ExportError::Read)?;
        let cfg = RunConfig::parse(p).map_err(|e| ExportError::Config(Box::new(e)))?;
        if a.config_hash == 0 {
            a.config_hash = fnv1a(&text);
        }
        if a.plant_hash == 0 {
            let sc = cfg
                .scenario()
                .map_err(|e| ExportError::Config(Box::new(e)))?;
            a.plant_hash = fnv1a(format!("{:?}{:?}", sc.params, sc.switches).as_bytes());
        }
    }
    to_policy_bytes(&a)
}

/// The flight bytes of `path`: a `.policy` file as it is, an actor JSON exported on the fly.
pub fn policy_bytes(path: &Path) -> Result<Vec<u8>, ExportError> {
    let bytes = msgs::file::read_bounded(path, ACTOR_LIMIT).map_err(ExportError::Read)?;
    if bytes.starts_with(&policy::MAGIC) {
        Ok(bytes)
    } else {
        to_policy_bytes(&read_actor(path)?)
    }
}

/// Reads a policy for inference: a flight `.policy` file or a trainer actor JSON.
pub fn load_frozen(path: &Path) -> Result<FrozenPolicy, ExportError> {
    let bytes = msgs::file::read_bounded(path, ACTOR_LIMIT).map_err(ExportError::Read)?;
    if bytes.starts_with(&policy::MAGIC) {
        let view = policy::decode(&bytes).map_err(|source| ExportError::BadPolicy {
            path: path.to_path_buf(),
            source,
        })?;
        let h = view.header();
        let mut params = view.params();
        let mut sizes = vec![h.layers[0].inputs as usize];
        let mut layers = Vec::new();
        for l in h.layers.iter() {
            let (i, o) = (l.inputs as usize, l.outputs as usize);
            let w: Vec<f32> = params.by_ref().take(i * o).collect();
            let b: Vec<f32> = params.by_ref().take(o).collect();
            sizes.push(o);
            layers.push((w, b));
        }
        // The flight file holds the mean head only; the frozen policy reads act_dim outputs.
        let act_dim = h.act_min.len();
        return Ok(FrozenPolicy {
            sizes,
            layers,
            act_dim,
            obs_mode: ObsMode::Normalised,
            obs_min: h.obs_min.to_vec(),
            obs_max: h.obs_max.to_vec(),
            act_min: h.act_min.to_vec(),
            act_max: h.act_max.to_vec(),
            law: view.law(),
        });
    }
    let f = read_actor(path)?;
    Ok(FrozenPolicy {
        act_dim: f.act_min.len(),
        sizes: f.sizes,
        layers: f.layers,
        obs_mode: f.obs_mode,
        obs_min: f.obs_min,
        obs_max: f.obs_max,
        act_min: f.act_min,
        act_max: f.act_max,
        law: f.law,
    })
}
