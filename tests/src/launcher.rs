//! `sil run`: starts `plant-sim serve` and `controller run` with a fresh prefix, supervises them
//! (restarting a controller that died), then turns what the plant recorded into `summary.json`,
//! `timing.json`, `report.md` and plots.
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use controller::Mode;
use msgs::ipc::clock::{monotonic_ns, sleep_until_ns};
use msgs::policy::Role;
use plant_sim::serve::TimeMode;
use plant_sim::timing::Applied;
pub use plant_sim::timing::TimingRow;
use plant_sim::Scenario;
use serde_json::{json, Value};

use crate::os;
use crate::stats::Latency;

/// Where the pair is pinned.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Pin {
    /// Lockstep with event wake-ups, and `--rt`: both on one CPU (a same-CPU hand-off is ~10x
    /// cheaper than a cross-CPU wake-up on these VMs); otherwise wherever the OS puts them.
    Auto,
    None,
    Cpu(usize),
}

impl std::str::FromStr for Pin {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Pin::Auto),
            "none" => Ok(Pin::None),
            n => n.parse().map(Pin::Cpu).map_err(|_| {
                format!("--pin {n:?} is not known: use `auto`, `none` or a CPU number")
            }),
        }
    }
}

/// Everything `sil run` was asked.
#[derive(Debug, Clone)]
pub struct RunArgs {
    pub scenario: Option<PathBuf>,
    pub mode: TimeMode,
    pub duration: Option<f64>,
    pub out: Option<PathBuf>,
    pub rt: bool,
    pub busy_poll: bool,
    pub pin: Pin,
    /// Folder holding the `plant-sim` and `controller` binaries (default: beside `sil`).
    pub bin_dir: Option<PathBuf>,
    /// Print nothing but errors.
    pub quiet: bool,
    /// Tether policy file the controller starts with (PD + policy, Eq. 12).
    pub tether_policy: Option<PathBuf>,
    /// Satellite policy file the controller starts with.
    pub satellite_policy: Option<PathBuf>,
    /// PD baseline only: no policies and no swap service.
    pub pd_only: bool,
    /// Folder of the default policies (`tether.policy`, `satellite.policy`) instead of the
    /// shipped `policies/`.
    pub policy_dir: Option<PathBuf>,
    /// Policy swaps `(plant time [s], file)`: each is pushed over `<prefix>/policy` as soon as
    /// the plant's time reaches it, and lands in `summary.json` as `policy_swaps`.
    pub swaps: Vec<(f64, PathBuf)>,
}

/// A run's result: the exit code `sil` should return, and where the files are.
#[derive(Debug)]
pub struct RunResult {
    pub out: PathBuf,
    pub passed: bool,
    pub summary: Value,
}

/// The scenario `sil run` uses with no `--scenario`: the shipped `scenarios/deployment.toml`
/// found from the source tree this binary was built from or from the binary's place in
/// `target/<profile>/`, else the identical built-in default.
pub fn default_scenario() -> Option<PathBuf> {
    let mut candidates =
        vec![Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/deployment.toml")];
    if let Ok(exe) = std::env::current_exe() {
        if let Some(dir) = exe.parent() {
            candidates.push(dir.join("../../scenarios/deployment.toml"));
        }
    }
    candidates.into_iter().find(|p| p.is_file())
}

/// A policy the controller starts with.
#[derive(Debug, Clone, PartialEq)]
pub struct StartPolicy {
    pub role: Role,
    pub file: PathBuf,
    /// The policy's hash (CRC-32), as `controller policy inspect` prints it.
    pub hash: u32,
    /// `"default"` (the shipped `policies/` file) or the flag that named it.
    pub source: &'static str,
}

/// The policies a run starts with, and why a slot is empty.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PolicyPlan {
    pub pd_only: bool,
    pub tether: Option<StartPolicy>,
    pub satellite: Option<StartPolicy>,
    /// One line per empty slot (a missing default, `--pd-only`, an open-loop scenario).
    pub notes: Vec<String>,
}

