//! The Python package (`python/`, `ttfs`): maturin builds its abi3 wheel from this build's own
//! target folder and release profile, pip installs it into a scratch folder put first on
//! `PYTHONPATH` (gymnasium, numpy, pytest and onnxruntime come from python3's own packages),
//! and the package's pytest suite runs
//! (`python/tests`: Gymnasium's env checker, bit agreement with the Rust env, the vector env's
//! autoreset, the policy round trips, ONNX included, the errors). Skipped, with one line naming what is
//! missing and the command that installs it, only when python3 or one of those packages is
//! absent (`TTFS_REQUIRE_ALL=1`, as `.ci/run` sets, makes it a failure).
mod common;

use std::path::Path;
use std::process::Command;
use std::time::{Duration, Instant};

use common::*;

/// The wheel build (mostly the crate itself: its dependencies are this build's) and the suite.
const WATCHDOG: Duration = Duration::from_secs(1800);

#[test]
fn the_python_package_passes_its_pytest_suite() {
    let modules = ["maturin", "gymnasium", "numpy", "pytest", "onnxruntime"];
    if let Some(why) = python_missing(&["python3"], &modules) {
        xtask::skip(file!(), &why, &[]);
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let exe = std::env::current_exe().unwrap();
    let target = xtask::target_dir_of(&exe).expect("the test runs from a cargo target folder");
    let dir = tmp("python-package");
    let wheels = dir.join("wheels");
    let started = Instant::now();
    let mut build = Command::new("python3");
    build
        .args([
            "-m",
            "maturin",
            "build",
            "--release",
            "--quiet",
            "--manifest-path",
        ])
        .arg(root.join("python/Cargo.toml"))
        .arg("--out")
        .arg(&wheels)
        .env("CARGO_TARGET_DIR", &target);
    let o = output_within(build, WATCHDOG, "maturin build");
    assert!(
        o.status.success(),
        "maturin build failed:\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    eprintln!(
        "maturin build: {:.0} s into {}",
        started.elapsed().as_secs_f64(),
        target.display()
    );
    let wheel = std::fs::read_dir(&wheels)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "whl"))
        .expect("maturin wrote a wheel");
    let name = wheel.file_name().unwrap().to_string_lossy().to_string();
    assert!(name.contains("abi3"), "{name} is not an abi3 wheel");
    // Installed into a folder of its own, put first on the path: the suite imports this
    // wheel whatever else the interpreter has installed.
    let site = dir.join("site");
    let mut install = Command::new("python3");
    install
        .args([
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--no-index",
            "--target",
        ])
        .arg(&site)
        .arg(&wheel);
    let o = output_within(install, WATCHDOG, "pip install");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // From the scratch folder, so that `import ttfs` is the installed wheel and not the
    // sources in python/ttfs.
    let mut pytest = Command::new("python3");
    pytest
        .args(["-m", "pytest", "-q", "-p", "no:cacheprovider"])
        .arg(root.join("python/tests"))
        .env("PYTHONPATH", &site)
        .current_dir(&dir);
    let o = output_within(pytest, WATCHDOG, "pytest");
    let out = String::from_utf8_lossy(&o.stdout);
    eprintln!("{out}");
    assert!(
        o.status.success(),
        "the package's pytest suite failed:\n{out}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );
    let _ = std::fs::remove_dir_all(&dir);
}
