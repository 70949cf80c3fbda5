//! The control core configured from a [`msgs::config::ControllerConfig`]: the one reading of a
//! controller's configuration, on the host (`controller::setup::Setup` converts to the message
//! and configures its core here) and on the PIL firmware (which receives the message over the
//! link). Every value is checked here, and a refusal names its key as the setup file spells it
//! (`gains.kd2`, `fault_detection.reallocation.gain`).
//!
//! No heap: the navigation filter's gains are solved into the returned value.
use msgs::config::{self as wire, ControllerConfig as Message, VERSION};

use crate::estimator::{EstimatorConfig, EstimatorError};
use crate::faults::FaultDetectorConfig;
use crate::pd::Gains;
use crate::reallocation::Reallocation;
use crate::reference::ReferenceParams;
use crate::{Controller, ControllerConfig, Mode};

/// A checked configuration: the control core's and its fault detector's.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Configured {
    /// Mode, gains, reference and the navigation filter (its gains solved).
    pub core: ControllerConfig,
    /// The fault detector, when on.
    pub fault_detector: Option<FaultDetectorConfig>,
}

impl Configured {
    /// A fresh control core of this configuration, for policies of up to `TP` (tether) and `SP`
    /// (satellite) parameters: PD only until one is activated, its monitor and envelope at
    /// their defaults.
    pub fn controller<const TP: usize, const SP: usize>(&self) -> Controller<TP, SP> {
        let mut c = Controller::with_capacity(self.core);
        c.set_fault_detector(self.fault_detector);
        c
    }
}

/// Why a configuration was refused.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ConfigError {
    /// The message speaks another [`VERSION`].
    Version { version: u16 },
    /// A value out of its range: its key, the value and what it must be.
    Value {
        key: &'static str,
        value: f64,
        allowed: &'static str,
    },
    /// The navigation filter (`estimator`) cannot be built.
    Estimator {
        key: &'static str,
        error: EstimatorError,
    },
}

impl core::fmt::Display for ConfigError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            ConfigError::Version { version } => write!(
                f,
                "configuration version {version} is not version {VERSION}, which this \
                 controller takes; build both sides from one checkout"
            ),
            ConfigError::Value {
                key,
                value,
                allowed,
            } => write!(f, "{key} = {value} is not allowed: it {allowed}"),
            ConfigError::Estimator { key, error } => write!(f, "{key}: {error}"),
        }
    }
}

impl core::error::Error for ConfigError {}

/// Checks `m` and configures the core from it: the version this build speaks, the gains and
/// the reference finite, the filter buildable, the reallocation a share in [0, 1] and a shift
/// in [0, 2] m.
pub fn configure(m: &Message) -> Result<Configured, ConfigError> {
    if m.version != VERSION {
        return Err(ConfigError::Version { version: m.version });
    }
    let (g, r) = (&m.gains, &m.reference);
    for (key, value) in [
        ("gains.kp1", g.kp1),
        ("gains.kd1", g.kd1),
        ("gains.kp2", g.kp2),
        ("gains.kd2", g.kd2),
        ("reference.l0", r.l0),
        ("reference.a", r.a),
        ("reference.omega0", r.omega0),
    ] {
        if !value.is_finite() {
            return Err(ConfigError::Value {
                key,
                value,
                allowed: "must be finite",
            });
        }
    }
    let estimator = m
        .estimator
        .map(EstimatorConfig::new)
        .transpose()
        .map_err(|error| ConfigError::Estimator {
            key: "estimator",
            error,
        })?;
    if let Some(d) = &m.fault_detection {
        let re = &d.reallocation;
        for (key, value, hi, allowed) in [
            (
                "fault_detection.reallocation.gain",
                re.gain,
                1.0,
                "must be a share within [0, 1]",
            ),
            (
                "fault_detection.reallocation.max_shift",
                re.max_shift,
                2.0,
                "must be a length within [0, 2] m",
            ),
        ] {
            if !(value.is_finite() && (0.0..=hi).contains(&value)) {
                return Err(ConfigError::Value {
                    key,
                    value,
                    allowed,
                });
            }
        }
    }
    Ok(Configured {
        core: ControllerConfig {
            mode: match m.mode {
                wire::Mode::Pd => Mode::Pd,
                wire::Mode::None => Mode::None,
            },
            gains: Gains {
                kp1: g.kp1,
                kd1: g.kd1,
                kp2: g.kp2,
                kd2: g.kd2,
            },
            reference: ReferenceParams {
                l0: r.l0,
                a: r.a,
                omega0: r.omega0,
            },
            estimator,
        },
        fault_detector: m.fault_detection.as_ref().map(fault_detector),
    })
}

/// The fault detector of `d`: the default thresholds on its nominal model, with its
/// reallocation, latch valves and ride.
pub fn fault_detector(d: &wire::FaultDetection) -> FaultDetectorConfig {
    let mut c = FaultDetectorConfig::from_model(&d.model);
    c.reallocation = Reallocation {
        gain: d.reallocation.gain,
        max_shift: d.reallocation.max_shift,
    };
    c.latch_valves = d.latch_valves;
    c.ride = d.ride;
    c
}
