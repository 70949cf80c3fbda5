//! `sil run`: starts `plant-sim serve` and `controller run` with a fresh prefix, supervises them
//! (restarting a controller that died), then turns what the plant recorded into `summary.json`,
//! `timing.json`, `report.md` and plots.
use std::fs::{File, OpenOptions};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use controller::shell::clock::{monotonic_ns, sleep_until_ns};
use controller::Mode;
use plant_sim::serve::TimeMode;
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

/// The controller's command line for `scenario`.
fn controller_args(scenario: &Scenario, prefix: &str, args: &RunArgs) -> Vec<String> {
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
    if args.pd_only {
        v.push("--no-swap".into());
    } else {
        for (flag, file) in [
            ("--tether-policy", &args.tether_policy),
            ("--satellite-policy", &args.satellite_policy),
        ] {
            if let Some(f) = file {
                v.push(flag.into());
                v.push(f.display().to_string());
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
    use controller::swap::{push_policy, PlantClock};
    swaps.sort_by(|a, b| a.0.total_cmp(&b.0));
    controller::shell::link::quiet_logs();
    std::thread::spawn(move || {
        let mut out = Vec::new();
        let mut clock: Option<PlantClock> = None;
        for (t, file) in swaps {
            let entry = |at_step: Value, outcome: &str, reason: String| {
                json!({"at_s": t, "at_step": at_step, "file": file.display().to_string(),
                       "outcome": outcome, "reason": reason})
            };
            let bytes = match controller::policy_cli::read_policy_file(&file) {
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
    let out = args.out.clone().unwrap_or_else(|| default_out(args.mode));
    std::fs::create_dir_all(&out)
        .map_err(|e| format!("cannot create the folder {}: {e}", out.display()))?;
    let prefix = fresh_prefix();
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
    let ctrl_args = controller_args(&scenario, &prefix, args);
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
    let ctx = Collected {
        args,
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
    let mut result = crate::outputs::write_all(ctx)?;
    add_policy_outcomes(&mut result, policy_swaps)?;
    Ok(result)
}

/// Adds `policy_swaps` (and the safety monitor's trip, if the controller logged one) to
/// summary.json and report.md.
fn add_policy_outcomes(result: &mut RunResult, swaps: Option<Vec<Value>>) -> Result<(), String> {
    let log = std::fs::read_to_string(result.out.join("controller.log")).unwrap_or_default();
    let trip = log
        .lines()
        .find(|l| l.contains("safety monitor tripped"))
        .map(|l| l.trim_start_matches("controller: ").to_string());
    if let Some(obj) = result.summary.as_object_mut() {
        obj.insert(
            "policy_swaps".into(),
            Value::Array(swaps.clone().unwrap_or_default()),
        );
        obj.insert(
            "monitor_trip".into(),
            trip.clone().map_or(Value::Null, Value::String),
        );
    }
    let p = result.out.join("summary.json");
    std::fs::write(
        &p,
        serde_json::to_string_pretty(&result.summary).unwrap_or_default() + "\n",
    )
    .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    let mut md = String::new();
    if let Some(swaps) = swaps.filter(|s| !s.is_empty()) {
        md.push_str("\n## Policy swaps\n\n| at t [s] | at step | file | outcome | reason |\n|---|---|---|---|---|\n");
        for s in swaps {
            md.push_str(&format!(
                "| {} | {} | {} | {} | {} |\n",
                s["at_s"],
                s["at_step"],
                s["file"].as_str().unwrap_or(""),
                s["outcome"].as_str().unwrap_or(""),
                s["reason"].as_str().unwrap_or("")
            ));
        }
    }
    if let Some(t) = trip {
        md.push_str(&format!("\n## Safety monitor\n\n{t}\n"));
    }
    if !md.is_empty() {
        use std::io::Write as _;
        let p = result.out.join("report.md");
        OpenOptions::new()
            .append(true)
            .open(&p)
            .and_then(|mut f| f.write_all(md.as_bytes()))
            .map_err(|e| format!("cannot write {}: {e}", p.display()))?;
    }
    Ok(())
}

/// What the launcher hands to the output writers.
pub struct Collected<'a> {
    pub args: &'a RunArgs,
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
    let answered: Vec<&TimingRow> = rows.iter().filter(|r| r.applied == "answer").collect();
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

/// One row of timing.csv.
#[derive(Debug, Clone, PartialEq)]
pub struct TimingRow {
    pub step: u64,
    pub deadline_ns: u64,
    pub state_published_ns: u64,
    pub ctrl_received_ns: u64,
    pub compute_ns: u64,
    pub cmd_published_ns: u64,
    pub plant_received_ns: u64,
    pub applied: String,
}

/// Reads timing.csv (as `plant-sim serve` writes it). A line that does not parse (the last
/// one of a killed plant) is skipped.
pub fn read_timing(path: &Path) -> Result<Vec<TimingRow>, String> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| format!("cannot read {}: {e}", path.display()))?;
    let parse = |line: &str| -> Option<TimingRow> {
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 8 {
            return None;
        }
        let n = |j: usize| f[j].parse::<u64>().ok();
        Some(TimingRow {
            step: n(0)?,
            deadline_ns: n(1)?,
            state_published_ns: n(2)?,
            ctrl_received_ns: n(3)?,
            compute_ns: n(4)?,
            cmd_published_ns: n(5)?,
            plant_received_ns: n(6)?,
            applied: f[7].to_string(),
        })
    };
    Ok(text.lines().skip(1).filter_map(parse).collect())
}
