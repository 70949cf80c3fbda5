//! The loader thread of a swap: each request is first **validated** (decoded, its signature
//! checked, loaded into an inactive buffer, its forward timed: nothing changes for the running
//! policy), then **committed** (activated between two steps, stored, recorded, acknowledged,
//! the store pruned). A request refused at either stage leaves the running policy and the
//! telemetry as they were.
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TrySendError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use msgs::ipc;
use msgs::ipc::swap::PolicyAck;
use msgs::policy::{self, PolicyError, Role, TrustError};

use super::record::{sha256, Digest, RecordWriter, SwapRecord};
use super::store::{prune_store, store_policy, Kept};
use super::SwapError;
use crate::core::policy::{LoadError, SatelliteMlp, TetherMlp};
use crate::core::AnyPolicy;
use crate::keys::{SignatureNote, Trust};

/// A validated policy on its way to the control thread.
pub(super) struct Staged {
    pub(super) policy: AnyPolicy,
}

/// The control thread's answer: where it activated, and the buffer it displaced.
pub(super) struct Activated {
    pub(super) at_step: u64,
    pub(super) old: Option<AnyPolicy>,
}

/// Most a candidate's forward may take (median of [`COST_RUNS`] on canned observations,
/// measured on the loader's thread before activation): a hundred times what a 256-256 network
/// takes here, so only a pathological file (one that passes every value check but is slow to
/// compute) is refused, whatever the load on the machine.
pub const FORWARD_BUDGET: Duration = Duration::from_millis(1);
/// Forwards timed per candidate.
pub const COST_RUNS: usize = 16;

/// How long the loader waits for the control thread to take a staged policy before it gives
/// up (the controller is not stepping).
const ACTIVATION_TIMEOUT: Duration = Duration::from_secs(5);

/// Everything the loader thread works with: the channels to the control thread, what it
/// shares with [`super::service::SwapService`], and the record, store and trust it keeps.
pub(super) struct Loader {
    pub(super) stop: Arc<AtomicBool>,
    pub(super) records: Arc<Mutex<Vec<SwapRecord>>>,
    /// The next step the controller will compute (written by the hook), for rejections.
    pub(super) next_step: Arc<AtomicU64>,
    pub(super) receive_errors: Arc<AtomicU64>,
    pub(super) staged: SyncSender<Staged>,
    pub(super) done: Receiver<Activated>,
    pub(super) record_file: Option<RecordWriter>,
    pub(super) store: Option<(std::path::PathBuf, Kept)>,
    pub(super) trust: Option<Trust>,
}

/// The inactive buffers, allocated on the loader's thread, off the control path.
struct Spares {
    tether: Option<TetherMlp>,
    satellite: Option<SatelliteMlp>,
}

impl Spares {
    fn new() -> Spares {
        Spares {
            tether: Some(TetherMlp::boxed()),
            satellite: Some(SatelliteMlp::boxed()),
        }
    }

    /// Takes back a buffer that will not fly (refused, or displaced by an activation).
    fn give_back(&mut self, p: AnyPolicy) {
        match p {
            AnyPolicy::Tether(m) => self.tether = Some(m),
            AnyPolicy::Satellite(m) => self.satellite = Some(m),
        }
    }
}

/// A request as the loader received it.
struct Request<'a> {
    bytes: &'a [u8],
    /// Its file hash (CRC-32), 0 when unreadable.
    hash: u32,
    digest: Digest,
}

/// A request that passed validation: loaded into an inactive buffer, not yet flying.
struct Candidate {
    policy: AnyPolicy,
    /// Its signature's counter, when a trusted key verified it.
    counter: Option<u64>,
    note: SignatureNote,
}

