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
        err.contains("cargo build -p campaign -p controller --bins"),
        "{err}"
    );
}

/// A mistyped subcommand gets the one it is near; a flag that sets a scenario value is named
/// as the flag; both exit 2.
#[test]
fn a_mistyped_command_gets_a_suggestion_and_a_bad_flag_is_named_as_a_flag() {
    let o = sil(&["rnu".as_ref()]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("unrecognized subcommand 'rnu'")
            && err.contains("a similar subcommand exists: 'run'"),
        "{err}"
    );
    let dir = tmp("duration-0");
    let out = dir.join("o");
    let o = sil(&[
        "run".as_ref(),
        "--duration".as_ref(),
        "0".as_ref(),
        "--out".as_ref(),
        out.as_os_str(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("sil: --duration 0 is not allowed: must be finite and > 0 [s]"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}
