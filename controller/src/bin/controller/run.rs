//! `controller run`: the control core serving one SIL run's plant.
use std::time::Duration;

use controller::core::monitor::MonitorConfig;
use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::keys::{SignatureNote, Trust};
use controller::policy_cli::read_policy_file;
use controller::setup::Setup;
use controller::shell::run::{run, NoSwap, Outcome, RunConfig, RunStats};
use controller::swap::record::{read_record, sha256, CheckedRecord, RecordKey, Started};
use controller::swap::service::describe_signature;
use controller::swap::service::{RecordSetup, SwapService};
use controller::swap::store::NoRecord;
use controller::Controller;
use msgs::ipc;
use msgs::ipc::wait::{parse_wait, WaitMode};
use msgs::policy::{self, Role};

#[derive(clap::Args)]
pub struct Args {
    /// The run's service prefix (`<prefix>/state`, `<prefix>/command`), as `sil` chose it.
    #[arg(long)]
    prefix: String,
    /// What the controller flies (its mode, PD gains, reference, navigation filter and fault
    /// detector), as the TOML file `sil run` writes in its run folder
    /// (`controller-setup.toml`). Without it: the paper's controller, PD with Table 1's gains
    /// and reference, no filter, no detector.
    #[arg(long, value_name = "FILE")]
    setup: Option<std::path::PathBuf>,
    /// Spin on the state subscriber without bound (`--wait busy-poll`; give it a core).
    #[arg(long)]
    busy_poll: bool,
    /// How to wait for the state: `spin` (watch the subscriber for up to 200 us, then sleep on
    /// the event; the default), `event` (sleep on the event at once) or `busy-poll`.
    #[arg(long, value_name = "MODE", value_parser = parse_wait, conflicts_with = "busy_poll")]
    wait: Option<WaitMode>,
    /// Exit when the plant is alive but sends no state for this long [s].
    #[arg(long, default_value_t = 2.0, value_name = "SECONDS")]
    stale_after: f64,
    /// Lock memory (mlockall) before serving; a refusal is reported and the run goes on.
    #[arg(long)]
    rt: bool,
    /// Tether policy file to run from the start (PD + policy, Eq. 12).
    #[arg(long, value_name = "FILE")]
    tether_policy: Option<std::path::PathBuf>,
    /// Satellite policy file to run from the start.
    #[arg(long, value_name = "FILE")]
    satellite_policy: Option<std::path::PathBuf>,
    /// Do not serve `<prefix>/policy` (no runtime swaps with `controller push-policy`).
    #[arg(long)]
    no_swap: bool,
    /// Append each swap's outcome to FILE as a JSON line (`sil run` reads it for
    /// summary.json's `policy_swaps`, swaps pushed by anyone included).
    #[arg(long, value_name = "FILE", conflicts_with = "no_swap")]
    swap_record: Option<std::path::PathBuf>,
    /// Keep each accepted policy in DIR (`<role>-<sha256>.policy`, the newest 4 of each role)
    /// and, at start, fly what DIR holds instead of `--tether-policy` / `--satellite-policy`:
    /// a controller restarted after a crash resumes with the policies that were flying, not
    /// the start ones. For each level the swaps `--swap-record` lists as accepted, on lines
    /// whose tag verifies under the run's record key (TTFS_SWAP_RECORD_KEY), are tried from
    /// the newest: the first whose stored file is good (a file, not a link; reads; hashes to
    /// the listed SHA-256; loads; with `--trust`, verifies) flies. Each refused one, and any
    /// file no such swap lists (never pushed, named by an edited record line, unreadable, a
    /// FIFO, a link), is reported with a `policy store:` line; only when none is good does the
    /// start policy fly. `sil run` passes its run folder's `policy-store/`.
    #[arg(
        long,
        value_name = "DIR",
        conflicts_with = "no_swap",
        requires = "swap_record"
    )]
    policy_store: Option<std::path::PathBuf>,
    /// Fly only policies signed by this public key (`controller keys init`): a start policy,
    /// a stored one and every push must be signed by it, for its own role, and a push's
    /// counter must be above the last accepted for that role (`controller policy sign`).
    /// The highest counter accepted per slot is kept beside the key (PUBKEY with the
    /// extension `.counters`), so a start policy below it is refused in a later run too
    /// (`controller keys reset-counter` lowers it). Without it policies are not checked for a
    /// signature ("unsigned").
    #[arg(long, value_name = "PUBKEY")]
    trust: Option<std::path::PathBuf>,
    /// How long a policy output may stay saturated before the safety monitor drops the
    /// controller to PD only [s] (at the 10 ms control period).
    #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
    monitor_saturation: f64,
    /// Bound on the tether policy's running effort, the RMS of its learned reel voltages over
    /// 1 s [V]; past it the safety monitor drops the controller to PD only. Default: 1.25 x
    /// PD's peak effort on the shipped deployment (9.79 V).
    #[arg(long, default_value_t = MonitorConfig::default().max_tether_effort, value_name = "VOLTS")]
    monitor_tether_effort: f64,
    /// The same for the satellite policy's learned thrust [m/s^2] (default inf: off; 1.25 x
    /// PD's peak is 1.5).
    #[arg(long, default_value_t = MonitorConfig::default().max_satellite_effort, value_name = "M_PER_S2")]
    monitor_satellite_effort: f64,
}

