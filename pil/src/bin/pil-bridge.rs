//! `pil-bridge`: the controller firmware under QEMU.
//!
//! `pil-bridge probe` boots the firmware, asks for its report and prints the memory figures
//! (flash, static RAM, the policies' share, stack) as JSON.
use std::path::PathBuf;

use clap::{Parser, Subcommand};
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
    /// Boot the firmware, print its memory figures and boot report as JSON.
    Probe {
        /// Firmware ELF (default: TTFS_FIRMWARE_ELF, else build firmware/).
        #[arg(long, value_name = "FILE")]
        elf: Option<PathBuf>,
        /// Policy files embedded in the firmware, for their share of flash.
        #[arg(long, value_name = "FILE", num_args = 0..)]
        policies: Vec<PathBuf>,
    },
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    match Cli::parse().command {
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
