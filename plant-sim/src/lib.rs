//! The ttfs plant: the nonlinear dynamics of a triangular tethered formation in the orbit frame
//! (MODEL.md), its scenarios, its trace and its report.
//!
//! `params`, `dynamics` and `integrate` know nothing of the controller. `scenario`, `report` and
//! `sim` put the plant beside the control core's reference and PD law, as `simulate` flies it.
#![forbid(unsafe_code)]

pub mod dynamics;
pub mod integrate;
pub mod params;
pub mod report;
pub mod scenario;
#[cfg(feature = "sil")]
pub mod serve;
pub mod sim;
pub mod timing;
pub mod trace;

pub use dynamics::{Input, Plant, Switches};
pub use params::Params;
pub use report::Report;
pub use scenario::{Scenario, ScenarioError};
pub use sim::{report_of, run_in_process, Recorder, RunError, Simulation};
