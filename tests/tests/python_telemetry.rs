//! The Python telemetry example (`examples/python/telemetry.py`, iceoryx2's Python package)
//! follows a running realtime SIL and receives every state of its window, in order. Skipped,
//! with one line naming what is missing and the command that installs it, only when python3 or
//! the iceoryx2 package is absent (`TTFS_REQUIRE_ALL=1`, as `.ci/run` sets, makes it a failure).
mod common;

use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;

const WATCHDOG: Duration = Duration::from_secs(60);

#[test]
fn the_python_example_receives_every_state_of_a_realtime_run_in_order() {
    if let Some(why) = python_missing(&["python3"], &["iceoryx2"]) {
        xtask::skip(file!(), &why, &[]);
        return;
    }
    let dir = tmp("python");
    let out = dir.join("run");
    // 5 s: shorter than the deployment's 10 s settle time, which a run may be.
    let mut run = sil();
    run.args([
        "run",
        "--mode",
        "realtime",
        "--duration",
        "5",
        "--quiet",
        "--out",
    ])
    .arg(&out)
    .stdout(Stdio::null())
    .stderr(Stdio::piped());
    let mut child = run.spawn().unwrap();
    wait_for_file(&out.join("prefix"), WATCHDOG);
    let prefix = std::fs::read_to_string(out.join("prefix")).unwrap();
    let script =
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../examples/python/telemetry.py");
    let mut py = Command::new("python3");
    py.arg(&script)
        .args(["--prefix", prefix.trim(), "--seconds", "30", "--quiet"]);
    let o = output_within(py, WATCHDOG, "telemetry.py");
    let status = wait_or_kill(&mut child, WATCHDOG, "sil run --mode realtime");
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(
        o.status.success(),
        "telemetry.py failed: {stderr}\n{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(status.success(), "sil run failed");
    let stdout = String::from_utf8_lossy(&o.stdout);
    let last = stdout
        .lines()
        .last()
        .expect("telemetry.py printed its summary");
    let s: serde_json::Value = serde_json::from_str(last).unwrap();
    assert_eq!(s["in_order_without_gaps"], true, "{s}");
    assert_eq!(s["final_state_seen"], true, "{s}");
    assert_eq!(s["last_step"], 500, "{s}");
    let (first, n) = (
        s["first_step"].as_u64().unwrap(),
        s["states"].as_u64().unwrap(),
    );
    assert_eq!(n, 500 - first + 1, "a state of the window is missing: {s}");
    assert!(n > 100, "the window is too short to mean anything: {s}");
    assert!(s["commands"].as_u64().unwrap() > 0, "{s}");
    // The run itself: 5 s of a 10 s-settle scenario has no steady state, and says so.
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["steady_state"]["available"], false, "{summary}");
    let _ = std::fs::remove_dir_all(&dir);
}
