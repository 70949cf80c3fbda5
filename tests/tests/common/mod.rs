//! Helpers of the cross-process tests: the binaries, fresh folders, a watchdog.
#![allow(dead_code)]
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output};
use std::sync::Once;
use std::time::{Duration, Instant, SystemTime};

/// The `sil` binary of this build (see [`ensure`]), with `plant-sim` and `controller` beside it.
pub fn sil() -> Command {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        ensure(&[(
            "sil",
            "sil",
            &[
                "msgs",
                "controller",
                "plant",
                "plant-sim",
                "campaign",
                "pil",
                "sil",
            ],
        )])
    });
    ensure_binaries();
    Command::new(bin_dir().join("sil"))
}

/// Folder of this build's binaries (where sil looks for plant-sim and controller): the
/// profile folder above this test binary (`target/<profile>/deps/<test>`).
pub fn bin_dir() -> PathBuf {
    let exe = std::env::current_exe().expect("the test binary knows its path");
    exe.parent()
        .and_then(Path::parent)
        .expect("the test binary lies in target/<profile>/deps/")
        .to_path_buf()
}

/// The newest modification time of the files under `dir` (recursively).
fn newest_under(dir: &Path) -> Option<SystemTime> {
    let mut newest = None;
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).into_iter().flatten().flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if let Ok(t) = e.metadata().and_then(|m| m.modified()) {
                newest = newest.max(Some(t));
            }
        }
    }
    newest
}

/// The newest source input of the workspace crates `crates` (their `src/`, `build.rs`,
/// `Cargo.toml`, and the workspace's `Cargo.toml` and `Cargo.lock`).
fn newest_source(crates: &[&str]) -> Option<SystemTime> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let mut newest = None;
    let mtime = |p: PathBuf| std::fs::metadata(p).and_then(|m| m.modified()).ok();
    for f in ["Cargo.toml", "Cargo.lock"] {
        newest = newest.max(mtime(root.join(f)));
    }
    for c in crates {
        newest = newest.max(newest_under(&root.join(c).join("src")));
        newest = newest.max(mtime(root.join(c).join("Cargo.toml")));
        newest = newest.max(mtime(root.join(c).join("build.rs")));
    }
    newest
}

/// Why `name` in this build's folder cannot be used as it is: missing, or older than one of
/// its sources (so a `cargo build` would change it). `None`: fresh.
fn stale(name: &str, crates: &[&str]) -> Option<String> {
    let bin = bin_dir().join(name);
    let built = match std::fs::metadata(&bin).and_then(|m| m.modified()) {
        Ok(t) => t,
        Err(_) => return Some(format!("{} is missing", bin.display())),
    };
    match newest_source(crates) {
        Some(src) if src > built => Some(format!("{} is older than its sources", bin.display())),
        _ => None,
    }
}

/// Makes sure the other packages' binaries `bins` (name, package, the crates it is built from)
/// are in this build's folder and fresh. `cargo test --workspace` builds them itself (each of
/// those packages has integration tests, so cargo builds and uplifts its binaries before any
/// test runs) and then nothing is rebuilt here. Only when one is missing or older than its
/// sources (e.g. under `cargo test -p ttfs-tests`) does this run `cargo build` for them, with
/// the profile of this test binary, saying why.
fn ensure(bins: &[(&str, &str, &[&str])]) {
    let reasons: Vec<String> = bins
        .iter()
        .filter_map(|(name, _, crates)| stale(name, crates))
        .collect();
    if reasons.is_empty() {
        return;
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    cmd.args(["build", "--quiet", "--bins"]);
    for (_, package, _) in bins {
        cmd.args(["-p", package]);
    }
    let dir = bin_dir();
    if dir.file_name().is_some_and(|n| n == "release") {
        cmd.arg("--release");
    }
    // Into the same target folder as this test binary: .../target/<profile>/.
    if let Some(target) = dir.parent() {
        cmd.env("CARGO_TARGET_DIR", target);
    }
    cmd.current_dir(env!("CARGO_MANIFEST_DIR"));
    eprintln!(
        "ttfs-tests: {}; building them ({:?})",
        reasons.join(", "),
        cmd
    );
    let status = cmd.status().expect("cargo runs");
    assert!(status.success(), "building {reasons:?} failed");
}

/// `plant-sim` and `controller` (see [`ensure`]), checked once per test process.
pub fn ensure_binaries() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        ensure(&[
            (
                "plant-sim",
                "campaign",
                &["msgs", "controller", "plant", "plant-sim", "campaign"],
            ),
            ("controller", "controller", &["msgs", "controller"]),
        ])
    });
}

