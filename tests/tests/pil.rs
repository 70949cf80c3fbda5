//! Processor in the loop across processes: `sil run --controller pil` puts `pil-bridge` (and
//! through it the firmware under QEMU) where `controller run` stands. A 20 s lockstep run of
//! the default scenario passes and agrees with the SIL run, and so do runs with their own gains,
//! deployment rate and filter settings, and with a stuck thruster the fault detector finds (at
//! the same step); killing QEMU mid-run is a controller fault like any other.
//!
//! Skipped, with one line naming what is missing and how to install it, only when
//! `qemu-system-arm` or the firmware's target is not installed (`cargo xtask test` lists the
//! skip at its end; `TTFS_REQUIRE_ALL=1`, as `.ci/run` sets, makes it a failure). The messages
//! a missing QEMU or a wrong firmware give are checked on every machine.
mod common;

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use common::*;
use plant_sim::closed_loop::trace::TraceFile;

const WATCHDOG: Duration = Duration::from_secs(300);

/// The firmware ELF, or None where this machine lacks QEMU or the firmware's target (a skip,
/// named in one line: [`xtask::skip`]).
fn firmware() -> Option<PathBuf> {
    if let Some(why) = pil::firmware::missing_prerequisite(Path::new(pil::target::QEMU)) {
        xtask::skip(file!(), &why, &[]);
        return None;
    }
    ensure_binaries();
    ensure_pil_bridge();
    Some(pil::firmware::elf().unwrap_or_else(|e| panic!("{e}")))
}

fn sil_run(out: &Path, extra: &[&str]) -> std::process::Output {
    sil_run_saying(out, &[&["--quiet"], extra].concat())
}

/// As [`sil_run`], with sil's lines unless `extra` has `--quiet`.
fn sil_run_saying(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut cmd = sil();
    cmd.args(["run", "--duration", "20", "--out"])
        .arg(out)
        .args(extra);
    output_within(cmd, WATCHDOG, "sil run")
}

