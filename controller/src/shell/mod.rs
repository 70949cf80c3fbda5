//! The std shell around the control core: what needs an operating system.
//!
//! - [`run`] (feature `ipc`): the controller process's loop around [`crate::Controller::step`],
//!   with the [`run::BetweenSteps`] seam where a policy swap happens. The run's transport and
//!   clock are declared once for every process, in [`msgs::ipc`].

#[cfg(feature = "ipc")]
pub mod run;
