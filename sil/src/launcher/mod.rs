//! `sil run`: starts `plant-sim serve` and `controller run` with a fresh prefix, supervises them
//! (restarting a controller that died), then turns what the plant recorded into `summary.json`,
//! `timing.json`, `report.md` and plots.
//!
//! The parts: [`args`] (what `sil run` is asked), `checks` (the `--swap` files, `--live`,
//! `--remote` before a start), [`plan`] (the scenario and the start policies), [`spawn`]
//! (binaries, command lines, logs), [`supervise`] (waiting, restarts, signals), [`swapper`]
//! (`--swap`), [`floor`] (the machine floor of a realtime run) and [`error`] (why a run could
//! not start).
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use msgs::folder::run;
use msgs::ipc::WaitMode;
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::serve::TimeMode;

use crate::os;
use crate::outputs::Collected;
pub use crate::outputs::RunResult;
use crate::record::{PolicySwap, ProcessExit};

pub mod args;
mod checks;
pub mod error;
pub mod floor;
pub mod plan;
pub mod remote;
pub mod spawn;
pub mod supervise;
pub mod swapper;

pub use crate::run::ControllerKind;
pub use args::RunArgs;
pub(crate) use checks::check_link_key;
use checks::{check_live, check_remote, check_swaps};
pub use error::LaunchError;
use floor::start_floor;
pub use plan::{
    checkout_root, default_policy, default_policy_candidates, default_scenario,
    default_scenario_note, plan_policies, shown, PolicyPlan, StartPolicy,
};
use spawn::{bin_dir, binary, controller_args, default_out, describe, fresh_prefix};
use supervise::{supervise, Supervised};
use swapper::start_swapper;
pub use swapper::{merge_swaps, read_swap_record};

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
    type Err = args::ArgError;
    fn from_str(s: &str) -> Result<Self, args::ArgError> {
        match s {
            "auto" => Ok(Pin::Auto),
            "none" => Ok(Pin::None),
            n => n
                .parse()
                .map(Pin::Cpu)
                .map_err(|_| args::ArgError::Pin(n.to_string())),
        }
    }
}

/// The files (and folders) a run writes into its folder; `--force` removes these, nothing else.
pub const RUN_FILES: &[&str] = &[
    run::TRACE,
    run::MCAP,
    run::MCAP_TMP,
    run::SUMMARY,
    run::TIMING,
    run::TIMING_CSV,
    run::REPORT,
    run::TRACKING_PLOT,
    run::TETHERS_PLOT,
    run::COMMANDS_PLOT,
    run::TIMING_PLOT,
    run::PLANT,
    run::PREFIX,
    run::SWAP_RECORD,
    run::POLICY_STORE,
    run::PLANT_LOG,
    run::CONTROLLER_LOG,
    run::PLANT_PID,
    run::CONTROLLER_PID,
    run::CONTROLLER_SETUP,
    run::PIL,
    run::QEMU_PID,
    run::GATEWAY_LOG,
    run::GATEWAY_PID,
    run::LINK,
    run::LINK_TMP,
    run::LINK_CSV,
    run::CONTROLLER_HOST,
];

/// Takes the run folder `out` ([`msgs::file::take_out_folder`] with [`RUN_FILES`]).
fn take_out_folder(out: &Path, force: bool) -> Result<std::fs::File, LaunchError> {
    msgs::file::take_out_folder(out, RUN_FILES, force).map_err(LaunchError::from)
}

/// Writes a small run file (`prefix`, the pid files) without following a link at its place.
fn write_run_file(p: &Path, text: &str) -> Result<(), LaunchError> {
    use std::io::Write as _;
    msgs::file::create_nofollow(p, false)
        .and_then(|mut f| f.write_all(text.as_bytes()))
        .map_err(|e| LaunchError::io("write", p.display(), e))
}

