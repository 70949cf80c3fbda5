//! The classical satellite arms as the campaigns fly them: the scheduled gain and the LQR fly
//! the same bits in `campaign run` (in lanes of any width and one sample at a time), in
//! `campaign replay` of a sample and in `plant-sim simulate` of the replayed scenario; and the
//! fault campaign flies the evaluation campaign's arms, as written there.
use std::path::{Path, PathBuf};

mod common;
use common::{bin, ok, policy, tmp};

use serde_json::Value;

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// A 6 s base (settle 2 s, the schedule's ramp inside it) with sensor noise and the navigation
/// filter, dispersed as campaigns/dispersed.toml is (plant, start, noise, thrust limit), flown
/// by PD, the scheduled gain and the LQR as campaigns/dispersed.toml writes them, and the
/// scheduled gain with the disturbance feed-forward.
fn spec(dir: &Path) -> PathBuf {
    std::fs::write(
        dir.join("base.toml"),
        "name = \"base\"\nduration = 6.0\nsettle_time = 2.0\n\
         [sensors]\nposition_noise = 0.005\nvelocity_noise = 0.0005\n",
    )
    .unwrap();
    let text = format!(
        "scenario = \"base.toml\"\nsamples = 9\nseed = 11\n[dispersion]\n\
         \"plant.m\" = {{ uniform = [45.0, 55.0] }}\n\
         \"plant.E\" = {{ uniform = [1.2224e9, 1.8336e9] }}\n\
         \"disturbances.delta_sign\" = {{ choice = [1.0, -1.0] }}\n\
         \"initial.position_offset\" = {{ uniform = [-0.05, 0.05] }}\n\
         \"initial.velocity_offset\" = {{ uniform = [-0.01, 0.01] }}\n\
         \"sensors.position_noise\" = {{ uniform = [0.0, 0.01] }}\n\
         \"actuators.max_thrust\" = {{ choice = [1.0] }}\n\
         [arms]\npd = {{ pd_only = true, estimator = true }}\n\
         scheduled = {{ tether_policy = \"{t}\", scheduled_gain = {{ soft = {{ kp = 5.0, kd = 20.0 }}, \
         stiff = {{ kp = 160.0, kd = 15.0 }}, from = 0.0, to = 4.0 }}, estimator = true }}\n\
         lqr = {{ tether_policy = \"{t}\", lqr = {{ position = 0.0125, velocity = 0.01 }}, estimator = true }}\n\
         feed_forward = {{ tether_policy = \"{t}\", disturbance_feed_forward = {{ scheduled_gain = {{ \
         soft = {{ kp = 5.0, kd = 20.0 }}, stiff = {{ kp = 160.0, kd = 15.0 }}, from = 0.0, to = 4.0 }}, \
         gain = 1.0 }}, estimator = true }}\n",
        t = policy("tether.policy"),
    );
    let p = dir.join("spec.toml");
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn the_scheduled_and_lqr_arms_fly_the_same_bits_in_lanes_alone_in_replay_and_in_simulate() {
    let dir = tmp("bits");
    let spec = spec(&dir);
    let flown = |lanes: &str, jobs: &str| {
        let out = dir.join(format!("run-lanes-{lanes}-jobs-{jobs}"));
        ok(
            bin()
                .args([
                    "campaign", "run", "--quiet", "--lanes", lanes, "--jobs", jobs,
                ])
                .arg("--spec")
                .arg(&spec)
                .arg("--out")
                .arg(&out)
                .env_remove("SLURM_ARRAY_TASK_ID")
                .env_remove("JOB_COMPLETION_INDEX")
                .output()
                .unwrap(),
            &format!("campaign run --lanes {lanes} --jobs {jobs}"),
        );
        std::fs::read_to_string(out.join("samples.jsonl")).unwrap()
    };
    // One sample at a time, and eight lanes on two workers (a partly filled lane chunk).
    let alone = flown("1", "1");
    assert!(
        flown("8", "2") == alone,
        "--lanes 8 --jobs 2 wrote another samples.jsonl than --lanes 1 --jobs 1"
    );
    let lines: Vec<Value> = alone
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 9);
    // The two laws are not PD's and not each other's: a mix-up of arms would show here.
    for l in &lines {
        let isv = |arm: &str| l["arms"][arm]["isv"].as_f64().unwrap();
        assert_ne!(isv("scheduled"), isv("pd"), "{l}");
        assert_ne!(isv("lqr"), isv("scheduled"), "{l}");
        assert_ne!(isv("feed_forward"), isv("scheduled"), "{l}");
    }
    // The feed-forward takes the satellites' disturbance off the schedule's error: a lower
    // position error than the schedule alone on most samples.
    let position = |l: &Value, arm: &str| {
        l["arms"][arm]["position_error"]["ss_max_abs"]
            .as_f64()
            .unwrap()
    };
    let lower = lines
        .iter()
        .filter(|l| position(l, "feed_forward") < position(l, "scheduled"))
        .count();
    assert!(
        lower >= 7,
        "lower than the schedule in {lower} of 9 samples"
    );
    // The report's second Pareto figure: each arm's median position error against its share of
    // samples no worse than PD on all five main figures, the share counted here from the lines.
    let run = dir.join("run-lanes-1-jobs-1");
    let md = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(md.contains("![Pareto, share](pareto-share.png)"), "{md}");
    let png = std::fs::read(run.join("pareto-share.png")).unwrap();
    assert!(
        png.len() > 10_000 && png.starts_with(b"\x89PNG"),
        "{}",
        png.len()
    );
    const MAIN: [(&str, &str); 5] = [
        ("position_error", "ss_max_abs"),
        ("tether_length_error", "ss_max_abs"),
        ("velocity_error", "ss_max_abs"),
        ("isv", ""),
        ("peak_thrust", ""),
    ];
    for arm in ["scheduled", "lqr", "feed_forward"] {
        let v = |l: &Value, a: &str, (f, g): (&str, &str)| {
            let e = &l["arms"][a][f];
            if g.is_empty() { e } else { &e[g] }.as_f64().unwrap()
        };
        let no_worse = lines
            .iter()
            .filter(|l| MAIN.iter().all(|&f| v(l, arm, f) <= v(l, "pd", f)))
            .count();
        let row = format!("| {arm} | ");
        let line = md.lines().rev().find(|l| l.starts_with(&row)).unwrap();
        let share = format!("| {:.1} % |", 100.0 * no_worse as f64 / lines.len() as f64);
        assert!(line.contains(&share), "{arm}: {line} against {share}");
    }
    // A replay of a sample flies the figures of its line, every one of them, for every arm.
    for index in [0usize, 7] {
        let rdir = dir.join(format!("replay-{index}"));
        ok(
            bin()
                .args([
                    "campaign",
                    "replay",
                    "--index",
                    &index.to_string(),
                    "--spec",
                ])
                .arg(&spec)
                .arg("--out")
                .arg(&rdir)
                .output()
                .unwrap(),
            "campaign replay",
        );
        let sample = json(&rdir.join("sample.json"));
        assert_eq!(
            sample, lines[index],
            "sample {index}: replay against its line"
        );
        for arm in ["scheduled", "lqr", "feed_forward"] {
            let report = json(&rdir.join(arm).join("report.json"));
            assert_eq!(report, lines[index]["arms"][arm], "sample {index}, {arm}");
            let scen = std::fs::read_to_string(rdir.join(arm).join("scenario.toml")).unwrap();
            let law = match arm {
                "lqr" => "lqr",
                "feed_forward" => "disturbance_feed_forward",
                _ => "scheduled_gain",
            };
            assert!(scen.contains(law), "{arm}: {scen}");
            // simulate of the replayed scenario: the same trace, byte for byte, and the same
            // report.
            let sim = dir.join(format!("sim-{index}-{arm}"));
            ok(
                bin()
                    .args(["simulate", "--no-mcap", "--scenario"])
                    .arg(rdir.join(arm).join("scenario.toml"))
                    .arg("--out")
                    .arg(&sim)
                    .output()
                    .unwrap(),
                "simulate",
            );
            assert!(
                std::fs::read(rdir.join(arm).join("trace.csv")).unwrap()
                    == std::fs::read(sim.join("trace.csv")).unwrap(),
                "sample {index}, {arm}: simulate of the replayed scenario flies another trace"
            );
            let report = json(&sim.join("report.json"));
            let line = lines[index]["arms"][arm].as_object().unwrap();
            let mut shared = 0;
            for (k, v) in line {
                if let Some(r) = report.get(k) {
                    assert_eq!(
                        r, v,
                        "sample {index}, {arm}: simulate's {k} against the line's"
                    );
                    shared += 1;
                }
            }
            for k in [
                "isv",
                "peak_thrust",
                "position_error",
                "tether_length_error",
            ] {
                assert!(
                    report.get(k).is_some() && line.contains_key(k),
                    "{arm}: {k}"
                );
            }
            assert!(shared >= 4, "{arm}: {shared} figures shared");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// campaigns/faults.toml copies the arms of campaigns/dispersed.toml (a spec has no include):
/// the same names in the same order, each flying the same plan, policies and filter.
#[test]
fn the_fault_campaign_flies_the_arms_of_the_evaluation_campaign() {
    use campaign::Spec;
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../campaigns");
    let eval = Spec::load(&root.join("dispersed.toml")).unwrap();
    let faults = Spec::load(&root.join("faults.toml")).unwrap();
    let names = |s: &Spec| -> Vec<String> { s.arms.iter().map(|a| a.name.clone()).collect() };
    assert_eq!(names(&faults), names(&eval));
    for (a, b) in faults.arms.iter().zip(&eval.arms) {
        assert_eq!(
            format!("{:?}", a.plan),
            format!("{:?}", b.plan),
            "arm {}",
            a.name
        );
        assert_eq!(a.estimator, b.estimator, "arm {}", a.name);
        assert!(
            a.tether == b.tether && a.satellite == b.satellite,
            "arm {}: other policy bytes",
            a.name
        );
    }
    // Neither spec draws the samples of the other, nor of the training spec.
    let train = Spec::load(&root.join("training.toml")).unwrap();
    assert_ne!(faults.seed, eval.seed);
    assert_ne!(faults.seed, train.seed);
}
