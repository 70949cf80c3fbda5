//! Scenario files (TOML): what to simulate, validated before anything runs.
//!
//! Every key is optional and takes the default of the paper's 100 s deployment. An unknown key,
//! a wrong array length, a non-finite or non-physical value is refused with a message that
//! names the key, the value and what is allowed.
use std::path::{Path, PathBuf};

use controller::core::estimator::EstimatorConfig;
use controller::{ControllerConfig, Gains, Mode, ReferenceParams};
use msgs::STATE_DIM;

use controller::core::faults::FaultDetectorConfig;
use laws::{FixedGain, ReelLaw, SatelliteBase, SatelliteLaw};
use plant::actuators::ActuatorLimits;
use plant::dynamics::{Plant, Switches};
use plant::faults::Fault;
use plant::params::Params;
use plant::simulation::{PlantSetup, Simulation};

mod error;
pub mod estimator;
mod initial;
mod model;
mod policy_table;
mod raw;
mod sensors;
mod validate;

pub use error::ScenarioError;
use initial::initial_state;
use policy_table::policies;
use raw::*;
pub use sensors::SensorNoise;
use validate::*;

/// A validated scenario.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    /// A short name for reports (the file stem when not given).
    pub name: String,
    /// Simulated time [s], a whole number of steps.
    pub duration: f64,
    /// Control period [s].
    pub dt: f64,
    /// duration / dt.
    pub steps: u64,
    /// Which control law runs.
    pub controller: Mode,
    /// Start of the steady-state figures [s].
    pub settle_time: f64,
    pub gains: Gains,
    pub switches: Switches,
    /// RK4 steps per control period.
    pub substeps: u32,
    pub params: Params,
    /// The nominal plant the flight computer knows (`[estimator.model]` over `[plant]`; a
    /// campaign's sample keeps the base's values there), whether or not the filter is on: the
    /// LQR is designed on it, and the reel law's feed-forward is computed from it.
    pub nominal: Params,
    /// The plant state at t = 0.
    pub initial: [f64; STATE_DIM],
    /// What a run must achieve to pass (`[pass]`); every criterion is optional.
    pub pass: PassCriteria,
    /// How a software-in-the-loop run handles faults (`[sil]`).
    pub sil: SilSettings,
    /// Which start policies fly (`[policies]`); by default the shipped ones.
    pub policies: ScenarioPolicies,
    /// Noise on the state the controller sees (`[sensors]`); none by default.
    pub sensors: SensorNoise,
    /// Saturation the plant applies to every command (`[actuators]`); none by default.
    pub actuators: ActuatorLimits,
    /// The control core's navigation filter (`[estimator]`); off (`None`) by default.
    pub estimator: Option<EstimatorConfig>,
    /// An actuator or sensor fault from a time on (`[faults]`); none by default.
    pub faults: Option<Fault>,
    /// The control core's fault detector (`[fault_detection]`), on by default, with the
    /// nominal model the navigation filter would take (`None`: off).
    pub fault_detection: Option<FaultDetectorConfig>,
}

/// Where one slot's start policy comes from (`[policies] tether = ..`, `satellite = ..`).
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub enum PolicySource {
    /// `"default"` (or no key): the shipped `policies/<role>.policy`, when it exists.
    #[default]
    Default,
    /// `"none"`: that level flies PD alone.
    None,
    /// A file (a relative path is taken from the scenario file's folder).
    File(PathBuf),
}

/// The `[policies]` table: what flies with the PD law, in `simulate` and `sil run` alike
/// (their `--tether-policy`, `--satellite-policy` and `--pd-only` flags override it).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ScenarioPolicies {
    pub tether: PolicySource,
    pub satellite: PolicySource,
    /// `reel_law = { kp = .., kd = .., feed_forward = .. }`: a tuned reel law flown on the
    /// reels in place of a tether policy (`tether` is then `None`); in-process runs only.
    pub reel_law: Option<ReelLaw>,
    /// `fixed_gain = { kp = .., kd = .. }`: a fixed extra satellite gain flown on the
    /// thrusters in place of a satellite policy (`satellite` is then `None`). In-process runs
    /// fly it (`plant-sim simulate`, campaigns, `trainer eval`); `sil run` refuses it.
    pub fixed_gain: Option<FixedGain>,
    /// `scheduled_gain = { .. }` or `lqr = { .. }`: a classical satellite law flown on the
    /// thrusters in place of a satellite policy, as `fixed_gain` is (at most one of the three).
    pub satellite_law: Option<SatelliteLaw>,
    /// `satellite_base = { scheduled_gain = { .. }, policy = "hash" }`: the scheduled gain a
    /// satellite policy was trained on top of, flown under that policy (and only that one,
    /// by its hash: `SatelliteBase::check`); in-process runs only.
    pub satellite_base: Option<SatelliteBase>,
    /// `trust = "keys/policy-signing.pub"`: the public key `sil run` gives its controller
    /// (`controller run --trust`), which then flies only policies signed by it (a relative
    /// path is taken from the scenario file's folder). In-process runs do not check
    /// signatures.
    pub trust: Option<PathBuf>,
}

