//! `sil run-controller`: the controller's host of a run across two hosts. It starts the
//! controller's gateway (`ttfs-gateway controller`, connecting to the plant host's gateway)
//! and `controller run` on a prefix of this host, and supervises them as `sil run` does: a
//! controller that dies while the gateway runs is restarted, and so is a gateway that fails
//! (it joins the run it had joined). The run's files (trace, summary, report) are written on
//! the plant's host by its `sil run --remote`.
use std::path::PathBuf;
use std::process::{Child, Command};
use std::time::Instant;

use clap::{Args, FromArgMatches};
use msgs::folder::run;
use plant_sim::closed_loop::scenario::Scenario;

use super::spawn::{bin_dir, binary, controller_args, describe, fresh_prefix, spawn_logged};
use super::supervise::{supervise, Supervised};
use super::{
    default_scenario, plan_policies, take_out_folder, write_run_file, LaunchError, RunArgs,
};
use crate::os;
use crate::record::{HostSummary, ProcessExit, HOST_SUMMARY_VERSION};

/// What `sil run-controller` is asked.
#[derive(Debug, Clone, clap::Args)]
pub struct ControllerHostArgs {
    /// The plant host's gateway (its `sil run --remote` endpoint, with that host's address):
    /// `tcp/10.0.0.1:7447`, or `tls/plant-host:7447` with --tls.
    #[arg(long, value_name = "ENDPOINT")]
    pub connect: String,
    /// This host's TLS folder (ca.pem, cert.pem, key.pem from `ttfs-gateway certs`).
    #[arg(long, value_name = "DIR")]
    pub tls: Option<PathBuf>,
    /// The link's secret, the file given to `sil run --remote --link-key` on the plant's host.
    /// A tcp/ endpoint takes it or --insecure.
    #[arg(long, value_name = "FILE", conflicts_with = "insecure")]
    pub link_key: Option<PathBuf>,
    /// With a tcp/ endpoint: a plain link without a key (any peer that reaches the plant's
    /// gateway can send it commands).
    #[arg(long)]
    pub insecure: bool,
    /// The run to join, by its prefix on the plant's host (default: the first one found).
    #[arg(long, value_name = "PREFIX")]
    pub run: Option<String>,
    /// The prefix of this host's services (default: a fresh one).
    #[arg(long)]
    pub prefix: Option<String>,
    /// Scenario file, the same as the plant host's (the controller's mode, gains, reference,
    /// navigation filter and policies come from it).
    #[arg(long)]
    pub scenario: Option<PathBuf>,
    /// Tether policy file instead of the shipped one (as `sil run`).
    #[arg(long, value_name = "FILE")]
    pub tether_policy: Option<PathBuf>,
    /// Satellite policy file instead of the shipped one.
    #[arg(long, value_name = "FILE")]
    pub satellite_policy: Option<PathBuf>,
    /// PD baseline only.
    #[arg(long, conflicts_with_all = ["tether_policy", "satellite_policy", "policy_dir"])]
    pub pd_only: bool,
    /// Folder of the default policies instead of the shipped policies/.
    #[arg(long, value_name = "DIR")]
    pub policy_dir: Option<PathBuf>,
    /// The controller spins instead of sleeping on iceoryx2 events.
    #[arg(long)]
    pub busy_poll: bool,
    /// Folder for this host's logs (controller.log, gateway.log) and the policy store;
    /// default a new folder under out/.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Replace an earlier run's files in --out.
    #[arg(long)]
    pub force: bool,
    /// Folder of the controller and ttfs-gateway binaries (default: beside sil).
    #[arg(long)]
    pub bin_dir: Option<PathBuf>,
    /// Print only errors.
    #[arg(long)]
    pub quiet: bool,
}

/// How long a restarted gateway looks for the run it joined before it gives up [s]: as long
/// as the gateway waits for a plant's gateway that is gone (ttfs-gateway's GONE_AFTER).
pub const REJOIN_WITHIN_S: f64 = 15.0;

