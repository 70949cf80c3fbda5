//! The fault detector: it notices what the nominal model says should not happen, and names the
//! control level it happened on, so that the controller takes the learned term off that level
//! (PD alone flies it from then on).
//!
//! Three residuals, each low-passed (first order, time constant `time_constant`) and compared
//! with its threshold; one that stays beyond it for `persistence` consecutive steps is a
//! detection, latched for the rest of the run (a reel found failing flies PD and the ramp's
//! steady voltage; a length sensor found failing is isolated, and its level flies on):
//! - **thrust** (satellite level), per axis: the acceleration of the state the law flies (the
//!   navigation filter's estimate when it is on, else the measurement), `(v_k - v_{k-1}) / dt`,
//!   minus what the nominal model gives for the command sent at k-1 (Eq. 1 linearised at the
//!   centroid as the filter has it, Eq. 2's tensions, the thrust within the nominal limit),
//!   both ends of the period averaged. The disturbance d is the same on every satellite
//!   (docs/model.md), so the median over the three satellites of each component is taken off:
//!   what is left is what one satellite does that the others do not.
//! - **reel** (tether level), per reel: the reel speed against Eq. (6) without its disturbance,
//!   integrated exactly over the period with the voltage sent, as an acceleration; the three
//!   reels fly the same ramp under the same disturbance law, so the median over the reels is
//!   taken off too.
//! - **length rate** (tether level), per tether: the measured length's change over the period
//!   against the measured reel speed (trapezoid), which no healthy sensor pair breaks.
//!
//! Once a length sensor is found failing, the thrust residual (whose tensions come from the
//! lengths) is no longer judged.
//!
//! **Isolation of a length sensor.** The detector carries each tether's length on its two
//! measured reel speeds (the trapezoid the length-rate residual compares with), from an anchor
//! on the flown length: two anchors per tether, each renewed every `2 W` steps, the one `W`
//! steps after the other ([`CARRY_ANCHOR_AGE`] = W), so that one of them is always between W
//! and 2 W old. When a length sensor is found failing, its tether's length is carried on from
//! the older anchor, which was set before the sensor failed if the detection came within W of
//! the failure, and [`FaultDetector::isolated`] gives the measured state with that reading
//! replaced: the controller flies it (the navigation filter takes it in) instead of the frozen
//! reading, for the rest of the run. This is analytic redundancy: the reel speed and the length
//! are two measurements of one motion.
//!
//! No heap, no allocation in a step: a few dozen multiply-adds and three medians.
//!
//! **Precision** ([docs/model.md, "Precision on the target"](../../docs/model.md)): the
//! differences of large numbers stay f64 (two velocities, two lengths, a tether's span and its
//! length, a reel speed and its prediction), everything after them is [`Fast`] (f32 on the
//! Cortex-M4F, f64 on the host, so the host's residuals are what they were, bit for bit). The
//! tensions of the last state are kept from the step before, and the reel model's constants
//! from the start.
use msgs::{layout, State};

use super::math::{Fast, Real};

mod residuals;
use residuals::{Accel, Constants};

mod config;
pub use config::*;

/// Which residual tripped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Channel {
    /// Thrust axis 0..6 (ux1, uy1, .. uy3).
    Thrust(u8),
    /// Reel 0..3 (l12, l23, l13).
    Reel(u8),
    /// Length sensor 0..3.
    LengthRate(u8),
}

impl Channel {
    /// "thrust", "reel" or "length_rate".
    pub fn name(&self) -> &'static str {
        match self {
            Channel::Thrust(_) => "thrust",
            Channel::Reel(_) => "reel",
            Channel::LengthRate(_) => "length_rate",
        }
    }

    /// The axis, reel or tether index.
    pub fn index(&self) -> usize {
        match *self {
            Channel::Thrust(i) | Channel::Reel(i) | Channel::LengthRate(i) => i as usize,
        }
    }
}

/// A latched detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// The step at which it was made.
    pub step: u64,
    pub channel: Channel,
    /// The low-passed residual then (m/s^2 or m/s).
    pub residual: Real,
}

