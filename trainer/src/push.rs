//! Sending a policy to a running controller the way flight software is updated: through the
//! controller's swap service (`<prefix>/policy`, the same library call `controller
//! push-policy` makes), reporting its acknowledgement. A failed push never stops training.
use std::path::Path;
use std::time::Duration;

use controller::swap::client::push_policy;
use controller::swap::SwapError;
use msgs::ipc::swap::PolicyAck;

/// How long a push waits for the controller's acknowledgement (it activates between two
/// steps; a realtime SIL steps every 10 ms, a lockstep one faster).
pub const ACK_TIMEOUT: Duration = Duration::from_secs(5);

/// What became of one push.
#[derive(Debug, Clone, PartialEq)]
pub enum PushOutcome {
    /// The controller activated the policy from `at_step`.
    Accepted { at_step: u64, hash: u32 },
    /// The controller refused it (the active policy keeps running).
    Rejected { at_step: u64, reason: String },
    /// It never got an answer: no controller at the prefix, a timeout, an unreadable file.
    Failed(String),
}

impl PushOutcome {
    fn of_ack(ack: &PolicyAck) -> PushOutcome {
        if ack.is_accepted() {
            PushOutcome::Accepted {
                at_step: ack.at_step,
                hash: ack.hash,
            }
        } else {
            PushOutcome::Rejected {
                at_step: ack.at_step,
                reason: ack.reason().to_string(),
            }
        }
    }

    /// One line for the log.
    pub fn line(&self, prefix: &str, what: &str) -> String {
        match self {
            PushOutcome::Accepted { at_step, hash } => format!(
                "push {what} -> {prefix}: accepted, policy {hash:08x} active from controller step \
                 {at_step}"
            ),
            PushOutcome::Rejected { at_step, reason } => format!(
                "push {what} -> {prefix}: rejected at controller step {at_step} (the running \
                 policy stays): {reason}"
            ),
            PushOutcome::Failed(e) => {
                format!("push {what} -> {prefix}: not delivered, training goes on: {e}")
            }
        }
    }
}

/// Sends flight-format policy `bytes` to the controller of run `prefix` and waits for its
/// answer.
pub fn push_bytes(prefix: &str, bytes: &[u8], timeout: Duration) -> PushOutcome {
    msgs::ipc::quiet_logs();
    match push_policy(prefix, bytes, timeout) {
        Ok(ack) => PushOutcome::of_ack(&ack),
        Err(SwapError::Rejected { reason }) => PushOutcome::Rejected { at_step: 0, reason },
        Err(e) => PushOutcome::Failed(e.to_string()),
    }
}

/// Pushes the policy at `file` (a flight `.policy` file, or a trainer actor JSON such as
/// `best.actor.json`, exported on the fly) to the SIL at `prefix`, waits for the answer, prints
/// it on stderr and returns it ([`Pusher`] does the same off the training thread). Never
/// panics: a failure is one line.
pub fn push_file(prefix: &str, file: &Path) -> PushOutcome {
    let outcome = match crate::export::policy_bytes(file) {
        Ok(bytes) => push_bytes(prefix, &bytes, ACK_TIMEOUT),
        Err(e) => PushOutcome::Failed(format!("cannot make a flight policy of it: {e}")),
    };
    eprintln!("{}", outcome.line(prefix, &file.display().to_string()));
    outcome
}

/// Pushes from a thread of its own, so training never waits for a controller's answer (up to
/// [`ACK_TIMEOUT`] from a hung one). The policy is read when [`Pusher::send`] is called (the
/// trainer overwrites `best.actor.json` later); when several are waiting, only the newest is
/// pushed and the line says how many older ones it replaced. Dropping the pusher waits for the
/// push in flight, so its answer is printed before the command ends.
pub struct Pusher {
    tx: Option<std::sync::mpsc::Sender<(Vec<u8>, String)>>,
    worker: Option<std::thread::JoinHandle<()>>,
}

impl Pusher {
    /// Pushes through the controller's swap client ([`push_bytes`], [`ACK_TIMEOUT`]).
    pub fn new(prefix: String) -> Pusher {
        Pusher::with(prefix, |prefix, bytes| {
            push_bytes(prefix, bytes, ACK_TIMEOUT)
        })
    }

    /// With another way to deliver a policy (tests).
    pub fn with(
        prefix: String,
        deliver: impl Fn(&str, &[u8]) -> PushOutcome + Send + 'static,
    ) -> Pusher {
        let (tx, rx) = std::sync::mpsc::channel::<(Vec<u8>, String)>();
        let worker = std::thread::Builder::new()
            .name("policy-push".into())
            .spawn(move || {
                while let Ok(mut next) = rx.recv() {
                    let mut replaced = 0;
                    while let Ok(newer) = rx.try_recv() {
                        next = newer;
                        replaced += 1;
                    }
                    let (bytes, what) = next;
                    let outcome = deliver(&prefix, &bytes);
                    let mut line = outcome.line(&prefix, &what);
                    if replaced > 0 {
                        line.push_str(&format!(" (replacing {replaced} older best, not pushed)"));
                    }
                    eprintln!("{line}");
                }
            })
            .expect("spawning the policy-push thread");
        Pusher {
            tx: Some(tx),
            worker: Some(worker),
        }
    }

