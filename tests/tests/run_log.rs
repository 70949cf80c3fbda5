//! The run log across real processes: `run.mcap` of a lockstep SIL read back by the official
//! Python MCAP reader and its protobuf decoder (PyPI `mcap` and `mcap-protobuf-support`,
//! `tests/python/check_mcap.py`), and the live view of
//! `sil run --live` followed by Foxglove WebSocket clients (PyPI `websockets`,
//! `tests/python/live_client.py`). Skipped, with one line naming what is missing and the
//! command that installs it, only when python3 or the package is absent (`.ci/run` installs
//! both and sets `TTFS_REQUIRE_ALL=1`, which makes a skip a failure).
mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;

const WATCHDOG: Duration = Duration::from_secs(120);

fn script(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("python")
        .join(name)
}

/// python3 when it can import `modules`, else None after a skip naming what is missing and
/// how to install it ([`python_missing`]).
fn python(modules: &[&str]) -> Option<Command> {
    if let Some(why) = python_missing(&["python3"], modules) {
        xtask::skip(file!(), &why, &[]);
        return None;
    }
    Some(Command::new("python3"))
}

/// The last line of a Python check, as JSON; the check must have exited 0.
fn python_result(o: &std::process::Output, what: &str) -> serde_json::Value {
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{what} failed: {}\n{stdout}",
        String::from_utf8_lossy(&o.stderr)
    );
    serde_json::from_str(stdout.lines().last().expect("a result line")).unwrap()
}

fn lockstep_run(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut cmd = sil();
    cmd.args(["run", "--quiet", "--scenario"])
        .arg(scenario("envelope"))
        .arg("--out")
        .arg(out)
        .args(extra);
    output_within(cmd, WATCHDOG, "sil run")
}

