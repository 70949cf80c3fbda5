//! `pil-bridge run`: the firmware standing where the controller process stands.
//!
//! It opens the controller's side of the run's services through the shared transport
//! (`msgs::ipc`, exactly as `controller run` does), forwards each state to the firmware and
//! publishes the command it answers. A refused or missing answer publishes nothing, so the
//! plant's silence handling applies (lockstep: it sends the state again; realtime: its safe
//! command after `[sil] silent_periods`). A dead QEMU ends the bridge with an error, which the
//! launcher treats as any controller fault (restart up to `[sil] max_restarts`).
//!
//! At exit it asks the firmware for its report and writes the figures ([`PilFigures`]).
use std::fmt;
use std::path::{Path, PathBuf};
use std::time::Duration;

use msgs::config::ControllerConfig;
use msgs::frame::{BadFrames, Report, Request};
use msgs::ipc::clock::monotonic_ns;
use msgs::ipc::{self as transport, PeerState, Role, WaitMode};
use msgs::{state_flags, Command};
use serde::Serialize;

use crate::elf::Sizes;
use crate::figures::{period_share_percent, Percentiles, CLOCK_HZ, PERIOD};
use crate::target::{LinkError, StartError, Target, TargetConfig};

/// Flash of the part the firmware is sized for [bytes] (firmware/memory.x).
pub const FLASH_LIMIT: u64 = 1 << 20;
/// RAM of that part [bytes].
pub const RAM_LIMIT: u64 = 192 << 10;
/// Share of the control period one step may take at [`CLOCK_HZ`] [%].
pub const SHARE_TARGET_PERCENT: f64 = 3.0;

/// How one bridge run is set up.
#[derive(Debug, Clone)]
pub struct BridgeConfig {
    pub prefix: String,
    pub wait: WaitMode,
    /// Exit when no state arrived for this long although the plant's node is alive.
    pub stale_after: Duration,
    /// How often a silent link is checked for a vanished plant and for signals.
    pub check_every: Duration,
    pub target: TargetConfig,
    /// The policies the run flies (None: that agent flies PD only); the firmware must hold
    /// these very files (same hash), embedded at its build.
    pub tether_policy: Option<PathBuf>,
    pub satellite_policy: Option<PathBuf>,
    /// Where QEMU's process id is written once it runs (for whoever supervises the run).
    pub qemu_pid_file: Option<PathBuf>,
    /// The controller configuration the run flies (`controller::setup::Setup::message`: mode,
    /// gains, reference, navigation filter, fault detector), sent to the firmware at start.
    pub controller: ControllerConfig,
    /// The id of the key the run trusts (`--trust`): the firmware must have been built with
    /// it. None: whatever the firmware holds.
    pub trust: Option<[u8; 8]>,
}

/// Why a `--trust` key file gives no key id.
#[derive(Debug)]
pub enum TrustKeyError {
    /// The file cannot be read.
    Read {
        path: std::path::PathBuf,
        source: msgs::file::ReadError,
    },
    /// The file is not a public key file.
    NotAKey(std::path::PathBuf),
}

impl std::fmt::Display for TrustKeyError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            TrustKeyError::Read { source, .. } => write!(f, "{source}"),
            TrustKeyError::NotAKey(path) => write!(
                f,
                "{} is not a public key file (one line `ttfs-policy-key ed25519 public <64 hex \
                 digits>`, as `controller keys init` writes it)",
                path.display()
            ),
        }
    }
}

impl std::error::Error for TrustKeyError {}

/// The key id of a public key file (`ttfs-policy-key ed25519 public <64 hex digits>`).
pub fn trust_key_id(path: &std::path::Path) -> Result<[u8; 8], TrustKeyError> {
    let text = msgs::file::read_bounded_text(path, 4096).map_err(|source| TrustKeyError::Read {
        path: path.to_path_buf(),
        source,
    })?;
    let fields: Vec<&str> = text.split_whitespace().collect();
    let hex = match fields[..] {
        ["ttfs-policy-key", "ed25519", "public", hex]
            if hex.len() == 64 && hex.bytes().all(|c| c.is_ascii_hexdigit()) =>
        {
            hex
        }
        _ => return Err(TrustKeyError::NotAKey(path.to_path_buf())),
    };
    let mut id = [0u8; 8];
    for (i, b) in id.iter_mut().enumerate() {
        // Hex digits, checked above.
        *b = u8::from_str_radix(&hex[2 * i..2 * i + 2], 16)
            .map_err(|_| TrustKeyError::NotAKey(path.to_path_buf()))?;
    }
    Ok(id)
}

