//! Lockstep SIL runs: deterministic, lossless, identical to the in-process simulation.
mod common;

use std::time::Duration;

use common::*;
use plant_sim::closed_loop::trace::TraceFile;

const WATCHDOG: Duration = Duration::from_secs(120);

fn sil_run(
    out: &std::path::Path,
    scenario: &std::path::Path,
    extra: &[&str],
) -> std::process::Output {
    let mut cmd = sil();
    cmd.arg("run")
        .arg("--scenario")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .arg("--quiet")
        .args(extra);
    output_within(cmd, WATCHDOG, "sil run")
}

#[test]
fn a_lockstep_sil_trace_is_byte_identical_to_simulate_and_holds_every_step() {
    let dir = tmp("identical");
    let scen = scenario("brief");
    // By default both fly what the scenario says (the shipped policies); with --pd-only both
    // fly the PD baseline. Either way the traces agree byte for byte.
    for (name, extra) in [("default", &[][..]), ("pd", &["--pd-only"][..])] {
        let out = sil_run(&dir.join(format!("sil-{name}")), &scen, extra);
        assert!(
            out.status.success(),
            "sil failed: {}\n{}",
            String::from_utf8_lossy(&out.stderr),
            std::fs::read_to_string(dir.join(format!("sil-{name}/summary.json")))
                .unwrap_or_default()
        );
        let mut sim = plant_sim();
        sim.arg("simulate")
            .arg("--scenario")
            .arg(&scen)
            .arg("--out")
            .arg(dir.join(format!("sim-{name}")))
            .args(extra);
        let s = output_within(sim, WATCHDOG, "plant-sim simulate");
        assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
        let a = std::fs::read(dir.join(format!("sil-{name}/trace.csv"))).unwrap();
        let b = std::fs::read(dir.join(format!("sim-{name}/trace.csv"))).unwrap();
        assert!(
            a == b,
            "{name}: the SIL trace differs from simulate's ({} vs {} bytes)",
            a.len(),
            b.len()
        );
    }

    // Lossless: one row per step, steps 0..=N in order.
    let trace = TraceFile::read(&dir.join("sil-pd/trace.csv")).unwrap();
    assert!(trace.skipped.is_empty(), "{:?}", trace.skipped);
    let steps: Vec<u64> = trace
        .text("step")
        .iter()
        .map(|k| k.parse().unwrap())
        .collect();
    assert_eq!(steps, (0..=500).collect::<Vec<u64>>());

    let summary = json(&dir.join("sil-pd/summary.json"));
    assert_eq!(summary["mode"], "lockstep");
    assert_eq!(summary["steps"], 501);
    assert_eq!(summary["steps_planned"], 501);
    assert_eq!(summary["passed"], true);
    for k in [
        "controller_restarts",
        "missed_commands",
        "safe_mode_steps",
        "sequence_gaps",
    ] {
        assert_eq!(summary[k], 0, "{k}");
    }
    let timing = json(&dir.join("sil-pd/timing.json"));
    for k in [
        "round_trip_us",
        "compute_us",
        "controller_wake_us",
        "machine_floor_us",
    ] {
        for f in ["count", "min", "p50", "p99", "p999", "max", "histogram"] {
            assert!(timing[k].get(f).is_some(), "timing.json {k}.{f} missing");
        }
    }
    assert_eq!(timing["round_trip_us"]["count"], 501);
    assert!(dir.join("sil-pd/report.md").is_file());
}

