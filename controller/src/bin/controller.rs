//! `controller`: the ttfs controller as a process.
//!
//! Each subcommand lives in its own module under `src/bin/controller/`; adding one is a new
//! module, a variant of [`Cmd`] and a line in `main`.
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use controller::swap::SwapError;

#[path = "controller/keys.rs"]
mod keys;
#[path = "controller/policy.rs"]
mod policy;
#[path = "controller/push_policy.rs"]
mod push_policy;
#[path = "controller/run.rs"]
mod run;

#[derive(Parser)]
#[command(
    name = "controller",
    version,
    about = "The ttfs controller process (control core behind an iceoryx2 link)"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Serves the plant of one SIL run: state in, command out, until the final state.
    // Boxed: its arguments dwarf the other commands'.
    Run(Box<run::Args>),
    /// Policy files: `inspect`, `verify`, `init`, `sign`.
    Policy(policy::Args),
    /// Policy signing keys: `init`.
    Keys(keys::Args),
    /// Swaps a policy into a running controller; exits 0 when accepted, non-zero with the
    /// reason when rejected.
    PushPolicy(push_policy::Args),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    if let Err(e) = controller::cpu::check() {
        return msgs::exit::exit("controller", Err(e));
    }
    let result = match cli.command {
        Cmd::Run(args) => run::main(*args),
        Cmd::Policy(args) => policy::main(args),
        Cmd::Keys(args) => keys::main(args),
        Cmd::PushPolicy(args) => push_policy::main(args),
    };
    match result {
        Ok(()) => ExitCode::from(msgs::exit::DONE),
        Err(e) => {
            eprintln!("controller: {e}");
            // A verdict of no (a refused push, a policy that fails verification) is 1; a
            // command that could not do its work is 2.
            let refused = matches!(e.downcast_ref(), Some(SwapError::Rejected { .. }))
                || e.is::<policy::Refused>();
            ExitCode::from(if refused {
                msgs::exit::REFUSED
            } else {
                msgs::exit::ERROR
            })
        }
    }
}
