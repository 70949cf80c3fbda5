//! The run report: docs/model.md's "Reported figures", taken over the control steps
//! t_k = 0, dt, .., duration (both ends included); steady state means t_k >= settle_time.
use serde::{Deserialize, Deserializer, Serialize};

use crate::closed_loop::trace::Row;

/// serde_json writes a non-finite figure as null (the empty steady-state range of a run that
/// ended before settle_time is +-inf); it reads back as NaN, which no comparison passes, so
/// such a range still has no steady state.
fn nullable<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The range of a signed error over all t and over the steady state.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Band {
    #[serde(deserialize_with = "nullable")]
    pub min: f64,
    #[serde(deserialize_with = "nullable")]
    pub max: f64,
    #[serde(deserialize_with = "nullable")]
    pub max_abs: f64,
    #[serde(deserialize_with = "nullable")]
    pub ss_min: f64,
    #[serde(deserialize_with = "nullable")]
    pub ss_max: f64,
    #[serde(deserialize_with = "nullable")]
    pub ss_max_abs: f64,
}

impl Band {
    const EMPTY: Band = Band {
        min: f64::INFINITY,
        max: f64::NEG_INFINITY,
        max_abs: 0.0,
        ss_min: f64::INFINITY,
        ss_max: f64::NEG_INFINITY,
        ss_max_abs: 0.0,
    };

    fn add(&mut self, v: f64, steady: bool) {
        self.min = self.min.min(v);
        self.max = self.max.max(v);
        self.max_abs = self.max_abs.max(v.abs());
        if steady {
            self.ss_min = self.ss_min.min(v);
            self.ss_max = self.ss_max.max(v);
            self.ss_max_abs = self.ss_max_abs.max(v.abs());
        }
    }
}

/// The range of the elongation dist/l - 1.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Elongation {
    #[serde(deserialize_with = "nullable")]
    pub min: f64,
    #[serde(deserialize_with = "nullable")]
    pub max: f64,
    #[serde(deserialize_with = "nullable")]
    pub ss_min: f64,
    #[serde(deserialize_with = "nullable")]
    pub ss_max: f64,
}

/// One group's error against the true state, over every recorded step and every component of
/// the group: the navigation filter's estimate beside the raw measurement it came from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EstimationError {
    /// RMS of estimate - truth.
    #[serde(deserialize_with = "nullable")]
    pub rms: f64,
    /// Largest |estimate - truth|.
    #[serde(deserialize_with = "nullable")]
    pub max: f64,
    /// RMS of measurement - truth.
    #[serde(deserialize_with = "nullable")]
    pub raw_rms: f64,
    /// Largest |measurement - truth|.
    #[serde(deserialize_with = "nullable")]
    pub raw_max: f64,
}

/// The navigation filter's errors per group (positions [m], velocities [m/s], tether lengths
/// [m], reel speeds [m/s]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimation {
    pub position: EstimationError,
    pub velocity: EstimationError,
    pub length: EstimationError,
    pub reel_speed: EstimationError,
    /// Steps with an estimate of their own state (a held or safe command carries none).
    pub steps: u64,
}

/// Sums of squares and largest errors of one group.
#[derive(Debug, Clone, Copy, Default)]
struct ErrorSums {
    sq: f64,
    max: f64,
    raw_sq: f64,
    raw_max: f64,
    n: u64,
}

impl ErrorSums {
    fn finish(&self) -> EstimationError {
        let n = self.n.max(1) as f64;
        EstimationError {
            rms: (self.sq / n).sqrt(),
            max: self.max,
            raw_rms: (self.raw_sq / n).sqrt(),
            raw_max: self.raw_max,
        }
    }
}

