//! Hostile peers of a running SIL: a second process trying to publish states or commands, a
//! controller stopped and continued, absurd numeric flags.
mod common;

use std::process::Stdio;
use std::time::Duration;

use common::*;
use plant_sim::closed_loop::timing::Applied;

const WATCHDOG: Duration = Duration::from_secs(60);

/// Like the fault tests, these stop and signal processes; one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn read_trimmed(path: &std::path::Path) -> String {
    wait_for_file(path, WATCHDOG);
    loop {
        let t = std::fs::read_to_string(path).unwrap();
        if !t.trim().is_empty() {
            return t.trim().to_string();
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn signal(pid: &str, sig: &str) {
    let st = std::process::Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(pid)
        .status()
        .unwrap();
    assert!(st.success(), "kill -{sig} {pid} failed");
}

fn realtime_run(out: &std::path::Path) -> std::process::Child {
    sil()
        .arg("run")
        .arg("--mode")
        .arg("realtime")
        .arg("--scenario")
        .arg(scenario("fault"))
        .arg("--pd-only")
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .stdout(Stdio::null())
        .spawn()
        .unwrap()
}

/// A run's state and command services take one publisher each: a second plant or a forger
/// of commands is refused at start with an error that names the process holding the port,
/// and the run it tried to join passes with nothing unexpected applied.
#[test]
fn a_second_publisher_of_states_or_commands_is_refused_naming_the_holder() {
    let _serial = serial();
    let dir = tmp("rogue");
    let out = dir.join("o");
    let mut child = realtime_run(&out);
    let prefix = read_trimmed(&out.join("prefix"));
    // The controller has its ports once its pid is written and the plant saw it connect;
    // any moment of the run will do (no timing assertion).
    read_trimmed(&out.join("controller.pid"));
    std::thread::sleep(Duration::from_millis(500));
    let node = msgs::ipc::aux_node(&prefix, "rogue").unwrap();
    let plant = msgs::ipc::plant_ports(&node, &prefix)
        .err()
        .expect("a second state publisher was accepted");
    let text = plant.to_string();
    assert!(
        text.starts_with(&format!(
            "another process already publishes on {prefix}/state: pid "
        )) && text.contains("plant-sim"),
        "{text}"
    );
    let ctl = msgs::ipc::controller_ports(&node, &prefix)
        .err()
        .expect("a second command publisher was accepted");
    let text = ctl.to_string();
    assert!(
        text.contains(&format!("{prefix}/command: pid ")) && text.contains("controller"),
        "{text}"
    );
    drop(node);
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    assert!(st.success(), "{summary:#}");
    assert_eq!(summary["unexpected_commands"], 0, "{summary:#}");
    assert_eq!(summary["rejected_commands"], 0, "{summary:#}");
    assert_eq!(summary["controller_restarts"], 0, "{summary:#}");
}

/// SIGSTOP then SIGCONT: the controller resumes answering (no restart, no exit), and the
/// last steps of the run are its answers, not the plant's safe command.
#[test]
fn a_stopped_and_continued_controller_resumes() {
    let _serial = serial();
    let dir = tmp("stopcont");
    let out = dir.join("o");
    let mut child = realtime_run(&out);
    let pid = read_trimmed(&out.join("controller.pid"));
    std::thread::sleep(Duration::from_millis(800));
    signal(&pid, "STOP");
    std::thread::sleep(Duration::from_millis(300));
    signal(&pid, "CONT");
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    // The stop costs safe-mode steps, which the fault scenario does not forbid.
    assert!(st.success(), "{summary:#}");
    assert_eq!(summary["controller_restarts"], 0, "{summary:#}");
    assert!(
        summary["safe_mode_steps"].as_u64().unwrap() > 0,
        "the stop left no trace: {summary:#}"
    );
    assert_eq!(last_applied(&out.join("timing.csv")), Applied::Answer);
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(log.contains("controller: finished"), "{log}");
}

/// Absurd numeric flags are refused with the reason, never a panic.
#[test]
fn absurd_numeric_flags_are_refused_without_a_panic() {
    for (args, want) in [
        (
            vec!["run", "--prefix", "ttfs-absurd", "--stale-after", "1e300"],
            "--stale-after 1e300 is not allowed",
        ),
        (
            vec![
                "push-policy",
                "--prefix",
                "ttfs-absurd",
                "--timeout",
                "1e300",
                "x.policy",
            ],
            "--timeout 1e300 is not allowed",
        ),
    ] {
        let mut c = controller();
        c.args(&args);
        let o = output_within(c, WATCHDOG, "controller");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} was accepted");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

fn alive(pid: &str) -> bool {
    std::path::Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .unwrap_or_default()
            .contains(") Z ")
}

/// A SIGKILLed sil leaves nothing flying: its plant and controller get SIGTERM from the
/// kernel (parent-death signal) and end.
#[test]
fn the_pair_dies_with_a_killed_sil() {
    let _serial = serial();
    let dir = tmp("orphans");
    let out = dir.join("o");
    let mut child = realtime_run(&out);
    let plant = read_trimmed(&out.join("plant.pid"));
    let ctl = read_trimmed(&out.join("controller.pid"));
    std::thread::sleep(Duration::from_millis(300));
    child.kill().unwrap(); // SIGKILL
    let _ = child.wait();
    let start = std::time::Instant::now();
    while (alive(&plant) || alive(&ctl)) && start.elapsed() < WATCHDOG {
        std::thread::sleep(Duration::from_millis(20));
    }
    assert!(!alive(&plant), "the plant {plant} outlived sil");
    assert!(!alive(&ctl), "the controller {ctl} outlived sil");
}

/// A run folder is one run's: a second run into a folder another run is writing is refused,
/// an earlier run's folder is refused without --force and replaced with it, and a missing
/// --swap file stops the run before anything starts.
#[test]
fn run_folders_are_not_shared_and_bad_swaps_fail_before_the_start() {
    let _serial = serial();
    let dir = tmp("folders");
    let out = dir.join("o");
    let mut first = realtime_run(&out);
    read_trimmed(&out.join("controller.pid"));
    let mut second = sil();
    second
        .args(["run", "--pd-only", "--duration", "1", "--quiet", "--out"])
        .arg(&out);
    let o = output_within(second, WATCHDOG, "sil run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("is the folder of a run that is still going"),
        "{err}"
    );
    let st = wait_or_kill(&mut first, WATCHDOG, "sil run");
    assert!(st.success());
    let summary = std::fs::read_to_string(out.join("summary.json")).unwrap();

    let mut again = sil();
    again
        .args(["run", "--pd-only", "--duration", "1", "--quiet", "--out"])
        .arg(&out);
    let o = output_within(again, WATCHDOG, "sil run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("already holds a run's files"), "{err}");
    assert_eq!(
        std::fs::read_to_string(out.join("summary.json")).unwrap(),
        summary,
        "a refused run touched the earlier run's files"
    );
    let mut forced = sil();
    forced
        .args([
            "run",
            "--pd-only",
            "--duration",
            "1",
            "--quiet",
            "--force",
            "--out",
        ])
        .arg(&out);
    let o = output_within(forced, WATCHDOG, "sil run");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_eq!(json(&out.join("summary.json"))["steps"], 101);

    let fresh = dir.join("swap");
    let mut swap = sil();
    swap.args([
        "run",
        "--duration",
        "2",
        "--quiet",
        "--swap",
        "1:missing.policy",
        "--out",
    ])
    .arg(&fresh);
    let o = output_within(swap, WATCHDOG, "sil run");
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("--swap 1:missing.policy: cannot read policy file missing.policy"),
        "{err}"
    );
    assert!(!fresh.join("trace.csv").exists());
}

/// Inputs that read without bound or blow up a run are refused before anything runs.
#[test]
fn unbounded_or_absurd_inputs_are_refused_up_front() {
    let dir = tmp("inputs");
    let mut verify = controller();
    verify.args(["policy", "verify", "/dev/zero"]);
    let o = output_within(verify, WATCHDOG, "controller policy verify");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("/dev/zero is a character device, not a regular file"),
        "{err}"
    );
    // A policy file over the limit is refused by its size, before it is read.
    let big = dir.join("big.policy");
    std::fs::File::create(&big)
        .unwrap()
        .set_len(3 << 30)
        .unwrap();
    let mut verify = controller();
    verify.arg("policy").arg("verify").arg(&big);
    let o = output_within(verify, WATCHDOG, "controller policy verify");
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("over the 16777216-byte limit"),
        "{err}"
    );
    // campaign run reads its spec and its base scenario with the same bound.
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        "scenario = \"/dev/zero\"\nsamples = 1\nseed = 1\n[arms]\npd = { pd_only = true }\n",
    )
    .unwrap();
    for (spec, want) in [
        (
            std::path::PathBuf::from("/dev/zero"),
            "/dev/zero is a character device, not a regular file",
        ),
        (spec, "/dev/zero is a character device, not a regular file"),
    ] {
        let mut c = plant_sim();
        c.args(["campaign", "run", "--quiet", "--spec"])
            .arg(&spec)
            .arg("--out")
            .arg(dir.join("c"));
        let o = output_within(c, WATCHDOG, "plant-sim campaign run");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{spec:?} was accepted");
        assert!(err.contains(want), "{spec:?}: {err}");
    }
    let empty = dir.join("empty.toml");
    std::fs::write(&empty, "# nothing\n").unwrap();
    let long_dt = dir.join("dt.toml");
    std::fs::write(&long_dt, "dt = 1000.0\nduration = 1000.0\n").unwrap();
    let long_run = dir.join("long.toml");
    std::fs::write(&long_run, "duration = 1e7\n").unwrap();
    for (scenario, want) in [
        (
            std::path::PathBuf::from("/dev/zero"),
            "/dev/zero is a character device, not a regular file",
        ),
        (empty, "it sets no key at all"),
        (long_dt, "`dt` = 1000 is not allowed: must be at most 1 s"),
        (long_run, "must be at most 10000000 control periods"),
    ] {
        let mut c = plant_sim();
        c.args(["simulate", "--pd-only", "--scenario"])
            .arg(&scenario)
            .arg("--out")
            .arg(dir.join("o"));
        let o = output_within(c, WATCHDOG, "plant-sim simulate");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{scenario:?} was accepted");
        assert!(err.contains(want), "{scenario:?}: {err}");
        assert!(!dir.join("o").join("trace.csv").exists());
    }
}

