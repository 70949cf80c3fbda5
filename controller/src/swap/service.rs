//! The controller's side of a swap: the loader thread serving `<prefix>/policy` and the hook
//! that activates a loaded policy between two control steps.
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use msgs::ipc;
use msgs::ipc::swap::PolicyAck;
use msgs::policy::{self, Role};

use super::record::{sha256, CheckedRecord, RecordKey, RecordWriter, Started, SwapRecord};
use super::store::{prune_store, store_policy, Kept};
use super::SwapError;
use crate::core::policy::{SatelliteMlp, TetherMlp};
use crate::core::AnyPolicy;
use crate::keys::{SignatureNote, Trust};
use crate::shell::run::BetweenSteps;
use crate::Controller;

/// A validated policy on its way to the control thread.
struct Staged {
    policy: AnyPolicy,
}

/// The control thread's answer: where it activated, and the buffer it displaced.
struct Activated {
    at_step: u64,
    old: Option<AnyPolicy>,
}

/// The control-thread side of the swap: pass it (as `&mut`) to
/// [`crate::shell::run::run`] as the between-steps hook.
pub struct SwapHook {
    staged: Receiver<Staged>,
    done: SyncSender<Activated>,
    /// The next step the controller will compute, for the loader's rejections.
    next_step: Arc<AtomicU64>,
}

impl BetweenSteps for SwapHook {
    fn between_steps(&mut self, controller: &mut Controller) {
        self.next_step.store(
            controller.last_step().map_or(0, |k| k + 1),
            Ordering::Relaxed,
        );
        match self.staged.try_recv() {
            Ok(s) => {
                let at_step = controller.last_step().map_or(0, |k| k + 1);
                let old = controller.activate(s.policy);
                // The loader waits for exactly this answer; the channel has room for it.
                let _ = self.done.try_send(Activated { at_step, old });
            }
            Err(TryRecvError::Empty) | Err(TryRecvError::Disconnected) => {}
        }
    }
}

/// The swap record a loader appends to.
pub struct RecordSetup<'a> {
    /// The record file (`--swap-record`).
    pub path: &'a std::path::Path,
    /// The run's record key, that tags each line.
    pub key: RecordKey,
    /// The record as it was read at start with that key ([`super::record::read_record`]).
    pub read: &'a CheckedRecord,
    /// The start policies this controller flies, noted first.
    pub started: &'a [Started],
}

/// The loader thread serving `<prefix>/policy`. Dropping it stops the thread.
pub struct SwapService {
    stop: Arc<AtomicBool>,
    records: Arc<Mutex<Vec<SwapRecord>>>,
    /// Requests iceoryx2 failed to hand over (counted; logged at 1, 10, 100, ...).
    receive_errors: Arc<AtomicU64>,
    thread: Option<JoinHandle<()>>,
}

impl SwapService {
    /// Starts serving `<prefix>/policy`; returns the service and the hook for the control
    /// loop. Fails if the service cannot be set up (the error says why).
    pub fn start(prefix: &str) -> Result<(SwapService, SwapHook), SwapError> {
        Self::start_with(prefix, None, None, None)
    }