/// The run a gateway's log says it joined (`ttfs-gateway: joined run PREFIX (...)`).
fn joined_run(log: &str) -> Option<String> {
    log.lines()
        .find_map(|l| l.split_once("joined run ").map(|(_, r)| r.to_string()))
        .map(|r| r.split(' ').next().unwrap_or_default().to_string())
}

/// `controller run --stale-after` on the controller's host [s].
pub const STALE_AFTER_S: f64 = 10.0;

/// `sil run`'s arguments with the controller's settings of `a` (the rest at their defaults).
fn run_args(a: &ControllerHostArgs) -> RunArgs {
    let cmd = RunArgs::augment_args(clap::Command::new("sil-run"));
    let m = cmd
        .try_get_matches_from(["sil-run"])
        .expect("sil run's defaults parse");
    let mut r = RunArgs::from_arg_matches(&m).expect("sil run's defaults parse");
    r.scenario = a.scenario.clone();
    r.tether_policy = a.tether_policy.clone();
    r.satellite_policy = a.satellite_policy.clone();
    r.pd_only = a.pd_only;
    r.policy_dir = a.policy_dir.clone();
    r.busy_poll = a.busy_poll;
    r.bin_dir = a.bin_dir.clone();
    r
}

/// Runs the controller's host to the end of the run; `Ok(true)` when both processes ended
/// well.
pub fn run_controller(a: &ControllerHostArgs) -> Result<bool, LaunchError> {
    let args = run_args(a);
    let bins = bin_dir(&args)?;
    let gateway_bin = binary(&bins, "ttfs-gateway")?;
    let controller_bin = binary(&bins, "controller")?;
    check_connect(a)?;
    let scenario_path = args.scenario.clone().or_else(default_scenario);
    let scenario = match &scenario_path {
        Some(p) => Scenario::load(p)?,
        None => Scenario::default(),
    };
    let plan = plan_policies(&args, &scenario)?;
    let out = a.out.clone().unwrap_or_else(default_host_out);
    let _lock = take_out_folder(&out, a.force)?;
    let prefix = a.prefix.clone().unwrap_or_else(fresh_prefix);
    msgs::ipc::check_prefix(&prefix).map_err(|e| LaunchError::Remote(e.to_string()))?;
    write_run_file(&out.join(run::PREFIX), &format!("{prefix}\n"))?;
    let _ = std::fs::remove_dir_all(out.join(run::POLICY_STORE));
    if !a.quiet {
        for n in &plan.notes {
            eprintln!("sil: {n}");
        }
    }
    os::catch_stop_signals();
    let started = Instant::now();
    // The gateway's command line: the first joins `--run` or the first run it finds, a
    // restarted one the run joined, within the time a plant's gateway may be gone.
    let spawn_gateway = |joined: Option<&str>| -> Result<Child, LaunchError> {
        let cmd = gateway_command(a, &gateway_bin, &prefix, joined);
        let child = spawn_logged(cmd, &out, run::GATEWAY_LOG)?;
        write_run_file(&out.join(run::GATEWAY_PID), &format!("{}\n", child.id()))?;
        Ok(child)
    };
    let mut gateway = spawn_gateway(None)?;
    let mut ctrl_args = controller_args(&scenario, &prefix, &args, &plan, &out)?;
    // A cut link is a silent plant to the controller: it waits out a few seconds of it
    // before it gives up (and is restarted).
    ctrl_args.push(format!("--stale-after={STALE_AFTER_S}"));
    let record_key = controller::swap::record::RecordKey::generate()
        .map_err(LaunchError::RecordKey)?
        .to_hex();
    let spawn_controller = |_: &mut Vec<String>| -> Result<Child, LaunchError> {
        let mut cmd = Command::new(&controller_bin);
        cmd.args(&ctrl_args);
        // Every controller of the run tags the swap record with the run's key, so a
        // restarted one believes only what a controller of this run wrote.
        cmd.env(controller::swap::record::RECORD_KEY_ENV, &record_key);
        let child = spawn_logged(cmd, &out, run::CONTROLLER_LOG)?;
        write_run_file(&out.join(run::CONTROLLER_PID), &format!("{}\n", child.id()))?;
        Ok(child)
    };
    // The controller starts once the gateway has joined a run: before, it would only wait
    // for states that cannot come (and give up on its silent plant).
    if !a.quiet {
        eprintln!("sil: controller host: waiting for a run at {}", a.connect);
    }
    let Some(joined) = wait_for_join(a, &mut gateway, &out, &prefix, started)? else {
        return Ok(false);
    };
    let mut refused = Vec::new();
    let ctrl = spawn_controller(&mut refused)?;
    if !a.quiet {
        eprintln!(
            "sil: controller host: prefix {prefix}, connecting to {}; logs in {}",
            a.connect,
            out.display()
        );
    }
    let supervised = supervise(
        &mut gateway,
        ctrl,
        scenario.sil.max_restarts,
        started,
        &mut refused,
        spawn_controller,
        Some(&mut || spawn_gateway(Some(&joined))),
    )?;
    let summary = host_summary(a, &out, prefix, joined, supervised, started);
    write_host_summary(&out, &summary)?;
    if !a.quiet {
        eprintln!(
            "sil run-controller: {}; controller restarts {}; {}",
            summary
                .gateway
                .as_deref()
                .unwrap_or("the gateway said nothing at its end"),
            summary.controller_restarts,
            if summary.passed {
                "ended well".to_string()
            } else {
                summary.failures.join("; ")
            }
        );
    }
    Ok(summary.passed)
}

