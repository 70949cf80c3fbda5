//! The tuned reel law (`reel_law = { kp, kd, feed_forward }`, the core's `TetherLaw::Reel`):
//! its arm flies the same bits in `campaign run` (in lanes and one sample at a time),
//! `campaign replay` and `plant-sim simulate` of the replayed scenario; its keys are checked
//! by name; and its feed-forward alone holds the nominal ramp's reel speed.
use std::path::{Path, PathBuf};
use std::process::Output;

mod common;
use common::{bin, ok, policy, tmp};

use msgs::Command as ControlCommand;
use plant_sim::closed_loop::policies::{plan_policies_in_process, PolicyArgs};
use plant_sim::closed_loop::scenario::Scenario;

/// A 10 s base (settle 2 s) and a spec of 7 samples dispersed as campaigns/dispersed.toml is
/// (the reel motor constants too: the law's feed-forward must take the nominal ke, not the
/// sample's), with `arms`.
fn spec(dir: &Path, arms: &str) -> PathBuf {
    std::fs::write(
        dir.join("base.toml"),
        "name = \"base\"\nduration = 10.0\nsettle_time = 2.0\n[pass]\nmax_position_error = 0.5\n",
    )
    .unwrap();
    let text = format!(
        "scenario = \"base.toml\"\nsamples = 7\nseed = 11\n[dispersion]\n\
         \"plant.m\" = {{ uniform = [45.0, 55.0] }}\n\
         \"plant.ke\" = {{ uniform = [0.26125, 0.28875] }}\n\
         \"plant.km\" = {{ uniform = [0.26125, 0.28875] }}\n\
         \"disturbances.delta_sign\" = {{ choice = [1.0, -1.0] }}\n\
         \"initial.position_offset\" = {{ uniform = [-0.05, 0.05] }}\n\
         \"sensors.position_noise\" = {{ uniform = [0.0, 0.01] }}\n\
         \"actuators.max_thrust\" = {{ choice = [1.0] }}\n\
         [arms]\n{arms}"
    );
    let p = dir.join("spec.toml");
    std::fs::write(&p, text).unwrap();
    p
}

fn campaign_run(spec: &Path, out: &Path, lanes: &str, jobs: &str) -> Output {
    bin()
        .args([
            "campaign", "run", "--quiet", "--lanes", lanes, "--jobs", jobs, "--spec",
        ])
        .arg(spec)
        .arg("--out")
        .arg(out)
        .env_remove("SLURM_ARRAY_TASK_ID")
        .env_remove("JOB_COMPLETION_INDEX")
        .output()
        .unwrap()
}

