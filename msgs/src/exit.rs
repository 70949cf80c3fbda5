//! The exit codes of every ttfs command (`sil`, `plant-sim`, `controller`, `trainer`,
//! `ttfs-gateway`, `pil-bridge`), the same in each (docs/cli.md):
//!
//! | code | meaning |
//! |---|---|
//! | 0 | done: the work was done, and a run that is judged passed |
//! | 1 | done, and the verdict is no: a run that failed its `[pass]` criteria, a policy the controller refused (`push-policy`) or that `policy verify` rejects |
//! | 2 | not done: bad input (a flag, a scenario, a policy file of the wrong role), a file that could not be read or written, a peer that died; the message says what and what to do |
//!
//! A command line clap cannot parse also exits 2 (clap's usage error).
use std::process::ExitCode;

/// Done (and, for a judged run, passed).
pub const DONE: u8 = 0;
/// Done, and the verdict is no.
pub const REFUSED: u8 = 1;
/// Not done: the input or the environment was wrong.
pub const ERROR: u8 = 2;

/// The exit of a command that was `done` (a verdict of no is `Ok(false)`) or failed with an
/// error, printed after `who: `.
pub fn exit(who: &str, outcome: Result<bool, impl std::fmt::Display>) -> ExitCode {
    match outcome {
        Ok(true) => ExitCode::from(DONE),
        Ok(false) => ExitCode::from(REFUSED),
        Err(e) => {
            eprintln!("{who}: {e}");
            ExitCode::from(ERROR)
        }
    }
}