/// Why the bridge stopped with an error.
#[derive(Debug)]
pub enum BridgeError {
    /// The transport failed.
    Transport(transport::LinkError),
    /// QEMU or the firmware did not start.
    Start(StartError),
    /// The firmware's serial line failed mid-run (QEMU died).
    Target { step: u64, source: LinkError },
    /// A policy file of the run is not the one embedded in the firmware.
    Policy(String),
    /// The firmware refused the run's controller configuration (why: the key and its value).
    Config(String),
    /// The plant's process is gone.
    PlantVanished { last_step: Option<u64> },
    /// The plant is alive but sent no state for `seconds`.
    PlantStale { seconds: f64 },
}

impl fmt::Display for BridgeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BridgeError::Transport(e) => write!(f, "{e}"),
            BridgeError::Start(e) => write!(f, "{e}"),
            BridgeError::Target { step, source } => {
                write!(f, "the firmware's line failed at step {step}: {source}")
            }
            BridgeError::Policy(why) => write!(f, "{why}"),
            BridgeError::Config(why) => write!(
                f,
                "the firmware refused the controller configuration: {why}"
            ),
            BridgeError::PlantVanished { last_step } => write!(
                f,
                "the plant vanished ({}); stopping",
                match last_step {
                    Some(k) => format!("after step {k}"),
                    None => "before any state".into(),
                }
            ),
            BridgeError::PlantStale { seconds } => write!(
                f,
                "the plant is stale: no state for {seconds:.1} s although its node is alive"
            ),
        }
    }
}

impl std::error::Error for BridgeError {}

impl From<transport::LinkError> for BridgeError {
    fn from(e: transport::LinkError) -> Self {
        BridgeError::Transport(e)
    }
}

/// What the bridge saw, kept whatever way the run ends.
#[derive(Debug, Default)]
pub struct BridgeStats {
    /// Commands published.
    pub commands: u64,
    /// States answered by nothing: no answer in time.
    pub timeouts: u64,
    /// States answered by nothing: the answer was refused (bad frame).
    pub refused: u64,
    /// States overtaken by a newer one before the bridge took them.
    pub skipped_states: u64,
    /// States older than one already answered: never answered.
    pub stale_states: u64,
    /// States the plant published again while their answer was on its way: not answered
    /// twice.
    pub repeated_states: u64,
    pub last_step: Option<u64>,
    /// Instructions of each control step on the target.
    pub instructions: Vec<u32>,
    /// Of those, the navigation filter's (with the filter on).
    pub filter_instructions: Vec<u32>,
    /// A stop signal ended the run.
    pub stopped: bool,
}

/// pil.json: what an embedded engineer reads off a PIL run.
#[derive(Debug, Clone, Serialize)]
pub struct PilFigures {
    pub elf: PathBuf,
    pub machine: &'static str,
    pub flash_bytes: u64,
    pub flash_limit_bytes: u64,
    pub sections: Sizes,
    pub policy_bytes: u64,
    pub static_ram_bytes: u64,
    pub ram_limit_bytes: u64,
    pub stack_high_water_bytes: Option<u64>,
    /// The high-water mark already reached at boot (decoding and loading the policies).
    pub stack_high_water_at_boot_bytes: u64,
    pub stack_bytes: Option<u64>,
    pub instructions_per_step: Percentiles,
    /// The navigation filter's part of each step (null when the run flies without it).
    pub filter_instructions_per_step: Option<Percentiles>,
    /// Its share of the period at [`CLOCK_HZ`] [%].
    pub filter_period_share_percent: Option<SharePercent>,
    pub instruction_resolution: u32,
    pub clock_mhz: f64,
    pub period_ms: f64,
    /// Share of the period at [`CLOCK_HZ`], one cycle per instruction [%].
    pub period_share_percent: SharePercent,
    pub share_target_percent: f64,
    pub steps_answered: u64,
    pub timeouts: u64,
    pub refused_answers: u64,
    /// Frames the firmware refused, by kind (from its report at exit).
    pub bad_frames_target: Option<BadFrames>,
    /// Frames the bridge refused, by kind.
    pub bad_frames_bridge: BadFrames,
    pub tether_hash: String,
    pub satellite_hash: String,
    pub policy_hash: String,
    /// How the firmware checked the embedded policies' signatures at boot.
    pub signatures: SignatureFigures,
}

