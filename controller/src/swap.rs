//! Policy swaps at runtime, in the manner of cFS table services (feature `ipc`).
//!
//! A sender (`controller push-policy`, `sil run --swap`, `trainer ... --push`) sends a policy
//! file as a `[u8]` request on the iceoryx2 request-response service `<prefix>/policy`. The
//! controller's **loader thread** (off the control path) decodes and validates it
//! ([`Mlp::load`]: format, CRC, role, shapes, finite weights, bounds, behaviour on canned
//! observations) into an inactive buffer, then hands it to the control thread over a bounded
//! channel. The control loop's [`BetweenSteps`] hook ([`SwapHook`]) activates it between two
//! steps (never inside one, never blocking: a `try_recv` and a pointer swap) and hands the
//! displaced buffer back. The loader then acknowledges the sender with a [`PolicyAck`]
//! (accepted at step k, or rejected with the reason) and records the outcome
//! ([`SwapRecord`]). A rejected policy never reaches the control thread: the active one keeps
//! running and no step is missed.
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, Receiver, RecvTimeoutError, SyncSender, TryRecvError, TrySendError};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use iceoryx2::service::port_factory::PortFactory as _;
use msgs::ipc::{self as link, LinkError};
use msgs::policy::{self, PolicyAck, Role};

use crate::core::policy::{SatelliteMlp, TetherMlp};
use crate::core::AnyPolicy;
use crate::shell::run::BetweenSteps;
use crate::Controller;

pub use msgs::ipc::policy_service_name as service_name;
/// Kept at its old path; the watch lives with the transport now.
pub use msgs::ipc::PlantClock;
pub use msgs::ipc::MAX_POLICY_REQUEST_LEN as MAX_REQUEST_LEN;

impl From<LinkError> for SwapError {
    fn from(e: LinkError) -> Self {
        match e {
            LinkError::Ipc { what, detail } => SwapError::Ipc { what, detail },
            e @ LinkError::BadPrefix { .. } => SwapError::Setup(e.to_string()),
        }
    }
}

/// Why a swap could not be served or sent.
#[derive(Debug, Clone, PartialEq)]
pub enum SwapError {
    /// Bad prefix, unreadable file, or the like.
    Setup(String),
    /// iceoryx2 refused an operation.
    Ipc { what: String, detail: String },
    /// No controller serves `<prefix>/policy`.
    NoController { prefix: String },
    /// The controller did not answer in time.
    Timeout { seconds: f64 },
    /// The controller refused the policy.
    Rejected { reason: String },
}

impl SwapError {
    fn ipc(what: String, e: impl std::fmt::Debug) -> SwapError {
        SwapError::Ipc {
            what,
            detail: format!("{e:?}"),
        }
    }
}

impl std::fmt::Display for SwapError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            SwapError::Setup(s) => f.write_str(s),
            SwapError::Ipc { what, detail } => write!(f, "iceoryx2 could not {what}: {detail}"),
            SwapError::NoController { prefix } => write!(
                f,
                "no controller serves {}; is `controller run --prefix {prefix}` (or `sil run`) \
                 running with that prefix?",
                service_name(prefix)
            ),
            SwapError::Timeout { seconds } => write!(
                f,
                "the controller did not acknowledge the policy within {seconds:.1} s (is it \
                 stepping? a policy is activated between two steps)"
            ),
            SwapError::Rejected { reason } => f.write_str(reason),
        }
    }
}

impl std::error::Error for SwapError {}