/// SHA-256 of `path`, as `sha256sum` prints it.
fn sha256_of(path: &Path) -> String {
    use sha2::Digest as _;
    sha2::Sha256::digest(std::fs::read(path).unwrap())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn passed(out: &Path, o: &std::process::Output) -> serde_json::Value {
    let summary = json(&out.join("summary.json"));
    assert!(
        o.status.success(),
        "sil failed: {}\n{summary:#}",
        String::from_utf8_lossy(&o.stderr)
    );
    summary
}

/// |l_j - l_d| over the three tethers, per row.
fn length_error(t: &TraceFile) -> Vec<f64> {
    let ld = t.numbers("ld");
    let ls: Vec<Vec<f64>> = ["l12", "l23", "l13"].iter().map(|c| t.numbers(c)).collect();
    (0..ld.len())
        .map(|k| ls.iter().fold(0.0f64, |m, l| m.max((l[k] - ld[k]).abs())))
        .collect()
}

fn max_abs_difference(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .fold(0.0, |m: f64, (x, y)| m.max((x - y).abs()))
}

#[test]
fn a_lockstep_pil_run_of_the_default_scenario_passes_and_agrees_with_sil() {
    let Some(elf) = firmware() else { return };
    let dir = tmp("pil-agree");
    let elf_arg = elf.display().to_string();
    let o = sil_run_saying(
        &dir.join("pil"),
        &["--controller", "pil", "--firmware", &elf_arg],
    );
    let pil_summary = passed(&dir.join("pil"), &o);
    let o_sil = sil_run(&dir.join("sil"), &[]);
    let sil_summary = passed(&dir.join("sil"), &o_sil);

    assert_eq!(pil_summary["controller"], "pil");
    assert_eq!(sil_summary["controller"], "sil");
    assert!(sil_summary["pil"].is_null());
    // What flies is named: the firmware ELF's absolute path and SHA-256, in sil's first lines
    // (beside the start policies') and in summary.json.
    let (abs, sha) = (elf.canonicalize().unwrap(), sha256_of(&elf));
    let fw = &pil_summary["firmware"];
    assert_eq!(fw["file"], abs.display().to_string().as_str(), "{fw:#}");
    assert_eq!(fw["sha256"], sha.as_str(), "{fw:#}");
    assert_eq!(fw["source"], "--firmware", "{fw:#}");
    assert!(sil_summary["firmware"].is_null());
    let err = String::from_utf8_lossy(&o.stderr);
    let first: Vec<&str> = err.lines().take(6).collect();
    let named = format!("sil: firmware {} sha256 {sha} (--firmware)", abs.display());
    assert!(first.contains(&named.as_str()), "{first:#?}");
    assert!(
        first.iter().any(|l| l.starts_with("sil: tether policy ")),
        "{first:#?}"
    );
    assert_eq!(pil_summary["steps"], 2001);
    assert_eq!(pil_summary["controller_restarts"], 0);
    let p = &pil_summary["pil"];
    assert_eq!(p["steps_answered"], 2001, "{p:#}");
    assert_eq!(p["timeouts"], 0);
    assert_eq!(p["refused_answers"], 0);
    for side in ["bad_frames_target", "bad_frames_bridge"] {
        for kind in ["cobs", "crc", "length", "payload", "unexpected"] {
            assert_eq!(p[side][kind], 0, "{side}.{kind}");
        }
    }
    let f = |k: &str| p[k].as_f64().unwrap_or_else(|| panic!("pil.{k}: {p:#}"));
    assert!(f("flash_bytes") <= f("flash_limit_bytes"));
    assert!(f("static_ram_bytes") + f("stack_high_water_bytes") <= f("ram_limit_bytes"));
    assert!(f("policy_bytes") > 0.0 && f("policy_bytes") < f("flash_bytes"));
    assert!(p["instructions_per_step"]["max"].as_u64().unwrap() > 0);
    assert_eq!(p["tether_hash"], "fbb4e645");
    assert_eq!(p["satellite_hash"], "c1cb8d00");
    // Built without TTFS_TRUST_KEY: it checks no signature and says so.
    assert_eq!(p["signatures"]["status"], "unsigned", "{p:#}");
    assert_eq!(p["signatures"]["verify_instructions"], 0, "{p:#}");
    let md = std::fs::read_to_string(dir.join("pil/report.md")).unwrap();
    assert!(md.contains("## Processor in the loop"), "{md}");
    assert!(
        md.contains(&format!("Firmware: `{}`, SHA-256 `{sha}`", abs.display())),
        "{md}"
    );

    // Agreement: the f32 forward on the Cortex-M4F's FPU (multiply, then add) against the
    // host's x86 f32 with FMA, the rest f64 on both.
    let a = agreement(&dir);
    eprintln!(
        "PIL vs SIL, 20 s lockstep of the default scenario: position error differs by at most \
         {:.3e} m, tether length error by {:.3e} m; largest difference of any trace column \
         {:.3e} ({})",
        a.pos, a.len, a.worst.0, a.worst.1
    );
    assert!(a.pos <= 1e-4, "position error differs by {} m", a.pos);
    assert!(a.len <= 1e-4, "tether length error differs by {} m", a.len);
}

#[test]
fn a_pil_run_flown_on_the_navigation_filter_reports_its_cycles_and_agrees_with_sil() {
    let Some(elf) = firmware() else { return };
    let dir = tmp("pil-filter");
    let elf = elf.display().to_string();
    let scen = scenario("estimated").display().to_string();
    let run = |out: &Path, extra: &[&str]| {
        let mut cmd = sil();
        cmd.args(["run", "--quiet", "--scenario", &scen, "--out"])
            .arg(out)
            .args(extra);
        output_within(cmd, WATCHDOG, "sil run")
    };
    let o = run(
        &dir.join("pil"),
        &["--controller", "pil", "--firmware", &elf],
    );
    let pil_summary = passed(&dir.join("pil"), &o);
    let o = run(&dir.join("sil"), &[]);
    passed(&dir.join("sil"), &o);
    let p = &pil_summary["pil"];
    assert_eq!(p["steps_answered"], 501, "{p:#}");
    let filter = p["filter_instructions_per_step"]["max"].as_u64().unwrap();
    let step = p["instructions_per_step"]["max"].as_u64().unwrap();
    assert!(
        filter > 0 && filter < step,
        "filter {filter} of {step}: {p:#}"
    );
    assert!(p["filter_period_share_percent"]["max"].as_f64().unwrap() > 0.0);
    let md = std::fs::read_to_string(dir.join("pil/report.md")).unwrap();
    assert!(md.contains("of which the navigation filter"), "{md}");
    // The estimate came back over the link into the trace, and agrees with the host's.
    let a = agreement(&dir);
    eprintln!(
        "PIL vs SIL with the filter, 5 s lockstep: estimates differ by at most {:.3e}",
        a.estimates()
    );
    assert!(
        a.estimates() <= 1e-4,
        "the estimates differ by {}",
        a.estimates()
    );
}

/// `sil run` of the scenario file `name` into `dir/pil` (`--controller pil`, the firmware
/// `elf`) and `dir/sil`, both passed; their summaries.
fn pil_and_sil(dir: &Path, elf: &Path, name: &str) -> (serde_json::Value, serde_json::Value) {
    let scen = scenario(name).display().to_string();
    let elf = elf.display().to_string();
    let run = |out: &Path, extra: &[&str]| {
        let mut cmd = sil();
        cmd.args(["run", "--quiet", "--scenario", &scen, "--out"])
            .arg(out)
            .args(extra);
        let o = output_within(cmd, WATCHDOG, "sil run");
        passed(out, &o)
    };
    let pil = run(
        &dir.join("pil"),
        &["--controller", "pil", "--firmware", &elf],
    );
    let sil = run(&dir.join("sil"), &[]);
    assert_eq!(pil["steps"], sil["steps"]);
    assert_eq!(
        pil["pil"]["steps_answered"], pil["steps"],
        "{:#}",
        pil["pil"]
    );
    assert_eq!(pil["controller_restarts"], 0);
    (pil, sil)
}

/// How the traces of `dir/pil` and `dir/sil` agree: the largest difference of the position
/// error, of the tether length error, of any column (and its name), of the navigation filter's
/// estimate (None: flown without the filter). The flags and the policy column must be equal
/// every step.
struct Agreement {
    pos: f64,
    len: f64,
    worst: (f64, String),
    estimates: Option<f64>,
}

impl Agreement {
    /// The estimates' largest difference; the runs flew on the filter.
    fn estimates(&self) -> f64 {
        self.estimates
            .expect("the traces have the navigation filter's estimate columns")
    }
}

fn agreement(dir: &Path) -> Agreement {
    let a = TraceFile::read(&dir.join("pil/trace.csv")).unwrap();
    let b = TraceFile::read(&dir.join("sil/trace.csv")).unwrap();
    assert_eq!(a.header, b.header);
    assert_eq!(a.rows.len(), b.rows.len());
    assert_eq!(
        a.text("flags"),
        b.text("flags"),
        "the same flags every step"
    );
    assert_eq!(a.text("policy"), b.text("policy"));
    let (ca, cb) = (a.columns(), b.columns());
    let mut worst = (0.0, String::new());
    for (name, va) in &ca {
        if ["step", "flags", "policy"].contains(&name.as_str()) {
            continue;
        }
        let d = max_abs_difference(va, &cb[name]);
        if d > worst.0 {
            worst = (d, name.clone());
        }
    }
    let columns = plant_sim::closed_loop::trace::ESTIMATE_COLUMNS;
    let estimates = ca.contains_key(columns[0]).then(|| {
        columns
            .iter()
            .map(|c| max_abs_difference(&a.numbers(c), &b.numbers(c)))
            .fold(0.0, f64::max)
    });
    Agreement {
        pos: max_abs_difference(&a.numbers("pos_err"), &b.numbers("pos_err")),
        len: max_abs_difference(&length_error(&a), &length_error(&b)),
        worst,
        estimates,
    }
}

/// The firmware flies the run's own controller setup, sent over the link at start: PD gains,
/// a deployment rate and filter settings away from the defaults agree with SIL as the default
/// run does (with the defaults instead, the commands would differ by volts).
#[test]
fn a_pil_run_with_its_own_gains_deployment_rate_and_filter_settings_agrees_with_sil() {
    let Some(elf) = firmware() else { return };
    let dir = tmp("pil-tuned");
    let (pil, _) = pil_and_sil(&dir, &elf, "pil-tuned");
    // What both flew: the scenario's setup, written into each run folder.
    let setup = |run: &str| {
        let text = std::fs::read_to_string(dir.join(run).join("controller-setup.toml")).unwrap();
        text.parse::<toml::Table>().unwrap()
    };
    let s = setup("pil");
    assert_eq!(s, setup("sil"));
    assert_eq!(s["gains"]["kp1"].as_float(), Some(55.0), "{s}");
    assert_eq!(s["reference"]["a"].as_float(), Some(0.8), "{s}");
    assert_eq!(
        s["estimator"]["position_noise"].as_float(),
        Some(0.02),
        "{s}"
    );
    assert!(
        pil["pil"]["filter_instructions_per_step"]["max"]
            .as_u64()
            .unwrap()
            > 0
    );
    let a = agreement(&dir);
    eprintln!(
        "PIL vs SIL, 5 s lockstep of tests/scenarios/pil-tuned.toml: position error differs by \
         at most {:.3e} m, tether length error by {:.3e} m, the estimates by {:.3e}; largest \
         difference of any trace column {:.3e} ({})",
        a.pos,
        a.len,
        a.estimates(),
        a.worst.0,
        a.worst.1
    );
    assert!(a.pos <= 1e-4, "position error differs by {} m", a.pos);
    assert!(a.len <= 1e-4, "tether length error differs by {} m", a.len);
    assert!(
        a.estimates() <= 1e-4,
        "the estimates differ by {}",
        a.estimates()
    );
}

/// The firmware's fault detector, configured over the link as the controller process's is,
/// finds a stuck thruster at the step SIL's does, closes its latch valve, carries the lost axis
/// on the tethers and rides the common disturbance; the runs agree as fault-free runs do.
#[test]
fn a_faulted_pil_run_detects_the_fault_at_the_step_sil_does_and_agrees_with_it() {
    let Some(elf) = firmware() else { return };
    let dir = tmp("pil-stuck");
    let (pil, sil) = pil_and_sil(&dir, &elf, "pil-stuck");
    let (fp, fs) = (&pil["faults"], &sil["faults"]);
    assert_eq!(fp["detector"], true, "{fp:#}");
    assert_eq!(fp["injected"]["kind"], "thruster_stuck", "{fp:#}");
    let at = fp["detected"]["satellite_at"].as_f64();
    assert!(at.is_some_and(|t| (4.0..8.0).contains(&t)), "{fp:#}");
    assert!(fp["detected"]["tether_at"].is_null(), "{fp:#}");
    assert!(
        !fp["isolated"].is_null() && !fp["rides"].is_null(),
        "{fp:#}"
    );
    // The same detection, valve and ride, at the same times (the flags below: every step).
    for k in [
        "detector",
        "reallocation",
        "injected",
        "detected",
        "isolated",
    ] {
        assert_eq!(fp[k], fs[k], "faults.{k}");
    }
    for k in ["at", "axis"] {
        assert_eq!(fp["rides"][k], fs["rides"][k], "faults.rides.{k}");
    }
    let offset = |f: &serde_json::Value| f["rides"]["peak_offset"].as_f64().unwrap();
    assert!((offset(fp) - offset(fs)).abs() <= 1e-4, "{fp:#} {fs:#}");
    let a = agreement(&dir);
    eprintln!(
        "PIL vs SIL, 10 s lockstep of tests/scenarios/pil-stuck.toml: the stuck thruster found \
         at t = {} s by both; position error differs by at most {:.3e} m, tether length error \
         by {:.3e} m, the estimates by {:.3e}; largest difference of any trace column {:.3e} \
         ({})",
        at.unwrap(),
        a.pos,
        a.len,
        a.estimates(),
        a.worst.0,
        a.worst.1
    );
    assert!(a.pos <= 1e-4, "position error differs by {} m", a.pos);
    assert!(a.len <= 1e-4, "tether length error differs by {} m", a.len);
    assert!(
        a.estimates() <= 1e-4,
        "the estimates differ by {}",
        a.estimates()
    );
}

#[test]
fn killing_qemu_mid_run_is_a_controller_fault_and_the_bridge_is_restarted() {
    let Some(elf) = firmware() else { return };
    let dir = tmp("pil-kill");
    let out = dir.join("run");
    let mut cmd = sil();
    cmd.args(["run", "--duration", "20", "--quiet", "--controller", "pil"])
        .arg("--firmware")
        .arg(&elf)
        .arg("--out")
        .arg(&out);
    let mut child = cmd.spawn().unwrap();
    // Once the run is under way (the trace has rows), kill the first QEMU.
    let t0 = Instant::now();
    let pid = loop {
        let rows = std::fs::read_to_string(out.join("trace.csv"))
            .map(|t| t.lines().count())
            .unwrap_or(0);
        if let (true, Ok(p)) = (rows > 200, std::fs::read_to_string(out.join("qemu.pid"))) {
            break p.trim().to_string();
        }
        assert!(t0.elapsed() < WATCHDOG, "the PIL run never got going");
        std::thread::sleep(Duration::from_millis(20));
    };
    let killed = std::process::Command::new("kill")
        .args(["-KILL", &pid])
        .status()
        .unwrap();
    assert!(killed.success());
    let status = wait_or_kill(&mut child, WATCHDOG, "sil run --controller pil");
    let summary = json(&out.join("summary.json"));
    assert!(status.success(), "{summary:#}");
    assert_eq!(summary["controller_restarts"], 1, "{summary:#}");
    assert_eq!(summary["steps"], 2001);
    assert_ne!(
        std::fs::read_to_string(out.join("qemu.pid"))
            .unwrap()
            .trim(),
        pid,
        "the restarted bridge started a new QEMU"
    );
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap();
    assert!(log.contains("serial line closed"), "{log}");
}

/// The firmware built with a trusted key (`TTFS_TRUST_KEY`) checks the embedded policies'
/// signatures at boot and pil.json reports what that cost; a run that trusts a key the
/// firmware was not built with is refused. Builds the firmware a second time (its own target
/// folder, a few minutes), so not in CI:
/// `cargo test --release -p ttfs-tests --test integration -- --ignored pil::a_firmware_built_with_a_trusted_key`.
#[test]
#[ignore]
fn a_firmware_built_with_a_trusted_key_verifies_its_policies_and_reports_the_cost() {
    let Some(plain_elf) = firmware() else { return };
    let dir = tmp("pil-signed");
    let keys = dir.join("keys");
    let ctl = |args: &[&std::ffi::OsStr]| {
        let o = controller().args(args).output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    ctl(&[
        "keys".as_ref(),
        "init".as_ref(),
        "--out".as_ref(),
        keys.as_os_str(),
    ]);
    let key = keys.join("policy-signing.key");
    let public = keys.join("policy-signing.pub");
    let mut signed = Vec::new();
    for name in ["tether", "satellite"] {
        let f = dir.join(format!("{name}.policy"));
        let shipped = shipped_policy(name).expect("the shipped policies");
        ctl(&[
            "policy".as_ref(),
            "sign".as_ref(),
            "--key".as_ref(),
            key.as_os_str(),
            shipped.as_os_str(),
            "--out".as_ref(),
            f.as_os_str(),
        ]);
        signed.push(f);
    }
    let target = dir.join("firmware-target");
    let st = std::process::Command::new(std::env::var("CARGO").unwrap_or_else(|_| "cargo".into()))
        .args(["build", "--release", "--quiet"])
        .current_dir(pil::firmware::dir().expect("the tests run inside the checkout"))
        .env("CARGO_TARGET_DIR", &target)
        .env("TTFS_TRUST_KEY", &public)
        .env("TTFS_TETHER_POLICY", &signed[0])
        .env("TTFS_SATELLITE_POLICY", &signed[1])
        .env_remove("RUSTFLAGS")
        .env_remove("CARGO_ENCODED_RUSTFLAGS")
        .env_remove("CARGO_BUILD_TARGET")
        .status()
        .unwrap();
    assert!(st.success(), "the keyed firmware build failed");
    let elf = target.join("thumbv7em-none-eabihf/release/ttfs-firmware");
    let scenario = dir.join("trusted.toml");
    std::fs::write(
        &scenario,
        format!("[policies]\ntrust = \"{}\"\n", public.display()),
    )
    .unwrap();
    let run = |elf: &Path, out: &Path| {
        let mut cmd = sil();
        cmd.args([
            "run",
            "--duration",
            "2",
            "--quiet",
            "--controller",
            "pil",
            "--firmware",
        ])
        .arg(elf)
        .arg("--scenario")
        .arg(&scenario)
        .arg("--tether-policy")
        .arg(&signed[0])
        .arg("--satellite-policy")
        .arg(&signed[1])
        .arg("--out")
        .arg(out);
        output_within(cmd, WATCHDOG, "sil run --controller pil (trusted)")
    };
    let out = dir.join("signed");
    let o = run(&elf, &out);
    let summary = passed(&out, &o);
    let sig = &summary["pil"]["signatures"];
    assert_eq!(sig["status"], "signed", "{sig:#}");
    assert_eq!(
        sig["trusted_key"].as_str().unwrap(),
        &std::fs::read_to_string(&public)
            .unwrap()
            .split_whitespace()
            .last()
            .unwrap()[..16]
    );
    let n = sig["verify_instructions"].as_u64().unwrap();
    assert!(n > 0, "{sig:#}");
    eprintln!(
        "PIL: checking both embedded policies' Ed25519 signatures at boot took {n} instructions \
         ({} ms at 168 MHz)",
        sig["verify_ms"]
    );
    // The firmware built without the key does not pass for one that checks signatures.
    let out = dir.join("plain");
    let o = run(&plain_elf, &out);
    assert!(!o.status.success());
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap_or_default();
    assert!(log.contains("built without a key"), "{log}");
}

/// `sil run --controller pil` with `env`, for 1 s into `out`, expected to stop before anything
/// starts (exit 2); its stderr.
fn pil_run_refused(out: &Path, extra: &[&str], env: &[(&str, &Path)]) -> String {
    ensure_pil_bridge();
    let mut cmd = sil();
    cmd.args(["run", "--controller", "pil", "--duration", "1", "--out"])
        .arg(out)
        .args(extra)
        .env_remove(pil::firmware::ELF_VAR);
    for (k, v) in env {
        cmd.env(k, v);
    }
    let o = output_within(cmd, WATCHDOG, "sil run --controller pil");
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(!out.join("trace.csv").exists(), "nothing starts: {err}");
    err
}

/// The one line of `err` that holds `needle`.
fn line_naming<'a>(err: &'a str, needle: &str) -> &'a str {
    let lines: Vec<&str> = err.lines().filter(|l| l.contains(needle)).collect();
    assert_eq!(lines.len(), 1, "one line names {needle}: {err}");
    lines[0]
}

