//! The processor-in-the-loop link: states to a controller on a target board and its commands
//! back, over a byte stream or a packet link (the PIL firmware takes one frame in each
//! Ethernet frame).
//!
//! A frame is `COBS(postcard(payload) ++ CRC-32 LE) ++ [0]`: the zero byte ends a frame and
//! never occurs inside one, so a receiver that lost bytes (or started mid-frame) is in step
//! again at the next zero. [`Decoder`] refuses a frame whose COBS, CRC, length or payload is
//! wrong and counts each kind ([`BadFrames`]); a refused frame yields nothing, so a receiver
//! never acts on a corrupt state or command. Every state carries its step index and every
//! command the step it answers, so a reply to the wrong state is recognised too.
//!
//! No heap: frames are encoded into and decoded from fixed buffers of [`MAX_FRAME`] bytes.
use serde::{Deserialize, Serialize};

use crate::config::ControllerConfig;
use crate::{command_flags, Command, State, STATE_DIM};

/// Largest postcard payload of any [`Frame`] [bytes]: a command with the navigation filter's
/// estimate takes about 250, a controller configuration with the filter and the detector about
/// 340.
pub const MAX_PAYLOAD: usize = 400;
/// Length of the CRC-32 that follows the payload [bytes].
pub const CRC_LEN: usize = 4;
/// Largest encoded frame, delimiter included: COBS adds one byte per 254 and one at the start.
pub const MAX_FRAME: usize = cobs_max_len(MAX_PAYLOAD + CRC_LEN) + 1;
/// Room of the error text in a [`Report`] [bytes].
pub const REPORT_TEXT_LEN: usize = 120;

/// Longest COBS encoding of `n` bytes (without the delimiter).
pub const fn cobs_max_len(n: usize) -> usize {
    n + n / 254 + 1
}

/// A plant state as it crosses the link: [`State`] without the host's time stamps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StateFrame {
    /// Control step index k.
    pub step: u64,
    /// Simulated time t_k [s].
    pub t: f64,
    /// The 18 state values, as [`State::y`].
    pub y: [f64; STATE_DIM],
    /// [`crate::state_flags`] bits.
    pub flags: u32,
}

impl StateFrame {
    /// The link form of `state`.
    pub fn of(state: &State) -> StateFrame {
        StateFrame {
            step: state.step,
            t: state.t,
            y: state.y,
            flags: state.flags,
        }
    }

    /// The state it carries (time stamps zero).
    pub fn to_state(&self) -> State {
        let mut s = State::new(self.step, self.t, self.y);
        s.flags = self.flags;
        s
    }
}

/// A command as it crosses the link: the control fields of [`Command`] and what the step cost.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandFrame {
    /// The step index of the state this command answers.
    pub answers_step: u64,
    /// Reel voltages [V].
    pub nu: [f64; 3],
    /// Thrust accelerations [m/s^2].
    pub u: [f64; 6],
    /// [`crate::command_flags`] bits.
    pub flags: u32,
    /// [`Command::policy_hash`].
    pub policy_hash: u32,
    /// Instructions the control step took on the target (see the firmware for the resolution).
    pub instructions: u32,
    /// Of those, the navigation filter's (0 with the filter off).
    pub filter_instructions: u32,
    /// [`Command::estimate`] when the filter is on ([`command_flags::ESTIMATED`]).
    pub estimate: Option<[f64; STATE_DIM]>,
}

impl CommandFrame {
    /// The link form of the control fields of `command` (its estimate when it has one).
    pub fn of(command: &Command, instructions: u32, filter_instructions: u32) -> CommandFrame {
        CommandFrame {
            answers_step: command.answers_step,
            nu: command.nu,
            u: command.u,
            flags: command.flags,
            policy_hash: command.policy_hash,
            instructions,
            filter_instructions,
            estimate: command.estimated().copied(),
        }
    }