/// Sends `file` to the controller of run `prefix` and waits up to `timeout` for its answer.
/// `Ok` carries the acknowledgement, accepted or rejected.
pub fn push_policy(prefix: &str, file: &[u8], timeout: Duration) -> Result<PolicyAck, SwapError> {
    if file.len() > MAX_REQUEST_LEN {
        return Err(SwapError::Setup(format!(
            "the policy file is {} bytes, over the {MAX_REQUEST_LEN}-byte limit of a swap; is it \
             a policy?",
            file.len()
        )));
    }
    let who = format!("push-policy-{}-{}", std::process::id(), link::unique());
    let node = link::aux_node(prefix, &who)?;
    let service = link::policy_service(&node, prefix)?;
    if service.dynamic_config().number_of_servers() == 0 {
        return Err(SwapError::NoController {
            prefix: prefix.to_string(),
        });
    }
    let client = service
        .client_builder()
        .initial_max_slice_len(file.len().max(1))
        .create()
        .map_err(|e| SwapError::ipc("create the policy client".into(), e))?;
    let request = client
        .loan_slice_uninit(file.len())
        .map_err(|e| SwapError::ipc("loan a request".into(), e))?;
    let pending = request
        .write_from_slice(file)
        .send()
        .map_err(|e| SwapError::ipc("send the policy".into(), e))?;
    let start = Instant::now();
    loop {
        match pending.receive() {
            Ok(Some(r)) => return Ok(*r.payload()),
            Ok(None) => {}
            Err(e) => return Err(SwapError::ipc("receive the acknowledgement".into(), e)),
        }
        if start.elapsed() >= timeout {
            return Err(SwapError::Timeout {
                seconds: timeout.as_secs_f64(),
            });
        }
        if !pending.is_connected() && pending.number_of_server_connections() == 0 {
            return Err(SwapError::NoController {
                prefix: prefix.to_string(),
            });
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// One swap request and what became of it.
#[derive(Debug, Clone, PartialEq)]
pub struct SwapRecord {
    /// Accepted: the first step run with the new policy; rejected: the step the controller was
    /// at (it kept running the old policy).
    pub at_step: u64,
    /// The slot, if the file said.
    pub role: Option<Role>,
    /// The file's CRC-32 (its policy hash), 0 if unreadable.
    pub hash: u32,
    /// True when activated.
    pub accepted: bool,
    /// Why it was rejected (empty when accepted).
    pub reason: String,
}

impl SwapRecord {
    /// The record as one JSON line (with its newline), as [`SwapService::start_recording`]
    /// appends it: `{"at_step":N,"role":"tether"|"satellite"|null,"hash":"8 hex digits",
    /// "outcome":"accepted"|"rejected","reason":"..."}`.
    pub fn json_line(&self) -> String {
        let role = self
            .role
            .map_or_else(|| "null".to_string(), |r| format!("\"{}\"", r.name()));
        format!(
            "{{\"at_step\":{},\"role\":{role},\"hash\":\"{:08x}\",\"outcome\":\"{}\",\"reason\":\"{}\"}}\n",
            self.at_step,
            self.hash,
            if self.accepted { "accepted" } else { "rejected" },
            json_escape(&self.reason)
        )
    }
}

/// `s` as the inside of a JSON string.
fn json_escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 => out.push_str(&format!("\\u{:04x}", c as u32)),
            c => out.push(c),
        }
    }
    out
}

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

/// The loader thread serving `<prefix>/policy`. Dropping it stops the thread.
pub struct SwapService {
    stop: Arc<AtomicBool>,
    records: Arc<Mutex<Vec<SwapRecord>>>,
    thread: Option<JoinHandle<()>>,
}

impl SwapService {
    /// Starts serving `<prefix>/policy`; returns the service and the hook for the control
    /// loop. Fails if the service cannot be set up (the error says why).
    pub fn start(prefix: &str) -> Result<(SwapService, SwapHook), SwapError> {
        Self::start_recording(prefix, None)
    }

    /// As [`SwapService::start`], and appends each outcome to `record` as one JSON line
    /// (`{"at_step","role","hash","outcome","reason"}`, the hash as the trace prints it, flushed before the sender is
    /// acknowledged: whatever a sender saw acknowledged is on disk, even if the controller is
    /// killed next). `sil run` reads the file for `summary.json`'s `policy_swaps`, which so
    /// also lists swaps pushed by `controller push-policy` or `trainer --push`.
    pub fn start_recording(
        prefix: &str,
        record: Option<&std::path::Path>,
    ) -> Result<(SwapService, SwapHook), SwapError> {
        Self::start_with(prefix, record, None)
    }