/// controller-host.json of a run this host joined and flew to its end.
fn host_summary(
    a: &ControllerHostArgs,
    out: &std::path::Path,
    prefix: String,
    joined: String,
    supervised: Supervised,
    started: Instant,
) -> HostSummary {
    let Supervised {
        restarts,
        controller_events,
        plant_status: gateway_status,
        ctrl_status,
        failures,
        interrupted,
        plant_restarts: gateway_restarts,
        plant_events: gateway_exits,
    } = supervised;
    let failures = host_failures(failures, &gateway_status, &ctrl_status, interrupted);
    let gateway_log = crate::outputs::read_run_file(&out.join(run::GATEWAY_LOG));
    let last = gateway_log
        .lines()
        .rfind(|l| l.starts_with("ttfs-gateway controller:"))
        .map(str::to_string);
    HostSummary {
        connect: a.connect.clone(),
        controller_exits: controller_events,
        controller_restarts: restarts,
        passed: failures.is_empty(),
        failures,
        gateway: last,
        gateway_exits,
        gateway_restarts,
        insecure: Some(a.insecure),
        joined: Some(joined),
        link_key: Some(a.link_key.is_some()),
        prefix,
        tls: a.tls.is_some(),
        version: HOST_SUMMARY_VERSION,
        wall_s: started.elapsed().as_secs_f64(),
    }
}

/// `--connect` and its TLS folder agree, and a tcp/ link has its key (or `--insecure`).
fn check_connect(a: &ControllerHostArgs) -> Result<(), LaunchError> {
    if a.connect.starts_with("tls/") != a.tls.is_some() {
        return Err(LaunchError::Remote(format!(
            "--connect {}: a tls/ endpoint takes --tls DIR (from `ttfs-gateway certs`), a tcp/ \
             one none",
            a.connect
        )));
    }
    super::check_link_key("--connect", &a.connect, a.link_key.is_some(), a.insecure)
}

/// The controller host's folder without `--out`: a new one under out/.
fn default_host_out() -> PathBuf {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    PathBuf::from("out").join(format!("controller-host-{secs}-{}", std::process::id()))
}