/// The `[pass]` table: limits a run's figures must stay within. An absent key is not checked.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PassCriteria {
    /// Largest steady-state (t >= settle_time) satellite position error, any axis [m].
    pub max_position_error: Option<f64>,
    /// Largest steady-state tether length error |l - l_d| [m].
    pub max_tether_length_error: Option<f64>,
    /// Largest tension over the run [N].
    pub max_peak_tension: Option<f64>,
    /// Least the largest tension over the run may be [N]: a run whose tethers all stay slack
    /// (peak tension 0 N) fails it.
    pub min_peak_tension: Option<f64>,
    /// Most control periods without a timely command (SIL realtime).
    pub max_missed_commands: Option<u64>,
    /// Most steps flown on the plant's safe command (SIL).
    pub max_safe_mode_steps: Option<u64>,
}

impl PassCriteria {
    /// True when no criterion is set.
    pub fn is_empty(&self) -> bool {
        *self == PassCriteria::default()
    }
}

/// What the plant applies while the controller is silent.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafeCommand {
    /// Every voltage and thrust zero.
    Zero,
    /// The last command the controller sent.
    Hold,
}

/// The `[sil]` table: fault handling of a software-in-the-loop run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SilSettings {
    /// After this many consecutive control periods without a command the plant applies
    /// `safe_command` (realtime); before that it holds the last command.
    pub silent_periods: u64,
    /// What the plant applies while the controller is silent.
    pub safe_command: SafeCommand,
    /// How many times `sil` restarts a controller that died.
    pub max_restarts: u32,
    /// In lockstep, how long the plant waits for one command before it gives up [s].
    pub lockstep_timeout: f64,
}

impl Default for SilSettings {
    fn default() -> Self {
        SilSettings {
            silent_periods: 5,
            safe_command: SafeCommand::Zero,
            max_restarts: 3,
            lockstep_timeout: 10.0,
        }
    }
}

/// The deployment's `[pass]` table, as `scenarios/deployment.toml` writes it: the built-in
/// default is that file, pass criteria included. Other scenarios pass on what they say.
const DEFAULT_PASS: &str = "[pass]\nmax_position_error = 0.5\nmax_tether_length_error = 2.0\n\
    min_peak_tension = 0.01\nmax_safe_mode_steps = 0\n";

impl Default for Scenario {
    /// The paper's 100 s deployment with the default gains: the same as
    /// `scenarios/deployment.toml`.
    fn default() -> Self {
        Scenario::from_toml_str(DEFAULT_PASS, "<defaults>").expect("the defaults are valid")
    }
}

/// Largest control period a scenario may have [s].
pub const MAX_DT: f64 = 1.0;
/// Most control periods a scenario may have.
pub const MAX_STEPS: u64 = 10_000_000;
/// Why a run longer than [`MAX_STEPS`] control periods of `dt` is refused (the `duration`
/// key and sil's `--duration`).
fn too_many_steps(dt: f64) -> String {
    format!(
        "must be at most {MAX_STEPS} control periods, {} s at dt = {dt} s (a full trace of that \
         many steps is about 7 GB)",
        MAX_STEPS as f64 * dt
    )
}

/// The `dt` key (default the paper's 0.01 s): finite, > 0 and at most [`MAX_DT`].
fn control_period(dt: Option<f64>) -> Result<f64, ScenarioError> {
    let dt = finite_positive("dt", dt.unwrap_or(0.01), "s")?;
    if dt > MAX_DT {
        return Err(invalid(
            "dt",
            dt,
            &format!("must be at most {MAX_DT} s (the control period; 0.01 s is the paper's)"),
        ));
    }
    Ok(dt)
}

