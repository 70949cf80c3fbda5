//! What a controller is configured with before its first step, as it crosses a process or a
//! board boundary: everything of a controller setup (`controller::setup::Setup`, the run
//! folder's `controller-setup.toml`) that the control core needs (the policies apart: they come
//! as files).
//!
//! `Setup` converts to it in one place (`Setup::message`) and the control core is configured
//! from it in one place (`controller::core::configure`), on the host and on the PIL firmware,
//! which receives it over the link at start ([`crate::frame::Request::Configure`]) and answers
//! a refused value with its key in the report ([`crate::frame::Report::config_error`]).
//!
//! The values are in the core's units, as the setup file holds them; postcard carries every
//! `f64` bit for bit. [`VERSION`] names the meaning of the fields: a receiver refuses another.
use serde::{Deserialize, Serialize};

use crate::estimator::EstimatorSettings;

/// The version of [`ControllerConfig`] this build speaks: raised whenever a field is added or
/// its meaning changes.
pub const VERSION: u16 = 1;

/// Everything the control core is configured with before its first step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ControllerConfig {
    /// [`VERSION`] of the sender.
    pub version: u16,
    /// What the controller computes.
    pub mode: Mode,
    /// The PD gains.
    pub gains: Gains,
    /// The deployment reference.
    pub reference: Reference,
    /// The navigation filter's settings, when the controller flies on its estimate.
    pub estimator: Option<EstimatorSettings>,
    /// The fault detector, when on.
    pub fault_detection: Option<FaultDetection>,
}

/// What the controller computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Mode {
    /// PD, plus the learned terms once policies are activated.
    Pd,
    /// Every command zero: the open-loop plant.
    None,
}

/// The PD gains: reels (kp1 [V/m], kd1 [V s/m]) and thrusters (kp2 [1/s^2], kd2 [1/s]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Gains {
    pub kp1: f64,
    pub kd1: f64,
    pub kp2: f64,
    pub kd2: f64,
}

/// The deployment reference: initial tether length l0 [m], deployment rate a [m/s], spin rate
/// of the reference triangle omega0 [rad/s].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reference {
    pub l0: f64,
    pub a: f64,
    pub omega0: f64,
}

/// The fault detector's part of a [`ControllerConfig`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultDetection {
    /// The nominal model the detector's residuals are computed on.
    pub model: EstimatorSettings,
    /// What a lost thruster's command asks of its satellite's tethers once detected.
    pub reallocation: Reallocation,
    /// The plant carries a latch valve per thrust axis: after a thrust detection the
    /// controller closes the failing axis's valve.
    pub latch_valves: bool,
    /// After a thrust detection the formation rides the common disturbance along the lost
    /// axis.
    pub ride: bool,
}

/// How much of a lost axis's PD command the tethers take over.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Reallocation {
    /// The share of PD's command asked of the tethers, in [0, 1] (0: off).
    pub gain: f64,
    /// The largest shift of a tether's reference length, in [0, 2] [m].
    pub max_shift: f64,
}