/// The gateway's command line: the first joins `--run` or the first run it finds, a
/// restarted one the run it `joined`, within the time a plant's gateway may be gone.
fn gateway_command(
    a: &ControllerHostArgs,
    gateway_bin: &std::path::Path,
    prefix: &str,
    joined: Option<&str>,
) -> Command {
    let mut cmd = Command::new(gateway_bin);
    cmd.args(["controller", "--prefix", prefix, "--connect", &a.connect]);
    if let Some(d) = &a.tls {
        cmd.arg("--tls").arg(d);
    }
    if let Some(k) = &a.link_key {
        cmd.arg("--link-key").arg(k);
    }
    if a.insecure {
        cmd.arg("--insecure");
    }
    if let Some(r) = joined.or(a.run.as_deref()) {
        cmd.args(["--run", r]);
    }
    if joined.is_some() {
        cmd.arg(format!("--join-timeout={REJOIN_WITHIN_S}"));
    }
    cmd
}

/// Waits until the gateway has joined a run and returns the run's prefix; `None` when the
/// gateway ended first (controller-host.json then says so). A stop signal is passed on to
/// the gateway.
fn wait_for_join(
    a: &ControllerHostArgs,
    gateway: &mut Child,
    out: &std::path::Path,
    prefix: &str,
    started: Instant,
) -> Result<Option<String>, LaunchError> {
    loop {
        let log = crate::outputs::read_run_file(&out.join(run::GATEWAY_LOG));
        if let Some(run) = joined_run(&log) {
            return Ok(Some(run));
        }
        if let Some(st) = gateway.try_wait().map_err(LaunchError::Wait)? {
            let wall_s = started.elapsed().as_secs_f64();
            let summary = HostSummary {
                connect: a.connect.clone(),
                controller_exits: Vec::new(),
                controller_restarts: 0,
                failures: vec![format!(
                    "the gateway ended ({}) before a run was joined",
                    describe(&st)
                )],
                gateway: log.lines().last().map(str::to_string),
                gateway_exits: vec![ProcessExit {
                    at_s: None,
                    pid: gateway.id(),
                    status: describe(&st),
                }],
                gateway_restarts: 0,
                insecure: None,
                joined: None,
                link_key: None,
                passed: false,
                prefix: prefix.to_string(),
                tls: a.tls.is_some(),
                version: HOST_SUMMARY_VERSION,
                wall_s,
            };
            write_host_summary(out, &summary)?;
            if !a.quiet {
                eprintln!(
                    "sil run-controller: the gateway ended ({}) before a run was joined",
                    describe(&st)
                );
            }
            return Ok(None);
        }
        if let Some(sig) = os::stop_signal() {
            os::signal(gateway.id(), sig);
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// The supervisor's failures in the words of this host (a gateway stands in the plant's
/// place), with how the gateway and the controller ended and the stop signal sil received.
fn host_failures(
    supervised: Vec<String>,
    gateway_status: &std::process::ExitStatus,
    ctrl_status: &std::process::ExitStatus,
    interrupted: Option<i32>,
) -> Vec<String> {
    let mut failures: Vec<String> = supervised
        .into_iter()
        .map(|f| f.replace("the plant", "the gateway"))
        .collect();
    if !gateway_status.success() {
        failures.push(format!("the gateway failed ({})", describe(gateway_status)));
    }
    if !ctrl_status.success() && !failures.iter().any(|f| f.contains("restart limit")) {
        failures.push(format!("the controller failed ({})", describe(ctrl_status)));
    }
    if let Some(sig) = interrupted {
        failures.push(format!("interrupted by signal {sig}"));
    }
    failures
}

/// Writes this host's `controller-host.json` (whole, through a temporary file).
fn write_host_summary(out: &std::path::Path, summary: &HostSummary) -> Result<(), LaunchError> {
    let text = crate::record::to_file_text(summary);
    crate::outputs::write_whole(out, run::CONTROLLER_HOST, text).map_err(LaunchError::from)
}
