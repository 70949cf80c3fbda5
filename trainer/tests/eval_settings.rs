//! `trainer eval` flies a scenario's `[sensors]` and `[actuators]` as `plant-sim simulate`
//! does: with noise and saturation its figures differ from the noise-free ones, and each arm's
//! report equals the one `plant-sim simulate` computes for the same scenario and policies
//! (`plant_sim::closed_loop::policies::plan_policies_in_process` + `plant_sim::closed_loop::runner::simulate`, the calls
//! the binary makes), the fixed-gain arm through the scenario's `[policies] fixed_gain`.
use std::path::{Path, PathBuf};

use plant_sim::closed_loop::policies::{plan_policies_in_process, PolicyArgs};
use plant_sim::closed_loop::scenario::Scenario;
use serde_json::Value;

fn policy(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../policies")
        .join(name)
        .canonicalize()
        .unwrap()
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-eval-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A 6 s deployment, with the given extra tables.
fn scenario(dir: &Path, name: &str, extra: &str) -> (PathBuf, Scenario) {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!("name = \"{name}\"\nduration = 6.0\nsettle_time = 1.0\n{extra}"),
    )
    .unwrap();
    let s = Scenario::load(&p).unwrap();
    (p, s)
}

fn eval(s: &Scenario, out: &Path) -> (String, Value) {
    let policies = trainer::eval::Policies {
        tether: std::fs::read(policy("tether.policy")).unwrap(),
        satellite: Some(std::fs::read(policy("satellite.policy")).unwrap()),
    };
    let table = trainer::eval::eval(s, &policies, out).unwrap();
    let json =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval.json")).unwrap()).unwrap();
    (table, json)
}

/// The report `plant-sim simulate --scenario FILE [flags]` computes, read back from its JSON
/// text as eval.json is (both are written in shortest round-trip form, so equal numbers give
/// equal text and equal values read back).
fn simulate(file: &Path, args: &PolicyArgs) -> Value {
    let s = Scenario::load(file).unwrap();
    let plan = plan_policies_in_process(args, &s).unwrap();
    let mut c = plan.in_process_controller(&s).unwrap();
    let (report, _) =
        plant_sim::closed_loop::runner::simulate::<std::io::Sink, _>(&s, &mut c, None, 1).unwrap();
    serde_json::from_str(&serde_json::to_string_pretty(&report).unwrap()).unwrap()
}

const NOISE: &str = "[sensors]\nposition_noise = 0.004\nvelocity_noise = 0.0004\n\
                     length_noise = 0.001\nseed = 5\n[actuators]\nmax_thrust = 0.3\n";