impl PolicyPlan {
    /// The trace's `policy` column at step 0 ([`msgs::policy::pair_hash`]).
    pub fn pair_hash(&self) -> u32 {
        msgs::policy::pair_hash(
            self.tether.as_ref().map(|p| p.hash),
            self.satellite.as_ref().map(|p| p.hash),
        )
    }

    /// `summary.json`'s `policies`.
    pub fn to_json(&self) -> Value {
        let slot = |p: &Option<StartPolicy>| {
            p.as_ref().map_or(Value::Null, |p| {
                json!({"file": shown(&p.file), "hash": format!("{:08x}", p.hash),
                       "source": p.source})
            })
        };
        json!({
            "pd_only": self.pd_only,
            "tether": slot(&self.tether),
            "satellite": slot(&self.satellite),
            "trace_policy_at_start": format!("{:08x}", self.pair_hash()),
            "notes": self.notes,
        })
    }

    /// One line for the short report: what flew.
    pub fn line(&self) -> String {
        if self.pd_only {
            return "policies: none (--pd-only: the PD baseline)".into();
        }
        let slot = |p: &Option<StartPolicy>, pd: &str| {
            p.as_ref().map_or_else(
                || format!("none ({pd} on PD alone)"),
                |p| format!("{} {:08x} ({})", shown(&p.file), p.hash, p.source),
            )
        };
        format!(
            "policies: tether {}, satellite {}",
            slot(&self.tether, "reels"),
            slot(&self.satellite, "thrusters")
        )
    }
}

/// `p` relative to the current folder when it is inside it (as a user would type it).
pub fn shown(p: &Path) -> String {
    let canon = p.canonicalize().ok().or_else(|| {
        let parent = p.parent()?.canonicalize().ok()?;
        Some(parent.join(p.file_name()?))
    });
    let canon = canon.unwrap_or_else(|| p.to_path_buf());
    std::env::current_dir()
        .ok()
        .and_then(|d| d.canonicalize().ok())
        .and_then(|d| canon.strip_prefix(d).ok().map(Path::to_path_buf))
        .unwrap_or(canon)
        .display()
        .to_string()
}

/// Where `sil run` looks for the shipped policy `policies/NAME`, in order: the workspace this
/// binary was built from, the workspace around the binary (`target/<profile>/../../`), the
/// current folder. With `--policy-dir DIR`: `DIR/NAME` only.
pub fn default_policy_candidates(dir: Option<&Path>, name: &str) -> Vec<PathBuf> {
    if let Some(d) = dir {
        return vec![d.join(name)];
    }
    let mut v = vec![Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join("policies")
        .join(name)];
    if let Ok(exe) = std::env::current_exe() {
        if let Some(dir) = exe.parent() {
            v.push(dir.join("../../policies").join(name));
        }
    }
    v.push(Path::new("policies").join(name));
    v
}

/// The shipped policy `policies/NAME`, if there is one.
pub fn default_policy(dir: Option<&Path>, name: &str) -> Option<PathBuf> {
    default_policy_candidates(dir, name)
        .into_iter()
        .find(|p| p.is_file())
}