/// pil.json's `signatures`: the key the firmware was built with (`TTFS_TRUST_KEY`), and what
/// checking the embedded policies' Ed25519 signatures cost at boot.
#[derive(Debug, Clone, Serialize)]
pub struct SignatureFigures {
    /// `signed` (a trusted key is built in) or `unsigned` (none: nothing is checked).
    pub status: &'static str,
    /// The trusted key's id (16 hex digits), null without one.
    pub trusted_key: Option<String>,
    /// Instructions both checks took (the `-icount` count: one cycle per instruction).
    pub verify_instructions: u64,
    /// The same as milliseconds at [`CLOCK_HZ`], one cycle per instruction.
    pub verify_ms: f64,
}

/// p50, p99, max share of the period [%].
#[derive(Debug, Clone, Copy, Serialize)]
pub struct SharePercent {
    pub p50: f64,
    pub p99: f64,
    pub max: f64,
}

impl PilFigures {
    fn new(
        config: &BridgeConfig,
        stats: &BridgeStats,
        target: &mut Target,
        sizes: Sizes,
        policy_bytes: u64,
    ) -> PilFigures {
        let boot = target.boot_report().clone();
        let report: Option<Report> = target
            .is_running()
            .then(|| target.request(Request::Report).ok())
            .flatten();
        let ins = Percentiles::of(&stats.instructions);
        let filter = config
            .controller
            .estimator
            .is_some()
            .then(|| Percentiles::of(&stats.filter_instructions));
        let share = |p: &Percentiles| SharePercent {
            p50: period_share_percent(p.p50),
            p99: period_share_percent(p.p99),
            max: period_share_percent(p.max),
        };
        PilFigures {
            elf: config.target.elf.clone(),
            machine: "qemu-system-arm -machine mps2-an386 -cpu cortex-m4 -icount shift=0",
            flash_bytes: sizes.flash(),
            flash_limit_bytes: FLASH_LIMIT,
            sections: sizes,
            policy_bytes,
            static_ram_bytes: sizes.ram(),
            ram_limit_bytes: RAM_LIMIT,
            stack_high_water_bytes: report.as_ref().map(|r| u64::from(r.stack_used)),
            stack_high_water_at_boot_bytes: u64::from(boot.stack_used),
            stack_bytes: report.as_ref().map(|r| u64::from(r.stack_size)),
            instructions_per_step: ins,
            filter_instructions_per_step: filter,
            filter_period_share_percent: filter.as_ref().map(share),
            instruction_resolution: boot.instructions_per_tick,
            clock_mhz: CLOCK_HZ * 1e-6,
            period_ms: PERIOD * 1e3,
            period_share_percent: share(&ins),
            share_target_percent: SHARE_TARGET_PERCENT,
            steps_answered: stats.commands,
            timeouts: stats.timeouts,
            refused_answers: stats.refused,
            bad_frames_target: report.as_ref().map(|r| r.bad_frames),
            bad_frames_bridge: target.bad_frames(),
            tether_hash: format!("{:08x}", boot.tether_hash),
            satellite_hash: format!("{:08x}", boot.satellite_hash),
            policy_hash: format!("{:08x}", boot.policy_hash),
            signatures: SignatureFigures {
                status: if boot.trust_key_id.is_some() {
                    "signed"
                } else {
                    "unsigned"
                },
                trusted_key: boot
                    .trust_key_id
                    .map(|id| msgs::policy::KeyId(id).to_string()),
                verify_instructions: boot.verify_instructions,
                verify_ms: boot.verify_instructions as f64 / CLOCK_HZ * 1e3,
            },
        }
    }
}

