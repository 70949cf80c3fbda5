//! What closes the loop around the plant: the scenario (TOML, validation, initial state), the
//! closed loop's one period that every run flies ([`period`]), the in-process runner beside
//! the control core ([`runner`], as `plant-sim simulate` flies it),
//! the trace and `timing.csv` (writers and readers), the run log (`run.mcap` and the live
//! Foxglove view, [`runlog`]), the report (the paper's figures), the `[pass]` judge ([`pass`]),
//! and `serve` (feature `sil`): the plant as a SIL process over the transport of `msgs::ipc`,
//! with the record it leaves (`record`, plant.json).

pub use laws as control;
pub mod pass;
pub mod period;
pub mod policies;
#[cfg(feature = "sil")]
pub mod record;
pub mod report;
pub mod runlog;
pub mod runner;
pub use scenario;
pub mod sensors;
#[cfg(feature = "sil")]
pub mod serve;
pub mod timing;
pub mod trace;