/// The policies a run starts with: `--pd-only` none; otherwise each slot from its flag, else
/// the shipped `policies/tether.policy` / `policies/satellite.policy` when it exists (a missing
/// one leaves that level on PD, with a note). Every file is read and verified for its role
/// before anything starts; a bad one is an error naming the file and what to do.
pub fn plan_policies(args: &RunArgs, scenario: &Scenario) -> Result<PolicyPlan, String> {
    let mut plan = PolicyPlan {
        pd_only: args.pd_only,
        ..PolicyPlan::default()
    };
    if args.pd_only {
        plan.notes
            .push("--pd-only: the PD baseline alone, no policies and no swap service".into());
        return Ok(plan);
    }
    let open_loop = scenario.controller_config().mode == Mode::None;
    for (role, flag, given, name, level) in [
        (
            Role::Tether,
            "--tether-policy",
            &args.tether_policy,
            "tether.policy",
            "the reels",
        ),
        (
            Role::Satellite,
            "--satellite-policy",
            &args.satellite_policy,
            "satellite.policy",
            "the thrusters",
        ),
    ] {
        let (file, source) = match given {
            Some(f) => (f.clone(), flag),
            None if open_loop => {
                plan.notes.push(format!(
                    "no default {role} policy: the scenario flies no controller                      (controller = \"none\")"
                ));
                continue;
            }
            None => match default_policy(args.policy_dir.as_deref(), name) {
                Some(p) => (p.canonicalize().unwrap_or(p), "default"),
                None => {
                    let looked = default_policy_candidates(args.policy_dir.as_deref(), name)
                        .first()
                        .map(|p| shown(p))
                        .unwrap_or_default();
                    plan.notes.push(format!(
                        "no {role} policy at {looked}: {level} fly PD alone (pass {flag} FILE \
                         to fly one)"
                    ));
                    continue;
                }
            },
        };
        let what = if source == "default" {
            format!("the default {role} policy {}", shown(&file))
        } else {
            format!("{flag} {}", file.display())
        };
        let bytes = controller::policy_cli::read_policy_file(&file)
            .map_err(|e| format!("{what} cannot be read: {e}"))?;
        let (_, hash) = controller::policy_cli::verify(&bytes, Some(role)).map_err(|e| {
            format!(
                "{what} is not a valid {role} policy: {e}. Check it with `controller policy \
                 verify FILE --role {role}`; fly another with {flag} FILE, or the baseline with \
                 --pd-only"
            )
        })?;
        let p = StartPolicy {
            role,
            file,
            hash,
            source,
        };
        match role {
            Role::Tether => plan.tether = Some(p),
            Role::Satellite => plan.satellite = Some(p),
        }
    }
    Ok(plan)
}

fn binary(dir: &Path, name: &str) -> Result<PathBuf, String> {
    let p = dir.join(name);
    if p.is_file() {
        Ok(p)
    } else {
        let profile = dir
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let flag = if profile == "release" {
            " --release"
        } else {
            ""
        };
        Err(format!(
            "the `{name}` binary is missing: sil looks for it beside itself, at {}. Build both \
             with `cargo build{flag} -p plant-sim -p controller --bins` (the same profile as sil)",
            p.display()
        ))
    }
}

fn bin_dir(args: &RunArgs) -> Result<PathBuf, String> {
    match &args.bin_dir {
        Some(d) => Ok(d.clone()),
        None => std::env::current_exe()
            .map_err(|e| format!("cannot find sil's own path: {e}"))?
            .parent()
            .map(Path::to_path_buf)
            .ok_or_else(|| "sil's own path has no folder".to_string()),
    }
}

fn fresh_prefix() -> String {
    format!(
        "ttfs-{}-{:x}",
        std::process::id(),
        monotonic_ns() % (1 << 40)
    )
}

fn default_out(mode: TimeMode) -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let m = match mode {
        TimeMode::Lockstep => "lockstep",
        TimeMode::Realtime => "realtime",
    };
    PathBuf::from("out").join(format!("sil-{m}-{secs}-{}", std::process::id()))
}

fn log_file(out: &Path, name: &str) -> Result<File, String> {
    let p = out.join(name);
    OpenOptions::new()
        .create(true)
        .append(true)
        .open(&p)
        .map_err(|e| format!("cannot open {}: {e}", p.display()))
}

fn describe(status: &ExitStatus) -> String {
    use std::os::unix::process::ExitStatusExt;
    match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!("killed by signal {s}"),
        _ => "ended".to_string(),
    }
}

/// The folder where the controller keeps each accepted policy (`--policy-store`), so a
/// restarted controller resumes with what was flying.
pub const POLICY_STORE: &str = "policy-store";

/// The file the controller appends its swap outcomes to (`--swap-record`).
pub const SWAP_RECORD: &str = "policy-swaps.jsonl";

