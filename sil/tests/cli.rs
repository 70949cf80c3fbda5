//! `sil` as a user starts it, without a plant or a controller to run.
use std::io::Read;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

const WATCHDOG: Duration = Duration::from_secs(120);

/// A fresh, empty folder for one test.
fn tmp(name: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-sil-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Runs `sil ARGS` and returns its output; a hung sil is killed and fails the test (a
/// watchdog, not a timing assertion).
fn sil(args: &[&std::ffi::OsStr]) -> Output {
    let mut child = Command::new(env!("CARGO_BIN_EXE_sil"))
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        if start.elapsed() > WATCHDOG {
            let _ = child.kill();
            let _ = child.wait();
            panic!("sil {args:?} hung for {WATCHDOG:?}: killed by the test watchdog");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let (mut stdout, mut stderr) = (Vec::new(), Vec::new());
    child
        .stdout
        .take()
        .unwrap()
        .read_to_end(&mut stdout)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_end(&mut stderr)
        .unwrap();
    Output {
        status,
        stdout,
        stderr,
    }
}

#[test]
fn a_missing_binary_is_named_with_the_command_that_builds_it() {
    let dir = tmp("missing");
    let out = sil(&[
        "run".as_ref(),
        "--bin-dir".as_ref(),
        dir.as_os_str(),
        "--out".as_ref(),
        dir.join("o").as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("the `plant-sim` binary is missing"), "{err}");
    assert!(
        err.contains("cargo build -p plant-sim -p controller --bins"),
        "{err}"
    );
}