#[test]
fn eval_flies_the_scenarios_sensors_and_actuators_as_simulate_does() {
    let dir = tmp("settings");
    let (_, clean) = scenario(&dir, "clean", "");
    let (noisy_file, noisy) = scenario(&dir, "noisy", NOISE);
    let (clean_table, clean_json) = eval(&clean, &dir.join("clean"));
    let (noisy_table, noisy_json) = eval(&noisy, &dir.join("noisy"));
    assert!(
        noisy_table.contains("sensor noise sd: position 0.004 m"),
        "{noisy_table}"
    );
    assert!(
        noisy_table.contains("thrust 0.3 m/s^2 per axis"),
        "{noisy_table}"
    );
    assert!(clean_table.contains("no sensor noise"), "{clean_table}");
    assert_eq!(noisy_json["scenario"]["sensors"]["position_noise"], 0.004);
    assert_eq!(noisy_json["scenario"]["actuators"]["max_thrust"], 0.3);
    // Not the noise-free figures: every arm that closes a loop on the noisy state moves.
    for arm in ["pd", "pd_tether", "pd_sac"] {
        for fig in ["isv", "peak_thrust"] {
            assert_ne!(noisy_json[arm][fig], clean_json[arm][fig], "{arm} {fig}");
        }
        assert_ne!(
            noisy_json[arm]["position_error"], clean_json[arm]["position_error"],
            "{arm}"
        );
    }
    // The plant saturates at 0.3 m/s^2 and counts it.
    assert!(noisy_json["pd_sac"]["peak_thrust"].as_f64().unwrap() <= 0.3);
    assert!(noisy_json["pd"]["clipped_commands"].as_u64().unwrap() > 0);
    assert_eq!(clean_json["pd"]["clipped_commands"], 0);
    // Each arm is what `plant-sim simulate` flies on the same scenario and policies.
    let (t, sat) = (policy("tether.policy"), policy("satellite.policy"));
    let flags = |tether: Option<&PathBuf>, satellite: Option<&PathBuf>, pd_only| PolicyArgs {
        tether_policy: tether.cloned(),
        satellite_policy: satellite.cloned(),
        pd_only,
        policy_dir: None,
    };
    assert_eq!(
        simulate(&noisy_file, &flags(None, None, true)),
        noisy_json["pd"]
    );
    assert_eq!(
        simulate(&noisy_file, &flags(Some(&t), Some(&sat), false)),
        noisy_json["pd_sac"]
    );
    // PD + the tether policy alone, and the two fixed gains: the scenario's [policies].
    for (arm, search) in [
        ("pd_tether", None),
        ("fixed_gain", Some("fixed_gain_search")),
        ("fixed_gain_matched", Some("fixed_gain_matched_search")),
    ] {
        let table = match search {
            None => "satellite = \"none\"\n".to_string(),
            Some(k) => format!(
                "fixed_gain = {{ kp = {}, kd = {} }}\n",
                noisy_json[k]["kp"], noisy_json[k]["kd"]
            ),
        };
        let (file, _) = scenario(
            &dir,
            &format!("noisy-{arm}"),
            &format!("{NOISE}[policies]\ntether = \"{}\"\n{table}", t.display()),
        );
        assert_eq!(
            simulate(&file, &PolicyArgs::default()),
            noisy_json[arm],
            "{arm}"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn the_fixed_gain_search_brackets_its_optimum_and_shows_it() {
    let dir = tmp("bracket");
    let (_, noisy) = scenario(&dir, "noisy", NOISE);
    let (table, json) = eval(&noisy, &dir.join("eval"));
    for key in ["fixed_gain_search", "fixed_gain_matched_search"] {
        let s = &json[key];
        assert_eq!(s["bracket"]["bracketed"], true, "{key}: {}", s["bracket"]);
        let points = s["points"].as_array().unwrap();
        assert_eq!(points.len() as u64, s["flown"].as_u64().unwrap());
        let (kp, kd) = (s["kp"].as_f64().unwrap(), s["kd"].as_f64().unwrap());
        let best = points
            .iter()
            .find(|p| p["kp"].as_f64() == Some(kp) && p["kd"].as_f64() == Some(kd))
            .expect("the best gain is among the points");
        // Most accurate: no stable gain flown has a smaller steady-state position error (a
        // gain past the stability limit never wins).
        assert_eq!(best["stable"], true);
        if key == "fixed_gain_search" {
            let e = |p: &Value| p["position_error_ss_max_abs"].as_f64().unwrap();
            assert!(
                points
                    .iter()
                    .filter(|p| p["stable"] == true)
                    .all(|p| e(p) >= e(best)),
                "{key}"
            );
        }
        // Each side is named: a flown neighbour no better, the stability limit, or zero gain.
        for side in ["kp_below", "kp_above", "kd_below", "kd_above"] {
            let b = s["bracket"][side].as_str().unwrap();
            assert!(
                ["worse", "unstable", "zero"].contains(&b),
                "{key} {side}: {b}"
            );
        }
    }
    // The table shows the best gain and its neighbours, and the verdict.
    assert!(table.contains("(the most accurate fixed gain)"), "{table}");
    assert!(
        table.contains("(the cheapest fixed gain as accurate as PD+SAC)"),
        "{table}"
    );
    assert!(table.contains("  kp below "), "{table}");
    assert!(
        table.contains("fixed gains flown beat it on both"),
        "{table}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
