//! What physics lets a faulted run survive inside the termination limits (Eqs. 20-21: 2 m on
//! ||l - l_d||, 1 m on ||r - r^d||), per fault kind, as a bound on the fault's size, axis, time
//! and tether length: docs/model.md, "What a fault leaves inside the limits", derives each. A
//! campaign writes [`bound`] of every faulted sample into its line (`fault_bound`) and splits
//! each kind's completed, held and lost samples into inside and beyond it.
//!
//! The bound compares what the fault asks of the formation (`need`) with the most the
//! formation can give inside the limits (`have`), in one unit per kind, from the scenario
//! alone: its plant (the tethers' EA / m, the reels' ke and Dr), PD's gains (the ramp lag
//! lambda = a ke / (Dr kp1), the tethers' pretension), the reference (a, l0, omega0, the
//! run's length), the actuator limits, the fault detector's thresholds and what it does after
//! a detection (the latch valves, the reallocation, the ride). It does not depend on which
//! learned terms fly: it is the physics every arm flies in.
use std::f64::consts::PI;

use plant::faults::FaultKind;
use plant_sim::closed_loop::scenario::Scenario;

use crate::fly::{SATELLITE_LIMIT, TETHER_LIMIT};

/// A faulted scenario's bound: inside when `need <= have`.
#[derive(Debug, Clone, PartialEq)]
pub struct FaultBound {
    /// What the fault asks of the formation, in `unit`.
    pub need: f64,
    /// The most the formation gives it inside the termination limits, in `unit`.
    pub have: f64,
    pub unit: &'static str,
    /// What is compared, in words (for the report and the line).
    pub what: &'static str,
}

impl FaultBound {
    /// Whether the fault is survivable by this bound.
    pub fn inside(&self) -> bool {
        self.need <= self.have
    }
}

/// The common disturbance's amplitude |d| (docs/model.md, "Plant") [m/s^2].
const D_AMPLITUDE: f64 = 0.1;
/// Its angular rate [rad/s].
const D_RATE: f64 = 1.0;

/// The bound of `s`'s fault (`None`: no fault).
pub fn bound(s: &Scenario) -> Option<FaultBound> {
    let f = s.faults?;
    let p = &s.params;
    let ea_m = p.youngs_modulus * p.area / p.m;
    // PD's ramp lag: every tether runs this much shorter than l_d on the ramp, and carries
    // EA lambda / l of pretension (docs/model.md, "Baseline PD").
    let lag = if s.gains.kp1 > 0.0 {
        p.a * p.ke / (p.drum * s.gains.kp1)
    } else {
        TETHER_LIMIT
    };
    let det = s.fault_detection.as_ref();
    let persistence = det.map_or(0.0, |d| d.persistence as f64 * d.dt);
    let tc = det.map_or(0.0, |d| d.time_constant);
    Some(match f.kind {
        FaultKind::ReelTorque { .. } => FaultBound {
            // The drop scales the whole of Eq. (6) by 1 - fraction: the steady speed per volt,
            // Dr / ke, stays, so the ramp needs the same voltage, and the loop of Eq. (7)
            // stays stable for any fraction below 1; only the voltage limit can bind.
            need: p.a * p.ke / p.drum,
            have: s.actuators.max_voltage.unwrap_or(f64::INFINITY),
            unit: "V",
            what: "the ramp's steady voltage ke a / Dr against the voltage limit",
        },
        FaultKind::LengthSensorFrozen { .. } => {
            // The length-rate residual of a frozen sensor is the reel speed a; it must cross
            // its threshold within the carried length's anchor age W, or the length is carried
            // from after the freeze: a >= theta / (1 - exp(-(W - persistence) / tc)), with
            // the length rate's own persistence.
            let need = match det {
                Some(d) => {
                    let w = (d.anchor_steps as f64 - d.length_persistence as f64) * d.dt;
                    if w > 0.0 && tc > 0.0 {
                        d.length_rate_threshold / (1.0 - (-w / tc).exp())
                    } else {
                        f64::INFINITY
                    }
                }
                None => f64::INFINITY,
            };
            FaultBound {
                need,
                have: p.a.abs(),
                unit: "m/s",
                what: "the reel speed a frozen length must show to be isolated within the \
                       carried length's anchor age",
            }
        }
        FaultKind::ReelJam { .. } => {
            // The deployment is held at the jammed (shortest) length once the reel residual
            // trips and the speed stays still for the persistence: the other two tethers run
            // on for both persistences at a, past the held length.
            let run_on = p.a.abs() * 2.0 * persistence;
            FaultBound {
                need: if det.is_some() {
                    2f64.sqrt() * run_on
                } else {
                    f64::INFINITY
                },
                have: TETHER_LIMIT,
                unit: "m",
                what: "the two free tethers' run past the held length against the 2 m limit",
            }
        }
        FaultKind::ThrusterStuck { axis, value } => thruster(s, axis, Some(value), ea_m, lag),
        FaultKind::ThrusterLost { axis } => thruster(s, axis, None, ea_m, lag),
    })
}

