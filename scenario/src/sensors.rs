//! The `[sensors]` table: the noise on the state the controller sees (`plant_sim`'s sensors
//! draw it).
use msgs::layout;

/// The `[sensors]` table: standard deviations of the noise on what the controller sees.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorNoise {
    /// On every position component x1..y3 [m].
    pub position_noise: f64,
    /// On every velocity component vx1..vy3 [m/s].
    pub velocity_noise: f64,
    /// On every natural tether length l12, l23, l13 [m].
    pub length_noise: f64,
    /// On every reel speed l12dot.. [m/s].
    pub length_rate_noise: f64,
    /// Seed of the noise streams.
    pub seed: u64,
}

impl SensorNoise {
    /// True when every standard deviation is zero: the controller sees the truth.
    pub fn is_off(&self) -> bool {
        self.groups().iter().all(|&(_, _, sd)| sd == 0.0)
    }

    /// (first index in the state vector, count, standard deviation) per quantity.
    pub fn groups(&self) -> [(usize, usize, f64); 4] {
        [
            (layout::POSITION, 6, self.position_noise),
            (layout::VELOCITY, 6, self.velocity_noise),
            (layout::LENGTH, 3, self.length_noise),
            (layout::REEL_SPEED, 3, self.length_rate_noise),
        ]
    }
}
