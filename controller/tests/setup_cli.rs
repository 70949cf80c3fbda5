//! `controller run --setup FILE` as `sil run` and a user start it: a setup the controller
//! cannot fly is refused before it serves, naming the file's key, and nothing is served.
use std::path::PathBuf;
use std::process::Command;

use controller::setup::Setup;
use msgs::folder::run::CONTROLLER_SETUP;

fn dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-setup-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `controller run --setup FILE` on a prefix nobody serves: its exit code and stderr.
fn run_on(setup: &std::path::Path) -> (Option<i32>, String) {
    let o = Command::new(env!("CARGO_BIN_EXE_controller"))
        .args(["run", "--prefix", "ttfs-setup-cli-unserved", "--setup"])
        .arg(setup)
        .output()
        .expect("run controller");
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

#[test]
fn a_setup_the_controller_cannot_fly_is_refused_naming_its_key() {
    let d = dir("refused");
    let path = d.join(CONTROLLER_SETUP);
    let good = Setup::default().to_toml();
    for (text, says) in [
        (
            good.replace("kp1 = ", "kp_1 = "),
            "unknown field `kp_1`".to_string(),
        ),
        (
            good.replace("omega0 = 0.003", "omega0 = inf"),
            "setup reference.omega0 = inf is not allowed: it must be finite".to_string(),
        ),
        (
            good.replace("mode = \"pd\"", "mode = \"lqr\""),
            "unknown variant `lqr`".to_string(),
        ),
        ("".to_string(), "missing field `mode`".to_string()),
    ] {
        std::fs::write(&path, &text).unwrap();
        let (code, stderr) = run_on(&path);
        assert_eq!(code, Some(msgs::exit::ERROR.into()), "{text}\n{stderr}");
        assert!(stderr.contains("--setup: "), "{stderr}");
        assert!(stderr.contains(&says), "{says:?} not in {stderr}");
    }
    let (code, stderr) = run_on(&d.join("absent.toml"));
    assert_eq!(code, Some(msgs::exit::ERROR.into()), "{stderr}");
    assert!(stderr.contains("absent.toml"), "{stderr}");
    let _ = std::fs::remove_dir_all(&d);
}
