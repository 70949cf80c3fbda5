//! The integration tests of `plant-sim` in one test binary, `integration`: each file beside this
//! one is a module of it, its tests named `FILE::TEST` (`cargo test --release -p plant-sim --test
//! integration -- lqr_design::`), so the workspace links one binary for them instead of one per
//! file (docs/testing.md, "The test binaries").

#[path = "lqr_design.rs"]
mod lqr_design;
#[path = "monitor_effort.rs"]
mod monitor_effort;
#[path = "physics.rs"]
mod physics;
#[path = "settings.rs"]
mod settings;