/// Why a pushed policy was refused: a stable [`Refusal::code`] and a sentence (its `Display`:
/// what was wrong, with the values, and what happens next), the reason the acknowledgement
/// and the swap record carry. Each refusal leaves the running policy flying.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// The bytes are not a policy file.
    Malformed(PolicyError),
    /// The trusted key refuses the file (`controller run --trust`).
    Untrusted { role: Role, error: TrustError },
    /// The file decodes but does not load into its slot.
    Invalid { role: Role, error: LoadError },
    /// Its forward takes longer than [`FORWARD_BUDGET`] (median of [`COST_RUNS`]).
    TooSlow { role: Role, cost: Duration },
    /// An earlier policy still waits for the control loop to take it.
    Busy { role: Role },
    /// The control loop has ended.
    LoopEnded { role: Role },
    /// The control loop did not take it within `ACTIVATION_TIMEOUT`; it stays staged and
    /// may still fly from a later step.
    NotTaken { role: Role },
}

impl Refusal {
    /// The refusal's stable name.
    pub fn code(&self) -> &'static str {
        match self {
            Refusal::Malformed(_) => "malformed",
            Refusal::Untrusted { .. } => "untrusted",
            Refusal::Invalid { .. } => "invalid",
            Refusal::TooSlow { .. } => "too-slow",
            Refusal::Busy { .. } => "busy",
            Refusal::LoopEnded { .. } => "loop-ended",
            Refusal::NotTaken { .. } => "not-taken",
        }
    }

    /// The slot the file names; `None` when it does not decode.
    pub fn role(&self) -> Option<Role> {
        match self {
            Refusal::Malformed(_) => None,
            Refusal::Untrusted { role, .. }
            | Refusal::Invalid { role, .. }
            | Refusal::TooSlow { role, .. }
            | Refusal::Busy { role }
            | Refusal::LoopEnded { role }
            | Refusal::NotTaken { role } => Some(*role),
        }
    }
}

impl std::fmt::Display for Refusal {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Refusal::Malformed(e) => write!(f, "{e}"),
            Refusal::Untrusted { error, .. } => write!(f, "{error}"),
            Refusal::Invalid { error, .. } => write!(f, "{error}"),
            Refusal::TooSlow { cost, .. } => write!(
                f,
                "policy rejected: its forward takes {} us (median of {COST_RUNS} on canned \
                 states, measured off the control path), over the {} us a learned term may \
                 cost a control step; the active policy stays",
                cost.as_micros(),
                FORWARD_BUDGET.as_micros()
            ),
            Refusal::Busy { .. } => f.write_str(
                "policy rejected: an earlier policy is still waiting for the control loop to \
                 take it (not stepping?)",
            ),
            Refusal::LoopEnded { .. } => f.write_str("policy rejected: the control loop has ended"),
            Refusal::NotTaken { .. } => write!(
                f,
                "policy not acknowledged: the control loop did not take it within {} s (not \
                 stepping?); it may still activate at the next step",
                ACTIVATION_TIMEOUT.as_secs()
            ),
        }
    }
}

/// A request refused, and how its signature was judged.
struct Refused {
    why: Refusal,
    note: SignatureNote,
}

impl Loader {
    /// Serves `<prefix>/policy` until stopped; says on `ready` whether the server came up.
    pub(super) fn run(mut self, prefix: &str, ready: mpsc::Sender<Result<(), SwapError>>) {
        let setup = (|| {
            let node = ipc::aux_node(prefix, "policy-loader")?;
            let service = ipc::swap::policy_service(&node, prefix)?;
            let server = service
                .server_builder()
                .create()
                .map_err(|e| SwapError::Link(ipc::LinkError::ipc("create the policy server", e)))?;
            Ok::<_, SwapError>((node, service, server))
        })();
        let (_node, _service, server) = match setup {
            Ok(x) => {
                let _ = ready.send(Ok(()));
                x
            }
            Err(e) => {
                let _ = ready.send(Err(e));
                return;
            }
        };
        let mut spares = Spares::new();
        while !self.stop.load(Ordering::SeqCst) {
            let request = match server.receive() {
                Ok(Some(r)) => r,
                Ok(None) => {
                    std::thread::sleep(Duration::from_millis(2));
                    continue;
                }
                Err(e) => {
                    let n = self.receive_errors.fetch_add(1, Ordering::Relaxed) + 1;
                    if worth_logging(n) {
                        eprintln!(
                            "controller: the policy loader could not receive a request ({e:?}); \
                             {n} such error(s) so far, it keeps serving <prefix>/policy"
                        );
                    }
                    std::thread::sleep(Duration::from_millis(10));
                    continue;
                }
            };
            let bytes: &[u8] = request.payload();
            let req = Request {
                bytes,
                hash: policy::file_hash(bytes).unwrap_or(0),
                digest: sha256(bytes),
            };
            let checked = self.validate(&req, &mut spares);
            self.commit(&req, checked, &mut spares, |ack| {
                let _ = request.send_copy(ack);
            });
        }
    }

