//! `sil`: runs the plant and the controller as two processes over iceoryx2 and reports.
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use sil::launcher::{self, RunArgs};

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
    Run(RunArgs),
    /// The controller's host of a run across two hosts (the plant's is `sil run --remote`):
    /// starts the controller's gateway, connecting to the plant host's, and `controller run`,
    /// and supervises them. Exits non-zero when either failed.
    RunController(launcher::remote::ControllerHostArgs),
}

fn main() -> ExitCode {
    let args = match Cli::parse().command {
        Cmd::Run(args) => args,
        Cmd::RunController(a) => {
            return msgs::exit::exit("sil", launcher::remote::run_controller(&a));
        }
    };
    msgs::exit::exit("sil", launcher::run(&args).map(|r| r.passed))
}