/// The bound of a thruster fault on `axis` (stuck at `stuck`, or lost): a steady force balance
/// along the failing axis over the rest of the run, and the position the stuck thrust leaves
/// before its detection.
fn thruster(s: &Scenario, axis: usize, stuck: Option<f64>, ea_m: f64, lag: f64) -> FaultBound {
    let r = response(s, stuck, ea_m, lag);
    let worst = steady_balance(s, axis, &r, ea_m, lag);
    let transient = transient(s, stuck, &r);
    let steady_ok = worst.0 <= worst.1;
    if transient > SATELLITE_LIMIT && steady_ok {
        return FaultBound {
            need: transient,
            have: SATELLITE_LIMIT,
            unit: "m",
            what: "the position a stuck thrust leaves before its detection",
        };
    }
    FaultBound {
        need: worst.0,
        have: worst.1,
        unit: "m/s^2",
        what: "the steady force along the failing axis against what the tethers or the followed \
               formation give",
    }
}

/// Whether the detector finds a thruster fault, and what the controller does after it.
struct Response {
    /// The fault is detected.
    detected: bool,
    /// The thrust residual's threshold at the fault [m/s^2].
    theta: f64,
    /// The detector's persistence [s] and low-pass time constant [s].
    persistence: f64,
    tc: f64,
    /// The formation rides the lost axis.
    ride: bool,
    /// The reallocation's largest shift [m], when it carries the lost command.
    shift: Option<f64>,
    /// The stuck thrust that stays after the detection (none once its valve is closed)
    /// [m/s^2].
    left: f64,
}

/// The detector's answer to a thruster fault stuck at `stuck` (or lost) from the fault's time.
fn response(s: &Scenario, stuck: Option<f64>, ea_m: f64, lag: f64) -> Response {
    let p = &s.params;
    let f = s.faults.expect("a thruster fault");
    let det = s.fault_detection.as_ref();
    let dt = det.map_or(s.dt, |d| d.dt);
    let persistence = det.map_or(0.0, |d| d.persistence as f64 * dt);
    let tc = det.map_or(0.0, |d| d.time_constant);
    let l_f = (p.l0 + p.a * f.time).max(1e-3);
    // The thrust residual's threshold at the fault, with PD's pretension in its tension term
    // (the sum of the two tethers' pulls, sqrt 3 EA lambda / (m l), at most).
    let theta = det.map_or(f64::INFINITY, |d| {
        d.thrust_threshold + d.tension_uncertainty * 3f64.sqrt() * ea_m * lag / l_f
    });
    // A stuck thrust is detected when it stands out of the threshold; a lost one when the
    // satellite has drifted far enough (PD's command on it is about |d|): always, late.
    let detected = det.is_some()
        && match stuck {
            Some(v) => v.abs() > theta,
            None => true,
        };
    let valves = detected && s.actuators.latch_valves && det.is_some_and(|d| d.latch_valves);
    let ride = detected && det.is_some_and(|d| d.ride);
    let shift = det
        .filter(|_| detected && !ride)
        .map(|d| d.reallocation)
        .filter(|r| r.is_on())
        .map(|r| r.max_shift);
    let left = match stuck {
        Some(v) if !valves => v.abs(),
        _ => 0.0,
    };
    Response {
        detected,
        theta,
        persistence,
        tc,
        ride,
        shift,
        left,
    }
}

