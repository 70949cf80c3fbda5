//! The trainer's `--out` folders follow the convention of every ttfs command (docs/cli.md): a
//! folder that holds an earlier run's results is refused with exit 2, the message naming the
//! files and what to do, and is left as it was; `--force` replaces those files, and a
//! training command's `--resume` continues the run there.
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-out-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn trainer(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_trainer"))
        .args(args)
        .output()
        .unwrap()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

fn done(o: &Output) {
    assert!(
        o.status.success(),
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        stderr(o)
    );
}

/// A short deployment, and the level's defaults shrunk to a few hundred steps on it.
fn short_run(dir: &Path) -> (String, String) {
    let scenario = dir.join("short.toml");
    std::fs::write(&scenario, "duration = 3.0\nsettle_time = 1.0\n").unwrap();
    let config = dir.join("small.toml");
    std::fs::write(
        &config,
        "total_steps = 200\nwarmup_steps = 64\nactor_delay = 50\nreplay_capacity = 10000\n\
         checkpoint_every = 100\neval_every = 100\n\n[sac]\nhidden = [16, 16]\nbatch = 32\n\n\
         [env]\nepisode_steps = 100\n",
    )
    .unwrap();
    (scenario.display().to_string(), config.display().to_string())
}

fn read(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn a_training_folder_with_an_earlier_run_is_refused_unless_resumed_or_forced() {
    let dir = tmp("train");
    let (scenario, config) = short_run(&dir);
    let out = dir.join("run");
    let out_s = out.display().to_string();
    let tether = |extra: &[&str]| {
        let mut a = vec![
            "tether",
            "--out",
            &out_s,
            "--config",
            &config,
            "--scenario",
            &scenario,
            "--quiet",
        ];
        a.extend_from_slice(extra);
        trainer(&a)
    };
    done(&tether(&[]));
    let (actor, curves) = (
        read(&out.join("final.actor.json")),
        read(&out.join("curves.csv")),
    );

    // Again into the same folder: refused, naming the folder, its files and both ways on,
    // with the earlier run's results untouched.
    let o = tether(&["--seed", "2"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.starts_with("trainer: ")
            && e.contains(&out_s)
            && e.contains("final.actor.json")
            && e.contains("--force")
            && e.contains("--resume"),
        "{e}"
    );
    assert_eq!(read(&out.join("final.actor.json")), actor);
    assert_eq!(read(&out.join("curves.csv")), curves);

    // A link in the folder stops a resume with advice that fits it: not --force, which does
    // not go with --resume.
    let link = out.join("stray");
    std::os::unix::fs::symlink(dir.join("elsewhere"), &link).unwrap();
    let o = tether(&["--resume", "--steps", "300"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains("cannot resume")
            && e.contains("stray, a symbolic link to")
            && e.contains("remove it and resume again")
            && !e.contains("--force"),
        "{e}"
    );
    assert_eq!(read(&out.join("final.actor.json")), actor);
    std::fs::remove_file(&link).unwrap();

    // --resume continues the run there, further.
    let steps = |f: &serde_json::Value| f["steps"].as_u64().unwrap();
    done(&tether(&["--resume", "--steps", "300"]));
    let resumed: serde_json::Value =
        serde_json::from_slice(&read(&out.join("final.actor.json"))).unwrap();
    assert!(steps(&resumed) >= 300, "{resumed}");

    // --force starts over there: the new run's files replace the earlier ones.
    done(&tether(&["--force", "--seed", "2"]));
    let forced: serde_json::Value =
        serde_json::from_slice(&read(&out.join("final.actor.json"))).unwrap();
    assert_eq!(forced["seed"], 2, "{forced}");
    assert!(steps(&forced) < 300, "{forced}");

    // Both at once is a usage error.
    let o = tether(&["--force", "--resume"]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn an_eval_or_pipeline_folder_with_earlier_results_is_refused_before_anything_runs() {
    let dir = tmp("eval");
    let (scenario, config) = short_run(&dir);
    let policy = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../policies/tether.policy")
        .display()
        .to_string();

    let eval_dir = dir.join("eval");
    std::fs::create_dir_all(&eval_dir).unwrap();
    std::fs::write(eval_dir.join("eval.json"), "earlier").unwrap();
    let eval_s = eval_dir.display().to_string();
    let eval = |extra: &[&str]| {
        let mut a = vec![
            "eval",
            "--tether-policy",
            &policy,
            "--scenario",
            &scenario,
            "--out",
            &eval_s,
            "--no-mcap",
        ];
        a.extend_from_slice(extra);
        trainer(&a)
    };
    let o = eval(&[]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("eval.json") && e.contains("--force"), "{e}");
    assert_eq!(read(&eval_dir.join("eval.json")), b"earlier");
    done(&eval(&["--force"]));
    let json: serde_json::Value =
        serde_json::from_slice(&read(&eval_dir.join("eval.json"))).unwrap();
    assert!(json["pd_sac"].is_object(), "{json}");

    // A pipeline's folder holding an exported policy: refused before any training starts.
    let p = dir.join("pipeline");
    std::fs::create_dir_all(&p).unwrap();
    std::fs::write(p.join("tether.policy"), "earlier").unwrap();
    let o = trainer(&[
        "pipeline",
        "--out",
        &p.display().to_string(),
        "--config",
        &config,
        "--scenario",
        &scenario,
        "--tether-steps",
        "200",
        "--satellite-steps",
        "200",
        "--quiet",
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(e.contains("tether.policy") && e.contains("--force"), "{e}");
    assert!(
        !p.join("tether").exists(),
        "the pipeline trained into a refused folder"
    );
    assert_eq!(read(&p.join("tether.policy")), b"earlier");
    let _ = std::fs::remove_dir_all(&dir);
}
