//! `plant-sim campaign`: 4 shards run as separate processes (the way an array job runs them)
//! merge to the bytes of one unsharded run, the job count changes nothing, a replay gives the
//! figures of its line, and bad specs are refused before anything runs, naming the key.
use std::path::{Path, PathBuf};

mod common;
use common::{bin, ok, policy, tmp};

/// A 10 s base scenario and a spec of `samples` samples beside it.
fn spec(dir: &Path, samples: u64, dispersion: &str) -> PathBuf {
    std::fs::write(
        dir.join("base.toml"),
        "name = \"base\"\nduration = 10.0\nsettle_time = 2.0\n[pass]\nmax_position_error = 0.5\n",
    )
    .unwrap();
    let text = format!(
        "scenario = \"base.toml\"\nsamples = {samples}\nseed = 7\n[dispersion]\n{dispersion}\n\
         [arms]\npd = {{ pd_only = true }}\n\
         pd_sac = {{ tether_policy = \"{}\", satellite_policy = \"{}\" }}\n",
        policy("tether.policy"),
        policy("satellite.policy")
    );
    let p = dir.join("spec.toml");
    std::fs::write(&p, text).unwrap();
    p
}

const DISPERSION: &str = r#""plant.m" = { uniform = [45.0, 55.0] }
"plant.E" = { normal = [1.528e9, 1.5e8] }
"disturbances.delta_sign" = { choice = [1.0, -1.0] }
"initial.position_offset" = { uniform = [-0.05, 0.05] }
"sensors.position_noise" = { uniform = [0.0, 0.01] }
"actuators.max_thrust" = { uniform = [0.2, 1.0] }
"#;

fn run(spec: &Path, out: &Path, extra: &[&str], envs: &[(&str, &str)]) -> std::process::Child {
    let mut c = bin();
    c.args(["campaign", "run", "--quiet", "--spec"])
        .arg(spec)
        .arg("--out")
        .arg(out)
        .args(extra)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped());
    for (k, v) in envs {
        c.env(k, v);
    }
    c.spawn().unwrap()
}

/// A shard's folder, its flags and its environment.
type ShardRun<'a> = (PathBuf, Vec<&'a str>, Vec<(&'a str, &'a str)>);