/// The controller's command line for `scenario`.
fn controller_args(
    scenario: &Scenario,
    prefix: &str,
    args: &RunArgs,
    plan: &PolicyPlan,
    out: &Path,
) -> Vec<String> {
    let c = scenario.controller_config();
    let mut v = vec![
        "run".to_string(),
        "--prefix".into(),
        prefix.into(),
        "--mode".into(),
        match c.mode {
            Mode::Pd => "pd".into(),
            Mode::None => "none".into(),
        },
        // f64's Display prints the shortest text that parses back to the same value.
        format!(
            "--gains={},{},{},{}",
            c.gains.kp1, c.gains.kd1, c.gains.kp2, c.gains.kd2
        ),
        format!(
            "--reference={},{},{}",
            c.reference.l0, c.reference.a, c.reference.omega0
        ),
    ];
    if args.busy_poll {
        v.push("--busy-poll".into());
    }
    if args.rt {
        v.push("--rt".into());
    }
    if plan.pd_only {
        v.push("--no-swap".into());
    } else {
        v.push("--swap-record".into());
        v.push(out.join(SWAP_RECORD).display().to_string());
        v.push("--policy-store".into());
        v.push(out.join(POLICY_STORE).display().to_string());
        for (flag, p) in [
            ("--tether-policy", &plan.tether),
            ("--satellite-policy", &plan.satellite),
        ] {
            if let Some(p) = p {
                v.push(flag.into());
                v.push(p.file.display().to_string());
            }
        }
    }
    v
}

/// Pushes each swap of `swaps` (sorted by time) when the plant's time reaches it; returns the
/// `policy_swaps` entries of summary.json.
fn start_swapper(
    prefix: String,
    mut swaps: Vec<(f64, PathBuf)>,
    stop: Arc<AtomicBool>,
) -> std::thread::JoinHandle<Vec<Value>> {
    use controller::swap::push_policy;
    use msgs::ipc::PlantClock;
    swaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    msgs::ipc::quiet_logs();
    std::thread::spawn(move || {
        let mut out = Vec::new();
        let mut clock: Option<PlantClock> = None;
        for (t, file) in swaps {
            let bytes = controller::policy_cli::read_policy_file(&file);
            let hash = match &bytes {
                Ok(b) if b.len() >= msgs::policy::MIN_FILE_LEN => {
                    json!(format!(
                        "{:08x}",
                        msgs::policy::crc32(&b[..b.len() - msgs::policy::CRC_LEN])
                    ))
                }
                _ => Value::Null,
            };
            let entry = |at_step: Value, outcome: &str, reason: String| {
                json!({"at_s": t, "at_step": at_step, "file": file.display().to_string(),
                       "hash": hash, "outcome": outcome, "reason": reason,
                       "source": "sil --swap"})
            };
            let bytes = match bytes {
                Ok(b) => b,
                Err(e) => {
                    out.push(entry(Value::Null, "rejected", e.to_string()));
                    continue;
                }
            };
            let mut reached = false;
            while !stop.load(Ordering::Relaxed) {
                if clock.is_none() {
                    clock = PlantClock::open(&prefix).ok();
                }
                if let Some((_, now)) = clock.as_mut().and_then(PlantClock::poll) {
                    if now >= t {
                        reached = true;
                        break;
                    }
                }
                std::thread::sleep(Duration::from_micros(500));
            }
            if !reached {
                out.push(entry(
                    Value::Null,
                    "rejected",
                    format!("not sent: the run ended before the plant reached t = {t} s"),
                ));
                continue;
            }
            match push_policy(&prefix, &bytes, Duration::from_secs(10)) {
                Ok(ack) if ack.is_accepted() => {
                    out.push(entry(json!(ack.at_step), "accepted", String::new()))
                }
                Ok(ack) => out.push(entry(
                    json!(ack.at_step),
                    "rejected",
                    ack.reason().to_string(),
                )),
                Err(_) if stop.load(Ordering::Relaxed) => out.push(entry(
                    Value::Null,
                    "rejected",
                    "not acknowledged: the run ended while the policy was being sent".into(),
                )),
                Err(e) => out.push(entry(Value::Null, "rejected", e.to_string())),
            }
        }
        out
    })
}

/// The floor thread's result: lateness samples [us], its scheduling, a refusal if any.
type FloorResult = (Vec<f64>, (String, i32), Option<String>);

struct Floor {
    stop: Arc<AtomicBool>,
    handle: std::thread::JoinHandle<FloorResult>,
}

