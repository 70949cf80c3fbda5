//! The plant: Table 1's parameters, the dynamics (Eqs. 1, 2, 6 and the disturbances, pure
//! functions of state, command and time), RK4 with a zero-order hold, and [`Simulation`],
//! the plant of one scenario stepped one control period at a time. Nothing here knows the
//! controller, nor the scenario file: plant-sim's scenario builds a [`Simulation`] from one.
//!
//! [`Simulation`]: simulation::Simulation
#![forbid(unsafe_code)]

pub mod actuators;
pub mod dynamics;
pub mod faults;
pub mod integrate;
pub mod lanes;
pub mod params;
pub mod real;
pub mod simulation;
pub mod trig;