/// The control periods of `duration` [s] (the key `key`): a whole number of `dt`, at most
/// [`MAX_STEPS`].
fn whole_steps(key: &str, duration: f64, dt: f64) -> Result<u64, ScenarioError> {
    let steps_f = (duration / dt).round();
    if (steps_f * dt - duration).abs() > 1e-9 * duration.max(1.0) || steps_f < 1.0 {
        return Err(invalid(
            key,
            duration,
            &format!(
                "must be a whole number of control periods dt = {dt} s (e.g. {})",
                steps_f.max(1.0) * dt
            ),
        ));
    }
    if steps_f > MAX_STEPS as f64 {
        return Err(invalid(key, duration, &too_many_steps(dt)));
    }
    Ok(steps_f as u64)
}

/// The `controller` key: `"pd"` (the default) or `"none"`.
fn controller_mode(controller: Option<&str>) -> Result<Mode, ScenarioError> {
    match controller.unwrap_or("pd") {
        "pd" => Ok(Mode::Pd),
        "none" => Ok(Mode::None),
        other => Err(invalid(
            "controller",
            format!("\"{other}\""),
            "must be \"pd\" (PD baseline) or \"none\" (every command zero)",
        )),
    }
}

/// The `settle_time` key (default 10 s): finite and within the run.
fn settle_time(settle_time: Option<f64>, duration: f64) -> Result<f64, ScenarioError> {
    let settle_time = settle_time.unwrap_or(10.0);
    if !(settle_time.is_finite() && (0.0..=duration).contains(&settle_time)) {
        return Err(invalid(
            "settle_time",
            settle_time,
            &format!("must be finite and within [0, duration = {duration}] [s]"),
        ));
    }
    Ok(settle_time)
}

/// Largest scenario file read [bytes]: a scenario is a page of TOML.
pub const MAX_SCENARIO_LEN: u64 = 1 << 20;

/// Reads a scenario file with a bounded read (a device such as `/dev/zero` is refused, not read
/// without end).
fn read_bounded(path: &Path) -> Result<String, ScenarioError> {
    msgs::file::read_bounded_text(path, MAX_SCENARIO_LEN).map_err(|e| ScenarioError::Io {
        path: path.to_path_buf(),
        source: std::io::Error::other(format!("{e}; a scenario is a page of TOML")),
    })
}

impl Scenario {
    /// Reads and validates a scenario file.
    pub fn load(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = read_bounded(path)?;
        Scenario::from_toml_str_at(&text, path)
    }

    /// Parses and validates the text of a scenario that lives at `path` (which names it in
    /// messages, gives it its default name and the folder of its relative policy files).
    pub fn from_toml_str_at(text: &str, path: &Path) -> Result<Scenario, ScenarioError> {
        // A file that sets no key at all (an empty file) would silently fly the defaults with
        // every pass criterion unchecked.
        if toml::from_str::<toml::Table>(text).is_ok_and(|t| t.is_empty()) {
            return Err(ScenarioError::Parse {
                origin: path.display().to_string(),
                message: "it sets no key at all (empty file?); start from \
                          scenarios/deployment.toml, which writes out every default"
                    .to_string(),
            });
        }
        let mut s = Scenario::from_toml_str(text, &path.display().to_string())?;
        let dir = path.parent().unwrap_or(Path::new(""));
        for slot in [&mut s.policies.tether, &mut s.policies.satellite] {
            if let PolicySource::File(f) = slot {
                if f.is_relative() {
                    *f = dir.join(&*f);
                }
            }
        }
        if let Some(f) = &mut s.policies.trust {
            if f.is_relative() {
                *f = dir.join(&*f);
            }
        }
        if s.name.is_empty() {
            s.name = path
                .file_stem()
                .map(|n| n.to_string_lossy().into_owned())
                .unwrap_or_default();
        }
        Ok(s)
    }