/// What a run flies, checked before anything starts.
struct Prepared {
    plant_bin: PathBuf,
    /// `controller`, `pil-bridge`, or with `--remote` the plant's gateway (`ttfs-gateway`),
    /// supervised (restarted) as the controller is.
    controller_bin: PathBuf,
    /// The log and pid file of the process in the controller's place.
    ctrl_log: &'static str,
    ctrl_pid: &'static str,
    scenario_path: Option<PathBuf>,
    scenario: Scenario,
    plan: PolicyPlan,
    trust: Option<plan::TrustPlan>,
    /// The firmware of a PIL run (None: a SIL run).
    firmware: Option<pil::firmware::Identity>,
}

/// Finds the binaries and checks the scenario, the policies, their signatures, the swaps,
/// the live view and the firmware before anything starts.
fn prepare(args: &RunArgs) -> Result<Prepared, LaunchError> {
    let bins = bin_dir(args)?;
    let plant_bin = binary(&bins, "plant-sim")?;
    check_remote(args)?;
    let controller_bin = binary(
        &bins,
        match (args.controller, &args.remote) {
            (_, Some(_)) => "ttfs-gateway",
            (ControllerKind::Sil, None) => "controller",
            (ControllerKind::Pil, None) => "pil-bridge",
        },
    )?;
    let (ctrl_log, ctrl_pid) = match args.remote {
        Some(_) => (run::GATEWAY_LOG, run::GATEWAY_PID),
        None => (run::CONTROLLER_LOG, run::CONTROLLER_PID),
    };
    let scenario_path = args.scenario.clone().or_else(default_scenario);
    let mut scenario = match &scenario_path {
        Some(p) => Scenario::load(p)?,
        None => Scenario {
            name: "deployment (built-in)".into(),
            ..Scenario::default()
        },
    };
    if let Some(d) = args.duration {
        scenario = scenario.with_duration(d)?;
    }
    let plan = plan_policies(args, &scenario)?;
    let trust = plan::check_trust(&scenario, &plan)?;
    check_swaps(&args.swaps)?;
    check_live(args)?;
    let firmware = match args.controller {
        ControllerKind::Pil => Some(spawn::check_pil(args)?),
        ControllerKind::Sil => None,
    };
    Ok(Prepared {
        plant_bin,
        controller_bin,
        ctrl_log,
        ctrl_pid,
        scenario_path,
        scenario,
        plan,
        trust,
        firmware,
    })
}

/// Readies the taken run folder: `prefix` first (another process, `controller push-policy`
/// or `trainer --push`, finds the running pair's services by it), and no swap record or
/// policy store of an earlier run in the same folder (the first controller starts with the
/// planned policies, restarts with what it accepted since).
fn ready_folder(out: &Path, prefix: &str) -> Result<(), LaunchError> {
    write_run_file(&out.join(run::PREFIX), &format!("{prefix}\n"))?;
    let _ = std::fs::remove_file(out.join(run::SWAP_RECORD));
    let _ = std::fs::remove_dir_all(out.join(run::POLICY_STORE));
    Ok(())
}

/// The lines `sil run` prints before the pair starts: the scenario, the policies, the
/// firmware, and how to push a policy into a realtime run.
fn announce(args: &RunArgs, p: &Prepared, prefix: &str, out: &Path) {
    if p.scenario_path.is_none() {
        eprintln!("sil: {}", default_scenario_note());
    }
    for l in p.plan.start_lines() {
        eprintln!("sil: {l}");
    }
    if let Some(fw) = &p.firmware {
        eprintln!("sil: {}", fw.line());
    }
    for n in &p.plan.notes {
        eprintln!("sil: {n}");
    }
    if args.mode == TimeMode::Realtime && !p.plan.pd_only {
        eprintln!(
            "sil: prefix {prefix} (also in {}); push a policy into this run with \
             `controller push-policy --prefix {prefix} FILE` or `trainer ... --push {prefix}`",
            out.join(run::PREFIX).display()
        );
    }
}

/// Where the pair runs and how it waits for each other.
#[derive(Debug, Clone, Copy)]
struct Placement {
    cpus_online: usize,
    /// The CPU both processes are pinned to (`None`: where the OS puts them).
    pin_cpu: Option<usize>,
    wait: WaitMode,
}

