//! Policy files on the host (std): `controller policy init | inspect | verify`, and reading a
//! policy file with a clear error.
use std::fmt::Write as _;
use std::path::Path;

use msgs::policy::{self, Activation, Law, PolicyHeader, PolicyView, Provenance, Role};

use crate::core::law;
use crate::core::normalise::{self, ObsMargins};
use crate::core::policy::{LoadError, SatelliteMlp, TetherMlp};
use crate::core::reference::ReferenceParams;

/// What `controller policy init` writes.
#[derive(Debug, Clone, PartialEq)]
pub struct InitOptions {
    pub role: Role,
    /// Hidden layer widths, e.g. `[256, 256]`.
    pub hidden: Vec<usize>,
    /// Seed of the weights (written into the provenance).
    pub seed: u64,
    /// Activation after each hidden layer.
    pub activation: Activation,
    /// Horizon the observation bounds cover [s].
    pub t_f: f64,
    /// Reference the observation bounds cover.
    pub reference: ReferenceParams,
    /// How the outputs become the learned term; the action ranges are the trainer's for it
    /// (`core::law::{tether,satellite}_action_bounds`).
    pub law: Law,
}

impl InitOptions {
    /// Two hidden layers of 256, ReLU, the default 100 s reference.
    pub fn new(role: Role, seed: u64) -> InitOptions {
        InitOptions {
            role,
            hidden: vec![256, 256],
            seed,
            activation: Activation::Relu,
            t_f: 100.0,
            reference: ReferenceParams::default(),
            law: Law::Direct,
        }
    }
}

/// SplitMix64: a tiny, well-mixed, seeded generator (weights of `policy init` only).
struct SplitMix64(u64);

impl SplitMix64 {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    fn symmetric(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 24) as f32) * 2.0 - 1.0
    }
}

/// Scale of the output layer relative to the usual `1/sqrt(inputs)` initialisation: keeps the
/// initial outputs within about +-1 % of the action range's middle ("small outputs").
const OUTPUT_SCALE: f32 = 1.0e-2;

/// Why `controller policy init` could not make a policy file.
#[derive(Debug, Clone, PartialEq)]
pub enum InitPolicyError {
    /// The observation bounds of the reference and horizon cannot be computed.
    Bounds(normalise::BoundsError),
    /// The provenance's version string does not fit its field.
    VersionTooLong,
    /// The header cannot be built (too many layers for the format).
    Header(policy::TooLong),
    /// The file cannot be encoded (a hidden width the format refuses).
    Encode(policy::EncodeError),
}

