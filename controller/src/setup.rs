//! What a controller process flies, as one typed file: the contract between whoever starts a
//! controller (`sil run`, the PIL bridge, a user by hand) and the controller itself.
//!
//! `sil run` writes the scenario's [`Setup`] into the run folder
//! ([`msgs::folder::run::CONTROLLER_SETUP`]) and starts `controller run --setup FILE` (and
//! `pil-bridge run --setup FILE`) on it; the in-process runs (`plant-sim simulate`, campaigns,
//! the trainer) build their controller from the same [`Setup`] ([`Setup::controller`]). So there is one reading of a scenario's controller
//! settings, and the file in the run folder says what flew. A setup configures its core through
//! its [`Setup::message`] (`controller::configure`), which is also what the PIL bridge sends
//! the firmware at start.
//!
//! The file is TOML: every number in the shortest form that reads back to the same `f64` (an
//! infinite limit is `inf`), each table's keys checked (an unknown key is refused, naming it).
use std::fmt;
use std::path::{Path, PathBuf};

use msgs::estimator::EstimatorSettings;
use msgs::folder::run::CONTROLLER_SETUP;
use serde::{Deserialize, Serialize};

use crate::configure::{configure, ConfigError, Configured};
use crate::core::faults::FaultDetectorConfig;
use crate::core::reallocation::Reallocation;
use crate::{Controller, ControllerConfig, Gains, Mode, ReferenceParams};

/// Everything a controller is configured with before its first step (the policies apart: they
/// come as files, checked against the trusted key, and may be swapped in flight).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Setup {
    /// `pd` (PD, plus the learned terms once policies are loaded) or `none` (every command 0).
    pub mode: Mode,
    /// The PD gains.
    pub gains: Gains,
    /// The deployment reference.
    pub reference: ReferenceParams,
    /// The navigation filter's settings, when the controller flies on its estimate.
    pub estimator: Option<EstimatorSettings>,
    /// The fault detector, when on.
    pub fault_detection: Option<FaultDetection>,
}

/// The fault detector's part of a [`Setup`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FaultDetection {
    /// The nominal model the detector's residuals are computed on.
    pub model: EstimatorSettings,
    /// What a lost thruster's command asks of its satellite's tethers once detected.
    pub reallocation: Reallocation,
    /// The plant carries a latch valve per thrust axis (`[actuators] latch_valves`): after a
    /// thrust detection the controller closes the failing axis's valve, which isolates a
    /// stuck thruster. Off when not given.
    #[serde(default)]
    pub latch_valves: bool,
    /// After a thrust detection the formation rides the common disturbance along the lost
    /// axis (`[fault_detection] ride`). Off when not given.
    #[serde(default)]
    pub ride: bool,
}

impl Default for Setup {
    /// The paper's controller: PD with Table 1's gains and reference, no filter, no detector.
    fn default() -> Self {
        Setup {
            mode: Mode::Pd,
            gains: Gains::default(),
            reference: ReferenceParams::default(),
            estimator: None,
            fault_detection: None,
        }
    }
}

/// Why a setup was refused.
#[derive(Debug)]
pub enum SetupError {
    /// The file could not be read.
    Read(msgs::file::ReadError),
    /// The file is not a setup: TOML's own message, with the line and the key.
    Parse { path: PathBuf, message: String },
    /// A value is out of its range (its key, e.g. `gains.kp1`, and what it must be), or the
    /// navigation filter (`estimator`) cannot be built.
    Config(ConfigError),
    /// The file could not be written.
    Write {
        path: PathBuf,
        error: std::io::Error,
    },
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetupError::Read(e) => write!(f, "{e}"),
            SetupError::Parse { path, message } => write!(
                f,
                "{} is not a controller setup: {}; `sil run` writes one as {CONTROLLER_SETUP} in its \
                 run folder, start from that",
                path.display(),
                message.trim_end()
            ),
            SetupError::Config(e) => write!(f, "setup {e}"),
            SetupError::Write { path, error } => {
                write!(f, "cannot write {}: {error}", path.display())
            }
        }
    }
}