    /// Decodes the request, checks its signature, loads it into an inactive buffer and times
    /// its forward. Nothing changes for the running policy; a refused buffer goes back to
    /// `spares`.
    fn validate(&self, req: &Request<'_>, spares: &mut Spares) -> Result<Candidate, Refused> {
        let view = policy::decode(req.bytes).map_err(|e| Refused {
            why: Refusal::Malformed(e),
            note: SignatureNote::default(),
        })?;
        let (note, counter) = match self.trust.as_ref().map(|t| t.check(&view)) {
            None => (SignatureNote::of(&view, "unchecked"), None),
            Some(Ok(c)) => (SignatureNote::of(&view, "verified"), Some(c)),
            Some(Err(e)) => {
                return Err(Refused {
                    why: Refusal::Untrusted {
                        role: view.role(),
                        error: e,
                    },
                    note: SignatureNote::of(&view, e.code()),
                })
            }
        };
        let refused = |why, note: &SignatureNote| Refused {
            why,
            note: note.clone(),
        };
        let policy = match view.role() {
            Role::Tether => {
                let mut m = spares.tether.take().unwrap_or_else(TetherMlp::boxed);
                match m.load(&view) {
                    Ok(_) => AnyPolicy::Tether(m),
                    Err(e) => {
                        spares.tether = Some(m);
                        return Err(refused(
                            Refusal::Invalid {
                                role: Role::Tether,
                                error: e,
                            },
                            &note,
                        ));
                    }
                }
            }
            Role::Satellite => {
                let mut m = spares.satellite.take().unwrap_or_else(SatelliteMlp::boxed);
                match m.load(&view) {
                    Ok(_) => AnyPolicy::Satellite(m),
                    Err(e) => {
                        spares.satellite = Some(m);
                        return Err(refused(
                            Refusal::Invalid {
                                role: Role::Satellite,
                                error: e,
                            },
                            &note,
                        ));
                    }
                }
            }
        };
        let cost = forward_median(&policy);
        if cost > FORWARD_BUDGET {
            let role = policy.role();
            spares.give_back(policy);
            return Err(refused(Refusal::TooSlow { role, cost }, &note));
        }
        Ok(Candidate {
            policy,
            counter,
            note,
        })
    }

