//! `plant-sim`: the ttfs plant as a process.
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use plant_sim::closed_loop::policies::{plan_policies_in_process, PolicyArgs};
use plant_sim::closed_loop::runlog::RunLog;
use plant_sim::closed_loop::scenario::Scenario;

#[derive(Parser)]
#[command(
    name = "plant-sim",
    version,
    about = "The ttfs plant: simulate a scenario in-process"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Runs plant + control core in one process, step by step, and writes the trace and report.
    Simulate {
        /// Scenario file (TOML); the built-in 100 s deployment when omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Folder to write trace.csv, run.mcap and report.json into (created if need be; one
        /// with an earlier run's files is refused unless --force).
        #[arg(long, value_name = "DIR", default_value = "out/simulate")]
        out: PathBuf,
        /// Replace an earlier run's files in --out.
        #[arg(long)]
        force: bool,
        /// Write a trace row every SECONDS (a whole number of control periods); default every step.
        #[arg(long, value_name = "SECONDS")]
        every: Option<f64>,
        /// Do not write run.mcap.
        #[arg(long)]
        no_mcap: bool,
        #[command(flatten)]
        policies: PolicyFlags,
    },
    /// Monte Carlo campaigns: run (a shard of) a dispersed campaign, merge shards, replay a sample.
    #[command(subcommand)]
    Campaign(campaign_cmd::Cmd),
    /// Serves the plant to a controller process over iceoryx2 (a SIL run; `sil run` starts it).
    #[cfg(feature = "sil")]
    Serve(serve_cmd::Args),
}

/// Which policies fly with the PD law: the same flags, defaults and lookup as `sil run`.
#[derive(clap::Args)]
struct PolicyFlags {
    /// Tether policy file to fly (PD + policy, Eq. 12), instead of the scenario's [policies]
    /// or the shipped policies/tether.policy.
    #[arg(long, value_name = "FILE")]
    tether_policy: Option<PathBuf>,
    /// Satellite policy file to fly, instead of the scenario's [policies] or the shipped
    /// policies/satellite.policy.
    #[arg(long, value_name = "FILE")]
    satellite_policy: Option<PathBuf>,
    /// PD baseline only: no policies. Without it (and without the two flags above) the
    /// scenario's [policies] fly, by default those of policies/ in the checkout around the
    /// current folder that exist.
    #[arg(long, conflicts_with_all = ["tether_policy", "satellite_policy", "policy_dir"])]
    pd_only: bool,
    /// Folder of the default policies (tether.policy, satellite.policy) instead of
    /// policies/ of the checkout around the current folder.
    #[arg(long, value_name = "DIR")]
    policy_dir: Option<PathBuf>,
}