/// The machine floor, measured as cyclictest does: a thread at the pair's priority sleeping to
/// absolute 1 ms deadlines on CLOCK_MONOTONIC; its lateness is the floor.
fn start_floor(rt: bool, cpu: Option<usize>, expected: usize) -> Floor {
    let stop = Arc::new(AtomicBool::new(false));
    let s = stop.clone();
    let handle = std::thread::spawn(move || {
        let mut refused = None;
        if rt {
            if let Err(e) = os::set_fifo(0, os::RT_PRIORITY) {
                refused = Some(format!("SCHED_FIFO for the floor thread: {e}"));
            }
        }
        if let Some(c) = cpu {
            let _ = os::pin(None, &[c]);
        }
        let sched = os::scheduling_of(0);
        let mut late = Vec::with_capacity(expected);
        const PERIOD: u64 = 1_000_000;
        let mut next = monotonic_ns() + PERIOD;
        while !s.load(Ordering::Relaxed) {
            sleep_until_ns(next);
            let now = monotonic_ns();
            late.push(now.saturating_sub(next) as f64 * 1e-3);
            next += PERIOD;
            if next < now {
                next = now + PERIOD; // overran a whole period: start again from now
            }
        }
        (late, sched, refused)
    });
    Floor { stop, handle }
}

