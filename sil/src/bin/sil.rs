//! `sil`: runs the plant and the controller as two processes over iceoryx2 and reports.
use std::process::ExitCode;

use clap::{CommandFactory, Parser, Subcommand};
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

/// Edits (insert, delete, replace, swap two neighbours) between `a` and `b`.
fn edits(a: &str, b: &str) -> usize {
    let (a, b): (Vec<char>, Vec<char>) = (a.chars().collect(), b.chars().collect());
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    for (j, v) in d[0].iter_mut().enumerate() {
        *v = j;
    }
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = v;
        }
    }
    d[a.len()][b.len()]
}

/// A mistyped subcommand one edit from a real one (`sil rnu`) gets clap's "did you mean"
/// (clap's own guess misses short names); exits 2.
fn suggest_subcommand() {
    let Some(arg) = std::env::args().nth(1) else {
        return;
    };
    let mut cmd = Cli::command();
    let names: Vec<String> = cmd
        .get_subcommands()
        .map(|c| c.get_name().to_string())
        .collect();
    if arg.starts_with('-') || arg == "help" || names.contains(&arg) {
        return;
    }
    if let Some(near) = names.iter().find(|n| edits(&arg, n) == 1) {
        cmd.error(
            clap::error::ErrorKind::InvalidSubcommand,
            format!(
                "unrecognized subcommand '{arg}'\n\n  tip: a similar subcommand exists: '{near}'"
            ),
        )
        .exit();
    }
}

fn main() -> ExitCode {
    suggest_subcommand();
    let args = match Cli::parse().command {
        Cmd::Run(args) => args,
        Cmd::RunController(a) => {
            return msgs::exit::exit("sil", launcher::remote::run_controller(&a));
        }
    };
    msgs::exit::exit("sil", launcher::run(&args).map(|r| r.passed))
}