    /// As [`SwapService::start`], and:
    ///
    /// - with `record`, first appends its start lines, then each outcome to its file as one
    ///   JSON line tagged with the run's record key ([`RecordWriter`]; flushed before the
    ///   sender is acknowledged: whatever a sender saw acknowledged is on disk, even if the
    ///   controller is killed next). `sil run` reads the file for `summary.json`'s
    ///   `policy_swaps`, which so also lists swaps pushed by `controller push-policy` or
    ///   `trainer --push`;
    /// - with `store` (and `record`), keeps each accepted policy's file in that folder as
    ///   `<role>-<sha256>.policy` (written to a temporary file, synced and renamed before the
    ///   record lists it and the sender is acknowledged), so a restarted controller resumes
    ///   with what was flying ([`resume_from_store`](super::store::resume_from_store)). After
    ///   each accepted swap the store keeps the files of the
    ///   [`STORE_KEEP`](super::store::STORE_KEEP) newest accepted policies of that role
    ///   (counted from the record's accepted swaps, those of earlier controllers of the run
    ///   included) and removes the others of that role;
    /// - with `trust`, a pushed policy must be signed by its key, for its own role, with a
    ///   counter above the last accepted for that role ([`Trust::check`]); each refusal has
    ///   its own reason in the acknowledgement and the record, and the active policy keeps
    ///   flying. Each accepted counter is written to the key's counter state
    ///   ([`Trust::save`]) before the sender is acknowledged.
    pub fn start_with(
        prefix: &str,
        record: Option<RecordSetup<'_>>,
        store: Option<&std::path::Path>,
        trust: Option<Trust>,
    ) -> Result<(SwapService, SwapHook), SwapError> {
        if let Some(d) = store {
            std::fs::create_dir_all(d).map_err(|e| {
                SwapError::Setup(format!(
                    "cannot create the policy store {}: {e}",
                    d.display()
                ))
            })?;
        }
        let store = store.map(std::path::Path::to_path_buf);
        // What the store keeps so far: the accepted swaps an earlier controller of this run
        // recorded on lines that verify.
        let kept = match (&store, &record) {
            (Some(_), Some(r)) => Kept::from_record(r.read),
            _ => Kept::default(),
        };
        let record = match record {
            Some(r) => {
                let mut w = RecordWriter::open(r.path, r.key, r.read).map_err(SwapError::Record)?;
                for s in r.started {
                    w.append_started(s).map_err(|error| {
                        SwapError::Record(super::record::RecordError::Write {
                            path: r.path.to_path_buf(),
                            error,
                        })
                    })?;
                }
                Some(w)
            }
            None => None,
        };
        let (staged_tx, staged_rx) = mpsc::sync_channel::<Staged>(1);
        let (done_tx, done_rx) = mpsc::sync_channel::<Activated>(1);
        let stop = Arc::new(AtomicBool::new(false));
        let records = Arc::new(Mutex::new(Vec::new()));
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), SwapError>>();
        let prefix = prefix.to_string();
        let next_step = Arc::new(AtomicU64::new(0));
        let receive_errors = Arc::new(AtomicU64::new(0));
        let (s, r, n, e) = (
            stop.clone(),
            records.clone(),
            next_step.clone(),
            receive_errors.clone(),
        );
        let thread = std::thread::Builder::new()
            .name("policy-loader".into())
            .spawn(move || {
                loader(
                    &prefix,
                    s,
                    r,
                    n,
                    e,
                    staged_tx,
                    done_rx,
                    ready_tx,
                    record,
                    store.map(|dir| (dir, kept)),
                    trust,
                )
            })
            .map_err(|e| SwapError::Setup(format!("cannot start the policy loader: {e}")))?;
        match ready_rx.recv() {
            Ok(Ok(())) => {}
            Ok(Err(e)) => return Err(e),
            Err(_) => return Err(SwapError::Setup("the policy loader died at start".into())),
        }
        Ok((
            SwapService {
                stop,
                records,
                receive_errors,
                thread: Some(thread),
            },
            SwapHook {
                staged: staged_rx,
                done: done_tx,
                next_step,
            },
        ))
    }

    /// Every swap request so far, in order.
    pub fn records(&self) -> Vec<SwapRecord> {
        self.records.lock().map(|r| r.clone()).unwrap_or_default()
    }

    /// How many times receiving a request failed in iceoryx2 (the loader goes on serving).
    pub fn receive_errors(&self) -> u64 {
        self.receive_errors.load(Ordering::Relaxed)
    }

    /// Stops the loader and returns the records.
    pub fn stop(mut self) -> Vec<SwapRecord> {
        self.shutdown();
        self.records()
    }

    fn shutdown(&mut self) {
        self.stop.store(true, Ordering::SeqCst);
        if let Some(t) = self.thread.take() {
            let _ = t.join();
        }
    }
}

impl Drop for SwapService {
    fn drop(&mut self) {
        self.shutdown();
    }
}