/// Runs one SIL pair to its end and writes every output file. `Err` only when the run could
/// not start (missing binary, bad scenario, unwritable folder).
pub fn run(args: &RunArgs) -> Result<RunResult, String> {
    let bins = bin_dir(args)?;
    let plant_bin = binary(&bins, "plant-sim")?;
    let controller_bin = binary(&bins, "controller")?;
    let scenario_path = args.scenario.clone().or_else(default_scenario);
    let mut scenario = match &scenario_path {
        Some(p) => Scenario::load(p).map_err(|e| e.to_string())?,
        None => Scenario {
            name: "deployment (built-in)".into(),
            ..Scenario::default()
        },
    };
    if let Some(d) = args.duration {
        scenario = scenario.with_duration(d).map_err(|e| e.to_string())?;
    }
    let plan = plan_policies(args, &scenario)?;
    let out = args.out.clone().unwrap_or_else(|| default_out(args.mode));
    std::fs::create_dir_all(&out)
        .map_err(|e| format!("cannot create the folder {}: {e}", out.display()))?;
    let prefix = fresh_prefix();
    // Written first: another process (`controller push-policy`, `trainer --push`) finds the
    // running pair's services by it.
    std::fs::write(out.join("prefix"), format!("{prefix}\n"))
        .map_err(|e| format!("cannot write {}: {e}", out.join("prefix").display()))?;
    let _ = std::fs::remove_file(out.join(SWAP_RECORD));
    // A store left by an earlier run in the same folder is not this run's: the first
    // controller starts with the planned policies, restarts with what it accepted since.
    let _ = std::fs::remove_dir_all(out.join(POLICY_STORE));
    if !args.quiet {
        for n in &plan.notes {
            eprintln!("sil: {n}");
        }
        if args.mode == TimeMode::Realtime && !plan.pd_only {
            eprintln!(
                "sil: prefix {prefix} (also in {}); push a policy into this run with \
                 `controller push-policy --prefix {prefix} FILE` or `trainer ... --push {prefix}`",
                out.join("prefix").display()
            );
        }
    }
    let ncpu = os::cpus_online();
    let pin_cpu = match args.pin {
        Pin::Cpu(c) if c >= ncpu => {
            return Err(format!(
                "--pin {c} is not allowed: this machine has CPUs 0 to {}",
                ncpu - 1
            ))
        }
        Pin::Cpu(c) => Some(c),
        Pin::None => None,
        Pin::Auto => {
            let one_cpu = (args.mode == TimeMode::Lockstep && !args.busy_poll) || args.rt;
            (one_cpu && !args.busy_poll).then_some(ncpu - 1)
        }
    };
    let mut refused = Vec::new();
    let prepare = |pid: u32, refused: &mut Vec<String>, who: &str| {
        if let Some(c) = pin_cpu {
            if let Err(e) = os::pin(Some(pid), &[c]) {
                refused.push(format!("pinning the {who} to CPU {c}: {e}"));
            }
        }
        if args.rt {
            if let Err(e) = os::set_fifo(pid as i32, os::RT_PRIORITY) {
                refused.push(format!("SCHED_FIFO {} for the {who}: {e}", os::RT_PRIORITY));
            }
        }
    };

    // The plant first: it creates the services and waits for a controller.
    let mut plant_cmd = Command::new(&plant_bin);
    plant_cmd
        .arg("serve")
        .arg("--prefix")
        .arg(&prefix)
        .arg("--mode")
        .arg(match args.mode {
            TimeMode::Lockstep => "lockstep",
            TimeMode::Realtime => "realtime",
        })
        .arg("--out")
        .arg(&out);
    if let Some(p) = &scenario_path {
        plant_cmd.arg("--scenario").arg(p);
    }
    if let Some(d) = args.duration {
        plant_cmd.arg(format!("--duration={d}"));
    }
    if args.busy_poll {
        plant_cmd.arg("--busy-poll");
    }
    if args.rt {
        plant_cmd.arg("--rt");
    }
    let log = |name: &str| -> Result<(Stdio, Stdio), String> {
        let f = log_file(&out, name)?;
        let g = f.try_clone().map_err(|e| e.to_string())?;
        Ok((Stdio::from(f), Stdio::from(g)))
    };
    let (o, e) = log("plant.log")?;
    os::catch_stop_signals();
    let started = Instant::now();
    let mut plant = plant_cmd
        .stdout(o)
        .stderr(e)
        .stdin(Stdio::null())
        .spawn()
        .map_err(|e| format!("cannot start {}: {e}", plant_bin.display()))?;
    prepare(plant.id(), &mut refused, "plant");
    let ctrl_args = controller_args(&scenario, &prefix, args, &plan, &out);
    let spawn_controller = |refused: &mut Vec<String>| -> Result<Child, String> {
        let (o, e) = log("controller.log")?;
        let child = Command::new(&controller_bin)
            .args(&ctrl_args)
            .stdout(o)
            .stderr(e)
            .stdin(Stdio::null())
            .spawn()
            .map_err(|e| format!("cannot start {}: {e}", controller_bin.display()))?;
        prepare(child.id(), refused, "controller");
        std::fs::write(out.join("controller.pid"), format!("{}\n", child.id()))
            .map_err(|e| format!("cannot write controller.pid: {e}"))?;
        Ok(child)
    };
    let mut ctrl = spawn_controller(&mut refused)?;
    std::fs::write(out.join("plant.pid"), format!("{}\n", plant.id()))
        .map_err(|e| format!("cannot write plant.pid: {e}"))?;
    let plant_sched = os::scheduling_of(plant.id() as i32);
    let controller_sched = os::scheduling_of(ctrl.id() as i32);
    let plant_cpus = os::affinity_of(Some(plant.id()));
    let controller_cpus = os::affinity_of(Some(ctrl.id()));
    let swap_stop = Arc::new(AtomicBool::new(false));
    let swapper = (!args.swaps.is_empty())
        .then(|| start_swapper(prefix.clone(), args.swaps.clone(), swap_stop.clone()));
    let floor = (args.mode == TimeMode::Realtime).then(|| {
        let expected = (scenario.duration * 1000.0) as usize + 10_000;
        start_floor(args.rt, pin_cpu, expected)
    });

    // Supervise.
    let max_restarts = scenario.sil.max_restarts;
    let mut restarts: u32 = 0;
    let mut controller_events: Vec<Value> = Vec::new();
    let mut plant_status: Option<ExitStatus> = None;
    let mut ctrl_status: Option<ExitStatus> = None;
    let mut failures: Vec<String> = Vec::new();
    let mut interrupted: Option<i32> = None;
    let mut plant_done_at: Option<Instant> = None;
    let mut ctrl_termed = false;
    loop {
        std::thread::sleep(Duration::from_millis(5));
        if interrupted.is_none() {
            if let Some(sig) = os::stop_signal() {
                interrupted = Some(sig);
                os::signal(plant.id(), libc::SIGTERM);
                if ctrl_status.is_none() {
                    os::signal(ctrl.id(), libc::SIGTERM);
                }
            }
        }
        if plant_status.is_none() {
            if let Some(st) = plant.try_wait().map_err(|e| e.to_string())? {
                plant_status = Some(st);
                plant_done_at = Some(Instant::now());
            }
        }
        if ctrl_status.is_none() {
            if let Some(st) = ctrl.try_wait().map_err(|e| e.to_string())? {
                let at = started.elapsed().as_secs_f64();
                controller_events
                    .push(json!({"at_s": at, "pid": ctrl.id(), "status": describe(&st)}));
                if st.success() || plant_status.is_some() || interrupted.is_some() {
                    ctrl_status = Some(st);
                } else if restarts < max_restarts {
                    // A short back-off, as a supervisor does; the plant flies its safe command.
                    std::thread::sleep(Duration::from_millis(50));
                    restarts += 1;
                    ctrl = spawn_controller(&mut refused)?;
                } else {
                    ctrl_status = Some(st);
                    failures.push(format!(
                        "the controller died ({}) and the restart limit ([sil] max_restarts = \
                         {max_restarts}) is reached",
                        describe(&st)
                    ));
                    os::signal(plant.id(), libc::SIGTERM);
                }
            }
        }
        if let (Some(done), None) = (plant_done_at, ctrl_status) {
            let waited = done.elapsed();
            if waited > Duration::from_secs(3) && !ctrl_termed {
                os::signal(ctrl.id(), libc::SIGTERM);
                ctrl_termed = true;
            } else if waited > Duration::from_secs(6) {
                os::signal(ctrl.id(), libc::SIGKILL);
            }
        }
        if plant_status.is_some() && ctrl_status.is_some() {
            break;
        }
    }
    let wall_s = started.elapsed().as_secs_f64();
    swap_stop.store(true, Ordering::Relaxed);
    let policy_swaps = swapper.map(|h| h.join().unwrap_or_default());
    let floor_result = floor.map(|f| {
        f.stop.store(true, Ordering::Relaxed);
        f.handle.join().unwrap_or_default()
    });
    let plant_status = plant_status.expect("loop ends with both");
    let ctrl_status = ctrl_status.expect("loop ends with both");
    if !plant_status.success() {
        failures.push(format!("the plant failed ({})", describe(&plant_status)));
    }
    if !ctrl_status.success() && !failures.iter().any(|f| f.contains("restart limit")) {
        failures.push(format!(
            "the controller failed ({})",
            describe(&ctrl_status)
        ));
    }
    if let Some(sig) = interrupted {
        failures.push(format!(
            "interrupted by signal {sig}: the files hold what was recorded"
        ));
    }
    let (floor_us, floor_sched, floor_refused) = match floor_result {
        Some((v, s, r)) => (v, Some(s), r),
        None => (Vec::new(), None, None),
    };
    refused.extend(floor_refused);
    let mlock = if args.rt {
        let logs = std::fs::read_to_string(out.join("plant.log")).unwrap_or_default()
            + &std::fs::read_to_string(out.join("controller.log")).unwrap_or_default();
        if logs.contains("mlockall refused") {
            refused.push("mlockall (see plant.log / controller.log)".into());
            "refused".to_string()
        } else {
            "locked".to_string()
        }
    } else {
        "not requested".to_string()
    };
    let conditions = os::Conditions {
        kernel: os::kernel(),
        cpus_online: ncpu,
        load_average: os::load_average(),
        rt_requested: args.rt,
        plant_scheduling: plant_sched,
        controller_scheduling: controller_sched,
        floor_scheduling: floor_sched,
        plant_cpus,
        controller_cpus,
        mlockall: mlock,
        wait: if args.busy_poll { "busy-poll" } else { "event" }.into(),
        refused,
    };
    let policy_swaps = merge_swaps(
        policy_swaps.unwrap_or_default(),
        &read_swap_record(&out.join(SWAP_RECORD)),
        scenario.dt,
        &prefix,
    );
    let ctx = Collected {
        args,
        policies: &plan,
        policy_swaps: &policy_swaps,
        scenario: &scenario,
        scenario_path: scenario_path.as_deref(),
        out: &out,
        prefix: &prefix,
        wall_s,
        restarts,
        controller_events,
        failures,
        floor_us,
        conditions,
    };
    crate::outputs::write_all(ctx)
}

