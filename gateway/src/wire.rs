//! What crosses the link: a state or a command in its `msgs` postcard encoding
//! ([`msgs::frame::StateFrame`], [`msgs::frame::CommandFrame`]) inside an envelope with the run
//! prefix, the sender and its sequence number; and the zenoh key expressions of a run.
use msgs::frame::{CommandFrame, StateFrame};
use serde::{Deserialize, Serialize};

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

/// The controller's answer to a policy file pushed across the link: the
/// [`msgs::ipc::swap::PolicyAck`] fields, or why no answer came.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyReply {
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

/// What a subscriber of the link takes in: the run it belongs to, the gaps in the senders'
/// numbers, and the messages dropped as another run's or as no message of the link at all.
#[derive(Debug, Default)]
pub struct Inbox {
    pub seq: SeqGaps,
    pub foreign: u64,
}

/// The zenoh subscriber of one key of the link.
pub type Sub =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

impl Inbox {
    /// Waits up to `wait` for the next message of run `prefix` on `sub` (`what` names it for
    /// the error): `None` when none came, or what came was not a new message of this run
    /// (counted in [`Inbox::foreign`] or by [`Inbox::seq`]); else the message and its arrival
    /// on this host's monotonic clock [ns].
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
        let Some(msg) = decode::<T>(&sample.payload().to_bytes()) else {
            self.foreign += 1;
            return Ok(None);
        };
        if msg.prefix() != prefix {
            self.foreign += 1;
            return Ok(None);
        }
        if !self.seq.see(msg.sender(), msg.seq()) {
            return Ok(None);
        }
        Ok(Some((msg, arrived_ns)))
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

/// Counts gaps in one sender's sequence numbers (a new sender restarts the count).
#[derive(Debug, Default, Clone)]
pub struct SeqGaps {
    last: Option<(u64, u64)>,
    /// Messages missing between two received ones.
    pub lost: u64,
    /// Messages received with a number not above the last one (replayed or reordered).
    pub out_of_order: u64,
    /// Senders seen (a restarted gateway is a new one).
    pub senders: u64,
}

impl SeqGaps {
    /// Records message `seq` of `sender`; true when it is new (not a replay).
    pub fn see(&mut self, sender: u64, seq: u64) -> bool {
        match self.last {
            Some((s, last)) if s == sender => {
                if seq <= last {
                    self.out_of_order += 1;
                    return false;
                }
                self.lost += seq - last - 1;
            }
            _ => {
                self.senders += 1;
                // A sender's first message may not be its number 0 (joined late): what came
                // before is not this link's loss.
            }
        }
        self.last = Some((sender, seq));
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
    fn the_prefix_is_read_back_from_a_key() {
        assert_eq!(
            prefix_of(&key("ttfs-9-ab", PLANT_GATEWAY), PLANT_GATEWAY).as_deref(),
            Some("ttfs-9-ab")
        );
        assert_eq!(prefix_of("ttfs/a/b/plant-gateway", PLANT_GATEWAY), None);
        assert_eq!(prefix_of("other/x/plant-gateway", PLANT_GATEWAY), None);
    }
}
