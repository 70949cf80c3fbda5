//! The integration tests of `controller` in one test binary, `integration`: each file beside this
//! one is a module of it, its tests named `FILE::TEST` (`cargo test --release -p controller --test
//! integration -- keys_cli::`), so the workspace links one binary for them instead of one per
//! file (docs/testing.md, "The test binaries").
//!
//! `zero_alloc.rs` stays a binary of its own (Cargo.toml): its counting global allocator would
//! be every test's.

#[path = "keys_cli.rs"]
mod keys_cli;
#[path = "policy_cli.rs"]
mod policy_cli;
#[path = "setup_cli.rs"]
mod setup_cli;
#[path = "step_with_policies.rs"]
mod step_with_policies;
#[path = "swap_service.rs"]
mod swap_service;
