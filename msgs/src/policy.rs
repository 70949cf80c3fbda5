//! The policy file: one frozen actor network (tether or satellite agent), as the trainer writes
//! it and the controller loads it. Layout in `docs/policy-format.md`; in short:
//!
//! ```text
//! offset  size  field
//! 0       8     magic "TTFSPOL\0"
//! 8       2     format version, u16 little-endian (this code writes 2, reads 1 and 2)
//! 10      4     total file length in bytes, u32 little-endian (CRC included)
//! 14      n     postcard body: PolicyHeader, then the weights as a byte string
//!               (varint length + f32 little-endian values)
//! 14+n    4     CRC-32 (IEEE, as zlib/PNG) of bytes 0 .. 14+n, u32 little-endian
//! ```
//!
//! Weights are stored layer by layer: the matrix `W` row-major as `[outputs][inputs]` (the
//! `[out, in]` order of PyTorch and candle's `Linear`), then the bias `b` (`outputs` values).
//! Layer k computes `y = act_k(W x + b)`; the last layer's activation is `tanh` and the
//! normalised action is `(y + 1) / 2` in `[0, 1]` (the mean action of the squashed Gaussian).
//!
//! [`decode`] checks everything that can be checked without running the network and needs no
//! heap: it borrows the weights from the input bytes. The file's CRC-32 doubles as the policy's
//! hash ([`PolicyView::hash`]).
#[cfg(feature = "ipc")]
use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

/// The `heapless` the header's lists and strings come from, for writers.
pub use heapless;

/// The first eight bytes of every policy file.
pub const MAGIC: [u8; 8] = *b"TTFSPOL\0";
/// The format version this code writes. Version 2 added the header's output law
/// ([`Law`]); version 1 files (no law) still load, as [`Law::Direct`].
pub const FORMAT_VERSION: u16 = 2;
/// The oldest format version this code reads.
pub const OLDEST_VERSION: u16 = 1;
/// Bytes before the postcard body: magic, version, length.
pub const PREAMBLE_LEN: usize = 14;
/// Bytes of the CRC-32 trailer.
pub const CRC_LEN: usize = 4;
/// The shortest byte string that can be a policy file (preamble + CRC).
pub const MIN_FILE_LEN: usize = PREAMBLE_LEN + CRC_LEN;
/// Most linear layers a policy may have (three hidden layers and the output layer).
pub const MAX_LINEAR_LAYERS: usize = 4;
/// Widest layer (inputs or outputs) a policy may have.
pub const MAX_WIDTH: usize = 256;
/// Hidden width whose two-hidden-layer network sets each role's parameter capacity.
pub const CAPACITY_HIDDEN: usize = 256;
/// Largest observation (the satellite agent's 36 values).
pub const MAX_OBS_DIM: usize = 36;
/// Largest action (the satellite agent's 6 thrusts).
pub const MAX_ACT_DIM: usize = 6;
/// Largest length a file may declare (16 MiB): a guard against absurd length fields. Files
/// under it but over a role's capacity are refused with the capacity message.
pub const MAX_FILE_LEN: usize = 16 << 20;
/// Observation bounds must lie within `[-OBS_BOUND_LIMIT, OBS_BOUND_LIMIT]` (m, m/s).
pub const OBS_BOUND_LIMIT: f32 = 1.0e5;
/// Each observation range `max - min` must be at least this wide.
pub const MIN_OBS_RANGE: f32 = 1.0e-6;

/// Room in the encoded lists, larger than the limits so that an oversized list is refused
/// with a message that names it instead of a generic decode error.
const LIST_ROOM: usize = 64;

/// The agent a policy drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Reel voltages nu_l from the 18-value tether observation s_l.
    Tether,
    /// Thrusts u_l from the 36-value satellite observation s_sat.
    Satellite,
}

impl Role {
    /// Both roles.
    pub const ALL: [Role; 2] = [Role::Tether, Role::Satellite];

    /// Observation length (network inputs).
    pub const fn obs_dim(self) -> usize {
        match self {
            Role::Tether => 18,
            Role::Satellite => 36,
        }
    }

    /// Action length (network outputs).
    pub const fn act_dim(self) -> usize {
        match self {
            Role::Tether => 3,
            Role::Satellite => 6,
        }
    }

    /// Most parameters (weights + biases) a policy of this role may hold: those of
    /// obs -> 256 -> 256 -> act. The controller reserves exactly this much per buffer.
    pub const fn param_capacity(self) -> usize {
        let (i, h, o) = (self.obs_dim(), CAPACITY_HIDDEN, self.act_dim());
        (i * h + h) + (h * h + h) + (h * o + o)
    }

    /// Largest magnitude an action bound may have: 12 V for reel voltages, 1 m/s^2 for thrust.
    pub const fn action_limit(self) -> f32 {
        match self {
            Role::Tether => 12.0,
            Role::Satellite => 1.0,
        }
    }

    /// The code stored in the file.
    pub const fn code(self) -> u8 {
        match self {
            Role::Tether => 1,
            Role::Satellite => 2,
        }
    }

    /// The role stored as `code`, if any.
    pub const fn from_code(code: u8) -> Option<Role> {
        match code {
            1 => Some(Role::Tether),
            2 => Some(Role::Satellite),
            _ => None,
        }
    }

    /// `"tether"` or `"satellite"`.
    pub const fn name(self) -> &'static str {
        match self {
            Role::Tether => "tether",
            Role::Satellite => "satellite",
        }
    }

    /// The role called `name` (`"tether"` or `"satellite"`).
    pub fn from_name(name: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == name)
    }
}

impl core::fmt::Display for Role {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// How the de-normalised outputs of a policy (Eq. 14) become the learned term of Eq. (12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Law {
    /// The paper's: the outputs are the learned term itself (nu_l [V], u_l [m/s^2]).
    Direct,
    /// A gain-scheduled residual applied every control period: the outputs are gains on the
    /// tracking error `e = reference - state`. Tether (3 outputs, common to the three reels):
    /// `[ff, kp, kd]`, `nu_l_j = ff + kp (l_d - l_j) + kd (a - ldot_j)` with ff [V],
    /// kp [V/m], kd [V s/m]. Satellite (6 outputs, two per satellite i):
    /// `[kp_i, kd_i]`, `u_l_i = kp_i (r_i^d - r_i) + kd_i (v_i^d - v_i)` with kp [s^-2],
    /// kd [s^-1]. Every gain is non-negative (a negative one is positive feedback).
    Gains,
}

impl Law {
    /// Both laws.
    pub const ALL: [Law; 2] = [Law::Direct, Law::Gains];

    /// The code stored in the file.
    pub const fn code(self) -> u8 {
        match self {
            Law::Direct => 0,
            Law::Gains => 1,
        }
    }

    /// The law stored as `code`, if any.
    pub const fn from_code(code: u8) -> Option<Law> {
        match code {
            0 => Some(Law::Direct),
            1 => Some(Law::Gains),
            _ => None,
        }
    }

