//! `sil run`: starts `plant-sim serve` and `controller run` with a fresh prefix, supervises them
//! (restarting a controller that died), then turns what the plant recorded into `summary.json`,
//! `timing.json`, `report.md` and plots.
//!
//! The parts: [`args`] (what `sil run` is asked), [`plan`] (the scenario and the start
//! policies), [`spawn`] (binaries, command lines, logs), [`supervise`] (waiting, restarts,
//! signals), [`swapper`] (`--swap`), [`floor`] (the machine floor of a realtime run) and
//! [`error`] (why a run could not start).
use std::path::{Path, PathBuf};
use std::process::{Child, Command};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use msgs::ipc::WaitMode;
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::serve::TimeMode;

use crate::os;
use crate::outputs::Collected;
pub use crate::outputs::RunResult;

pub mod args;
pub mod error;
pub mod floor;
pub mod plan;
pub mod remote;
pub mod spawn;
pub mod supervise;
pub mod swapper;

pub use crate::run::ControllerKind;
pub use args::RunArgs;
pub use error::LaunchError;
use floor::start_floor;
pub use plan::{
    checkout_root, default_policy, default_policy_candidates, default_scenario,
    default_scenario_note, plan_policies, shown, PolicyPlan, StartPolicy,
};
use spawn::{bin_dir, binary, controller_args, default_out, describe, fresh_prefix};
pub use spawn::{POLICY_STORE, SWAP_RECORD};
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