/// The figures of one run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// Tether length error l - l_d [m].
    pub tether_length_error: Band,
    /// Reel speed error ldot - a [m/s].
    pub reel_speed_error: Band,
    /// Satellite position error r - r^d, any axis [m].
    pub position_error: Band,
    /// Satellite velocity error v - v^d, any axis [m/s].
    pub velocity_error: Band,
    /// dist/l - 1 over the three tethers.
    pub elongation: Elongation,
    /// Largest tension [N].
    #[serde(deserialize_with = "nullable")]
    pub peak_tension: f64,
    /// Largest |u| component [m/s^2].
    #[serde(deserialize_with = "nullable")]
    pub peak_thrust: f64,
    /// Largest per-satellite |u_i| [m/s^2].
    #[serde(deserialize_with = "nullable")]
    pub peak_thrust_norm: f64,
    /// Largest |nu| [V].
    #[serde(deserialize_with = "nullable")]
    pub peak_voltage: f64,
    /// Eq. (63): sum over applied commands of u_k^T u_k dt [m^2/s^3].
    #[serde(deserialize_with = "nullable")]
    pub isv: f64,
    /// Control steps recorded (both ends included).
    pub samples: u64,
    /// Steps whose command the plant replaced by its safe command.
    pub safe_mode_steps: u64,
    /// Applied commands the plant clipped to its `[actuators]` limits.
    pub clipped_commands: u64,
    /// Largest tether length error norm ||l - l_d|| over the run [m] (Eq. 20's limit: 2 m).
    #[serde(deserialize_with = "nullable")]
    pub peak_tether_error_norm: f64,
    /// Largest satellite position error norm ||r - r^d|| over the run [m] (Eq. 21's: 1 m).
    #[serde(deserialize_with = "nullable")]
    pub peak_position_error_norm: f64,
    /// The navigation filter's estimation error, when the run flies the filter (absent
    /// otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub estimation: Option<Estimation>,
    /// The scenario's `[faults]` fault, when it has one (absent otherwise).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault: Option<FaultRecord>,
    /// When the controller's fault detector took a level's learned term off (the first
    /// command with `TETHER_FAULT_DETECTED` / `SATELLITE_FAULT_DETECTED`); absent when it never
    /// did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fault_detection: Option<FaultDetection>,
    /// When the safety monitor dropped the controller to PD only [s] (the first command with
    /// `MONITOR_TRIPPED`); absent when it never did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub monitor_tripped_at: Option<f64>,
    /// When the controller held the deployment (a jammed reel: the first command with
    /// `DEPLOYMENT_HELD`) and at what length; absent when it never did. Every error figure is
    /// against the held reference from then on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub deployment_held: Option<DeploymentHeld>,
    /// When the controller closed a thrust axis's latch valve (the first command with a
    /// `VALVES_CLOSED` bit: a stuck thruster isolated, the axis lost from then on); absent
    /// when it never did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thruster_isolated: Option<ThrusterIsolated>,
    /// When and along which orbit axis the formation rode the common disturbance (the first
    /// command with a `RIDES` bit, `[fault_detection] ride`), and the largest offset of the
    /// ridden reference from the planned one; absent when it never did. Every error figure is
    /// against the ridden reference from then on.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub formation_rides: Option<FormationRides>,
}

/// When and along which axis the formation rode the common disturbance.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FormationRides {
    /// [s]
    pub at: f64,
    /// The orbit axis: 0 (x) or 1 (y).
    pub axis: usize,
    /// The largest |offset| of every satellite's reference along the axis from the planned
    /// one (the formation's mean deviation) [m].
    pub peak_offset: f64,
}

/// When and on which thrust axis a latch valve was closed.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ThrusterIsolated {
    /// [s]
    pub at: f64,
    /// The thrust axis 0..6 (ux1, uy1, .. uy3).
    pub axis: usize,
}

/// When and at what length the deployment was held.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DeploymentHeld {
    /// [s]
    pub at: f64,
    /// Every tether's reference length from then on [m].
    pub length: f64,
}

/// The injected fault, as the report names it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FaultRecord {
    /// `[faults] kind`.
    pub kind: String,
    /// The level it strikes: "satellite" or "tether".
    pub level: String,
    /// The thrust axis, reel or tether.
    pub axis: usize,
    /// From when [s].
    pub time: f64,
    /// In words.
    pub description: String,
}