    /// `"direct"` or `"gains"`.
    pub const fn name(self) -> &'static str {
        match self {
            Law::Direct => "direct",
            Law::Gains => "gains",
        }
    }

    /// The law called `name` (`"direct"` or `"gains"`).
    pub fn from_name(name: &str) -> Option<Law> {
        Law::ALL.into_iter().find(|l| l.name() == name)
    }

    /// What output `index` of a `role` policy under this law is, with its unit.
    pub const fn output_name(self, role: Role, index: usize) -> &'static str {
        match (self, role) {
            (Law::Direct, Role::Tether) => "nu_l [V]",
            (Law::Direct, Role::Satellite) => "u_l [m/s^2]",
            (Law::Gains, Role::Tether) => match index {
                0 => "ff [V]",
                1 => "kp [V/m]",
                _ => "kd [V s/m]",
            },
            (Law::Gains, Role::Satellite) => {
                if index.is_multiple_of(2) {
                    "kp [s^-2]"
                } else {
                    "kd [s^-1]"
                }
            }
        }
    }

    /// The interval the action bounds of output `index` must lie in: +-[`Role::action_limit`]
    /// for a direct output; for a gain, `[0, largest]` with the largest gain that keeps the
    /// 10 ms loop far from its sampling limit (tether kp 200 V/m, kd 20 V s/m; satellite
    /// kp 100 s^-2, kd 40 s^-1), and +-12 V for the tether feed-forward.
    pub const fn bound_interval(self, role: Role, index: usize) -> (f32, f32) {
        let lim = role.action_limit();
        match (self, role) {
            (Law::Direct, _) => (-lim, lim),
            (Law::Gains, Role::Tether) => match index {
                0 => (-lim, lim),
                1 => (0.0, 200.0),
                _ => (0.0, 20.0),
            },
            (Law::Gains, Role::Satellite) => {
                if index.is_multiple_of(2) {
                    (0.0, 100.0)
                } else {
                    (0.0, 40.0)
                }
            }
        }
    }
}

impl core::fmt::Display for Law {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// The activation after a linear layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// y = x
    Identity,
    /// y = max(x, 0)
    Relu,
    /// y = tanh(x)
    Tanh,
}

impl Activation {
    /// The code stored in the file.
    pub const fn code(self) -> u8 {
        match self {
            Activation::Identity => 0,
            Activation::Relu => 1,
            Activation::Tanh => 2,
        }
    }

    /// The activation stored as `code`, if any.
    pub const fn from_code(code: u8) -> Option<Activation> {
        match code {
            0 => Some(Activation::Identity),
            1 => Some(Activation::Relu),
            2 => Some(Activation::Tanh),
            _ => None,
        }
    }

    /// `"identity"`, `"relu"` or `"tanh"`.
    pub const fn name(self) -> &'static str {
        match self {
            Activation::Identity => "identity",
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
        }
    }
}

/// One linear layer: `outputs x inputs` weights, `outputs` biases, then the activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerSpec {
    /// Inputs of the layer.
    pub inputs: u16,
    /// Outputs of the layer.
    pub outputs: u16,
    /// [`Activation::code`] of the activation after it.
    pub activation: u8,
}

impl LayerSpec {
    /// A layer `inputs -> outputs` followed by `activation`.
    pub const fn new(inputs: usize, outputs: usize, activation: Activation) -> LayerSpec {
        LayerSpec {
            inputs: inputs as u16,
            outputs: outputs as u16,
            activation: activation.code(),
        }
    }

    /// Weights plus biases of this layer.
    pub const fn params(&self) -> usize {
        (self.inputs as usize + 1) * self.outputs as usize
    }
}

/// Where a policy came from; the trainer fills it, the controller only shows it.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Provenance {
    /// Version string of the program that wrote the file (e.g. `trainer 0.1.0`).
    pub trainer_version: heapless::String<64>,
    /// Hash of the training configuration (any 64-bit digest; 0 when unknown).
    pub config_hash: u64,
    /// Seed of the training run (or of `controller policy init`).
    pub seed: u64,
    /// Environment steps the policy was trained for.
    pub steps: u64,
    /// Hash of the plant parameters trained against (0 when unknown).
    pub plant_params_hash: u64,
}

/// Everything in a policy file except the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyHeader {
    /// [`Role::code`].
    pub role: u8,
    /// The linear layers, input first.
    pub layers: heapless::Vec<LayerSpec, LIST_ROOM>,
    /// Observation lower bounds of Eq. (13), one per input.
    pub obs_min: heapless::Vec<f32, LIST_ROOM>,
    /// Observation upper bounds of Eq. (13).
    pub obs_max: heapless::Vec<f32, LIST_ROOM>,
    /// Action for a normalised output of 0, Eq. (14), one per output [V] or [m/s^2].
    pub act_min: heapless::Vec<f32, LIST_ROOM>,
    /// Action for a normalised output of 1.
    pub act_max: heapless::Vec<f32, LIST_ROOM>,
    /// Where the policy came from.
    pub provenance: Provenance,
    /// [`Law::code`]: how the outputs become the learned term (format version 2 on).
    pub law: u8,
}

/// The header of a format version 1 file: [`PolicyHeader`] without the law.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct PolicyHeaderV1 {
    role: u8,
    layers: heapless::Vec<LayerSpec, LIST_ROOM>,
    obs_min: heapless::Vec<f32, LIST_ROOM>,
    obs_max: heapless::Vec<f32, LIST_ROOM>,
    act_min: heapless::Vec<f32, LIST_ROOM>,
    act_max: heapless::Vec<f32, LIST_ROOM>,
    provenance: Provenance,
}

impl From<PolicyHeaderV1> for PolicyHeader {
    fn from(h: PolicyHeaderV1) -> PolicyHeader {
        PolicyHeader {
            role: h.role,
            layers: h.layers,
            obs_min: h.obs_min,
            obs_max: h.obs_max,
            act_min: h.act_min,
            act_max: h.act_max,
            provenance: h.provenance,
            law: Law::Direct.code(),
        }
    }
}

/// Why a [`PolicyHeader`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TooLong {
    /// The list that did not fit.
    pub what: &'static str,
}

impl core::fmt::Display for TooLong {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} has more entries than a policy header holds",
            self.what
        )
    }
}

impl core::error::Error for TooLong {}

fn fill<T: Copy, const N: usize>(
    what: &'static str,
    values: &[T],
) -> Result<heapless::Vec<T, N>, TooLong> {
    heapless::Vec::from_slice(values).map_err(|_| TooLong { what })
}

impl PolicyHeader {
    /// A header for an MLP `role.obs_dim() -> hidden[0] -> .. -> role.act_dim()` with
    /// `hidden_activation` after each hidden layer and `tanh` after the output layer.
    pub fn mlp(
        role: Role,
        hidden: &[usize],
        hidden_activation: Activation,
        obs_bounds: (&[f32], &[f32]),
        act_bounds: (&[f32], &[f32]),
        provenance: Provenance,
    ) -> Result<PolicyHeader, TooLong> {
        let mut layers = heapless::Vec::new();
        let mut inputs = role.obs_dim();
        for &h in hidden {
            layers
                .push(LayerSpec::new(inputs, h, hidden_activation))
                .map_err(|_| TooLong { what: "hidden" })?;
            inputs = h;
        }
        layers
            .push(LayerSpec::new(inputs, role.act_dim(), Activation::Tanh))
            .map_err(|_| TooLong { what: "hidden" })?;
        Ok(PolicyHeader {
            role: role.code(),
            layers,
            obs_min: fill("obs_min", obs_bounds.0)?,
            obs_max: fill("obs_max", obs_bounds.1)?,
            act_min: fill("act_min", act_bounds.0)?,
            act_max: fill("act_max", act_bounds.1)?,
            provenance,
            law: Law::Direct.code(),
        })
    }

    /// The same header with the outputs read under `law`.
    pub fn with_law(mut self, law: Law) -> PolicyHeader {
        self.law = law.code();
        self
    }

    /// Weights plus biases of all layers.
    pub fn param_count(&self) -> usize {
        self.layers.iter().map(LayerSpec::params).sum()
    }
}