#[test]
fn four_shards_in_four_processes_merge_to_the_unsharded_run_byte_for_byte() {
    let dir = tmp("shards");
    let spec = spec(&dir, 14, DISPERSION);
    // The four shards at once, as separate processes: by flag, by Slurm array variables
    // (1-based task ids), by a Kubernetes Indexed Job's index.
    let shards: Vec<ShardRun> = vec![
        (
            dir.join("s0"),
            vec!["--shard", "0/4", "--jobs", "1"],
            vec![],
        ),
        (
            dir.join("s1"),
            vec!["--jobs", "2"],
            vec![
                ("SLURM_ARRAY_TASK_ID", "2"),
                ("SLURM_ARRAY_TASK_COUNT", "4"),
                ("SLURM_ARRAY_TASK_MIN", "1"),
            ],
        ),
        (
            dir.join("s2"),
            vec!["--shard-count", "4", "--jobs", "1"],
            vec![("JOB_COMPLETION_INDEX", "2")],
        ),
        (dir.join("s3"), vec!["--shard", "3/4"], vec![]),
    ];
    let children: Vec<_> = shards
        .iter()
        .map(|(out, extra, envs)| run(&spec, out, extra, envs))
        .collect();
    for c in children {
        ok(c.wait_with_output().unwrap(), "a shard");
    }
    let whole = dir.join("whole");
    ok(
        run(&spec, &whole, &["--jobs", "2"], &[])
            .wait_with_output()
            .unwrap(),
        "unsharded",
    );
    let merged = dir.join("merged");
    let mut m = bin();
    m.args(["campaign", "merge", "--out"]).arg(&merged);
    // Out of order on purpose: the merge sorts by index.
    for s in [3, 1, 0, 2] {
        m.arg(dir.join(format!("s{s}")));
    }
    ok(m.output().unwrap(), "merge");
    for f in [
        "samples.jsonl",
        "summary.json",
        "campaign.json",
        "report.md",
    ] {
        let a = std::fs::read(whole.join(f)).unwrap();
        let b = std::fs::read(merged.join(f)).unwrap();
        assert!(a == b, "{f}: the merge differs from the unsharded run");
    }
    // Each shard holds its own range, and the lines are in index order.
    let first = |d: &str| -> u64 {
        let t = std::fs::read_to_string(dir.join(d).join("samples.jsonl")).unwrap();
        let v: serde_json::Value = serde_json::from_str(t.lines().next().unwrap()).unwrap();
        v["index"].as_u64().unwrap()
    };
    assert_eq!(
        [first("s0"), first("s1"), first("s2"), first("s3")],
        [0, 3, 7, 10]
    );
    // One job gives the same bytes as two.
    let one = dir.join("one-job");
    ok(
        run(&spec, &one, &["--jobs", "1"], &[])
            .wait_with_output()
            .unwrap(),
        "--jobs 1",
    );
    assert_eq!(
        std::fs::read(one.join("samples.jsonl")).unwrap(),
        std::fs::read(whole.join("samples.jsonl")).unwrap()
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(whole.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["samples"], 14);
    assert_eq!(summary["worst"]["pd"].as_array().unwrap().len(), 10);
    for f in ["p50", "p95", "p99", "max"] {
        assert!(summary["arms"]["pd_sac"]["figures"]["position_error.ss_max_abs"][f].is_number());
    }
    assert!(summary["paired"]["pd_sac vs pd"]["figures"]["isv"]["worse"].is_number());
    assert!(whole.join("cdf-position_error-ss_max_abs.png").is_file());
    // A merge into a folder that holds a campaign is refused without --force (the campaign
    // is left as it was) and replaces it with --force.
    let again = |force: bool| {
        let mut m = bin();
        m.args(["campaign", "merge", "--out"]).arg(&whole);
        if force {
            m.arg("--force");
        }
        m.arg(dir.join("s0")).arg(dir.join("s1"));
        m.arg(dir.join("s2")).arg(dir.join("s3"));
        m.output().unwrap()
    };
    let before = std::fs::read(whole.join("summary.json")).unwrap();
    std::fs::write(whole.join("report.md"), "an earlier campaign's report\n").unwrap();
    let out = again(false);
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains("already holds a campaign's files") && err.contains("--force"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_to_string(whole.join("report.md")).unwrap(),
        "an earlier campaign's report\n"
    );
    ok(again(true), "merge --force");
    assert_eq!(std::fs::read(whole.join("summary.json")).unwrap(), before);
    assert_ne!(
        std::fs::read_to_string(whole.join("report.md")).unwrap(),
        "an earlier campaign's report\n"
    );
    // A merge missing a shard is refused.
    let mut m = bin();
    m.args(["campaign", "merge", "--out"])
        .arg(dir.join("partial"))
        .arg(dir.join("s0"))
        .arg(dir.join("s1"));
    let out = m.output().unwrap();
    assert!(!out.status.success());
    assert!(
        String::from_utf8_lossy(&out.stderr).contains("first missing: 7"),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Every line carries its checksum; a line edited by hand is
    // refused with exit 2, naming the file and the line, and nothing is written.
    let text = std::fs::read_to_string(dir.join("s1/samples.jsonl")).unwrap();
    let mut lines: Vec<String> = text.lines().map(String::from).collect();
    let v: serde_json::Value = serde_json::from_str(&lines[1]).unwrap();
    assert!(v["crc32"].as_str().is_some_and(|c| c.len() == 8), "{v}");
    // A hand edit: another sensor seed (a whole number, so the text is known exactly).
    let seed = v["sensor_seed"].as_u64().unwrap();
    let was = format!("\"sensor_seed\":{seed}");
    assert!(lines[1].contains(&was), "{}", lines[1]);
    lines[1] = lines[1].replacen(&was, &format!("\"sensor_seed\":{}", seed ^ 1), 1);
    let edited = dir.join("s1-edited");
    std::fs::create_dir_all(&edited).unwrap();
    std::fs::copy(dir.join("s1/campaign.json"), edited.join("campaign.json")).unwrap();
    std::fs::write(edited.join("samples.jsonl"), lines.join("\n") + "\n").unwrap();
    let mut m = bin();
    m.args(["campaign", "merge", "--out"])
        .arg(dir.join("edited-merge"))
        .arg(dir.join("s0"))
        .arg(&edited)
        .arg(dir.join("s2"))
        .arg(dir.join("s3"));
    let out = m.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!(
            "{} line 2 fails its checksum",
            edited.join("samples.jsonl").display()
        )),
        "{err}"
    );
    assert!(!dir.join("edited-merge/samples.jsonl").exists());
    // A shard of another version of the campaign files (here: one written before they carried
    // a version) is refused, naming its file, and nothing is written.
    let old = dir.join("s1-old");
    std::fs::create_dir_all(&old).unwrap();
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("s1/campaign.json")).unwrap())
            .unwrap();
    assert_eq!(meta["version"], 1, "{meta}");
    meta.as_object_mut().unwrap().remove("version");
    std::fs::write(old.join("campaign.json"), meta.to_string()).unwrap();
    std::fs::copy(dir.join("s1/samples.jsonl"), old.join("samples.jsonl")).unwrap();
    let mut m = bin();
    m.args(["campaign", "merge", "--out"])
        .arg(dir.join("old-merge"))
        .arg(dir.join("s0"))
        .arg(&old)
        .arg(dir.join("s2"))
        .arg(dir.join("s3"));
    let out = m.output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(
        err.contains(&format!(
            "{} is a campaign.json of version 0 (no version",
            old.join("campaign.json").display()
        )),
        "{err}"
    );
    assert!(!dir.join("old-merge/samples.jsonl").exists());
}