    /// Activates a validated candidate between two steps (keeping its counter), then, for
    /// any outcome: stores an accepted file, records, acknowledges with `send`, prunes the
    /// store. A refusal is recorded and acknowledged; the running policy stays.
    fn commit(
        &mut self,
        req: &Request<'_>,
        checked: Result<Candidate, Refused>,
        spares: &mut Spares,
        send: impl FnOnce(PolicyAck),
    ) {
        let record = match checked.and_then(|c| self.activate(c, spares)) {
            Ok((at_step, role, note)) => SwapRecord {
                at_step,
                role: Some(role),
                hash: req.hash,
                digest: req.digest,
                accepted: true,
                reason: String::new(),
                signature: note,
            },
            Err(r) => SwapRecord {
                at_step: self.next_step.load(Ordering::Relaxed),
                role: r.why.role(),
                hash: req.hash,
                digest: req.digest,
                accepted: false,
                reason: r.why.to_string(),
                signature: r.note,
            },
        };
        let ack = if record.accepted {
            PolicyAck::accepted(
                record.at_step,
                record.role.unwrap_or(Role::Tether),
                record.hash,
            )
        } else {
            PolicyAck::rejected(record.at_step, record.role, record.hash, &record.reason)
        };
        if record.accepted {
            eprintln!(
                "controller: policy {:08x} ({}) active from step {} ({})",
                record.hash,
                record.role.map_or("?", Role::name),
                record.at_step,
                describe_signature(&record.signature)
            );
        } else {
            eprintln!(
                "controller: pushed policy refused, the active one keeps running: {}",
                record.reason
            );
        }
        // Stored, then recorded, then acknowledged, then the store pruned. The record is the
        // commit: a restarted controller resumes a stored file only when the record lists it
        // as accepted, so once the record says "accepted" the file it names is already in the
        // store (under its own name: the files of the earlier accepted policies stay). A crash
        // between the two leaves a stored file the record does not list, which a restarted
        // controller refuses (the newest accepted policy before it flies; the sender was never
        // acknowledged), and the next accepted swap removes.
        let mut stored = false;
        if let (true, Some((dir, _)), Some(role)) = (record.accepted, &self.store, record.role) {
            match store_policy(dir, role, req.bytes) {
                Ok(_) => stored = true,
                Err(e) => eprintln!(
                    "controller: policy {:08x} flies, but keeping it in the store failed ({e}): \
                     a restarted controller would fly an older accepted policy or its start one",
                    record.hash
                ),
            }
        }
        if let Some(w) = self.record_file.as_mut() {
            if let Err(e) = w.append(&record) {
                eprintln!("controller: cannot append to the swap record: {e}");
            }
        }
        send(ack);
        if let (true, Some((dir, kept)), Some(role)) =
            (record.accepted, self.store.as_mut(), record.role)
        {
            let keep = kept.accept(role, record.digest);
            if stored {
                if let Err(e) = prune_store(dir, role, keep) {
                    eprintln!(
                        "controller: cannot remove the older {} policies from the store {} \
                         ({e}); the next accepted swap tries again",
                        role.name(),
                        dir.display()
                    );
                }
            }
        }
        if let Ok(mut r) = self.records.lock() {
            r.push(record);
        }
    }

    /// Hands the candidate to the control thread and waits for it to fly; the displaced
    /// buffer goes back to `spares` and a verified counter is kept. Returns the first step it
    /// flies, its role and its signature note.
    fn activate(
        &mut self,
        c: Candidate,
        spares: &mut Spares,
    ) -> Result<(u64, Role, SignatureNote), Refused> {
        let role = c.policy.role();
        let hash = c.policy.hash();
        let (at_step, old) =
            hand_over(&self.staged, &self.done, c.policy, &self.stop).map_err(|why| Refused {
                why,
                note: c.note.clone(),
            })?;
        if let Some(old) = old {
            spares.give_back(old);
        }
        if let (Some(t), Some(n)) = (self.trust.as_mut(), c.counter) {
            t.accept(role, n);
            if let Err(e) = t.save() {
                eprintln!(
                    "controller: policy {hash:08x} flies, but its counter {n} could not be \
                     kept: {e}"
                );
            }
        }
        Ok((at_step, role, c.note))
    }
}

/// The median time of one forward of `p` on the canned observations.
fn forward_median(p: &AnyPolicy) -> Duration {
    use crate::core::policy::{canned_observation, CANNED_CASES};
    let mut t = [Duration::ZERO; COST_RUNS];
    for (k, slot) in t.iter_mut().enumerate() {
        let start = std::time::Instant::now();
        match p {
            AnyPolicy::Tether(m) => {
                std::hint::black_box(m.forward(&canned_observation(k % CANNED_CASES)));
            }
            AnyPolicy::Satellite(m) => {
                std::hint::black_box(m.forward(&canned_observation(k % CANNED_CASES)));
            }
        }
        *slot = start.elapsed();
    }
    t.sort();
    t[COST_RUNS / 2]
}

/// True for the 1st, 10th, 100th, ... occurrence of a repeated error: each order of magnitude
/// is logged once, so a persistent failure is seen without flooding the log.
fn worth_logging(n: u64) -> bool {
    n > 0 && 10u64.pow(n.ilog10()) == n
}