    /// Queues the policy at `file` (flight `.policy` or actor JSON); a file that does not
    /// make a flight policy is reported at once and nothing is queued.
    pub fn send(&self, file: &Path) {
        match crate::export::policy_bytes(file) {
            Ok(bytes) => {
                if let Some(tx) = &self.tx {
                    // The worker only ends when the sender is gone.
                    let _ = tx.send((bytes, file.display().to_string()));
                }
            }
            Err(e) => eprintln!(
                "push of {}: cannot make a flight policy of it: {e}",
                file.display()
            ),
        }
    }
}

impl Drop for Pusher {
    fn drop(&mut self) {
        drop(self.tx.take());
        if let Some(w) = self.worker.take() {
            let _ = w.join();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::policy_cli::{init_policy, InitOptions};
    use controller::swap::service::SwapService;
    use controller::BetweenSteps;
    use controller::{Controller, ControllerConfig, Gains, Mode, Reference, ReferenceParams};
    use msgs::policy::Role;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    fn prefix(name: &str) -> String {
        format!("ttfs-trainer-push-{}-{name}", std::process::id())
    }

    /// `--push` never holds training up: `send` returns while a push waits for its answer,
    /// the policies that queued up meanwhile collapse into the newest, and dropping the
    /// pusher waits for what is in flight.
    #[test]
    fn the_pusher_does_not_wait_for_acks_and_pushes_only_the_newest_of_a_backlog() {
        use std::sync::mpsc;
        let dir = std::env::temp_dir().join(format!("ttfs-pusher-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let files: Vec<_> = (0..3)
            .map(|i| {
                let p = dir.join(format!("p{i}.policy"));
                std::fs::write(&p, init_policy(&InitOptions::new(Role::Tether, i)).unwrap())
                    .unwrap();
                p
            })
            .collect();
        let (started_tx, started) = mpsc::channel::<Vec<u8>>();
        let (release, release_rx) = mpsc::channel::<()>();
        let release_rx = std::sync::Mutex::new(release_rx);
        let pusher = Pusher::with("test".into(), move |_, bytes| {
            started_tx.send(bytes.to_vec()).unwrap();
            release_rx.lock().unwrap().recv().unwrap();
            PushOutcome::Failed("test delivery".into())
        });
        pusher.send(&files[0]);
        let first = started.recv().unwrap(); // the worker is now blocked in delivery
                                             // Training goes on: two more bests while the first waits for its answer.
        pusher.send(&files[1]);
        pusher.send(&files[2]);
        release.send(()).unwrap();
        let second = started.recv().unwrap();
        release.send(()).unwrap();
        drop(pusher); // joins: no third delivery was started
        assert!(
            started.try_recv().is_err(),
            "the middle policy must not be pushed"
        );
        assert_eq!(first, std::fs::read(&files[0]).unwrap());
        assert_eq!(second, std::fs::read(&files[2]).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_push_nobody_serves_is_a_clear_failure_not_a_panic() {
        let bytes = init_policy(&InitOptions::new(Role::Tether, 1)).unwrap();
        let p = prefix("nobody");
        let o = push_bytes(&p, &bytes, Duration::from_secs(2));
        match &o {
            PushOutcome::Failed(e) => assert!(e.contains("no controller serves"), "{e}"),
            other => panic!("{other:?}"),
        }
        assert!(o.line(&p, "x").contains("not delivered, training goes on"));
    }

    #[test]
    fn an_unreadable_file_is_a_failed_push_not_a_panic() {
        let o = push_file(&prefix("nofile"), Path::new("/nonexistent/best.actor.json"));
        assert!(matches!(o, PushOutcome::Failed(_)), "{o:?}");
    }

    #[test]
    fn a_live_controller_acknowledges_a_good_policy_and_refuses_a_corrupt_one() {
        let p = prefix("live");
        let (service, mut hook) = SwapService::start(&p).unwrap();
        // A control loop in this process, as `controller run` steps: the hook between steps.
        let stop = Arc::new(AtomicBool::new(false));
        let s = stop.clone();
        let stepper = std::thread::spawn(move || {
            let p = ReferenceParams::default();
            let mut c = Controller::new(ControllerConfig {
                mode: Mode::Pd,
                gains: Gains::default(),
                reference: p,
                estimator: None,
            });
            let mut out = msgs::Command::ZERO;
            let mut k = 0u64;
            while !s.load(Ordering::Relaxed) {
                let tk = (k % 10_000) as f64 * 0.01;
                let state = msgs::State::new(k, tk, Reference::at(tk, &p).as_state());
                c.step(&state, &mut out).unwrap();
                hook.between_steps(&mut c);
                k += 1;
                std::thread::sleep(Duration::from_millis(1));
            }
            c.policy_hash()
        });
        let good = init_policy(&InitOptions::new(Role::Tether, 3)).unwrap();
        let hash = msgs::policy::decode(&good).unwrap().hash();
        let mut bad = good.clone();
        bad[200] ^= 0x10;
        let a = push_bytes(&p, &good, Duration::from_secs(20));
        let r = push_bytes(&p, &bad, Duration::from_secs(20));
        stop.store(true, Ordering::Relaxed);
        let active = stepper.join().unwrap();
        let records = service.stop();
        assert!(
            matches!(a, PushOutcome::Accepted { hash: h, .. } if h == hash),
            "{a:?}"
        );
        match &r {
            PushOutcome::Rejected { reason, .. } => {
                assert!(reason.contains("CRC-32 mismatch"), "{reason}")
            }
            other => panic!("{other:?}"),
        }
        // The refused one left the accepted one running.
        assert_eq!(active, msgs::policy::pair_hash(Some(hash), None));
        assert_eq!(records.len(), 2);
    }
}
