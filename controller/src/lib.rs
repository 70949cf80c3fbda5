//! The ttfs controller.
//!
//! [`core`] is the control law: `no_std`, allocation-free and free of `unsafe`. It is what flies,
//! what the in-process simulator runs and what the trainer trains around. Everything that needs
//! an operating system (the iceoryx2 loop, file loading) sits behind the `std` feature.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

#[cfg(feature = "alloc")]
extern crate alloc;

#[cfg(feature = "std")]
pub mod batch;
pub mod configure;
pub mod core;
#[cfg(feature = "std")]
pub mod cpu;
#[cfg(feature = "std")]
pub mod keys;
#[cfg(feature = "std")]
pub mod policy_cli;
#[cfg(feature = "std")]
pub mod setup;
#[cfg(feature = "std")]
pub mod shell;
#[cfg(feature = "ipc")]
pub mod swap;

pub use crate::core::{
    pd::Gains,
    reference::{Reference, ReferenceParams},
    Controller, ControllerConfig, Mode, StepError,
};
/// The seam between two control steps where a staged policy is activated (the control loop's
/// hook; [`swap::service::SwapHook`] implements it).
#[cfg(feature = "ipc")]
pub use crate::shell::run::BetweenSteps;
