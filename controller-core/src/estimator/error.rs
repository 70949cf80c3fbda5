//! Why a filter could not be built from its settings.
use crate::math::Real;

/// Why a filter could not be built from its settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum EstimatorError {
    /// A setting outside what makes a filter.
    Invalid {
        /// Its name ([`msgs::estimator::FIELDS`]).
        field: &'static str,
        value: Real,
        /// What is allowed.
        allowed: &'static str,
    },
    /// The Riccati iteration of one filter did not settle.
    NoSteadyState {
        /// "satellite" or "tether".
        filter: &'static str,
        iterations: u32,
    },
}

impl core::fmt::Display for EstimatorError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            EstimatorError::Invalid {
                field,
                value,
                allowed,
            } => write!(
                f,
                "estimator setting `{field}` = {value} is not allowed: {allowed}"
            ),
            EstimatorError::NoSteadyState { filter, iterations } => write!(
                f,
                "the {filter} filter's gains did not settle (Riccati iteration {iterations}); \
                 its noise settings are too far apart (bring the process noise and the \
                 measurement noise within a few orders of magnitude of each other)"
            ),
        }
    }
}

impl core::error::Error for EstimatorError {}