/// Checks a start policy's signature with `trust` (when set: signed for its slot, with a
/// counter not below the key's counter state unless this run flew it before a restart, as
/// `record` notes) and records its counter; returns how the log describes it, and its start
/// line for the record.
fn check_start(
    bytes: &[u8],
    role: Role,
    trust: Option<&mut Trust>,
    record: Option<&CheckedRecord>,
) -> Result<(String, Started), Box<dyn std::error::Error>> {
    let view = policy::decode_for(bytes, role)?;
    let digest = sha256(bytes);
    let started = Started {
        role,
        digest,
        counter: view.envelope().map(|e| e.counter()),
    };
    match trust {
        None => Ok((
            describe_signature(&SignatureNote::of(&view, "unchecked")),
            started,
        )),
        Some(t) => {
            let flown = record.is_some_and(|r| r.started.contains(&started));
            let c = t.check_start(&view, flown)?;
            t.accept(role, c);
            Ok((
                describe_signature(&SignatureNote::of(&view, "verified")),
                started,
            ))
        }
    }
}

/// Loads the start-up policies named on the command line into `controller`, then what the
/// policy store holds; returns the start lines for the record.
fn load_policies(
    controller: &mut Controller,
    args: &Args,
    mut trust: Option<&mut Trust>,
    record: Option<&Result<CheckedRecord, controller::swap::record::RecordError>>,
) -> Result<Vec<Started>, Box<dyn std::error::Error>> {
    let read = record.and_then(|r| r.as_ref().ok());
    let mut started = Vec::new();
    if let Some(f) = &args.tether_policy {
        let bytes = read_policy_file(f)?;
        let (signed, s) = check_start(&bytes, Role::Tether, trust.as_deref_mut(), read)
            .map_err(|e| format!("--tether-policy {}: {e}", f.display()))?;
        started.push(s);
        let mut m = TetherMlp::boxed();
        let hash = m
            .load_bytes(&bytes)
            .map_err(|e| format!("--tether-policy {}: {e}", f.display()))?;
        controller.activate(AnyPolicy::Tether(m));
        eprintln!(
            "controller: tether policy {hash:08x} from {} ({signed})",
            f.display()
        );
    }
    if let Some(f) = &args.satellite_policy {
        let bytes = read_policy_file(f)?;
        let (signed, s) = check_start(&bytes, Role::Satellite, trust.as_deref_mut(), read)
            .map_err(|e| format!("--satellite-policy {}: {e}", f.display()))?;
        started.push(s);
        let mut m = SatelliteMlp::boxed();
        let hash = m
            .load_bytes(&bytes)
            .map_err(|e| format!("--satellite-policy {}: {e}", f.display()))?;
        controller.activate(AnyPolicy::Satellite(m));
        eprintln!(
            "controller: satellite policy {hash:08x} from {} ({signed})",
            f.display()
        );
    }
    // The start counters outlive the run: a later run refuses an older start policy.
    if let Some(t) = trust.as_deref() {
        t.save().map_err(|e| format!("--trust: {e}"))?;
    }
    if let Some(dir) = &args.policy_store {
        let record = match record {
            None => Err(NoRecord::NotGiven),
            Some(Err(e)) => Err(NoRecord::Unreadable(e)),
            Some(Ok(r)) => Ok(r),
        };
        for r in controller::swap::store::resume_from_store(controller, dir, record, trust) {
            eprintln!("controller: {}", r.line);
        }
    }
    Ok(started)
}

