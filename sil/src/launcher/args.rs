//! What `sil run` is asked: its command line, parsed by clap straight into [`RunArgs`] (the
//! doc comments below are the `--help` text).
use std::path::PathBuf;

use msgs::ipc::WaitMode;
use plant_sim::closed_loop::serve::TimeMode;

use super::{plan, ControllerKind, Pin};

/// Everything `sil run` was asked.
#[derive(Debug, Clone, clap::Args)]
pub struct RunArgs {
    /// Scenario file (TOML); default scenarios/deployment.toml of the checkout around the
    /// current folder (100 s), else the identical built-in deployment.
    #[arg(long, value_name = "FILE")]
    pub scenario: Option<PathBuf>,
    /// `lockstep` (deterministic, as fast as the pair goes) or `realtime` (dt per step).
    #[arg(long, value_enum, default_value_t = TimeMode::Lockstep)]
    pub mode: TimeMode,
    /// Simulated time [s] instead of the scenario's duration.
    #[arg(long, value_name = "SECONDS")]
    pub duration: Option<f64>,
    /// Output folder; default a new folder under out/.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Ask for SCHED_FIFO 80, mlockall and CPU pinning; refusals are reported, the run goes on.
    #[arg(long)]
    pub rt: bool,
    /// Both processes spin without bound instead of sleeping on iceoryx2 events (each needs a
    /// core; `--wait busy-poll`).
    #[arg(long)]
    pub busy_poll: bool,
    /// How the two processes wait for each other: `spin` (watch for the other's message for up
    /// to 200 us, then sleep on its event; the default), `event` (sleep at once) or
    /// `busy-poll`. Both pinned to one CPU, `spin` sleeps at once (as `event`).
    #[arg(long, value_name = "MODE", value_parser = msgs::ipc::wait::parse_wait,
          conflicts_with = "busy_poll")]
    pub wait: Option<WaitMode>,
    /// CPU pinning: `auto` (one CPU for both with `--wait event` in lockstep, and with --rt
    /// unless busy-polling), `none`, or a CPU number for both.
    #[arg(long, value_name = "auto|none|CPU", default_value = "auto", value_parser = PinParser)]
    pub pin: Pin,
    /// Folder of the plant-sim and controller binaries (default: beside sil).
    #[arg(long, value_name = "DIR")]
    pub bin_dir: Option<PathBuf>,
    /// Print only errors.
    #[arg(long)]
    pub quiet: bool,
    /// Tether policy file the controller starts with (PD + policy), instead of the
    /// shipped policies/tether.policy.
    #[arg(long, value_name = "FILE")]
    pub tether_policy: Option<PathBuf>,
    /// Satellite policy file the controller starts with, instead of the shipped
    /// policies/satellite.policy.
    #[arg(long, value_name = "FILE")]
    pub satellite_policy: Option<PathBuf>,
    /// PD baseline only: no policies, no swap service. Without it (and without the two
    /// flags above) policies/tether.policy and policies/satellite.policy of the checkout
    /// around the current folder fly, those that exist.
    #[arg(long, conflicts_with_all = ["tether_policy", "satellite_policy", "swaps", "policy_dir"])]
    pub pd_only: bool,
    /// Folder of the default policies (tether.policy, satellite.policy) instead of
    /// policies/ of the checkout around the current folder.
    #[arg(long, value_name = "DIR")]
    pub policy_dir: Option<PathBuf>,
    /// Swap in the policy FILE when the plant reaches SECONDS (repeatable); outcomes go to
    /// summary.json `policy_swaps`.
    #[arg(long = "swap", value_name = "SECONDS:FILE", value_parser = parse_swap)]
    pub swaps: Vec<(f64, PathBuf)>,
    /// Replace an earlier run's files in --out (a folder with them is refused otherwise).
    #[arg(long)]
    pub force: bool,
    /// What stands where the controller process stands: `sil` (`controller run`) or
    /// `pil` (`pil-bridge run`: the firmware on a Cortex-M4F under QEMU; the shipped
    /// policies are embedded in it at build time).
    #[arg(long, value_enum, default_value_t = ControllerKind::Sil)]
    pub controller: ControllerKind,
    /// Do not write run.mcap (the MCAP log of the run's channels, for Foxglove and
    /// PlotJuggler).
    #[arg(long)]
    pub no_mcap: bool,
    /// Serve the run live over the Foxglove WebSocket protocol (foxglove.websocket.v1) on
    /// ADDR, a loopback address (default 127.0.0.1:8765); read-only, the loop never waits
    /// on it.
    #[arg(long, value_name = "ADDR", num_args = 0..=1,
          default_missing_value = plant_sim::closed_loop::runlog::live::DEFAULT_ADDR)]
    pub live: Option<String>,
    /// Lockstep with --live: pace the run to RATE x real time (1.0: real time) so that a
    /// person can watch.
    #[arg(long, value_name = "RATE", requires = "live")]
    pub live_rate: Option<f64>,
    /// Firmware ELF for `--controller pil` (default: TTFS_FIRMWARE_ELF, else a
    /// `cargo build --release` in firmware/ of the checkout around the current folder).
    #[arg(long, value_name = "FILE")]
    pub firmware: Option<PathBuf>,
    /// How long the plant waits for the controller to connect [s] (default 10, or 60 with
    /// `--controller pil`: QEMU boots the firmware and decodes its policies first).
    #[arg(long, value_name = "SECONDS")]
    pub connect_timeout: Option<f64>,
    /// The controller runs on another host: in its place here, the plant's gateway
    /// (`ttfs-gateway plant`) listens on ENDPOINT (`tcp/0.0.0.0:7447`, or `tls/0.0.0.0:7447`
    /// with --tls); start `sil run-controller --connect ...` on the other host. summary.json
    /// and report.md add the link.
    #[arg(long, value_name = "ENDPOINT")]
    pub remote: Option<String>,
    /// With --remote: this host's TLS folder (ca.pem, cert.pem, key.pem from `ttfs-gateway
    /// certs`); the link is mutual TLS.
    #[arg(long, value_name = "DIR", requires = "remote")]
    pub tls: Option<PathBuf>,
    /// With --remote: the link's secret (`ttfs-gateway link-key --out FILE`, the same file on
    /// the controller's host): every message carries a tag under a key of this run derived
    /// from it, and the plant flies only the commands of the gateway holding it. A tcp/
    /// endpoint takes it or --insecure.
    #[arg(
        long,
        value_name = "FILE",
        requires = "remote",
        conflicts_with = "insecure"
    )]
    pub link_key: Option<PathBuf>,
    /// With a tcp/ --remote: a plain link without a key, on which any peer that reaches the
    /// endpoint can send commands; summary.json and report.md say so.
    #[arg(long, requires = "remote")]
    pub insecure: bool,
}

