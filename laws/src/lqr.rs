//! The LQR arm ([`LqrArm`]): its Bryson values, and its flight table designed once per
//! distinct design input on the scenario's nominal model and kept for the process.
use std::sync::Mutex;

use controller::core::lqr::{LqrSchedule, DEPLOYMENT_TABLE_POINTS};
use controller::Gains;

use super::ScheduleRefused;
use crate::design::lqr::{
    deployment_grid, flight_schedule, schedule, Design, DesignError, Reels, TensionModel, Weights,
};
use plant::params::Params;

/// The LQR arm: the thrusts of the LQR designed on the scenario's nominal model
/// (`plant_sim::design::lqr`, docs/model.md "The LQR arm"), with Bryson's values `position`
/// [m] and `velocity` [m/s] and the rest of [`Weights::LIMITS`], PD's reel law closed inside
/// the design model ([`Reels::Pd`], the scenario's gains), the tension on its taut side, over
/// the deployment's grid, in place of PD's thrusts.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LqrArm {
    /// Bryson's largest acceptable position deviation per axis [m].
    pub position: f64,
    /// Bryson's largest acceptable velocity deviation per axis [m/s].
    pub velocity: f64,
}

/// The flight tables designed so far, by their design's inputs: a campaign flies one design
/// on every sample, so each is designed once and lives as long as the process (the core takes
/// a `&'static` table, as it would a table in flash).
type DesignKey = (Vec<u64>, [u64; 2]);
static DESIGNED: Mutex<Vec<(DesignKey, &'static LqrSchedule<DEPLOYMENT_TABLE_POINTS>)>> =
    Mutex::new(Vec::new());

impl LqrArm {
    /// The weights of this arm's design.
    pub fn weights(&self) -> Weights {
        Weights {
            position: self.position,
            velocity: self.velocity,
            ..Weights::LIMITS
        }
    }

    /// Checked: both values finite and > 0.
    pub fn checked(position: f64, velocity: f64) -> Result<LqrArm, ScheduleRefused> {
        for (name, value, unit) in [("position", position, "m"), ("velocity", velocity, "m/s")] {
            if !(value.is_finite() && value > 0.0) {
                return Err(ScheduleRefused {
                    name,
                    value,
                    allowed: format!(
                        "must be finite and > 0 [{unit}] (Bryson's largest acceptable \
                         deviation: smaller is stiffer)"
                    ),
                });
            }
        }
        Ok(LqrArm { position, velocity })
    }

    /// The flight table designed for a scenario's PD `gains`, on its `nominal` model
    /// (`Scenario::nominal`, what the flight computer knows, not the sample's dispersed plant)
    /// and its control period `dt` [s]. Designed once per distinct input and kept.
    pub fn table(
        &self,
        gains: &Gains,
        nominal: &Params,
        dt: f64,
    ) -> Result<&'static LqrSchedule<DEPLOYMENT_TABLE_POINTS>, LqrDesignError> {
        let design = Design {
            weights: self.weights(),
            tension: TensionModel::Taut,
            reels: Reels::Pd(*gains),
        };
        let p = nominal;
        let key: DesignKey = (
            [
                p.m,
                p.orbit_radius,
                p.mu,
                p.omega0,
                p.youngs_modulus,
                p.area,
                p.drum,
                p.armature_resistance,
                p.ke,
                p.km,
                p.inertia,
                p.a,
                p.l0,
                dt,
                gains.kp1,
                gains.kd1,
                gains.kp2,
                gains.kd2,
            ]
            .iter()
            .map(|v| v.to_bits())
            .collect(),
            [self.position.to_bits(), self.velocity.to_bits()],
        );
        let mut designed = DESIGNED.lock().unwrap_or_else(|e| e.into_inner());
        if let Some((_, t)) = designed.iter().find(|(k, _)| *k == key) {
            return Ok(t);
        }
        let failed = |error| LqrDesignError { arm: *self, error };
        let points = schedule(p, &design, &deployment_grid(), dt).map_err(failed)?;
        let table = flight_schedule::<DEPLOYMENT_TABLE_POINTS>(&points).map_err(failed)?;
        let table: &'static LqrSchedule<DEPLOYMENT_TABLE_POINTS> = Box::leak(Box::new(table));
        designed.push((key, table));
        Ok(table)
    }

    /// `LQR, Bryson position 0.02 m, velocity 0.05 m/s`.
    pub fn label(&self) -> String {
        format!(
            "LQR, Bryson position {} m, velocity {} m/s",
            self.position, self.velocity
        )
    }
}

/// Why the LQR arm's flight table could not be designed for a scenario.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LqrDesignError {
    /// The arm whose design failed.
    pub arm: LqrArm,
    pub error: DesignError,
}

impl std::fmt::Display for LqrDesignError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "the LQR design ({}) failed: {}",
            self.arm.label(),
            self.error
        )
    }
}

impl std::error::Error for LqrDesignError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.error)
    }
}