/// The worst `(need, have)` of the steady force balance along thrust axis `axis` over the rest
/// of the run after the fault, each second and at its end [m/s^2].
fn steady_balance(s: &Scenario, axis: usize, r: &Response, ea_m: f64, lag: f64) -> (f64, f64) {
    let p = &s.params;
    let f = s.faults.expect("a thruster fault");
    let (sat, along) = (axis / 2, axis % 2);
    let (ride, left) = (r.ride, r.left);
    let length = |t: f64| p.l0 + p.a * t;
    let sqrt3 = 3f64.sqrt();
    // The length limit on a shift s of two tethers from PD's lag lambda, the third at lambda:
    // ||(lambda + s, lambda - s, lambda)|| <= 2 m, s <= sqrt((4 - 3 lambda^2) / 2).
    let shift_limit = ((TETHER_LIMIT * TETHER_LIMIT - 3.0 * lag * lag) / 2.0)
        .max(0.0)
        .sqrt();
    // Over the rest of the run, each second and at its end: the satellite's place on the
    // spinning reference triangle, and the force balance along its failing axis.
    let step_peak = follow_peak(s.gains.kp2, s.gains.kd2, true);
    let mut worst = (0.0f64, 0.0f64);
    let end = s.duration.max(f.time);
    let mut t = f.time;
    loop {
        let l = length(t).max(1e-3);
        let th = p.omega0 * t + 2.0 * PI * sat as f64 / 3.0;
        let (radial, tangent) = if along == 0 {
            (th.cos(), -th.sin())
        } else {
            (th.sin(), th.cos())
        };
        // The reference's own acceleration along the axis (Eq. 62: the ramp's 2 a omega0 on
        // the tangent, l omega0^2 inwards), which the free satellite must still follow.
        let a_ref =
            (2.0 * p.a * p.omega0 * tangent - l * p.omega0 * p.omega0 * radial).abs() / sqrt3;
        // PD's pretension pulls the satellite inwards, sqrt 3 EA lambda / (m l) along the
        // bisector; the ride's ramp voltage takes it out.
        let pull = if ride {
            0.0
        } else {
            sqrt3 * ea_m * lag / l * radial.abs()
        };
        let need = left + pull + a_ref;
        // What the tethers give along the axis: a tension difference (the reallocation),
        // bounded by its largest shift and by the pretension (a tether only pulls), across
        // the bisector, `|e_1 - e_2| = 1`. With the ride the formation follows the failing
        // satellite instead: the healthy pair's PD flies the shape, and its slow PD on the
        // common motion pushes back with F / 2 each (only where that pulls the pair away from
        // the failing satellite; without it the drift is smaller), so a force F on the
        // failing satellite leaves a relative drift of at most 3/2 F times the step
        // response's peak (9/2 F / kp2 steadily), sqrt(2/3) of it as position error norm,
        // which the 1 m limit bounds.
        // A stuck thrust that stays is not carried so: the formation following it would
        // accelerate with F / 3 for the rest of the run, and the tethers, tension-free under
        // the ride, hold none of it.
        let have = match r.shift {
            Some(max_shift) => ea_m * max_shift.min(lag).min(shift_limit) / l * tangent.abs(),
            None if ride && left == 0.0 => {
                SATELLITE_LIMIT / ((2.0f64 / 3.0).sqrt() * 1.5 * step_peak)
            }
            None => 0.0,
        };
        let ratio = |(n, h): (f64, f64)| {
            if n <= 0.0 {
                0.0
            } else if h > 0.0 {
                n / h
            } else {
                f64::INFINITY
            }
        };
        if ratio((need, have)) > ratio(worst) {
            worst = (need, have);
        }
        if t >= end {
            break;
        }
        t = (t + 1.0).min(end);
    }
    worst
}

/// Before its detection a stuck thrust pushes the satellite off the formation for the
/// detector's delay tau: a velocity error |v| tau and a drift |v| tau^2 / 2 relative to the
/// others, which then take it up (the healthy pair's PD follows it at kp2 / 3, kd2 / 3); the
/// position error norm of a relative drift z is sqrt(2/3) z (2/3 of it on the failing
/// satellite, 1/3 on each other). Without the ride d also drives the failing satellite against
/// the others: |d| / rate^2 at its 1 rad/s. The position it leaves [m].
fn transient(s: &Scenario, stuck: Option<f64>, r: &Response) -> f64 {
    let (theta, tc, persistence) = (r.theta, r.tc, r.persistence);
    (match stuck {
        Some(v) if r.detected => {
            let r = v.abs();
            let tau = tc * (r / (r - theta)).ln() + persistence;
            let z = r * tau * tau / 2.0 + follow_peak(s.gains.kp2, s.gains.kd2, false) * r * tau;
            (2.0f64 / 3.0).sqrt() * z
        }
        _ => 0.0,
    }) + if r.ride || !s.switches.satellite_disturbance {
        0.0
    } else {
        D_AMPLITUDE / (D_RATE * D_RATE)
    }
}

/// The healthy pair's PD taking up a satellite that leaves the formation: the relative drift
/// z'' = -(kp / 3) z - (kd / 3) z' + f from rest, flown until it turns back, its peak |z|:
/// from a unit velocity and no force (`step` false) [s], or under a unit force (`step` true)
/// [s^2].
fn follow_peak(kp: f64, kd: f64, step: bool) -> f64 {
    let (k, c) = (kp / 3.0, kd / 3.0);
    let h = 1e-3;
    let (mut z, mut v, f) = if step {
        (0.0, 0.0, 1.0)
    } else {
        (0.0, 1.0, 0.0)
    };
    let mut peak = 0.0f64;
    for _ in 0..1_000_000 {
        let a = f - k * z - c * v;
        v += a * h;
        z += v * h;
        peak = peak.max(z.abs());
        if v < 0.0 {
            break;
        }
    }
    peak
}
