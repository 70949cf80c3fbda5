//! Runtime swaps over the real iceoryx2 service `<prefix>/policy`: a control loop steps the
//! controller in this thread (as `controller run` does, hook between steps) while policies are
//! pushed by the `controller push-policy` process. Accepted policies take effect exactly at the
//! acknowledged step; rejected ones leave the old policy running; no step is missed.
use std::process::{Command as Process, Output};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use controller::core::policy::TetherMlp;
use controller::core::AnyPolicy;
use controller::policy_cli::{init_policy, InitOptions};
use controller::swap::service::SwapService;
use controller::BetweenSteps;
use controller::{Controller, ControllerConfig, Gains, Mode, Reference, ReferenceParams};
use msgs::policy::{pair_hash, Role};
use msgs::{Command, State};

fn prefix(name: &str) -> String {
    format!("ttfs-swaptest-{}-{name}", std::process::id())
}

fn push(prefix: &str, file: &std::path::Path) -> Output {
    Process::new(env!("CARGO_BIN_EXE_controller"))
        .args(["push-policy", "--prefix", prefix, "--timeout", "20"])
        .arg(file)
        .output()
        .expect("run controller push-policy")
}

#[test]
fn pushed_policies_swap_at_a_step_boundary_and_bad_ones_are_refused() {
    let prefix = prefix("main");
    let dir = std::env::temp_dir().join(&prefix);
    std::fs::create_dir_all(&dir).unwrap();
    let t1 = init_policy(&InitOptions::new(Role::Tether, 1)).unwrap();
    let t2 = init_policy(&InitOptions::new(Role::Tether, 2)).unwrap();
    let s2 = init_policy(&InitOptions::new(Role::Satellite, 3)).unwrap();
    let mut corrupt = t2.clone();
    corrupt[5000] ^= 0x04;
    let files = [
        ("t2.pol", t2.clone()),
        ("corrupt.pol", corrupt),
        ("empty.pol", Vec::new()),
        ("s2.pol", s2.clone()),
    ];
    for (n, b) in &files {
        std::fs::write(dir.join(n), b).unwrap();
    }

    let p = ReferenceParams::default();
    let mut c = Controller::new(ControllerConfig {
        mode: Mode::Pd,
        gains: Gains::default(),
        reference: p,
        estimator: None,
    });
    let mut t = TetherMlp::boxed();
    let h1 = t.load_bytes(&t1).unwrap();
    c.activate(AnyPolicy::Tether(t));
    let (service, mut hook) = SwapService::start(&prefix).unwrap();

    // The pushes run in another thread, each as its own process.
    let done = Arc::new(AtomicBool::new(false));
    let pusher = {
        let (dir, prefix, done) = (dir.clone(), prefix.clone(), done.clone());
        std::thread::spawn(move || {
            let out: Vec<Output> = ["t2.pol", "corrupt.pol", "empty.pol", "s2.pol"]
                .iter()
                .map(|n| push(&prefix, &dir.join(n)))
                .collect();
            done.store(true, Ordering::SeqCst);
            out
        })
    };

    // The control loop: one step per millisecond, the hook between steps; every command kept.
    let mut hashes = Vec::new();
    let mut out = Command::ZERO;
    let deadline = Instant::now() + Duration::from_secs(120);
    let mut k = 0u64;
    while !done.load(Ordering::SeqCst) {
        assert!(
            Instant::now() < deadline,
            "the pushes did not finish (watchdog)"
        );
        hook.between_steps(&mut c);
        let tk = (k % 10_000) as f64 * 0.01;
        let state = State::new(k, tk, Reference::at(tk, &p).as_state());
        c.step(&state, &mut out).unwrap();
        assert_eq!(out.answers_step, k);
        hashes.push(out.policy_hash);
        k += 1;
        std::thread::sleep(Duration::from_millis(1));
    }
    let outputs = pusher.join().unwrap();
    let records = service.stop();

    let text = |o: &Output| {
        (
            String::from_utf8_lossy(&o.stdout).to_string(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    // 1: accepted.
    let (so, se) = text(&outputs[0]);
    assert!(outputs[0].status.success(), "{so}{se}");
    assert!(so.contains(": accepted, tether policy "), "{so}");
    // 2 and 3: refused with the decoder's reasons; the push exits non-zero.
    let (_, se) = text(&outputs[1]);
    assert!(!outputs[1].status.success());
    assert!(se.contains("policy rejected: CRC-32 mismatch"), "{se}");
    let (_, se) = text(&outputs[2]);
    assert!(!outputs[2].status.success());
    assert!(
        se.contains("policy rejected: the file is empty (0 bytes)"),
        "{se}"
    );
    // 4: the satellite slot, accepted.
    assert!(outputs[3].status.success(), "{:?}", text(&outputs[3]));

    assert_eq!(records.len(), 4);
    assert_eq!(
        records.iter().map(|r| r.accepted).collect::<Vec<_>>(),
        [true, false, false, true]
    );
    let h2 = msgs::policy::decode(&t2).unwrap().hash();
    let hs = msgs::policy::decode(&s2).unwrap().hash();
    assert_eq!((records[0].role, records[0].hash), (Some(Role::Tether), h2));
    assert_eq!(
        (records[3].role, records[3].hash),
        (Some(Role::Satellite), hs)
    );
    // The command hash changes exactly at the acknowledged steps, and only there.
    let (a1, a2) = (records[0].at_step as usize, records[3].at_step as usize);
    assert!(
        0 < a1 && a1 < a2 && a2 < hashes.len(),
        "{a1} {a2} {}",
        hashes.len()
    );
    let before = pair_hash(Some(h1), None);
    let middle = pair_hash(Some(h2), None);
    let after = pair_hash(Some(h2), Some(hs));
    for (k, &h) in hashes.iter().enumerate() {
        let want = if k < a1 {
            before
        } else if k < a2 {
            middle
        } else {
            after
        };
        assert_eq!(h, want, "step {k} (swaps at {a1} and {a2})");
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_push_without_a_controller_says_so() {
    let prefix = prefix("nobody");
    let f = std::env::temp_dir().join(format!("{prefix}.pol"));
    std::fs::write(&f, init_policy(&InitOptions::new(Role::Tether, 1)).unwrap()).unwrap();
    let o = push(&prefix, &f);
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(&format!("no controller serves {prefix}/policy")),
        "{e}"
    );
    std::fs::remove_file(&f).ok();
}
