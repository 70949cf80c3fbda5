//! The controller's side of a swap: the service serving `<prefix>/policy` (its loader thread
//! is in `swap/loader.rs`) and the hook that activates a loaded policy between two control steps.
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, SyncSender, TryRecvError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

pub use super::loader::{describe_signature, Refusal, COST_RUNS, FORWARD_BUDGET};
use super::loader::{Activated, Loader, Staged};
use super::record::{CheckedRecord, RecordKey, RecordWriter, Started, SwapRecord};
use super::store::Kept;
use super::SwapError;
use crate::keys::Trust;
use crate::shell::run::BetweenSteps;
use crate::Controller;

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
        let loader = Loader {
            stop: stop.clone(),
            records: records.clone(),
            next_step: next_step.clone(),
            receive_errors: receive_errors.clone(),
            staged: staged_tx,
            done: done_rx,
            record_file: record,
            store: store.map(|dir| (dir, kept)),
            trust,
        };
        let thread = std::thread::Builder::new()
            .name("policy-loader".into())
            .spawn(move || loader.run(&prefix, ready_tx))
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