/// True for the 1st, 10th, 100th, ... occurrence of a repeated error: each order of magnitude
/// is logged once, so a persistent failure is seen without flooding the log.
/// Most a candidate's forward may take (median of [`COST_RUNS`] on canned observations,
/// measured on the loader's thread before activation): a hundred times what a 256-256 network
/// takes here, so only a pathological file (one that passes every value check but is slow to
/// compute) is refused, whatever the load on the machine.
pub const FORWARD_BUDGET: Duration = Duration::from_millis(1);
/// Forwards timed per candidate.
pub const COST_RUNS: usize = 16;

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

fn worth_logging(n: u64) -> bool {
    n > 0 && 10u64.pow(n.ilog10()) == n
}

/// How long the loader waits for the control thread to take a staged policy before it gives
/// up (the controller is not stepping).
const ACTIVATION_TIMEOUT: Duration = Duration::from_secs(5);

#[allow(clippy::too_many_arguments)]
fn loader(
    prefix: &str,
    stop: Arc<AtomicBool>,
    records: Arc<Mutex<Vec<SwapRecord>>>,
    next_step: Arc<AtomicU64>,
    receive_errors: Arc<AtomicU64>,
    staged: SyncSender<Staged>,
    done: Receiver<Activated>,
    ready: mpsc::Sender<Result<(), SwapError>>,
    mut record_file: Option<RecordWriter>,
    mut store: Option<(std::path::PathBuf, Kept)>,
    mut trust: Option<Trust>,
) {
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
    // The inactive buffers, allocated here, off the control path.
    let mut spare_t: Option<TetherMlp> = Some(TetherMlp::boxed());
    let mut spare_s: Option<SatelliteMlp> = Some(SatelliteMlp::boxed());
    while !stop.load(Ordering::SeqCst) {
        let request = match server.receive() {
            Ok(Some(r)) => r,
            Ok(None) => {
                std::thread::sleep(Duration::from_millis(2));
                continue;
            }
            Err(e) => {
                let n = receive_errors.fetch_add(1, Ordering::Relaxed) + 1;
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
        let hash = policy::file_hash(bytes).unwrap_or(0);
        let digest = sha256(bytes);
        let mut note = SignatureNote::default();
        let mut counter = None;
        let loaded: Result<AnyPolicy, (Option<Role>, String)> = match policy::decode(bytes) {
            Err(e) => Err((None, e.to_string())),
            Ok(view) => match trust.as_ref().map(|t| t.check(&view)) {
                None => {
                    note = SignatureNote::of(&view, "unchecked");
                    Ok(view)
                }
                Some(Ok(c)) => {
                    note = SignatureNote::of(&view, "verified");
                    counter = Some(c);
                    Ok(view)
                }
                Some(Err(e)) => {
                    note = SignatureNote::of(&view, e.code());
                    Err((Some(view.role()), e.to_string()))
                }
            }
            .and_then(|view| match view.role() {
                Role::Tether => {
                    let mut m = spare_t.take().unwrap_or_else(TetherMlp::boxed);
                    match m.load(&view) {
                        Ok(_) => Ok(AnyPolicy::Tether(m)),
                        Err(e) => {
                            spare_t = Some(m);
                            Err((Some(Role::Tether), e.to_string()))
                        }
                    }
                }
                Role::Satellite => {
                    let mut m = spare_s.take().unwrap_or_else(SatelliteMlp::boxed);
                    match m.load(&view) {
                        Ok(_) => Ok(AnyPolicy::Satellite(m)),
                        Err(e) => {
                            spare_s = Some(m);
                            Err((Some(Role::Satellite), e.to_string()))
                        }
                    }
                }
            }),
        };
        let record = match loaded {
            Err((role, reason)) => SwapRecord {
                at_step: next_step.load(Ordering::Relaxed),
                role,
                hash,
                digest,
                accepted: false,
                reason,
                signature: note,
            },
            Ok(policy) => {
                let role = policy.role();
                let hash = policy.hash();
                let cost = forward_median(&policy);
                let outcome = if cost > FORWARD_BUDGET {
                    match policy {
                        AnyPolicy::Tether(m) => spare_t = Some(m),
                        AnyPolicy::Satellite(m) => spare_s = Some(m),
                    }
                    Err(format!(
                        "policy rejected: its forward takes {} us (median of {COST_RUNS} on \
                         canned states, measured off the control path), over the {} us a \
                         learned term may cost a control step; the active policy stays",
                        cost.as_micros(),
                        FORWARD_BUDGET.as_micros()
                    ))
                } else {
                    activate(&staged, &done, policy, &stop)
                };
                match outcome {
                    Ok((at_step, old)) => {
                        match old {
                            Some(AnyPolicy::Tether(m)) => spare_t = Some(m),
                            Some(AnyPolicy::Satellite(m)) => spare_s = Some(m),
                            None => {}
                        }
                        if let (Some(t), Some(c)) = (trust.as_mut(), counter) {
                            t.accept(role, c);
                            if let Err(e) = t.save() {
                                eprintln!(
                                    "controller: policy {hash:08x} flies, but its counter {c} \
                                     could not be kept: {e}"
                                );
                            }
                        }
                        SwapRecord {
                            at_step,
                            role: Some(role),
                            hash,
                            digest,
                            accepted: true,
                            reason: String::new(),
                            signature: note,
                        }
                    }
                    Err(reason) => SwapRecord {
                        at_step: next_step.load(Ordering::Relaxed),
                        role: Some(role),
                        hash,
                        digest,
                        accepted: false,
                        reason,
                        signature: note,
                    },
                }
            }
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
        if let (true, Some((dir, _)), Some(role)) = (record.accepted, &store, record.role) {
            match store_policy(dir, role, bytes) {
                Ok(_) => stored = true,
                Err(e) => eprintln!(
                    "controller: policy {:08x} flies, but keeping it in the store failed ({e}): \
                     a restarted controller would fly an older accepted policy or its start one",
                    record.hash
                ),
            }
        }
        if let Some(w) = record_file.as_mut() {
            if let Err(e) = w.append(&record) {
                eprintln!("controller: cannot append to the swap record: {e}");
            }
        }
        let _ = request.send_copy(ack);
        if let (true, Some((dir, kept)), Some(role)) =
            (record.accepted, store.as_mut(), record.role)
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
        if let Ok(mut r) = records.lock() {
            r.push(record);
        }
    }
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
fn activate(
    staged: &SyncSender<Staged>,
    done: &Receiver<Activated>,
    policy: AnyPolicy,
    stop: &AtomicBool,
) -> Result<(u64, Option<AnyPolicy>), String> {
    // An answer to an earlier, timed-out hand-over is stale now.
    while done.try_recv().is_ok() {}
    match staged.try_send(Staged { policy }) {
        Ok(()) => {}
        Err(TrySendError::Full(_)) => {
            return Err(
                "policy rejected: an earlier policy is still waiting for the control loop to \
                 take it (not stepping?)"
                    .into(),
            )
        }
        Err(TrySendError::Disconnected(_)) => {
            return Err("policy rejected: the control loop has ended".into())
        }
    }
    let start = Instant::now();
    loop {
        match done.recv_timeout(Duration::from_millis(20)) {
            Ok(a) => return Ok((a.at_step, a.old)),
            Err(RecvTimeoutError::Disconnected) => {
                return Err("policy rejected: the control loop has ended".into())
            }
            Err(RecvTimeoutError::Timeout) => {
                if stop.load(Ordering::SeqCst) || start.elapsed() >= ACTIVATION_TIMEOUT {
                    // The staged policy stays in the channel and may still be activated by a
                    // later step; say so instead of pretending it was refused.
                    return Err(format!(
                        "policy not acknowledged: the control loop did not take it within {} s \
                         (not stepping?); it may still activate at the next step",
                        ACTIVATION_TIMEOUT.as_secs()
                    ));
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
}
