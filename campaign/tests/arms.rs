//! Campaign arms as a control engineer writes them: PD + the tether policy alone
//! (`satellite_policy = "none"`), a fixed extra satellite gain (`fixed_gain`), the Pareto plot
//! and the dominance verdict over the arms, `campaign tune` picking a gain by its written rule,
//! bad arm keys refused by name with nothing written, and the training dispersion kept equal
//! to the evaluation one under another seed.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

mod common;
use common::{bin, ok, policy, tmp};

use plant_sim::closed_loop::control::SatelliteLaw;
use serde_json::Value;

/// A short noise-free base scenario (20 s from the reference, settle 2 s), dispersed in mass
/// and stiffness, and a spec with `arms` beside it.
fn spec(dir: &Path, samples: u64, arms: &str) -> PathBuf {
    std::fs::write(
        dir.join("base.toml"),
        "name = \"base\"\nduration = 20.0\nsettle_time = 2.0\n",
    )
    .unwrap();
    let text = format!(
        "scenario = \"base.toml\"\nsamples = {samples}\nseed = 3\n[dispersion]\n\
         \"plant.m\" = {{ uniform = [45.0, 55.0] }}\n\
         \"plant.E\" = {{ uniform = [1.2224e9, 1.8336e9] }}\n[arms]\n{arms}"
    );
    let p = dir.join("spec.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn campaign(args: &[&str], spec: &Path, out: &Path) -> Output {
    bin()
        .arg("campaign")
        .args(args)
        .arg("--spec")
        .arg(spec)
        .arg("--out")
        .arg(out)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .output()
        .unwrap()
}

fn json(p: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

/// The median (nearest rank) of one figure of one arm over samples.jsonl.
fn median(lines: &[Value], arm: &str, figure: &str) -> f64 {
    let mut v: Vec<f64> = lines
        .iter()
        .map(|l| {
            let e = &l["arms"][arm];
            match figure.split_once('.') {
                Some((a, b)) => e[a][b].as_f64().unwrap(),
                None => e[figure].as_f64().unwrap(),
            }
        })
        .collect();
    v.sort_by(f64::total_cmp);
    v[((0.5 * v.len() as f64).ceil() as usize).max(1) - 1]
}

#[test]
fn a_campaign_with_fixed_gain_arms_writes_the_pareto_plot_and_the_right_verdict() {
    let dir = tmp("pareto");
    let t = policy("tether.policy");
    let arms = format!(
        "pd = {{ pd_only = true }}\n\
         pd_tether = {{ tether_policy = \"{t}\", satellite_policy = \"none\" }}\n\
         tether_only_named = {{ tether_policy = \"{t}\" }}\n\
         stiff = {{ tether_policy = \"{t}\", fixed_gain = {{ kp = 10.0, kd = 4.0 }} }}\n\
         stiff_twin = {{ tether_policy = \"{t}\", satellite_policy = \"none\", fixed_gain = {{ kp = 10, kd = 4 }} }}\n"
    );
    let spec = spec(&dir, 5, &arms);
    let out = dir.join("run");
    ok(campaign(&["run", "--quiet"], &spec, &out), "run");
    let summary = json(&out.join("summary.json"));
    let meta = json(&out.join("campaign.json"));
    // What each arm flies: "none" leaves the thrusters on PD, an arm naming only the tether
    // level flies the base scenario's satellite level (the shipped policy), a fixed gain sits
    // in the satellite slot.
    let replayed = {
        let o = ok(
            Command::new(env!("CARGO_BIN_EXE_plant-sim"))
                .args(["campaign", "replay", "--index", "0", "--spec"])
                .arg(&spec)
                .arg("--out")
                .arg(dir.join("replay"))
                .output()
                .unwrap(),
            "replay",
        );
        String::from_utf8_lossy(&o.stdout).to_string()
    };
    assert!(replayed.contains("arm stiff"), "{replayed}");
    let flies = &meta["arm_flies"];
    assert_eq!(flies["pd"]["satellite"], "none");
    assert_eq!(flies["pd_tether"]["satellite"], "none");
    assert_eq!(flies["pd_tether"]["tether"], flies["stiff"]["tether"]);
    assert_ne!(flies["tether_only_named"]["satellite"], "none");
    assert_eq!(flies["stiff"]["satellite"], "none");
    assert_eq!(
        flies["stiff"]["fixed_gain"],
        serde_json::json!({"kp": 10.0, "kd": 4.0})
    );
    // The verdict agrees with the medians of samples.jsonl, recomputed here.
    let lines: Vec<Value> = std::fs::read_to_string(out.join("samples.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let names = [
        "pd",
        "pd_tether",
        "tether_only_named",
        "stiff",
        "stiff_twin",
    ];
    let m = |a: &str| {
        [
            median(&lines, a, "position_error.ss_max_abs"),
            median(&lines, a, "isv"),
        ]
    };
    let p = &summary["pareto"];
    for a in names {
        let want: Vec<&str> = names
            .iter()
            .copied()
            .filter(|b| {
                let (x, y) = (m(b), m(a));
                *b != a && x[0] <= y[0] && x[1] <= y[1] && (x[0] < y[0] || x[1] < y[1])
            })
            .collect();
        assert_eq!(p["arms"][a]["dominated_by"], serde_json::json!(want), "{a}");
        assert_eq!(
            p["arms"][a]["position_error.ss_max_abs"]["p50"].as_f64(),
            Some(m(a)[0])
        );
    }
    // What the arms were built to show: the twins fly the same gain (neither dominates the
    // other), the fixed gain beats PD and PD + tether on both medians on this noise-free
    // dispersion started on the reference (no transient to pay for), and "none" really left
    // the thrusters on PD.
    assert_eq!(m("stiff"), m("stiff_twin"));
    let by = |a: &str| p["arms"][a]["dominated_by"].clone();
    for a in ["pd", "pd_tether"] {
        let v = by(a);
        let v = v.as_array().unwrap();
        assert!(
            v.contains(&"stiff".into()) && v.contains(&"stiff_twin".into()),
            "{a}: {v:?}"
        );
    }
    assert!(!by("stiff")
        .as_array()
        .unwrap()
        .contains(&"stiff_twin".into()));
    assert!(m("pd_tether")[0] > 5.0 * m("tether_only_named")[0]);
    // report.md says it and shows the plot.
    let md = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        md.contains("## Pareto: median position error against median ISV"),
        "{md}"
    );
    assert!(md.contains("- `pd` is dominated by"), "{md}");
    assert!(md.contains("- `stiff` is not dominated.") || md.contains("- `stiff` is dominated by"));
    assert!(md.contains("![Pareto](pareto.png)"));
    let png = std::fs::read(out.join("pareto.png")).unwrap();
    assert!(
        png.len() > 10_000 && png.starts_with(b"\x89PNG"),
        "{}",
        png.len()
    );
    // The replayed fixed-gain arm flies again in `plant-sim simulate`, the same trace.
    let r = dir.join("replay/stiff");
    let scen = std::fs::read_to_string(r.join("scenario.toml")).unwrap();
    assert!(
        scen.contains("[policies.fixed_gain]") || scen.contains("fixed_gain"),
        "{scen}"
    );
    let sim = dir.join("sim/trace.csv");
    ok(
        bin()
            .args(["simulate", "--scenario"])
            .arg(r.join("scenario.toml"))
            .arg("--out")
            .arg(sim.parent().unwrap())
            .output()
            .unwrap(),
        "simulate",
    );
    assert!(std::fs::read(r.join("trace.csv")).unwrap() == std::fs::read(&sim).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A satellite policy flown on its base (`satellite_base`): PD + the schedule + the policy's
/// term, neither the schedule alone nor the policy on PD; campaign.json says what it flies, and
/// its replay flies again in `plant-sim simulate` (the scenario's `[policies] satellite_base`),
/// the same trace.
#[test]
fn a_satellite_policy_flies_on_its_base_in_a_campaign_and_its_replay() {
    let dir = tmp("base");
    let (t, sat) = (policy("tether.policy"), policy("satellite.policy"));
    let schedule = "{ soft = { kp = 5.0, kd = 20.0 }, stiff = { kp = 160.0, kd = 15.0 }, \
                    from = 0.0, to = 4.0 }";
    let arms = format!(
        "pd = {{ pd_only = true }}\n\
         scheduled = {{ tether_policy = \"{t}\", scheduled_gain = {schedule} }}\n\
         sac = {{ tether_policy = \"{t}\", satellite_policy = \"{sat}\" }}\n\
         residual = {{ tether_policy = \"{t}\", satellite_policy = \"{sat}\", satellite_base = \
         {{ scheduled_gain = {schedule}, policy = \"c1cb8d00\" }} }}\n"
    );
    let spec = spec(&dir, 3, &arms);
    let out = dir.join("run");
    ok(campaign(&["run", "--quiet"], &spec, &out), "run");
    let meta = json(&out.join("campaign.json"));
    let flies = &meta["arm_flies"]["residual"];
    assert_eq!(flies["satellite"], "c1cb8d00");
    assert_eq!(flies["satellite_base"]["policy"], "c1cb8d00");
    assert_eq!(
        flies["satellite_base"]["scheduled_gain"]["stiff"],
        serde_json::json!({"kp": 160.0, "kd": 15.0})
    );
    let lines: Vec<Value> = std::fs::read_to_string(out.join("samples.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    for l in &lines {
        let e = |a: &str| {
            l["arms"][a]["position_error"]["ss_max_abs"]
                .as_f64()
                .unwrap()
        };
        assert_ne!(
            e("residual"),
            e("scheduled"),
            "the policy flies on the base"
        );
        assert_ne!(e("residual"), e("sac"), "the base flies under the policy");
    }
    let o = ok(
        Command::new(env!("CARGO_BIN_EXE_plant-sim"))
            .args(["campaign", "replay", "--index", "0", "--spec"])
            .arg(&spec)
            .arg("--out")
            .arg(dir.join("replay"))
            .output()
            .unwrap(),
        "replay",
    );
    drop(o);
    let r = dir.join("replay/residual");
    let scen = std::fs::read_to_string(r.join("scenario.toml")).unwrap();
    assert!(scen.contains("satellite_base"), "{scen}");
    let sim = dir.join("sim/trace.csv");
    ok(
        bin()
            .args(["simulate", "--scenario"])
            .arg(r.join("scenario.toml"))
            .arg("--out")
            .arg(sim.parent().unwrap())
            .output()
            .unwrap(),
        "simulate",
    );
    assert!(std::fs::read(r.join("trace.csv")).unwrap() == std::fs::read(&sim).unwrap());
    let _ = std::fs::remove_dir_all(&dir);
}

/// A spec over a noisy base scenario (`filter` sets its `[estimator] enabled`), with `arms`.
fn noisy_spec(dir: &Path, filter: bool, arms: &str) -> PathBuf {
    std::fs::write(
        dir.join(format!("noisy-base-{filter}.toml")),
        format!(
            "name = \"noisy\"\nduration = 10.0\nsettle_time = 2.0\n[sensors]\n\
             position_noise = 0.01\nvelocity_noise = 0.001\n[estimator]\nenabled = {filter}\n"
        ),
    )
    .unwrap();
    let p = dir.join(format!("noisy-{filter}.toml"));
    std::fs::write(
        &p,
        format!(
            "scenario = \"noisy-base-{filter}.toml\"\nsamples = 3\nseed = 5\n[dispersion]\n\
             \"plant.m\" = {{ uniform = [45.0, 55.0] }}\n[arms]\n{arms}"
        ),
    )
    .unwrap();
    p
}

fn lines(out: &Path) -> Vec<Value> {
    std::fs::read_to_string(out.join("samples.jsonl"))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn an_arm_switches_the_navigation_filter_on_or_off_whatever_the_base_says() {
    let dir = tmp("estimator-arms");
    // Base filter off: `raw` flies the measurement, `filtered` the estimate.
    let off = noisy_spec(
        &dir,
        false,
        "raw = { pd_only = true }
filtered = { pd_only = true, estimator = true }
",
    );
    // Base filter on: `raw` switches it off, `filtered` flies the base's.
    let on = noisy_spec(
        &dir,
        true,
        "raw = { pd_only = true, estimator = false }
filtered = { pd_only = true }
",
    );
    let (a, b) = (dir.join("off"), dir.join("on"));
    ok(
        campaign(&["run", "--quiet"], &off, &a),
        "run, base filter off",
    );
    ok(
        campaign(&["run", "--quiet"], &on, &b),
        "run, base filter on",
    );
    let (la, lb) = (lines(&a), lines(&b));
    assert_eq!(la.len(), 3);
    for (x, y) in la.iter().zip(&lb) {
        // The same sample flown the same way gives the same figures, whichever way it was
        // written; the filter's arm carries its estimation error, the raw one none.
        assert_eq!(x["arms"]["raw"], y["arms"]["raw"]);
        assert_eq!(x["arms"]["filtered"], y["arms"]["filtered"]);
        assert!(x["arms"]["raw"]["estimation"].is_null(), "{x}");
        assert!(x["arms"]["filtered"]["estimation"].is_object(), "{x}");
        // The filtered arm flew its estimate: well below the 1 cm raw noise, and a different
        // thrust history than the raw arm's.
        let e = &x["arms"]["filtered"]["estimation"]["position"];
        assert!(
            e["rms"].as_f64().unwrap() < 0.2 * e["raw_rms"].as_f64().unwrap(),
            "{e}"
        );
        assert_ne!(x["arms"]["filtered"]["isv"], x["arms"]["raw"]["isv"]);
    }
    let flies = json(&a.join("campaign.json"))["arm_flies"].clone();
    assert_eq!(flies["filtered"]["estimator"], true);
    assert!(flies["raw"]["estimator"].is_null());
    // The replayed arm's scenario flies the filter as the arm did: `simulate` gives its trace.
    ok(
        bin()
            .args(["campaign", "replay", "--index", "1", "--spec"])
            .arg(&on)
            .arg("--out")
            .arg(dir.join("replay"))
            .output()
            .unwrap(),
        "replay",
    );
    for arm in ["raw", "filtered"] {
        let r = dir.join("replay").join(arm);
        let sim = dir.join(format!("sim-{arm}")).join("trace.csv");
        ok(
            bin()
                .args(["simulate", "--scenario"])
                .arg(r.join("scenario.toml"))
                .arg("--out")
                .arg(sim.parent().unwrap())
                .output()
                .unwrap(),
            "simulate",
        );
        assert!(
            std::fs::read(r.join("trace.csv")).unwrap() == std::fs::read(&sim).unwrap(),
            "{arm}: the replayed trace is not simulate's"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn bad_arm_keys_are_refused_naming_the_key_and_nothing_is_written() {
    let dir = tmp("arm-keys");
    let t = policy("tether.policy");
    for (arm, says) in [
        (
            "fg = { fixed_gian = { kp = 1.0, kd = 2.0 } }".to_string(),
            "campaign spec key `arms.fg.fixed_gian` is not a key of an arm: use pd_only, \
             tether_policy, satellite_policy, policy_dir, fixed_gain, scheduled_gain, lqr, \
             disturbance_feed_forward, satellite_base, reel_law or estimator"
                .to_string(),
        ),
        (
            format!(
                "r = {{ satellite_policy = \"{}\", satellite_base = {{ scheduled_gain = {{ soft = \
                 {{ kp = 5, kd = 20 }}, stiff = {{ kp = 160, kd = 15 }}, from = 0.0, to = 4.0 }}, \
                 policy = \"0badf00d\" }} }}",
                policy("satellite.policy")
            ),
            "satellite_base goes with satellite policy 0badf00d, but \
             satellite policy c1cb8d00 flies: a residual flies only on the base it was trained \
             on; fly policy 0badf00d or drop satellite_base"
                .into(),
        ),
        (
            "r = { satellite_base = { scheduled_gain = { soft = { kp = 5, kd = 20 }, stiff = { \
             kp = 160, kd = 15 }, from = 0.0, to = 4.0 }, policy = \"c1cb8d00\" } }"
                .into(),
            "campaign spec key `arms.r.satellite_base` needs the satellite policy it flies \
             under: add satellite_policy = \"FILE\""
                .into(),
        ),
        (
            format!(
                "r = {{ satellite_policy = \"{}\", satellite_base = {{ scheduled_gain = {{ soft = \
                 {{ kp = 5, kd = 20 }}, stiff = {{ kp = 160, kd = 15 }}, from = 0.0, to = 4.0 }}, \
                 policy = \"8d64ea4\" }} }}",
                policy("satellite.policy")
            ),
            "campaign spec key `arms.r.satellite_base.policy` = \"8d64ea4\" is not allowed: must \
             be the satellite policy's hash, 8 hex digits"
                .into(),
        ),
        (
            "r = { fixed_gain = { kp = 1.0, kd = 4.0 }, satellite_base = { scheduled_gain = { \
             soft = { kp = 5, kd = 20 }, stiff = { kp = 160, kd = 15 }, from = 0.0, to = 4.0 }, \
             policy = \"c1cb8d00\" } }"
                .into(),
            "campaign spec key `arms.r.satellite_base` is not allowed with fixed_gain".into(),
        ),
        (
            "sg = { scheduled_gain = { soft = { kp = 5, kd = 20 }, stiff = { kp = 40, kd = 60 }, \
             from = 2.0, to = 1.0 } }"
                .into(),
            "campaign spec key `arms.sg.scheduled_gain.to` = 1 is not allowed: must be finite \
             and >= from (2 s) [s]"
                .into(),
        ),
        (
            "sg = { scheduled_gain = { soft = { kp = 5, kd = 20 }, stiff = { kp = -4, kd = 60 }, \
             from = 2.0, to = 8.0 } }"
                .into(),
            "campaign spec key `arms.sg.scheduled_gain.stiff.kp` = -4 is not allowed: must be \
             finite and >= 0 [s^-2]"
                .into(),
        ),
        (
            "sg = { scheduled_gain = { soft = { kp = 5, kd = 20 }, from = 2.0, to = 8.0 } }"
                .into(),
            "is not allowed: stiff is missing, e.g. { soft = { kp = 5.0, kd = 20.0 }, stiff = \
             { kp = 40.0, kd = 60.0 }, from = 2.0, to = 8.0 }"
                .into(),
        ),
        (
            format!(
                "r = {{ satellite_policy = \"{}\", satellite_base = {{ disturbance_feed_forward = \
                 {{ scheduled_gain = {{ soft = {{ kp = 5, kd = 20 }}, stiff = {{ kp = 160, kd = 15 \
                 }}, from = 0.0, to = 4.0 }}, gain = 1.0 }}, policy = \"c1cb8d00\" }}, estimator \
                 = false }}",
                policy("satellite.policy")
            ),
            "campaign spec key `arms.r.satellite_base.disturbance_feed_forward` is not allowed: \
             the disturbance feed-forward flies the navigation filter's estimate of the \
             disturbance, and the filter is off"
                .into(),
        ),
        (
            format!(
                "r = {{ satellite_policy = \"{}\", satellite_base = {{ scheduled_gain = {{ soft = \
                 {{ kp = 5, kd = 20 }}, stiff = {{ kp = 160, kd = 15 }}, from = 0.0, to = 4.0 }}, \
                 disturbance_feed_forward = {{ scheduled_gain = {{ soft = {{ kp = 5, kd = 20 }}, \
                 stiff = {{ kp = 160, kd = 15 }}, from = 0.0, to = 4.0 }}, gain = 1.0 }}, policy = \
                 \"c1cb8d00\" }} }}",
                policy("satellite.policy")
            ),
            "needs one of scheduled_gain and disturbance_feed_forward, and policy".into(),
        ),
        (
            "ff = { disturbance_feed_forward = { scheduled_gain = { soft = { kp = 5, kd = 20 }, \
             stiff = { kp = 160, kd = 15 }, from = 0.0, to = 4.0 }, gain = 1.0 }, estimator = \
             false }"
                .into(),
            "campaign spec key `arms.ff.disturbance_feed_forward` is not allowed: the \
             disturbance feed-forward flies the navigation filter's estimate of the disturbance, \
             and the filter is off"
                .into(),
        ),
        (
            "ff = { disturbance_feed_forward = { scheduled_gain = { soft = { kp = 5, kd = 20 }, \
             stiff = { kp = 160, kd = 15 }, from = 0.0, to = 4.0 }, gain = 3.0 }, estimator = \
             true }"
                .into(),
            "campaign spec key `arms.ff.disturbance_feed_forward.gain` = 3 is not allowed: must \
             be a number from 0 to 2"
                .into(),
        ),
        (
            "l = { lqr = { position = 0.0, velocity = 0.05 } }".into(),
            "campaign spec key `arms.l.lqr.position` = 0 is not allowed: must be finite and > 0 \
             [m]"
                .into(),
        ),
        (
            "l = { lqr = { position = 0.02, velocity = 0.05, thrust = 1.0 } }".into(),
            "campaign spec key `arms.l.lqr.thrust` = 1.0 is not allowed: thrust is not a key of \
             lqr: use position, velocity"
                .into(),
        ),
        (
            "l = { fixed_gain = { kp = 1.0, kd = 4.0 }, lqr = { position = 0.02, velocity = 0.05 } }"
                .into(),
            "campaign spec key `arms.l.lqr` is not allowed with fixed_gain".into(),
        ),
        (
            "fg = { pd_only = true, estimator = \"on\" }".to_string(),
            "campaign spec key `arms.fg.estimator` = \"on\" is not allowed: must be true (fly \
             the navigation filter, with the base scenario's [estimator] settings) or false (fly \
             the measurement)"
                .to_string(),
        ),
        (
            "fg = { fixed_gain = 3.0 }".into(),
            "campaign spec key `arms.fg.fixed_gain` = 3.0 is not allowed: must be a table, e.g. \
             { kp = 10.0, kd = 4.0 } (kp [s^-2], kd [s^-1])"
                .into(),
        ),
        (
            "fg = { fixed_gain = { kp = 3.0 } }".into(),
            "campaign spec key `arms.fg.fixed_gain` = { kp = 3.0 } needs both kp and kd, e.g. \
             { kp = 10.0, kd = 4.0 } (kp [s^-2], kd [s^-1])"
                .into(),
        ),
        (
            "fg = { fixed_gain = { kp = -1.0, kd = 4.0 } }".into(),
            "campaign spec key `arms.fg.fixed_gain.kp` = -1 is not allowed: must be finite and \
             >= 0 [s^-2]"
                .into(),
        ),
        (
            "fg = { fixed_gain = { kp = 1.0, kd = \"4\" } }".into(),
            "campaign spec key `arms.fg.fixed_gain.kd` = \"4\" is not allowed: must be a number"
                .into(),
        ),
        (
            "fg = { fixed_gain = { kp = 1.0, kd = 4.0, ki = 0.1 } }".into(),
            "campaign spec key `arms.fg.fixed_gain.ki` is not a key of a fixed gain: use kp \
             [s^-2] and kd [s^-1]"
                .into(),
        ),
        (
            format!(
                "fg = {{ satellite_policy = \"{}\", fixed_gain = {{ kp = 1.0, kd = 4.0 }} }}",
                policy("satellite.policy")
            ),
            "is not allowed with fixed_gain: the fixed gain flies on the thrusters in place of a \
             satellite policy; drop satellite_policy or set it to \"none\""
                .into(),
        ),
        (
            "fg = { pd_only = true, fixed_gain = { kp = 1.0, kd = 4.0 } }".into(),
            "campaign spec key `arms.fg` pd_only = true flies no policy, no fixed gain and no \
             reel law: drop the other keys or pd_only"
                .into(),
        ),
        (
            "fg = { pd_only = \"yes\" }".into(),
            "campaign spec key `arms.fg.pd_only` = \"yes\" is not allowed: must be true or false"
                .into(),
        ),
        (
            "fg = { tether_policy = 3 }".into(),
            "campaign spec key `arms.fg.tether_policy` = 3 is not allowed: must be \"default\" \
             (the shipped policy), \"none\" (PD alone on the reels) or a policy file"
                .into(),
        ),
        (
            "fg = 3".into(),
            "campaign spec key `arms.fg` = 3 is not an arm: write a table, e.g. fg = { pd_only \
             = true } or fg = { tether_policy = \"default\", satellite_policy = \"none\" }"
                .into(),
        ),
        (
            "fg = { tether_policy = \"no/such.policy\", satellite_policy = \"none\" }".into(),
            "campaign spec key `arms.fg.tether_policy` = \"no/such.policy\": no such file or \
             folder"
                .into(),
        ),
    ] {
        let spec = spec(&dir, 2, &format!("pd = {{ pd_only = true }}\n{arm}\n"));
        let out = dir.join("never");
        for cmd in [&["run", "--quiet"][..], &["tune", "--quiet"][..]] {
            let o = campaign(cmd, &spec, &out);
            let err = String::from_utf8_lossy(&o.stderr);
            assert_eq!(o.status.code(), Some(2), "{arm}: {err}");
            assert!(err.contains(&says), "{arm}:\n{err}\nwanted: {says}");
            assert!(!out.exists(), "{arm}: something was written");
        }
    }
    // `tune` without a fixed-gain arm, or with bad flags, is refused before anything runs.
    let spec = spec(
        &dir,
        2,
        &format!("pd = {{ pd_only = true }}\nsac = {{ tether_policy = \"{t}\" }}\n"),
    );
    let out = dir.join("never");
    for (extra, says) in [
        (&[][..], "has no arm with a fixed_gain"),
        (&["--arm", "sac"][..], "--arm sac flies a satellite policy"),
        (&["--arm", "nope"][..], "--arm nope is not an arm of"),
        (
            &["--position-target", "-3"][..],
            "--position-target -3 is not allowed",
        ),
        (&["--kp", "1,-2"][..], "--kp -2 is not allowed"),
    ] {
        let mut args = vec!["tune", "--quiet"];
        args.extend_from_slice(extra);
        let o = campaign(&args, &spec, &out);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(says),
            "{extra:?}: {err}"
        );
        assert!(!out.exists(), "{extra:?}: something was written");
    }
}

#[test]
fn tune_picks_the_cheapest_gain_meeting_the_target_and_brackets_it() {
    let dir = tmp("tune");
    let t = policy("tether.policy");
    let spec = spec(
        &dir,
        3,
        &format!(
            "pd = {{ pd_only = true }}\n\
             fixed = {{ tether_policy = \"{t}\", fixed_gain = {{ kp = 10.0, kd = 4.0 }} }}\n"
        ),
    );
    let out = dir.join("tune");
    let grid = ["tune", "--quiet", "--kp", "1,4,16", "--kd", "1,4,16"];
    let search = [&grid[..], &["--refine", "1", "--position-target", "0.02"]].concat();
    let o = ok(
        campaign(&[&search[..], &["--jobs", "2"]].concat(), &spec, &out),
        "tune",
    );
    let said = String::from_utf8_lossy(&o.stdout);
    let j = json(&out.join("tune.json"));
    let target = j["target"]["position_error_m"].as_f64().unwrap();
    assert_eq!(target, 0.02);
    // The pick is the rule's, over every gain flown.
    let points = j["points"].as_array().unwrap();
    let pos = |p: &Value| p["position_error.ss_max_abs"]["p50"].as_f64().unwrap();
    let isv = |p: &Value| p["isv"]["p50"].as_f64().unwrap();
    let meeting: Vec<&Value> = points.iter().filter(|p| pos(p) <= target).collect();
    assert!(!meeting.is_empty(), "no gain meets 2 cm: {said}");
    let cheapest = meeting
        .iter()
        .min_by(|a, b| isv(a).total_cmp(&isv(b)).then(pos(a).total_cmp(&pos(b))))
        .unwrap();
    assert_eq!(j["pick"]["kp"], cheapest["kp"], "{said}");
    assert_eq!(j["pick"]["kd"], cheapest["kd"], "{said}");
    assert_eq!(j["pick"]["meets_target"], true);
    // Bracketed: each neighbour of the pick on the final axes was flown and is no better.
    let b = &j["bracket"];
    assert_eq!(b["bracketed"], true, "{b}");
    let axis = |k: &str| -> Vec<f64> {
        j["grid"][k]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect()
    };
    let (kp, kd) = (
        j["pick"]["kp"].as_f64().unwrap(),
        j["pick"]["kd"].as_f64().unwrap(),
    );
    let (kps, kds) = (axis("kp_axis"), axis("kd_axis"));
    let i = kps.iter().position(|v| *v == kp).unwrap();
    let k = kds.iter().position(|v| *v == kd).unwrap();
    for (nkp, nkd) in [
        (kps.get(i.wrapping_sub(1)), Some(&kd)),
        (kps.get(i + 1), Some(&kd)),
        (Some(&kp), kds.get(k.wrapping_sub(1))),
        (Some(&kp), kds.get(k + 1)),
    ] {
        let (Some(a), Some(c)) = (nkp, nkd) else {
            // Only a zero gain may lack a neighbour below: nothing is lower.
            assert!(
                kp == 0.0 || kd == 0.0,
                "the pick is on an edge of the final grid: {b}"
            );
            continue;
        };
        let n = points
            .iter()
            .find(|p| p["kp"].as_f64() == Some(*a) && p["kd"].as_f64() == Some(*c))
            .expect("the neighbour was flown");
        assert!(
            !(pos(n) <= target && isv(n) < isv(cheapest)),
            "a neighbour is better: {n}"
        );
    }
    // The same search in lanes of other widths (one sample at a time; 2 + 1) finds the same
    // figures, bit for bit.
    let without = |mut v: Value| {
        for k in ["seconds", "jobs", "lanes"] {
            v.as_object_mut().unwrap().remove(k);
        }
        v
    };
    for lanes in ["1", "2"] {
        let o = dir.join(format!("tune-lanes-{lanes}"));
        let args = [&search[..], &["--jobs", "1", "--lanes", lanes]].concat();
        ok(campaign(&args, &spec, &o), "tune --lanes");
        let other = json(&o.join("tune.json"));
        assert_eq!(other["lanes"].as_u64(), lanes.parse().ok());
        assert!(
            without(other) == without(j.clone()),
            "--lanes {lanes} found other figures"
        );
    }
    // The spec's arms flew the same samples, for comparison; the files are there.
    assert!(j["arms"]["pd"]["isv"]["p50"].is_number());
    assert!(j["front"].as_array().is_some_and(|f| !f.is_empty()));
    let md = std::fs::read_to_string(out.join("tune.md")).unwrap();
    assert!(md.contains("**Pick: kp"), "{md}");
    assert!(std::fs::read(out.join("tune-pareto.png"))
        .unwrap()
        .starts_with(b"\x89PNG"));
    // A share target is of the first arm's median position error.
    let out2 = dir.join("tune-share");
    ok(
        campaign(
            &[&grid[..], &["--refine", "0", "--position-target", "5%"]].concat(),
            &spec,
            &out2,
        ),
        "tune 5%",
    );
    let j2 = json(&out2.join("tune.json"));
    let pd = j2["arms"]["pd"]["position_error.ss_max_abs"]["p50"]
        .as_f64()
        .unwrap();
    let t2 = j2["target"]["position_error_m"].as_f64().unwrap();
    assert!((t2 - 0.05 * pd).abs() <= 1e-15 * pd, "{t2} vs 5 % of {pd}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_training_dispersion_is_the_evaluation_one_with_another_seed() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../campaigns");
    let eval = campaign::Spec::load(&root.join("dispersed.toml")).unwrap();
    let train = campaign::Spec::load(&root.join("training.toml")).unwrap();
    assert_eq!(train.dispersion, eval.dispersion);
    assert_eq!(
        train.base_path.canonicalize().unwrap(),
        eval.base_path.canonicalize().unwrap()
    );
    assert_ne!(train.seed, eval.seed);
    let names =
        |s: &campaign::Spec| -> Vec<String> { s.arms.iter().map(|a| a.name.clone()).collect() };
    assert_eq!(
        names(&train),
        [
            "pd",
            "pd_tether",
            "fixed_gain",
            "fixed_stiff",
            "scheduled",
            "lqr",
            "lqr_soft",
            "reel_law",
            "reel_stiff",
            "pd_sac",
            "residual"
        ]
    );
    // The evaluation flies the training spec's arms in its order, then the laws and the tether
    // policy chosen on the training samples that the training spec does not fly: the reel law
    // tuned again by `campaign tune --spec campaigns/training.toml --arm reel_law`, the
    // feed-forward, whose gain was picked from specs of the training samples that no `campaign
    // tune` makes (docs/measurements.md, "The disturbance feed-forward on the schedule"), and the
    // tether policy picked by a campaign of the candidates on the training samples. Adding them to
    // training.toml would move its hash, which the shipped satellite policy's provenance takes
    // in (TRAINING_SPEC_HASH, tests/tests/default_policies.rs).
    let eval_names = names(&eval);
    let (common, tuned) = eval_names.split_at(names(&train).len());
    assert_eq!(common, names(&train));
    assert_eq!(tuned, ["reel_tuned", "feed_forward", "tether_reel"]);
    // No training sample is an evaluation sample.
    let draws = |s: &campaign::Spec, i| format!("{:?}", s.sample(i).unwrap().params);
    for i in 0..20 {
        assert_ne!(draws(&train, i), draws(&eval, i));
    }
    // The arms say what they fly: PD + tether leaves the thrusters on PD, the fixed gain sits
    // in the satellite slot.
    let arm = |n: &str| eval.arms.iter().find(|a| a.name == n).unwrap();
    assert!(arm("pd_tether").plan.satellite.is_none() && arm("pd_tether").plan.tether.is_some());
    assert!(arm("fixed_gain").plan.fixed_gain.is_some());
    assert!(arm("fixed_gain").plan.satellite.is_none());
    assert!(arm("pd_sac").plan.satellite.is_some());
    for n in ["scheduled", "lqr", "lqr_soft"] {
        assert!(arm(n).plan.satellite_law.is_some() && arm(n).plan.satellite.is_none());
    }
    assert!(arm("scheduled").scheduled_gain().is_some());
    // The residual flies its satellite policy on the scheduled arm's schedule.
    let base = arm("residual").plan.satellite_base.unwrap();
    assert_eq!(Some(base.law), arm("scheduled").plan.satellite_law);
    // The feed-forward flies the scheduled arm's schedule and all of the estimate (gain 1).
    match arm("feed_forward").plan.satellite_law {
        Some(SatelliteLaw::FeedForward(g, ff)) => {
            assert_eq!(Some(g), arm("scheduled").scheduled_gain());
            assert_eq!(ff.gain, 1.0);
        }
        other => panic!("feed_forward flies {other:?}"),
    }
    assert_eq!(
        Some(base.policy),
        arm("residual").plan.satellite.as_ref().map(|p| p.hash)
    );
    // Every arm of both flies the navigation filter: the comparison is of controllers as they
    // would fly, on the estimate.
    for a in eval.arms.iter().chain(&train.arms) {
        assert_eq!(a.estimator, Some(true), "arm {}", a.name);
    }
}
