//! The integration tests of `ttfs-tests` in one test binary, `integration`: each file beside
//! this one is a module of it, its tests named `FILE::TEST` (`cargo test --release -p ttfs-tests
//! --test integration -- lockstep::`), so the workspace links one binary for them instead of one
//! per file (docs/testing.md, "The test binaries").
//!
//! `faults.rs`, `hostile.rs`, `signed.rs` and `across_hosts.rs` stay binaries of their own
//! (tests/Cargo.toml): `cargo test` runs one binary at a time, and they must not run beside the
//! other files' tests. A run's start removes the iceoryx2 nodes of dead processes, which
//! faults.rs and hostile.rs read; signed.rs and across_hosts.rs fly realtime runs that must meet
//! every deadline.
// A `#[path]` module owns its folder, so each file's own `mod common;` is tests/common/mod.rs,
// compiled into each file that declares it, as when every file was a binary of its own.
#![allow(clippy::duplicate_mod)]

#[path = "default_policies.rs"]
mod default_policies;
#[path = "layout.rs"]
mod layout;
#[path = "lockstep.rs"]
mod lockstep;
#[path = "pil.rs"]
mod pil;
#[path = "policy_swap.rs"]
mod policy_swap;
#[path = "python_package.rs"]
mod python_package;
#[path = "python_telemetry.rs"]
mod python_telemetry;
#[path = "repo.rs"]
mod repo;
#[path = "run_log.rs"]
mod run_log;
#[path = "storage.rs"]
mod storage;
#[path = "trainer_push.rs"]
mod trainer_push;
#[path = "zenoh_client.rs"]
mod zenoh_client;