/// A signature note as a log line says it: `unsigned, not checked`, `signed by key K, counter
/// N, verified`.
pub fn describe_signature(n: &SignatureNote) -> String {
    let signed = match (&n.signer, n.counter) {
        (Some(k), Some(c)) => format!("signed by key {k}, counter {c}"),
        _ => "unsigned".to_string(),
    };
    match n.status.as_str() {
        "unchecked" => format!("{signed}, not checked: no trusted key"),
        "" => signed,
        s => format!("{signed}, {s}"),
    }
}

/// Hands `policy` to the control thread and waits for it to be activated.
fn hand_over(
    staged: &SyncSender<Staged>,
    done: &Receiver<Activated>,
    policy: AnyPolicy,
    stop: &AtomicBool,
) -> Result<(u64, Option<AnyPolicy>), Refusal> {
    let role = policy.role();
    // An answer to an earlier, timed-out hand-over is stale now.
    while done.try_recv().is_ok() {}
    match staged.try_send(Staged { policy }) {
        Ok(()) => {}
        Err(TrySendError::Full(_)) => return Err(Refusal::Busy { role }),
        Err(TrySendError::Disconnected(_)) => return Err(Refusal::LoopEnded { role }),
    }
    let start = Instant::now();
    loop {
        match done.recv_timeout(Duration::from_millis(20)) {
            Ok(a) => return Ok((a.at_step, a.old)),
            Err(RecvTimeoutError::Disconnected) => return Err(Refusal::LoopEnded { role }),
            Err(RecvTimeoutError::Timeout) => {
                if stop.load(Ordering::SeqCst) || start.elapsed() >= ACTIVATION_TIMEOUT {
                    // The staged policy stays in the channel and may still be activated by a
                    // later step; say so instead of pretending it was refused.
                    return Err(Refusal::NotTaken { role });
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_repeated_receive_error_is_logged_once_per_order_of_magnitude() {
        let logged: Vec<u64> = (0..=2000).filter(|&n| worth_logging(n)).collect();
        assert_eq!(logged, [1, 10, 100, 1000]);
    }

    #[test]
    fn each_refusal_has_its_own_stable_code_and_the_sentence_the_ack_carries() {
        let role = Role::Satellite;
        let all = [
            Refusal::Malformed(PolicyError::Empty),
            Refusal::Untrusted {
                role,
                error: TrustError::Unsigned,
            },
            Refusal::Invalid {
                role,
                error: LoadError::Capacity {
                    role,
                    params: 9,
                    capacity: 1,
                },
            },
            Refusal::TooSlow {
                role,
                cost: Duration::from_micros(2500),
            },
            Refusal::Busy { role },
            Refusal::LoopEnded { role },
            Refusal::NotTaken { role },
        ];
        let codes: Vec<&str> = all.iter().map(Refusal::code).collect();
        assert_eq!(
            codes,
            [
                "malformed",
                "untrusted",
                "invalid",
                "too-slow",
                "busy",
                "loop-ended",
                "not-taken"
            ]
        );
        // A file that does not decode names no slot; every other refusal names its own.
        assert_eq!(all[0].role(), None);
        assert!(all[1..].iter().all(|r| r.role() == Some(role)));
        // The sentences are the ones acknowledgements and swap records have carried.
        assert_eq!(all[0].to_string(), PolicyError::Empty.to_string());
        assert_eq!(all[1].to_string(), TrustError::Unsigned.to_string());
        assert_eq!(
            all[3].to_string(),
            "policy rejected: its forward takes 2500 us (median of 16 on canned states, \
             measured off the control path), over the 1000 us a learned term may cost a \
             control step; the active policy stays"
        );
        assert_eq!(
            all[4].to_string(),
            "policy rejected: an earlier policy is still waiting for the control loop to take \
             it (not stepping?)"
        );
        assert_eq!(
            all[5].to_string(),
            "policy rejected: the control loop has ended"
        );
        assert_eq!(
            all[6].to_string(),
            "policy not acknowledged: the control loop did not take it within 5 s (not \
             stepping?); it may still activate at the next step"
        );
    }
}