impl std::fmt::Display for InitPolicyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InitPolicyError::Bounds(e) => write!(f, "{e}"),
            InitPolicyError::VersionTooLong => f.write_str("version string too long"),
            InitPolicyError::Header(e) => write!(f, "cannot build the policy header: {e}"),
            InitPolicyError::Encode(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for InitPolicyError {}

/// A valid, seeded random policy file: `U(-1/sqrt(in), 1/sqrt(in))` weights and biases (as
/// PyTorch's `Linear` default), the output layer scaled by 1e-2, the Eq. (13) bounds of
/// `normalise::{tether,satellite}_bounds` and the default Eq. (14) action ranges.
pub fn init_policy(o: &InitOptions) -> Result<Vec<u8>, InitPolicyError> {
    let m = ObsMargins::default();
    let (obs_min, obs_max, act_min, act_max): (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) =
        match o.role {
            Role::Tether => {
                let b = normalise::tether_bounds(&o.reference, o.t_f, &m)
                    .map_err(InitPolicyError::Bounds)?;
                let a = law::tether_action_bounds(o.law);
                (
                    b.min.to_vec(),
                    b.max.to_vec(),
                    a.min.to_vec(),
                    a.max.to_vec(),
                )
            }
            Role::Satellite => {
                let b = normalise::satellite_bounds(&o.reference, o.t_f, &m)
                    .map_err(InitPolicyError::Bounds)?;
                let a = law::satellite_action_bounds(o.law);
                (
                    b.min.to_vec(),
                    b.max.to_vec(),
                    a.min.to_vec(),
                    a.max.to_vec(),
                )
            }
        };
    let provenance = Provenance {
        trainer_version: policy::heapless::String::try_from(concat!(
            "controller policy init ",
            env!("CARGO_PKG_VERSION")
        ))
        .map_err(|_| InitPolicyError::VersionTooLong)?,
        config_hash: 0,
        seed: o.seed,
        steps: 0,
        plant_params_hash: 0,
    };
    let header = PolicyHeader::mlp(
        o.role,
        &o.hidden,
        o.activation,
        (&obs_min, &obs_max),
        (&act_min, &act_max),
        provenance,
    )
    .map_err(InitPolicyError::Header)?
    .with_law(o.law);
    let mut rng = SplitMix64(o.seed);
    let mut params = Vec::with_capacity(header.param_count());
    let n = header.layers.len();
    for (k, l) in header.layers.iter().enumerate() {
        let scale = (1.0 / (l.inputs as f32).sqrt()) * if k + 1 == n { OUTPUT_SCALE } else { 1.0 };
        for _ in 0..l.params() {
            params.push(rng.symmetric() * scale);
        }
    }
    policy::encode(&header, &params).map_err(InitPolicyError::Encode)
}

/// Why a policy file could not be read.
#[derive(Debug)]
pub enum ReadError {
    Io { path: String, error: std::io::Error },
    TooLarge { path: String, len: u64 },
}

impl std::fmt::Display for ReadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ReadError::Io { path, error } => write!(f, "cannot read policy file {path}: {error}"),
            ReadError::TooLarge { path, len } => write!(
                f,
                "policy file {path} is {len} bytes or more, over the {}-byte limit of a policy \
                 file; is it a policy?",
                policy::MAX_FILE_LEN
            ),
        }
    }
}

impl std::error::Error for ReadError {}

/// Reads a policy file's bytes, refusing anything over [`policy::MAX_FILE_LEN`]. The read
/// itself is bounded, so a device or a pipe (`/dev/zero`, whose size reads as 0) is refused
/// too instead of being read without end.
pub fn read_policy_file(path: &Path) -> Result<Vec<u8>, ReadError> {
    let p = path.display().to_string();
    msgs::file::read_bounded(path, policy::MAX_FILE_LEN as u64).map_err(|e| match e {
        msgs::file::ReadError::TooLarge { len, .. } => ReadError::TooLarge { path: p, len },
        msgs::file::ReadError::Io { error, .. } => ReadError::Io { path: p, error },
        e => ReadError::Io {
            path: p,
            error: std::io::Error::other(e.to_string()),
        },
    })
}

/// A summary of the range of a list of values.
fn range(v: &[f32]) -> String {
    let lo = v.iter().copied().fold(f32::INFINITY, f32::min);
    let hi = v.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    format!("{} values in [{lo}, {hi}]", v.len())
}

