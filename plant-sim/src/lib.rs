//! What closes the loop around the ttfs plant (the `plant` crate: the nonlinear dynamics of a
//! triangular tethered formation in the orbit frame, docs/model.md): its scenarios, its trace
//! and its report.
//!
//! [`plant`] (params, dynamics, integration, [`Simulation`](plant::simulation::Simulation)),
//! the crate re-exported here, knows nothing of the controller. [`closed_loop`] (scenario, the
//! in-process runner, trace, `timing.csv`, report, serve) puts the plant beside the control
//! core's reference and PD law, as `simulate` flies it, or serves it to a controller process. [`design`] is control design
//! on the plant's model (the LQR's linearisation and gains, on the host).
#![forbid(unsafe_code)]

pub mod closed_loop;
pub use laws::design;
pub use plant;