#[test]
fn a_lockstep_sil_trace_with_sensor_noise_and_saturation_is_byte_identical_to_simulate() {
    let dir = tmp("noisy");
    let scen = scenario("noisy");
    let out = sil_run(&dir.join("sil"), &scen, &[]);
    assert!(
        out.status.success(),
        "sil failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut sim = plant_sim();
    sim.arg("simulate")
        .arg("--scenario")
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("sim"));
    let s = output_within(sim, WATCHDOG, "plant-sim simulate");
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let a = std::fs::read(dir.join("sil/trace.csv")).unwrap();
    let b = std::fs::read(dir.join("sim/trace.csv")).unwrap();
    assert!(
        a == b,
        "the noisy SIL trace differs from simulate's ({} vs {} bytes)",
        a.len(),
        b.len()
    );
    // The noise and the saturation did something: commands were clipped.
    let report = json(&dir.join("sim/report.json"));
    assert!(report["clipped_commands"].as_u64().unwrap() > 0, "{report}");
    assert!(report["peak_thrust"].as_f64().unwrap() <= 0.05, "{report}");
}

#[test]
fn a_lockstep_sil_trace_flown_on_the_navigation_filter_is_byte_identical_to_simulate() {
    let dir = tmp("estimated");
    let scen = scenario("estimated");
    // With the shipped policies (the default) and with PD alone: the estimate travels back in
    // each command and the plant writes it.
    for (name, extra) in [("default", &[][..]), ("pd", &["--pd-only"][..])] {
        let out = sil_run(&dir.join(format!("sil-{name}")), &scen, extra);
        assert!(
            out.status.success(),
            "sil failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let mut sim = plant_sim();
        sim.arg("simulate")
            .arg("--scenario")
            .arg(&scen)
            .arg("--out")
            .arg(dir.join(format!("sim-{name}")))
            .args(extra);
        let s = output_within(sim, WATCHDOG, "plant-sim simulate");
        assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
        let a = std::fs::read(dir.join(format!("sil-{name}/trace.csv"))).unwrap();
        let b = std::fs::read(dir.join(format!("sim-{name}/trace.csv"))).unwrap();
        assert!(
            a == b,
            "{name}: the SIL trace with the filter differs from simulate's ({} vs {} bytes)",
            a.len(),
            b.len()
        );
        let trace = TraceFile::read(&dir.join(format!("sil-{name}/trace.csv"))).unwrap();
        let (x, est) = (trace.numbers("x1"), trace.numbers("x1_est"));
        assert_eq!(est.len(), 501, "one estimate per step");
        assert!(est.iter().all(|v| v.is_finite()));
        assert!(
            x.iter().zip(&est).any(|(a, b)| a != b),
            "the estimate is not the truth"
        );
        // The estimation error, with the raw measurement's beside it, in every report.
        let summary = json(&dir.join(format!("sil-{name}/summary.json")));
        let e = &summary["report"]["estimation"];
        let (rms, raw) = (
            e["position"]["rms"].as_f64().unwrap(),
            e["position"]["raw_rms"].as_f64().unwrap(),
        );
        assert!(rms < raw, "{e}");
        let sim_report = json(&dir.join(format!("sim-{name}/report.json")));
        assert_eq!(sim_report["estimation"], *e);
        let md = std::fs::read_to_string(dir.join(format!("sil-{name}/report.md"))).unwrap();
        assert!(md.contains("Navigation filter"), "{md}");
    }
}

/// The waiting strategy changes how fast a lockstep pair goes, never what it flies: the
/// default bounded spin, the plain event sleep and busy-polling write the same trace, byte for
/// byte, and that of `plant-sim simulate`.
#[test]
fn the_lockstep_trace_is_unchanged_by_the_waiting_strategy() {
    let dir = tmp("wait-modes");
    let scen = scenario("brief");
    let mut sim = plant_sim();
    sim.arg("simulate")
        .arg("--scenario")
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("sim"));
    let s = output_within(sim, WATCHDOG, "plant-sim simulate");
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let expected = std::fs::read(dir.join("sim/trace.csv")).unwrap();
    // `--pin none`: the default pinning would put `event` on one CPU and leave the others
    // unpinned; here each strategy runs as it is, whatever `auto` makes of it.
    for (name, flags) in [
        ("spin", &[][..]),
        ("event", &["--wait", "event"][..]),
        ("busy-poll", &["--busy-poll"][..]),
        ("spin", &["--wait", "spin"][..]),
    ] {
        let out = dir.join(format!("sil-{name}-{}", flags.len()));
        let mut extra = vec!["--pin", "none"];
        extra.extend_from_slice(flags);
        let o = sil_run(&out, &scen, &extra);
        assert!(
            o.status.success(),
            "{name}: sil failed: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let timing = json(&out.join("timing.json"));
        assert_eq!(timing["conditions"]["wait"], name, "{flags:?}");
        let got = std::fs::read(out.join("trace.csv")).unwrap();
        assert!(
            got == expected,
            "--wait {name}: the trace differs from simulate's ({} vs {} bytes)",
            got.len(),
            expected.len()
        );
    }
}

/// The default wait spins only while the peer answers within the spin's bound: a controller
/// with no plant to serve sleeps, so waiting costs it (almost) no CPU time. A controller that
/// spun without bound would use all the CPU it was given.
#[test]
fn a_waiting_controller_burns_no_core() {
    let p = prefix("idle");
    let mut c = controller();
    c.args([
        "run",
        "--prefix",
        &p,
        "--mode",
        "pd",
        "--no-swap",
        "--stale-after",
        "4",
    ])
    .stdout(std::process::Stdio::null())
    .stderr(std::process::Stdio::piped());
    let mut child = c.spawn().expect("controller starts");
    let getconf = std::process::Command::new("getconf")
        .arg("CLK_TCK")
        .output()
        .expect("getconf CLK_TCK");
    let tick_hz: f64 = String::from_utf8_lossy(&getconf.stdout)
        .trim()
        .parse()
        .unwrap();
    let cpu = |pid: u32| -> f64 {
        // utime and stime, fields 14 and 15 of /proc/PID/stat, in clock ticks.
        let stat = std::fs::read_to_string(format!("/proc/{pid}/stat")).unwrap();
        let after = &stat[stat.rfind(')').unwrap() + 2..];
        let f: Vec<&str> = after.split(' ').collect();
        let ticks: u64 = f[11].parse::<u64>().unwrap() + f[12].parse::<u64>().unwrap();
        ticks as f64 / tick_hz
    };
    // Past its start (node, ports), then 2 s of waiting for a plant that never comes.
    std::thread::sleep(Duration::from_millis(700));
    let (c0, t0) = (cpu(child.id()), std::time::Instant::now());
    std::thread::sleep(Duration::from_secs(2));
    let (c1, waited) = (cpu(child.id()), t0.elapsed().as_secs_f64());
    let _ = child.kill();
    let _ = child.wait();
    let share = (c1 - c0) / waited;
    assert!(
        share < 0.1,
        "the waiting controller used {:.2} s of CPU in {waited:.2} s ({:.0} %)",
        c1 - c0,
        share * 100.0
    );
}

#[test]
fn a_lockstep_sil_run_with_a_lost_thruster_detects_it_and_flies_pd_on_the_thrusters_as_simulate_does(
) {
    let dir = tmp("thruster-lost");
    let scen = scenario("thruster-lost");
    let out = sil_run(&dir.join("sil"), &scen, &[]);
    assert!(
        out.status.success(),
        "sil failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut sim = plant_sim();
    sim.arg("simulate")
        .arg("--scenario")
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("sim"));
    let s = output_within(sim, WATCHDOG, "plant-sim simulate");
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    let a = std::fs::read(dir.join("sil/trace.csv")).unwrap();
    let b = std::fs::read(dir.join("sim/trace.csv")).unwrap();
    assert!(
        a == b,
        "the SIL trace with the fault differs from simulate's"
    );
    let summary = json(&dir.join("sil/summary.json"));
    let f = &summary["faults"];
    assert_eq!(f["detector"], true, "{f}");
    assert_eq!(f["injected"]["kind"], "thruster_lost", "{f}");
    let at = f["detected"]["satellite_at"].as_f64().unwrap();
    assert!((4.0..8.0).contains(&at), "{f}");
    assert!(f["detected"]["tether_at"].is_null(), "{f}");
    assert_eq!(f["reallocation"]["gain"], 1.0, "{f}");
    assert_eq!(
        f["reallocation"]["max_shift_m"], 0.3,
        "the scenario's bound: {f}"
    );
    // The trace's flags: the satellite level flagged from the detection on, never before.
    let trace = TraceFile::read(&dir.join("sil/trace.csv")).unwrap();
    let (t, flags) = (trace.numbers("t"), trace.numbers("flags"));
    let bit = msgs::command_flags::SATELLITE_FAULT_DETECTED;
    for (t, f) in t.iter().zip(&flags) {
        assert_eq!((*f as u32) & bit != 0, *t >= at - 1e-9, "t = {t}");
    }
    let md = std::fs::read_to_string(dir.join("sil/report.md")).unwrap();
    assert!(md.contains("## Faults"), "{md}");
    assert!(
        md.contains(&format!(
            "found the satellite level failing at t = {at} s and took the satellite policy's term off"
        )),
        "{md}"
    );
    assert!(
        md.contains(
            "two tethers carried PD's command for the lost axis, as a tension difference \
             (share 1, reference shifts of at most 0.3 m)"
        ),
        "{md}"
    );
}

#[test]
fn two_lockstep_runs_in_parallel_give_identical_results() {
    let dir = tmp("parallel");
    let scen = scenario("brief");
    let (a, b) = (dir.join("a"), dir.join("b"));
    let (sa, sb) = (scen.clone(), scen.clone());
    // With the default policies: the learned terms are as deterministic as PD.
    let ta = std::thread::spawn(move || sil_run(&a, &sa, &[]));
    let tb = std::thread::spawn(move || sil_run(&b, &sb, &[]));
    let (oa, ob) = (ta.join().unwrap(), tb.join().unwrap());
    assert!(
        oa.status.success(),
        "{}",
        String::from_utf8_lossy(&oa.stderr)
    );
    assert!(
        ob.status.success(),
        "{}",
        String::from_utf8_lossy(&ob.stderr)
    );
    let ja = json(&dir.join("a/summary.json"));
    let jb = json(&dir.join("b/summary.json"));
    assert_ne!(ja["prefix"], jb["prefix"], "each run has its own prefix");
    assert_eq!(ja["report"], jb["report"]);
    assert_eq!(ja["steps"], 501);
    assert_eq!(jb["steps"], 501);
    let ta = std::fs::read(dir.join("a/trace.csv")).unwrap();
    let tb = std::fs::read(dir.join("b/trace.csv")).unwrap();
    assert!(ta == tb, "parallel runs gave different traces");
}

#[test]
fn failed_pass_criteria_make_sil_exit_non_zero_and_say_which() {
    let dir = tmp("passfail");
    let scen = dir.join("strict.toml");
    std::fs::write(
        &scen,
        "name = \"strict\"\nduration = 2.0\nsettle_time = 1.0\n[pass]\nmax_position_error = 1e-9\n",
    )
    .unwrap();
    let mut cmd = sil();
    cmd.arg("run")
        .arg("--scenario")
        .arg(&scen)
        .arg("--out")
        .arg(dir.join("o"));
    let out = output_within(cmd, WATCHDOG, "sil run");
    assert_eq!(out.status.code(), Some(1));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("FAILED"), "{stdout}");
    assert!(
        stdout.contains("exceeds [pass] max_position_error = 0.000000001"),
        "{stdout}"
    );
    let summary = json(&dir.join("o/summary.json"));
    assert_eq!(summary["passed"], false);
    assert_eq!(summary["steps"], 201, "the run itself completed");
}
