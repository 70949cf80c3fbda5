//! What crosses the link: a state or a command in its `msgs` postcard encoding
//! ([`msgs::frame::StateFrame`], [`msgs::frame::CommandFrame`]) inside an envelope with the run
//! prefix, the sender and its sequence number, sealed with the run's tag ([`crate::auth`]);
//! the zenoh key expressions of a run and the encoding every payload declares. The layout, byte
//! by byte, for a client written without this crate: docs/link-wire.md.
use msgs::frame::{CommandFrame, StateFrame};
use serde::{Deserialize, Serialize};

use crate::auth::{Kind, Seal};

/// The key of `what` in the run `prefix` (`ttfs/<prefix>/<what>`).
pub fn key(prefix: &str, what: &str) -> String {
    format!("ttfs/{prefix}/{what}")
}

/// States, plant side to controller side.
pub const STATE: &str = "state";
/// Commands, controller side to plant side.
pub const COMMAND: &str = "command";
/// Liveliness token of the plant's gateway: a run to join.
pub const PLANT_GATEWAY: &str = "plant-gateway";
/// Liveliness token of the controller's gateway once its controller is connected.
pub const CONTROLLER_GATEWAY: &str = "controller-gateway";
/// Policy files (queries), plant side to controller side, answered with a [`PolicyReply`].
pub const POLICY: &str = "policy";

/// The key (its last chunk) an envelope of `kind` travels on: a policy push and its reply
/// are the query and the answer on [`POLICY`].
pub fn topic(kind: Kind) -> &'static str {
    match kind {
        Kind::State => STATE,
        Kind::Command => COMMAND,
        Kind::PolicyPush | Kind::PolicyReply => POLICY,
    }
}

/// The zenoh encoding every payload of `kind` declares: `application/octet-stream` (postcard
/// has no media type of its own) with the schema [`Kind::label`], `ttfs-link/1/<kind>`,
/// naming the envelope and the version of its layout.
pub fn encoding(kind: Kind) -> zenoh::bytes::Encoding {
    zenoh::bytes::Encoding::APPLICATION_OCTET_STREAM.with_schema(kind.label())
}

/// The run prefix in a key `ttfs/<prefix>/<what>`.
pub fn prefix_of(key: &str, what: &str) -> Option<String> {
    let rest = key.strip_prefix("ttfs/")?;
    let p = rest.strip_suffix(what)?.strip_suffix('/')?;
    msgs::ipc::check_prefix(p).ok()?;
    Some(p.to_string())
}

/// One state on the wire.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StateMsg {
    /// The run prefix on the plant's host.
    pub prefix: String,
    /// The sending gateway (a number drawn at its start: a restarted gateway is a new sender).
    pub sender: u64,
    /// 0, 1, 2, ... per sender: a gap is a message lost on the link.
    pub seq: u64,
    /// The plant's publication time on its own host's clock [ns], echoed back in
    /// [`CommandMsg::state_published_ns`].
    pub published_ns: u64,
    /// The plant published this step's state again (a lockstep plant does after 100 ms without
    /// an answer): the step was sent before, under an earlier `seq`.
    pub republished: bool,
    pub frame: StateFrame,
}

/// One command on the wire, with what the controller's host measured about it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandMsg {
    pub prefix: String,
    pub sender: u64,
    pub seq: u64,
    /// [`StateMsg::published_ns`] of the state answered.
    pub state_published_ns: u64,
    /// From the state's arrival at the controller's gateway to this command's departure [ns]
    /// (the controller's host clock; a duration, so it means the same on both hosts).
    pub held_ns: u64,
    /// From the state's arrival to the controller taking it [ns].
    pub received_after_ns: u64,
    /// From the state's arrival to the controller publishing this command [ns].
    pub published_after_ns: u64,
    /// The control step's compute time [ns].
    pub compute_ns: u64,
    /// States the controller's gateway found missing so far (gaps in their sequence numbers).
    pub states_lost: u64,
    pub frame: CommandFrame,
}

