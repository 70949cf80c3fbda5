//! The std shell around the control core: what needs an operating system.
//!
//! - [`clock`]: the monotonic clock the SIL processes stamp messages with;
//! - [`link`] (feature `ipc`): the iceoryx2 services of a SIL run, shared with the plant;
//! - [`run`] (feature `ipc`): the controller process's loop around [`crate::Controller::step`],
//!   with the [`run::BetweenSteps`] seam where a policy swap happens.

#[cfg(feature = "ipc")]
pub mod clock;
#[cfg(feature = "ipc")]
pub mod link;
#[cfg(feature = "ipc")]
pub mod run;