    /// As [`SwapService::start_recording`], and keeps each accepted policy's file in the
    /// folder `store` as `<role>.policy` (written to a temporary file, synced and renamed
    /// before the sender is acknowledged), so a restarted controller resumes with what was
    /// flying ([`stored_policy`]).
    pub fn start_with(
        prefix: &str,
        record: Option<&std::path::Path>,
        store: Option<&std::path::Path>,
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
        let record = match record {
            Some(p) => Some(
                std::fs::OpenOptions::new()
                    .create(true)
                    .append(true)
                    .open(p)
                    .map_err(|e| {
                        SwapError::Setup(format!(
                            "cannot open the swap record {} for appending: {e}",
                            p.display()
                        ))
                    })?,
            ),
            None => None,
        };
        let (staged_tx, staged_rx) = mpsc::sync_channel::<Staged>(1);
        let (done_tx, done_rx) = mpsc::sync_channel::<Activated>(1);
        let stop = Arc::new(AtomicBool::new(false));
        let records = Arc::new(Mutex::new(Vec::new()));
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), SwapError>>();
        let prefix = prefix.to_string();
        let next_step = Arc::new(AtomicU64::new(0));
        let (s, r, n) = (stop.clone(), records.clone(), next_step.clone());
        let thread = std::thread::Builder::new()
            .name("policy-loader".into())
            .spawn(move || {
                loader(
                    &prefix, s, r, n, staged_tx, done_rx, ready_tx, record, store,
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

/// How long the loader waits for the control thread to take a staged policy before it gives
/// up (the controller is not stepping).
const ACTIVATION_TIMEOUT: Duration = Duration::from_secs(5);

#[allow(clippy::too_many_arguments)]
fn loader(
    prefix: &str,
    stop: Arc<AtomicBool>,
    records: Arc<Mutex<Vec<SwapRecord>>>,
    next_step: Arc<AtomicU64>,
    staged: SyncSender<Staged>,
    done: Receiver<Activated>,
    ready: mpsc::Sender<Result<(), SwapError>>,
    mut record_file: Option<std::fs::File>,
    store: Option<std::path::PathBuf>,
) {
    let setup = (|| {
        let node = link::aux_node(prefix, "policy-loader")?;
        let service = link::policy_service(&node, prefix)?;
        let server = service
            .server_builder()
            .create()
            .map_err(|e| SwapError::ipc("create the policy server".into(), e))?;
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
            Err(_) => {
                std::thread::sleep(Duration::from_millis(10));
                continue;
            }
        };
        let bytes: &[u8] = request.payload();
        let hash = if bytes.len() >= policy::MIN_FILE_LEN {
            policy::crc32(&bytes[..bytes.len() - policy::CRC_LEN])
        } else {
            0
        };
        let loaded: Result<AnyPolicy, (Option<Role>, String)> = match policy::decode(bytes) {
            Err(e) => Err((None, e.to_string())),
            Ok(view) => match view.role() {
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
            },
        };
        let record = match loaded {
            Err((role, reason)) => SwapRecord {
                at_step: next_step.load(Ordering::Relaxed),
                role,
                hash,
                accepted: false,
                reason,
            },
            Ok(policy) => {
                let role = policy.role();
                let hash = policy.hash();
                match activate(&staged, &done, policy, &stop) {
                    Ok((at_step, old)) => {
                        match old {
                            Some(AnyPolicy::Tether(m)) => spare_t = Some(m),
                            Some(AnyPolicy::Satellite(m)) => spare_s = Some(m),
                            None => {}
                        }
                        SwapRecord {
                            at_step,
                            role: Some(role),
                            hash,
                            accepted: true,
                            reason: String::new(),
                        }
                    }
                    Err(reason) => SwapRecord {
                        at_step: next_step.load(Ordering::Relaxed),
                        role: Some(role),
                        hash,
                        accepted: false,
                        reason,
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
                "controller: policy {:08x} ({}) active from step {}",
                record.hash,
                record.role.map_or("?", Role::name),
                record.at_step
            );
        } else {
            eprintln!(
                "controller: pushed policy refused, the active one keeps running: {}",
                record.reason
            );
        }
        if let (true, Some(dir), Some(role)) = (record.accepted, &store, record.role) {
            if let Err(e) = store_policy(dir, role, bytes) {
                eprintln!(
                    "controller: policy {:08x} flies, but keeping it in the store failed ({e}): \
                     a restarted controller would fly its start policy",
                    record.hash
                );
            }
        }
        if let Some(f) = record_file.as_mut() {
            use std::io::Write as _;
            if let Err(e) = f
                .write_all(record.json_line().as_bytes())
                .and_then(|()| f.flush())
            {
                eprintln!("controller: cannot append to the swap record: {e}");
            }
        }
        let _ = request.send_copy(ack);
        if let Ok(mut r) = records.lock() {
            r.push(record);
        }
    }
}

/// The file of `role` in a policy store.
pub fn store_path(dir: &std::path::Path, role: Role) -> std::path::PathBuf {
    dir.join(format!("{}.policy", role.name()))
}

/// Replaces `role`'s file in the store by `bytes` atomically: a crash leaves the old file or
/// the new one, never half of one.
fn store_policy(dir: &std::path::Path, role: Role, bytes: &[u8]) -> std::io::Result<()> {
    use std::io::Write as _;
    let path = store_path(dir, role);
    let tmp = dir.join(format!(".{}.policy.tmp", role.name()));
    let mut f = std::fs::File::create(&tmp)?;
    f.write_all(bytes)?;
    f.sync_all()?;
    std::fs::rename(&tmp, &path)?;
    // The rename itself is durable once the folder is synced.
    std::fs::File::open(dir)?.sync_all()
}

/// What a policy store holds for `role`: `None` when it has no file (nothing was accepted
/// yet), else the file's bytes or why they cannot be read.
pub fn stored_policy(dir: &std::path::Path, role: Role) -> Option<Result<Vec<u8>, String>> {
    let path = store_path(dir, role);
    match std::fs::read(&path) {
        Ok(b) => Some(Ok(b)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => None,
        Err(e) => Some(Err(format!("{}: {e}", path.display()))),
    }
}

/// Activates in `controller` the policies a store holds (accepted by an earlier run of this
/// controller, before a crash) and returns one line per stored file saying what became of it.
/// A file that does not load is reported and left alone: the policy already active (the
/// start policy) keeps flying.
pub fn resume_from_store(controller: &mut Controller, dir: &std::path::Path) -> Vec<String> {
    let mut lines = Vec::new();
    for role in [Role::Tether, Role::Satellite] {
        let path = store_path(dir, role);
        let bytes = match stored_policy(dir, role) {
            None => continue,
            Some(Ok(b)) => b,
            Some(Err(e)) => {
                lines.push(format!(
                    "cannot read the stored {} policy ({e}); the start policy flies",
                    role.name()
                ));
                continue;
            }
        };
        let loaded = match role {
            Role::Tether => {
                let mut m = TetherMlp::boxed();
                m.load_bytes(&bytes).map(|h| (h, AnyPolicy::Tether(m)))
            }
            Role::Satellite => {
                let mut m = SatelliteMlp::boxed();
                m.load_bytes(&bytes).map(|h| (h, AnyPolicy::Satellite(m)))
            }
        };
        lines.push(match loaded {
            Ok((hash, policy)) => {
                controller.activate(policy);
                format!(
                    "{} policy {hash:08x} from the policy store {} (accepted before a restart; \
                     it replaces the start policy)",
                    role.name(),
                    path.display()
                )
            }
            Err(e) => format!(
                "the stored {} policy {} does not load ({e}); the start policy flies",
                role.name(),
                path.display()
            ),
        });
    }
    lines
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

    /// A restarted controller flies what its store holds; a stored file that does not load
    /// is reported and the start policy keeps flying. Writing over a stored file replaces it.
    #[test]
    fn a_policy_store_resumes_what_loads_and_reports_what_does_not() {
        use crate::policy_cli::{init_policy, InitOptions};
        use crate::{ControllerConfig, Gains, Mode, ReferenceParams};
        let dir = std::env::temp_dir().join(format!("ttfs-store-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let pol = |role, seed| init_policy(&InitOptions::new(role, seed)).unwrap();
        let (start_t, stored_s) = (pol(Role::Tether, 3), pol(Role::Satellite, 4));
        store_policy(&dir, Role::Satellite, &pol(Role::Satellite, 5)).unwrap();
        store_policy(&dir, Role::Satellite, &stored_s).unwrap(); // replaced, not appended
        let mut corrupt = pol(Role::Tether, 6);
        corrupt[100] ^= 0x01;
        store_policy(&dir, Role::Tether, &corrupt).unwrap();
        let mut c = Controller::new(ControllerConfig {
            mode: Mode::Pd,
            gains: Gains::default(),
            reference: ReferenceParams::default(),
        });
        let mut m = TetherMlp::boxed();
        let start_hash = m.load_bytes(&start_t).unwrap();
        c.activate(AnyPolicy::Tether(m));
        let lines = resume_from_store(&mut c, &dir);
        assert_eq!(lines.len(), 2, "{lines:?}");
        assert!(lines[0].contains("does not load") && lines[0].contains("start policy flies"));
        assert!(lines[1].contains("from the policy store"), "{lines:?}");
        assert_eq!(c.tether_policy().unwrap().hash(), start_hash);
        let want = policy::crc32(&stored_s[..stored_s.len() - policy::CRC_LEN]);
        assert_eq!(c.satellite_policy().unwrap().hash(), want);
        // An empty store changes nothing and says nothing.
        let empty = dir.join("empty");
        assert!(resume_from_store(&mut c, &empty).is_empty());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_swap_record_is_one_json_line_with_its_reason_escaped() {
        let r = SwapRecord {
            at_step: 42,
            role: None,
            hash: 0xdead_beef,
            accepted: false,
            reason: "policy rejected: \"x\"\\y\nz\u{1}".into(),
        };
        let line = r.json_line();
        assert!(line.ends_with('\n') && line.matches('\n').count() == 1);
        assert_eq!(
            line,
            "{\"at_step\":42,\"role\":null,\"hash\":\"deadbeef\",\"outcome\":\"rejected\",\
             \"reason\":\"policy rejected: \\\"x\\\"\\\\y\\nz\\u0001\"}\n"
        );
        let ok = SwapRecord {
            at_step: 7,
            role: Some(Role::Tether),
            hash: 1,
            accepted: true,
            reason: String::new(),
        };
        assert_eq!(
            ok.json_line(),
            "{\"at_step\":7,\"role\":\"tether\",\"hash\":\"00000001\",\"outcome\":\"accepted\",\"reason\":\"\"}\n"
        );
    }
}
