//! End-to-end smoke training for CI: a few hundred steps of each level on a short deployment,
//! exported to flight policy files that the real controller loads and flies in `trainer eval`;
//! and an interrupted run that resumes bit for bit.
use std::path::{Path, PathBuf};

use controller::core::policy::{SatelliteMlp, TetherMlp};
use msgs::policy::Law;
use trainer::env::LevelKind;
use trainer::run::{train, RunConfig, RunOptions};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-trainer-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn tiny(level: LevelKind, scenario: &Path, steps: u64) -> RunConfig {
    let mut c = RunConfig {
        level,
        seed: 11,
        total_steps: steps,
        warmup_steps: 64,
        replay_capacity: 10_000,
        checkpoint_every: 0,
        eval_every: 150,
        scenario: scenario.display().to_string(),
        ..RunConfig::default()
    };
    c.sac.hidden = vec![16, 16];
    c.sac.batch = 32;
    c.env.episode_steps = 100;
    c
}

fn quiet() -> RunOptions {
    RunOptions {
        quiet: true,
        ..RunOptions::default()
    }
}

#[test]
fn a_smoke_pipeline_ends_in_policies_the_controller_loads_and_flies() {
    let dir = tmp("smoke");
    let scenario = dir.join("short.toml");
    std::fs::write(
        &scenario,
        "name = \"short\"\nduration = 3.0\nsettle_time = 1.0\n",
    )
    .unwrap();
    let t = train(
        &tiny(LevelKind::Tether, &scenario, 300),
        &dir.join("tether"),
        &quiet(),
    )
    .unwrap();
    assert!(t.env_steps >= 300 && t.updates > 200);
    assert!(!t.curves.is_empty() && !t.evals.is_empty());
    for f in [
        "config.toml",
        "curves.csv",
        "evals.csv",
        "curves.png",
        "curves_length.png",
        "checkpoint.safetensors",
        "best.actor.json",
        "final.actor.json",
    ] {
        assert!(dir.join("tether").join(f).is_file(), "missing {f}");
    }
    let tpol = dir.join("tether.policy");
    trainer::export::export(&dir.join("tether/best.actor.json"), &tpol).unwrap();
    let mut tm = TetherMlp::boxed();
    tm.load_bytes(&std::fs::read(&tpol).unwrap())
        .expect("the controller loads the tether policy");

    // The satellite level as it ships: the gains law.
    let mut sc = tiny(LevelKind::Satellite, &scenario, 300);
    sc.tether_policy = tpol.display().to_string();
    sc.env.law = Law::Gains;
    let strained = train(&sc, &dir.join("satellite"), &quiet()).unwrap();
    let spol = dir.join("satellite.policy");
    trainer::export::export(&dir.join("satellite/best.actor.json"), &spol).unwrap();
    let mut sm = SatelliteMlp::boxed();
    sm.load_bytes(&std::fs::read(&spol).unwrap())
        .expect("the controller loads the satellite policy");

    // The exported mean head is the trainer's deterministic action.
    let frozen = trainer::export::load_frozen(&dir.join("tether/best.actor.json")).unwrap();
    let obs = [0.5f32; 18];
    let a = frozen.mean_action(&obs);
    let flown = tm.forward(&obs);
    for k in 0..3 {
        assert!((a[k] - flown[k]).abs() < 1e-5, "{a:?} vs {flown:?}");
    }

    let policies = trainer::eval::Policies {
        tether: std::fs::read(&tpol).unwrap(),
        satellite: Some(std::fs::read(&spol).unwrap()),
    };
    let s = plant_sim::closed_loop::scenario::Scenario::load(&scenario).unwrap();
    let table = trainer::eval::eval(&s, &policies, &dir.join("eval")).unwrap();
    assert!(table.contains("ISV"));
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("eval/eval.json")).unwrap())
            .unwrap();
    assert!(json["pd"]["isv"].is_number() && json["pd_sac"]["isv"].is_number());
    assert_eq!(json["pd_sac"]["samples"], 301);
    for arm in ["pd", "pd_tether", "fixed_gain", "pd_sac"] {
        assert!(
            json[arm]["position_error"]["ss_max_abs"].is_number(),
            "{arm}"
        );
    }
    assert!(json["fixed_gain_search"]["kp"].is_number());
    assert_eq!(sm.law(), Law::Gains);

    // Training selected the policy on the forward that flies: the training-time evaluation
    // of the kept actor and the flight controller flying its exported file agree to the bit.
    let kept: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("satellite/best.actor.json")).unwrap(),
    )
    .unwrap();
    let row = strained
        .evals
        .iter()
        .find(|r| r.total_steps == kept["steps"].as_u64().unwrap())
        .expect("the kept actor was evaluated");
    let (flown, _) = trainer::eval::run(&s, Some(&policies), None).unwrap();
    assert_eq!(row.ss_max_abs, flown.position_error.ss_max_abs);
    assert_eq!(row.isv, flown.isv);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_interrupted_run_resumes_exactly() {
    let dir = tmp("resume");
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, "duration = 3.0\nsettle_time = 1.0\n").unwrap();
    let whole = tiny(LevelKind::Tether, &scenario, 400);
    train(&whole, &dir.join("a"), &quiet()).unwrap();
    // The same run stopped after 200 steps (an episode end), then resumed to 400.
    let first = RunConfig {
        total_steps: 200,
        ..whole.clone()
    };
    train(&first, &dir.join("b"), &quiet()).unwrap();
    let resumed = RunOptions {
        resume: true,
        quiet: true,
        ..RunOptions::default()
    };
    train(&whole, &dir.join("b"), &resumed).unwrap();
    let a = std::fs::read_to_string(dir.join("a/final.actor.json")).unwrap();
    let b = std::fs::read_to_string(dir.join("b/final.actor.json")).unwrap();
    assert_eq!(
        a, b,
        "the resumed run's actor differs from the uninterrupted one"
    );
    // A different config is refused, with the reason.
    let other = RunConfig {
        seed: 12,
        ..whole.clone()
    };
    let e = train(&other, &dir.join("b"), &resumed)
        .unwrap_err()
        .to_string();
    assert!(e.contains("another config"), "{e}");

    // A crash between the checkpoint's files: run c saved its checkpoint at 300 steps, but
    // checkpoint.json still reads as at 200 (run b's, as a crash right after the tensors'
    // rename leaves it). The resume takes the progress saved inside the tensors' file, so it
    // ends where the uninterrupted run does.
    let third = RunConfig {
        total_steps: 300,
        ..whole.clone()
    };
    let mid = dir.join("mid");
    std::fs::create_dir_all(&mid).unwrap();
    train(&first, &mid, &quiet()).unwrap();
    let older = std::fs::read(mid.join("checkpoint.json")).unwrap();
    train(&third, &dir.join("c"), &quiet()).unwrap();
    assert_ne!(std::fs::read(dir.join("c/checkpoint.json")).unwrap(), older);
    std::fs::write(dir.join("c/checkpoint.json"), &older).unwrap();
    train(&whole, &dir.join("c"), &resumed).unwrap();
    let c = std::fs::read_to_string(dir.join("c/final.actor.json")).unwrap();
    assert_eq!(
        a, c,
        "the run resumed after a crash between the checkpoint's files differs from the \
         uninterrupted one"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// The thread count is a speed setting: both levels trained on two threads export the policy
/// files (hashes) of the same runs on one thread, and a run resumed on two threads ends where
/// the uninterrupted one-thread run does.
#[test]
fn two_threads_export_the_policies_of_one_thread() {
    let dir = tmp("threads");
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, "duration = 3.0\nsettle_time = 1.0\n").unwrap();
    let on = |n: usize| RunOptions {
        quiet: true,
        threads: trainer::par::Threads::new(n).unwrap(),
        ..RunOptions::default()
    };
    let mut hashes = Vec::new();
    for n in [1, 2] {
        let d = dir.join(format!("t{n}"));
        train(
            &tiny(LevelKind::Tether, &scenario, 300),
            &d.join("tether"),
            &on(n),
        )
        .unwrap();
        let tpol = d.join("tether.policy");
        let th = trainer::export::export(&d.join("tether/best.actor.json"), &tpol).unwrap();
        let mut sc = tiny(LevelKind::Satellite, &scenario, 300);
        sc.tether_policy = tpol.display().to_string();
        train(&sc, &d.join("satellite"), &on(n)).unwrap();
        let sh = trainer::export::export(&d.join("satellite/best.actor.json"), &d.join("s.policy"))
            .unwrap();
        let fin = std::fs::read_to_string(d.join("satellite/final.actor.json")).unwrap();
        hashes.push((th, sh, fin));
    }
    assert_eq!(
        hashes[0].0, hashes[1].0,
        "tether policy hash, 1 vs 2 threads"
    );
    assert_eq!(
        hashes[0].1, hashes[1].1,
        "satellite policy hash, 1 vs 2 threads"
    );
    assert!(
        hashes[0].2 == hashes[1].2,
        "the final satellite actors differ"
    );
    // Half a tether run on one thread, resumed on two, against the whole run on one.
    let whole = tiny(LevelKind::Tether, &scenario, 400);
    let first = RunConfig {
        total_steps: 200,
        ..whole.clone()
    };
    train(&whole, &dir.join("a"), &on(1)).unwrap();
    train(&first, &dir.join("b"), &on(1)).unwrap();
    let resumed = RunOptions {
        resume: true,
        ..on(2)
    };
    train(&whole, &dir.join("b"), &resumed).unwrap();
    let a = std::fs::read_to_string(dir.join("a/final.actor.json")).unwrap();
    let b = std::fs::read_to_string(dir.join("b/final.actor.json")).unwrap();
    assert!(
        a == b,
        "the run resumed on two threads differs from the whole run"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn a_bad_config_is_refused_with_the_key_and_what_to_do() {
    let dir = tmp("badcfg");
    let p = dir.join("c.toml");
    std::fs::write(&p, "total_steps = 10\n[sac]\nhidden = [512, 512]\n").unwrap();
    let e = RunConfig::load(&p).unwrap_err().to_string();
    assert!(e.contains("sac.hidden") && e.contains("1..=256"), "{e}");
    std::fs::write(&p, "totl_steps = 10\n").unwrap();
    let e = RunConfig::load(&p).unwrap_err().to_string();
    assert!(
        e.contains("unknown field") && e.contains("totl_steps"),
        "{e}"
    );
    let c = RunConfig {
        level: LevelKind::Satellite,
        ..RunConfig::default()
    };
    let e = c.validate().unwrap_err().to_string();
    assert!(e.contains("--tether-policy"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}
