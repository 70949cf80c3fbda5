//! `pil-bridge`: the controller firmware under QEMU.
//!
//! `pil-bridge run` stands where `controller run` stands in a SIL run: it starts QEMU with the
//! firmware and forwards states and commands between the run's services and the firmware,
//! then writes pil.json. `pil-bridge probe` boots the firmware, asks for its report and prints
//! the memory figures (flash, static RAM, the policies' share, stack) as JSON.
use std::path::PathBuf;
use std::time::Duration;

use clap::{Parser, Subcommand};
use msgs::ipc::wait::{parse_wait, WaitMode};
use pil::bridge::{self, BridgeConfig};
use pil::figures::Memory;
use pil::{Target, TargetConfig};

#[derive(Parser)]
#[command(
    name = "pil-bridge",
    about = "The ttfs controller firmware under QEMU (mps2-an386)"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Serve a run's states with the firmware under QEMU (as `controller run` serves them).
    Run {
        /// The run's service prefix (as `plant-sim serve --prefix`).
        #[arg(long)]
        prefix: String,
        /// Firmware ELF (default: TTFS_FIRMWARE_ELF, else build firmware/ of the checkout
        /// around the current folder).
        #[arg(long, value_name = "FILE")]
        elf: Option<PathBuf>,
        /// The tether policy the run flies (the firmware must hold this file); none: PD only.
        #[arg(long, value_name = "FILE")]
        tether_policy: Option<PathBuf>,
        /// The satellite policy the run flies; none: PD only.
        #[arg(long, value_name = "FILE")]
        satellite_policy: Option<PathBuf>,
        /// Spin on the state subscriber without bound (`--wait busy-poll`).
        #[arg(long)]
        busy_poll: bool,
        /// How to wait for the state: `spin` (watch the subscriber for up to 200 us, then sleep on
        /// the event; the default), `event` (sleep on the event at once) or `busy-poll`.
        #[arg(long, value_name = "MODE", value_parser = parse_wait, conflicts_with = "busy_poll")]
        wait: Option<WaitMode>,
        /// Exit when the plant is alive but sends no state for this long [s].
        #[arg(long, default_value_t = 2.0, value_name = "SECONDS")]
        stale_after: f64,
        /// How long one state waits for the firmware's answer [s].
        #[arg(long, default_value_t = 1.0, value_name = "SECONDS")]
        step_timeout: f64,
        /// Where to write the figures at exit (QEMU's pid goes to qemu.pid beside it).
        #[arg(long, value_name = "FILE", default_value = msgs::folder::run::PIL)]
        pil_json: PathBuf,
        /// The controller setup the run flies (`controller run --setup`, the file `sil run`
        /// writes in its run folder): sent to the firmware at start, which configures its core
        /// from it (mode, gains, reference, navigation filter, fault detector) as `controller
        /// run` does. Without it: the defaults, no filter, no detector.
        #[arg(long, value_name = "FILE")]
        setup: Option<PathBuf>,
        /// The public key the run trusts (`controller keys init`): the firmware must have been
        /// built with it (`TTFS_TRUST_KEY`), so that it checked the embedded policies'
        /// signatures at boot.
        #[arg(long, value_name = "PUBKEY")]
        trust: Option<PathBuf>,
    },
    /// Boot the firmware, print its memory figures and boot report as JSON.
    Probe {
        /// Firmware ELF (default: TTFS_FIRMWARE_ELF, else build firmware/ of the checkout
        /// around the current folder).
        #[arg(long, value_name = "FILE")]
        elf: Option<PathBuf>,
        /// Policy files embedded in the firmware, for their share of flash.
        #[arg(long, value_name = "FILE", num_args = 0..)]
        policies: Vec<PathBuf>,
    },
}

fn seconds(name: &str, v: f64) -> Result<Duration, String> {
    if v.is_finite() && v > 0.0 {
        Ok(Duration::from_secs_f64(v))
    } else {
        Err(format!(
            "--{name} {v} is not allowed: it must be a positive number of seconds"
        ))
    }
}

fn main() -> std::process::ExitCode {
    msgs::exit::exit("pil-bridge", run().map(|()| true))
}

