//! The ttfs plant: the nonlinear dynamics of a triangular tethered formation in the orbit frame
//! (MODEL.md), its scenarios, its trace and its report.
//!
//! [`plant`] (params, dynamics, integration, [`Simulation`]) knows nothing of the controller.
//! [`closed_loop`] (scenario, the in-process runner, trace, `timing.csv`, report, serve) puts
//! the plant beside the control core's reference and PD law, as `simulate` flies it, or serves
//! it to a controller process. Each module is also reachable at the crate root, as before.
#![forbid(unsafe_code)]

pub mod closed_loop;
pub mod plant;

#[cfg(feature = "sil")]
pub use closed_loop::serve;
pub use closed_loop::{
    campaign, control, gain_search, policies, report, runner, scenario, sensors, timing, trace,
};
pub use plant::{actuators, dynamics, integrate, params, simulation};

pub use control::{ControlStep, FixedGain, InProcessController};
pub use dynamics::{Input, Plant, Switches};
pub use params::Params;
pub use report::Report;
pub use runner::{
    report_of, run_in_process, run_in_process_observed, Recorder, RunError, StepView,
};
pub use scenario::{Scenario, ScenarioError};
pub use simulation::Simulation;
