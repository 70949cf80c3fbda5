//! Faults in SIL runs: a killed controller, a killed plant, a stop request.
mod common;

use std::process::Stdio;
use std::time::{Duration, Instant};

use common::*;
use plant_sim::closed_loop::timing::Applied;

const WATCHDOG: Duration = Duration::from_secs(60);

/// These tests kill processes and clean up after killed ones: a run's start removes the
/// iceoryx2 nodes of dead processes, which would take the evidence another test's controller
/// is reading ("killed or crashed" against "exited"). They run one at a time.
static SERIAL: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn serial() -> std::sync::MutexGuard<'static, ()> {
    SERIAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn read_pid(path: &std::path::Path) -> u32 {
    wait_for_file(path, WATCHDOG);
    loop {
        let t = std::fs::read_to_string(path).unwrap();
        if let Ok(p) = t.trim().parse() {
            return p;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Waits (under a watchdog) until the plant's `timing` file holds a row whose command was the
/// controller's answer; fails at once if the controller exits before that.
fn wait_for_an_answer(timing: &std::path::Path, ctl: &mut std::process::Child, limit: Duration) {
    let start = Instant::now();
    loop {
        // Before the first block is written the file is missing or empty: not yet.
        if let Ok(t) = plant_sim::closed_loop::timing::TimingFile::read(timing) {
            if t.rows.iter().any(|r| r.applied == Applied::Answer) {
                return;
            }
        }
        if let Some(st) = ctl.try_wait().unwrap() {
            let mut err = String::new();
            std::io::Read::read_to_string(ctl.stderr.as_mut().unwrap(), &mut err).unwrap();
            panic!("the controller exited ({st}) before answering a state: {err}");
        }
        assert!(
            start.elapsed() < limit,
            "no answered step in {} after {limit:?}",
            timing.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

fn kill(pid: u32, sig: &str) {
    let st = std::process::Command::new("kill")
        .arg(format!("-{sig}"))
        .arg(pid.to_string())
        .status()
        .unwrap();
    assert!(st.success(), "kill -{sig} {pid} failed");
}

#[test]
fn sigkill_of_the_controller_in_realtime_is_survived_with_a_restart_and_safe_mode() {
    let _serial = serial();
    let dir = tmp("killctl");
    let out = dir.join("o");
    let mut child = sil()
        .arg("run")
        .arg("--mode")
        .arg("realtime")
        .arg("--scenario")
        .arg(scenario("fault"))
        .arg("--out")
        .arg(&out)
        .arg("--quiet")
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let first = read_pid(&out.join("controller.pid"));
    // Let the pair fly for a while (not a timing assertion: any moment of the run will do).
    std::thread::sleep(Duration::from_millis(1200));
    kill(first, "KILL");
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    assert!(st.success(), "the run did not complete: {summary:#}");
    assert_eq!(summary["controller_restarts"], 1, "{summary:#}");
    let exits = summary["controller_exits"].as_array().unwrap();
    assert!(
        exits[0]["status"].as_str().unwrap().contains("signal 9"),
        "{summary:#}"
    );
    assert_eq!(exits[0]["pid"], first);
    let safe = summary["safe_mode_steps"].as_u64().unwrap();
    assert!(
        safe > 0,
        "no safe-mode steps while the controller was down: {summary:#}"
    );
    assert_eq!(
        summary["trace_safe_mode_rows"], safe,
        "every safe step is marked in the trace"
    );
    assert_eq!(
        summary["non_finite_trace_values"], 0,
        "a NaN reached the plant"
    );
    assert_eq!(
        summary["steps"], 401,
        "every step of the realtime run was recorded"
    );
    // The restarted controller took over again: the last steps were answered.
    assert_eq!(last_applied(&out.join("timing.csv")), Applied::Answer);
}

#[test]
fn sigkill_of_the_plant_makes_the_controller_exit_saying_why() {
    let _serial = serial();
    let dir = tmp("killplant");
    let prefix = prefix("killplant");
    let mut plant = plant_sim()
        .args([
            "serve",
            "--mode",
            "realtime",
            "--duration",
            "30",
            "--prefix",
            &prefix,
        ])
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut ctl = controller()
        // A loaded machine may start the plant slowly: no stale verdict before it flies.
        .args(["run", "--prefix", &prefix, "--stale-after", "30"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Kill only once the pair flies: the plant's timing.csv shows a step the controller
    // answered (the plant writes it in 64 KiB blocks, a few seconds of a realtime run).
    wait_for_an_answer(&dir.join("timing.csv"), &mut ctl, WATCHDOG);
    assert!(
        ctl.try_wait().unwrap().is_none(),
        "the controller stopped early"
    );
    plant.kill().unwrap(); // SIGKILL
    plant.wait().unwrap();
    let killed = Instant::now();
    let st = wait_or_kill(&mut ctl, WATCHDOG, "controller run");
    let took = killed.elapsed();
    let mut err = String::new();
    std::io::Read::read_to_string(ctl.stderr.as_mut().unwrap(), &mut err).unwrap();
    eprintln!("the controller exited {took:?} after the plant's SIGKILL: {err}");
    // Exit 2: not done (docs/cli.md), the peer died.
    assert_eq!(st.code(), Some(2), "{err}");
    assert!(
        err.contains("the plant vanished after answering step"),
        "{err}"
    );
    assert!(err.contains("killed or crashed"), "{err}");
}

#[test]
fn sigterm_stops_both_processes_and_keeps_what_was_recorded() {
    let _serial = serial();
    let dir = tmp("sigterm");
    let out = dir.join("o");
    let mut child = sil()
        .args(["run", "--mode", "realtime", "--duration", "30", "--quiet"])
        .arg("--scenario")
        .arg(scenario("brief"))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let plant = read_pid(&out.join("plant.pid"));
    std::thread::sleep(Duration::from_millis(800));
    kill(child.id(), "TERM");
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    assert_eq!(st.code(), Some(1), "an interrupted run does not pass");
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["stopped_by_signal"], true, "{summary:#}");
    let steps = summary["steps"].as_u64().unwrap();
    assert!(steps > 0 && steps < 3001, "{summary:#}");
    assert!(summary["failures"]
        .to_string()
        .contains("interrupted by signal 15"));
    assert!(out.join("report.md").is_file() && out.join("timing.json").is_file());
    assert!(
        !std::path::Path::new(&format!("/proc/{plant}")).exists()
            || std::fs::read_to_string(format!("/proc/{plant}/stat"))
                .is_ok_and(|s| s.contains(") Z")),
        "the plant is still running"
    );
}

/// The nodes of run `prefix` that iceoryx2's node list shows, as (role, dead).
fn nodes_of(prefix: &str) -> Vec<(String, bool)> {
    use iceoryx2::node::{NodeState, NodeView};
    use iceoryx2::prelude::*;
    let mut found = Vec::new();
    let config = msgs::ipc::config();
    Node::<ipc::Service>::list(&config, |state| {
        let (details, dead) = match &state {
            NodeState::Alive(v) => (v.details().clone(), false),
            NodeState::Dead(v) => (v.details().clone(), true),
            _ => (None, false),
        };
        if let Some(d) = details {
            let name = d.name().as_str().to_string();
            if let Some(role) = name.strip_prefix(&format!("{prefix}/")) {
                found.push((role.to_string(), dead));
            }
        }
        CallbackProgression::Continue
    })
    .unwrap();
    found.sort();
    found
}

#[test]
fn the_stale_resources_of_a_killed_run_are_cleaned_at_the_next_start() {
    let _serial = serial();
    let dir = tmp("stale");
    let prefix = prefix("stale");
    let mut plant = plant_sim()
        .args([
            "serve",
            "--mode",
            "realtime",
            "--duration",
            "30",
            "--prefix",
            &prefix,
        ])
        .arg("--out")
        .arg(&dir)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let mut ctl = controller()
        .args(["run", "--prefix", &prefix])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let has = |role: &str| nodes_of(&prefix).iter().any(|(r, _)| r == role);
    while !(has("plant") && has("controller")) {
        assert!(start.elapsed() < WATCHDOG, "the pair never showed up");
        std::thread::sleep(Duration::from_millis(20));
    }
    ctl.kill().unwrap();
    plant.kill().unwrap();
    ctl.wait().unwrap();
    plant.wait().unwrap();
    let listed = nodes_of(&prefix);
    assert!(
        listed.iter().all(|(_, dead)| *dead)
            && listed.contains(&("plant".to_string(), true))
            && listed.contains(&("controller".to_string(), true)),
        "every node of the run is listed dead after SIGKILL: {listed:?}"
    );
    // The next start (any ttfs node) cleans them.
    let _node = msgs::ipc::node(&crate::prefix("stale-next"), msgs::ipc::Role::Plant).unwrap();
    assert_eq!(
        nodes_of(&prefix),
        vec![],
        "the killed run's nodes were not cleaned"
    );
}

/// A controller restarted after a crash resumes with the policy it had accepted, not its
/// start policy: the controller keeps each accepted file in the run's `policy-store/`
/// before it acknowledges the swap, and reads the store when it starts.
#[test]
fn a_restarted_controller_resumes_with_the_policy_it_had_accepted() {
    let _serial = serial();
    let dir = tmp("killswap");
    let (t1, t2) = (dir.join("t1.pol"), dir.join("t2.pol"));
    init_policy("tether", 1, &t1);
    init_policy("tether", 2, &t2);
    let out = dir.join("o");
    let mut child = sil()
        .args(["run", "--mode", "realtime", "--quiet", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(scenario("fault"))
        .arg("--tether-policy")
        .arg(&t1)
        .arg("--swap")
        .arg(format!("0.5:{}", t2.display()))
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let first = read_pid(&out.join("controller.pid"));
    // The swap's outcome is on disk before its sender is acknowledged.
    let record = out.join("policy-swaps.jsonl");
    let waiting = Instant::now();
    while !std::fs::read_to_string(&record).is_ok_and(|t| t.contains("\"accepted\"")) {
        assert!(waiting.elapsed() < WATCHDOG, "the swap was never accepted");
        std::thread::sleep(Duration::from_millis(5));
    }
    kill(first, "KILL");
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    assert!(st.success(), "the run did not complete: {summary:#}");
    assert_eq!(summary["controller_restarts"], 1, "{summary:#}");
    let swap = &summary["policy_swaps"][0];
    assert_eq!(swap["outcome"], "accepted", "{summary:#}");
    let at = swap["at_step"].as_u64().unwrap();
    let col = policy_column(&out.join("trace.csv"));
    let started = &col[0].1;
    // The first row a controller answered with another policy (safe-mode rows, hash 0, are
    // the plant's): the swap, or the restarted controller if the kill came first.
    let safe = |h: &String| h.trim_start_matches('0').is_empty();
    let (first_changed, swapped) = col
        .iter()
        .find(|(_, h)| h != started && !safe(h))
        .expect("the trace never shows the swapped policy");
    assert!(*first_changed >= at, "{first_changed} < {at}");
    // After the restart the controller answers again, with the swapped policy.
    assert_eq!(last_applied(&out.join("timing.csv")), Applied::Answer);
    assert_eq!(
        &col.last().unwrap().1,
        swapped,
        "the restarted controller went back to its start policy"
    );
    let ctl_log = std::fs::read_to_string(out.join("controller.log")).unwrap_or_default();
    assert!(ctl_log.contains("policy store: resumed"), "{ctl_log}");
}

/// A restarted controller flies only a stored policy this run accepted: a valid policy file
/// put into `policy-store/` by anyone else (under a name of the store's own form) is refused (and said so in controller.log,
/// summary.json and report.md), a FIFO there does not block the controller, and the run goes
/// on with the start policy.
#[test]
fn a_restarted_controller_refuses_a_stored_policy_this_run_never_accepted() {
    let _serial = serial();
    let dir = tmp("foreignstore");
    let (t1, foreign) = (dir.join("t1.pol"), dir.join("foreign.pol"));
    init_policy("tether", 1, &t1);
    init_policy("tether", 9, &foreign);
    let out = dir.join("o");
    let mut child = sil()
        .args(["run", "--mode", "realtime", "--quiet", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(scenario("fault"))
        .arg("--tether-policy")
        .arg(&t1)
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let first = read_pid(&out.join("controller.pid"));
    let store = out.join("policy-store");
    wait_for_file(&store, WATCHDOG);
    // Into the run, as the SIGKILL test above: a controller killed within its first
    // milliseconds, while iceoryx2 creates its policy service, is another fault than this one.
    std::thread::sleep(Duration::from_millis(1200));
    // Under the names the store gives its own files.
    let foreign_hash = format!("{:08x}", policy_hash(&foreign));
    std::fs::copy(&foreign, store.join(store_name("tether", &foreign))).unwrap();
    let fifo = store.join(format!("satellite-{}.policy", "0bad".repeat(16)));
    assert!(std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .unwrap()
        .success());
    kill(first, "KILL");
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    assert!(st.success(), "the run did not complete: {summary:#}");
    assert_eq!(summary["controller_restarts"], 1, "{summary:#}");
    let ctl_log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(
        !ctl_log.contains("policy store: resumed"),
        "a policy never pushed was resumed: {ctl_log}"
    );
    let events = summary["policy_store"].as_array().unwrap();
    let refused = |role: &str| {
        events
            .iter()
            .find(|e| e["role"] == role && e["outcome"] == "refused")
            .unwrap_or_else(|| panic!("no refused {role} file in {summary:#}"))
    };
    assert_eq!(refused("tether")["hash"], foreign_hash.as_str());
    assert!(refused("satellite")["detail"]
        .as_str()
        .unwrap()
        .contains("FIFO"));
    // The restarted controller answers again, with the start policy.
    assert_eq!(last_applied(&out.join("timing.csv")), Applied::Answer);
    let col = policy_column(&out.join("trace.csv"));
    assert_eq!(
        col.last().unwrap().1,
        col[0].1,
        "the restarted controller does not fly its start policy"
    );
    let flown = summary["policies_flown"].as_array().unwrap();
    assert!(
        flown.iter().all(|p| p["hash"] != foreign_hash.as_str()),
        "{summary:#}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("## Policy store") && report.contains(&foreign_hash),
        "{report}"
    );
}

/// A controller restarted after a crash falls back to the newest accepted policy whose stored
/// file is good: a run accepts t2 then t3 for the tether, t3's file in `policy-store/` is
/// edited before the controller is killed (it reads the store only at start), and the
/// restarted controller refuses t3 (controller.log, summary.json, report.md) and flies t2, not
/// its start policy t1.
#[test]
fn a_restarted_controller_refuses_an_edited_stored_policy_and_flies_the_one_accepted_before() {
    let _serial = serial();
    let dir = tmp("fallbackstore");
    let (t1, t2, t3) = (dir.join("t1.pol"), dir.join("t2.pol"), dir.join("t3.pol"));
    init_policy("tether", 1, &t1);
    init_policy("tether", 2, &t2);
    init_policy("tether", 3, &t3);
    let (h1, h2) = (policy_hash(&t1), policy_hash(&t2));
    let out = dir.join("o");
    let mut child = sil()
        .args(["run", "--mode", "realtime", "--quiet", "--out"])
        .arg(&out)
        .arg("--scenario")
        .arg(scenario("fault"))
        .arg("--tether-policy")
        .arg(&t1)
        .arg("--swap")
        .arg(format!("0.3:{}", t2.display()))
        .arg("--swap")
        .arg(format!("0.6:{}", t3.display()))
        .stdout(Stdio::null())
        .spawn()
        .unwrap();
    let first = read_pid(&out.join("controller.pid"));
    let record = out.join("policy-swaps.jsonl");
    let waiting = Instant::now();
    while std::fs::read_to_string(&record).map_or(0, |t| t.matches("\"accepted\"").count()) < 2 {
        assert!(
            waiting.elapsed() < WATCHDOG,
            "the swaps were never accepted"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    // The store is written before the record lists a swap: both files are there, each under
    // its own name.
    let store = out.join("policy-store");
    let mut names: Vec<String> = std::fs::read_dir(&store)
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .collect();
    names.sort();
    let mut want = vec![store_name("tether", &t2), store_name("tether", &t3)];
    want.sort();
    assert_eq!(names, want);
    assert_eq!(
        std::fs::read(store.join(store_name("tether", &t2))).unwrap(),
        std::fs::read(&t2).unwrap()
    );
    // t3's file is edited: one bit of a weight.
    let t3_file = store.join(store_name("tether", &t3));
    let mut b = std::fs::read(&t3_file).unwrap();
    let n = b.len();
    b[n / 2] ^= 0x01;
    std::fs::write(&t3_file, &b).unwrap();
    kill(first, "KILL");
    let st = wait_or_kill(&mut child, WATCHDOG, "sil run");
    let summary = json(&out.join("summary.json"));
    assert!(st.success(), "the run did not complete: {summary:#}");
    assert_eq!(summary["controller_restarts"], 1, "{summary:#}");
    let ctl_log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    let events = summary["policy_store"].as_array().unwrap();
    assert_eq!(events.len(), 2, "{summary:#}");
    assert_eq!(events[0]["outcome"], "refused", "{summary:#}");
    assert_eq!(events[0]["role"], "tether");
    let detail = events[0]["detail"].as_str().unwrap();
    assert!(
        detail.contains(&format!("is not {}", sha256_hex(&t3)))
            && detail.contains(&t3_file.display().to_string()),
        "{detail}"
    );
    assert_eq!(events[1]["outcome"], "resumed", "{summary:#}");
    assert_eq!(events[1]["hash"], format!("{h2:08x}").as_str());
    assert!(
        ctl_log.contains(&format!("policy store: resumed tether policy {h2:08x}")),
        "{ctl_log}"
    );
    // The restarted controller answers again, with t2: neither t3 nor the start policy t1.
    assert_eq!(last_applied(&out.join("timing.csv")), Applied::Answer);
    let col = policy_column(&out.join("trace.csv"));
    // The satellite level flies its start policy throughout (the shipped one, when planned).
    let satellite = summary["policies"]["satellite"]["hash"]
        .as_str()
        .map(|h| u32::from_str_radix(h, 16).unwrap());
    let pair = |h| format!("{:08x}", msgs::policy::pair_hash(Some(h), satellite));
    assert_eq!(col[0].1, pair(h1));
    assert_eq!(
        col.last().unwrap().1,
        pair(h2),
        "the restarted controller does not fly t2: {ctl_log}"
    );
    let flown = summary["policies_flown"].as_array().unwrap();
    assert!(
        flown
            .iter()
            .any(|p| p["hash"] == format!("{h2:08x}").as_str() && p["from_step"].is_null()),
        "{summary:#}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("## Policy store")
            && report.contains(&format!("is not {}", sha256_hex(&t3))),
        "{report}"
    );
}
