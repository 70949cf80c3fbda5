//! `plant-sim simulate` as a user runs it: files, determinism, refusals.
use std::path::{Path, PathBuf};
use std::process::Command;

use controller::Controller;
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::trace::{TraceFile, EXTRA_COLUMNS, REQUIRED_COLUMNS};

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_plant-sim"))
}

fn scenarios() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn simulate(args: &[&str]) -> std::process::Output {
    bin().arg("simulate").args(args).output().unwrap()
}

#[test]
fn the_shipped_deployment_file_is_the_built_in_default() {
    let mut s = Scenario::load(&scenarios().join("deployment.toml")).unwrap();
    assert_eq!(s.name, "deployment");
    s.name.clear();
    assert_eq!(s, Scenario::default());
}

#[test]
fn every_shipped_scenario_loads() {
    let mut n = 0;
    for entry in std::fs::read_dir(scenarios()).unwrap() {
        let path = entry.unwrap().path();
        if path.extension().is_some_and(|e| e == "toml") {
            Scenario::load(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
            n += 1;
        }
    }
    assert!(n >= 5, "only {n} scenarios shipped");
}

#[test]
fn two_runs_write_bit_identical_traces_and_reports() {
    let dir = tmp("twice");
    let scenario = scenarios().join("short.toml");
    let mut outputs = Vec::new();
    for run in ["a", "b"] {
        let trace = dir.join(run).join("trace.csv");
        let out = simulate(&[
            "--scenario",
            scenario.to_str().unwrap(),
            "--out",
            trace.parent().unwrap().to_str().unwrap(),
        ]);
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let stdout = String::from_utf8_lossy(&out.stdout).into_owned();
        assert!(
            stdout.contains("tether length error") && stdout.contains("ISV"),
            "{stdout}"
        );
        outputs.push((
            std::fs::read(&trace).unwrap(),
            std::fs::read(dir.join(run).join("report.json")).unwrap(),
        ));
    }
    assert_eq!(outputs[0].0, outputs[1].0, "traces differ");
    assert_eq!(outputs[0].1, outputs[1].1, "reports differ");
    let report: serde_json::Value = serde_json::from_slice(&outputs[0].1).unwrap();
    for key in [
        "tether_length_error",
        "reel_speed_error",
        "position_error",
        "velocity_error",
        "elongation",
        "peak_tension",
        "peak_thrust",
        "peak_thrust_norm",
        "peak_voltage",
        "isv",
    ] {
        assert!(report.get(key).is_some(), "report.json lacks {key}");
    }
    for key in ["min", "max", "max_abs", "ss_min", "ss_max", "ss_max_abs"] {
        assert!(
            report["position_error"][key].is_f64(),
            "position_error.{key}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_trace_has_the_documented_columns_and_parses_back_to_the_same_f64() {
    let dir = tmp("columns");
    let trace = dir.join("trace.csv");
    let scenario = scenarios().join("short.toml");
    // PD only: the replay below runs the PD law in this process.
    let out = simulate(&[
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        trace.parent().unwrap().to_str().unwrap(),
        "--pd-only",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let file = TraceFile::read(&trace).unwrap();
    let (header, rows) = (&file.header, &file.rows);
    assert_eq!(header[..31], REQUIRED_COLUMNS);
    assert_eq!(header[31..], EXTRA_COLUMNS);
    assert!(file.skipped.is_empty(), "{:?}", file.skipped);
    assert_eq!(rows.len(), 2001, "one row per step, both ends included");
    // Replay the same scenario in this process: every state value in the file must parse back
    // to exactly the f64 the plant held.
    let s = Scenario::load(&scenario).unwrap();
    let mut sim = s.simulation();
    let mut c = Controller::new(s.controller_config());
    let mut cmd = msgs::Command::ZERO;
    for row in rows {
        let state = sim.state();
        c.step(&state, &mut cmd).unwrap();
        assert_eq!(row[0].parse::<f64>().unwrap(), state.t);
        for k in 0..18 {
            assert_eq!(
                row[1 + k].parse::<f64>().unwrap().to_bits(),
                state.y[k].to_bits(),
                "{}",
                header[1 + k]
            );
        }
        for j in 0..3 {
            assert_eq!(row[22 + j].parse::<f64>().unwrap(), cmd.nu[j]);
        }
        for k in 0..6 {
            assert_eq!(row[25 + k].parse::<f64>().unwrap(), cmd.u[k]);
        }
        if !sim.is_done() {
            sim.advance(&cmd);
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn every_writes_one_row_per_interval() {
    let dir = tmp("every");
    let trace = dir.join("trace.csv");
    let scenario = scenarios().join("short.toml");
    let out = simulate(&[
        "--scenario",
        scenario.to_str().unwrap(),
        "--out",
        trace.parent().unwrap().to_str().unwrap(),
        "--every",
        "0.5",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let times = TraceFile::read(&trace).unwrap().numbers("t");
    assert_eq!(times.len(), 41);
    assert_eq!(times[1], 0.5);
    assert_eq!(*times.last().unwrap(), 20.0);
    let bad = simulate(&[
        "--out",
        trace.parent().unwrap().to_str().unwrap(),
        "--every",
        "0.015",
    ]);
    assert!(!bad.status.success());
    assert_eq!(
        String::from_utf8_lossy(&bad.stderr).trim(),
        "plant-sim: --every 0.015 is not allowed: it must be a positive whole number of control \
         periods (dt = 0.01 s)"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_refused_scenario_says_why_and_writes_nothing() {
    let dir = tmp("refused");
    std::fs::create_dir_all(&dir).unwrap();
    let cases = [
        (
            "dt = 0.0\n",
            "scenario key `dt` = 0 is not allowed: must be finite and > 0 [s]",
        ),
        (
            "[plant]\nm = -5.0\n",
            "scenario key `plant.m` = -5 is not allowed: must be > 0 (a physical quantity)",
        ),
        (
            "[gains]\nkp = 1.0\n",
            "unknown field `kp`, expected one of `kp1`, `kd1`, `kp2`, `kd2`",
        ),
    ];
    for (i, (text, message)) in cases.iter().enumerate() {
        let file = dir.join(format!("bad{i}.toml"));
        std::fs::write(&file, text).unwrap();
        let out_dir = dir.join(format!("out{i}"));
        let out = simulate(&[
            "--scenario",
            file.to_str().unwrap(),
            "--out",
            out_dir.to_str().unwrap(),
        ]);
        assert!(!out.status.success());
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(stderr.contains(message), "{stderr}");
        assert!(!out_dir.exists(), "a refused scenario must write nothing");
    }
    let out = simulate(&[
        "--scenario",
        "/nonexistent/x.toml",
        "--out",
        dir.join("o").to_str().unwrap(),
    ]);
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("cannot read scenario /nonexistent/x.toml")
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn simulate_flies_a_scenarios_fixed_gain_and_the_controller_process_refuses_it() {
    let dir = tmp("fixed-gain");
    std::fs::create_dir_all(&dir).unwrap();
    let tether = Path::new(env!("CARGO_MANIFEST_DIR")).join("../policies/tether.policy");
    let write = |name: &str, policies: &str| {
        let p = dir.join(name);
        std::fs::write(
            &p,
            format!(
                "duration = 20.0\nsettle_time = 2.0\n[policies]\ntether = \"{}\"\n{policies}",
                tether.display()
            ),
        )
        .unwrap();
        p
    };
    let fixed = write("fixed.toml", "fixed_gain = { kp = 10.0, kd = 4.0 }\n");
    let none = write("none.toml", "satellite = \"none\"\n");
    let report = |scenario: &Path, out: &str| -> serde_json::Value {
        let o = simulate(&[
            "--scenario",
            scenario.to_str().unwrap(),
            "--out",
            dir.join(out).to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let said = String::from_utf8_lossy(&o.stdout).to_string();
        if out == "fixed" {
            assert!(
                said.contains("satellite none, fixed gain kp 10 s^-2, kd 4 s^-1"),
                "{said}"
            );
        }
        serde_json::from_str(&std::fs::read_to_string(dir.join(out).join("report.json")).unwrap())
            .unwrap()
    };
    let (f, n) = (report(&fixed, "fixed"), report(&none, "none"));
    // The gain closes the satellites' loop: centimetres to millimetres.
    let e = |r: &serde_json::Value| r["position_error"]["ss_max_abs"].as_f64().unwrap();
    assert!(e(&f) < 0.2 * e(&n), "{} vs {}", e(&f), e(&n));
    // The controller process flies policy files only: `sil run`'s plan refuses the gain.
    let s = Scenario::load(&fixed).unwrap();
    let err = plant_sim::closed_loop::policies::plan_policies(
        &plant_sim::closed_loop::policies::PolicyArgs::default(),
        &s,
    )
    .unwrap_err()
    .to_string();
    assert_eq!(
        err,
        "the scenario's [policies] fixed_gain (kp 10 s^-2, kd 4 s^-1) flies only in-process \
         (plant-sim simulate, plant-sim campaign, trainer eval); the controller process flies \
         policy files: remove fixed_gain from the scenario, or fly --satellite-policy FILE or \
         --pd-only"
    );
    // A --satellite-policy flag takes the satellite slot back from the gain.
    let args = plant_sim::closed_loop::policies::PolicyArgs {
        satellite_policy: Some(tether.with_file_name("satellite.policy")),
        ..Default::default()
    };
    let plan = plant_sim::closed_loop::policies::plan_policies(&args, &s).unwrap();
    assert!(plan.fixed_gain.is_none() && plan.satellite.is_some());
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn out_is_a_folder_an_earlier_run_in_it_is_kept_unless_force_and_bad_input_exits_2() {
    let dir = tmp("out-folder");
    let scenario = scenarios().join("short.toml");
    let out = dir.join("run");
    let run = |extra: &[&str]| {
        let mut args = vec![
            "--pd-only",
            "--no-mcap",
            "--scenario",
            scenario.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        simulate(&args)
    };
    let first = run(&[]);
    assert!(
        first.status.success(),
        "{}",
        String::from_utf8_lossy(&first.stderr)
    );
    let trace = std::fs::read(out.join("trace.csv")).unwrap();
    assert!(out.join("report.json").is_file());
    // An earlier run's folder is refused, naming its files, and left as it was.
    std::fs::write(out.join("trace.csv"), b"kept").unwrap();
    let again = run(&[]);
    assert_eq!(again.status.code(), Some(2));
    let err = String::from_utf8_lossy(&again.stderr);
    assert!(
        err.contains("already holds a run's files (trace.csv, report.json)")
            && err.contains("--force"),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("trace.csv")).unwrap(), b"kept");
    // --force replaces them.
    let forced = run(&["--force"]);
    assert!(
        forced.status.success(),
        "{}",
        String::from_utf8_lossy(&forced.stderr)
    );
    assert_eq!(std::fs::read(out.join("trace.csv")).unwrap(), trace);
    // A file name given as --out (the old form) is refused with the folder to give.
    let csv = dir.join("x").join("trace.csv");
    let o = simulate(&["--pd-only", "--out", csv.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("names a file; --out is the folder")
            && err.contains(&format!("--out {}", dir.join("x").display())),
        "{err}"
    );
    assert!(!csv.exists());
    // A policy of the wrong role: exit 2 (not done), as every command gives for bad input.
    let satellite = Path::new(env!("CARGO_MANIFEST_DIR")).join("../policies/satellite.policy");
    if satellite.is_file() {
        let o = simulate(&[
            "--tether-policy",
            satellite.to_str().unwrap(),
            "--scenario",
            scenario.to_str().unwrap(),
            "--out",
            dir.join("wrong-role").to_str().unwrap(),
        ]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}",
            String::from_utf8_lossy(&o.stderr)
        );
        assert!(!dir.join("wrong-role").exists());
    }
    let _ = std::fs::remove_dir_all(&dir);
}
