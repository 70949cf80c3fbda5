//! Decoding a policy file: [`decode`] checks everything that can be checked without running the
//! network, needs no heap and borrows the weights from the input ([`PolicyView`]).
use serde::Deserialize;
#[cfg(test)]
use serde::Serialize;

use super::envelope::{parse_block, Envelope, SIGNATURE_BLOCK_LEN, SIGNED_VERSION};
use super::header::PolicyHeaderV1;
use super::{
    crc32, Activation, Law, PolicyError, PolicyHeader, Role, CRC_LEN, MAGIC, MAX_FILE_LEN,
    MAX_LINEAR_LAYERS, MAX_WIDTH, MIN_FILE_LEN, MIN_OBS_RANGE, OBS_BOUND_LIMIT, OLDEST_VERSION,
    PREAMBLE_LEN,
};
use super::{Observation, OBSERVATION_VERSION, SIGNED_OBSERVATION_VERSION};

/// The body as it is decoded: the header and the weights borrowed from the input.
#[derive(Deserialize)]
struct BodyIn<'a> {
    header: PolicyHeader,
    #[serde(borrow)]
    weights: &'a [u8],
}

/// The body of a format version 4 or 5 file: the header, the observation's code, the weights.
#[derive(Deserialize)]
struct BodyInV4<'a> {
    header: PolicyHeader,
    observation: u8,
    #[serde(borrow)]
    weights: &'a [u8],
}

/// The body of a format version 1 file.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
pub(super) struct BodyInV1<'a> {
    pub(super) header: PolicyHeaderV1,
    #[serde(borrow)]
    pub(super) weights: &'a [u8],
}

/// A decoded and checked policy file; borrows the weights from the file's bytes.
#[derive(Debug, Clone)]
pub struct PolicyView<'a> {
    header: PolicyHeader,
    version: u16,
    role: Role,
    weights: &'a [u8],
    crc: u32,
    /// The postcard body (header and weights), as a signature re-wraps it.
    #[cfg_attr(not(feature = "alloc"), allow(dead_code))]
    pub(super) body: &'a [u8],
    envelope: Option<Envelope<'a>>,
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

    /// What the network observes (checked on decode).
    pub fn observation(&self) -> Observation {
        Observation::from_code(self.header.observation).unwrap_or_default()
    }

    /// The policy's hash: the file's CRC-32.
    pub fn hash(&self) -> u32 {
        self.crc
    }

    /// The signature block of a signed file (format version 3), not yet verified: see
    /// [`Envelope::verify`] and [`check_trust`](super::check_trust). `None` for an unsigned
    /// file.
    pub fn envelope(&self) -> Option<&Envelope<'a>> {
        self.envelope.as_ref()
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

pub(super) fn u16_at(b: &[u8], at: usize) -> u16 {
    u16::from_le_bytes([b[at], b[at + 1]])
}

fn u32_at(b: &[u8], at: usize) -> u32 {
    u32::from_le_bytes([b[at], b[at + 1], b[at + 2], b[at + 3]])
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
        v @ OLDEST_VERSION..=SIGNED_OBSERVATION_VERSION => v,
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
    let (body, envelope) = if version == SIGNED_VERSION || version == SIGNED_OBSERVATION_VERSION {
        if len < MIN_FILE_LEN + SIGNATURE_BLOCK_LEN {
            return Err(PolicyError::NoSignatureBlock { len });
        }
        let at = len - CRC_LEN - SIGNATURE_BLOCK_LEN;
        let signed = &bytes[..at + SIGNATURE_BLOCK_LEN - super::SIGNATURE_LEN];
        let env = parse_block(&bytes[at..len - CRC_LEN], signed)?;
        (&bytes[PREAMBLE_LEN..at], Some(env))
    } else {
        (&bytes[PREAMBLE_LEN..len - CRC_LEN], None)
    };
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
    } else if version >= OBSERVATION_VERSION {
        let (v4, rest): (BodyInV4<'_>, _) = postcard::take_from_bytes(body).map_err(malformed)?;
        let mut header = v4.header;
        header.observation = v4.observation;
        (
            BodyIn {
                header,
                weights: v4.weights,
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
        body,
        envelope,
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
    let observation =
        Observation::from_code(h.observation).ok_or(PolicyError::UnknownObservation {
            code: h.observation,
        })?;
    if !observation.fits(role) {
        return Err(PolicyError::ObservationForRole { role, observation });
    }
    let inputs = observation.dim(role);
    validate_layers(h, role, inputs)?;
    validate_weights(h, role, weights)?;
    validate_bounds(h, role, inputs)?;
    Ok(role)
}

/// The layers: their count, widths and activations, chained from the observation's `inputs`
/// values to the role's action through a tanh output.
fn validate_layers(h: &PolicyHeader, role: Role, inputs: usize) -> Result<(), PolicyError> {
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
    if first != inputs {
        return Err(PolicyError::InputSize {
            role,
            expected: inputs,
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
    Ok(())
}

/// The weights: within the role's capacity, as many as the layers need, each finite and not
/// subnormal.
fn validate_weights(h: &PolicyHeader, role: Role, weights: &[u8]) -> Result<(), PolicyError> {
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
    Ok(())
}

/// The observation and action bounds: one per input and output, finite, within their limits
/// (the action's those of its law).
fn validate_bounds(h: &PolicyHeader, role: Role, inputs: usize) -> Result<(), PolicyError> {
    for (what, list, expected) in [
        ("obs_min", &h.obs_min, inputs),
        ("obs_max", &h.obs_max, inputs),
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
    Ok(())
}