const CHANNELS: usize = 12;

/// The detector's state between two steps.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FaultDetector {
    config: FaultDetectorConfig,
    /// The last measured and flown states and the command sent for them.
    last: Option<(State, State)>,
    /// The last measured state's reel speeds, converted to [`Fast`] once.
    last_ld: [Fast; 3],
    input_u: [Fast; 6],
    input_nu: [Fast; 3],
    /// The nominal acceleration without thrust of the last flown state, the tensions' part of
    /// it and its velocities ([`FaultDetector::satellite_accel`]), once computed.
    accel: Option<Accel>,
    /// The reel model over one period (Eq. 6 integrated exactly, from the start): the speed's
    /// decay exp(-dt / Tm) and phi1 = Tm (1 - decay) times the voltage gain (phi1 itself is
    /// in [`Constants`]).
    decay: Real,
    phi1_gain: Real,
    /// The constants the residuals take, converted to [`Fast`] once.
    k: Constants,
    /// Low-passed residuals: thrust 0..6, reel 6..9, length rate 9..12.
    z: [Fast; CHANNELS],
    over: [u32; CHANNELS],
    /// The largest tension acceleration of the model over the satellite axes, low-passed (it
    /// follows a rise at once) [m/s^2].
    tension: Fast,
    /// Largest |z| per channel group (thrust, reel, length rate) since armed, as a fraction
    /// of its threshold then.
    peak: [Fast; 3],
    steps: u64,
    satellite: Option<Detection>,
    tether: Option<Detection>,
    /// A length-rate residual has tripped (whichever tether detection came first).
    lengths_failed: bool,
    /// Per tether, the length its measured reel speeds have reeled since the first state (the
    /// trapezoid): one f64 sum a step, which both anchors share.
    reeled: [Real; 3],
    /// Per tether, two anchors of its carried length (the second renewed `anchor_steps` after
    /// the first), each the flown length then less `reeled` then: the length carried from it
    /// is the anchor plus `reeled`. Once its sensor is isolated, the first holds the older of
    /// the two, and is renewed no more.
    anchors: [[Real; 2]; 3],
    /// Steps since the anchors were first set, modulo `2 anchor_steps` (a u32 remainder is
    /// one instruction on the target, a u64 one a software routine).
    anchor_phase: u32,
    /// The length sensors found failing: their readings are replaced by the carried lengths.
    isolated: [bool; 3],
    /// Per reel, the steps its measured speed has stayed below `jam_speed`.
    still: [u32; 3],
    /// The reel found jammed: its residual tripped and it stands still.
    jammed: Option<u8>,
    /// Once a reel is jammed, the side of the held triangle and the length of every tether
    /// [m].
    hold: Option<(Real, Real)>,
}

impl FaultDetector {
    pub fn new(config: FaultDetectorConfig) -> FaultDetector {
        let decay = libm::exp(-config.dt / config.motor_time_constant);
        let phi1 = config.motor_time_constant * (1.0 - decay);
        FaultDetector {
            config,
            last: None,
            last_ld: [0.0; 3],
            input_u: [0.0; 6],
            input_nu: [0.0; 3],
            accel: None,
            decay,
            phi1_gain: phi1 * config.voltage_gain,
            k: Constants {
                dt: config.dt as Fast,
                alpha: (config.dt / config.time_constant).min(1.0) as Fast,
                orbital_rate: config.orbital_rate as Fast,
                ea_over_m: config.ea_over_m as Fast,
                max_thrust: config.max_thrust as Fast,
                max_voltage: config.max_voltage as Fast,
                thrust_threshold: config.thrust_threshold as Fast,
                tension_uncertainty: config.tension_uncertainty as Fast,
                reel_threshold: config.reel_threshold as Fast,
                length_rate_threshold: config.length_rate_threshold as Fast,
                phi1: phi1 as Fast,
                jam_speed: config.jam_speed as Fast,
                #[cfg(feature = "f32-fpu")]
                keep: (1.0 - decay) as Fast,
                #[cfg(feature = "f32-fpu")]
                gain: (phi1 * config.voltage_gain) as Fast,
            },
            z: [0.0; CHANNELS],
            over: [0; CHANNELS],
            tension: 0.0,
            peak: [0.0; 3],
            steps: 0,
            satellite: None,
            tether: None,
            lengths_failed: false,
            reeled: [0.0; 3],
            anchors: [[0.0; 2]; 3],
            anchor_phase: 0,
            isolated: [false; 3],
            still: [0; 3],
            jammed: None,
            hold: None,
        }
    }