/// Resolves `--pin` and `--wait` on this machine.
fn place(args: &RunArgs) -> Result<Placement, LaunchError> {
    let ncpu = os::cpus_online();
    let asked = args.wait_mode();
    let pin_cpu = match args.pin {
        Pin::Cpu(c) if c >= ncpu => return Err(LaunchError::PinOutOfRange { cpu: c, cpus: ncpu }),
        Pin::Cpu(c) => Some(c),
        Pin::None => None,
        // Across hosts the link's threads need the CPUs the OS gives them.
        Pin::Auto if args.remote.is_some() => None,
        Pin::Auto => {
            // Sleeping hand-offs are cheapest on one CPU (no cross-CPU wake-up); a spinning
            // pair needs a CPU each, so `spin` and `busy-poll` stay unpinned (but with --rt).
            let one_cpu = (args.mode == TimeMode::Lockstep && asked == WaitMode::Event)
                || (args.rt && asked != WaitMode::BusyPoll);
            one_cpu.then_some(ncpu - 1)
        }
    };
    // On one CPU a spin only keeps the other process from running: sleep at once there.
    let wait = if asked == WaitMode::Spin && (pin_cpu.is_some() || ncpu < 2) {
        if args.wait.is_some() && !args.quiet {
            eprintln!(
                "sil: both processes share one CPU, so they sleep on each other's events at once                  (--wait event): a spin would only delay the other"
            );
        }
        WaitMode::Event
    } else {
        asked
    };
    Ok(Placement {
        cpus_online: ncpu,
        pin_cpu,
        wait,
    })
}

/// Pins a started process (`who`) and gives it SCHED_FIFO as the run asks; what the OS
/// refuses goes into `refused`, and the run goes on.
fn schedule(args: &RunArgs, place: Placement, pid: u32, who: &str, refused: &mut Vec<String>) {
    if let Some(c) = place.pin_cpu {
        if let Err(e) = os::pin(Some(pid), &[c]) {
            refused.push(format!("pinning the {who} to CPU {c}: {e}"));
        }
    }
    if args.rt {
        if let Err(e) = os::set_fifo(pid as i32, os::RT_PRIORITY) {
            refused.push(format!("SCHED_FIFO {} for the {who}: {e}", os::RT_PRIORITY));
        }
    }
}

/// `plant-sim serve`'s command line: the plant creates the services and waits for a
/// controller.
fn plant_command(
    args: &RunArgs,
    p: &Prepared,
    wait: WaitMode,
    prefix: &str,
    out: &Path,
) -> Command {
    let mut cmd = Command::new(&p.plant_bin);
    cmd.arg("serve")
        .arg("--prefix")
        .arg(prefix)
        .arg("--mode")
        .arg(match args.mode {
            TimeMode::Lockstep => "lockstep",
            TimeMode::Realtime => "realtime",
        })
        .arg("--out")
        .arg(out);
    if let Some(s) = &p.scenario_path {
        cmd.arg("--scenario").arg(s);
    }
    if let Some(d) = args.duration {
        cmd.arg(format!("--duration={d}"));
    }
    cmd.arg(format!("--wait={wait}"));
    if args.rt {
        cmd.arg("--rt");
    }
    if args.no_mcap {
        cmd.arg("--no-mcap");
    }
    if let Some(addr) = &args.live {
        cmd.arg(format!("--live={addr}"));
        if !args.quiet {
            eprintln!(
                "sil: live view on ws://{addr} ({}; in Foxglove: Open connection, Foxglove \
                 WebSocket)",
                plant_sim::closed_loop::runlog::live::SUBPROTOCOL
            );
        }
    }
    if let Some(r) = args.live_rate {
        cmd.arg(format!("--live-rate={r}"));
    }
    let connect_timeout = args
        .connect_timeout
        .unwrap_or(match (args.controller, &args.remote) {
            // The other host's side is started by hand.
            (_, Some(_)) => 120.0,
            (ControllerKind::Sil, None) => 10.0,
            (ControllerKind::Pil, None) => 60.0,
        });
    cmd.arg(format!("--connect-timeout={connect_timeout}"));
    cmd
}

