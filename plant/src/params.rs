//! Table 1 of the paper, in SI units, every value overridable from a scenario's `[plant]` table
//! by its docs/model.md name.
use serde::{Deserialize, Serialize};

/// Physical parameters of the formation, the orbit and the reels.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Params {
    /// Mass of each satellite m [kg].
    pub m: f64,
    /// Orbit radius of the centroid R [m].
    #[serde(rename = "R")]
    pub orbit_radius: f64,
    /// Earth's gravitational parameter mu [m^3/s^2].
    pub mu: f64,
    /// Spin rate of the reference triangle omega0 [rad/s] (Eq. 62; not the orbital rate).
    pub omega0: f64,
    /// Young's modulus of the tethers E [Pa].
    #[serde(rename = "E")]
    pub youngs_modulus: f64,
    /// Cross-section of the tethers A [m^2].
    #[serde(rename = "A")]
    pub area: f64,
    /// Reel drum diameter Dr [m].
    #[serde(rename = "Dr")]
    pub drum: f64,
    /// Armature resistance Ra [Ohm].
    #[serde(rename = "Ra")]
    pub armature_resistance: f64,
    /// Back-EMF constant ke [V s/rad].
    pub ke: f64,
    /// Torque constant km [N m/A].
    pub km: f64,
    /// Reel inertia J [kg m^2].
    #[serde(rename = "J")]
    pub inertia: f64,
    /// Deployment rate of the reference a [m/s].
    pub a: f64,
    /// Initial tether length of the reference l0 [m].
    pub l0: f64,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            m: 50.0,
            orbit_radius: 7378e3,
            mu: 3.98603e14,
            omega0: 0.003,
            youngs_modulus: 1.528e9,
            area: 1.963e-7,
            drum: 0.05,
            armature_resistance: 0.062,
            ke: 0.275,
            km: 0.275,
            inertia: 0.1,
            a: 1.0,
            l0: 1.0,
        }
    }
}

impl Params {
    /// Orbital rate n = sqrt(mu / R^3) [rad/s], in f64, never rounded.
    pub fn orbital_rate(&self) -> f64 {
        (self.mu / (self.orbit_radius * self.orbit_radius * self.orbit_radius)).sqrt()
    }

    /// Tether axial stiffness EA [N].
    pub fn ea(&self) -> f64 {
        self.youngs_modulus * self.area
    }

    /// Reel motor time constant Tm = Ra J / (ke km) [s] (Eq. 3).
    pub fn motor_time_constant(&self) -> f64 {
        self.armature_resistance * self.inertia / (self.ke * self.km)
    }

    /// The parameters by their docs/model.md names, in declaration order, for validation messages.
    pub fn named(&self) -> [(&'static str, f64); 13] {
        [
            ("m", self.m),
            ("R", self.orbit_radius),
            ("mu", self.mu),
            ("omega0", self.omega0),
            ("E", self.youngs_modulus),
            ("A", self.area),
            ("Dr", self.drum),
            ("Ra", self.armature_resistance),
            ("ke", self.ke),
            ("km", self.km),
            ("J", self.inertia),
            ("a", self.a),
            ("l0", self.l0),
        ]
    }

    /// Names of the parameters that must be strictly positive (all but omega0 and a, which may
    /// be zero or negative: a spin-less or retrieving reference).
    pub fn must_be_positive(name: &str) -> bool {
        !matches!(name, "omega0" | "a")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_equal_table_1_and_model_md() {
        let p = Params::default();
        assert_eq!(p.m, 50.0);
        assert_eq!(p.orbit_radius, 7_378_000.0);
        assert_eq!(p.mu, 3.98603e14);
        assert_eq!(p.omega0, 0.003);
        assert_eq!(p.youngs_modulus, 1.528e9);
        assert_eq!(p.area, 1.963e-7);
        assert_eq!(p.drum, 0.05);
        assert_eq!(p.armature_resistance, 0.062);
        assert_eq!(p.ke, 0.275);
        assert_eq!(p.km, 0.275);
        assert_eq!(p.inertia, 0.1);
        assert_eq!((p.a, p.l0), (1.0, 1.0));
        // docs/model.md's derived values.
        assert!((p.orbital_rate() - 9.9623616932e-4).abs() < 1e-13);
        assert!((p.ea() - 299.9464).abs() < 1e-9);
        assert!((p.motor_time_constant() - 0.0819834711).abs() < 1e-10);
    }

    #[test]
    fn an_empty_plant_table_gives_the_defaults_and_names_are_model_md_names() {
        let p: Params = toml::from_str("").unwrap();
        assert_eq!(p, Params::default());
        let p: Params = toml::from_str("R = 7000e3\nE = 2e9\nDr = 0.1").unwrap();
        assert_eq!(p.orbit_radius, 7e6);
        assert_eq!(p.youngs_modulus, 2e9);
        assert_eq!(p.drum, 0.1);
        assert!(toml::from_str::<Params>("r = 1.0").is_err());
    }
}
