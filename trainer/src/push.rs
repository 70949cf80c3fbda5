//! Sending a policy to a running controller the way flight software is updated: through the
//! controller's swap service (`<prefix>/policy`, the same library call `controller
//! push-policy` makes), reporting its acknowledgement. A failed push never stops training.
use std::path::Path;
use std::time::Duration;

use controller::swap::{push_policy, SwapError};
use msgs::policy::PolicyAck;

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
    controller::shell::link::quiet_logs();
    match push_policy(prefix, bytes, timeout) {
        Ok(ack) => PushOutcome::of_ack(&ack),
        Err(SwapError::Rejected { reason }) => PushOutcome::Rejected { at_step: 0, reason },
        Err(e) => PushOutcome::Failed(e.to_string()),
    }
}

/// Pushes the policy at `file` (a flight `.policy` file, or a trainer actor JSON such as
/// `best.actor.json`, exported on the fly) to the SIL at `prefix` and prints the controller's
/// answer on stderr (`--push`). Never panics: a failure is one line.
pub fn push(prefix: &str, file: &Path) {
    push_file(prefix, file);
}

/// As [`push`], returning the outcome.
pub fn push_file(prefix: &str, file: &Path) -> PushOutcome {
    let outcome = match crate::export::policy_bytes(file) {
        Ok(bytes) => push_bytes(prefix, &bytes, ACK_TIMEOUT),
        Err(e) => PushOutcome::Failed(format!("cannot make a flight policy of it: {e}")),
    };
    eprintln!("{}", outcome.line(prefix, &file.display().to_string()));
    outcome
}

#[cfg(test)]
mod tests {
    use super::*;
    use controller::policy_cli::{init_policy, InitOptions};
    use controller::shell::run::BetweenSteps;
    use controller::swap::SwapService;
    use controller::{Controller, ControllerConfig, Gains, Mode, Reference, ReferenceParams};
    use msgs::policy::Role;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::sync::Arc;

    fn prefix(name: &str) -> String {
        format!("ttfs-trainer-push-{}-{name}", std::process::id())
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
