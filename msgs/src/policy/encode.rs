//! Encoding a policy file: the preamble, the postcard body (header, then the weights as a byte
//! string) and the CRC-32; [`encode_into`] and [`encode`] check the result with [`decode`].
use serde::Serialize;

use super::{
    crc32, decode, Observation, PolicyError, PolicyHeader, CRC_LEN, FORMAT_VERSION, MAGIC,
    MIN_FILE_LEN, OBSERVATION_VERSION, PREAMBLE_LEN,
};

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

/// The body: the header, the observation's code when it is not the standard one (format
/// version 4), the weights. Postcard writes a tuple's elements as a struct's fields, one after
/// another, so a standard-observation body is version 2's byte for byte.
struct BodyOut<'a> {
    header: &'a PolicyHeader,
    weights: WeightBytes<'a>,
}

impl BodyOut<'_> {
    /// Whether the body names its observation (format version 4).
    fn names_observation(&self) -> bool {
        self.header.observation != Observation::Standard.code()
    }

    /// The format version of an unsigned file of this body.
    fn version(&self) -> u16 {
        if self.names_observation() {
            OBSERVATION_VERSION
        } else {
            FORMAT_VERSION
        }
    }
}

impl Serialize for BodyOut<'_> {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        use serde::ser::SerializeTuple;
        let named = self.names_observation();
        let mut t = s.serialize_tuple(if named { 3 } else { 2 })?;
        t.serialize_element(self.header)?;
        if named {
            t.serialize_element(&self.header.observation)?;
        }
        t.serialize_element(&self.weights)?;
        t.end()
    }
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
    out[8..10].copy_from_slice(&body.version().to_le_bytes());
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
