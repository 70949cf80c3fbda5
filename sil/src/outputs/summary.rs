//! summary.json of a SIL run: what ran and how it went ([`Summary`]).
use plant_sim::closed_loop::serve::ServeStats;
use serde_json::Value;

use super::trace::TraceCheck;
use super::Collected;
use crate::record::{
    Envelope, Faults, Firmware, PassCriteria, PolicyFlown, PolicySignatures, ReallocationFigures,
    SteadyState, StoreEvent, Summary, SUMMARY_VERSION,
};

/// What [`super::write_all`] read back from the run's files and judged, for summary.json.
pub(super) struct Facts<'a> {
    /// `lockstep` or `realtime`.
    pub mode: &'static str,
    /// pil.json of a `--controller pil` run (null otherwise).
    pub pil: Value,
    pub trace: TraceCheck,
    pub steps_planned: u64,
    /// plant.json's `stats` (`None`: the plant did not report them).
    pub stats: Option<&'a ServeStats>,
    /// controller.log.
    pub log: &'a str,
    pub timing_malformed: usize,
    pub plant_wall: Option<f64>,
    /// Simulated time the trace reached [s].
    pub sim_s: f64,
    pub passed: bool,
    pub monitor_trip: Option<&'a str>,
    /// Why the run has no steady-state figures, if it has none.
    pub no_steady: Option<String>,
    /// plant.json's `report` (steady-state figures null without a steady state).
    pub report: Value,
    /// plant.json's `live` (null without a live view).
    pub live: Value,
    /// The run's MCAP log, when the plant wrote one.
    pub mcap: Option<&'static str>,
}

/// summary.json (its `link` is added by [`super::write_all`] for a run across two hosts).
pub(super) fn summary(ctx: &Collected, facts: Facts) -> Summary {
    let Facts {
        mode,
        pil,
        trace,
        steps_planned,
        stats,
        log,
        timing_malformed,
        plant_wall,
        sim_s,
        passed,
        monitor_trip,
        no_steady,
        report,
        live,
        mcap,
    } = facts;
    let stat = |f: fn(&ServeStats) -> u64| stats.map(f);
    let pass = &ctx.scenario.pass;
    Summary {
        controller: ctx.controller.name(),
        controller_exits: ctx.controller_events.clone(),
        controller_restarts: ctx.restarts,
        deadline_misses: stat(|s| s.deadline_misses),
        envelope: Envelope {
            first_exit: log
                .lines()
                .find(|l| l.contains("envelope: first exit"))
                .map(|l| {
                    l.trim_start_matches("controller: envelope: first exit at ")
                        .to_string()
                }),
            first_exit_step: trace.first_outside_step,
            satellite_steps_outside: trace.satellite_outside,
            tether_steps_outside: trace.tether_outside,
        },
        failures: ctx.failures.clone(),
        faults: faults(ctx, &report),
        // The firmware ELF a PIL run flies (null in a SIL run).
        firmware: ctx.firmware.map(|f| Firmware {
            file: f.file.display().to_string(),
            sha256: f.sha256.clone(),
            source: f.source.clone(),
        }),
        late_commands: stat(|s| s.late_commands),
        link: None,
        live,
        mcap,
        missed_commands: stat(|s| s.missed_commands),
        mode,
        monitor_trip: monitor_trip.map(str::to_string),
        non_finite_trace_values: trace.non_finite,
        pass_criteria: PassCriteria {
            max_missed_commands: pass.max_missed_commands,
            max_peak_tension: pass.max_peak_tension,
            max_position_error: pass.max_position_error,
            max_safe_mode_steps: pass.max_safe_mode_steps,
            max_tether_length_error: pass.max_tether_length_error,
            min_peak_tension: pass.min_peak_tension,
        },
        passed,
        pil,
        plant_loop_wall_s: plant_wall,
        policies: ctx.policies.to_json(),
        policies_flown: policies_flown(ctx, log),
        policy_signatures: match ctx.trust {
            None => PolicySignatures {
                status: "unsigned",
                trust_file: None,
                trusted_key: None,
            },
            Some(t) => PolicySignatures {
                status: "signed",
                trust_file: Some(t.file.display().to_string()),
                trusted_key: Some(t.key_id.clone()),
            },
        },
        policy_store: store_events(log),
        policy_swaps: ctx.policy_swaps.to_vec(),
        prefix: ctx.prefix.to_string(),
        rejected_commands: stat(|s| s.rejected_commands),
        report,
        republished_states: stat(|s| s.republished_states),
        safe_mode_entries: stat(|s| s.safe_mode_entries),
        safe_mode_steps: stat(|s| s.safe_mode_steps),
        scenario: ctx.scenario.name.clone(),
        scenario_file: ctx.scenario_path.map(|p| p.display().to_string()),
        sequence_gaps: stat(|s| s.sequence_gaps),
        speedup_vs_realtime: plant_wall.map(|w| sim_s / w),
        steady_state: SteadyState {
            available: no_steady.is_none(),
            reason: no_steady,
        },
        steps: trace.rows,
        steps_planned,
        stopped_by_signal: stats.map(|s| s.stopped_by_signal),
        timing_malformed_lines: timing_malformed,
        trace_malformed_lines: trace.malformed,
        trace_rows: trace.rows,
        trace_safe_mode_rows: trace.safe_rows,
        unexpected_commands: stat(|s| s.unexpected_commands),
        version: SUMMARY_VERSION,
        wall_s: ctx.wall_s,
    }
}