/// Why a byte string is not an acceptable policy file. Each message says what was wrong, with
/// the values, and what to do.
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyError {
    /// Zero bytes.
    Empty,
    /// Fewer bytes than the preamble and CRC need.
    TooShort { len: usize },
    /// The first eight bytes are not [`MAGIC`].
    WrongMagic { found: [u8; 8] },
    /// Format version 0 (never written).
    UnsupportedVersion { found: u16 },
    /// A format version newer than this code reads.
    FutureVersion { found: u16 },
    /// The preamble declares a length beyond [`MAX_FILE_LEN`].
    TooLarge { declared: usize },
    /// Fewer bytes than the preamble declares.
    Truncated { declared: usize, len: usize },
    /// More bytes than the preamble declares.
    TrailingBytes { declared: usize, len: usize },
    /// The CRC-32 over the file does not match the stored one.
    CrcMismatch { stored: u32, computed: u32 },
    /// The CRC matched but the body is not a postcard-encoded header and weights.
    Malformed { reason: postcard::Error },
    /// The role code is neither tether nor satellite.
    UnknownRole { code: u8 },
    /// The policy drives the other agent.
    WrongRole { expected: Role, found: Role },
    /// No layers, or more than [`MAX_LINEAR_LAYERS`].
    LayerCount { found: usize },
    /// The first layer's inputs are not the role's observation length.
    InputSize {
        role: Role,
        expected: usize,
        found: usize,
    },
    /// The last layer's outputs are not the role's action length.
    OutputSize {
        role: Role,
        expected: usize,
        found: usize,
    },
    /// Layer `layer` (0-based) does not take the previous layer's outputs.
    LayerChain {
        layer: usize,
        expected: usize,
        found: usize,
    },
    /// A layer with zero inputs or outputs.
    EmptyLayer { layer: usize },
    /// A layer wider than [`MAX_WIDTH`].
    LayerTooWide { layer: usize, width: usize },
    /// An activation code that is not identity, relu or tanh.
    UnknownActivation { layer: usize, code: u8 },
    /// The output layer's activation is not tanh.
    OutputNotTanh { found: Activation },
    /// More parameters than the controller reserves for the role.
    OverCapacity {
        role: Role,
        params: usize,
        capacity: usize,
    },
    /// The weight bytes do not match the layer sizes.
    WeightCount { expected: usize, found_bytes: usize },
    /// A weight or bias is NaN or infinite.
    NonFiniteWeight {
        layer: usize,
        index: usize,
        value: f32,
    },
    /// A weight or bias is subnormal (non-zero, below 1.2e-38 in magnitude): it changes no
    /// output a float can show, and on most FPUs each multiplication with it is slow.
    SubnormalWeight {
        layer: usize,
        index: usize,
        value: f32,
    },
    /// A bound list has the wrong length.
    BoundsLength {
        what: &'static str,
        expected: usize,
        found: usize,
    },
    /// An observation bound is not finite, out of range, or its range is empty.
    AbsurdObsBounds { index: usize, min: f32, max: f32 },
    /// An action bound is not finite, exceeds the role's limit, or its range is empty.
    AbsurdActionBounds {
        index: usize,
        min: f32,
        max: f32,
        limit: f32,
    },
    /// The law code is neither direct nor gains.
    UnknownLaw { code: u8 },
    /// A gain-law bound is not finite, outside [`Law::bound_interval`], or its range is empty.
    AbsurdGainBounds {
        index: usize,
        output: &'static str,
        min: f32,
        max: f32,
        lo: f32,
        hi: f32,
    },
}

impl core::fmt::Display for PolicyError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        use PolicyError::*;
        match self {
            Empty => write!(
                f,
                "policy rejected: the file is empty (0 bytes); was the export interrupted? \
                 re-export it"
            ),
            TooShort { len } => write!(
                f,
                "policy rejected: the file is {len} bytes, shorter than the {MIN_FILE_LEN}-byte \
                 minimum of a policy file (truncated copy? copy it again)"
            ),
            WrongMagic { found } => write!(
                f,
                "policy rejected: the file does not start with the policy magic \"TTFSPOL\\0\" \
                 (found {found:02x?}); this is not a ttfs policy file"
            ),
            UnsupportedVersion { found } => write!(
                f,
                "policy rejected: format version {found} does not exist (this controller reads \
                 version {FORMAT_VERSION}); the file is corrupt"
            ),
            FutureVersion { found } => write!(
                f,
                "policy rejected: format version {found} is newer than this controller reads \
                 (version {FORMAT_VERSION}); update the controller or export with a matching trainer"
            ),
            TooLarge { declared } => write!(
                f,
                "policy rejected: the file declares {declared} bytes, more than the {MAX_FILE_LEN}-byte \
                 limit; the length field is corrupt"
            ),
            Truncated { declared, len } => write!(
                f,
                "policy rejected: truncated, the file declares {declared} bytes but has {len} \
                 (interrupted copy or export? copy it again)"
            ),
            TrailingBytes { declared, len } => write!(
                f,
                "policy rejected: the file declares {declared} bytes but has {len}; extra bytes \
                 after the CRC (two files concatenated?)"
            ),
            CrcMismatch { stored, computed } => write!(
                f,
                "policy rejected: CRC-32 mismatch, stored {stored:08x}, computed {computed:08x}; \
                 the file is corrupt (flipped bits), copy it again"
            ),
            Malformed { reason } => write!(
                f,
                "policy rejected: the CRC matches but the body does not decode ({reason}); the \
                 writer is broken, re-export with `trainer export`"
            ),
            UnknownRole { code } => write!(
                f,
                "policy rejected: role code {code} is neither tether (1) nor satellite (2)"
            ),
            WrongRole { expected, found } => write!(
                f,
                "policy rejected: this is a {found} policy, the {expected} slot needs a {expected} \
                 policy (swapped the two files?)"
            ),
            LayerCount { found } => write!(
                f,
                "policy rejected: {found} linear layers, a policy has 1 to {MAX_LINEAR_LAYERS}"
            ),
            InputSize { role, expected, found } => write!(
                f,
                "policy rejected: layer 0 takes {found} inputs, the {role} observation has \
                 {expected} (trained for another observation? re-export with `trainer export`)"
            ),
            OutputSize { role, expected, found } => write!(
                f,
                "policy rejected: the last layer gives {found} outputs, the {role} action has \
                 {expected} (trained for another agent? re-export with `trainer export`)"
            ),
            LayerChain { layer, expected, found } => write!(
                f,
                "policy rejected: layer {layer} takes {found} inputs but layer {} gives {expected} \
                 outputs (wrong layer sizes; re-export with `trainer export`)",
                layer - 1
            ),
            EmptyLayer { layer } => write!(
                f,
                "policy rejected: layer {layer} has zero inputs or outputs (wrong layer sizes; \
                 re-export with `trainer export`)"
            ),
            LayerTooWide { layer, width } => write!(
                f,
                "policy rejected: layer {layer} is {width} wide, over the controller's capacity \
                 of {MAX_WIDTH} (train a smaller network)"
            ),
            UnknownActivation { layer, code } => write!(
                f,
                "policy rejected: layer {layer} has activation code {code}, known are identity \
                 (0), relu (1) and tanh (2)"
            ),
            OutputNotTanh { found } => write!(
                f,
                "policy rejected: the output layer's activation is {}, it must be tanh (actions \
                 are (tanh + 1) / 2 in [0, 1])",
                found.name()
            ),
            OverCapacity { role, params, capacity } => write!(
                f,
                "policy rejected: {params} parameters, over the controller's {role} capacity of \
                 {capacity} (two hidden layers of {CAPACITY_HIDDEN}); train a smaller network"
            ),
            WeightCount { expected, found_bytes } => write!(
                f,
                "policy rejected: the layers need {expected} weights ({} bytes), the file holds \
                 {found_bytes} bytes of weights",
                4 * expected
            ),
            NonFiniteWeight { layer, index, value } => write!(
                f,
                "policy rejected: layer {layer} parameter {index} is {value}; a policy must hold \
                 finite weights only (training diverged? export an earlier checkpoint)"
            ),
            SubnormalWeight { layer, index, value } => write!(
                f,
                "policy rejected: layer {layer} parameter {index} is {value:e}, a subnormal \
                 float; such weights do nothing but slow every step down (re-export it with \
                 `trainer export`, which writes them as 0)"
            ),
            BoundsLength { what, expected, found } => write!(
                f,
                "policy rejected: {what} has {found} values, the network needs {expected}"
            ),
            AbsurdObsBounds { index, min, max } => write!(
                f,
                "policy rejected: observation bounds {index} are [{min}, {max}]; they must be \
                 finite, within +-{OBS_BOUND_LIMIT} and at least {MIN_OBS_RANGE} apart"
            ),
            AbsurdActionBounds { index, min, max, limit } => write!(
                f,
                "policy rejected: action bounds {index} are [{min}, {max}]; they must be finite, \
                 within +-{limit} and min < max"
            ),
            UnknownLaw { code } => write!(
                f,
                "policy rejected: output law code {code} is neither direct (0) nor gains (1); \
                 update the controller or export with a matching trainer"
            ),
            AbsurdGainBounds { index, output, min, max, lo, hi } => write!(
                f,
                "policy rejected: gain-law output {index} ({output}) has bounds [{min}, {max}]; \
                 they must be finite, within [{lo}, {hi}] and min < max (a negative gain is \
                 positive feedback)"
            ),
        }
    }
}