    /// The reel found jammed, once: its residual tripped and its speed has stayed within
    /// `jam_speed` of zero for the persistence since.
    pub fn jammed_reel(&self) -> Option<usize> {
        self.jammed.map(usize::from)
    }

    /// The held deployment, once a reel is jammed: `(side, length)`, latched at the first call
    /// after the jam is found. The satellites hold the reference triangle of the `side` they
    /// fly to then (`planned`, the reference's length then), spinning on; every tether holds the
    /// shortest of the three lengths of `flown` (the jammed one, which stopped first). Neither
    /// reference jumps: the tethers stay as stretched as the deployment had them.
    pub fn hold(&mut self, flown: &State, planned: Real) -> Option<(Real, Real)> {
        if self.jammed.is_some() && self.hold.is_none() {
            let l = &flown.y[layout::LENGTH..layout::LENGTH + 3];
            self.hold = Some((planned, l[0].min(l[1]).min(l[2])));
        }
        self.hold
    }

    pub fn config(&self) -> &FaultDetectorConfig {
        &self.config
    }

    /// The satellite-level detection (a thruster), once made.
    pub fn satellite(&self) -> Option<&Detection> {
        self.satellite.as_ref()
    }

    /// The tether-level detection (a reel or a length sensor), once made.
    pub fn tether(&self) -> Option<&Detection> {
        self.tether.as_ref()
    }

    /// A reel found failing: a tether-level detection is latched and no length sensor is
    /// isolated. The reel residual judges the flown reel speeds, which with the navigation
    /// filter on take in the length readings too: a frozen length pulls the filter's reel-speed
    /// estimate and can trip a reel residual before the length-rate residual has lasted its
    /// persistence (0.22 s after the freeze on the 1 m/s ramp, when the length rate took
    /// 0.38 s; it now takes 0.06 s and comes first). Such a detection is the sensor's: it isolates the sensor at once when the tether's length rate
    /// is beyond its threshold then, else when the length rate trips. From then on its
    /// tether's length is carried on the reel speeds, and the tether level is healthy again.
    /// No reel fault breaks the length rate (both sensors read one motion), so an isolated
    /// sensor never hides a failing reel.
    pub fn reel_failing(&self) -> bool {
        self.tether.is_some() && !self.isolated.contains(&true)
    }

    /// The largest low-passed residual seen since the detector armed, per group (thrust, reel,
    /// length rate), as a fraction of its threshold then: 1 and above trips once it lasts.
    pub fn peak_residuals(&self) -> [Real; 3] {
        self.peak.map(|p| p as Real)
    }

    /// The length sensors isolated (found failing: their tethers' lengths are carried on the
    /// reel speeds), by tether.
    pub fn isolated_lengths(&self) -> [bool; 3] {
        self.isolated
    }

    /// `measured` with each isolated length sensor's reading replaced by its tether's length
    /// carried on the reel speeds up to `measured`; `None` while no sensor is isolated (fly
    /// `measured` as it is).
    pub fn isolated(&self, measured: &State) -> Option<State> {
        if !self.isolated.contains(&true) {
            return None;
        }
        let (last, _) = self.last.as_ref()?;
        let mut s = *measured;
        let half = self.half_span(last.step, measured.step);
        for j in (0..3).filter(|&j| self.isolated[j]) {
            // How far the tether reeled since `last`: the trapezoid on the two reel speeds.
            let ld = measured.y[layout::REEL_SPEED + j] as Fast;
            let increment = (half * (self.last_ld[j] + ld)) as Real;
            s.y[layout::LENGTH + j] = self.anchors[j][0] + self.reeled[j] + increment;
        }
        Some(s)
    }

