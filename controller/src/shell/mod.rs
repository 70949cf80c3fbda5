//! The std shell around the control core: what needs an operating system.
//!
//! - [`run`] (feature `ipc`): the controller process's loop around [`crate::Controller::step`],
//!   with the [`run::BetweenSteps`] seam where a policy swap happens;
//! - [`link`] and [`clock`] (feature `ipc`): the run's transport and clock, declared once in
//!   [`msgs::ipc`] for every process; kept here under their old paths.

#[cfg(feature = "ipc")]
pub use msgs::ipc as link;
#[cfg(feature = "ipc")]
pub use msgs::ipc::clock;
#[cfg(feature = "ipc")]
pub mod run;
