//! One sample flown by one arm: the controller the arm says, the sample's scenario, the
//! report figures and whether a pass criterion or a termination limit was crossed.
use std::io::Write;

use controller::core::policy::{LoadError, SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::{Controller, Reference, ReferenceParams};
use serde_json::{Map, Value};

use controller::batch::{step_lanes, LaneBuffers};
use msgs::{Command, State};

use plant::lanes::Lanes;
use plant::simulation::Simulation;
use plant_sim::closed_loop::pass::{PassFigures, PassJudge};
use plant_sim::closed_loop::period::{sensors_of, ClosedLoop, Pilot};
use plant_sim::closed_loop::report::Report;
use plant_sim::closed_loop::runlog::RunLog;
use plant_sim::closed_loop::runner::{run_in_process, Recorder, RunError};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::sensors::{NormalMemo, Sensors};

use super::arm::Arm;

/// Eq. (20)'s termination limit on ||l - l_d|| [m].
pub const TETHER_LIMIT: f64 = 2.0;
/// Eq. (21)'s termination limit on ||r - r^d|| [m].
pub const SATELLITE_LIMIT: f64 = 1.0;

/// What one arm did on one sample.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub report: Report,
    /// Why the run failed (criteria crossed, or the control core stopped it); empty: passed.
    pub reasons: Vec<String>,
}

impl Outcome {
    /// The report's figures plus `failed` (and `reason` when failed), as samples.jsonl holds them.
    pub fn to_json(&self) -> Map<String, Value> {
        let mut m = match serde_json::to_value(&self.report) {
            Ok(Value::Object(m)) => m,
            _ => Map::new(),
        };
        // The fault and the detections as two figures: when the fault's own level was found
        // failing (null: never; absent: no fault), and whether the detector fired where no
        // fault was active.
        m.remove("fault");
        m.remove("fault_detection");
        if self.report.fault.is_some() {
            m.insert(
                "fault_detected_at".into(),
                self.report
                    .fault_detected_at()
                    .map_or(Value::Null, Value::from),
            );
        }
        m.insert("false_alarm".into(), Value::Bool(self.report.false_alarm()));
        m.insert("failed".into(), Value::Bool(!self.reasons.is_empty()));
        if !self.reasons.is_empty() {
            m.insert("reason".into(), Value::String(self.reasons.join("; ")));
        }
        m
    }
}

/// The policies `arm` flies, loaded into the control core's networks.
pub fn load_policies(arm: &Arm) -> Result<Vec<AnyPolicy>, PolicyLoadError> {
    let mut v = Vec::new();
    if let Some(b) = &arm.tether {
        let mut m = TetherMlp::boxed();
        m.load_bytes(b).map_err(PolicyLoadError::Tether)?;
        v.push(AnyPolicy::Tether(m));
    }
    if let Some(b) = &arm.satellite {
        let mut m = SatelliteMlp::boxed();
        m.load_bytes(b).map_err(PolicyLoadError::Satellite)?;
        v.push(AnyPolicy::Satellite(m));
    }
    Ok(v)
}

/// Why an arm's policy file does not load into the control core's network (the reason says
/// what the file holds and what the network takes).
#[derive(Debug, Clone, PartialEq)]
pub enum PolicyLoadError {
    Tether(LoadError),
    Satellite(LoadError),
}

impl std::fmt::Display for PolicyLoadError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            PolicyLoadError::Tether(e) => write!(f, "the tether policy does not load: {e}"),
            PolicyLoadError::Satellite(e) => write!(f, "the satellite policy does not load: {e}"),
        }
    }
}

impl std::error::Error for PolicyLoadError {}

/// The controller `arm` flies on `scenario`: the control core with the arm's policies, and
/// its fixed gain, scheduled gain or LQR as the core's extra law, its reel law as the core's
/// tether law.
pub fn controller_for(arm: &Arm, scenario: &Scenario) -> Controller {
    let mut c = scenario.controller();
    for p in load_policies(arm).expect("loaded once when the spec was checked") {
        c.activate(p);
    }
    let law = arm.plan.extra_law(scenario);
    c.set_extra_law(law.expect("the arm's law was made once when the spec was checked"));
    c.set_disturbance_feed_forward(arm.plan.satellite_law.and_then(|l| l.feed_forward()));
    arm.plan.set_base(&mut c);
    c.set_tether_law(arm.plan.tether_law(scenario));
    c
}

/// Flies `scenario` with `arm`, writing the trace into `trace` when given.
pub fn fly<W: Write>(
    arm: &Arm,
    scenario: &Scenario,
    trace: Option<W>,
) -> std::io::Result<(Outcome, Option<W>)> {
    fly_logged(arm, scenario, trace, None)
}

/// [`fly`], writing every step into `log` too (`run.mcap` of a replay) when given.
pub fn fly_logged<W: Write>(
    arm: &Arm,
    scenario: &Scenario,
    trace: Option<W>,
    log: Option<RunLog>,
) -> std::io::Result<(Outcome, Option<W>)> {
    let mut c = controller_for(arm, scenario);
    let mut rec = Recorder::new(scenario, trace, 1)?;
    if let Some(log) = log {
        rec = rec.with_log(log);
    }
    let run = run_in_process(scenario, &mut c, &mut rec);
    let (report, sink) = rec.finish()?;
    let mut reasons = Vec::new();
    if let Err(e) = run {
        reasons.push(e.to_string());
    }
    reasons.extend(crossed(scenario, &report));
    Ok((Outcome { report, reasons }, sink))
}