impl core::error::Error for PolicyError {}

/// The body as it is decoded: the header and the weights borrowed from the input.
#[derive(Deserialize)]
struct BodyIn<'a> {
    header: PolicyHeader,
    #[serde(borrow)]
    weights: &'a [u8],
}

/// The body of a format version 1 file.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
struct BodyInV1<'a> {
    header: PolicyHeaderV1,
    #[serde(borrow)]
    weights: &'a [u8],
}

/// The weights as a byte string: postcard writes a sequence of `u8` exactly as it writes bytes
/// (varint length, then the raw bytes), so this needs no buffer.
struct WeightBytes<'a>(&'a [f32]);

impl Serialize for WeightBytes<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeSeq;
        let mut seq = s.serialize_seq(Some(4 * self.0.len()))?;
        for w in self.0 {
            for b in w.to_le_bytes() {
                seq.serialize_element(&b)?;
            }
        }
        seq.end()
    }
}

#[derive(Serialize)]
struct BodyOut<'a> {
    header: &'a PolicyHeader,
    weights: WeightBytes<'a>,
}

/// A decoded and checked policy file; borrows the weights from the file's bytes.
#[derive(Debug, Clone)]
pub struct PolicyView<'a> {
    header: PolicyHeader,
    version: u16,
    role: Role,
    weights: &'a [u8],
    crc: u32,
}

impl<'a> PolicyView<'a> {
    /// The header.
    pub fn header(&self) -> &PolicyHeader {
        &self.header
    }

    /// The agent this policy drives.
    pub fn role(&self) -> Role {
        self.role
    }

    /// The file's format version.
    pub fn version(&self) -> u16 {
        self.version
    }

    /// How its outputs become the learned term (checked by [`decode`]).
    pub fn law(&self) -> Law {
        Law::from_code(self.header.law).unwrap_or(Law::Direct)
    }

    /// The policy's hash: the file's CRC-32.
    pub fn hash(&self) -> u32 {
        self.crc
    }

    /// The layers with their decoded activations.
    pub fn layers(&self) -> impl Iterator<Item = (usize, usize, Activation)> + '_ {
        self.header.layers.iter().map(|l| {
            (
                l.inputs as usize,
                l.outputs as usize,
                Activation::from_code(l.activation).unwrap_or(Activation::Identity),
            )
        })
    }

    /// Weights plus biases of all layers.
    pub fn param_count(&self) -> usize {
        self.weights.len() / 4
    }

    /// Every parameter in file order (per layer: W row-major [out][in], then b).
    pub fn params(&self) -> impl Iterator<Item = f32> + 'a {
        self.weights
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
    }
}

fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
}

/// CRC-32 (IEEE) of `bytes`.
pub fn crc32(bytes: &[u8]) -> u32 {
    let mut h = crc32fast::Hasher::new();
    h.update(bytes);
    h.finalize()
}

/// The short hash of an active policy pair that [`crate::Command::policy_hash`] carries:
/// 0 with no policy, otherwise the CRC-32 of both policy hashes (0 for an empty slot).
pub fn pair_hash(tether: Option<u32>, satellite: Option<u32>) -> u32 {
    if tether.is_none() && satellite.is_none() {
        return 0;
    }
    let mut b = [0u8; 8];
    b[..4].copy_from_slice(&tether.unwrap_or(0).to_le_bytes());
    b[4..].copy_from_slice(&satellite.unwrap_or(0).to_le_bytes());
    crc32(&b)
}

/// Decodes and checks a policy file of either role. Needs no heap.
pub fn decode(bytes: &[u8]) -> Result<PolicyView<'_>, PolicyError> {
    let len = bytes.len();
    if len == 0 {
        return Err(PolicyError::Empty);
    }
    if len < MIN_FILE_LEN {
        return Err(PolicyError::TooShort { len });
    }
    if bytes[..8] != MAGIC {
        let mut found = [0u8; 8];
        found.copy_from_slice(&bytes[..8]);
        return Err(PolicyError::WrongMagic { found });
    }
    let version = match u16_at(bytes, 8) {
        0 => return Err(PolicyError::UnsupportedVersion { found: 0 }),
        v @ OLDEST_VERSION..=FORMAT_VERSION => v,
        found => return Err(PolicyError::FutureVersion { found }),
    };
    let declared = u32_at(bytes, 10) as usize;
    if declared > MAX_FILE_LEN {
        return Err(PolicyError::TooLarge { declared });
    }
    if len < declared || declared < MIN_FILE_LEN {
        return Err(PolicyError::Truncated { declared, len });
    }
    if len > declared {
        return Err(PolicyError::TrailingBytes { declared, len });
    }
    let stored = u32_at(bytes, len - CRC_LEN);
    let computed = crc32(&bytes[..len - CRC_LEN]);
    if stored != computed {
        return Err(PolicyError::CrcMismatch { stored, computed });
    }
    let body = &bytes[PREAMBLE_LEN..len - CRC_LEN];
    let malformed = |reason| PolicyError::Malformed { reason };
    let (parsed, rest): (BodyIn<'_>, _) = if version == 1 {
        let (v1, rest): (BodyInV1<'_>, _) = postcard::take_from_bytes(body).map_err(malformed)?;
        (
            BodyIn {
                header: v1.header.into(),
                weights: v1.weights,
            },
            rest,
        )
    } else {
        postcard::take_from_bytes(body).map_err(malformed)?
    };
    if !rest.is_empty() {
        return Err(PolicyError::Malformed {
            reason: postcard::Error::DeserializeBadEncoding,
        });
    }
    let role = validate(&parsed.header, parsed.weights)?;
    Ok(PolicyView {
        header: parsed.header,
        version,
        role,
        weights: parsed.weights,
        crc: computed,
    })
}