/// The controller's swap record (one JSON object a line; a torn last line of a killed
/// controller is skipped).
pub fn read_swap_record(path: &Path) -> Vec<Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .collect()
}

/// `summary.json`'s `policy_swaps`: the swaps `sil --swap` sent, and every other swap the
/// controller recorded (pushed by `controller push-policy`, `trainer --push`, ...), ordered by
/// step. A controller record is matched to the `--swap` it acknowledged by (step, hash,
/// outcome).
pub fn merge_swaps(mut sent: Vec<Value>, record: &[Value], dt: f64, prefix: &str) -> Vec<Value> {
    let mut matched = vec![false; sent.len()];
    let mut external = Vec::new();
    for r in record {
        let hit = sent.iter().enumerate().position(|(i, s)| {
            !matched[i]
                && s["at_step"] == r["at_step"]
                && s["hash"] == r["hash"]
                && s["outcome"] == r["outcome"]
        });
        match hit {
            Some(i) => matched[i] = true,
            None => external.push(json!({
                "at_s": r["at_step"].as_f64().map(|k| k * dt),
                "at_step": r["at_step"],
                "file": Value::Null,
                "hash": r["hash"],
                "role": r["role"],
                "outcome": r["outcome"],
                "reason": r["reason"],
                "source": format!("pushed to {prefix}/policy"),
            })),
        }
    }
    sent.extend(external);
    // Stable: equal steps keep their order; unsent swaps (no step) go last.
    sent.sort_by_key(|s| s["at_step"].as_u64().unwrap_or(u64::MAX));
    sent
}