#[test]
fn a_replay_gives_the_figures_of_its_line_and_simulate_flies_it_again() {
    let dir = tmp("replay");
    let spec = spec(&dir, 6, DISPERSION);
    let whole = dir.join("whole");
    ok(
        run(&spec, &whole, &[], &[]).wait_with_output().unwrap(),
        "run",
    );
    let line: serde_json::Value = serde_json::from_str(
        std::fs::read_to_string(whole.join("samples.jsonl"))
            .unwrap()
            .lines()
            .nth(4)
            .unwrap(),
    )
    .unwrap();
    assert_eq!(line["index"], 4);
    let rdir = dir.join("replay");
    let mut r = bin();
    r.args(["campaign", "replay", "--index", "4", "--spec"])
        .arg(&spec)
        .arg("--out")
        .arg(&rdir);
    ok(r.output().unwrap(), "replay");
    let sample: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(rdir.join("sample.json")).unwrap()).unwrap();
    assert_eq!(sample, line, "the replayed sample equals its line");
    for arm in ["pd", "pd_sac"] {
        let report: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(rdir.join(arm).join("report.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(report, line["arms"][arm], "{arm}");
        // The arm's scenario file flies the same trace in `plant-sim simulate`.
        let mut s = bin();
        s.args(["simulate", "--scenario"])
            .arg(rdir.join(arm).join("scenario.toml"))
            .arg("--out")
            .arg(dir.join(format!("sim-{arm}")));
        ok(s.output().unwrap(), "simulate");
        assert!(
            std::fs::read(rdir.join(arm).join("trace.csv")).unwrap()
                == std::fs::read(dir.join(format!("sim-{arm}/trace.csv"))).unwrap(),
            "{arm}: simulate of the replayed scenario flies another trace"
        );
    }
    let scen = std::fs::read_to_string(rdir.join("scenario.toml")).unwrap();
    assert!(
        scen.contains("[sensors]") && scen.contains("seed ="),
        "{scen}"
    );
}

#[test]
fn bad_specs_are_refused_before_anything_runs_naming_the_key() {
    let dir = tmp("refusals");
    for (dispersion, key, says) in [
        (
            "\"plant.mass\" = { uniform = [45.0, 55.0] }",
            "plant.mass",
            "unknown field `mass`",
        ),
        (
            "\"plant.m\" = { uniform = [-5.0, 55.0] }",
            "plant.m",
            "must be > 0",
        ),
        (
            "\"plant.E\" = { normal = [1.5e9, 1e9] }",
            "plant.E",
            "must be > 0",
        ),
        (
            "\"sensors.position_noise\" = { uniform = [0.02, 0.01] }",
            "sensors.position_noise",
            "lo <= hi",
        ),
        (
            "\"initial.position_offset\" = { gaussian = [0.0, 1.0] }",
            "",
            "unknown field `gaussian`",
        ),
    ] {
        let spec = spec(&dir, 4, dispersion);
        let out = dir.join("never");
        let o = run(&spec, &out, &[], &[]).wait_with_output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{dispersion} ran");
        assert!(
            err.contains(key) && err.contains(says),
            "{dispersion}: {err}"
        );
        assert!(!out.exists(), "{dispersion}: something was written");
    }
    // A missing policy file, named by its key.
    let spec = spec(&dir, 4, "");
    let text = std::fs::read_to_string(&spec)
        .unwrap()
        .replace(&policy("satellite.policy"), "no/such.policy");
    std::fs::write(&spec, text).unwrap();
    let o = run(&spec, &dir.join("never"), &[], &[])
        .wait_with_output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success());
    assert!(
        err.contains("`arms.pd_sac.satellite_policy`") && err.contains("no/such.policy"),
        "{err}"
    );
}

