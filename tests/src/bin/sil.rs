//! `sil`: runs the plant and the controller as two processes over iceoryx2 and reports.
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use plant_sim::serve::TimeMode;
use ttfs_tests::launcher::{self, Pin, RunArgs};

#[derive(Parser)]
#[command(
    name = "sil",
    version,
    about = "ttfs software-in-the-loop: plant and controller as separate processes over iceoryx2"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Starts both processes with a fresh prefix, supervises them and writes trace.csv,
    /// summary.json, timing.json, report.md and plots. Exits non-zero when a process failed
    /// or the scenario's [pass] criteria fail.
    Run {
        /// Scenario file (TOML); default the shipped scenarios/deployment.toml (100 s).
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// `lockstep` (deterministic, as fast as the pair goes) or `realtime` (dt per step).
        #[arg(long, default_value = "lockstep")]
        mode: TimeMode,
        /// Simulated time [s] instead of the scenario's duration.
        #[arg(long, value_name = "SECONDS")]
        duration: Option<f64>,
        /// Output folder; default a new folder under out/.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Ask for SCHED_FIFO 80, mlockall and CPU pinning; refusals are reported, the run goes on.
        #[arg(long)]
        rt: bool,
        /// Both processes spin instead of sleeping on iceoryx2 events (each needs a core).
        #[arg(long)]
        busy_poll: bool,
        /// CPU pinning: `auto` (one CPU for both in event-driven lockstep and with --rt),
        /// `none`, or a CPU number for both.
        #[arg(long, default_value = "auto")]
        pin: Pin,
        /// Folder of the plant-sim and controller binaries (default: beside sil).
        #[arg(long)]
        bin_dir: Option<PathBuf>,
        /// Print only errors.
        #[arg(long)]
        quiet: bool,
    },
}

fn main() -> ExitCode {
    let Cli {
        command:
            Cmd::Run {
                scenario,
                mode,
                duration,
                out,
                rt,
                busy_poll,
                pin,
                bin_dir,
                quiet,
            },
    } = Cli::parse();
    let args = RunArgs {
        scenario,
        mode,
        duration,
        out,
        rt,
        busy_poll,
        pin,
        bin_dir,
        quiet,
    };
    match launcher::run(&args) {
        Ok(r) if r.passed => ExitCode::SUCCESS,
        Ok(_) => ExitCode::FAILURE,
        Err(e) => {
            eprintln!("sil: {e}");
            ExitCode::from(2)
        }
    }
}
