//! The detector's thresholds and nominal model, fixed before the first step: the defaults and
//! [`FaultDetectorConfig`], built from the navigation filter's settings.
use msgs::estimator::EstimatorSettings;

use crate::math::Real;
use crate::reallocation::Reallocation;

/// Default low-pass time constant of every residual [s].
pub const TIME_CONSTANT: Real = 0.5;
/// Default thrust residual threshold [m/s^2].
pub const THRUST_THRESHOLD: Real = 0.03;
/// Reel residual threshold with noise-free reel speeds [m/s^2]: the three reels fly the same
/// law on the same ramp, so a healthy reel's residual is zero to rounding.
pub const REEL_THRESHOLD: Real = 0.0005;
/// What the reel threshold grows by per m/s of reel-speed noise (about six standard deviations
/// of the low-passed residual that the noise gives) [m/s^2 per m/s].
pub const REEL_NOISE_FACTOR: Real = 100.0;
/// Length-rate residual threshold with noise-free lengths [m/s]. The low-passed length rate
/// is the leaky integral of the length's gap from its reel-speed integral divided by the time
/// constant, so this is a gap of 0.03 m: a healthy pair of noise-free sensors leaves a few
/// micrometres (the trapezoid's error), a frozen sensor on the 1 m/s ramp a centimetre a
/// period, beyond it after 4 periods.
pub const LENGTH_RATE_THRESHOLD: Real = 0.06;
/// What the length-rate threshold grows by per m of length noise [m/s per m]: the low-passed
/// residual of white length noise has a standard deviation of about the noise over the time
/// constant (0.01 m/s at 0.005 m), so this is ten of them.
pub const LENGTH_NOISE_FACTOR: Real = 20.0;
/// The length-rate residual's persistence [s]: the frozen gap only grows, so a few periods
/// (against the other residuals' [`PERSISTENCE`]) tell it from noise, and the controller flies
/// on the frozen reading 0.06 s on the 1 m/s ramp instead of 0.35 s.
pub const LENGTH_PERSISTENCE: Real = 0.03;
/// What the thrust threshold grows by per m/s^2 of modelled tension acceleration (the largest
/// over the satellites, low-passed): Eq. (2)'s EA and the mass are known to +-20 % and +-10 %
/// in a dispersed campaign, and the median over the satellites can double what is left.
pub const TENSION_UNCERTAINTY: Real = 0.5;
/// Default persistence [s].
pub const PERSISTENCE: Real = 0.2;
/// Default time after the first state before a residual may trip [s]: the start-up of the
/// filter and of the low-pass.
pub const ARM_AFTER: Real = 2.0;
/// The least age W of the anchor a failed length sensor's tether is carried on from [s]: a
/// length-rate detection made within W of the sensor's failure carries the length from before
/// it. On the 1 m/s deployment ramp a frozen sensor is found in 0.06 s; a freeze is found
/// within W = 2 s down to a reel speed of 0.061 m/s (below 0.06 m/s the residual never reaches
/// its threshold). The carried length drifts by the trapezoid's error over at most 2 W before
/// the detection and by the reel-speed noise integrated after it.
pub const CARRY_ANCHOR_AGE: Real = 2.0;
/// A reel whose residual tripped is found jammed when its measured speed stays within this of
/// zero for the persistence [m/s] (noise-free; it grows by six standard deviations of the
/// reel-speed noise). The ramp runs at 1 m/s, and a reel with a dropped torque constant still
/// turns.
pub const JAM_SPEED: Real = 0.01;

/// The detector's nominal model and thresholds, fixed before the first step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultDetectorConfig {
    /// The nominal model it was built from ([`FaultDetectorConfig::from_model`]; what a
    /// controller setup's `[fault_detection.model]` holds).
    pub model: EstimatorSettings,
    /// Control period [s].
    pub dt: Real,
    /// Nominal tether stiffness per satellite mass EA / m [N/kg].
    pub ea_over_m: Real,
    /// Nominal orbital rate n [rad/s] (0: the orbital terms are off).
    pub orbital_rate: Real,
    /// Nominal reel time constant Tm [s].
    pub motor_time_constant: Real,
    /// Nominal reel voltage gain Dr / (Tm ke) [m/s^2 per V].
    pub voltage_gain: Real,
    /// Thrust limit per axis the command is taken within [m/s^2] (infinite: none).
    pub max_thrust: Real,
    /// Voltage limit [V] (infinite: none).
    pub max_voltage: Real,
    /// Low-pass time constant [s].
    pub time_constant: Real,
    pub thrust_threshold: Real,
    /// The thrust threshold's growth with the tension acceleration the model gives.
    pub tension_uncertainty: Real,
    pub reel_threshold: Real,
    pub length_rate_threshold: Real,
    /// Steps a thrust or reel residual must stay beyond its threshold.
    pub persistence: u32,
    /// Steps a length-rate residual must stay beyond its threshold ([`LENGTH_PERSISTENCE`]).
    pub length_persistence: u32,
    /// Steps after the first state before a detection may be made.
    pub arm_steps: u32,
    /// The least age W of a carried length's anchor [steps] ([`CARRY_ANCHOR_AGE`]).
    pub anchor_steps: u32,
    /// The reel speed below which a tripped reel is jammed [m/s] ([`JAM_SPEED`]).
    pub jam_speed: Real,
    /// What a lost thruster's command asks of its satellite's tethers once detected.
    pub reallocation: Reallocation,
    /// The plant carries a latch valve per thrust axis (the scenario's `[actuators]
    /// latch_valves`): after a thrust detection the controller closes the failing axis's valve
    /// (`command_flags::valve_closed`), which isolates a stuck thruster, and the axis is a lost
    /// thruster from then on. Off by default.
    pub latch_valves: bool,
    /// After a thrust detection the formation rides the common disturbance along the lost
    /// axis (`super::ride`; the scenario's `[fault_detection] ride`). Off by default.
    pub ride: bool,
}

impl FaultDetectorConfig {
    /// The default thresholds on the nominal model of `model` (the navigation filter's
    /// settings, whether or not the filter is on); the tether thresholds grow with the
    /// measurement noise it names.
    pub fn from_model(model: &EstimatorSettings) -> FaultDetectorConfig {
        let steps = |s: Real| (s / model.dt + 0.5) as u32;
        FaultDetectorConfig {
            model: *model,
            dt: model.dt,
            ea_over_m: model.ea / model.mass,
            orbital_rate: model.orbital_rate,
            motor_time_constant: model.motor_time_constant,
            voltage_gain: model.voltage_gain,
            max_thrust: model.max_thrust,
            max_voltage: model.max_voltage,
            time_constant: TIME_CONSTANT,
            thrust_threshold: THRUST_THRESHOLD,
            tension_uncertainty: TENSION_UNCERTAINTY,
            reel_threshold: REEL_THRESHOLD + REEL_NOISE_FACTOR * model.length_rate_noise,
            length_rate_threshold: LENGTH_RATE_THRESHOLD + LENGTH_NOISE_FACTOR * model.length_noise,
            persistence: steps(PERSISTENCE).max(1),
            length_persistence: steps(LENGTH_PERSISTENCE).max(1),
            arm_steps: steps(ARM_AFTER),
            anchor_steps: steps(CARRY_ANCHOR_AGE).max(1),
            jam_speed: JAM_SPEED + 6.0 * model.length_rate_noise,
            reallocation: Reallocation::DEFAULT,
            latch_valves: false,
            ride: false,
        }
    }
}
