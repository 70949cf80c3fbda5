//! The ttfs controller.
//!
//! [`core`] is the control law, the crate `controller-core` (`no_std`, allocation-free and free
//! of `unsafe`), re-exported here with its [`configure`]: what flies, what the in-process
//! simulator runs and what the trainer trains around. This crate is the process around it:
//! everything that needs an operating system (the iceoryx2 loop, the policy swap, keys, file
//! loading) sits behind the `std` feature.
#![cfg_attr(not(feature = "std"), no_std)]
#![forbid(unsafe_code)]

#[cfg(feature = "alloc")]
extern crate alloc;

#[cfg(feature = "std")]
pub mod batch;
pub use controller_core as core;
pub use controller_core::configure;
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