fn run() -> Result<(), Box<dyn std::error::Error>> {
    match Cli::parse().command {
        Cmd::Run {
            prefix,
            elf,
            tether_policy,
            satellite_policy,
            busy_poll,
            wait,
            stale_after,
            step_timeout,
            pil_json,
            setup,
            trust,
        } => {
            msgs::ipc::quiet_logs();
            let setup = match &setup {
                Some(path) => {
                    controller::setup::Setup::read(path).map_err(|e| format!("--setup: {e}"))?
                }
                None => controller::setup::Setup::default(),
            };
            let elf = match elf {
                Some(p) => p,
                None => pil::firmware::elf()?,
            };
            let mut target = TargetConfig::new(&elf);
            target.step_timeout = seconds("step-timeout", step_timeout)?;
            let config = BridgeConfig {
                prefix,
                wait: WaitMode::from_flags(wait, busy_poll),
                stale_after: seconds("stale-after", stale_after)?,
                check_every: Duration::from_millis(100),
                target,
                tether_policy,
                satellite_policy,
                qemu_pid_file: Some(pil_json.with_file_name(msgs::folder::run::QEMU_PID)),
                controller: setup.message(),
                trust: trust
                    .as_deref()
                    .map(bridge::trust_key_id)
                    .transpose()
                    .map_err(|e| format!("--trust: {e}"))?,
            };
            let (figures, result) = bridge::run(&config);
            if let Some(f) = &figures {
                bridge::write_figures(&pil_json, f)
                    .map_err(|e| format!("{}: {e}", pil_json.display()))?;
                eprintln!(
                    "pil-bridge: {} steps, instructions per step p50 {} p99 {} max {} \
                     ({:.2} % of {} ms at {} MHz for the max); stack {} bytes; {} timeouts, {} \
                     refused answers",
                    f.steps_answered,
                    f.instructions_per_step.p50,
                    f.instructions_per_step.p99,
                    f.instructions_per_step.max,
                    f.period_share_percent.max,
                    f.period_ms,
                    f.clock_mhz,
                    f.stack_high_water_bytes
                        .map_or_else(|| "unknown".into(), |b| b.to_string()),
                    f.timeouts,
                    f.refused_answers
                );
                if let Some(p) = &f.filter_instructions_per_step {
                    eprintln!(
                        "pil-bridge: of which the navigation filter p50 {} p99 {} max {}",
                        p.p50, p.p99, p.max
                    );
                }
            }
            let stats = result?;
            eprintln!(
                "pil-bridge: {}: {} commands, {} states overtaken, {} states published again \
                 not answered twice, last step {}",
                if stats.stopped {
                    "stopped by a signal"
                } else {
                    "finished"
                },
                stats.commands,
                stats.skipped_states,
                stats.repeated_states,
                stats
                    .last_step
                    .map_or_else(|| "none".to_string(), |k| k.to_string())
            );
            Ok(())
        }
        Cmd::Probe { elf, policies } => {
            let elf = match elf {
                Some(p) => p,
                None => pil::firmware::elf()?,
            };
            let mut policy_bytes = 0;
            for p in &policies {
                policy_bytes += std::fs::metadata(p)
                    .map_err(|e| format!("{}: {e}", p.display()))?
                    .len();
            }
            let mut memory = Memory::new(pil::elf::sizes(&elf)?, policy_bytes);
            let target = Target::start(&TargetConfig::new(&elf))?;
            let boot = target.boot_report();
            memory.stack_high_water = u64::from(boot.stack_used);
            memory.stack_size = u64::from(boot.stack_size);
            let out = serde_json::json!({
                "elf": elf,
                "memory": memory,
                "boot": {
                    "tether_hash": format!("{:08x}", boot.tether_hash),
                    "satellite_hash": format!("{:08x}", boot.satellite_hash),
                    "policy_hash": format!("{:08x}", boot.policy_hash),
                    "instructions_per_tick": boot.instructions_per_tick,
                },
            });
            println!("{}", serde_json::to_string_pretty(&out)?);
            Ok(())
        }
    }
}
