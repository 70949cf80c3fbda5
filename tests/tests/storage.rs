//! Storage faults: `sil run`, `campaign run` and `trainer` into a full 2 MiB tmpfs fail with
//! exit 2 naming the file they could not write, and never report a pass. Needs `mount` (root); without it
//! each test says why it is skipped in one line (`TTFS_REQUIRE_ALL=1` makes that a failure).
mod common;

use std::path::{Path, PathBuf};
use std::time::Duration;

use common::*;

const WATCHDOG: Duration = Duration::from_secs(120);

/// A 2 MiB tmpfs mounted at a fresh folder, unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    /// Mounts it and fills it but for `free` bytes; None (with the reason printed) when
    /// mounting is not permitted here.
    fn full(name: &str, free: u64) -> Option<Tmpfs> {
        let dir = tmp(name).join("fs");
        std::fs::create_dir_all(&dir).unwrap();
        let o = std::process::Command::new("mount")
            .args(["-t", "tmpfs", "-o", "size=2m", "tmpfs"])
            .arg(&dir)
            .output();
        let why = match o {
            Ok(o) if o.status.success() => None,
            Ok(o) => Some(format!(
                "cannot mount a tmpfs here (mount said: {}); mounting needs root: run the tests \
                 as root",
                String::from_utf8_lossy(&o.stderr).trim().replace('\n', " ")
            )),
            Err(e) => Some(format!(
                "`mount` cannot be run ({e}); install it with `apt-get install mount`"
            )),
        };
        if let Some(why) = why {
            xtask::skip(file!(), &why, &[]);
            return None;
        }
        let fs = Tmpfs(dir);
        let fill = vec![0u8; (2 << 20) - free as usize];
        // The filler takes what it can; the rest of the space is what the run gets.
        let _ = std::fs::write(fs.0.join("fill"), &fill);
        Some(fs)
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = std::process::Command::new("umount").arg(&self.0).status();
    }
}

fn assert_failed_naming(o: &std::process::Output, out: &Path, what: &str) {
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{what}: {err}");
    assert!(
        err.contains(&out.display().to_string()) && err.contains("No space left on device"),
        "{what} does not name the file it could not write: {err}"
    );
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(!stdout.contains("PASSED"), "{what}: {stdout}");
    if let Ok(t) = std::fs::read_to_string(out.join("summary.json")) {
        assert!(!t.contains("\"passed\": true"), "{what}: {t}");
    }
}

#[test]
fn a_sil_run_on_a_full_disk_fails_naming_the_file() {
    // Nothing free, and room for the start but not for the trace.
    for (name, free) in [("silfull", 0), ("silhalf", 512 << 10)] {
        let Some(fs) = Tmpfs::full(name, free) else {
            return;
        };
        let out = fs.0.join("o");
        let mut c = sil();
        c.args(["run", "--out"]).arg(&out);
        let o = output_within(c, WATCHDOG, "sil run");
        assert_failed_naming(&o, &out, &format!("sil run with {free} bytes free"));
    }
}

#[test]
fn a_campaign_run_on_a_full_disk_fails_naming_the_file() {
    let Some(fs) = Tmpfs::full("campfull", 0) else {
        return;
    };
    let dir = tmp("campfull-spec");
    let spec = dir.join("spec.toml");
    std::fs::write(
        &spec,
        format!(
            "scenario = \"{}\"\nsamples = 4\nseed = 1\n[arms]\npd = {{ pd_only = true }}\n",
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../scenarios/deployment.toml")
                .display()
        ),
    )
    .unwrap();
    let out = fs.0.join("c");
    let mut c = plant_sim();
    c.args(["campaign", "run", "--quiet", "--spec"])
        .arg(&spec)
        .arg("--out")
        .arg(&out);
    let o = output_within(c, WATCHDOG, "plant-sim campaign run");
    assert_failed_naming(&o, &out, "campaign run");
}

/// The trainer on a full disk fails (exit 2) naming the file it could not write (its config, a
/// checkpoint, the curves or an export) and leaves no torn checkpoint: a checkpoint is
/// written to a temporary file, synced and renamed (trainer's smoke test resumes one whose
/// checkpoint.json a crash left behind).
#[test]
fn a_training_run_on_a_full_disk_fails_naming_the_file_and_tears_no_checkpoint() {
    for (name, free) in [("trainfull", 0), ("trainhalf", 48 << 10)] {
        let Some(fs) = Tmpfs::full(name, free) else {
            return;
        };
        let out = fs.0.join("t");
        let mut c = trainer();
        c.args([
            "tether", "--steps", "600", "--hidden", "8,8", "--warmup", "300",
        ])
        .arg("--out")
        .arg(&out);
        let o = output_within(c, WATCHDOG, "trainer tether");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{free} bytes free: {err}");
        assert!(
            err.contains(&out.display().to_string()) && err.contains("No space left on device"),
            "{free} bytes free: the error names no file: {err}"
        );
        assert!(
            !err.contains("bad training config"),
            "{free} bytes free: a full disk is not a config error: {err}"
        );
        if let Ok(t) = std::fs::read_to_string(out.join("checkpoint.json")) {
            assert!(
                serde_json::from_str::<serde_json::Value>(&t).is_ok(),
                "a torn checkpoint.json: {t}"
            );
        }
    }
}