/// `ttfs-gateway` (see [`ensure`]), checked once per test process.
pub fn ensure_gateway() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| ensure(&[("ttfs-gateway", "ttfs-gateway", &["msgs", "gateway"])]));
}

/// The flags that give a gateway on `endpoint` the link's secret: for a tcp/ endpoint
/// `--link-key FILE`, one file per test process written by `ttfs-gateway link-key` (both hosts
/// of a test are one machine); none for a tls/ one.
pub fn link_key_args(endpoint: &str) -> Vec<String> {
    static FILE: std::sync::OnceLock<PathBuf> = std::sync::OnceLock::new();
    if !endpoint.starts_with("tcp/") {
        return Vec::new();
    }
    let f = FILE.get_or_init(|| {
        ensure_gateway();
        let f = std::env::temp_dir().join(format!("ttfs-link-{}.key", std::process::id()));
        let _ = std::fs::remove_file(&f);
        let o = Command::new(bin_dir().join("ttfs-gateway"))
            .args(["link-key", "--out"])
            .arg(&f)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        f
    });
    vec!["--link-key".into(), f.display().to_string()]
}

/// `pil-bridge` (see [`ensure`]), checked once per test process.
pub fn ensure_pil_bridge() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| ensure(&[("pil-bridge", "pil", &["msgs", "controller", "pil"])]));
}

/// The `trainer` binary of this build (see [`ensure`]).
pub fn trainer() -> Command {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        ensure(&[(
            "trainer",
            "trainer",
            &[
                "msgs",
                "controller",
                "plant",
                "plant-sim",
                "campaign",
                "trainer",
            ],
        )])
    });
    Command::new(bin_dir().join("trainer"))
}

pub fn plant_sim() -> Command {
    ensure_binaries();
    Command::new(bin_dir().join("plant-sim"))
}

pub fn controller() -> Command {
    ensure_binaries();
    Command::new(bin_dir().join("controller"))
}

/// Writes a seeded random policy of `role` (`tether` or `satellite`) to `out` with
/// `controller policy init`.
pub fn init_policy(role: &str, seed: u32, out: &Path) {
    let mut c = controller();
    c.args([
        "policy",
        "init",
        "--role",
        role,
        "--seed",
        &seed.to_string(),
        "--out",
    ])
    .arg(out);
    let o = output_within(c, Duration::from_secs(180), "controller policy init");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

/// A shipped test scenario (tests/scenarios/NAME.toml).
pub fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(format!("{name}.toml"))
}

/// A fresh, empty folder for one test.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("ttfs-sil-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// A fresh iceoryx2 service prefix for one test.
pub fn prefix(name: &str) -> String {
    format!("ttfs-test-{}-{name}", std::process::id())
}

/// Waits for `child` at most `limit`; a hung child is killed and fails the test (a watchdog,
/// not a timing assertion: the limit is far above any normal run).
pub fn wait_or_kill(child: &mut Child, limit: Duration, what: &str) -> ExitStatus {
    let start = Instant::now();
    loop {
        if let Some(st) = child.try_wait().unwrap() {
            return st;
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            panic!("{what} hung for {limit:?}: killed by the test watchdog");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Runs `cmd` under the watchdog and returns its output.
pub fn output_within(mut cmd: Command, limit: Duration, what: &str) -> Output {
    use std::process::Stdio;
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Drain the pipes on threads so a chatty child never blocks.
    let mut so = child.stdout.take().unwrap();
    let mut se = child.stderr.take().unwrap();
    let to = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut so, &mut v).ok();
        v
    });
    let te = std::thread::spawn(move || {
        let mut v = Vec::new();
        std::io::Read::read_to_end(&mut se, &mut v).ok();
        v
    });
    let status = wait_or_kill(&mut child, limit, what);
    Output {
        status,
        stdout: to.join().unwrap(),
        stderr: te.join().unwrap(),
    }
}