/// Starts the firmware, serves the run `config.prefix` until its final state, a signal or a
/// failure, and returns the figures of the run (written by the caller, whatever the outcome)
/// with how it ended.
pub fn run(config: &BridgeConfig) -> (Option<PilFigures>, Result<BridgeStats, BridgeError>) {
    let sizes = match crate::elf::sizes(&config.target.elf) {
        Ok(s) => s,
        Err(e) => {
            return (
                None,
                Err(BridgeError::Start(StartError::NoReport(LinkError::Io(
                    std::io::Error::other(e.to_string()),
                )))),
            )
        }
    };
    let mut target = match Target::start(&config.target) {
        Ok(t) => t,
        Err(e) => return (None, Err(BridgeError::Start(e))),
    };
    if let Some(p) = &config.qemu_pid_file {
        let _ = msgs::file::create_nofollow(p, false).and_then(|mut f| {
            std::io::Write::write_all(&mut f, format!("{}\n", target.pid()).as_bytes())
        });
    }
    let mut stats = BridgeStats::default();
    let mut policy_bytes = 0;
    let result = choose_policies(config, &mut target, &mut policy_bytes)
        .and_then(|()| configure(&mut target, &config.controller, config.target.boot_timeout))
        .and_then(|()| serve(config, &mut target, &mut stats));
    let figures = PilFigures::new(config, &stats, &mut target, sizes, policy_bytes);
    (Some(figures), result.map(|()| stats))
}

/// Checks that the run's policies are the firmware's and flies those (PD only for an agent
/// the run gives none).
fn choose_policies(
    config: &BridgeConfig,
    target: &mut Target,
    policy_bytes: &mut u64,
) -> Result<(), BridgeError> {
    let boot = target.boot_report().clone();
    if let Some(want) = config.trust {
        let want = msgs::policy::KeyId(want);
        match boot.trust_key_id.map(msgs::policy::KeyId) {
            Some(have) if have == want => {}
            have => {
                return Err(BridgeError::Policy(format!(
                    "the run trusts key {want}, the firmware was built {}; rebuild it with \
                     TTFS_TRUST_KEY=<the public key file> (cargo build --release in firmware/)",
                    have.map_or_else(
                        || "without a key (it checks no signature)".to_string(),
                        |k| format!("with key {k}")
                    )
                )))
            }
        }
    }
    for (name, file, embedded, var) in [
        (
            "tether",
            &config.tether_policy,
            boot.tether_hash,
            "TTFS_TETHER_POLICY",
        ),
        (
            "satellite",
            &config.satellite_policy,
            boot.satellite_hash,
            "TTFS_SATELLITE_POLICY",
        ),
    ] {
        let Some(file) = file else { continue };
        let bytes = msgs::file::read_bounded(file, msgs::policy::MAX_FILE_LEN as u64)
            .map_err(|e| BridgeError::Policy(e.to_string()))?;
        *policy_bytes += bytes.len() as u64;
        let hash = msgs::policy::decode(&bytes)
            .map_err(|e| BridgeError::Policy(format!("{}: {e}", file.display())))?
            .hash();
        if hash != embedded && embedded == 0 && !boot.error.is_empty() {
            return Err(BridgeError::Policy(format!(
                "the run flies the {name} policy {hash:08x} ({}), which the firmware refused at \
                 boot: {}",
                file.display(),
                boot.error
            )));
        }
        if hash != embedded {
            return Err(BridgeError::Policy(format!(
                "the run flies the {name} policy {hash:08x} ({}), the firmware holds {embedded:08x}; \
                 rebuild it with {var}={} (cargo build --release in firmware/)",
                file.display(),
                file.display()
            )));
        }
    }
    target
        .request(Request::Policies {
            tether: config.tether_policy.is_some(),
            satellite: config.satellite_policy.is_some(),
        })
        .map_err(|source| BridgeError::Target { step: 0, source })?;
    Ok(())
}

/// Configures the firmware's control core with `controller` (a fresh core, flying the
/// policies chosen before), waiting up to `timeout` for its report: the target solves the
/// navigation filter's Riccati equations itself, in software floating point. A configuration
/// the firmware refuses is an error naming the key and its value, as the firmware's core
/// (`controller::configure`) says it.
pub fn configure(
    target: &mut Target,
    controller: &ControllerConfig,
    timeout: Duration,
) -> Result<(), BridgeError> {
    let takes = target.boot_report().config_version;
    if takes != controller.version {
        return Err(BridgeError::Config(format!(
            "the firmware takes configuration version {takes}, the run's is version {}; rebuild \
             the firmware from this checkout (cargo build --release in firmware/)",
            controller.version
        )));
    }
    let report = target
        .request_within(Request::Configure(*controller), timeout)
        .map_err(|source| BridgeError::Target { step: 0, source })?;
    if !report.config_error.is_empty() {
        return Err(BridgeError::Config(report.config_error.to_string()));
    }
    let on = |b: bool| if b { "on" } else { "off" };
    let (filter, detector) = (
        controller.estimator.is_some(),
        controller.fault_detection.is_some(),
    );
    if report.estimator_on != filter || report.fault_detector_on != detector {
        return Err(BridgeError::Config(format!(
            "it answered with the navigation filter {} and the fault detector {}, the run's \
             configuration has them {} and {}",
            on(report.estimator_on),
            on(report.fault_detector_on),
            on(filter),
            on(detector)
        )));
    }
    Ok(())
}

