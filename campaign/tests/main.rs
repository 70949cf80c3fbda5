//! The integration tests of `campaign` in one test binary, `integration`: each file beside this
//! one is a module of it, its tests named `FILE::TEST` (`cargo test --release -p campaign --test
//! integration -- arms::`), so the workspace links one binary for them instead of one per
//! file (docs/testing.md, "The test binaries").
// A `#[path]` module owns its folder, so each file's own `mod common;` is tests/common/mod.rs,
// compiled into each file that declares it, as when every file was a binary of its own.
#![allow(clippy::duplicate_mod)]

#[path = "arms.rs"]
mod arms;
#[path = "campaign.rs"]
mod campaign;
#[path = "classical_arms.rs"]
mod classical_arms;
#[path = "cli.rs"]
mod cli;
#[path = "estimator.rs"]
mod estimator;
#[path = "faults.rs"]
mod faults;
#[path = "reel_law.rs"]
mod reel_law;
#[path = "run_log.rs"]
mod run_log;