/// When each level's fault was detected [s] (`None`: not on that level).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct FaultDetection {
    pub tether_at: Option<f64>,
    pub satellite_at: Option<f64>,
}

impl Report {
    /// When the detector found the fault's own level failing [s], if it did at or after the
    /// fault's time (a detection before it, or on the other level, is a false alarm).
    pub fn fault_detected_at(&self) -> Option<f64> {
        let f = self.fault.as_ref()?;
        let d = self.fault_detection.as_ref()?;
        let at = if f.level == "tether" {
            d.tether_at
        } else {
            d.satellite_at
        }?;
        (at >= f.time - 1e-9).then_some(at)
    }

    /// Whether the detector fired where no fault was active: with no fault, or before the
    /// fault's time, or on the level the fault does not strike.
    pub fn false_alarm(&self) -> bool {
        let Some(d) = self.fault_detection.as_ref() else {
            return false;
        };
        let Some(f) = self.fault.as_ref() else {
            return true;
        };
        let early = |at: Option<f64>| at.is_some_and(|t| t < f.time - 1e-9);
        let (own, other) = if f.level == "tether" {
            (d.tether_at, d.satellite_at)
        } else {
            (d.satellite_at, d.tether_at)
        };
        early(own) || other.is_some_and(|t| t < f.time - 1e-9)
    }
}

impl Band {
    /// True when at least one steady-state sample was added (t >= settle_time).
    pub fn has_steady_state(&self) -> bool {
        self.ss_min <= self.ss_max
    }
}

impl Report {
    /// True when the run reached settle_time, so the steady-state (`ss_*`) figures mean
    /// something; a run that ended earlier has none (its `ss_*` are the empty range).
    pub fn has_steady_state(&self) -> bool {
        self.position_error.has_steady_state()
    }
}

/// Accumulates a [`Report`] step by step.
#[derive(Debug, Clone)]
pub struct ReportBuilder {
    settle_time: f64,
    dt: f64,
    r: Report,
    /// Per group (position, velocity, length, reel speed), when the run flies the filter.
    estimation: Option<([ErrorSums; 4], u64)>,
}

impl ReportBuilder {
    pub fn new(settle_time: f64, dt: f64) -> ReportBuilder {
        ReportBuilder {
            settle_time,
            dt,
            r: Report {
                tether_length_error: Band::EMPTY,
                reel_speed_error: Band::EMPTY,
                position_error: Band::EMPTY,
                velocity_error: Band::EMPTY,
                elongation: Elongation {
                    min: f64::INFINITY,
                    max: f64::NEG_INFINITY,
                    ss_min: f64::INFINITY,
                    ss_max: f64::NEG_INFINITY,
                },
                peak_tension: 0.0,
                peak_thrust: 0.0,
                peak_thrust_norm: 0.0,
                peak_voltage: 0.0,
                isv: 0.0,
                samples: 0,
                safe_mode_steps: 0,
                clipped_commands: 0,
                peak_tether_error_norm: 0.0,
                peak_position_error_norm: 0.0,
                estimation: None,
                fault: None,
                fault_detection: None,
                monitor_tripped_at: None,
                deployment_held: None,
                thruster_isolated: None,
                formation_rides: None,
            },
            estimation: None,
        }
    }

    /// Names the scenario's fault in the report.
    pub fn with_fault(&mut self, fault: &crate::plant::faults::Fault) {
        self.r.fault = Some(FaultRecord {
            kind: fault.kind.name().to_string(),
            level: fault.kind.level().to_string(),
            axis: fault.kind.axis(),
            time: fault.time,
            description: fault.describe(),
        });
    }

    /// Adds the navigation filter's estimation error to the report.
    pub fn with_estimation(&mut self) {
        self.estimation = Some(([ErrorSums::default(); 4], 0));
    }