/// The files (and folders) a run writes into its folder; `--force` removes these, nothing else.
pub const RUN_FILES: &[&str] = &[
    "trace.csv",
    "run.mcap",
    "run.mcap.tmp",
    "summary.json",
    "timing.json",
    "timing.csv",
    "report.md",
    "tracking.png",
    "tethers.png",
    "commands.png",
    "timing.png",
    "plant.json",
    "prefix",
    "policy-swaps.jsonl",
    "policy-store",
    "plant.log",
    "controller.log",
    "plant.pid",
    "controller.pid",
    controller::setup::FILE_NAME,
    "pil.json",
    "qemu.pid",
    "gateway.log",
    "gateway.pid",
    "link.json",
    "link.json.tmp",
    "link.csv",
    "controller-host.json",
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

/// Checks every `--swap` file before anything starts: it must be readable. Its contents are
/// the controller's to judge while the run flies (a corrupt one is refused there, on the
/// record, with the active policy staying).
fn check_swaps(swaps: &[(f64, PathBuf)]) -> Result<(), LaunchError> {
    for (seconds, file) in swaps {
        let bad = |reason: String| LaunchError::BadSwap {
            seconds: *seconds,
            file: file.clone(),
            reason,
        };
        controller::policy_cli::read_policy_file(file).map_err(|e| bad(e.to_string()))?;
    }
    Ok(())
}

/// Checks `--live` and `--live-rate` before anything starts: a loopback address that is
/// free, a positive rate of a lockstep run.
fn check_live(args: &RunArgs) -> Result<(), LaunchError> {
    use plant_sim::closed_loop::runlog::live;
    if let Some(r) = args.live_rate {
        if args.mode == TimeMode::Realtime {
            return Err(LaunchError::Live(
                "--live-rate paces a lockstep run; a realtime run already goes at real time: \
                 drop --live-rate"
                    .into(),
            ));
        }
        if !(r.is_finite() && r > 0.0) {
            return Err(LaunchError::Live(format!(
                "--live-rate {r} is not allowed: give a positive factor of real time (1.0: \
                 real time, 10: ten times faster)"
            )));
        }
    }
    if let Some(a) = &args.live {
        let addr = live::parse_addr(a).map_err(LaunchError::Live)?;
        std::net::TcpListener::bind(addr).map_err(|e| {
            LaunchError::Live(format!(
                "--live {a}: cannot listen there ({e}); another run's live view may hold it: \
                 give another port, e.g. --live 127.0.0.1:8766"
            ))
        })?;
    }
    Ok(())
}

/// Checks `--remote` before anything starts: the controller on the other host is a
/// `controller run` (`sil run-controller`), and the endpoint and TLS folder agree.
fn check_remote(args: &RunArgs) -> Result<(), LaunchError> {
    let Some(endpoint) = &args.remote else {
        return Ok(());
    };
    if args.controller == ControllerKind::Pil {
        return Err(LaunchError::Remote(
            "--remote runs the controller on another host with `sil run-controller`;              --controller pil is for a controller on this host"
                .into(),
        ));
    }
    if !(endpoint.starts_with("tcp/") || endpoint.starts_with("tls/")) {
        return Err(LaunchError::Remote(format!(
            "--remote {endpoint}: give the endpoint to listen on as tcp/HOST:PORT or              tls/HOST:PORT (e.g. tcp/0.0.0.0:7447)"
        )));
    }
    if endpoint.starts_with("tls/") != args.tls.is_some() {
        return Err(LaunchError::Remote(format!(
            "--remote {endpoint}: a tls/ endpoint takes --tls DIR (from `ttfs-gateway certs`),              a tcp/ one none"
        )));
    }
    check_link_key("--remote", endpoint, args.link_key.is_some(), args.insecure)
}

/// A tcp/ endpoint (`flag`) takes `--link-key FILE` or, asked by name, `--insecure`; a tls/
/// one no `--insecure` (`ttfs-gateway` refuses the same, for a gateway started by hand).
pub(crate) fn check_link_key(
    flag: &str,
    endpoint: &str,
    key: bool,
    insecure: bool,
) -> Result<(), LaunchError> {
    let tls = endpoint.starts_with("tls/");
    if !tls && !key && !insecure {
        return Err(LaunchError::Remote(format!(
            "{flag} {endpoint} is a plain TCP link: give --link-key FILE, the link's secret \
             (`ttfs-gateway link-key --out FILE` writes one; give the same file on the other \
             host), so that only the two gateways can drive the link; or --insecure to let any \
             peer that reaches it send commands"
        )));
    }
    if tls && insecure {
        return Err(LaunchError::Remote(format!(
            "--insecure is for a plain tcp/ link, and {flag} {endpoint} is TLS: drop --insecure"
        )));
    }
    Ok(())
}

/// Runs one SIL pair to its end and writes every output file. `Err` only when the run could
/// not start (missing binary, bad scenario, unwritable folder).
pub fn run(args: &RunArgs) -> Result<RunResult, LaunchError> {
    let bins = bin_dir(args)?;
    let plant_bin = binary(&bins, "plant-sim")?;
    check_remote(args)?;
    // With --remote the plant's gateway stands where the controller stands, and is supervised
    // (restarted) as the controller is.
    let controller_bin = binary(
        &bins,
        match (args.controller, &args.remote) {
            (_, Some(_)) => "ttfs-gateway",
            (ControllerKind::Sil, None) => "controller",
            (ControllerKind::Pil, None) => "pil-bridge",
        },
    )?;
    let (ctrl_log, ctrl_pid) = match args.remote {
        Some(_) => ("gateway.log", "gateway.pid"),
        None => ("controller.log", "controller.pid"),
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
    // The firmware of a PIL run (None: a SIL run).
    let firmware = match args.controller {
        ControllerKind::Pil => Some(spawn::check_pil(args)?),
        ControllerKind::Sil => None,
    };
    let out = args.out.clone().unwrap_or_else(|| default_out(args.mode));
    let _lock = take_out_folder(&out, args.force)?;
    let prefix = fresh_prefix();
    // Written first: another process (`controller push-policy`, `trainer --push`) finds the
    // running pair's services by it.
    write_run_file(&out.join("prefix"), &format!("{prefix}\n"))?;
    let _ = std::fs::remove_file(out.join(SWAP_RECORD));
    // A store left by an earlier run in the same folder is not this run's: the first
    // controller starts with the planned policies, restarts with what it accepted since.
    let _ = std::fs::remove_dir_all(out.join(POLICY_STORE));
    if !args.quiet {
        if scenario_path.is_none() {
            eprintln!("sil: {}", default_scenario_note());
        }
        for l in plan.start_lines() {
            eprintln!("sil: {l}");
        }
        if let Some(fw) = &firmware {
            eprintln!("sil: {}", fw.line());
        }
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
    let resolved = RunArgs {
        wait: Some(wait),
        busy_poll: false,
        ..args.clone()
    };
    let args = &resolved;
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
    plant_cmd.arg(format!("--wait={wait}"));
    if args.rt {
        plant_cmd.arg("--rt");
    }
    if args.no_mcap {
        plant_cmd.arg("--no-mcap");
    }
    if let Some(addr) = &args.live {
        plant_cmd.arg(format!("--live={addr}"));
        if !args.quiet {
            eprintln!(
                "sil: live view on ws://{addr} ({}; in Foxglove: Open connection, Foxglove \
                 WebSocket)",
                plant_sim::closed_loop::runlog::live::SUBPROTOCOL
            );
        }
    }
    if let Some(r) = args.live_rate {
        plant_cmd.arg(format!("--live-rate={r}"));
    }
    let connect_timeout = args
        .connect_timeout
        .unwrap_or(match (args.controller, &args.remote) {
            // The other host's side is started by hand.
            (_, Some(_)) => 120.0,
            (ControllerKind::Sil, None) => 10.0,
            (ControllerKind::Pil, None) => 60.0,
        });
    plant_cmd.arg(format!("--connect-timeout={connect_timeout}"));
    os::catch_stop_signals();
    // The controller's command line (and its setup file) before anything starts.
    let ctrl_args = match (&firmware, &args.remote) {
        (_, Some(endpoint)) => spawn::gateway_args(&prefix, endpoint, args, &out),
        (None, None) => controller_args(&scenario, &prefix, args, &plan, &out)?,
        (Some(fw), None) => spawn::bridge_args(&scenario, &prefix, &fw.file, args, &plan, &out)?,
    };
    let started = Instant::now();
    let mut plant = spawn::spawn_logged(plant_cmd, &out, "plant.log")?;
    prepare(plant.id(), &mut refused, "plant");
    let _ = std::fs::remove_file(out.join(spawn::PIL_JSON));
    let record_key =
        controller::swap::record::RecordKey::generate().map_err(LaunchError::RecordKey)?;
    let record_key_hex = record_key.to_hex();
    let spawn_controller = |refused: &mut Vec<String>| -> Result<Child, LaunchError> {
        let mut cmd = Command::new(&controller_bin);
        cmd.args(&ctrl_args);
        // Every controller of the run tags the swap record with the run's key, so a
        // restarted one believes only what a controller of this run wrote.
        cmd.env(controller::swap::record::RECORD_KEY_ENV, &record_key_hex);
        let child = spawn::spawn_logged(cmd, &out, ctrl_log)?;
        prepare(child.id(), refused, "controller");
        write_run_file(&out.join(ctrl_pid), &format!("{}\n", child.id()))?;
        Ok(child)
    };
    let ctrl = spawn_controller(&mut refused)?;
    write_run_file(&out.join("plant.pid"), &format!("{}\n", plant.id()))?;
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
    let Supervised {
        restarts,
        controller_events,
        plant_status,
        ctrl_status,
        mut failures,
        interrupted,
        ..
    } = supervise(
        &mut plant,
        ctrl,
        scenario.sil.max_restarts,
        started,
        &mut refused,
        spawn_controller,
        None,
    )?;
    let wall_s = started.elapsed().as_secs_f64();
    swap_stop.store(true, Ordering::Relaxed);
    let policy_swaps = swapper.map(|h| h.join().unwrap_or_default());
    let floor_result = floor.map(|f| {
        f.stop.store(true, Ordering::Relaxed);
        f.handle.join().unwrap_or_default()
    });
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
        let logs = crate::outputs::read_run_file(&out.join("plant.log"))
            + &crate::outputs::read_run_file(&out.join("controller.log"));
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
        wait: wait.as_str().into(),
        refused,
    };
    let policy_swaps = merge_swaps(
        policy_swaps.unwrap_or_default(),
        &read_swap_record(&out.join(SWAP_RECORD), &record_key),
        scenario.dt,
        &prefix,
    );
    let ctx = Collected {
        controller: args.controller,
        mode: args.mode,
        no_mcap: args.no_mcap,
        remote: args.remote.is_some(),
        quiet: args.quiet,
        pil_record: out.join(spawn::PIL_JSON),
        policies: &plan,
        firmware: firmware.as_ref(),
        trust: trust.as_ref(),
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
    crate::outputs::write_all(ctx).map_err(LaunchError::from)
}