/// A policy file pushed across the link, in an envelope as states and commands are: a push
/// replayed from the wire is refused by its number.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyPush {
    pub prefix: String,
    pub sender: u64,
    pub seq: u64,
    /// The policy file's bytes.
    pub file: Vec<u8>,
}

/// The controller's answer to a policy file pushed across the link: the
/// [`msgs::ipc::swap::PolicyAck`] fields, or why no answer came.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyReply {
    /// [`PolicyPush::seq`] of the push answered (a reply to another push is not this one's).
    pub push_seq: u64,
    pub at_step: u64,
    pub hash: u32,
    pub outcome: u32,
    pub role: u32,
    pub reason: String,
}

/// The envelope of every state and command on the link.
pub trait Envelope: for<'a> Deserialize<'a> {
    /// The run prefix on the plant's host.
    fn prefix(&self) -> &str;
    /// The sending gateway.
    fn sender(&self) -> u64;
    /// Its sequence number.
    fn seq(&self) -> u64;
}

macro_rules! envelope {
    ($t:ty) => {
        impl Envelope for $t {
            fn prefix(&self) -> &str {
                &self.prefix
            }
            fn sender(&self) -> u64 {
                self.sender
            }
            fn seq(&self) -> u64 {
                self.seq
            }
        }
    };
}
envelope!(StateMsg);
envelope!(CommandMsg);
envelope!(PolicyPush);

/// What a subscriber of the link takes in: the run it belongs to, each sender's sequence
/// numbers, and the messages dropped: another run's or no message of the link at all
/// ([`Inbox::foreign`]), or without the run's tag ([`Inbox::unauthenticated`]).
#[derive(Debug)]
pub struct Inbox {
    pub seq: SeqGaps,
    pub foreign: u64,
    /// Envelopes whose tag is missing or not the run's ([`crate::auth::Seal::open`]): dropped.
    pub unauthenticated: u64,
    seal: Seal,
    kind: Kind,
}

/// The zenoh subscriber of one key of the link.
pub type Sub =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

impl Inbox {
    /// An inbox of envelopes of `kind`, opened with `seal`.
    pub fn new(seal: Seal, kind: Kind) -> Inbox {
        Inbox {
            seq: SeqGaps::default(),
            foreign: 0,
            unauthenticated: 0,
            seal,
            kind,
        }
    }

    /// Waits up to `wait` for the next message of run `prefix` on `sub` (`what` names it for
    /// the error): `None` when none came, or what came was not a new message of this run
    /// ([`Inbox::take`]); else the message and its arrival on this host's monotonic clock [ns].
    pub fn next<T: Envelope>(
        &mut self,
        sub: &Sub,
        what: &str,
        prefix: &str,
        wait: std::time::Duration,
    ) -> Result<Option<(T, u64)>, crate::GatewayError> {
        let sample = match sub.recv_timeout(wait) {
            Ok(Some(s)) => s,
            Ok(None) => return Ok(None),
            Err(e) => {
                return Err(crate::GatewayError::Zenoh {
                    what: format!("receive {what}"),
                    detail: e.to_string(),
                })
            }
        };
        let arrived_ns = msgs::ipc::clock::monotonic_ns();
        Ok(self
            .take(&sample.payload().to_bytes(), prefix)
            .map(|m| (m, arrived_ns)))
    }

    /// The message of run `prefix` in `bytes` taken off the link, if it is one: its tag is the
    /// run's (else counted in [`Inbox::unauthenticated`]), it decodes and names the run (else
    /// counted in [`Inbox::foreign`]), and its sender has not had its number yet
    /// ([`SeqGaps::see`]).
    pub fn take<T: Envelope>(&mut self, bytes: &[u8], prefix: &str) -> Option<T> {
        let Some(body) = self.seal.open(self.kind, bytes) else {
            if self.unauthenticated == 0 {
                eprintln!(
                    "ttfs-gateway: dropped a {} without this run's tag (the peer has another \
                     --link-key, none, or is no gateway of this link); such messages are \
                     counted, never published",
                    self.kind.noun()
                );
            }
            self.unauthenticated += 1;
            return None;
        };
        let Some(msg) = decode::<T>(body) else {
            self.foreign += 1;
            return None;
        };
        if msg.prefix() != prefix {
            self.foreign += 1;
            return None;
        }
        self.seq.see(msg.sender(), msg.seq()).then_some(msg)
    }
}