#[test]
fn samples_flown_in_lanes_write_the_bytes_of_one_lane_at_a_time() {
    let dir = tmp("lanes");
    // Samples of two lengths (lanes that finish early), every kind of arm: PD, both policies
    // with the navigation filter, the tether policy with a fixed gain, with a scheduled gain
    // (its ramp inside the run) and with the LQR's thrusts on the filter's estimate.
    std::fs::write(
        dir.join("base.toml"),
        "name = \"base\"\nduration = 10.0\nsettle_time = 2.0\n[pass]\nmax_position_error = 0.5\n",
    )
    .unwrap();
    let text = format!(
        "scenario = \"base.toml\"\nsamples = 11\nseed = 3\n[dispersion]\n{DISPERSION}\
         \"duration\" = {{ choice = [6.0, 10.0] }}\n\
         [arms]\npd = {{ pd_only = true }}\n\
         pd_sac = {{ tether_policy = \"{t}\", satellite_policy = \"{s}\", estimator = true }}\n\
         fixed = {{ tether_policy = \"{t}\", fixed_gain = {{ kp = 5.0, kd = 20.0 }} }}\n\
         scheduled = {{ tether_policy = \"{t}\", scheduled_gain = {{ soft = {{ kp = 5.0, kd = 20.0 }}, \
         stiff = {{ kp = 40.0, kd = 60.0 }}, from = 1.0, to = 4.0 }} }}\n\
         lqr = {{ tether_policy = \"{t}\", lqr = {{ position = 0.02, velocity = 0.05 }}, estimator = true }}\n",
        t = policy("tether.policy"),
        s = policy("satellite.policy")
    );
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, text).unwrap();
    let flown = |lanes: &str, jobs: &str| {
        let out = dir.join(format!("lanes-{lanes}-jobs-{jobs}"));
        ok(
            run(&spec, &out, &["--lanes", lanes, "--jobs", jobs], &[])
                .wait_with_output()
                .unwrap(),
            &format!("--lanes {lanes}"),
        );
        std::fs::read(out.join("samples.jsonl")).unwrap()
    };
    let one = flown("1", "1");
    for (lanes, jobs) in [("3", "1"), ("8", "2")] {
        assert!(
            flown(lanes, jobs) == one,
            "--lanes {lanes} --jobs {jobs} wrote another samples.jsonl than --lanes 1"
        );
    }
    let lines: Vec<serde_json::Value> = String::from_utf8(one)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 11);
    let durations: std::collections::BTreeSet<String> = lines
        .iter()
        .map(|l| l["params"]["duration"].to_string())
        .collect();
    assert_eq!(durations.len(), 2, "both lengths were drawn: {durations:?}");
    // The schedule stiffens past the fixed gain it starts from, and the LQR flies its own
    // thrusts: each arm's figures are its own.
    for l in &lines {
        let isv = |arm: &str| l["arms"][arm]["isv"].as_f64().unwrap();
        assert_ne!(isv("scheduled"), isv("fixed"), "{l}");
        assert_ne!(isv("lqr"), isv("fixed"), "{l}");
    }
    // A figure of the campaign equals `plant-sim simulate` of the same drawn scenario (the
    // replay's scenario file of the arm): the bound is zero.
    let index = lines
        .iter()
        .position(|l| l["params"]["duration"] == 6.0)
        .unwrap();
    let rdir = dir.join("replay");
    let mut r = bin();
    r.args([
        "campaign",
        "replay",
        "--index",
        &index.to_string(),
        "--spec",
    ])
    .arg(&spec)
    .arg("--out")
    .arg(&rdir);
    ok(r.output().unwrap(), "replay");
    for arm in ["pd", "pd_sac", "fixed", "scheduled", "lqr"] {
        let sim = dir.join(format!("sim-{arm}"));
        let mut s = bin();
        s.args(["simulate", "--no-mcap", "--scenario"])
            .arg(rdir.join(arm).join("scenario.toml"))
            .arg("--out")
            .arg(&sim);
        ok(s.output().unwrap(), "simulate");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(sim.join("report.json")).unwrap())
                .unwrap();
        let figures = &lines[index]["arms"][arm];
        for key in ["isv", "peak_tension", "peak_position_error_norm"] {
            let (a, b) = (
                figures[key].as_f64().unwrap(),
                report[key].as_f64().unwrap(),
            );
            assert!(a == b, "{arm} {key}: campaign {a}, simulate {b}");
        }
        let (a, b) = (
            &figures["position_error"]["ss_max_abs"],
            &report["position_error"]["ss_max_abs"],
        );
        assert!(
            a.is_number() && a == b,
            "{arm} position error: {a} against {b}"
        );
    }
}