#[test]
fn the_mcap_log_of_a_lockstep_run_holds_every_state_and_the_swaps_and_envelope_events() {
    let Some(mut py) = python(&["mcap", "mcap_protobuf"]) else {
        return;
    };
    let d = tmp("mcap");
    let (good, bad) = (d.join("t1.pol"), d.join("bad.pol"));
    init_policy("tether", 7, &good);
    let mut b = std::fs::read(&good).unwrap();
    b[2000] ^= 0x80;
    std::fs::write(&bad, b).unwrap();
    let out = d.join("run");
    // Paced to 10x real time (a live view nobody watches), so that the swaps land mid-run.
    let o = lockstep_run(
        &out,
        &[
            &format!("--live=127.0.0.1:{}", free_port()),
            "--live-rate",
            "10",
            "--swap",
            &format!("3:{}", good.display()),
            "--swap",
            &format!("6:{}", bad.display()),
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["mcap"], "run.mcap");
    let outcomes: Vec<&str> = summary["policy_swaps"]
        .as_array()
        .unwrap()
        .iter()
        .map(|s| s["outcome"].as_str().unwrap())
        .collect();
    assert_eq!(outcomes, ["accepted", "rejected"], "{summary}");
    // The scenario leaves the satellite envelope within its first steps
    // (tests/scenarios/envelope.toml; the step depends on the satellite policy's training
    // bounds), and the log must put the event there.
    let exit = summary["envelope"]["first_exit_step"].as_u64();
    assert!(exit.is_some_and(|k| k < 50), "{summary}");
    py.arg(script("check_mcap.py")).arg(&out);
    let r = python_result(
        &output_within(py, WATCHDOG, "check_mcap.py"),
        "check_mcap.py",
    );
    assert_eq!(r["failures"], serde_json::json!([]), "{r}");
    assert_eq!(r["state_samples"], 1001, "{r}");
    for topic in [
        "/state",
        "/measurement",
        "/command",
        "/reference",
        "/tethers",
        "/tracking",
        "/timing",
    ] {
        assert_eq!(r["topics"][topic], 1001, "{topic}: {r}");
    }
    assert_eq!(
        r["envelope_events"][0],
        serde_json::json!([exit, "satellite_envelope_exit"])
    );
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn live_viewers_get_consecutive_steps_are_ignored_and_change_nothing_in_the_trace() {
    let Some(_) = python(&["websockets", "mcap_protobuf"]) else {
        return;
    };
    let d = tmp("live");
    // Neither, --no-mcap, and --live paced to half real time (20 s, long enough for a viewer
    // that starts late on a loaded machine to join) with three viewers.
    let plain = d.join("plain");
    let o = lockstep_run(&plain, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let no_mcap = d.join("no-mcap");
    let o = lockstep_run(&no_mcap, &["--no-mcap"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(!no_mcap.join("run.mcap").exists());
    assert_eq!(
        json(&no_mcap.join("summary.json"))["mcap"],
        serde_json::Value::Null
    );

    let live = d.join("live");
    let port = free_port();
    let url = format!("ws://127.0.0.1:{port}");
    let mut run = sil();
    run.args(["run", "--quiet", "--live-rate", "0.5", "--scenario"])
        .arg(scenario("envelope"))
        .arg(format!("--live=127.0.0.1:{port}"))
        .arg("--out")
        .arg(&live)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = run.spawn().unwrap();
    let viewer = |args: &[&str]| {
        let mut c = Command::new("python3");
        c.arg(script("live_client.py")).arg(&url).args(args);
        std::thread::spawn(move || output_within(c, WATCHDOG, "live_client.py"))
    };
    let watcher = viewer(&["--topic", "/state", "--steps", "100"]);
    let leaver = viewer(&["--topic", "/command", "--junk", "--leave-after", "20"]);
    let ender = viewer(&["--topic", "/state"]);
    let watched = python_result(&watcher.join().unwrap(), "the watching viewer");
    let left = python_result(&leaver.join().unwrap(), "the viewer that leaves");
    let ended = python_result(&ender.join().unwrap(), "the viewer to the end");
    let status = wait_or_kill(&mut child, WATCHDOG, "sil run --live");
    assert!(status.success(), "sil run --live failed");

    assert!(watched["consecutive"].as_u64().unwrap() >= 100, "{watched}");
    assert_eq!(watched["gaps"], serde_json::json!([]), "{watched}");
    assert_eq!(watched["capabilities"], serde_json::json!(["time"]));
    // Every message on the socket decodes by its channel's schema with every field set,
    // /summary included.
    for v in [&watched, &left, &ended] {
        assert_eq!(v["invalid"], serde_json::json!([]), "{v}");
    }
    assert_eq!(ended["validated"]["/summary"], 1, "{ended}");
    assert!(
        ended["validated"]["/timing"].as_u64().unwrap() > 0,
        "{ended}"
    );
    // The leaver sent 4 messages, got a warning for each and left in the middle of the run.
    assert_eq!(left["sent"], 4, "{left}");
    assert_eq!(left["warnings"], 4, "{left}");
    assert!(left["last"].as_u64().unwrap() < 1000, "{left}");
    let summary = json(&live.join("summary.json"));
    assert_eq!(summary["live"]["ignored_client_messages"], 4, "{summary}");
    assert_eq!(summary["live"]["clients"], 3, "{summary}");
    assert_eq!(summary["live"]["dropped_steps"], 0, "{summary}");

    let trace = |dir: &Path| std::fs::read(dir.join("trace.csv")).unwrap();
    let t = trace(&plain);
    assert_eq!(t.iter().filter(|&&c| c == b'\n').count(), 1002);
    assert!(t == trace(&no_mcap), "--no-mcap changed the trace");
    assert!(t == trace(&live), "--live with viewers changed the trace");
    let _ = std::fs::remove_dir_all(&d);
}

#[test]
fn a_live_view_off_loopback_or_a_paced_realtime_run_is_refused_before_it_starts() {
    let d = tmp("live-refused");
    let out = d.join("run");
    let o = lockstep_run(&out, &["--live=0.0.0.0:8765"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(
        e.contains(
            "--live 0.0.0.0:8765 is not allowed: the live view serves on a loopback address only"
        ),
        "{e}"
    );
    assert!(!out.join("trace.csv").exists());
    let o = lockstep_run(&out, &["--live", "--live-rate", "1", "--mode", "realtime"]);
    assert_eq!(o.status.code(), Some(2));
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--live-rate paces a lockstep run"), "{e}");
    let _ = std::fs::remove_dir_all(&d);
}

/// What a Python check lacks is named in one line with the command that installs it: a
/// python3 that is not there, and one that cannot import the packages (`-S`: without its
/// site-packages, where pip installs them).
#[test]
fn a_missing_python_or_package_is_named_in_one_line_with_its_install_command() {
    let d = tmp("no-python");
    let absent = d.join("python3");
    let absent = absent.to_str().unwrap();
    let why = python_missing(&[absent], &["mcap"]).expect("no python3 there");
    assert!(
        why.starts_with(&format!("{absent} cannot be run ("))
            && why.ends_with("install it with `apt-get install python3-pip`"),
        "{why}"
    );
    if python_missing(&["python3"], &[]).is_some() {
        // No python3 at all: the line above is what this machine's tests print.
        return;
    }
    let why = python_missing(&["python3", "-S"], &["mcap", "websockets"])
        .expect("without site-packages neither imports");
    assert_eq!(
        why,
        "the Python packages mcap, websockets are not installed for python3 -S; install them \
         with `python3 -m pip install \"mcap>=1.2,<2\" \"websockets>=13,<18\"`"
    );
    assert!(!why.contains('\n'));
}

/// `sil run --live` of `tests/scenarios/envelope.toml` (10 s) paced to `rate` of real time
/// under `ulimit -n 1024`, with `tests/python/live_attack.py ATTACK` against its live view:
/// the run must pass, and the script's viewer that comes after the attack must be served
/// while the run lasts. Returns what the script saw and summary.json.
///
/// Each attack's rate gives its run at least twice the time its attack and the viewer after
/// it took from the server's start on the 2-core host at a load average of 15-20
/// (docs/measurements.md, "Tests and fuzzing"): `flood` and `handshakes` 4-5 s (10 s at real
/// time), `subscriptions` 7 s and `big` 9 s (20 s at half real time), `viewers` 14 s (40 s at a
/// quarter: its 16 admitted viewers take 10 s to close).
fn attacked_run(attack: &str, rate: f64) -> Option<(serde_json::Value, serde_json::Value)> {
    python(&["websockets"])?;
    let d = tmp(&format!("live-{attack}"));
    let out = d.join("run");
    let port = free_port();
    let mut run = Command::new("sh");
    run.arg("-c")
        .arg(r#"ulimit -n 1024 && exec "$@""#)
        .arg("sh")
        .arg(sil().get_program())
        .args(["run", "--quiet", "--live-rate"])
        .arg(rate.to_string())
        .arg("--scenario")
        .arg(scenario("envelope"))
        .arg(format!("--live=127.0.0.1:{port}"))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    let mut child = run.spawn().unwrap();
    let mut py = Command::new("python3");
    py.arg(script("live_attack.py"))
        .arg(format!("ws://127.0.0.1:{port}"))
        .arg(attack);
    let r = python_result(&output_within(py, WATCHDOG * 3, "live_attack.py"), attack);
    let status = wait_or_kill(&mut child, WATCHDOG * 2, "sil run --live");
    let mut err = String::new();
    std::io::Read::read_to_string(&mut child.stderr.take().unwrap(), &mut err).ok();
    assert!(
        status.success(),
        "sil run --live under {attack} failed: {err}"
    );
    assert_eq!(r["served_after"], true, "{r}");
    let summary = json(&out.join("summary.json"));
    assert!(out.join("plant.json").exists());
    let _ = std::fs::remove_dir_all(&d);
    Some((r, summary))
}

#[test]
fn a_60_mb_message_closes_that_viewer_and_the_run_passes() {
    let Some((r, _)) = attacked_run("big", 0.5) else {
        return;
    };
    assert!(r["bytes"].as_u64().unwrap() > 60_000_000, "{r}");
    assert_eq!(r["closed"], true, "{r}");
}

#[test]
fn unfinished_handshakes_are_closed_and_the_run_passes() {
    let Some((r, summary)) = attacked_run("handshakes", 1.0) else {
        return;
    };
    assert_eq!(r["opened"], 300, "{r}");
    assert_eq!(r["left_open"], 0, "{r}");
    assert!(
        summary["live"]["refused_connections"].as_u64().unwrap() >= 300,
        "{summary}"
    );
}

/// 1100 silent connections against a plant allowed 1024 descriptors, once and then again to
/// the run's end: the plant still writes its files and the run passes.
#[test]
fn a_flood_of_silent_connections_past_the_descriptor_limit_costs_the_run_nothing() {
    let Some((r, summary)) = attacked_run("flood", 1.0) else {
        return;
    };
    assert_eq!(r["left_open"], 0, "{r}");
    assert!(r["opened"].as_u64().unwrap() > 1024, "{r}");
    assert!(
        summary["live"]["refused_connections"].as_u64().unwrap() >= 1024,
        "{summary}"
    );
}

#[test]
fn subscriptions_are_capped_per_viewer_and_a_subscribe_above_the_size_limit_closes_it() {
    let Some((r, _)) = attacked_run("subscriptions", 0.5) else {
        return;
    };
    assert!(r["asked"].as_u64().unwrap() > 1000, "{r}");
    assert_eq!(r["ids_per_step"], 64, "{r}");
    let complaint = r["complaint"].as_str().unwrap();
    assert!(
        complaint.contains("a viewer holds at most 64 subscriptions"),
        "{r}"
    );
    assert!(!r["close_code"].is_null(), "{r}");
}

#[test]
fn viewers_past_the_cap_get_503_and_the_run_passes() {
    let Some((r, summary)) = attacked_run("viewers", 0.25) else {
        return;
    };
    let served = r["served"].as_u64().unwrap();
    // The rest were refused: most read the 503, a few may see the socket reset first.
    assert!((1..=16).contains(&served), "{r}");
    assert!(r["busy"].as_u64().unwrap() > 0, "{r}");
    assert_eq!(summary["live"]["dropped_steps"], 0, "{summary}");
}