/// postcard bytes of `v`.
pub fn encode<T: Serialize>(v: &T) -> Vec<u8> {
    postcard::to_stdvec(v).expect("the wire messages always serialise")
}

/// `T` from postcard bytes, `None` when they are not one.
pub fn decode<T: for<'a> Deserialize<'a>>(b: &[u8]) -> Option<T> {
    postcard::from_bytes(b).ok()
}

/// The senders whose sequence numbers an [`Inbox`] remembers; past that, the one heard from
/// least recently is forgotten (a gateway restarted that often within a run is long gone).
pub const MAX_SENDERS: usize = 16;

/// How far behind a sender's highest number a message may come and still be taken, once.
pub const WINDOW: u64 = 64;

/// One sender's numbers: the highest seen and which of the [`WINDOW`] below it came.
#[derive(Debug, Clone, Copy)]
struct Window {
    top: u64,
    /// Bit i: number `top - i` came.
    seen: u64,
    /// When it was last heard from ([`SeqGaps`]'s count of messages taken).
    heard: u64,
}

/// Each sender's sequence numbers, in a window per sender: a number is taken once, a number
/// more than [`WINDOW`] below the sender's highest is refused, and a gap is counted as lost
/// until its message comes late. One sender's numbers never affect another's, so no message
/// under another sender id (an earlier incarnation's, or anyone's on an `--insecure` link) can
/// make the live sender's messages look old.
#[derive(Debug, Default, Clone)]
pub struct SeqGaps {
    windows: std::collections::BTreeMap<u64, Window>,
    taken: u64,
    /// Messages missing between two received ones (less those that came late).
    pub lost: u64,
    /// Messages refused as replays: a number already taken from its sender, or more than
    /// [`WINDOW`] below its highest.
    pub out_of_order: u64,
    /// Senders seen (a restarted gateway is a new one).
    pub senders: u64,
}