fn serve(
    config: &BridgeConfig,
    target: &mut Target,
    stats: &mut BridgeStats,
) -> Result<(), BridgeError> {
    let node = transport::node(&config.prefix, Role::Controller)?;
    let ports = transport::controller_ports(&node, &config.prefix)?;
    if node.wait(Duration::ZERO).is_err() {
        stats.stopped = true;
        return Ok(());
    }
    let stale_ns = config.stale_after.as_nanos() as u64;
    let mut waiter = transport::StateWaiter::new(config.wait, config.check_every);
    let counts = |stats: &mut BridgeStats, waiter: &transport::StateWaiter| {
        stats.skipped_states = waiter.skipped_states;
        stats.stale_states = waiter.stale_states;
        stats.repeated_states = waiter.repeated_states;
        stats.last_step = waiter.last_step();
    };
    loop {
        let next = waiter.poll(&node, &ports)?;
        counts(stats, &waiter);
        match next {
            transport::Next::Idle => {}
            transport::Next::Stop => {
                stats.stopped = true;
                return Ok(());
            }
            transport::Next::State(state) => {
                let received_ns = monotonic_ns();
                let answer = target.step(&state);
                let done_ns = monotonic_ns();
                waiter.served(done_ns);
                match answer {
                    Ok(c) => {
                        let mut command = Command::ZERO;
                        c.write_into(&mut command);
                        command.state_published_ns = state.published_ns;
                        command.received_ns = received_ns;
                        // The bridge's round trip through QEMU, not the target's step time
                        // (that is `instructions`, in pil.json).
                        command.compute_ns = done_ns - received_ns;
                        command.published_ns = monotonic_ns();
                        transport::send(&ports.command, command)?;
                        if config.wait.notifies() {
                            ports.command_event.notify().map_err(|e| {
                                BridgeError::Transport(transport::LinkError::ipc(
                                    "notify the command event",
                                    e,
                                ))
                            })?;
                        }
                        stats.commands += 1;
                        stats.instructions.push(c.instructions);
                        if config.controller.estimator.is_some() {
                            stats.filter_instructions.push(c.filter_instructions);
                        }
                        waiter.answered(state.step, done_ns);
                        stats.last_step = waiter.last_step();
                    }
                    // Nothing is published: the plant's silence handling applies.
                    Err(LinkError::Timeout { .. }) if target.is_running() => stats.timeouts += 1,
                    Err(LinkError::Bad(_)) => stats.refused += 1,
                    Err(source) => {
                        return Err(BridgeError::Target {
                            step: state.step,
                            source,
                        })
                    }
                }
                if state.flags & state_flags::FINAL != 0 && stats.last_step == Some(state.step) {
                    return Ok(());
                }
                if stats.commands.is_multiple_of(64) && node.wait(Duration::ZERO).is_err() {
                    stats.stopped = true;
                    return Ok(());
                }
            }
            transport::Next::Check { silent_ns } => {
                if !target.is_running() {
                    return Err(BridgeError::Target {
                        step: stats.last_step.map_or(0, |k| k + 1),
                        source: LinkError::Closed,
                    });
                }
                let peer = transport::peer_state(&config.prefix, Role::Plant)?;
                let vanished = match peer {
                    PeerState::Dead => true,
                    PeerState::Absent => stats.last_step.is_some(),
                    PeerState::Alive => false,
                };
                if vanished {
                    return Err(BridgeError::PlantVanished {
                        last_step: stats.last_step,
                    });
                }
                if silent_ns >= stale_ns {
                    return Err(BridgeError::PlantStale {
                        seconds: silent_ns as f64 * 1e-9,
                    });
                }
            }
        }
    }
}

/// Writes `figures` as pretty JSON to `path`.
pub fn write_figures(path: &Path, figures: &PilFigures) -> std::io::Result<()> {
    let text = serde_json::to_string_pretty(figures).map_err(std::io::Error::other)?;
    msgs::file::write_atomic(path, (text + "\n").as_bytes())
}