/// Samples with a fault of every kind (and none) fly in lanes too: each lane applies its
/// command through its plant's actuators (a stuck or lost thruster), scales its reel (a torque
/// drop) and freezes its length sensor as the single run does, so any `--lanes` writes the
/// bytes of one run at a time.
#[test]
fn faulted_samples_flown_in_lanes_write_the_bytes_of_one_lane_at_a_time() {
    let dir = tmp("lanes-faults");
    std::fs::write(
        dir.join("base.toml"),
        "name = \"base\"\nduration = 8.0\nsettle_time = 2.0\n[actuators]\nmax_thrust = 1.0\n",
    )
    .unwrap();
    let text = format!(
        "scenario = \"base.toml\"\nsamples = 10\nseed = 5\n\
         [faults]\nkinds = [\"none\", \"thruster_stuck\", \"thruster_lost\", \"reel_torque\", \
         \"length_sensor_freeze\"]\ntime = {{ uniform = [1.0, 6.0] }}\n\
         value = {{ uniform = [0.3, 0.8] }}\nfraction = {{ uniform = [0.5, 0.8] }}\n\
         [dispersion]\n{DISPERSION}\
         [arms]\npd = {{ pd_only = true, estimator = true }}\n\
         pd_sac = {{ tether_policy = \"{t}\", satellite_policy = \"{s}\", estimator = true }}\n",
        t = policy("tether.policy"),
        s = policy("satellite.policy")
    );
    let spec = dir.join("spec.toml");
    std::fs::write(&spec, text).unwrap();
    let flown = |lanes: &str| {
        let out = dir.join(format!("lanes-{lanes}"));
        ok(
            run(&spec, &out, &["--lanes", lanes, "--jobs", "1"], &[])
                .wait_with_output()
                .unwrap(),
            &format!("--lanes {lanes}"),
        );
        std::fs::read_to_string(out.join("samples.jsonl")).unwrap()
    };
    let one = flown("1");
    for lanes in ["3", "8"] {
        assert!(
            flown(lanes) == one,
            "--lanes {lanes} wrote another samples.jsonl than --lanes 1"
        );
    }
    // Every kind was drawn and, in the faulted samples, detected by both arms.
    let lines: Vec<serde_json::Value> = one
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let kinds: std::collections::BTreeSet<String> = lines
        .iter()
        .filter_map(|l| l["params"]["faults.kind"].as_str().map(String::from))
        .collect();
    assert!(kinds.len() >= 4, "{kinds:?} in {one}");
    let detected = lines
        .iter()
        .filter(|l| l["arms"]["pd_sac"]["fault_detected_at"].is_number())
        .count();
    assert!(detected >= 4, "{detected} detections in {one}");
}