impl PolicyFlags {
    fn args(self) -> PolicyArgs {
        PolicyArgs {
            tether_policy: self.tether_policy,
            satellite_policy: self.satellite_policy,
            pd_only: self.pd_only,
            policy_dir: self.policy_dir,
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = controller::cpu::check() {
        return msgs::exit::exit("plant-sim", Err(e));
    }
    match cli.command {
        Cmd::Simulate {
            scenario,
            out,
            force,
            every,
            no_mcap,
            policies,
        } => msgs::exit::exit(
            "plant-sim",
            simulate(
                scenario.as_deref(),
                &out,
                force,
                every,
                no_mcap,
                &policies.args(),
            )
            .map(|()| true),
        ),
        Cmd::Campaign(c) => {
            msgs::exit::exit("plant-sim campaign", campaign_cmd::main(c).map(|()| true))
        }
        #[cfg(feature = "sil")]
        Cmd::Serve(args) => {
            msgs::exit::exit("plant-sim serve", serve_cmd::main(args).map(|()| true))
        }
    }
}

#[path = "plant-sim/campaign_cmd.rs"]
mod campaign_cmd;

#[cfg(feature = "sil")]
mod serve_cmd {
    use std::io::BufWriter;
    use std::path::PathBuf;
    use std::time::Duration;

    use msgs::ipc;
    use msgs::ipc::wait::{parse_wait, WaitMode};
    use plant_sim::closed_loop::record::PlantRecord;
    use plant_sim::closed_loop::runlog::{self, RunLog};
    use plant_sim::closed_loop::runner::Recorder;
    use plant_sim::closed_loop::scenario::Scenario;
    use plant_sim::closed_loop::serve::{serve, ServeConfig, TimeMode};

    #[derive(clap::Args)]
    pub struct Args {
        /// The run's service prefix (`<prefix>/state`, `<prefix>/command`).
        #[arg(long)]
        prefix: String,
        /// Scenario file (TOML); the built-in 100 s deployment when omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// `lockstep` (deterministic, as fast as the pair goes) or `realtime` (dt of wall time per step).
        #[arg(long, value_enum, default_value_t = TimeMode::Lockstep)]
        mode: TimeMode,
        /// Simulated time [s] instead of the scenario's duration.
        #[arg(long, value_name = "SECONDS")]
        duration: Option<f64>,
        /// Folder for trace.csv, timing.csv and plant.json.
        #[arg(long, value_name = "DIR")]
        out: PathBuf,
        /// Spin on the command subscriber without bound (`--wait busy-poll`).
        #[arg(long)]
        busy_poll: bool,
        /// How to wait for the command: `spin` (watch the subscriber for up to 200 us, then sleep on
        /// the event; the default), `event` (sleep on the event at once) or `busy-poll`.
        #[arg(long, value_name = "MODE", value_parser = parse_wait, conflicts_with = "busy_poll")]
        wait: Option<WaitMode>,
        /// How long to wait for the controller to connect [s].
        #[arg(long, default_value_t = 10.0, value_name = "SECONDS")]
        connect_timeout: f64,
        /// Lock memory (mlockall); a refusal is reported and the run goes on.
        #[arg(long)]
        rt: bool,
        /// Do not write run.mcap.
        #[arg(long)]
        no_mcap: bool,
        /// Serve the run live over the Foxglove WebSocket protocol on ADDR (loopback only).
        #[arg(long, value_name = "ADDR", num_args = 0..=1, default_missing_value = runlog::live::DEFAULT_ADDR)]
        live: Option<String>,
        /// Lockstep: pace the run to RATE x real time (1.0: real time) for the live view.
        #[arg(long, value_name = "RATE", requires = "live")]
        live_rate: Option<f64>,
    }

    pub fn main(args: Args) -> Result<(), Box<dyn std::error::Error>> {
        ipc::quiet_logs();
        let mut scenario = match &args.scenario {
            Some(p) => Scenario::load(p)?,
            None => Scenario {
                name: "deployment (built-in)".into(),
                ..Scenario::default()
            },
        };
        if let Some(d) = args.duration {
            scenario = scenario.with_duration(d)?;
        }
        if !(args.connect_timeout.is_finite() && args.connect_timeout > 0.0) {
            return Err(format!(
                "--connect-timeout {} is not allowed: it must be a positive number of seconds",
                args.connect_timeout
            )
            .into());
        }
        let live = args
            .live
            .as_deref()
            .map(runlog::live::live_addr)
            .transpose()?;
        let pace = match (args.live_rate, args.mode) {
            (None, _) => None,
            (Some(r), TimeMode::Lockstep) if r.is_finite() && r > 0.0 => Some(r),
            (Some(r), TimeMode::Lockstep) => {
                return Err(format!(
                    "--live-rate {r} is not allowed: give a positive factor of real time (1.0: \
                     real time, 10: ten times faster)"
                )
                .into())
            }
            (Some(_), TimeMode::Realtime) => {
                return Err(
                    "--live-rate paces a lockstep run; a realtime run already goes at \
                            real time: drop --live-rate"
                        .into(),
                )
            }
        };
        std::fs::create_dir_all(&args.out)
            .map_err(|e| format!("cannot create the folder {}: {e}", args.out.display()))?;
        let create = |name: &str| {
            let p = args.out.join(name);
            msgs::file::create_nofollow(&p, false)
                .map_err(|e| format!("cannot create {}: {e}", p.display()))
        };
        let trace = create(msgs::folder::run::TRACE)?;
        let mut timing = BufWriter::with_capacity(1 << 16, create(msgs::folder::run::TIMING_CSV)?);
        if args.rt {
            if let Err(e) = mlockall() {
                eprintln!("plant-sim serve: mlockall refused ({e}); running without locked memory");
            }
        }
        let config = ServeConfig {
            prefix: args.prefix.clone(),
            mode: args.mode,
            wait: WaitMode::from_flags(args.wait, args.busy_poll),
            connect_timeout: Duration::from_secs_f64(args.connect_timeout),
            pace,
        };
        let mut log = RunLog::new(&scenario, true);
        if !args.no_mcap {
            log = log.with_mcap_file(&args.out.join(msgs::folder::run::MCAP))?;
        }
        if let Some(addr) = live {
            log = log.with_live(addr)?;
            eprintln!(
                "plant-sim serve: live view on ws://{} ({})",
                log.live.as_ref().map_or("", |l| l.address()),
                runlog::live::SUBPROTOCOL
            );
        }
        let mut recorder = Recorder::new(&scenario, Some(trace), 1)?.with_log(log);
        let started = std::time::Instant::now();
        let result = serve(&scenario, &config, &mut recorder, &mut timing);
        let wall = started.elapsed().as_secs_f64();
        // Whatever happened, keep what was recorded.
        let live_stats = recorder.live_stats();
        let (report, _) = recorder.finish()?;
        std::io::Write::flush(&mut timing)?;
        let (stats, error) = match result {
            Ok(s) => (Some(s), None),
            Err(e) => (None, Some(e.to_string())),
        };
        let record = PlantRecord {
            scenario: scenario.name.clone(),
            mode: args.mode,
            steps_planned: scenario.steps + 1,
            wall_s: wall,
            stats,
            error: error.clone(),
            report,
            mcap: (!args.no_mcap).then(|| msgs::folder::run::MCAP.to_string()),
            live: live_stats,
        };
        record.write(&args.out)?;
        match error {
            Some(e) => Err(e.into()),
            None => Ok(()),
        }
    }

    fn mlockall() -> std::io::Result<()> {
        // The transport's clock module has the one place that talks to the OS for this.
        msgs::ipc::clock::lock_memory()
    }
}

/// The files `plant-sim simulate` writes into its `--out` folder (`--force` replaces these).
const SIMULATE_FILES: &[&str] = &[
    msgs::folder::run::TRACE,
    msgs::folder::run::MCAP,
    msgs::folder::run::MCAP_TMP,
    msgs::folder::run::FIGURES,
];

fn simulate(
    scenario: Option<&Path>,
    out: &Path,
    force: bool,
    every: Option<f64>,
    no_mcap: bool,
    policies: &PolicyArgs,
) -> Result<(), Box<dyn std::error::Error>> {
    let scenario = match scenario {
        Some(p) => Scenario::load(p)?,
        None => Scenario {
            name: "deployment (built-in)".into(),
            ..Scenario::default()
        },
    };
    let every_steps = match every {
        None => 1,
        Some(e) => {
            let n = (e / scenario.dt).round();
            if !(e.is_finite() && n >= 1.0 && (n * scenario.dt - e).abs() <= 1e-9 * e.max(1.0)) {
                return Err(format!(
                    "--every {e} is not allowed: it must be a positive whole number of control \
                     periods (dt = {} s)",
                    scenario.dt
                )
                .into());
            }
            n as u64
        }
    };
    if out.extension().is_some_and(|e| e == "csv") && !out.is_dir() {
        return Err(format!(
            "--out {} names a file; --out is the folder simulate writes trace.csv, run.mcap \
             and report.json into (e.g. --out {})",
            out.display(),
            out.parent()
                .filter(|d| !d.as_os_str().is_empty())
                .unwrap_or(Path::new("out/simulate"))
                .display()
        )
        .into());
    }
    let plan = plan_policies_in_process(policies, &scenario)?;
    for l in plan.start_lines() {
        eprintln!("plant-sim: {l}");
    }
    for n in &plan.notes {
        eprintln!("plant-sim: {n}");
    }
    let mut controller = plan.in_process_controller(&scenario)?;
    let _lock = msgs::file::take_out_folder(out, SIMULATE_FILES, force)?;
    let trace_path = out.join(msgs::folder::run::TRACE);
    let file = msgs::file::create_nofollow(&trace_path, false)
        .map_err(|e| format!("cannot create {}: {e}", trace_path.display()))?;
    let mcap_path = out.join(msgs::folder::run::MCAP);
    let log = if no_mcap {
        None
    } else {
        Some(RunLog::new(&scenario, false).with_mcap_file(&mcap_path)?)
    };
    let started = std::time::Instant::now();
    let (report, _) = plant_sim::closed_loop::runner::simulate_logged(
        &scenario,
        &mut controller,
        Some(file),
        every_steps,
        log,
    )?;
    let elapsed = started.elapsed();
    let report_path = out.join(msgs::folder::run::FIGURES);
    msgs::file::write_atomic(
        &report_path,
        (serde_json::to_string_pretty(&report)? + "\n").as_bytes(),
    )
    .map_err(|e| format!("cannot write {}: {e}", report_path.display()))?;
    println!(
        "scenario {}: {} steps of {} s ({} s), controller {:?}",
        scenario.name, scenario.steps, scenario.dt, scenario.duration, scenario.controller
    );
    println!("{}", plan.line());
    print!("{}", report.table());
    println!(
        "wrote {}{} and {} in {:.1} ms",
        trace_path.display(),
        if no_mcap {
            String::new()
        } else {
            format!(", {}", mcap_path.display())
        },
        report_path.display(),
        elapsed.as_secs_f64() * 1e3
    );
    Ok(())
}
