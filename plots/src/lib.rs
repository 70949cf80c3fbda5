//! Every ttfs figure's drawing, one PNG each (plotters' bitmap backend; the font ships in the
//! workspace's `assets/`, DejaVu Sans Mono, its licence beside it, so no system font or
//! library is needed). Callers pass the data; nothing here knows a trace, a campaign or a
//! training run.
//!
//! - [`style`]: the font, the one colour table ([`COLORS`], [`color`]), the error type.
//! - [`axis`]: axis ranges and tick labels.
//! - [`lines`]: named series on shared axes, linear or log (the training curves, `trainer
//!   eval`'s Figs. 4-8).
//! - [`timeseries`]: panels of time series over one time axis (`sil run`'s figures).
//! - [`latency`]: latency histograms and the latency over a run (`sil run`'s timing figure).
//! - [`distribution`]: a figure's CDF per arm, and its scatter against a parameter (campaign
//!   reports).
//! - [`pareto`]: the Pareto plots of a campaign's arms and of `campaign tune`'s gains.
#![forbid(unsafe_code)]

pub mod axis;
pub mod distribution;
pub mod latency;
pub mod lines;
pub mod pareto;
pub mod style;
pub mod timeseries;

pub use plotters::style::RGBColor;
pub use style::{color, register_font, DynErr, COLORS, FONT};