pub fn main(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    ipc::quiet_logs();
    let (mut controller, config) = configure(&args)?;
    let mut trust = trust_of(&args)?;
    let (record_key, record) = swap_record_of(&args)?;
    let started = load_policies(&mut controller, &args, trust.as_mut(), record.as_ref())?;
    let stats = if args.no_swap {
        run(&mut controller, &config, &mut NoSwap)?
    } else {
        let swaps = Swaps {
            key: record_key,
            record: record.as_ref(),
            started: &started,
            trust,
        };
        fly_with_swaps(&mut controller, &config, &args, swaps)?
    };
    report(&controller, &stats);
    Ok(())
}

/// The controller of `--setup` with the monitor's flags, and the run's settings; refuses a
/// flag out of its range.
fn configure(args: &Args) -> Result<(Controller, RunConfig), Box<dyn std::error::Error>> {
    let setup = match &args.setup {
        Some(path) => Setup::read(path).map_err(|e| format!("--setup: {e}"))?,
        None => Setup::default(),
    };
    let stale_after = Duration::try_from_secs_f64(args.stale_after)
        .ok()
        .filter(|d| !d.is_zero() && d.as_secs() <= 86_400)
        .ok_or_else(|| {
            format!(
                "--stale-after {} is not allowed: it must be a positive number of seconds, at \
                 most 86400 (a day)",
                shown(args.stale_after)
            )
        })?;
    if args.rt {
        if let Err(e) = msgs::ipc::clock::lock_memory() {
            eprintln!("controller: mlockall refused ({e}); running without locked memory");
        }
    }
    let mut controller = setup.controller().map_err(|e| format!("--setup: {e}"))?;
    let mut config = RunConfig::new(&args.prefix);
    config.stale_after = stale_after;
    config.wait = WaitMode::from_flags(args.wait, args.busy_poll);
    if !(args.monitor_saturation.is_finite() && args.monitor_saturation >= 0.0) {
        return Err(format!(
            "--monitor-saturation {} is not allowed: it must be a number of seconds >= 0",
            args.monitor_saturation
        )
        .into());
    }
    for (flag, v) in [
        ("--monitor-tether-effort", args.monitor_tether_effort),
        ("--monitor-satellite-effort", args.monitor_satellite_effort),
    ] {
        if v.is_nan() || v <= 0.0 {
            // inf is allowed: the bound off.
            return Err(format!(
                "{flag} {v} is not allowed: it must be an RMS effort > 0 (inf turns the bound off)"
            )
            .into());
        }
    }
    controller.set_monitor(MonitorConfig {
        max_tether_effort: args.monitor_tether_effort,
        max_satellite_effort: args.monitor_satellite_effort,
        ..MonitorConfig::from_seconds(args.monitor_saturation, 0.01)
    });
    Ok((controller, config))
}

/// The trusted key of `--trust`, with its counter state.
fn trust_of(args: &Args) -> Result<Option<Trust>, Box<dyn std::error::Error>> {
    let trust = match &args.trust {
        None => None,
        Some(f) => {
            let t = Trust::from_file(f).map_err(|e| format!("--trust: {e}"))?;
            eprintln!(
                "controller: trusting policies signed by key {} ({})",
                t.key_id(),
                f.display()
            );
            Some(t)
        }
    };
    Ok(trust)
}

/// The swap record as read back at start.
type ReadRecord = Result<CheckedRecord, controller::swap::record::RecordError>;

