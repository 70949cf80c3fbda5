//! `controller run`: the control core serving one SIL run's plant.
use std::time::Duration;

use controller::core::estimator::EstimatorConfig;
use controller::core::monitor::MonitorConfig;
use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::keys::{SignatureNote, Trust};
use controller::policy_cli::read_policy_file;
use controller::shell::run::{run, NoSwap, Outcome, RunConfig};
use controller::swap::record::{read_record, sha256, CheckedRecord, RecordKey, Started};
use controller::swap::service::describe_signature;
use controller::swap::service::{RecordSetup, SwapService};
use controller::swap::store::NoRecord;
use controller::{Controller, ControllerConfig, Gains, Mode, ReferenceParams};
use msgs::ipc;
use msgs::ipc::wait::{parse_wait, WaitMode};
use msgs::policy::{self, Role};

#[derive(clap::Args)]
pub struct Args {
    /// The run's service prefix (`<prefix>/state`, `<prefix>/command`), as `sil` chose it.
    #[arg(long)]
    prefix: String,
    /// Control law.
    #[arg(long, value_enum, default_value_t = ModeArg::Pd)]
    mode: ModeArg,
    /// PD gains kp1,kd1,kp2,kd2 [V/m, V s/m, 1/s^2, 1/s].
    #[arg(long, value_name = "KP1,KD1,KP2,KD2", value_delimiter = ',')]
    gains: Option<Vec<f64>>,
    /// Reference parameters l0,a,omega0 [m, m/s, rad/s].
    #[arg(long, value_name = "L0,A,OMEGA0", value_delimiter = ',')]
    reference: Option<Vec<f64>>,
    /// Fly on the navigation filter's estimate, built from these settings (every one of
    /// `dt, mass, ea, orbital_rate, motor_time_constant, voltage_gain, max_thrust,
    /// max_voltage, position_noise, velocity_noise, length_noise, length_rate_noise,
    /// satellite_accel_noise, satellite_disturbance_walk, tether_accel_noise,
    /// tether_disturbance_walk`, as `sil run` writes them from the scenario's `[estimator]`).
    #[arg(long, value_name = "NAME=VALUE,..")]
    estimator: Option<String>,
    /// Run the fault detector on this nominal model (the same names and form as
    /// `--estimator`; `sil run` writes them from the scenario unless `[fault_detection]
    /// enabled = false`): a level found failing flies PD alone from then on.
    #[arg(long, value_name = "NAME=VALUE,..")]
    fault_detection: Option<String>,
    /// After a thrust detection, ask this share of PD's command for the lost axis of its
    /// satellite's two tethers, as a tension difference, moving their reference lengths by at
    /// most MAX_SHIFT metres (`0,0`: not at all; `sil run` writes the scenario's
    /// `[fault_detection] reallocation_gain, reallocation_max_shift`). Needs
    /// `--fault-detection`.
    #[arg(long, value_name = "GAIN,MAX_SHIFT", requires = "fault_detection")]
    thrust_reallocation: Option<String>,
    /// The plant carries a latch valve per thrust axis: after a thrust detection, close the
    /// failing axis's valve (the command's `valve_closed` bit), which isolates a stuck
    /// thruster; the axis is a lost thruster from then on (`sil run` passes it when the
    /// scenario sets `[actuators] latch_valves = true`). Needs `--fault-detection`.
    #[arg(long, requires = "fault_detection")]
    latch_valves: bool,
    /// After a thrust detection, ride the common disturbance along the lost axis: PD flies
    /// the formation's shape along it and the healthy satellites hold the common motion slowly
    /// (`sil run` passes it when the scenario sets `[fault_detection] ride = true`). Needs
    /// `--fault-detection`.
    #[arg(long, requires = "fault_detection")]
    ride: bool,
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

/// `--mode` (`--help` lists the choices).
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum ModeArg {
    /// The PD baseline (plus the policies that are loaded).
    Pd,
    /// Every command zero (open loop).
    None,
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

fn finite(name: &str, v: &[f64], n: usize) -> Result<(), String> {
    if v.len() != n {
        return Err(format!(
            "--{name} needs {n} comma-separated values, got {}",
            v.len()
        ));
    }
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(format!(
            "--{name} value {} is {}: every value must be finite",
            i + 1,
            v[i]
        )),
        None => Ok(()),
    }
}

pub fn main(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    ipc::quiet_logs();
    let gains = match &args.gains {
        Some(g) => {
            finite("gains", g, 4)?;
            Gains {
                kp1: g[0],
                kd1: g[1],
                kp2: g[2],
                kd2: g[3],
            }
        }
        None => Gains::default(),
    };
    let reference = match &args.reference {
        Some(r) => {
            finite("reference", r, 3)?;
            ReferenceParams {
                l0: r[0],
                a: r[1],
                omega0: r[2],
            }
        }
        None => ReferenceParams::default(),
    };
    let estimator = match &args.estimator {
        None => None,
        Some(text) => {
            let settings = msgs::estimator::EstimatorSettings::parse_arg(text)
                .map_err(|e| format!("--estimator: {e}"))?;
            Some(EstimatorConfig::new(settings).map_err(|e| format!("--estimator: {e}"))?)
        }
    };
    let fault_detection = match &args.fault_detection {
        None => None,
        Some(text) => {
            let model = msgs::estimator::EstimatorSettings::parse_arg(text)
                .map_err(|e| format!("--fault-detection: {e}"))?;
            let mut config = controller::core::faults::FaultDetectorConfig::from_model(&model);
            if let Some(text) = &args.thrust_reallocation {
                config.reallocation = reallocation_arg(text)
                    .map_err(|e| format!("--thrust-reallocation {text:?}: {e}"))?;
            }
            config.latch_valves = args.latch_valves;
            config.ride = args.ride;
            Some(config)
        }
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
    let mode = match args.mode {
        ModeArg::Pd => Mode::Pd,
        ModeArg::None => Mode::None,
    };
    if args.rt {
        if let Err(e) = msgs::ipc::clock::lock_memory() {
            eprintln!("controller: mlockall refused ({e}); running without locked memory");
        }
    }
    let mut controller = Controller::new(ControllerConfig {
        mode,
        gains,
        reference,
        estimator,
    });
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
    controller.set_fault_detector(fault_detection);
    let mut trust = match &args.trust {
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
    let started = load_policies(&mut controller, &args, trust.as_mut(), record.as_ref())?;
    let stats = if args.no_swap {
        run(&mut controller, &config, &mut NoSwap)?
    } else {
        let empty = CheckedRecord::default();
        let setup = match (&args.swap_record, record_key) {
            (Some(path), Some(key)) => Some(RecordSetup {
                path,
                key,
                read: match &record {
                    Some(Ok(r)) => r,
                    _ => &empty,
                },
                started: &started,
            }),
            _ => None,
        };
        let (swaps, mut hook) =
            SwapService::start_with(&args.prefix, setup, args.policy_store.as_deref(), trust)?;
        let stats = run(&mut controller, &config, &mut hook);
        let records = swaps.stop();
        let accepted = records.iter().filter(|r| r.accepted).count();
        if !records.is_empty() {
            eprintln!(
                "controller: {} policy swaps ({accepted} accepted, {} rejected)",
                records.len(),
                records.len() - accepted
            );
        }
        stats?
    };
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
    Ok(())
}

/// A number as a user typed it, or in exponent form when it is huge.
fn shown(v: f64) -> String {
    if v.abs() < 1e6 {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// `GAIN,MAX_SHIFT` of `--thrust-reallocation`: a share in [0, 1] and a length in [0, 2] m.
fn reallocation_arg(text: &str) -> Result<controller::core::reallocation::Reallocation, String> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    let [gain, shift] = parts[..] else {
        return Err("give two numbers, GAIN,MAX_SHIFT (for example 0.2,0.4)".into());
    };
    let number = |name: &str, v: &str, hi: f64| -> Result<f64, String> {
        match v.parse::<f64>() {
            Ok(x) if x.is_finite() && (0.0..=hi).contains(&x) => Ok(x),
            _ => Err(format!("{name} {v:?} must be a number within [0, {hi}]")),
        }
    };
    Ok(controller::core::reallocation::Reallocation {
        gain: number("GAIN", gain, 1.0)?,
        max_shift: number("MAX_SHIFT", shift, 2.0)?,
    })
}