/// summary.json's `faults`: the fault detector (the controller process's or the PIL
/// firmware's) and what it found, from plant.json's `report`.
fn faults(ctx: &Collected, report: &Value) -> Faults {
    let detection = ctx.scenario.fault_detection.as_ref();
    let field = |k: &str| report.get(k).cloned();
    Faults {
        detected: field("fault_detection").unwrap_or(Value::Null),
        detector: detection.is_some(),
        injected: field("fault").unwrap_or(Value::Null),
        // A latch valve the controller closed (`[actuators] latch_valves`): when, which axis.
        isolated: field("thruster_isolated"),
        // What a thrust detection asks of the failing satellite's tethers.
        reallocation: detection.map(|d| ReallocationFigures {
            gain: d.reallocation.gain,
            max_shift_m: d.reallocation.max_shift,
        }),
        // The formation rode the common disturbance along a lost axis
        // (`[fault_detection] ride`).
        rides: field("formation_rides"),
    }
}

/// summary.json's `policy_store`: what each controller start did with the run's policy store,
/// from controller.log's `policy store:` lines (`resumed` or `refused`, the level, the hash,
/// the line).
pub(super) fn store_events(log: &str) -> Vec<StoreEvent> {
    log.lines()
        .filter_map(|l| l.split_once("policy store: ").map(|(_, rest)| rest))
        .filter_map(|rest| {
            let w: Vec<&str> = rest.split_whitespace().take(4).collect();
            match w[..] {
                [outcome @ ("resumed" | "refused"), role, "policy", hash] => Some(StoreEvent {
                    detail: rest.to_string(),
                    hash: (hash != "--------").then(|| hash.to_string()),
                    outcome: outcome.to_string(),
                    role: role.to_string(),
                }),
                _ => None,
            }
        })
        .collect()
}

/// summary.json's `policies_flown`: every policy that flew in the run and where it came from,
/// in order: the start policies, each accepted swap, each policy a restarted controller
/// resumed from the policy store.
pub(super) fn policies_flown(ctx: &Collected, log: &str) -> Vec<PolicyFlown> {
    let plan = ctx.policies;
    let mut v = Vec::new();
    for (role, p) in [("tether", &plan.tether), ("satellite", &plan.satellite)] {
        if let Some(p) = p {
            v.push(PolicyFlown {
                from_step: Some(0),
                hash: Some(format!("{:08x}", p.hash)),
                role: Some(role.to_string()),
                source: format!("start policy {} ({})", p.file.display(), p.source),
            });
        }
    }
    for s in ctx.policy_swaps.iter().filter(|s| s.accepted()) {
        let file = s.file.as_ref().map(|f| format!(" {f}")).unwrap_or_default();
        v.push(PolicyFlown {
            from_step: s.at_step,
            hash: s.hash.clone(),
            // A `--swap`'s slot is the controller's to read from the file: null here.
            role: s.role.clone().flatten(),
            source: format!("swap{file} ({})", s.source),
        });
    }
    for e in store_events(log)
        .into_iter()
        .filter(|e| e.outcome == "resumed")
    {
        v.push(PolicyFlown {
            from_step: None,
            hash: e.hash,
            role: Some(e.role),
            source: "the policy store, resumed by a restarted controller".to_string(),
        });
    }
    v
}