#[test]
fn a_reel_law_arm_flies_the_same_bits_in_run_replay_and_simulate_in_lanes_and_alone() {
    let dir = tmp("bits");
    let spec = spec(
        &dir,
        &format!(
            "pd = {{ pd_only = true, estimator = true }}\n\
             pd_tether = {{ tether_policy = \"{}\", satellite_policy = \"none\", estimator = true }}\n\
             reel = {{ reel_law = {{ kp = 20.0, kd = 1.0, feed_forward = true }}, \
             satellite_policy = \"none\", estimator = true }}\n\
             reel_alone = {{ reel_law = {{ kp = 3.0, kd = 0.5, feed_forward = false }}, \
             satellite_policy = \"none\" }}\n",
            policy("tether.policy")
        ),
    );
    let one = dir.join("lanes-1");
    ok(campaign_run(&spec, &one, "1", "1"), "run --lanes 1");
    let many = dir.join("lanes-4");
    ok(campaign_run(&spec, &many, "4", "2"), "run --lanes 4");
    let bytes = std::fs::read(one.join("samples.jsonl")).unwrap();
    assert!(
        bytes == std::fs::read(many.join("samples.jsonl")).unwrap(),
        "--lanes 4 --jobs 2 wrote another samples.jsonl than --lanes 1"
    );
    let lines: Vec<serde_json::Value> = String::from_utf8(bytes)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 7);
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(one.join("campaign.json")).unwrap()).unwrap();
    let flies = &meta["arm_flies"]["reel"];
    assert_eq!(
        (&flies["tether"], &flies["satellite"], &flies["reel_law"]),
        (
            &serde_json::json!("none"),
            &serde_json::json!("none"),
            &serde_json::json!({"kp": 20.0, "kd": 1.0, "feed_forward": true})
        ),
        "campaign.json does not say what the reel arm flies: {meta}"
    );
    // The law flies: with the ramp's feed-forward the tethers no longer lag PD's 0.79 m.
    for l in &lines {
        let (pd, reel) = (
            l["arms"]["pd"]["tether_length_error"]["ss_max_abs"]
                .as_f64()
                .unwrap(),
            l["arms"]["reel"]["tether_length_error"]["ss_max_abs"]
                .as_f64()
                .unwrap(),
        );
        assert!(
            pd > 0.5 && reel < 0.1,
            "sample {}: PD {pd} m, reel law {reel} m",
            l["index"]
        );
    }
    let index = 5;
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
    for arm in ["reel", "reel_alone"] {
        let report: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(rdir.join(arm).join("report.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            report, lines[index]["arms"][arm],
            "{arm}: replay against run"
        );
        let scenario = std::fs::read_to_string(rdir.join(arm).join("scenario.toml")).unwrap();
        assert!(scenario.contains("reel_law"), "{scenario}");
        let sim = dir.join(format!("sim-{arm}"));
        let mut s = bin();
        s.args(["simulate", "--no-mcap", "--scenario"])
            .arg(rdir.join(arm).join("scenario.toml"))
            .arg("--out")
            .arg(&sim);
        let o = ok(s.output().unwrap(), "simulate");
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("reel law kp"),
            "simulate does not say it flies the reel law: {}",
            String::from_utf8_lossy(&o.stdout)
        );
        assert!(
            std::fs::read(rdir.join(arm).join("trace.csv")).unwrap()
                == std::fs::read(sim.join("trace.csv")).unwrap(),
            "{arm}: simulate of the replayed scenario flies another trace"
        );
    }
}

#[test]
fn bad_reel_law_keys_are_refused_naming_the_key_and_nothing_is_written() {
    let dir = tmp("refusals");
    for (law, key, says) in [
        (
            "reel_law = { kp = -1.0, kd = 1.0, feed_forward = true }",
            "arms.r.reel_law.kp",
            "= -1 is not allowed: must be finite and >= 0 [V/m]",
        ),
        (
            "reel_law = { kp = 1.0, kd = 1.0 }",
            "arms.r.reel_law",
            "needs kp, kd and feed_forward",
        ),
        (
            "reel_law = { kp = 1.0, kd = 1.0, feed_forward = \"yes\" }",
            "arms.r.reel_law.feed_forward",
            "must be true (add the ramp's voltage) or false",
        ),
        (
            "reel_law = { kp = 1.0, kd = 1.0, feed_forward = true, ki = 2.0 }",
            "arms.r.reel_law.ki",
            "is not a key of a reel law",
        ),
        ("reel_law = 3", "arms.r.reel_law", "must be a table"),
        (
            "reel_law = { kp = 1.0, kd = 1.0, feed_forward = true }, tether_policy = \"default\"",
            "arms.r.tether_policy",
            "is not allowed with reel_law",
        ),
        (
            "reel_law = { kp = 1.0, kd = 1.0, feed_forward = true }, pd_only = true",
            "arms.r",
            "no reel law",
        ),
    ] {
        let spec = spec(
            &dir,
            &format!("pd = {{ pd_only = true }}\nr = {{ {law} }}\n"),
        );
        let out = dir.join("never");
        let o = campaign_run(&spec, &out, "1", "1");
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{law} ran");
        assert!(
            err.contains(&format!("`{key}`")) && err.contains(says),
            "{law}: {err}"
        );
        assert!(!out.exists(), "{law}: something was written");
    }
}

