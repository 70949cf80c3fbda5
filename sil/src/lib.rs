//! The software-in-the-loop launcher behind the `sil` binary.
//!
//! - [`launcher`]: starts `plant-sim serve` and `controller run` with a fresh prefix,
//!   supervises them, restarts a controller that died;
//! - [`outputs`]: summary.json, timing.json, report.md;
//! - [`record`]: summary.json and controller-host.json, typed;
//! - [`run`]: what a run is, as the launcher and the outputs both name it;
//! - [`plots`]: the PNG plots;
//! - [`stats`]: latency order statistics and histograms;
//! - [`os`]: scheduling, affinity, signals and run conditions.
pub mod launcher;
pub mod os;
pub mod outputs;
pub mod plots;
pub mod record;
pub mod run;
pub mod stats;