impl std::error::Error for SetupError {}

impl Setup {
    /// The setup in `path`, checked ([`Setup::check`]).
    pub fn read(path: &Path) -> Result<Setup, SetupError> {
        let text = msgs::file::read_bounded_text(path, msgs::file::MAX_TEXT_LEN)
            .map_err(SetupError::Read)?;
        let setup: Setup = toml::from_str(&text).map_err(|e| SetupError::Parse {
            path: path.to_path_buf(),
            message: e.to_string(),
        })?;
        setup.check()?;
        Ok(setup)
    }

    /// The setup as TOML text: it reads back ([`Setup::read`]) to the same bits.
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("a setup of numbers and tables is always TOML")
    }

    /// Writes the setup to `path` whole (a temporary file renamed into place).
    pub fn write(&self, path: &Path) -> Result<(), SetupError> {
        msgs::file::write_atomic(path, self.to_toml().as_bytes()).map_err(|error| {
            SetupError::Write {
                path: path.to_path_buf(),
                error,
            }
        })
    }

    /// Every value in its range: the gains and the reference finite, the filter buildable, the
    /// reallocation a share in [0, 1] and a shift in [0, 2] m ([`configure`]).
    pub fn check(&self) -> Result<(), SetupError> {
        self.configured().map(drop)
    }

    /// What the control core is configured with, as it crosses a process or a board boundary
    /// (the PIL firmware receives it over the link): the one conversion of a setup.
    pub fn message(&self) -> msgs::config::ControllerConfig {
        let (g, r) = (&self.gains, &self.reference);
        msgs::config::ControllerConfig {
            version: msgs::config::VERSION,
            mode: match self.mode {
                Mode::Pd => msgs::config::Mode::Pd,
                Mode::None => msgs::config::Mode::None,
            },
            gains: msgs::config::Gains {
                kp1: g.kp1,
                kd1: g.kd1,
                kp2: g.kp2,
                kd2: g.kd2,
            },
            reference: msgs::config::Reference {
                l0: r.l0,
                a: r.a,
                omega0: r.omega0,
            },
            estimator: self.estimator,
            fault_detection: self.fault_detection.map(|d| msgs::config::FaultDetection {
                model: d.model,
                reallocation: msgs::config::Reallocation {
                    gain: d.reallocation.gain,
                    max_shift: d.reallocation.max_shift,
                },
                latch_valves: d.latch_valves,
                ride: d.ride,
            }),
        }
    }

    /// The setup checked and configured ([`configure`] of [`Setup::message`]).
    pub fn configured(&self) -> Result<Configured, SetupError> {
        configure(&self.message()).map_err(SetupError::Config)
    }

    /// The control core's configuration (the policies and the monitor apart).
    pub fn config(&self) -> Result<ControllerConfig, SetupError> {
        self.configured().map(|c| c.core)
    }

    /// The fault detector's configuration, when the detector is on.
    pub fn fault_detector(&self) -> Option<FaultDetectorConfig> {
        self.message()
            .fault_detection
            .as_ref()
            .map(crate::configure::fault_detector)
    }

    /// The control core this setup flies: PD only until policies are activated, with its
    /// navigation filter and fault detector.
    pub fn controller(&self) -> Result<Controller, SetupError> {
        self.configured().map(|c| c.controller())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn settings() -> EstimatorSettings {
        EstimatorSettings {
            dt: 0.01,
            mass: 50.0,
            ea: 1.528e6,
            orbital_rate: 0.0011,
            motor_time_constant: 0.1 / 3.0,
            voltage_gain: 0.73,
            max_thrust: f64::INFINITY,
            max_voltage: 12.0,
            position_noise: 0.01,
            velocity_noise: 0.001,
            length_noise: 0.001,
            length_rate_noise: 0.0001,
            satellite_accel_noise: 1e-3,
            satellite_disturbance_walk: 0.1,
            tether_accel_noise: 1e-3,
            tether_disturbance_walk: 0.1,
        }
    }

    fn full() -> Setup {
        Setup {
            mode: Mode::Pd,
            gains: Gains {
                kp1: 7.1,
                kd1: 1.0 / 3.0,
                kp2: 1e-7,
                kd2: 2.0,
            },
            reference: ReferenceParams {
                l0: 1.0,
                a: 0.1 + 0.2,
                omega0: 0.003,
            },
            estimator: Some(settings()),
            fault_detection: Some(FaultDetection {
                model: settings(),
                reallocation: Reallocation {
                    gain: 0.25,
                    max_shift: 0.6,
                },
                latch_valves: true,
                ride: false,
            }),
        }
    }

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("ttfs-setup-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn a_setup_reads_back_bit_for_bit_with_an_infinite_limit() {
        let d = dir("round-trip");
        let p = d.join(CONTROLLER_SETUP);
        for s in [full(), Setup::default()] {
            s.write(&p).unwrap();
            let back = Setup::read(&p).unwrap();
            // PartialEq on f64 would take 0.0 for -0.0; the text form must keep every bit.
            assert_eq!(format!("{back:?}"), format!("{s:?}"));
            assert_eq!(back.to_toml(), s.to_toml());
        }
        assert!(
            full().to_toml().contains("max_thrust = inf"),
            "{}",
            full().to_toml()
        );
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_bad_setup_is_refused_naming_the_key() {
        let d = dir("bad");
        let p = d.join(CONTROLLER_SETUP);
        let refused = |text: String| {
            std::fs::write(&p, text).unwrap();
            Setup::read(&p).unwrap_err().to_string()
        };
        let good = full().to_toml();
        let e = refused(good.replace("kp1 = ", "kp9 = "));
        assert!(
            e.contains("kp9") && e.contains("not a controller setup"),
            "{e}"
        );
        let e = refused(good.replace("mode = \"pd\"", "mode = \"lqr\""));
        assert!(e.contains("lqr"), "{e}");
        let e = refused(good.replacen("kd2 = 2.0", "kd2 = nan", 1));
        assert_eq!(e, "setup gains.kd2 = NaN is not allowed: it must be finite");
        let e = refused(good.replace("gain = 0.25", "gain = 1.5"));
        assert_eq!(
            e,
            "setup fault_detection.reallocation.gain = 1.5 is not allowed: it must be a share \
             within [0, 1]"
        );
        let e = refused(good.replacen("dt = 0.01", "dt = -0.01", 1));
        assert!(e.starts_with("setup estimator: "), "{e}");
        let e = Setup::read(&d.join("missing.toml"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("missing.toml"), "{e}");
        let _ = std::fs::remove_dir_all(&d);
    }

    #[test]
    fn a_setup_configures_its_core_through_its_message() {
        let s = full();
        let c = s.configured().unwrap();
        assert_eq!(c.core.mode, s.mode);
        assert_eq!(format!("{:?}", c.core.gains), format!("{:?}", s.gains));
        assert_eq!(c.core.reference, s.reference);
        assert_eq!(c.core.estimator.map(|e| *e.settings()), s.estimator);
        let d = c.fault_detector.unwrap();
        assert_eq!(d.model, settings());
        assert_eq!(d.reallocation, s.fault_detection.unwrap().reallocation);
        assert!(d.latch_valves && !d.ride);
        assert_eq!(Some(d), s.fault_detector());
        let open = Setup {
            mode: Mode::None,
            fault_detection: None,
            estimator: None,
            ..full()
        };
        let c = open.configured().unwrap();
        assert_eq!(c.core.mode, Mode::None);
        assert!(c.core.estimator.is_none() && c.fault_detector.is_none());
        // A message of another version is refused, saying what to do.
        let mut m = s.message();
        assert_eq!(m.version, msgs::config::VERSION);
        m.version += 1;
        let e = configure(&m).unwrap_err().to_string();
        assert!(
            e.starts_with(&format!(
                "configuration version {} is not version",
                m.version
            )) && e.ends_with("build both sides from one checkout"),
            "{e}"
        );
    }
}