impl RunArgs {
    /// The waiting strategy asked for (`--wait`, `--busy-poll`), before pinning is weighed.
    pub fn wait_mode(&self) -> WaitMode {
        WaitMode::from_flags(self.wait, self.busy_poll)
    }

    /// The policy flags, as `plant-sim simulate` takes them too.
    pub fn policy_args(&self) -> plan::PolicyArgs {
        plan::PolicyArgs {
            tether_policy: self.tether_policy.clone(),
            satellite_policy: self.satellite_policy.clone(),
            pd_only: self.pd_only,
            policy_dir: self.policy_dir.clone(),
        }
    }
}

/// `--pin`: `auto`, `none` or a CPU number; `--help` lists them.
#[derive(Clone)]
struct PinParser;

impl clap::builder::TypedValueParser for PinParser {
    type Value = Pin;

    fn parse_ref(
        &self,
        _cmd: &clap::Command,
        _arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> Result<Pin, clap::Error> {
        let s = value.to_str().unwrap_or_default();
        s.parse::<Pin>()
            .map_err(|e| clap::Error::raw(clap::error::ErrorKind::InvalidValue, format!("{e}\n")))
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        use clap::builder::PossibleValue;
        Some(Box::new(
            [
                PossibleValue::new("auto"),
                PossibleValue::new("none"),
                PossibleValue::new("CPU").help("a CPU number, for both processes"),
            ]
            .into_iter(),
        ))
    }
}

/// A `--pin` or `--swap` value that cannot be taken as given.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum ArgError {
    /// `--pin` is neither `auto`, `none` nor a CPU number.
    Pin(String),
    /// `--swap` has no `:` between its time and its file.
    SwapForm(String),
    /// `--swap`'s time is not a number.
    SwapTime { arg: String, time: String },
    /// `--swap`'s time is negative or not finite.
    SwapTimeRange(String),
    /// `--swap` names no file.
    SwapFile(String),
}

impl std::fmt::Display for ArgError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            ArgError::Pin(n) => write!(
                f,
                "--pin {n:?} is not known: use `auto`, `none` or a CPU number"
            ),
            ArgError::SwapForm(s) => write!(
                f,
                "--swap {s:?} is not SECONDS:FILE (e.g. --swap 30:tether.pol)"
            ),
            ArgError::SwapTime { arg, time } => {
                write!(f, "--swap {arg:?}: {time:?} is not a number of seconds")
            }
            ArgError::SwapTimeRange(s) => {
                write!(f, "--swap {s:?}: the time must be finite and >= 0 s")
            }
            ArgError::SwapFile(s) => write!(f, "--swap {s:?}: the file is missing"),
        }
    }
}

impl std::error::Error for ArgError {}

/// `SECONDS:FILE` of `--swap`.
fn parse_swap(s: &str) -> Result<(f64, PathBuf), ArgError> {
    let (t, f) = s
        .split_once(':')
        .ok_or_else(|| ArgError::SwapForm(s.to_string()))?;
    let t: f64 = t.parse().map_err(|_| ArgError::SwapTime {
        arg: s.to_string(),
        time: t.to_string(),
    })?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(ArgError::SwapTimeRange(s.to_string()));
    }
    if f.is_empty() {
        return Err(ArgError::SwapFile(s.to_string()));
    }
    Ok((t, PathBuf::from(f)))
}