/// What the launcher saw while the pair flew, for the output writers.
struct Flown {
    wall_s: f64,
    restarts: u32,
    controller_events: Vec<ProcessExit>,
    failures: Vec<String>,
    floor_us: Vec<f64>,
    conditions: os::Conditions,
    policy_swaps: Vec<PolicySwap>,
}

/// Starts the plant and the controller, the swapper and the machine floor, supervises the
/// pair to its end and gathers what it saw.
fn fly(
    args: &RunArgs,
    p: &Prepared,
    place: Placement,
    out: &Path,
    prefix: &str,
) -> Result<Flown, LaunchError> {
    let mut refused = Vec::new();
    let plant_cmd = plant_command(args, p, place.wait, prefix, out);
    os::catch_stop_signals();
    // The controller's command line (and its setup file) before anything starts.
    let ctrl_args = match (&p.firmware, &args.remote) {
        (_, Some(endpoint)) => spawn::gateway_args(prefix, endpoint, args, out),
        (None, None) => controller_args(&p.scenario, prefix, args, &p.plan, out)?,
        (Some(fw), None) => spawn::bridge_args(&p.scenario, prefix, &fw.file, args, &p.plan, out)?,
    };
    let started = Instant::now();
    let mut plant = spawn::spawn_logged(plant_cmd, out, run::PLANT_LOG)?;
    schedule(args, place, plant.id(), "plant", &mut refused);
    let _ = std::fs::remove_file(out.join(run::PIL));
    let record_key =
        controller::swap::record::RecordKey::generate().map_err(LaunchError::RecordKey)?;
    let record_key_hex = record_key.to_hex();
    let spawn_controller = |refused: &mut Vec<String>| -> Result<Child, LaunchError> {
        let mut cmd = Command::new(&p.controller_bin);
        cmd.args(&ctrl_args);
        // Every controller of the run tags the swap record with the run's key, so a
        // restarted one believes only what a controller of this run wrote.
        cmd.env(controller::swap::record::RECORD_KEY_ENV, &record_key_hex);
        let child = spawn::spawn_logged(cmd, out, p.ctrl_log)?;
        schedule(args, place, child.id(), "controller", refused);
        write_run_file(&out.join(p.ctrl_pid), &format!("{}\n", child.id()))?;
        Ok(child)
    };
    let ctrl = spawn_controller(&mut refused)?;
    write_run_file(&out.join(run::PLANT_PID), &format!("{}\n", plant.id()))?;
    let seen = Started::of(&plant, &ctrl);
    let swap_stop = Arc::new(AtomicBool::new(false));
    let swapper = (!args.swaps.is_empty())
        .then(|| start_swapper(prefix.to_string(), args.swaps.clone(), swap_stop.clone()));
    let floor = (args.mode == TimeMode::Realtime).then(|| {
        let expected = (p.scenario.duration * 1000.0) as usize + 10_000;
        start_floor(args.rt, place.pin_cpu, expected)
    });
    let supervised = supervise(
        &mut plant,
        ctrl,
        p.scenario.sil.max_restarts,
        started,
        &mut refused,
        spawn_controller,
        None,
    )?;
    let wall_s = started.elapsed().as_secs_f64();
    swap_stop.store(true, Ordering::Relaxed);
    let sent = swapper.map(|h| h.join().unwrap_or_default());
    let (floor_us, floor_sched, floor_refused) = match floor.map(|f| {
        f.stop.store(true, Ordering::Relaxed);
        f.handle.join().unwrap_or_default()
    }) {
        Some((v, s, r)) => (v, Some(s), r),
        None => (Vec::new(), None, None),
    };
    refused.extend(floor_refused);
    let mlockall = mlockall(args, out, &mut refused);
    let conditions = os::Conditions {
        kernel: os::kernel(),
        cpus_online: place.cpus_online,
        load_average: os::load_average(),
        rt_requested: args.rt,
        plant_scheduling: seen.plant_sched,
        controller_scheduling: seen.controller_sched,
        floor_scheduling: floor_sched,
        plant_cpus: seen.plant_cpus,
        controller_cpus: seen.controller_cpus,
        mlockall,
        wait: place.wait.as_str().into(),
        refused,
    };
    let policy_swaps = merge_swaps(
        sent.unwrap_or_default(),
        &read_swap_record(&out.join(run::SWAP_RECORD), &record_key),
        p.scenario.dt,
        prefix,
    );
    Ok(Flown {
        wall_s,
        restarts: supervised.restarts,
        controller_events: supervised.controller_events.clone(),
        failures: end_failures(supervised),
        floor_us,
        conditions,
        policy_swaps,
    })
}