/// [`decode`], and the policy must drive `expected`.
pub fn decode_for(bytes: &[u8], expected: Role) -> Result<PolicyView<'_>, PolicyError> {
    let view = decode(bytes)?;
    if view.role != expected {
        return Err(PolicyError::WrongRole {
            expected,
            found: view.role,
        });
    }
    Ok(view)
}

/// Checks a header and its weight bytes; returns the role.
fn validate(h: &PolicyHeader, weights: &[u8]) -> Result<Role, PolicyError> {
    let role = Role::from_code(h.role).ok_or(PolicyError::UnknownRole { code: h.role })?;
    let n = h.layers.len();
    if n == 0 || n > MAX_LINEAR_LAYERS {
        return Err(PolicyError::LayerCount { found: n });
    }
    for (k, l) in h.layers.iter().enumerate() {
        for width in [l.inputs as usize, l.outputs as usize] {
            if width == 0 {
                return Err(PolicyError::EmptyLayer { layer: k });
            }
            if width > MAX_WIDTH {
                return Err(PolicyError::LayerTooWide { layer: k, width });
            }
        }
        if Activation::from_code(l.activation).is_none() {
            return Err(PolicyError::UnknownActivation {
                layer: k,
                code: l.activation,
            });
        }
    }
    let first = h.layers[0].inputs as usize;
    if first != role.obs_dim() {
        return Err(PolicyError::InputSize {
            role,
            expected: role.obs_dim(),
            found: first,
        });
    }
    for k in 1..n {
        let (expected, found) = (
            h.layers[k - 1].outputs as usize,
            h.layers[k].inputs as usize,
        );
        if expected != found {
            return Err(PolicyError::LayerChain {
                layer: k,
                expected,
                found,
            });
        }
    }
    let last = h.layers[n - 1];
    if last.outputs as usize != role.act_dim() {
        return Err(PolicyError::OutputSize {
            role,
            expected: role.act_dim(),
            found: last.outputs as usize,
        });
    }
    let out_act = Activation::from_code(last.activation).unwrap_or(Activation::Identity);
    if out_act != Activation::Tanh {
        return Err(PolicyError::OutputNotTanh { found: out_act });
    }
    let params = h.param_count();
    if params > role.param_capacity() {
        return Err(PolicyError::OverCapacity {
            role,
            params,
            capacity: role.param_capacity(),
        });
    }
    if weights.len() != 4 * params {
        return Err(PolicyError::WeightCount {
            expected: params,
            found_bytes: weights.len(),
        });
    }
    let mut layer = 0;
    let mut start = 0;
    for (i, c) in weights.chunks_exact(4).enumerate() {
        while i >= start + h.layers[layer].params() {
            start += h.layers[layer].params();
            layer += 1;
        }
        let value = f32::from_le_bytes([c[0], c[1], c[2], c[3]]);
        if !value.is_finite() {
            return Err(PolicyError::NonFiniteWeight {
                layer,
                index: i - start,
                value,
            });
        }
        if value.is_subnormal() {
            return Err(PolicyError::SubnormalWeight {
                layer,
                index: i - start,
                value,
            });
        }
    }
    for (what, list, expected) in [
        ("obs_min", &h.obs_min, role.obs_dim()),
        ("obs_max", &h.obs_max, role.obs_dim()),
        ("act_min", &h.act_min, role.act_dim()),
        ("act_max", &h.act_max, role.act_dim()),
    ] {
        if list.len() != expected {
            return Err(PolicyError::BoundsLength {
                what,
                expected,
                found: list.len(),
            });
        }
    }
    for (index, (&min, &max)) in h.obs_min.iter().zip(h.obs_max.iter()).enumerate() {
        let ok = min.is_finite()
            && max.is_finite()
            && min.abs() <= OBS_BOUND_LIMIT
            && max.abs() <= OBS_BOUND_LIMIT
            && max - min >= MIN_OBS_RANGE;
        if !ok {
            return Err(PolicyError::AbsurdObsBounds { index, min, max });
        }
    }
    let law = Law::from_code(h.law).ok_or(PolicyError::UnknownLaw { code: h.law })?;
    for (index, (&min, &max)) in h.act_min.iter().zip(h.act_max.iter()).enumerate() {
        let (lo, hi) = law.bound_interval(role, index);
        let ok = min.is_finite() && max.is_finite() && min >= lo && max <= hi && min < max;
        if ok {
            continue;
        }
        return Err(match law {
            Law::Direct => PolicyError::AbsurdActionBounds {
                index,
                min,
                max,
                limit: hi,
            },
            Law::Gains => PolicyError::AbsurdGainBounds {
                index,
                output: law.output_name(role, index),
                min,
                max,
                lo,
                hi,
            },
        });
    }
    Ok(role)
}

/// Why a policy could not be encoded.
#[derive(Debug, Clone, PartialEq)]
pub enum EncodeError {
    /// The output buffer is too small.
    BufferTooSmall { needed_at_least: usize, have: usize },
    /// The file would exceed the 4 GiB length field (never for a policy within capacity).
    TooLarge { len: usize },
    /// The encoded file does not pass [`decode`].
    Invalid(PolicyError),
}

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EncodeError::BufferTooSmall {
                needed_at_least,
                have,
            } => write!(
                f,
                "cannot encode the policy: the buffer has {have} bytes, at least \
                 {needed_at_least} are needed"
            ),
            EncodeError::TooLarge { len } => {
                write!(f, "cannot encode the policy: {len} bytes is too large")
            }
            EncodeError::Invalid(e) => write!(f, "refusing to write an invalid policy: {e}"),
        }
    }
}

impl core::error::Error for EncodeError {}

/// Bytes the file of `header` with `params` takes.
pub fn encoded_len(header: &PolicyHeader, params: &[f32]) -> usize {
    let body = BodyOut {
        header,
        weights: WeightBytes(params),
    };
    PREAMBLE_LEN + postcard::experimental::serialized_size(&body).unwrap_or(0) + CRC_LEN
}

/// Writes a policy file into `out` without checking its contents; returns its length. Use
/// [`encode`] unless you mean to write a bad file (tests, fuzz seeds).
pub fn encode_unchecked_into(
    header: &PolicyHeader,
    params: &[f32],
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let have = out.len();
    if have < MIN_FILE_LEN {
        return Err(EncodeError::BufferTooSmall {
            needed_at_least: MIN_FILE_LEN,
            have,
        });
    }
    let body = BodyOut {
        header,
        weights: WeightBytes(params),
    };
    let body_len = postcard::to_slice(&body, &mut out[PREAMBLE_LEN..have - CRC_LEN])
        .map_err(|_| EncodeError::BufferTooSmall {
            needed_at_least: encoded_len(header, params),
            have,
        })?
        .len();
    let len = PREAMBLE_LEN + body_len + CRC_LEN;
    let len32 = u32::try_from(len).map_err(|_| EncodeError::TooLarge { len })?;
    out[..8].copy_from_slice(&MAGIC);
    out[8..10].copy_from_slice(&FORMAT_VERSION.to_le_bytes());
    out[10..14].copy_from_slice(&len32.to_le_bytes());
    let crc = crc32(&out[..len - CRC_LEN]);
    out[len - CRC_LEN..len].copy_from_slice(&crc.to_le_bytes());
    Ok(len)
}

/// Writes a policy file into `out` and checks it with [`decode`]; returns its length.
pub fn encode_into(
    header: &PolicyHeader,
    params: &[f32],
    out: &mut [u8],
) -> Result<usize, EncodeError> {
    let len = encode_unchecked_into(header, params, out)?;
    decode(&out[..len]).map_err(EncodeError::Invalid)?;
    Ok(len)
}

