//! summary.json of a SIL run: what ran and how it went.
use serde_json::{json, Value};

use super::trace::TraceCheck;
use super::Collected;

/// What [`super::write_all`] read back from the run's files and judged, for summary.json.
pub(super) struct Facts<'a> {
    /// `lockstep` or `realtime`.
    pub mode: &'static str,
    /// pil.json of a `--controller pil` run (null otherwise).
    pub pil: Value,
    pub trace: TraceCheck,
    pub steps_planned: u64,
    /// plant.json's `stats`.
    pub stats: &'a Value,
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
}

/// The figure `k` of plant.json's `stats`, null when the plant did not report it.
pub(super) fn stat(stats: &Value, k: &str) -> Value {
    stats.get(k).cloned().unwrap_or(Value::Null)
}

/// summary.json.
pub(super) fn summary(ctx: &Collected, facts: Facts) -> Value {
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
    } = facts;
    let stat = |k: &str| stat(stats, k);
    // The fault detector (the controller process's or the PIL firmware's) and what it found.
    let detector = ctx.scenario.fault_detection.is_some();
    // What a thrust detection asks of the failing satellite's tethers (null: no detector).
    let reallocation = match &ctx.scenario.fault_detection {
        Some(d) if detector => json!({
            "gain": d.reallocation.gain,
            "max_shift_m": d.reallocation.max_shift,
        }),
        _ => Value::Null,
    };
    let mut faults = json!({
        "detector": detector,
        "reallocation": reallocation,
        "injected": report.get("fault").cloned().unwrap_or(Value::Null),
        "detected": report.get("fault_detection").cloned().unwrap_or(Value::Null),
    });
    // A latch valve the controller closed (`[actuators] latch_valves`): when and on which axis.
    if let Some(v) = report.get("thruster_isolated") {
        faults["isolated"] = v.clone();
    }
    // The formation rode the common disturbance along a lost axis (`[fault_detection] ride`).
    if let Some(v) = report.get("formation_rides") {
        faults["rides"] = v.clone();
    }
    // The firmware ELF a PIL run flies (null in a SIL run).
    let firmware = ctx.firmware.map_or(Value::Null, |f| {
        json!({
            "file": f.file.display().to_string(),
            "sha256": f.sha256,
            "source": f.source,
        })
    });
    let mut summary = json!({
        "mode": mode,
        "controller": ctx.controller.name(),
        "pil": pil,
        "scenario": ctx.scenario.name,
        "scenario_file": ctx.scenario_path.map(|p| p.display().to_string()),
        "prefix": ctx.prefix,
        "steps": trace.rows,
        "steps_planned": steps_planned,
        "controller_restarts": ctx.restarts,
        "controller_exits": ctx.controller_events,
        "missed_commands": stat("missed_commands"),
        "late_commands": stat("late_commands"),
        "rejected_commands": stat("rejected_commands"),
        "unexpected_commands": stat("unexpected_commands"),
        "envelope": {
            "tether_steps_outside": trace.tether_outside,
            "satellite_steps_outside": trace.satellite_outside,
            "first_exit_step": trace.first_outside_step,
            "first_exit": log
                .lines()
                .find(|l| l.contains("envelope: first exit"))
                .map(|l| l.trim_start_matches("controller: envelope: first exit at ").to_string()),
        },
        "safe_mode_steps": stat("safe_mode_steps"),
        "safe_mode_entries": stat("safe_mode_entries"),
        "sequence_gaps": stat("sequence_gaps"),
        "republished_states": stat("republished_states"),
        "deadline_misses": stat("deadline_misses"),
        "stopped_by_signal": stat("stopped_by_signal"),
        "trace_rows": trace.rows,
        "trace_safe_mode_rows": trace.safe_rows,
        "non_finite_trace_values": trace.non_finite,
        "trace_malformed_lines": trace.malformed,
        "timing_malformed_lines": timing_malformed,
        "wall_s": ctx.wall_s,
        "plant_loop_wall_s": plant_wall,
        "speedup_vs_realtime": plant_wall.map(|w| sim_s / w),
        "passed": passed,
        "failures": ctx.failures,
        "pass_criteria": {
            "max_position_error": ctx.scenario.pass.max_position_error,
            "max_tether_length_error": ctx.scenario.pass.max_tether_length_error,
            "max_peak_tension": ctx.scenario.pass.max_peak_tension,
            "min_peak_tension": ctx.scenario.pass.min_peak_tension,
            "max_missed_commands": ctx.scenario.pass.max_missed_commands,
            "max_safe_mode_steps": ctx.scenario.pass.max_safe_mode_steps,
        },
        "policies": ctx.policies.to_json(),
        "policy_signatures": match ctx.trust {
            None => json!({"status": "unsigned", "trusted_key": null, "trust_file": null}),
            Some(t) => json!({
                "status": "signed",
                "trusted_key": t.key_id,
                "trust_file": t.file.display().to_string(),
            }),
        },
        "policy_swaps": ctx.policy_swaps,
        "policy_store": store_events(log),
        "policies_flown": policies_flown(ctx, log),
        "monitor_trip": monitor_trip,
        "steady_state": {
            "available": no_steady.is_none(),
            "reason": no_steady,
        },
        "report": report,
    });
    summary["faults"] = faults;
    summary["firmware"] = firmware;
    summary
}

/// summary.json's `policy_store`: what each controller start did with the run's policy store,
/// from controller.log's `policy store:` lines (`resumed` or `refused`, the level, the hash,
/// the line).
pub(super) fn store_events(log: &str) -> Vec<Value> {
    log.lines()
        .filter_map(|l| l.split_once("policy store: ").map(|(_, rest)| rest))
        .filter_map(|rest| {
            let w: Vec<&str> = rest.split_whitespace().take(4).collect();
            match w[..] {
                [outcome @ ("resumed" | "refused"), role, "policy", hash] => Some(json!({
                    "outcome": outcome,
                    "role": role,
                    "hash": (hash != "--------").then_some(hash),
                    "detail": rest,
                })),
                _ => None,
            }
        })
        .collect()
}

/// summary.json's `policies_flown`: every policy that flew in the run and where it came from,
/// in order: the start policies, each accepted swap, each policy a restarted controller
/// resumed from the policy store.
pub(super) fn policies_flown(ctx: &Collected, log: &str) -> Vec<Value> {
    let plan = ctx.policies;
    let mut v = Vec::new();
    for (role, p) in [("tether", &plan.tether), ("satellite", &plan.satellite)] {
        if let Some(p) = p {
            v.push(json!({
                "role": role,
                "hash": format!("{:08x}", p.hash),
                "from_step": 0,
                "source": format!("start policy {} ({})", p.file.display(), p.source),
            }));
        }
    }
    for s in ctx
        .policy_swaps
        .iter()
        .filter(|s| s["outcome"] == "accepted")
    {
        let file = s["file"]
            .as_str()
            .map(|f| format!(" {f}"))
            .unwrap_or_default();
        v.push(json!({
            "role": s["role"],
            "hash": s["hash"],
            "from_step": s["at_step"],
            "source": format!("swap{file} ({})", s["source"].as_str().unwrap_or("pushed")),
        }));
    }
    for e in store_events(log)
        .into_iter()
        .filter(|e| e["outcome"] == "resumed")
    {
        v.push(json!({
            "role": e["role"],
            "hash": e["hash"],
            "from_step": Value::Null,
            "source": "the policy store, resumed by a restarted controller",
        }));
    }
    v
}