    /// Adds one control step; `applied` says whether its command was held over a period (false
    /// for the final state, whose command is computed but never applied).
    pub fn add(&mut self, row: &Row<'_>, applied: bool) {
        let steady = row.state.t >= self.settle_time - 1e-9 * self.dt;
        let r = &mut self.r;
        let (s, rf, c) = (row.state, row.reference, row.command);
        let (mut el, mut er) = (0.0, 0.0);
        for j in 0..3 {
            el += (s.tether_length(j) - rf.l).powi(2);
        }
        for k in 0..6 {
            er += (s.positions()[k] - rf.r[k]).powi(2);
        }
        r.peak_tether_error_norm = r.peak_tether_error_norm.max(el.sqrt());
        r.peak_position_error_norm = r.peak_position_error_norm.max(er.sqrt());
        for j in 0..3 {
            r.tether_length_error.add(s.tether_length(j) - rf.l, steady);
            r.reel_speed_error.add(s.reel_speed(j) - rf.ldot, steady);
            r.peak_voltage = r.peak_voltage.max(c.nu[j].abs());
            r.peak_tension = r.peak_tension.max(row.tensions[j]);
        }
        let (pos, vel) = (s.positions(), s.velocities());
        for k in 0..6 {
            r.position_error.add(pos[k] - rf.r[k], steady);
            r.velocity_error.add(vel[k] - rf.v[k], steady);
            r.peak_thrust = r.peak_thrust.max(c.u[k].abs());
        }
        for i in 0..3 {
            let [ux, uy] = c.thrust(i);
            r.peak_thrust_norm = r.peak_thrust_norm.max((ux * ux + uy * uy).sqrt());
        }
        for e in row.elongations() {
            r.elongation.min = r.elongation.min.min(e);
            r.elongation.max = r.elongation.max.max(e);
            if steady {
                r.elongation.ss_min = r.elongation.ss_min.min(e);
                r.elongation.ss_max = r.elongation.ss_max.max(e);
            }
        }
        if applied {
            r.isv += c.u.iter().map(|v| v * v).sum::<f64>() * self.dt;
            if c.flags & msgs::command_flags::SAFE_MODE != 0 {
                r.safe_mode_steps += 1;
            }
        }
        r.samples += 1;
        if c.flags & msgs::command_flags::MONITOR_TRIPPED != 0 && r.monitor_tripped_at.is_none() {
            r.monitor_tripped_at = Some(s.t);
        }
        let valves = c.flags & msgs::command_flags::VALVES_CLOSED;
        if valves != 0 && r.thruster_isolated.is_none() {
            r.thruster_isolated = Some(ThrusterIsolated {
                at: s.t,
                axis: (0..6)
                    .find(|&k| valves & msgs::command_flags::valve_closed(k) != 0)
                    .unwrap_or(0),
            });
        }
        let detected = |bit: u32| c.flags & bit != 0;
        for (bit, tether) in [
            (msgs::command_flags::TETHER_FAULT_DETECTED, true),
            (msgs::command_flags::SATELLITE_FAULT_DETECTED, false),
        ] {
            if detected(bit) {
                let d = r.fault_detection.get_or_insert(FaultDetection {
                    tether_at: None,
                    satellite_at: None,
                });
                let slot = if tether {
                    &mut d.tether_at
                } else {
                    &mut d.satellite_at
                };
                slot.get_or_insert(s.t);
            }
        }
        if let (Some((sums, steps)), Some(est)) = (self.estimation.as_mut(), row.estimate) {
            if est.iter().all(|v| v.is_finite()) {
                *steps += 1;
                let groups = [(0, 6), (6, 6), (12, 3), (15, 3)];
                for (g, &(first, count)) in sums.iter_mut().zip(groups.iter()) {
                    let range = first..first + count;
                    let values = est[range.clone()]
                        .iter()
                        .zip(&row.measured.y[range.clone()])
                        .zip(&s.y[range]);
                    for ((est, measured), truth) in values {
                        let e = est - truth;
                        let raw = measured - truth;
                        g.sq += e * e;
                        g.max = g.max.max(e.abs());
                        g.raw_sq += raw * raw;
                        g.raw_max = g.raw_max.max(raw.abs());
                        g.n += 1;
                    }
                }
            }
        }
    }

