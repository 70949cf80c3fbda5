//! Why a byte string is not an acceptable policy file: [`PolicyError`], and the message each
//! refusal gives (what was wrong, with the values, and what to do).
use super::{
    Activation, Role, CAPACITY_HIDDEN, MAX_FILE_LEN, MAX_LINEAR_LAYERS, MAX_WIDTH, MIN_FILE_LEN,
    MIN_OBS_RANGE, OBS_BOUND_LIMIT, SIGNATURE_BLOCK_LEN, SIGNED_OBSERVATION_VERSION,
    SIGNED_VERSION,
};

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
    /// A signed file (version 3) too short to hold its signature block.
    NoSignatureBlock { len: usize },
    /// A signature block's role code is neither tether nor satellite.
    UnknownSignedRole { code: u8 },
    /// The law code is neither direct nor gains.
    UnknownLaw { code: u8 },
    /// The observation code is none this code knows ([`super::Observation`]).
    UnknownObservation { code: u8 },
    /// The observation is not one a policy of the role may take (the disturbance is the
    /// satellite level's).
    ObservationForRole {
        role: Role,
        observation: super::Observation,
    },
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
            Empty
            | TooShort { .. }
            | WrongMagic { .. }
            | UnsupportedVersion { .. }
            | FutureVersion { .. }
            | TooLarge { .. }
            | Truncated { .. }
            | TrailingBytes { .. }
            | CrcMismatch { .. }
            | Malformed { .. }
            | NoSignatureBlock { .. }
            | UnknownSignedRole { .. } => self.file_message(f),
            UnknownRole { .. }
            | WrongRole { .. }
            | LayerCount { .. }
            | InputSize { .. }
            | OutputSize { .. }
            | LayerChain { .. }
            | EmptyLayer { .. }
            | LayerTooWide { .. }
            | UnknownActivation { .. }
            | OutputNotTanh { .. }
            | OverCapacity { .. } => self.shape_message(f),
            WeightCount { .. }
            | NonFiniteWeight { .. }
            | SubnormalWeight { .. }
            | BoundsLength { .. }
            | AbsurdObsBounds { .. }
            | AbsurdActionBounds { .. }
            | UnknownLaw { .. }
            | UnknownObservation { .. }
            | ObservationForRole { .. }
            | AbsurdGainBounds { .. } => self.value_message(f),
        }
    }
}

impl PolicyError {
    /// The message of a file that is not a whole policy file: its length, magic, version, CRC, body or signature block.
    fn file_message(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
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
                 versions 1 to {SIGNED_OBSERVATION_VERSION}); the file is corrupt"
            ),
            FutureVersion { found } => write!(
                f,
                "policy rejected: format version {found} is newer than this controller reads \
                 (versions 1 to {SIGNED_OBSERVATION_VERSION}); update the controller or export \
                 with a matching trainer"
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
            NoSignatureBlock { len } => write!(
                f,
                "policy rejected: a signed file (format version {SIGNED_VERSION} or \
                 {SIGNED_OBSERVATION_VERSION}) of {len} bytes \
                 cannot hold its {SIGNATURE_BLOCK_LEN}-byte signature block; the file is \
                 truncated or corrupt, copy it again"
            ),
            UnknownSignedRole { code } => write!(
                f,
                "policy rejected: the signature block's role code {code} is neither tether (1) \
                 nor satellite (2); the signer is broken, sign it again"
            ),
            _ => unreachable!("PolicyError::fmt hands file_message only its own variants"),
        }
    }

    /// The message of a network of the wrong role or shape.
    fn shape_message(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        use PolicyError::*;
        match self {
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
            InputSize {
                role,
                expected,
                found,
            } => write!(
                f,
                "policy rejected: layer 0 takes {found} inputs, the {role} observation has \
                 {expected} (trained for another observation? re-export with `trainer export`)"
            ),
            OutputSize {
                role,
                expected,
                found,
            } => write!(
                f,
                "policy rejected: the last layer gives {found} outputs, the {role} action has \
                 {expected} (trained for another agent? re-export with `trainer export`)"
            ),
            LayerChain {
                layer,
                expected,
                found,
            } => write!(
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
            OverCapacity {
                role,
                params,
                capacity,
            } => write!(
                f,
                "policy rejected: {params} parameters, over the controller's {role} capacity of \
                 {capacity} (two hidden layers of {CAPACITY_HIDDEN}); train a smaller network"
            ),
            _ => unreachable!("PolicyError::fmt hands shape_message only its own variants"),
        }
    }

    /// The message of a weight or bound value the controller refuses.
    fn value_message(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        use PolicyError::*;
        match self {
            WeightCount {
                expected,
                found_bytes,
            } => write!(
                f,
                "policy rejected: the layers need {expected} weights ({} bytes), the file holds \
                 {found_bytes} bytes of weights",
                4 * expected
            ),
            NonFiniteWeight {
                layer,
                index,
                value,
            } => write!(
                f,
                "policy rejected: layer {layer} parameter {index} is {value}; a policy must hold \
                 finite weights only (training diverged? export an earlier checkpoint)"
            ),
            SubnormalWeight {
                layer,
                index,
                value,
            } => write!(
                f,
                "policy rejected: layer {layer} parameter {index} is {value:e}, a subnormal \
                 float; such weights do nothing but slow every step down (re-export it with \
                 `trainer export`, which writes them as 0)"
            ),
            BoundsLength {
                what,
                expected,
                found,
            } => write!(
                f,
                "policy rejected: {what} has {found} values, the network needs {expected}"
            ),
            AbsurdObsBounds { index, min, max } => write!(
                f,
                "policy rejected: observation bounds {index} are [{min}, {max}]; they must be \
                 finite, within +-{OBS_BOUND_LIMIT} and at least {MIN_OBS_RANGE} apart"
            ),
            AbsurdActionBounds {
                index,
                min,
                max,
                limit,
            } => write!(
                f,
                "policy rejected: action bounds {index} are [{min}, {max}]; they must be finite, \
                 within +-{limit} and min < max"
            ),
            UnknownLaw { code } => write!(
                f,
                "policy rejected: output law code {code} is neither direct (0) nor gains (1); \
                 update the controller or export with a matching trainer"
            ),
            UnknownObservation { code } => write!(
                f,
                "policy rejected: observation code {code} is neither standard (0) nor \
                 with_disturbance (1); update the controller or export with a matching trainer"
            ),
            ObservationForRole { role, observation } => write!(
                f,
                "policy rejected: a {role} policy cannot take the {observation} observation \
                 (the filter's disturbance estimate is the satellite level's); export it with \
                 the standard observation"
            ),
            AbsurdGainBounds {
                index,
                output,
                min,
                max,
                lo,
                hi,
            } => write!(
                f,
                "policy rejected: gain-law output {index} ({output}) has bounds [{min}, {max}]; \
                 they must be finite, within [{lo}, {hi}] and min < max (a negative gain is \
                 positive feedback)"
            ),
            _ => unreachable!("PolicyError::fmt hands value_message only its own variants"),
        }
    }
}

impl core::error::Error for PolicyError {}