/// The header of a decoded policy, as `controller policy inspect` prints it.
pub fn describe(v: &PolicyView<'_>, len: usize) -> String {
    let h = v.header();
    let mut s = String::new();
    let _ = writeln!(s, "role            {}", v.role());
    let _ = writeln!(s, "format version  {}", v.version());
    let _ = writeln!(s, "file bytes      {len}");
    let _ = writeln!(s, "hash (CRC-32)   {:08x}", v.hash());
    let _ = match v.envelope() {
        Some(e) => writeln!(
            s,
            "signature       key {}, {} slot, counter {} (not verified here: `controller run \
             --trust` does)",
            e.signer_id(),
            e.role(),
            e.counter()
        ),
        None => writeln!(s, "signature       none (unsigned)"),
    };
    let shape: Vec<String> = core::iter::once(v.observation().dim(v.role()).to_string())
        .chain(v.layers().map(|(_, o, a)| format!("{o} {}", a.name())))
        .collect();
    let _ = writeln!(s, "layers          {}", shape.join(" -> "));
    let _ = writeln!(s, "observation     {}", v.observation());
    let _ = writeln!(
        s,
        "parameters      {} (capacity {})",
        v.param_count(),
        v.role().param_capacity()
    );
    let _ = writeln!(s, "obs_min         {}", range(&h.obs_min));
    let _ = writeln!(s, "obs_max         {}", range(&h.obs_max));
    let law = v.law();
    let outputs: Vec<&str> = (0..v.role().act_dim())
        .map(|i| law.output_name(v.role(), i))
        .collect();
    let _ = writeln!(s, "law             {law} (outputs: {})", outputs.join(", "));
    let _ = writeln!(s, "act_min         {:?}", h.act_min.as_slice());
    let _ = writeln!(s, "act_max         {:?}", h.act_max.as_slice());
    let p = &h.provenance;
    let _ = writeln!(s, "trainer         {}", p.trainer_version);
    let _ = writeln!(s, "config hash     {:016x}", p.config_hash);
    let _ = writeln!(s, "seed            {}", p.seed);
    let _ = writeln!(s, "steps           {}", p.steps);
    let _ = writeln!(s, "plant hash      {:016x}", p.plant_params_hash);
    s
}

/// Everything `controller policy verify` checks: the whole format ([`policy::decode`]), the role
/// if given, and the behavioural check of loading it into the controller's network. Returns the
/// role and hash.
pub fn verify(bytes: &[u8], role: Option<Role>) -> Result<(Role, u32), LoadError> {
    let v = match role {
        Some(r) => policy::decode_for(bytes, r)?,
        None => policy::decode(bytes)?,
    };
    let hash = match v.role() {
        Role::Tether => TetherMlp::boxed().load(&v)?,
        Role::Satellite => SatelliteMlp::boxed().load(&v)?,
    };
    Ok((v.role(), hash))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn init_writes_a_valid_seeded_policy_with_small_outputs() {
        for role in Role::ALL {
            let a = init_policy(&InitOptions::new(role, 42)).unwrap();
            let b = init_policy(&InitOptions::new(role, 42)).unwrap();
            let c = init_policy(&InitOptions::new(role, 43)).unwrap();
            assert_eq!(a, b, "same seed, same file");
            assert_ne!(a, c, "another seed, another file");
            let (r, hash) = verify(&a, Some(role)).unwrap();
            assert_eq!(r, role);
            let v = policy::decode(&a).unwrap();
            assert_eq!(hash, v.hash());
            assert_eq!(v.header().provenance.seed, 42);
            assert_eq!(v.param_count(), role.param_capacity());
            // Small outputs: tanh output within 0.05 of zero on every canned observation.
            match role {
                Role::Tether => {
                    let mut m = TetherMlp::boxed();
                    m.load(&v).unwrap();
                    for case in 0..5 {
                        let y = m.forward_tanh(&crate::core::policy::canned_observation(case));
                        assert!(y.iter().all(|v| v.abs() < 0.05), "{y:?}");
                    }
                }
                Role::Satellite => {
                    let mut m = SatelliteMlp::boxed();
                    m.load(&v).unwrap();
                    for case in 0..5 {
                        let y = m.forward_tanh(&crate::core::policy::canned_observation(case));
                        assert!(y.iter().all(|v| v.abs() < 0.05), "{y:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn describe_shows_the_header() {
        let mut o = InitOptions::new(Role::Tether, 5);
        o.hidden = vec![32, 16];
        let f = init_policy(&o).unwrap();
        let v = policy::decode(&f).unwrap();
        let s = describe(&v, f.len());
        assert!(s.contains("role            tether\n"), "{s}");
        assert!(
            s.contains("layers          18 -> 32 relu -> 16 relu -> 3 tanh\n"),
            "{s}"
        );
        assert!(s.contains("act_min         [-8.0, -8.0, -8.0]\n"), "{s}");
        assert!(s.contains("seed            5\n"), "{s}");
        assert!(
            s.contains(&format!("hash (CRC-32)   {:08x}\n", v.hash())),
            "{s}"
        );
    }
}