/// A policy file without checking its contents (tests, fuzz seeds).
#[cfg(feature = "alloc")]
pub fn encode_unchecked(
    header: &PolicyHeader,
    params: &[f32],
) -> Result<alloc::vec::Vec<u8>, EncodeError> {
    let mut out = alloc::vec![0u8; encoded_len(header, params)];
    let len = encode_unchecked_into(header, params, &mut out)?;
    out.truncate(len);
    Ok(out)
}

/// A checked policy file: what the trainer writes and `controller policy init` writes.
#[cfg(feature = "alloc")]
pub fn encode(header: &PolicyHeader, params: &[f32]) -> Result<alloc::vec::Vec<u8>, EncodeError> {
    let out = encode_unchecked(header, params)?;
    decode(&out).map_err(EncodeError::Invalid)?;
    Ok(out)
}

/// Longest reason a [`PolicyAck`] carries [bytes of UTF-8].
pub const ACK_REASON_LEN: usize = 240;

/// [`PolicyAck::outcome`]: the policy is active from `at_step` on.
pub const ACK_ACCEPTED: u32 = 1;
/// [`PolicyAck::outcome`]: the policy was refused; the old one keeps running.
pub const ACK_REJECTED: u32 = 2;

/// The controller's answer to a pushed policy file (`<prefix>/policy` request-response).
#[derive(Debug, Clone, Copy, PartialEq)]
#[cfg_attr(feature = "ipc", derive(ZeroCopySend))]
#[cfg_attr(feature = "ipc", type_name("ttfs::PolicyAck"))]
#[repr(C)]
pub struct PolicyAck {
    /// Accepted: the first step computed with the new policy. Rejected: the next step the
    /// controller computes (with the old policy).
    pub at_step: u64,
    /// The pushed file's CRC-32 (its policy hash); 0 if the file was too broken to tell.
    pub hash: u32,
    /// [`ACK_ACCEPTED`] or [`ACK_REJECTED`].
    pub outcome: u32,
    /// [`Role::code`] of the slot, 0 when unknown.
    pub role: u32,
    /// Bytes of `reason` in use.
    pub reason_len: u32,
    /// Why it was rejected (UTF-8, truncated to [`ACK_REASON_LEN`] bytes); empty when accepted.
    pub reason: [u8; ACK_REASON_LEN],
}

const _: () = assert!(core::mem::size_of::<PolicyAck>() == 8 + 4 * 4 + ACK_REASON_LEN);

impl PolicyAck {
    /// An acceptance of `role` policy `hash`, active from `at_step`.
    pub fn accepted(at_step: u64, role: Role, hash: u32) -> PolicyAck {
        PolicyAck {
            at_step,
            hash,
            outcome: ACK_ACCEPTED,
            role: role.code() as u32,
            reason_len: 0,
            reason: [0; ACK_REASON_LEN],
        }
    }

    /// A rejection with `reason` (cut at a character boundary to fit).
    pub fn rejected(at_step: u64, role: Option<Role>, hash: u32, reason: &str) -> PolicyAck {
        let mut n = reason.len().min(ACK_REASON_LEN);
        while !reason.is_char_boundary(n) {
            n -= 1;
        }
        let mut r = [0u8; ACK_REASON_LEN];
        r[..n].copy_from_slice(&reason.as_bytes()[..n]);
        PolicyAck {
            at_step,
            hash,
            outcome: ACK_REJECTED,
            role: role.map_or(0, |r| r.code() as u32),
            reason_len: n as u32,
            reason: r,
        }
    }

    /// True when the policy was accepted.
    pub fn is_accepted(&self) -> bool {
        self.outcome == ACK_ACCEPTED
    }

    /// The reason text (empty when accepted).
    pub fn reason(&self) -> &str {
        let n = (self.reason_len as usize).min(ACK_REASON_LEN);
        core::str::from_utf8(&self.reason[..n]).unwrap_or("(reason is not UTF-8)")
    }