    /// Writes the control fields into `out` (time stamps untouched).
    pub fn write_into(&self, out: &mut Command) {
        out.answers_step = self.answers_step;
        out.nu = self.nu;
        out.u = self.u;
        out.flags = self.flags;
        out.policy_hash = self.policy_hash;
        match self.estimate {
            Some(e) => out.estimate = e,
            None => {
                out.estimate = [0.0; STATE_DIM];
                out.flags &= !command_flags::ESTIMATED;
            }
        }
    }
}

/// What the host asks the target between two states; each is answered by a [`Report`].
// Without a heap (the firmware has none) the configuration cannot be boxed; a request is made
// once per exchange, never per step.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Request {
    /// Report only.
    Report,
    /// Fly (true) or set aside (false) each loaded policy from the next state on, then report.
    Policies { tether: bool, satellite: bool },
    /// Configure the control core with this (mode, gains, reference, navigation filter, fault
    /// detector: a fresh core, which keeps flying the policies it flew), then report: accepted
    /// when [`Report::config_error`] is empty. The filter's gains are computed on the target,
    /// which takes a while.
    Configure(ControllerConfig),
}

/// Frames refused, by why.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct BadFrames {
    /// The COBS encoding was broken (a code byte pointing past the frame's end).
    pub cobs: u32,
    /// The CRC-32 did not match the payload.
    pub crc: u32,
    /// Too short to hold a CRC, longer than [`MAX_FRAME`], or bytes left after the payload.
    pub length: u32,
    /// The CRC matched but the payload did not decode as a [`Frame`].
    pub payload: u32,
    /// A well-formed frame of a kind this side does not take (e.g. a command sent to the
    /// target).
    pub unexpected: u32,
}

impl BadFrames {
    /// All refused frames.
    pub fn total(&self) -> u64 {
        [
            self.cobs,
            self.crc,
            self.length,
            self.payload,
            self.unexpected,
        ]
        .iter()
        .map(|&n| u64::from(n))
        .sum()
    }

    /// Counts one frame refused for `e`.
    pub fn count(&mut self, e: FrameError) {
        let n = match e {
            FrameError::Cobs => &mut self.cobs,
            FrameError::Crc => &mut self.crc,
            FrameError::Length => &mut self.length,
            FrameError::Payload => &mut self.payload,
            FrameError::Unexpected => &mut self.unexpected,
        };
        *n = n.saturating_add(1);
    }
}

/// The target's account of itself.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// States answered since boot.
    pub steps: u64,
    /// Deepest stack use since boot (painted at boot, read back now) [bytes].
    pub stack_used: u32,
    /// Stack size [bytes].
    pub stack_size: u32,
    /// Frames the target refused.
    pub bad_frames: BadFrames,
    /// Hash of the loaded tether policy (0 when none).
    pub tether_hash: u32,
    /// Hash of the loaded satellite policy (0 when none).
    pub satellite_hash: u32,
    /// [`Command::policy_hash`] of the policies flying now.
    pub policy_hash: u32,
    /// Instructions per tick of the target's step timer, measured at boot (the resolution of
    /// [`CommandFrame::instructions`]; 40 under `-icount shift=0` with a 25 MHz timer).
    pub instructions_per_tick: u32,
    /// Empty when both embedded policies loaded, else why not (the controller's own text).
    pub error: heapless::String<REPORT_TEXT_LEN>,
    /// The [`crate::config::VERSION`] of the configurations the target takes.
    pub config_version: u16,
    /// Empty unless the last [`Request::Configure`] was refused, then why: the key and its
    /// value (the core's text); the core keeps the configuration it had.
    pub config_error: heapless::String<REPORT_TEXT_LEN>,
    /// The navigation filter is on.
    pub estimator_on: bool,
    /// The fault detector is on.
    pub fault_detector_on: bool,
    /// The id ([`crate::policy::KeyId`]) of the public key the firmware checks the embedded
    /// policies' signatures with (built with `TTFS_TRUST_KEY`); `None`: it has no key and
    /// flies unsigned policies.
    pub trust_key_id: Option<[u8; 8]>,
    /// Instructions the signature checks of the embedded policies took at boot (0 without a
    /// key or policies).
    pub verify_instructions: u64,
}