/// What a PIL run lacks is named before anything starts, in one line with what to do: QEMU
/// missing from PATH (with the command that installs it), a firmware ELF that is not there, not
/// an ELF, or not an Arm one. Runs on every machine: nothing here needs QEMU.
#[test]
fn a_missing_qemu_or_a_wrong_firmware_is_named_in_one_line_before_anything_starts() {
    let dir = tmp("pil-missing");
    // A PATH without qemu-system-arm (sil finds plant-sim and pil-bridge beside itself).
    let empty = dir.join("empty-path");
    std::fs::create_dir_all(&empty).unwrap();
    let err = pil_run_refused(&dir.join("no-qemu"), &[], &[("PATH", &empty)]);
    let line = line_naming(&err, "qemu-system-arm");
    assert!(
        line.contains("qemu-system-arm is not installed (not found on PATH)")
            && line.ends_with("install it with `apt-get install qemu-system-arm`"),
        "{err}"
    );

    // TTFS_FIRMWARE_ELF naming something else than the firmware, each checked before QEMU is
    // looked for: a missing file, a text file, a host (x86-64) ELF.
    let text = dir.join("firmware.txt");
    std::fs::write(&text, "not a firmware\n").unwrap();
    let host_elf = bin_dir().join("sil");
    for (i, (elf, why)) in [
        (dir.join("missing.elf"), "cannot be opened"),
        (text, "is not an ELF file"),
        (host_elf, "is not a 32-bit little-endian Arm ELF"),
    ]
    .into_iter()
    .enumerate()
    {
        let err = pil_run_refused(
            &dir.join(format!("elf-{i}")),
            &[],
            &[(pil::firmware::ELF_VAR, &elf)],
        );
        let line = line_naming(&err, "TTFS_FIRMWARE_ELF=");
        assert!(
            line.contains(&format!("TTFS_FIRMWARE_ELF={} {why}", elf.display()))
                && line.contains("or unset it"),
            "{err}"
        );
        // The same file as --firmware.
        let arg = elf.display().to_string();
        let err = pil_run_refused(&dir.join(format!("arg-{i}")), &["--firmware", &arg], &[]);
        let line = line_naming(&err, "--firmware ");
        assert!(line.contains(&format!("--firmware {arg} {why}")), "{err}");
    }
}
