//! The integration tests of `trainer` in one test binary, `integration`: each file beside this
//! one is a module of it, its tests named `FILE::TEST` (`cargo test --release -p trainer --test
//! integration -- dispersion::`), so the workspace links one binary for them instead of one per
//! file (docs/testing.md, "The test binaries").

#[path = "dispersion.rs"]
mod dispersion;
#[path = "eval_settings.rs"]
mod eval_settings;
#[path = "export_sign.rs"]
mod export_sign;
#[path = "out_folders.rs"]
mod out_folders;
#[path = "smoke.rs"]
mod smoke;