/// The resident memory of process `pid` [kB] (`VmRSS` of /proc/PID/status), None once it is
/// gone.
fn rss_kb(pid: u32) -> Option<u64> {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).ok()?;
    let line = s.lines().find(|l| l.starts_with("VmRSS:"))?;
    line.split_whitespace().nth(1)?.parse().ok()
}

/// A campaign of 1e9 samples (the most a spec allows) streams its lines to samples.jsonl as
/// they are flown, with memory that does not grow with the sample count: it is stopped after
/// its first lines, its resident memory having stayed small all along, and those lines are
/// the bytes of a 16-sample campaign of the same seed (a sample depends only on the seed and
/// its index).
#[test]
fn a_campaign_of_a_billion_samples_streams_its_lines_in_bounded_memory() {
    let dir = tmp("billion");
    let huge = spec(&dir, 1_000_000_000, DISPERSION);
    let out = dir.join("huge");
    let mut child = run(&huge, &out, &["--jobs", "2"], &[]);
    let pid = child.id();
    let want = 16;
    let (mut peak, mut polls) = (0u64, 0u32);
    let lines = loop {
        if let Some(kb) = rss_kb(pid) {
            peak = peak.max(kb);
        }
        let text = std::fs::read_to_string(out.join("samples.jsonl")).unwrap_or_default();
        let done = text.matches('\n').count();
        if done >= want || peak > 200 * 1024 {
            break text;
        }
        if let Some(status) = child.try_wait().unwrap() {
            let o = child.wait_with_output().unwrap();
            panic!(
                "the campaign ended ({status}) before {want} lines: {}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
        // A watchdog against a hang, not a speed limit: a line takes well under a second.
        polls += 1;
        assert!(
            polls < 6000,
            "no {want} lines of samples.jsonl in 10 minutes"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    };
    if let Some(kb) = rss_kb(pid) {
        peak = peak.max(kb);
    }
    child.kill().unwrap();
    child.wait().unwrap();
    assert!(
        peak <= 200 * 1024,
        "the campaign's resident memory reached {peak} kB (bound 200 MB) with {} lines written",
        lines.matches('\n').count()
    );
    let head: Vec<&str> = lines.lines().take(want).collect();
    let small = spec(&dir, want as u64, DISPERSION);
    let sout = dir.join("small");
    ok(
        run(&small, &sout, &[], &[]).wait_with_output().unwrap(),
        "the 16-sample campaign",
    );
    let text = std::fs::read_to_string(sout.join("samples.jsonl")).unwrap();
    let sixteen: Vec<&str> = text.lines().collect();
    assert_eq!(head, sixteen);
    let _ = std::fs::remove_dir_all(&dir);
}