    /// Parses and validates scenario text; `origin` names it in messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let raw: RawScenario = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            origin: origin.to_string(),
            message: e.to_string(),
        })?;
        let _ = raw.description;
        let dt = control_period(raw.dt)?;
        let duration = finite_positive("duration", raw.duration.unwrap_or(100.0), "s")?;
        let steps = whole_steps("duration", duration, dt)?;
        let controller = controller_mode(raw.controller.as_deref())?;
        let settle_time = settle_time(raw.settle_time, duration)?;
        let gains = model::gains(&raw.gains)?;
        let switches = model::switches(&raw.disturbances, &raw.model)?;
        let substeps = model::substeps(&raw.model)?;
        let params = model::plant(raw.plant)?;
        let initial = initial_state(&raw.initial, &params)?;
        let pass = pass_criteria(&raw.pass)?;
        let sil = sil_settings(&raw.sil)?;
        let policies = policies(&raw.policies)?;
        let sensors = sensor_noise(&raw.sensors)?;
        let actuators = actuator_limits(&raw.actuators)?;
        let nominal_plant = estimator::nominal_params(&raw.estimator, &params)?;
        let (nominal, estimator) =
            estimator::estimator(&raw.estimator, dt, &params, &switches, &sensors, &actuators)?;
        // The law in place of a satellite policy, or the one under it (a base).
        let laws = [
            policies.satellite_law.map(|l| (l, l.key().to_string())),
            policies
                .satellite_base
                .map(|b| (b.law, format!("{}.{}", SatelliteBase::KEY, b.law.key()))),
        ];
        for (l, key) in laws.into_iter().flatten() {
            let key = format!("policies.{key}");
            let on = estimator.is_some();
            l.needs_filter(on)
                .map_err(|e| invalid(&key, l.label(), &e))?;
        }
        let faults = fault(&raw.faults, duration, &actuators)?;
        let fault_detection = fault_detection(&raw.fault_detection, &nominal, &actuators)?;
        Ok(Scenario {
            name: raw.name.unwrap_or_default(),
            duration,
            dt,
            steps,
            controller,
            settle_time,
            gains,
            switches,
            substeps,
            params,
            nominal: nominal_plant,
            initial,
            pass,
            sil,
            policies,
            sensors,
            actuators,
            estimator,
            faults,
            fault_detection,
        })
    }

    /// The plant this scenario simulates.
    pub fn plant(&self) -> Plant {
        Plant::new(self.params, self.switches)
    }

    /// The plant run this scenario flies: its plant, initial state, step, duration and
    /// actuator limits (what [`Simulation`] needs, without the controller's settings).
    pub fn plant_setup(&self) -> PlantSetup {
        PlantSetup {
            plant: self.plant(),
            initial: self.initial,
            dt: self.dt,
            substeps: self.substeps,
            steps: self.steps,
            actuators: self.actuators,
            fault: self.faults,
        }
    }

    /// The plant of this scenario at t = 0.
    pub fn simulation(&self) -> Simulation {
        Simulation::new(self.plant_setup())
    }

    /// The reference parameters (l0, a, omega0) taken from the plant table.
    pub fn reference_params(&self) -> ReferenceParams {
        ReferenceParams {
            l0: self.params.l0,
            a: self.params.a,
            omega0: self.params.omega0,
        }
    }

    /// The controller configuration this scenario flies.
    pub fn controller_config(&self) -> ControllerConfig {
        ControllerConfig {
            mode: self.controller,
            gains: self.gains,
            reference: self.reference_params(),
            estimator: self.estimator,
        }
    }

    /// What a controller process flies for this scenario (`sil run` writes it into the run
    /// folder for `controller run --setup`): the same mode, gains, reference, filter settings
    /// and detector as [`Scenario::controller`].
    pub fn controller_setup(&self) -> controller::setup::Setup {
        controller::setup::Setup {
            mode: self.controller,
            gains: self.gains,
            reference: self.reference_params(),
            estimator: self.estimator.map(|e| *e.settings()),
            fault_detection: self
                .fault_detection
                .map(|d| controller::setup::FaultDetection {
                    model: d.model,
                    reallocation: d.reallocation,
                    latch_valves: d.latch_valves,
                    ride: d.ride,
                }),
        }
    }

    /// The control core this scenario flies (PD only until policies are activated): its
    /// configuration and its fault detector.
    pub fn controller(&self) -> controller::Controller {
        let mut c = controller::Controller::new(self.controller_config());
        c.set_fault_detector(self.fault_detection);
        c
    }

    /// The same scenario cut or stretched to `duration` seconds (sil's `--duration`), checked
    /// like the `duration` key.
    pub fn with_duration(&self, duration: f64) -> Result<Scenario, ScenarioError> {
        let key = "--duration";
        let duration = finite_positive(key, duration, "s")?;
        let steps = whole_steps(key, duration, self.dt)?;
        // A run shorter than settle_time is allowed: it has no steady state, and its report
        // says so (`Report::has_steady_state`).
        let mut s = self.clone();
        s.duration = duration;
        s.steps = steps;
        Ok(s)
    }

    /// t_k = k dt, as a product (never accumulated).
    pub fn time_of(&self, step: u64) -> f64 {
        step as f64 * self.dt
    }
}

#[cfg(test)]
mod tests;