    /// The slot's role, if known.
    pub fn role(&self) -> Option<Role> {
        u8::try_from(self.role).ok().and_then(Role::from_code)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use alloc::string::ToString;
    use alloc::vec::Vec;

    /// Deterministic small weights in [-0.1, 0.1].
    fn weights(n: usize, seed: u64) -> Vec<f32> {
        let mut x = seed
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (0..n)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.2
            })
            .collect()
    }

    fn header(role: Role, hidden: &[usize]) -> PolicyHeader {
        let (o, a) = (role.obs_dim(), role.act_dim());
        let lim = role.action_limit() / 2.0;
        PolicyHeader::mlp(
            role,
            hidden,
            Activation::Relu,
            (&alloc::vec![-1.0; o], &alloc::vec![2.0; o]),
            (&alloc::vec![-lim; a], &alloc::vec![lim; a]),
            Provenance {
                trainer_version: heapless::String::try_from("test 1").unwrap(),
                config_hash: 0xabcd,
                seed: 7,
                steps: 1000,
                plant_params_hash: 0x1234,
            },
        )
        .unwrap()
    }

    fn file(role: Role, hidden: &[usize]) -> Vec<u8> {
        let h = header(role, hidden);
        encode(&h, &weights(h.param_count(), 1)).unwrap()
    }

    /// Encodes without checks, for files that must be refused.
    fn bad(h: &PolicyHeader, w: &[f32]) -> Vec<u8> {
        encode_unchecked(h, w).unwrap()
    }

    /// Rewrites the CRC after a deliberate edit, so the check under test is the one that fires.
    fn recrc(mut b: Vec<u8>) -> Vec<u8> {
        let n = b.len();
        let c = crc32(&b[..n - 4]);
        b[n - 4..].copy_from_slice(&c.to_le_bytes());
        b
    }

    fn refusal(b: &[u8]) -> String {
        decode(b).unwrap_err().to_string()
    }

    use alloc::string::String;

    #[test]
    fn a_file_round_trips_header_and_weights_and_its_crc_is_its_hash() {
        let h = header(Role::Satellite, &[256, 256]);
        let w = weights(h.param_count(), 3);
        let b = encode(&h, &w).unwrap();
        assert_eq!(b.len(), encoded_len(&h, &w));
        let v = decode(&b).unwrap();
        assert_eq!(v.role(), Role::Satellite);
        assert_eq!(v.header(), &h);
        assert_eq!(v.params().collect::<Vec<_>>(), w);
        assert_eq!(
            v.hash(),
            u32::from_le_bytes(b[b.len() - 4..].try_into().unwrap())
        );
        assert_eq!(v.param_count(), Role::Satellite.param_capacity());
        let shapes: Vec<_> = v.layers().collect();
        assert_eq!(
            shapes,
            [
                (36, 256, Activation::Relu),
                (256, 256, Activation::Relu),
                (256, 6, Activation::Tanh)
            ]
        );
        // The no-alloc writer gives the same bytes.
        let mut buf = alloc::vec![0u8; b.len()];
        assert_eq!(encode_into(&h, &w, &mut buf).unwrap(), b.len());
        assert_eq!(buf, b);
        let mut small = alloc::vec![0u8; 100];
        assert!(matches!(
            encode_into(&h, &w, &mut small),
            Err(EncodeError::BufferTooSmall { .. })
        ));
    }

    #[test]
    fn the_preamble_is_as_documented() {
        let b = file(Role::Tether, &[4]);
        assert_eq!(&b[..8], b"TTFSPOL\0");
        assert_eq!(u16::from_le_bytes([b[8], b[9]]), 2);
        assert_eq!(
            u32::from_le_bytes(b[10..14].try_into().unwrap()) as usize,
            b.len()
        );
        // Body starts with the role code (postcard u8 = one raw byte), then the layer count.
        assert_eq!(b[14], Role::Tether.code());
        assert_eq!(b[15], 2);
    }

    #[test]
    fn empty_file_is_refused() {
        assert_eq!(
            refusal(&[]),
            "policy rejected: the file is empty (0 bytes); was the export interrupted? re-export it"
        );
    }

    #[test]
    fn truncated_files_are_refused_at_every_length() {
        let b = file(Role::Tether, &[4, 4]);
        assert_eq!(
            refusal(&b[..5]),
            "policy rejected: the file is 5 bytes, shorter than the 18-byte minimum of a policy \
             file (truncated copy? copy it again)"
        );
        let n = b.len();
        assert_eq!(
            refusal(&b[..n - 100]),
            alloc::format!(
                "policy rejected: truncated, the file declares {n} bytes but has {} (interrupted \
                 copy or export? copy it again)",
                n - 100
            )
        );
        for cut in 0..n {
            assert!(
                decode(&b[..cut]).is_err(),
                "accepted a file cut at {cut} of {n}"
            );
        }
    }

    #[test]
    fn trailing_bytes_are_refused() {
        let mut b = file(Role::Tether, &[4]);
        let n = b.len();
        b.push(0);
        assert_eq!(
            refusal(&b),
            alloc::format!(
                "policy rejected: the file declares {n} bytes but has {}; extra bytes after the \
                 CRC (two files concatenated?)",
                n + 1
            )
        );
    }

    #[test]
    fn a_flipped_bit_is_refused_by_the_crc() {
        let mut b = file(Role::Satellite, &[256, 256]);
        let stored = u32::from_le_bytes(b[b.len() - 4..].try_into().unwrap());
        b[1000] ^= 0x10;
        let computed = crc32(&b[..b.len() - 4]);
        assert_eq!(
            refusal(&b),
            alloc::format!(
                "policy rejected: CRC-32 mismatch, stored {stored:08x}, computed {computed:08x}; \
                 the file is corrupt (flipped bits), copy it again"
            )
        );
    }

    #[test]
    fn no_single_bit_flip_anywhere_is_accepted() {
        let b = file(Role::Tether, &[3]);
        for byte in 0..b.len() {
            for bit in 0..8 {
                let mut c = b.clone();
                c[byte] ^= 1 << bit;
                assert!(
                    decode(&c).is_err(),
                    "accepted a flip of bit {bit} of byte {byte}"
                );
            }
        }
    }

    #[test]
    fn wrong_magic_is_refused() {
        let mut b = file(Role::Tether, &[4]);
        b[..8].copy_from_slice(b"PK\x03\x04abcd");
        assert_eq!(
            refusal(&b),
            "policy rejected: the file does not start with the policy magic \"TTFSPOL\\0\" (found \
             [50, 4b, 03, 04, 61, 62, 63, 64]); this is not a ttfs policy file"
        );
    }

    #[test]
    fn future_and_zero_versions_are_refused() {
        let mut b = file(Role::Tether, &[4]);
        b[8..10].copy_from_slice(&3u16.to_le_bytes());
        let b = recrc(b);
        assert_eq!(
            refusal(&b),
            "policy rejected: format version 3 is newer than this controller reads (version 2); \
             update the controller or export with a matching trainer"
        );
        let mut b = b;
        b[8..10].copy_from_slice(&0u16.to_le_bytes());
        assert_eq!(
            refusal(&recrc(b)),
            "policy rejected: format version 0 does not exist (this controller reads version 2); \
             the file is corrupt"
        );
    }

    #[test]
    fn an_absurd_declared_length_is_refused() {
        let mut b = file(Role::Tether, &[4]);
        b[10..14].copy_from_slice(&u32::MAX.to_le_bytes());
        assert!(refusal(&b)
            .starts_with("policy rejected: the file declares 4294967295 bytes, more than"));
    }

    #[test]
    fn wrong_role_is_refused() {
        let b = file(Role::Satellite, &[8]);
        assert_eq!(
            decode_for(&b, Role::Tether).unwrap_err().to_string(),
            "policy rejected: this is a satellite policy, the tether slot needs a tether policy \
             (swapped the two files?)"
        );
        assert!(decode_for(&b, Role::Satellite).is_ok());
        let mut h = header(Role::Tether, &[4]);
        h.role = 9;
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: role code 9 is neither tether (1) nor satellite (2)"
        );
    }

    #[test]
    fn wrong_layer_sizes_are_refused() {
        // A satellite-sized input on a tether policy.
        let mut h = header(Role::Tether, &[8]);
        h.layers[0].inputs = 36;
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: layer 0 takes 36 inputs, the tether observation has 18 (trained for \
             another observation? re-export with `trainer export`)"
        );
        // Layers that do not chain.
        let mut h = header(Role::Satellite, &[256, 256]);
        h.layers[1].outputs = 128;
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: layer 2 takes 256 inputs but layer 1 gives 128 outputs (wrong layer \
             sizes; re-export with `trainer export`)"
        );
        // Too few outputs.
        let mut h = header(Role::Satellite, &[16]);
        h.layers[1].outputs = 2;
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: the last layer gives 2 outputs, the satellite action has 6 (trained \
             for another agent? re-export with `trainer export`)"
        );
        // Header and weights disagree.
        let h = header(Role::Tether, &[8]);
        let n = h.param_count();
        assert_eq!(
            refusal(&bad(&h, &weights(n - 1, 1))),
            alloc::format!(
                "policy rejected: the layers need {n} weights ({} bytes), the file holds {} bytes \
                 of weights",
                4 * n,
                4 * (n - 1)
            )
        );
        // A zero-width layer.
        let mut h = header(Role::Tether, &[8]);
        h.layers[0].outputs = 0;
        h.layers[1].inputs = 0;
        assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
            .starts_with("policy rejected: layer 0 has zero inputs or outputs"));
    }

    #[test]
    fn over_capacity_is_refused() {
        let h = header(Role::Tether, &[256, 256, 256]);
        let n = h.param_count();
        assert_eq!(
            refusal(&bad(&h, &weights(n, 1))),
            alloc::format!(
                "policy rejected: {n} parameters, over the controller's tether capacity of {} (two \
                 hidden layers of 256); train a smaller network",
                Role::Tether.param_capacity()
            )
        );
        let h = header(Role::Tether, &[512]);
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: layer 0 is 512 wide, over the controller's capacity of 256 (train a \
             smaller network)"
        );
        let h = header(Role::Tether, &[4, 4, 4, 4]);
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: 5 linear layers, a policy has 1 to 4"
        );
        // Three hidden layers that fit the parameter budget are fine.
        assert!(decode(&file(Role::Tether, &[128, 128, 128])).is_ok());
    }

    #[test]
    fn non_finite_weights_are_refused() {
        let h = header(Role::Tether, &[8, 8]);
        let mut w = weights(h.param_count(), 1);
        // Layer 1 starts after 19 * 8 parameters; its 5th parameter.
        w[19 * 8 + 4] = f32::NAN;
        assert_eq!(
            refusal(&bad(&h, &w)),
            "policy rejected: layer 1 parameter 4 is NaN; a policy must hold finite weights only \
             (training diverged? export an earlier checkpoint)"
        );
        let mut w = weights(h.param_count(), 1);
        *w.last_mut().unwrap() = f32::NEG_INFINITY;
        assert_eq!(
            refusal(&bad(&h, &w)),
            "policy rejected: layer 2 parameter 26 is -inf; a policy must hold finite weights \
             only (training diverged? export an earlier checkpoint)"
        );
    }

    #[test]
    fn absurd_bounds_are_refused() {
        let mut h = header(Role::Tether, &[4]);
        h.obs_max[5] = h.obs_min[5];
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: observation bounds 5 are [-1, -1]; they must be finite, within \
             +-100000 and at least 0.000001 apart"
        );
        let mut h = header(Role::Tether, &[4]);
        h.obs_min[0] = f32::NAN;
        assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
            .starts_with("policy rejected: observation bounds 0 are [NaN, 2]"));
        let mut h = header(Role::Tether, &[4]);
        h.obs_max[17] = 1e9;
        assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
            .starts_with("policy rejected: observation bounds 17 are [-1, 1000000000]"));
        let mut h = header(Role::Tether, &[4]);
        h.act_max[2] = 100.0;
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: action bounds 2 are [-6, 100]; they must be finite, within +-12 and \
             min < max"
        );
        let mut h = header(Role::Satellite, &[4]);
        h.act_min[0] = 0.5;
        assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
            .starts_with("policy rejected: action bounds 0 are [0.5, 0.5]"));
        let mut h = header(Role::Satellite, &[4]);
        h.obs_min.pop();
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: obs_min has 35 values, the network needs 36"
        );
    }

    #[test]
    fn the_output_layer_must_be_tanh() {
        let mut h = header(Role::Tether, &[4]);
        h.layers[1].activation = Activation::Identity.code();
        assert_eq!(
            refusal(&bad(&h, &weights(h.param_count(), 1))),
            "policy rejected: the output layer's activation is identity, it must be tanh (actions \
             are (tanh + 1) / 2 in [0, 1])"
        );
        h.layers[0].activation = 7;
        assert!(refusal(&bad(&h, &weights(h.param_count(), 1)))
            .starts_with("policy rejected: layer 0 has activation code 7"));
    }

    #[test]
    fn a_body_that_does_not_decode_is_refused_even_with_a_good_crc() {
        let mut b = file(Role::Tether, &[4]);
        // Claim 200 layers: the list does not fit the header.
        b[15] = 200;
        assert!(refusal(&recrc(b))
            .starts_with("policy rejected: the CRC matches but the body does not decode ("));
    }

    #[test]
    fn an_ack_carries_its_reason_cut_to_fit() {
        let a = PolicyAck::accepted(12, Role::Tether, 7);
        assert!(a.is_accepted());
        assert_eq!(
            (a.at_step, a.role(), a.reason()),
            (12, Some(Role::Tether), "")
        );
        let long = "é".repeat(200);
        let r = PolicyAck::rejected(3, None, 0, &long);
        assert!(!r.is_accepted());
        assert_eq!(r.role(), None);
        assert_eq!(r.reason(), "é".repeat(ACK_REASON_LEN / 2));
    }

    #[test]
    fn pair_hash_is_zero_only_without_policies() {
        assert_eq!(pair_hash(None, None), 0);
        let a = pair_hash(Some(1), None);
        let b = pair_hash(None, Some(1));
        assert!(a != 0 && b != 0 && a != b);
        assert_ne!(pair_hash(Some(1), Some(2)), pair_hash(Some(2), Some(1)));
    }

    /// A format version 1 file (no law) of `h`'s network, as the code before version 2 wrote it.
    fn version_1_file(h: &PolicyHeader, w: &[f32]) -> Vec<u8> {
        let mut weights = Vec::new();
        for v in w {
            weights.extend_from_slice(&v.to_le_bytes());
        }
        let body = BodyInV1 {
            header: PolicyHeaderV1 {
                role: h.role,
                layers: h.layers.clone(),
                obs_min: h.obs_min.clone(),
                obs_max: h.obs_max.clone(),
                act_min: h.act_min.clone(),
                act_max: h.act_max.clone(),
                provenance: h.provenance.clone(),
            },
            weights: &weights,
        };
        let body = postcard::to_allocvec(&body).unwrap();
        let len = PREAMBLE_LEN + body.len() + CRC_LEN;
        let mut b = Vec::with_capacity(len);
        b.extend_from_slice(&MAGIC);
        b.extend_from_slice(&1u16.to_le_bytes());
        b.extend_from_slice(&(len as u32).to_le_bytes());
        b.extend_from_slice(&body);
        let crc = crc32(&b);
        b.extend_from_slice(&crc.to_le_bytes());
        b
    }

    #[test]
    fn a_version_1_file_loads_with_the_direct_law_and_the_same_weights() {
        let h = header(Role::Satellite, &[8]);
        let w = weights(h.param_count(), 3);
        let old = version_1_file(&h, &w);
        let view = decode(&old).unwrap();
        assert_eq!(view.law(), Law::Direct);
        assert_eq!(view.header(), &h);
        assert!(view.params().eq(w.iter().copied()));
        let new = encode(&h, &w).unwrap();
        assert_eq!(u16_at(&new, 8), 2);
        assert_eq!(decode(&new).unwrap().header(), &h);
    }

    #[test]
    fn gain_law_bounds_are_checked_per_output() {
        let role = Role::Satellite;
        let (o, a) = (role.obs_dim(), role.act_dim());
        let mk = |act_min: [f32; 6], act_max: [f32; 6]| {
            PolicyHeader::mlp(
                role,
                &[4],
                Activation::Relu,
                (&alloc::vec![-1.0; o], &alloc::vec![2.0; o]),
                (&act_min, &act_max),
                Provenance::default(),
            )
            .unwrap()
            .with_law(Law::Gains)
        };
        assert_eq!(a, 6);
        // kp in [0, 60], kd in [0, 20]: beyond the direct law's +-1 m/s^2, fine for gains.
        let good = mk([0.0; 6], [60.0, 20.0, 60.0, 20.0, 60.0, 20.0]);
        let b = encode(&good, &weights(good.param_count(), 1)).unwrap();
        assert_eq!(decode(&b).unwrap().law(), Law::Gains);
        // The same bounds under the direct law exceed the thrust limit.
        let mut direct = good.clone();
        direct.law = Law::Direct.code();
        assert_eq!(
            refusal(&bad(&direct, &weights(direct.param_count(), 1))),
            "policy rejected: action bounds 0 are [0, 60]; they must be finite, within +-1 and \
             min < max"
        );
        // A negative gain is positive feedback.
        let neg = mk(
            [0.0, -1.0, 0.0, 0.0, 0.0, 0.0],
            [60.0, 20.0, 60.0, 20.0, 60.0, 20.0],
        );
        assert_eq!(
            refusal(&bad(&neg, &weights(neg.param_count(), 1))),
            "policy rejected: gain-law output 1 (kd [s^-1]) has bounds [-1, 20]; they must be \
             finite, within [0, 40] and min < max (a negative gain is positive feedback)"
        );
        let mut unknown = good.clone();
        unknown.law = 7;
        assert_eq!(
            refusal(&bad(&unknown, &weights(unknown.param_count(), 1))),
            "policy rejected: output law code 7 is neither direct (0) nor gains (1); update the \
             controller or export with a matching trainer"
        );
    }

    #[test]
    fn subnormal_weights_are_refused() {
        let h = header(Role::Tether, &[4]);
        let mut w = weights(h.param_count(), 2);
        w[5] = 1.0e-40;
        assert_eq!(
            refusal(&bad(&h, &w)),
            "policy rejected: layer 0 parameter 5 is 1e-40, a subnormal float; such weights do \
             nothing but slow every step down (re-export it with `trainer export`, which writes \
             them as 0)"
        );
        w[5] = 0.0;
        assert!(decode(&bad(&h, &w)).is_ok());
    }
}