/// Everything that crosses the link.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum Frame {
    /// Host to target: step this state.
    State(StateFrame),
    /// Target to host: the command answering a state.
    Command(CommandFrame),
    /// Host to target.
    Request(Request),
    /// Target to host, answering a [`Request`].
    Report(Report),
}

/// Why a received frame was refused.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FrameError {
    /// Broken COBS encoding.
    Cobs,
    /// CRC mismatch.
    Crc,
    /// Wrong length (too short, too long, or trailing bytes).
    Length,
    /// The payload is not a [`Frame`].
    Payload,
    /// A frame of a kind the receiver does not take.
    Unexpected,
}

impl core::fmt::Display for FrameError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(match self {
            FrameError::Cobs => "frame refused: broken COBS encoding (bytes lost or garbled)",
            FrameError::Crc => "frame refused: CRC mismatch (a corrupted byte)",
            FrameError::Length => {
                "frame refused: wrong length (truncated, overlong or with trailing bytes)"
            }
            FrameError::Payload => {
                "frame refused: CRC good but the payload is not a frame \
                                    (the two sides run different link versions?)"
            }
            FrameError::Unexpected => "frame refused: a kind of frame this side does not take",
        })
    }
}

impl core::error::Error for FrameError {}

/// Why a frame could not be encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncodeError;

impl core::fmt::Display for EncodeError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "frame not encoded: its payload exceeds the link's {MAX_PAYLOAD} bytes"
        )
    }
}

impl core::error::Error for EncodeError {}

/// Encodes `frame` into `out` (delimiter included); returns the length written.
pub fn encode(frame: &Frame, out: &mut [u8; MAX_FRAME]) -> Result<usize, EncodeError> {
    let mut raw = [0u8; MAX_PAYLOAD + CRC_LEN];
    let n = postcard::to_slice(frame, &mut raw[..MAX_PAYLOAD])
        .map_err(|_| EncodeError)?
        .len();
    let crc = crate::policy::crc32(&raw[..n]);
    raw[n..n + CRC_LEN].copy_from_slice(&crc.to_le_bytes());
    let len = cobs_encode(&raw[..n + CRC_LEN], &mut out[..MAX_FRAME - 1]);
    out[len] = 0;
    Ok(len + 1)
}

/// COBS-encodes `src` into `dst` (which must hold [`cobs_max_len`]`(src.len())` bytes);
/// returns the encoded length. No zero byte is written.
fn cobs_encode(src: &[u8], dst: &mut [u8]) -> usize {
    let mut code_at = 0;
    let mut w = 1;
    let mut code = 1u8;
    for &b in src {
        if b == 0 {
            dst[code_at] = code;
            code_at = w;
            w += 1;
            code = 1;
        } else {
            dst[w] = b;
            w += 1;
            code += 1;
            if code == 0xFF {
                dst[code_at] = code;
                code_at = w;
                w += 1;
                code = 1;
            }
        }
    }
    dst[code_at] = code;
    w
}

/// Decodes a COBS block (no delimiter) in place; returns the decoded length.
fn cobs_decode_in_place(buf: &mut [u8]) -> Result<usize, FrameError> {
    let n = buf.len();
    let (mut r, mut w) = (0, 0);
    while r < n {
        let code = buf[r] as usize;
        if code == 0 || r + code > n {
            return Err(FrameError::Cobs);
        }
        r += 1;
        for _ in 1..code {
            buf[w] = buf[r];
            w += 1;
            r += 1;
        }
        if code != 0xFF && r < n {
            buf[w] = 0;
            w += 1;
        }
    }
    Ok(w)
}