/// A plant that diverges (absurd but accepted stiffness) is reported as the plant's failure
/// with its reason, not blamed on the controller.
#[test]
fn a_diverging_plant_says_so() {
    let dir = tmp("diverge");
    let sc = dir.join("stiff.toml");
    std::fs::write(
        &sc,
        "name = \"stiff\"\nduration = 5.0\nsettle_time = 1.0\n[plant]\nE = 1.0e15\n",
    )
    .unwrap();
    let out = dir.join("o");
    let mut c = sil();
    c.args(["run", "--pd-only", "--quiet", "--scenario"])
        .arg(&sc)
        .arg("--out")
        .arg(&out);
    let o = output_within(c, WATCHDOG, "sil run");
    assert_eq!(o.status.code(), Some(1));
    let summary = json(&out.join("summary.json"));
    let failures = summary["failures"].to_string();
    assert!(
        failures.contains("the plant diverged at step"),
        "{summary:#}"
    );
}

/// Many senders at once: every `controller push-policy` gets its answer (the service takes a
/// bounded number of senders at a time; the others wait for a free one within their
/// timeout).
#[test]
fn thirty_concurrent_pushes_all_get_their_answer() {
    let _serial = serial();
    let tether = shipped_policy("tether.policy").expect("policies/tether.policy is shipped");
    let dir = tmp("pushers");
    let out = dir.join("o");
    let mut run = sil()
        .args(["run", "--mode", "realtime", "--quiet", "--scenario"])
        .arg(scenario("fault"))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let prefix = read_trimmed(&out.join("prefix"));
    read_trimmed(&out.join("controller.pid"));
    std::thread::sleep(Duration::from_millis(300));
    let pushers: Vec<_> = (0..30)
        .map(|_| {
            controller()
                .args(["push-policy", "--prefix", &prefix, "--timeout", "3"])
                .arg(&tether)
                .stdout(Stdio::null())
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    let mut failed = Vec::new();
    for p in pushers {
        let o = p.wait_with_output().unwrap();
        if !o.status.success() {
            failed.push(String::from_utf8_lossy(&o.stderr).into_owned());
        }
    }
    let st = wait_or_kill(&mut run, WATCHDOG, "sil run");
    assert!(
        failed.is_empty(),
        "{} of 30 pushes failed: {failed:?}",
        failed.len()
    );
    assert!(st.success());
}

/// A symbolic link in a run folder is an earlier run's file: a dangling `trace.csv` link or a
/// `.summary.json.tmp` link to another file is refused without --force (naming the link) and
/// removed, never followed, with it; the files they point at are never written.
#[test]
fn links_in_a_run_folder_are_refused_and_never_written_through() {
    let _serial = serial();
    let dir = tmp("links");
    let out = dir.join("o");
    std::fs::create_dir_all(&out).unwrap();
    let elsewhere = dir.join("elsewhere.csv");
    let victim = dir.join("victim");
    std::fs::write(&victim, "keep\n").unwrap();
    std::os::unix::fs::symlink(&elsewhere, out.join("trace.csv")).unwrap();
    std::os::unix::fs::symlink(&victim, out.join(".summary.json.tmp")).unwrap();
    let run = |force: bool| {
        let mut c = sil();
        c.args(["run", "--pd-only", "--duration", "1", "--quiet", "--out"])
            .arg(&out);
        if force {
            c.arg("--force");
        }
        output_within(c, WATCHDOG, "sil run")
    };
    let o = run(false);
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(
        err.contains("already holds a run's files")
            && err.contains("trace.csv, a symbolic link to")
            && err.contains(".summary.json.tmp, a symbolic link to"),
        "{err}"
    );
    assert!(
        !elsewhere.exists(),
        "the refused run wrote through the link"
    );
    let o = run(true);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(
        !elsewhere.exists(),
        "the plant wrote through the trace link"
    );
    assert_eq!(std::fs::read_to_string(&victim).unwrap(), "keep\n");
    assert!(!std::fs::symlink_metadata(out.join("trace.csv"))
        .unwrap()
        .file_type()
        .is_symlink());
    assert_eq!(json(&out.join("summary.json"))["steps"], 101);
}