/// What the launcher hands to the output writers.
pub struct Collected<'a> {
    pub args: &'a RunArgs,
    pub policies: &'a PolicyPlan,
    pub policy_swaps: &'a [Value],
    pub scenario: &'a Scenario,
    pub scenario_path: Option<&'a Path>,
    pub out: &'a Path,
    pub prefix: &'a str,
    pub wall_s: f64,
    pub restarts: u32,
    pub controller_events: Vec<Value>,
    pub failures: Vec<String>,
    pub floor_us: Vec<f64>,
    pub conditions: os::Conditions,
}

/// Latency figures of one run, from timing.csv and the floor thread.
pub fn latencies(
    rows: &[TimingRow],
    floor_us: &[f64],
    realtime: bool,
) -> Vec<(&'static str, Latency)> {
    let answered: Vec<&TimingRow> = rows
        .iter()
        .filter(|r| r.applied == Applied::Answer)
        .collect();
    let us = |a: u64, b: u64| (a as f64 - b as f64) * 1e-3;
    let mut v = vec![
        (
            "round_trip_us",
            Latency::of(
                &answered
                    .iter()
                    .map(|r| us(r.plant_received_ns, r.state_published_ns))
                    .collect::<Vec<_>>(),
            ),
        ),
        (
            "compute_us",
            Latency::of(
                &answered
                    .iter()
                    .map(|r| r.compute_ns as f64 * 1e-3)
                    .collect::<Vec<_>>(),
            ),
        ),
        (
            "controller_wake_us",
            Latency::of(
                &answered
                    .iter()
                    .map(|r| us(r.ctrl_received_ns, r.state_published_ns))
                    .collect::<Vec<_>>(),
            ),
        ),
        ("machine_floor_us", Latency::of(floor_us)),
    ];
    if realtime {
        v.push((
            "plant_lateness_us",
            Latency::of(
                &rows
                    .iter()
                    .filter(|r| r.deadline_ns > 0)
                    .map(|r| us(r.state_published_ns, r.deadline_ns))
                    .collect::<Vec<_>>(),
            ),
        ));
    }
    v
}