/// Reassembles frames from a byte stream, one byte at a time.
#[derive(Debug, Clone)]
pub struct Decoder {
    buf: [u8; MAX_FRAME],
    len: usize,
    overlong: bool,
    bad: BadFrames,
}

impl Default for Decoder {
    fn default() -> Self {
        Decoder::new()
    }
}

impl Decoder {
    pub const fn new() -> Decoder {
        Decoder {
            buf: [0; MAX_FRAME],
            len: 0,
            overlong: false,
            bad: BadFrames {
                cobs: 0,
                crc: 0,
                length: 0,
                payload: 0,
                unexpected: 0,
            },
        }
    }

    /// Takes one received byte. At a delimiter, returns the frame it ended (or why it was
    /// refused, counted in [`Decoder::bad_frames`]); `None` mid-frame and for an empty frame
    /// (a lone delimiter, which a sender may use to flush the line).
    pub fn push(&mut self, byte: u8) -> Option<Result<Frame, FrameError>> {
        if byte != 0 {
            if self.len < self.buf.len() {
                self.buf[self.len] = byte;
                self.len += 1;
            } else {
                self.overlong = true;
            }
            return None;
        }
        let (len, overlong) = (self.len, self.overlong);
        self.len = 0;
        self.overlong = false;
        if len == 0 && !overlong {
            return None;
        }
        let r = if overlong {
            Err(FrameError::Length)
        } else {
            Self::decode(&mut self.buf[..len])
        };
        if let Err(e) = r {
            self.bad.count(e);
        }
        Some(r)
    }

    fn decode(block: &mut [u8]) -> Result<Frame, FrameError> {
        let n = cobs_decode_in_place(block)?;
        if n <= CRC_LEN {
            return Err(FrameError::Length);
        }
        let (payload, crc) = block[..n].split_at(n - CRC_LEN);
        let want = u32::from_le_bytes([crc[0], crc[1], crc[2], crc[3]]);
        if crate::policy::crc32(payload) != want {
            return Err(FrameError::Crc);
        }
        match postcard::take_from_bytes::<Frame>(payload) {
            Ok((frame, [])) => Ok(frame),
            Ok(_) => Err(FrameError::Length),
            Err(_) => Err(FrameError::Payload),
        }
    }

    /// Counts a well-formed frame the caller does not take.
    pub fn count_unexpected(&mut self) {
        self.bad.count(FrameError::Unexpected);
    }