/// The pair's scheduling and CPUs as the OS reports them just after both started.
struct Started {
    plant_sched: (String, i32),
    controller_sched: (String, i32),
    plant_cpus: Vec<usize>,
    controller_cpus: Vec<usize>,
}

impl Started {
    fn of(plant: &Child, ctrl: &Child) -> Started {
        Started {
            plant_sched: os::scheduling_of(plant.id() as i32),
            controller_sched: os::scheduling_of(ctrl.id() as i32),
            plant_cpus: os::affinity_of(Some(plant.id())),
            controller_cpus: os::affinity_of(Some(ctrl.id())),
        }
    }
}

/// The supervisor's failures, with how the plant and the controller ended and the stop
/// signal sil received.
fn end_failures(s: Supervised) -> Vec<String> {
    let mut failures = s.failures;
    if !s.plant_status.success() {
        failures.push(format!("the plant failed ({})", describe(&s.plant_status)));
    }
    if !s.ctrl_status.success() && !failures.iter().any(|f| f.contains("restart limit")) {
        failures.push(format!(
            "the controller failed ({})",
            describe(&s.ctrl_status)
        ));
    }
    if let Some(sig) = s.interrupted {
        failures.push(format!(
            "interrupted by signal {sig}: the files hold what was recorded"
        ));
    }
    failures
}

/// timing.json's `mlockall`: what the processes' logs say of `--rt`'s memory lock (a refusal
/// also goes into `refused`).
fn mlockall(args: &RunArgs, out: &Path, refused: &mut Vec<String>) -> String {
    if !args.rt {
        return "not requested".to_string();
    }
    let logs = crate::outputs::read_run_file(&out.join(run::PLANT_LOG))
        + &crate::outputs::read_run_file(&out.join(run::CONTROLLER_LOG));
    if logs.contains("mlockall refused") {
        refused.push("mlockall (see plant.log / controller.log)".into());
        "refused".to_string()
    } else {
        "locked".to_string()
    }
}

/// Runs one SIL pair to its end and writes every output file. `Err` only when the run could
/// not start (missing binary, bad scenario, unwritable folder).
pub fn run(args: &RunArgs) -> Result<RunResult, LaunchError> {
    let p = prepare(args)?;
    let out = args.out.clone().unwrap_or_else(|| default_out(args.mode));
    let _lock = take_out_folder(&out, args.force)?;
    let prefix = fresh_prefix();
    ready_folder(&out, &prefix)?;
    if !args.quiet {
        announce(args, &p, &prefix, &out);
    }
    let place = place(args)?;
    let resolved = RunArgs {
        wait: Some(place.wait),
        busy_poll: false,
        ..args.clone()
    };
    let args = &resolved;
    let flown = fly(args, &p, place, &out, &prefix)?;
    let ctx = Collected {
        controller: args.controller,
        mode: args.mode,
        no_mcap: args.no_mcap,
        remote: args.remote.is_some(),
        quiet: args.quiet,
        pil_record: out.join(run::PIL),
        policies: &p.plan,
        firmware: p.firmware.as_ref(),
        trust: p.trust.as_ref(),
        policy_swaps: &flown.policy_swaps,
        scenario: &p.scenario,
        scenario_path: p.scenario_path.as_deref(),
        out: &out,
        prefix: &prefix,
        wall_s: flown.wall_s,
        restarts: flown.restarts,
        controller_events: flown.controller_events,
        failures: flown.failures,
        floor_us: flown.floor_us,
        conditions: flown.conditions,
    };
    crate::outputs::write_all(ctx).map_err(LaunchError::from)
}