/// Reads a JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Waits (under a watchdog) until `path` exists.
pub fn wait_for_file(path: &Path, limit: Duration) {
    let start = Instant::now();
    while !path.exists() {
        assert!(start.elapsed() < limit, "{} never appeared", path.display());
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// (step, policy hash) of every trace row.
pub fn policy_column(trace: &Path) -> Vec<(u64, String)> {
    let t = plant_sim::closed_loop::trace::TraceFile::read(trace).unwrap();
    let steps = t.text("step");
    assert!(!steps.is_empty() || t.rows.is_empty(), "no step column");
    steps
        .into_iter()
        .zip(t.text("policy"))
        .map(|(k, p)| (k.parse().unwrap(), p.to_string()))
        .collect()
}

/// The `applied` column of the last row of a run's timing.csv.
pub fn last_applied(timing: &Path) -> plant_sim::closed_loop::timing::Applied {
    plant_sim::closed_loop::timing::TimingFile::read(timing)
        .unwrap()
        .rows
        .last()
        .expect("timing.csv has rows")
        .applied
}

/// The shipped policy `policies/NAME` of this workspace, if it exists.
pub fn shipped_policy(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../policies")
        .join(name);
    p.is_file().then_some(p)
}

/// The SHA-256 of the file `f`, in 64 lower-case hex digits.
pub fn sha256_hex(f: &Path) -> String {
    use sha2::Digest as _;
    let d = sha2::Sha256::digest(std::fs::read(f).unwrap());
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// The name a controller's policy store gives the `role` policy file `f`:
/// `<role>-<SHA-256 of its bytes>.policy`.
pub fn store_name(role: &str, f: &Path) -> String {
    format!("{role}-{}.policy", sha256_hex(f))
}

/// The hash (CRC-32) of a policy file, as the controller reports it.
pub fn policy_hash(path: &Path) -> u32 {
    let bytes = std::fs::read(path).unwrap();
    msgs::policy::decode(&bytes)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .hash()
}

/// The Python packages the tests run, as `.ci/run` installs them: (module, pip requirement).
pub const PYTHON_PACKAGES: [(&str, &str); 10] = [
    ("iceoryx2", "iceoryx2>=0.10,<0.11"),
    // The release of the zenoh crate in Cargo.lock: its protocol is the gateways'.
    ("zenoh", "eclipse-zenoh==1.10.2"),
    ("mcap", "mcap>=1.2,<2"),
    ("mcap_protobuf", "mcap-protobuf-support>=0.5,<1"),
    ("websockets", "websockets>=13,<18"),
    ("maturin", "maturin>=1.9,<2"),
    ("gymnasium", "gymnasium>=1.0,<2"),
    ("numpy", "numpy>=1.24"),
    ("pytest", "pytest>=7"),
    ("onnxruntime", "onnxruntime>=1.16"),
];

/// Why `python` (a program and its first arguments, e.g. `["python3"]`) cannot run a check
/// that imports `modules` (of [`PYTHON_PACKAGES`]): one line naming what is missing and the
/// command that installs it. `None`: it can.
pub fn python_missing(python: &[&str], modules: &[&str]) -> Option<String> {
    let run = |args: &[&str]| {
        Command::new(python[0])
            .args(&python[1..])
            .args(args)
            .output()
    };
    match run(&["--version"]) {
        Ok(o) if o.status.success() => {}
        Ok(o) => {
            return Some(format!(
                "`{} --version` failed ({}); reinstall it with `apt-get install --reinstall \
                 python3-pip`",
                python.join(" "),
                o.status
            ))
        }
        Err(e) => {
            return Some(format!(
                "{} cannot be run ({e}); install it with `apt-get install python3-pip`",
                python[0]
            ))
        }
    }
    let missing: Vec<&str> = modules
        .iter()
        .copied()
        .filter(|m| !run(&["-c", &format!("import {m}")]).is_ok_and(|o| o.status.success()))
        .collect();
    if missing.is_empty() {
        return None;
    }
    let requirements: Vec<String> = missing
        .iter()
        .map(|m| {
            let (_, r) = PYTHON_PACKAGES
                .iter()
                .find(|(module, _)| module == m)
                .unwrap_or_else(|| panic!("{m} is not in PYTHON_PACKAGES"));
            format!("\"{r}\"")
        })
        .collect();
    Some(format!(
        "the Python package{} {} {} not installed for {}; install {} with `{} -m pip install {}`",
        if missing.len() == 1 { "" } else { "s" },
        missing.join(", "),
        if missing.len() == 1 { "is" } else { "are" },
        python.join(" "),
        if missing.len() == 1 { "it" } else { "them" },
        python[0],
        requirements.join(" ")
    ))
}

/// A loopback port nobody listens on now.
pub fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// A count in the plant gateway's link.json (0 before it is written).
pub fn link_count(out: &Path, key: &str) -> u64 {
    std::fs::read_to_string(out.join("link.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .and_then(|v| v[key].as_u64())
        .unwrap_or(0)
}