/// [`fly`] of every scenario of `scenarios` at once, without traces: one lane per scenario, the
/// plants integrated together ([`Lanes`]), the controllers stepped together with their policy
/// forwards batched ([`step_lanes`]). Every lane flies exactly what [`fly`] flies on its
/// scenario (the same operations in the same order), so each outcome is [`fly`]'s, bit for bit.
/// A lane whose run ends early (its scenario is shorter, or the control core stopped it) stops
/// there while the others fly on.
///
/// `memos` holds one [`NormalMemo`] per scenario: the sensor noise its lane draws is kept there,
/// and read back by the next call with the same scenarios (the next arm of the same samples),
/// which then draws none of it again.
pub fn fly_lanes(
    arm: &Arm,
    scenarios: &[&Scenario],
    memos: &mut [NormalMemo],
) -> std::io::Result<Vec<Outcome>> {
    assert_eq!(memos.len(), scenarios.len(), "one memo per scenario");
    let cores: Vec<Controller> = scenarios.iter().map(|s| controller_for(arm, s)).collect();
    let lanes = Lanes::new(scenarios.iter().map(|s| s.simulation()).collect());
    let sensors: Vec<Sensors> = scenarios
        .iter()
        .zip(memos.iter_mut())
        .map(|(s, m)| sensors_of(s).with_memo(std::mem::take(m)))
        .collect();
    let recs = scenarios
        .iter()
        .map(|s| Recorder::<std::io::Sink>::new(s, None, 1))
        .collect::<std::io::Result<Vec<_>>>()?;
    let mut pilot = LanePilot {
        commands: vec![Command::ZERO; cores.len()],
        cores,
        buf: LaneBuffers::default(),
        results: Vec::with_capacity(scenarios.len()),
        recs,
        reference: None,
    };
    let mut closed = ClosedLoop::new(lanes, sensors);
    let ends = closed.run(&mut pilot);
    for (m, s) in memos.iter_mut().zip(closed.into_sensors()) {
        *m = s.into_memo();
    }
    let mut out = Vec::with_capacity(scenarios.len());
    for ((rec, end), scenario) in pilot.recs.into_iter().zip(ends).zip(scenarios) {
        let (report, _) = rec.finish()?;
        let mut reasons = Vec::new();
        if let Err(e) = end {
            reasons.push(e.to_string());
        }
        reasons.extend(crossed(scenario, &report));
        out.push(Outcome { report, reasons });
    }
    Ok(out)
}

/// The campaign lanes' part of a period: the controllers stepped together (their policy
/// forwards batched, [`step_lanes`]), each lane into its recorder.
struct LanePilot {
    cores: Vec<Controller>,
    /// The commands [`step_lanes`] wrote, by lane.
    commands: Vec<Command>,
    buf: LaneBuffers,
    results: Vec<Option<Result<(), controller::StepError>>>,
    recs: Vec<Recorder<std::io::Sink>>,
    /// The reference of lanes at one time, computed once for them.
    reference: Option<(u64, ReferenceParams, Reference)>,
}

impl Pilot for LanePilot {
    type Error = RunError;

    fn batch(&mut self, seen: &[Option<State>]) {
        step_lanes(
            &mut self.cores,
            seen,
            &mut self.commands,
            &mut self.buf,
            &mut self.results,
        );
    }

    fn command(
        &mut self,
        l: usize,
        truth: &State,
        _: &mut State,
        out: &mut Command,
    ) -> Result<bool, RunError> {
        match self.results[l].take() {
            Some(Ok(())) => {
                *out = self.commands[l];
                Ok(true)
            }
            Some(Err(source)) => Err(RunError::Control {
                step: truth.step,
                source,
            }),
            None => unreachable!("step_lanes answers every lane it was given"),
        }
    }

    fn record(
        &mut self,
        l: usize,
        sim: &Simulation,
        truth: &State,
        seen: &State,
        applied: &Command,
        clipped: bool,
    ) -> Result<(), RunError> {
        let (t, p) = (truth.t, *self.recs[l].reference_params());
        let reference = match &self.reference {
            Some((bits, q, r)) if *bits == t.to_bits() && *q == p => *r,
            _ => {
                let r = Reference::at(t, &p);
                self.reference = Some((t.to_bits(), p, r));
                r
            }
        };
        Ok(self.recs[l].record_applied_at(sim, truth, seen, applied, clipped, &reference)?)
    }
}

/// The pass criteria and termination limits `report` crossed, each in a few words.
pub fn crossed(scenario: &Scenario, r: &Report) -> Vec<String> {
    let mut v = Vec::new();
    if r.peak_tether_error_norm > TETHER_LIMIT {
        v.push(format!(
            "termination: ||l - l_d|| reached {:.4} m > {TETHER_LIMIT} m",
            r.peak_tether_error_norm
        ));
    }
    if r.peak_position_error_norm > SATELLITE_LIMIT {
        v.push(format!(
            "termination: ||r - r^d|| reached {:.4} m > {SATELLITE_LIMIT} m",
            r.peak_position_error_norm
        ));
    }
    v.extend(scenario.pass.failures(&PassFigures {
        report: r,
        steady: r.has_steady_state(),
        missed_commands: None,
        safe_mode_steps: r.safe_mode_steps,
    }));
    v
}
