//! A client of the link written from docs/link-wire.md alone (`tests/python/zenoh_client.py`,
//! eclipse-zenoh and no code of ours) decodes a real run: a lockstep `sil run --remote` and its
//! `sil run-controller` on loopback, each in its own iceoryx2 domain, with the client as a third
//! zenoh peer of the plant's gateway. The controller is stopped (SIGSTOP) for half a second
//! mid-run, so the plant republishes a state; the client tells it from a new one by its mark.
//!
//! Skipped, with one line naming what is missing and the command that installs it, when
//! python3 or eclipse-zenoh is absent (`TTFS_REQUIRE_ALL=1`, as `.ci/run` sets, makes it a
//! failure).
mod common;

use std::io::BufRead as _;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::*;

const WATCHDOG: Duration = Duration::from_secs(180);

/// The steps of tests/scenarios/zenoh-client.toml (100 s at 100 Hz, and step 0).
const STEPS: u64 = 10_001;

fn signal(pid: &str, sig: &str) {
    let s = Command::new("kill")
        .args([sig, pid.trim()])
        .status()
        .unwrap();
    assert!(s.success(), "kill {sig} {}", pid.trim());
}

#[test]
fn a_client_written_from_the_document_decodes_every_state_of_a_run() {
    if let Some(why) = python_missing(&["python3"], &["zenoh"]) {
        xtask::skip(file!(), &why, &[]);
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tmp("zenoh-client");
    let (out, ctrl_out) = (dir.join("plant-host"), dir.join("controller-host"));
    let ep = format!("tcp/127.0.0.1:{}", free_port());
    let key = link_key_args(&ep);
    let scen = scenario("zenoh-client");
    let domain = format!("zc{}", std::process::id());
    let side = |name: &str, args: &[&str], folder: &Path| {
        let mut c = sil();
        c.env("TTFS_IOX2_DOMAIN", format!("{domain}{name}"))
            .args(args)
            .arg("--quiet")
            .arg("--scenario")
            .arg(&scen)
            .arg("--out")
            .arg(folder)
            .args(&key)
            .stdout(Stdio::null())
            .stderr(Stdio::piped());
        c
    };
    let mut plant = side("p", &["run", "--remote", &ep], &out).spawn().unwrap();
    wait_for_file(&out.join("prefix"), WATCHDOG);
    let prefix = std::fs::read_to_string(out.join("prefix")).unwrap();
    let prefix = prefix.trim();

    let mut py = Command::new("python3");
    py.arg(root.join("tests/python/zenoh_client.py"))
        .args(["--connect", &ep, "--prefix", prefix, "--link-key", &key[1]])
        .arg("--run-dir")
        .arg(&out)
        .arg("--document")
        .arg(root.join("docs/link-wire.md"))
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut client = py.spawn().unwrap();
    let mut lines = std::io::BufReader::new(client.stdout.take().unwrap()).lines();
    let first = lines.next().and_then(Result::ok).unwrap_or_default();
    if first != "ready" {
        let _ = plant.kill();
        let _ = client.kill();
        let mut err = String::new();
        let _ = std::io::Read::read_to_string(&mut client.stderr.take().unwrap(), &mut err);
        panic!("zenoh_client.py did not get ready: {first:?}\n{err}");
    }
    // The controller's host joins once the client listens, so the client sees step 0 on.
    let mut ctrl = side(
        "c",
        &["run-controller", "--connect", &ep, "--prefix", prefix],
        &ctrl_out,
    )
    .spawn()
    .unwrap();
    // Stopped mid-run for longer than the plant waits before it publishes a state again.
    let start = Instant::now();
    while link_count(&out, "commands_received") < 300 {
        assert!(start.elapsed() < WATCHDOG, "the run never started");
        std::thread::sleep(Duration::from_millis(20));
    }
    wait_for_file(&ctrl_out.join("controller.pid"), WATCHDOG);
    let pid = std::fs::read_to_string(ctrl_out.join("controller.pid")).unwrap();
    signal(&pid, "-STOP");
    std::thread::sleep(Duration::from_millis(500));
    signal(&pid, "-CONT");

    let p = wait_or_kill(&mut plant, WATCHDOG, "sil run --remote");
    let c = wait_or_kill(&mut ctrl, WATCHDOG, "sil run-controller");
    let status = wait_or_kill(&mut client, WATCHDOG, "zenoh_client.py");
    let said: Vec<String> = lines.map_while(Result::ok).collect();
    let mut err = String::new();
    let _ = std::io::Read::read_to_string(&mut client.stderr.take().unwrap(), &mut err);
    assert!(
        p.success() && c.success(),
        "plant side {p}, controller side {c}: {}",
        std::fs::read_to_string(out.join("gateway.log")).unwrap_or_default()
    );
    let last = said.last().cloned().unwrap_or_default();
    assert!(status.success(), "zenoh_client.py {status}: {last}\n{err}");
    let s: serde_json::Value = serde_json::from_str(&last).unwrap();
    eprintln!("zenoh_client.py: {s}");
    let summary = json(&out.join("summary.json"));
    assert_eq!(s["problems"], serde_json::json!([]), "{s}");
    assert_eq!(summary["steps"], STEPS, "{summary:#}");
    assert_eq!(
        (&s["first_step"], &s["last_step"]),
        (&serde_json::json!(0), &serde_json::json!(STEPS - 1)),
        "{s}"
    );
    assert_eq!(s["states"], summary["steps"], "{s}");
    assert_eq!(s["trace_rows"], STEPS, "{s}");
    // The plant republished at least one state while its controller was stopped; the client,
    // the plant's gateway and the plant itself count the same republications.
    let republished = s["republished"].as_u64().unwrap();
    assert!(republished >= 1, "{s}");
    assert_eq!(summary["republished_states"], republished, "{summary:#}");
    assert_eq!(summary["link"]["states_republished"], republished);
    assert_eq!(summary["link"]["states_sent"], STEPS);
    assert_eq!(
        (&s["seq_gaps"], &s["senders"], &s["all_tagged"]),
        (
            &serde_json::json!(0),
            &serde_json::json!(1),
            &serde_json::json!(true)
        ),
        "{s}"
    );
    assert_eq!(s["prefixes"], serde_json::json!([prefix]), "{s}");
    // The QoS the document gives, as the client's zenoh reports it.
    assert_eq!(
        s["priorities"],
        serde_json::json!(["Priority.REAL_TIME"]),
        "{s}"
    );
    assert_eq!(s["express"], serde_json::json!([true]), "{s}");
    assert_eq!(
        s["congestion"],
        serde_json::json!(["CongestionControl.BLOCK"]),
        "{s}"
    );
    // The controller's host received each step once and the republications apart.
    let host = json(&ctrl_out.join("controller-host.json"));
    let gateway = host["gateway"].as_str().unwrap_or_default();
    assert!(
        gateway.contains(&format!(
            "{STEPS} states received ({republished} republished)"
        )),
        "{host:#}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