    /// Half the time from the measured state `last` to `now` (none when `now` is not later)
    /// [s]: the trapezoid's weight.
    fn half_span(&self, last: u64, now: u64) -> Fast {
        now.saturating_sub(last) as Fast * self.k.dt * 0.5
    }

    /// Carries the lengths to `now` from `last`, the step of the last measured state and the
    /// sums of its reel speeds and `now`'s, and renews the anchors of the tethers not isolated
    /// on the flown lengths.
    fn carry(&mut self, last: Option<(u64, [Fast; 3])>, now: &State, flown: &State) {
        let w = self.config.anchor_steps;
        let phase = self.anchor_phase;
        let half = last.map(|(step, sums)| (self.half_span(step, now.step), sums));
        for j in 0..3 {
            if let Some((half, sums)) = half {
                self.reeled[j] += (half * sums[j]) as Real;
            }
            if self.isolated[j] {
                continue;
            }
            let anchor = flown.y[layout::LENGTH + j] - self.reeled[j];
            if last.is_none() {
                self.anchors[j] = [anchor; 2];
            } else if phase == 0 {
                self.anchors[j][0] = anchor;
            } else if phase == w {
                self.anchors[j][1] = anchor;
            }
        }
        self.anchor_phase = if last.is_none() {
            1 % (2 * w)
        } else if phase + 1 == 2 * w {
            0
        } else {
            phase + 1
        };
    }

    /// Isolates length sensor `j`: its tether is carried on from the older anchor.
    fn isolate(&mut self, j: usize) {
        let w = self.config.anchor_steps;
        // Anchor 0 was renewed (age mod 2W) steps ago, anchor 1 (age - W mod 2W) steps ago;
        // here age - 1 mod 2W (a carry came before: the phase is the age's, one on).
        let phase = (self.anchor_phase + 2 * w - 1) % (2 * w);
        if phase < w {
            self.anchors[j][0] = self.anchors[j][1];
        }
        self.isolated[j] = true;
    }

    /// The command that is held over the coming period (the one sent for the last state).
    pub fn set_input(&mut self, nu: &[Real; 3], u: &[Real; 6]) {
        let max = self.k.max_thrust;
        for (i, v) in self.input_u.iter_mut().zip(u) {
            *i = (*v as Fast).clamp(-max, max);
        }
        let max = self.k.max_voltage;
        for (i, v) in self.input_nu.iter_mut().zip(nu) {
            *i = (*v as Fast).clamp(-max, max);
        }
    }