/// The run's record key and the swap record of `--swap-record` as read back with it (its
/// refused lines logged).
#[allow(clippy::type_complexity)]
fn swap_record_of(
    args: &Args,
) -> Result<(Option<RecordKey>, Option<ReadRecord>), Box<dyn std::error::Error>> {
    // The run's record key tags each line of the swap record, so a restarted controller
    // believes only what a controller of this run wrote.
    let record_key = match (&args.swap_record, RecordKey::from_env()?) {
        (None, _) => None,
        (Some(_), Some(k)) => Some(k),
        (Some(p), None) => {
            if args.policy_store.is_some() {
                eprintln!(
                    "controller: {} is not set: the swap record {} is tagged with a key of this \
                 process only, and a controller restarted on it resumes nothing from the \
                 policy store (`sil run` sets a key for each run)",
                    controller::swap::record::RECORD_KEY_ENV,
                    p.display()
                );
            }
            Some(RecordKey::generate()?)
        }
    };
    let record = args
        .swap_record
        .as_deref()
        .map(|p| read_record(p, record_key.as_ref()));
    match &record {
        Some(Ok(r)) => {
            if let Some(line) = r.refusal_summary() {
                eprintln!("controller: swap record: {line}");
            }
        }
        Some(Err(e)) => eprintln!("controller: {e}"),
        None => {}
    }
    Ok((record_key, record))
}

/// What the swap service of a run starts from.
struct Swaps<'a> {
    key: Option<RecordKey>,
    record: Option<&'a ReadRecord>,
    started: &'a [Started],
    trust: Option<Trust>,
}

/// Runs the control loop with the swap service serving `<prefix>/policy`, and logs the
/// swaps' count.
fn fly_with_swaps(
    controller: &mut Controller,
    config: &RunConfig,
    args: &Args,
    swaps: Swaps<'_>,
) -> Result<RunStats, Box<dyn std::error::Error>> {
    let Swaps {
        key: record_key,
        record,
        started,
        trust,
    } = swaps;
    let empty = CheckedRecord::default();
    let setup = match (&args.swap_record, record_key) {
        (Some(path), Some(key)) => Some(RecordSetup {
            path,
            key,
            read: match record {
                Some(Ok(r)) => r,
                _ => &empty,
            },
            started,
        }),
        _ => None,
    };
    let (swaps, mut hook) =
        SwapService::start_with(&args.prefix, setup, args.policy_store.as_deref(), trust)?;
    let stats = run(controller, config, &mut hook);
    let records = swaps.stop();
    let accepted = records.iter().filter(|r| r.accepted).count();
    if !records.is_empty() {
        eprintln!(
            "controller: {} policy swaps ({accepted} accepted, {} rejected)",
            records.len(),
            records.len() - accepted
        );
    }
    Ok(stats?)
}

/// The last lines of a run: the monitor's trip, the envelope's exits, the loop's counts.
fn report(controller: &Controller, stats: &RunStats) {
    if let Some(trip) = controller.monitor().trip() {
        eprintln!("controller: {trip}");
    }
    let env = controller.envelope();
    if let Some(exit) = env.first_exit() {
        eprintln!(
            "controller: envelope: first exit at {exit}; steps outside: tether {} ({} exits), \
             satellite {} ({} exits)",
            env.steps_outside(Role::Tether),
            env.exits(Role::Tether),
            env.steps_outside(Role::Satellite),
            env.exits(Role::Satellite)
        );
    }
    let how = match stats.outcome {
        Outcome::Finished => "finished",
        Outcome::Stopped => "stopped by a signal",
    };
    eprintln!(
        "controller: {how}: {} commands, {} states overtaken, {} stale states not answered, {} \
         states published again not answered twice, last step {}",
        stats.commands,
        stats.skipped_states,
        stats.stale_states,
        stats.repeated_states,
        stats
            .last_step
            .map_or_else(|| "none".to_string(), |k| k.to_string())
    );
}

/// A number as a user typed it, or in exponent form when it is huge.
fn shown(v: f64) -> String {
    if v.abs() < 1e6 {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}
