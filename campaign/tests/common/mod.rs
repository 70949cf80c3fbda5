//! What the plant-sim binaries' tests share: the binary, a fresh scratch folder, a shipped
//! policy's path, and a run that must pass.
#![allow(dead_code)] // each test binary uses its own share of these

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// `plant-sim`, the binary under test.
pub fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_plant-sim"))
}

/// An empty scratch folder for `name` in the calling test file and this process: the file's
/// name keeps two files' `tmp("bits")` apart in their one test binary (tests/main.rs).
#[track_caller]
pub fn tmp(name: &str) -> PathBuf {
    let file = Path::new(std::panic::Location::caller().file());
    let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("test");
    let d = std::env::temp_dir().join(format!("ttfs-{stem}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// The absolute path of the shipped policy `name` (in the checkout's policies/).
pub fn policy(name: &str) -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../policies")
        .join(name)
        .canonicalize()
        .unwrap()
        .display()
        .to_string()
}

/// `out`, after asserting that `what` succeeded (its stderr and stdout in the message if not).
pub fn ok(out: Output, what: &str) -> Output {
    assert!(
        out.status.success(),
        "{what} failed: {}\n{}",
        String::from_utf8_lossy(&out.stderr),
        String::from_utf8_lossy(&out.stdout)
    );
    out
}