    /// Takes in the measured state and the state the law flies for it. A state that does not
    /// follow the last one by one step starts the residuals again (nothing is latched off).
    pub fn update(&mut self, measured: &State, flown: &State) {
        let follows = self
            .last
            .as_ref()
            .is_some_and(|(m, _)| measured.step == m.step + 1);
        if self
            .last
            .as_ref()
            .is_some_and(|(m, _)| m.step == measured.step)
        {
            return;
        }
        // The last measured state's step and the sums of its reel speeds and the new ones (the
        // trapezoid's, which the carried lengths and the length-rate residuals take).
        let ld: [Fast; 3] = core::array::from_fn(|j| measured.y[layout::REEL_SPEED + j] as Fast);
        let earlier = self
            .last
            .as_ref()
            .filter(|(m, _)| measured.step > m.step)
            .map(|(m, _)| (m.step, core::array::from_fn(|j| self.last_ld[j] + ld[j])));
        self.carry(earlier, measured, flown);
        if let (true, Some((lm, lf)), Some((_, sums))) = (follows, self.last.as_ref(), earlier) {
            let mut r: [Fast; CHANNELS] = [0.0; CHANNELS];
            let (tension, accel) = self.thrust_residuals(&lf.y, &flown.y, &mut r);
            self.reel_residuals(&lf.y, &flown.y, &mut r);
            self.length_rate_residuals(&lm.y, &measured.y, &sums, &mut r);
            self.accel = Some(accel);
            let alpha = self.k.alpha;
            for (z, r) in self.z.iter_mut().zip(r) {
                *z += alpha * (r - *z);
            }
            self.tension = tension.max(self.tension + alpha * (tension - self.tension));
            self.steps += 1;
            if self.steps > u64::from(self.config.arm_steps) {
                self.judge(measured.step);
            }
            let jam_speed = self.k.jam_speed;
            for (still, ld) in self.still.iter_mut().zip(ld) {
                *still = if ld.abs() < jam_speed {
                    still.saturating_add(1)
                } else {
                    0
                };
            }
            if let Some(Detection {
                channel: Channel::Reel(j),
                ..
            }) = self.tether
            {
                if self.jammed.is_none() && self.still[usize::from(j)] >= self.config.persistence {
                    self.jammed = Some(j);
                }
            }
        } else {
            self.z = [0.0; CHANNELS];
            self.tension = 0.0;
            self.over = [0; CHANNELS];
            self.steps = 0;
            self.accel = None;
        }
        self.last = Some((*measured, *flown));
        self.last_ld = ld;
    }

    fn judge(&mut self, step: u64) {
        let c = self.config;
        // A length sensor found failing makes Eq. (2)'s tensions in the thrust residual
        // unreliable: the thrusters are not judged on them from then on.
        // Once a lost thruster's command moves its tethers apart (reallocation.rs), the reels'
        // unmodelled term (Eq. 6: ldot_i sin l_i) differs from reel to reel, and the median no
        // longer takes it out of the reel residual: the reels are not judged from then on.
        let reels_apart = self.satellite.is_some() && c.reallocation.is_on();
        for k in 0..CHANNELS {
            if k < 6 && self.lengths_failed {
                continue;
            }
            if (6..9).contains(&k) && reels_apart {
                continue;
            }
            let (threshold, group) = match k {
                0..6 => (
                    self.k.thrust_threshold + self.k.tension_uncertainty * self.tension,
                    0,
                ),
                6..9 => (self.k.reel_threshold, 1),
                _ => (self.k.length_rate_threshold, 2),
            };
            let a = self.z[k].abs();
            if a / threshold > self.peak[group] {
                self.peak[group] = a / threshold;
            }
            if a > threshold {
                self.over[k] = self.over[k].saturating_add(1);
            } else {
                self.over[k] = 0;
            }
            let persistence = if k < 9 {
                c.persistence
            } else {
                c.length_persistence
            };
            if self.over[k] < persistence {
                continue;
            }
            // A length-rate residual names its sensor. So does a reel residual that trips
            // while its tether's length rate is beyond its threshold too: with the navigation
            // filter on, a frozen length pulls the filter's reel speed, and the reel residual
            // (which judges it) trips before the length rate has lasted its persistence; a reel
            // fault leaves the length rate whole (the length and the reel speed measure one
            // motion). The sensor is isolated then, a few hundredths of a second sooner.
            let sensor = match k {
                6..9 if self.z[k + 3].abs() > self.k.length_rate_threshold => Some(k - 6),
                9.. => Some(k - 9),
                _ => None,
            };
            if let Some(j) = sensor {
                self.lengths_failed = true;
                if !self.isolated[j] {
                    self.isolate(j);
                }
            }
            let (slot, channel) = match k {
                0..6 => (&mut self.satellite, Channel::Thrust(k as u8)),
                6..9 => (&mut self.tether, Channel::Reel((k - 6) as u8)),
                _ => (&mut self.tether, Channel::LengthRate((k - 9) as u8)),
            };
            if slot.is_none() {
                *slot = Some(Detection {
                    step,
                    channel,
                    residual: self.z[k] as Real,
                });
            }
        }
    }
}