    /// The deployment was held from `at` [s] at `length` [m].
    pub fn held(&mut self, at: f64, length: f64) {
        self.r.deployment_held = Some(DeploymentHeld { at, length });
    }

    /// The formation rides the common disturbance along orbit axis `axis` from `at` [s].
    pub fn rides(&mut self, at: f64, axis: usize) {
        self.r.formation_rides = Some(FormationRides {
            at,
            axis,
            peak_offset: 0.0,
        });
    }

    /// The ridden reference's offset from the planned one at this step [m].
    pub fn ride_offset(&mut self, offset: f64) {
        if let Some(r) = self.r.formation_rides.as_mut() {
            r.peak_offset = r.peak_offset.max(offset.abs());
        }
    }

    /// Counts one applied command that the plant clipped.
    pub fn count_clipped(&mut self) {
        self.r.clipped_commands += 1;
    }

    pub fn finish(mut self) -> Report {
        if let Some((g, steps)) = self.estimation {
            self.r.estimation = Some(Estimation {
                position: g[0].finish(),
                velocity: g[1].finish(),
                length: g[2].finish(),
                reel_speed: g[3].finish(),
                steps,
            });
        }
        self.r
    }
}

impl Report {
    /// A readable table of the figures.
    pub fn table(&self) -> String {
        let mut s = String::new();
        let band = |s: &mut String, name: &str, unit: &str, b: &Band| {
            s.push_str(&format!(
                "  {name:<22} {:>+10.4} .. {:>+9.4} {unit:<5}  t>=settle: {:>+10.4} .. {:>+9.4}  max|.| {:.4}\n",
                b.min, b.max, b.ss_min, b.ss_max, b.ss_max_abs
            ));
        };
        band(
            &mut s,
            "tether length error",
            "m",
            &self.tether_length_error,
        );
        band(&mut s, "reel speed error", "m/s", &self.reel_speed_error);
        band(&mut s, "position error", "m", &self.position_error);
        band(&mut s, "velocity error", "m/s", &self.velocity_error);
        let e = &self.elongation;
        s.push_str(&format!(
            "  {:<22} {:>+10.2e} .. {:>+9.2e} {:<5}  t>=settle: {:>+10.2e} .. {:>+9.2e}\n",
            "elongation dist/l-1", e.min, e.max, "", e.ss_min, e.ss_max
        ));
        s.push_str(&format!(
            "  {:<22} {:>10.4} N\n",
            "peak tension", self.peak_tension
        ));
        s.push_str(&format!(
            "  {:<22} {:>10.4} m/s^2 (largest component; per-satellite norm {:.4})\n",
            "peak thrust", self.peak_thrust, self.peak_thrust_norm
        ));
        s.push_str(&format!(
            "  {:<22} {:>10.4} V\n",
            "peak voltage", self.peak_voltage
        ));
        s.push_str(&format!(
            "  {:<22} {:>10.4} m^2/s^3\n",
            "ISV (Eq. 63)", self.isv
        ));
        if let Some(e) = &self.estimation {
            s.push_str(&format!(
                "  navigation filter      estimate RMS / max, raw measurement RMS / max ({} steps)\n",
                e.steps
            ));
            for (name, unit, g) in [
                ("position", "m", &e.position),
                ("velocity", "m/s", &e.velocity),
                ("tether length", "m", &e.length),
                ("reel speed", "m/s", &e.reel_speed),
            ] {
                s.push_str(&format!(
                    "    {name:<20} {:>10.3e} / {:>9.3e} {unit:<5} raw {:>10.3e} / {:>9.3e}\n",
                    g.rms, g.max, g.raw_rms, g.raw_max
                ));
            }
        }
        if self.clipped_commands > 0 {
            s.push_str(&format!(
                "  {:<22} {:>10} of {} applied commands\n",
                "clipped commands",
                self.clipped_commands,
                self.samples.saturating_sub(1)
            ));
        }
        s
    }
}