    /// Frames refused so far, by kind.
    pub fn bad_frames(&self) -> BadFrames {
        self.bad
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config;

    fn state_frame(k: u64) -> Frame {
        let mut y = [0.0; STATE_DIM];
        for (i, v) in y.iter_mut().enumerate() {
            *v = (i as f64 - 7.5) * 1.234_567_890_123 + k as f64 * 1e-9;
        }
        Frame::State(StateFrame {
            step: k,
            t: k as f64 * 0.01,
            y,
            flags: 1,
        })
    }

    /// The largest configuration: every value at its widest, the filter and the detector on.
    fn full_config() -> ControllerConfig {
        let settings = crate::estimator::EstimatorSettings::from_values([-f64::MAX; 16]);
        ControllerConfig {
            version: u16::MAX,
            mode: config::Mode::Pd,
            gains: config::Gains {
                kp1: f64::MAX,
                kd1: -0.0,
                kp2: f64::MIN_POSITIVE,
                kd2: f64::INFINITY,
            },
            reference: config::Reference {
                l0: f64::MAX,
                a: -f64::MAX,
                omega0: 1e-300,
            },
            estimator: Some(settings),
            fault_detection: Some(config::FaultDetection {
                model: settings,
                reallocation: config::Reallocation {
                    gain: f64::MAX,
                    max_shift: -f64::MAX,
                },
                latch_valves: true,
                ride: true,
            }),
        }
    }

    fn frames() -> Vec<Frame> {
        let mut error = heapless::String::new();
        error.push_str("policy rejected: x").unwrap();
        vec![
            state_frame(0),
            state_frame(u64::MAX),
            Frame::Command(CommandFrame {
                answers_step: 12,
                nu: [1.5, -12.0, 0.0],
                u: [f64::MIN_POSITIVE, -1.0, 0.25, 1e-300, -0.0, 1.0],
                flags: 3,
                policy_hash: 0xdead_beef,
                instructions: 33_000,
                filter_instructions: 0,
                estimate: None,
            }),
            Frame::Command(CommandFrame {
                answers_step: u64::MAX,
                nu: [f64::MAX; 3],
                u: [-f64::MAX; 6],
                flags: u32::MAX,
                policy_hash: u32::MAX,
                instructions: u32::MAX,
                filter_instructions: u32::MAX,
                estimate: Some([-f64::MAX; STATE_DIM]),
            }),
            Frame::Request(Request::Configure(full_config())),
            Frame::Request(Request::Configure(ControllerConfig {
                mode: config::Mode::None,
                estimator: None,
                fault_detection: None,
                ..full_config()
            })),
            Frame::Request(Request::Report),
            Frame::Request(Request::Policies {
                tether: true,
                satellite: false,
            }),
            Frame::Report(Report {
                steps: 2000,
                stack_used: 4096,
                stack_size: 131072,
                bad_frames: BadFrames {
                    cobs: 1,
                    crc: 2,
                    length: 3,
                    payload: 4,
                    unexpected: 5,
                },
                tether_hash: 1,
                satellite_hash: 2,
                policy_hash: 3,
                instructions_per_tick: 40,
                error: error.clone(),
                config_version: u16::MAX,
                config_error: error,
                estimator_on: true,
                fault_detector_on: true,
                trust_key_id: Some([0xff; 8]),
                verify_instructions: u64::MAX,
            }),
        ]
    }

    fn wire(f: &Frame) -> Vec<u8> {
        let mut out = [0u8; MAX_FRAME];
        let n = encode(f, &mut out).unwrap();
        out[..n].to_vec()
    }

    fn feed(d: &mut Decoder, bytes: &[u8]) -> Vec<Result<Frame, FrameError>> {
        bytes.iter().filter_map(|&b| d.push(b)).collect()
    }

    #[test]
    fn every_frame_round_trips_and_holds_no_zero_but_its_delimiter() {
        let mut d = Decoder::new();
        for f in frames() {
            let w = wire(&f);
            assert!(w.len() <= MAX_FRAME);
            assert_eq!(w.iter().position(|&b| b == 0), Some(w.len() - 1));
            assert_eq!(feed(&mut d, &w), vec![Ok(f)]);
        }
        assert_eq!(d.bad_frames(), BadFrames::default());
    }

    #[test]
    fn cobs_round_trips_runs_of_zeros_and_of_254_non_zeros() {
        for src in [
            vec![],
            vec![0],
            vec![0, 0, 0],
            vec![7; 253],
            vec![7; 254],
            vec![7; 255],
            (0..600).map(|i| (i % 7) as u8).collect(),
        ] {
            let mut enc = vec![0u8; cobs_max_len(src.len())];
            let n = cobs_encode(&src, &mut enc);
            assert!(!enc[..n].contains(&0));
            enc.truncate(n);
            let m = cobs_decode_in_place(&mut enc).unwrap();
            assert_eq!(&enc[..m], &src[..]);
        }
    }

    #[test]
    fn no_single_flipped_bit_is_taken_for_a_frame() {
        for f in frames() {
            let w = wire(&f);
            for bit in 0..(w.len() - 1) * 8 {
                let mut bad = w.clone();
                bad[bit / 8] ^= 1 << (bit % 8);
                let mut d = Decoder::new();
                let got = feed(&mut d, &bad);
                assert!(got.iter().all(Result::is_err), "bit {bit}: {got:?}");
                assert!(!got.is_empty());
                assert_eq!(d.bad_frames().total(), got.len() as u64);
            }
        }
    }

    #[test]
    fn a_truncated_frame_is_refused_as_such() {
        let w = wire(&state_frame(5));
        let mut d = Decoder::new();
        for cut in 1..w.len() - 1 {
            let mut t = w[..w.len() - 1 - cut].to_vec();
            t.push(0);
            let got = feed(&mut d, &t);
            assert!(
                matches!(
                    got.as_slice(),
                    [Err(FrameError::Cobs | FrameError::Crc | FrameError::Length)]
                ),
                "cut {cut}: {got:?}"
            );
        }
        let b = d.bad_frames();
        assert_eq!(b.total(), (w.len() - 2) as u64);
        assert_eq!(b.cobs + b.crc + b.length, b.total() as u32, "{b:?}");
    }

    #[test]
    fn the_decoder_resynchronises_after_garbage() {
        let good = wire(&state_frame(9));
        let mut d = Decoder::new();
        // Garbage that ends the frame it started, then a good frame.
        let mut stream: Vec<u8> = (1..=200u8).chain([0]).collect();
        stream.extend_from_slice(&good);
        // Garbage glued to the front of a frame spoils that frame only.
        stream.extend_from_slice(&[3, 1, 4]);
        stream.extend_from_slice(&good);
        stream.extend_from_slice(&good);
        // An overlong run without a delimiter.
        stream.extend(std::iter::repeat_n(0x55, 3 * MAX_FRAME));
        stream.push(0);
        stream.extend_from_slice(&good);
        let got = feed(&mut d, &stream);
        let ok: Vec<usize> = (0..got.len()).filter(|&i| got[i].is_ok()).collect();
        assert_eq!(ok, vec![1, 3, 5], "{got:?}");
        assert!(got.iter().flatten().all(|f| *f == state_frame(9)));
        assert_eq!(d.bad_frames().total(), 3);
        assert_eq!(got.len(), 6);
        assert_eq!(d.bad_frames().length, 1);
    }

    #[test]
    fn state_and_command_frames_carry_the_messages_fields() {
        let mut s = State::new(42, 0.42, [3.0; STATE_DIM]);
        s.flags = crate::state_flags::FINAL;
        s.published_ns = 99;
        let back = StateFrame::of(&s).to_state();
        assert_eq!(back.step, 42);
        assert_eq!(back.y, s.y);
        assert_eq!(back.flags, s.flags);
        assert_eq!(back.published_ns, 0);
        let mut c = Command::ZERO;
        c.answers_step = 42;
        c.nu = [1.0, 2.0, 3.0];
        c.u[4] = -0.5;
        c.flags = 1;
        c.policy_hash = 7;
        c.compute_ns = 5;
        let mut out = Command::ZERO;
        CommandFrame::of(&c, 10, 0).write_into(&mut out);
        assert_eq!(out.compute_ns, 0);
        out.compute_ns = 5;
        assert_eq!(out, c);
        // With the filter's estimate.
        c.flags |= command_flags::ESTIMATED;
        c.estimate[17] = 0.25;
        let f = CommandFrame::of(&c, 10, 4);
        assert_eq!(f.estimate.unwrap()[17], 0.25);
        f.write_into(&mut out);
        assert_eq!(out.estimate, c.estimate);
        assert_eq!(out.estimated(), Some(&c.estimate));
    }

    #[test]
    fn error_texts_say_what_was_wrong() {
        assert_eq!(
            FrameError::Crc.to_string(),
            "frame refused: CRC mismatch (a corrupted byte)"
        );
        assert_eq!(
            EncodeError.to_string(),
            "frame not encoded: its payload exceeds the link's 400 bytes"
        );
    }
}