impl SeqGaps {
    /// Records message `seq` of `sender`; true when it is new (not a replay).
    pub fn see(&mut self, sender: u64, seq: u64) -> bool {
        self.taken += 1;
        let heard = self.taken;
        let Some(w) = self.windows.get_mut(&sender) else {
            // A sender's first message may not be its number 0 (joined late): what came
            // before is not this link's loss.
            self.senders += 1;
            if self.windows.len() >= MAX_SENDERS {
                if let Some(old) = self.windows.iter().min_by_key(|(_, w)| w.heard) {
                    let old = *old.0;
                    self.windows.remove(&old);
                }
            }
            self.windows.insert(
                sender,
                Window {
                    top: seq,
                    seen: 1,
                    heard,
                },
            );
            return true;
        };
        if seq > w.top {
            let d = seq - w.top;
            self.lost += d - 1;
            w.seen = if d >= WINDOW { 1 } else { (w.seen << d) | 1 };
            w.top = seq;
        } else {
            let d = w.top - seq;
            if d >= WINDOW || w.seen & (1 << d) != 0 {
                self.out_of_order += 1;
                return false;
            }
            // Counted lost when a later one came; it came after all.
            w.seen |= 1 << d;
            self.lost = self.lost.saturating_sub(1);
        }
        w.heard = heard;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_state_crosses_in_its_msgs_encoding_with_prefix_and_step() {
        let mut s = msgs::State::new(42, 0.42, [1.5; msgs::STATE_DIM]);
        s.flags = msgs::state_flags::FINAL;
        let m = StateMsg {
            prefix: "ttfs-run1".into(),
            sender: 7,
            seq: 3,
            published_ns: 99,
            republished: false,
            frame: StateFrame::of(&s),
        };
        let b = encode(&m);
        let back: StateMsg = decode(&b).unwrap();
        assert_eq!(back, m);
        assert_eq!(back.frame.to_state().step, 42);
        // The frame inside is the msgs encoding itself.
        let inner = postcard::to_stdvec(&StateFrame::of(&s)).unwrap();
        assert!(b.windows(inner.len()).any(|w| w == inner.as_slice()));
        assert!(decode::<StateMsg>(&b[..b.len() - 3]).is_none());
    }

    /// The worked example of docs/link-wire.md: (the secret, the `field: value` notes of its
    /// lines, its bytes).
    fn documented_state() -> ([u8; 32], Vec<(String, String)>, Vec<u8>) {
        let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../docs/link-wire.md");
        let doc = std::fs::read_to_string(path).unwrap();
        let block = doc
            .split("<!-- state example -->\n```text\n")
            .nth(1)
            .and_then(|b| b.split("```").next())
            .unwrap_or_else(|| panic!("{path} has no block after <!-- state example -->"));
        let hex = |h: &str| -> Vec<u8> {
            h.split_whitespace()
                .map(|b| u8::from_str_radix(b, 16).unwrap_or_else(|_| panic!("{b:?} in {path}")))
                .collect()
        };
        let (mut secret, mut notes, mut bytes) = (None, Vec::new(), Vec::new());
        for line in block.lines() {
            if let Some(s) = line.strip_prefix("secret ") {
                let s: Vec<u8> = (0..32)
                    .map(|i| u8::from_str_radix(&s[2 * i..2 * i + 2], 16).unwrap())
                    .collect();
                secret = Some(s.try_into().unwrap());
                continue;
            }
            let (h, note) = line.split_once("  ").unwrap_or((line, ""));
            bytes.extend(hex(h));
            if let Some((field, value)) = note.trim().split_once(": ") {
                notes.push((field.to_string(), value.to_string()));
            }
        }
        (secret.expect("a secret line"), notes, bytes)
    }

    #[test]
    fn the_documents_state_is_what_the_encoder_writes_and_its_tag_the_runs() {
        let (secret, notes, bytes) = documented_state();
        let get = |name: &str| {
            notes
                .iter()
                .find(|(f, _)| f == name)
                .map(|(_, v)| v.as_str())
                .unwrap_or_else(|| panic!("the example states no {name}"))
        };
        let num = |name: &str| get(name).parse::<u64>().unwrap();
        let mut y = [0.0; msgs::STATE_DIM];
        for (i, v) in y.iter_mut().enumerate() {
            *v = get(&format!("y[{i}]")).parse().unwrap();
        }
        let prefix = get("prefix").trim_matches('"').to_string();
        let msg = StateMsg {
            prefix: prefix.clone(),
            sender: num("sender"),
            seq: num("seq"),
            published_ns: num("published_ns"),
            republished: get("republished").parse().unwrap(),
            frame: StateFrame {
                step: num("step"),
                t: get("t").parse().unwrap(),
                y,
                flags: get("flags").parse().unwrap(),
            },
        };
        let key = crate::auth::LinkKey::from_bytes(secret);
        let seal = Seal::Keyed(key.for_run(&prefix));
        let ours = seal.seal(Kind::State, encode(&msg));
        let hex = |b: &[u8]| b.iter().map(|x| format!("{x:02x}")).collect::<String>();
        assert_eq!(
            hex(&bytes),
            hex(&ours),
            "docs/link-wire.md's example is not what the encoder writes for its values"
        );
        let mut inbox = Inbox::new(seal, Kind::State);
        assert_eq!(inbox.take::<StateMsg>(&bytes, &prefix), Some(msg));
        assert_eq!(
            encoding(Kind::State).to_string(),
            "application/octet-stream;ttfs-link/1/state"
        );
    }

    #[test]
    fn gaps_in_a_senders_numbers_are_counted_and_a_new_sender_starts_afresh() {
        let mut g = SeqGaps::default();
        for n in [5, 6, 9, 10] {
            assert!(g.see(1, n));
        }
        assert!(!g.see(1, 10));
        assert!(g.see(2, 0));
        assert!(g.see(2, 2));
        assert_eq!((g.lost, g.out_of_order, g.senders), (3, 1, 2));
    }

    #[test]
    fn one_senders_numbers_never_make_anothers_look_old_and_a_late_one_is_taken_once() {
        let mut g = SeqGaps::default();
        assert!(g.see(1, 0));
        // Another sender at the top of the range: sender 1 carries on.
        assert!(g.see(2, u64::MAX));
        for n in 1..5 {
            assert!(g.see(1, n));
        }
        assert!(g.see(1, 7));
        assert_eq!(g.lost, 2);
        assert!(g.see(1, 6), "a late message within the window is taken");
        assert!(!g.see(1, 6), "once");
        assert_eq!((g.lost, g.out_of_order), (1, 1));
        assert!(g.see(1, 7 + WINDOW));
        assert!(
            !g.see(1, 7),
            "more than the window below the highest: refused"
        );
        // A flood of senders forgets the one heard from least recently, not the live one.
        for s in 100..100 + 3 * MAX_SENDERS as u64 {
            assert!(g.see(s, 0));
            assert!(g.see(1, 8 + WINDOW + s));
        }
        assert!(!g.see(1, 8 + WINDOW + 100), "the live sender is remembered");
    }

    fn command(sender: u64, seq: u64) -> CommandMsg {
        CommandMsg {
            prefix: "ttfs-run1".into(),
            sender,
            seq,
            state_published_ns: 0,
            held_ns: 0,
            received_after_ns: 0,
            published_after_ns: 0,
            compute_ns: 0,
            states_lost: 0,
            frame: CommandFrame::of(&msgs::Command::ZERO, 0, 0),
        }
    }

    #[test]
    fn a_command_without_the_runs_tag_is_dropped_and_cannot_lock_out_the_real_peer() {
        let key = crate::auth::LinkKey::generate().unwrap();
        let seal = Seal::Keyed(key.for_run("ttfs-run1"));
        let mut inbox = Inbox::new(seal.clone(), Kind::Command);
        let real = 0x5eed;
        // The attack: the real sender's id and the highest number, untagged, tagged under
        // another secret or another run's key, or a real peer's state sent back as a command.
        let forged = encode(&command(real, u64::MAX));
        let other = Seal::Keyed(
            crate::auth::LinkKey::generate()
                .unwrap()
                .for_run("ttfs-run1"),
        );
        let other_run = Seal::Keyed(key.for_run("ttfs-run2"));
        for bytes in [
            forged.clone(),
            other.seal(Kind::Command, forged.clone()),
            other_run.seal(Kind::Command, forged.clone()),
            seal.seal(Kind::State, forged.clone()),
        ] {
            assert_eq!(inbox.take::<CommandMsg>(&bytes, "ttfs-run1"), None);
        }
        assert_eq!((inbox.unauthenticated, inbox.foreign), (4, 0));
        // The real peer's commands are all taken, and a replay of one is not.
        for n in 0..3 {
            let b = seal.seal(Kind::Command, encode(&command(real, n)));
            assert_eq!(inbox.take(&b, "ttfs-run1"), Some(command(real, n)));
        }
        let replay = seal.seal(Kind::Command, encode(&command(real, 1)));
        assert_eq!(inbox.take::<CommandMsg>(&replay, "ttfs-run1"), None);
        assert_eq!(inbox.seq.out_of_order, 1);
        // Tagged, but another run's prefix inside: foreign.
        let mut c = command(real, 9);
        c.prefix = "ttfs-run2".into();
        let b = seal.seal(Kind::Command, encode(&c));
        assert_eq!(inbox.take::<CommandMsg>(&b, "ttfs-run1"), None);
        assert_eq!(inbox.foreign, 1);
    }

    #[test]
    fn the_prefix_is_read_back_from_a_key() {
        assert_eq!(
            prefix_of(&key("ttfs-9-ab", PLANT_GATEWAY), PLANT_GATEWAY).as_deref(),
            Some("ttfs-9-ab")
        );
        assert_eq!(prefix_of("ttfs/a/b/plant-gateway", PLANT_GATEWAY), None);
        assert_eq!(prefix_of("other/x/plant-gateway", PLANT_GATEWAY), None);
    }
}