/// The reel speeds of the deployment `toml` flown by its planned controller, one per step.
fn reel_speeds(toml: &str) -> (Scenario, Vec<[f64; 3]>) {
    let scenario = Scenario::from_toml_str(toml, "feed-forward.toml").unwrap();
    let plan = plan_policies_in_process(&PolicyArgs::default(), &scenario).unwrap();
    let mut c = plan.in_process_controller(&scenario).unwrap();
    let mut sim = scenario.simulation();
    let mut speeds = Vec::new();
    let mut cmd = ControlCommand::ZERO;
    loop {
        let s = sim.state();
        speeds.push([s.reel_speed(0), s.reel_speed(1), s.reel_speed(2)]);
        if sim.is_done() {
            break;
        }
        c.step(&s, &mut cmd).unwrap();
        sim.actuate(&mut cmd);
        sim.advance(&cmd);
    }
    (scenario, speeds)
}

/// The feed-forward alone (PD's reel gains and the law's at 0) on Table 1's plant, the
/// paper's 100 s ramp at a = 1 m/s.
///
/// Without the reel disturbance, Eq. (6) under `nu = (ke / Dr) a` is at rest at ldot = a
/// exactly; what is left is rounding. The voltage per speed, 1 / (Tm b), and the plant's
/// `-ldot/Tm + b nu` are each a few roundings (about 6 x 2^-53 of a: 7e-16 m/s), and every step
/// rounds the speed to an ulp of 1 m/s (2.2e-16), which the reel's lag forgets by
/// exp(-dt/Tm) = 0.885 a step: at most 2.2e-16 / (1 - 0.885) = 1.9e-15 m/s held. The bound
/// 1e-13 m/s is 40 times their sum; a feed-forward off by one part in 10^12 crosses it.
///
/// With the disturbance (`s = +-1`), `Tm ldd = a - c ldot` with `c = 1 - s Dr sin l` in
/// [1 - Dr, 1 + Dr], so the speed cannot leave [a / (1 + Dr), a / (1 - Dr)] (at either end
/// ldd points back in): 0.952 .. 1.053 m/s, whatever the sign.
#[test]
fn the_feed_forward_alone_holds_the_nominal_ramps_reel_speed() {
    let base = "[gains]\nkp1 = 0.0\nkd1 = 0.0\n[policies]\nsatellite = \"none\"\n\
                reel_law = { kp = 0.0, kd = 0.0, feed_forward = FF }\n";
    let (scenario, speeds) = reel_speeds(&format!(
        "{}[disturbances]\nreels = false\n",
        base.replace("FF", "true")
    ));
    let a = scenario.params.a;
    assert_eq!(speeds.len(), 10_001);
    let worst = speeds
        .iter()
        .flatten()
        .map(|v| (v - a).abs())
        .fold(0.0, f64::max);
    assert!(
        worst <= 1e-13,
        "the reel speed left the ramp's by {worst:e} m/s"
    );
    // Without it the reels stop: the test sees the feed-forward.
    let (_, off) = reel_speeds(&format!(
        "{}[disturbances]\nreels = false\n",
        base.replace("FF", "false")
    ));
    assert!(off.last().unwrap()[0].abs() < 1e-6, "{:?}", off.last());
    let dr = scenario.params.drum;
    for sign in ["1.0", "-1.0"] {
        let (_, speeds) = reel_speeds(&format!(
            "{}[disturbances]\ndelta_sign = {sign}\n",
            base.replace("FF", "true")
        ));
        let (lo, hi) = speeds
            .iter()
            .flatten()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &v| {
                (lo.min(v), hi.max(v))
            });
        assert!(
            lo >= a / (1.0 + dr) && hi <= a / (1.0 - dr),
            "s = {sign}: the reel speed spans {lo} .. {hi} m/s"
        );
    }
}
