//! The files of a SIL run: summary.json, timing.json, report.md and the plots.
use std::fmt::Write as _;
use std::path::Path;

use plant_sim::serve::TimeMode;
use plant_sim::timing::TimingFile;
use plant_sim::trace::TraceFile;
use serde_json::{json, Value};

use crate::launcher::{latencies, Collected, LaunchError, RunResult};
use crate::stats::Latency;

/// What the trace holds: its rows and how many values are not finite.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TraceCheck {
    pub rows: u64,
    pub non_finite: u64,
    pub safe_rows: u64,
    /// Lines that are not rows, a torn last line (a killed plant) aside.
    pub malformed: u64,
    /// Rows whose command flew with the tether / satellite policy outside its envelope (PD
    /// alone at that level), and the step of the first such row.
    pub tether_outside: u64,
    pub satellite_outside: u64,
    pub first_outside_step: Option<u64>,
}

/// Counts the rows of a trace and its non-finite values (NaN, inf).
pub fn check_trace(path: &Path) -> TraceCheck {
    let t = TraceFile::read(path).unwrap_or_default();
    let mut c = TraceCheck {
        malformed: t.skipped.iter().filter(|s| !s.torn).count() as u64,
        ..TraceCheck::default()
    };
    let flags_col = t.column("flags");
    let step_col = t.column("step");
    for fields in &t.rows {
        c.rows += 1;
        c.non_finite += fields
            .iter()
            .filter(|f| matches!(f.as_str(), "NaN" | "inf" | "-inf"))
            .count() as u64;
        if let Some(i) = flags_col {
            let flags: u32 = fields[i].parse().unwrap_or(0);
            if flags & msgs::command_flags::SAFE_MODE != 0 {
                c.safe_rows += 1;
            }
            let tether = flags & msgs::command_flags::TETHER_OUTSIDE_ENVELOPE != 0;
            let satellite = flags & msgs::command_flags::SATELLITE_OUTSIDE_ENVELOPE != 0;
            c.tether_outside += tether as u64;
            c.satellite_outside += satellite as u64;
            if (tether || satellite) && c.first_outside_step.is_none() {
                c.first_outside_step = step_col.and_then(|j| fields[j].parse().ok());
            }
        }
    }
    c
}

fn num(v: &Value, path: &[&str]) -> Option<f64> {
    let mut v = v;
    for p in path {
        v = v.get(p)?;
    }
    v.as_f64()
}

/// Checks the scenario's `[pass]` table; returns the failed criteria in words.
fn pass_failures(ctx: &Collected, report: &Value, stats: &Value, steady: bool) -> Vec<String> {
    let p = &ctx.scenario.pass;
    let mut f = Vec::new();
    let mut limit = |name: &str, limit: Option<f64>, value: Option<f64>, unit: &str| {
        if let Some(l) = limit {
            match value {
                // A steady-state criterion (`max_*_error`) of a run that ended before
                // settle_time is not checked; report.md says why.
                None if !steady && name.ends_with("_error") => {}
                Some(v) if v <= l => {}
                Some(v) => f.push(format!(
                    "{name} = {v:.4} {unit} exceeds [pass] {name} = {l}"
                )),
                None => f.push(format!("{name} is unknown (the plant did not report it)")),
            }
        }
    };
    limit(
        "max_position_error",
        p.max_position_error,
        num(report, &["position_error", "ss_max_abs"]),
        "m",
    );
    limit(
        "max_tether_length_error",
        p.max_tether_length_error,
        num(report, &["tether_length_error", "ss_max_abs"]),
        "m",
    );
    limit(
        "max_peak_tension",
        p.max_peak_tension,
        num(report, &["peak_tension"]),
        "N",
    );
    limit(
        "max_missed_commands",
        p.max_missed_commands.map(|n| n as f64),
        num(stats, &["missed_commands"]),
        "",
    );
    limit(
        "max_safe_mode_steps",
        p.max_safe_mode_steps.map(|n| n as f64),
        num(stats, &["safe_mode_steps"]),
        "",
    );
    f
}

/// Why a run that reached simulated time `sim_s` has no steady-state figures (it ended before
/// `settle_time`), or `None` when it has them.
pub fn no_steady_state(sim_s: f64, settle_time: f64, dt: f64) -> Option<String> {
    (sim_s < settle_time - 1e-9 * dt).then(|| {
        format!(
            "not available: the run ended at t = {sim_s} s, before the scenario's settle_time = \
             {settle_time} s, so it has no steady state (run at least {settle_time} s, or set a \
             smaller settle_time in the scenario)"
        )
    })
}

/// Sets the steady-state (`ss_*`) figures of a report to null.
fn drop_steady_figures(report: &mut Value) {
    let Some(r) = report.as_object_mut() else {
        return;
    };
    for band in r.values_mut() {
        if let Some(b) = band.as_object_mut() {
            for (k, v) in b.iter_mut() {
                if k.starts_with("ss_") {
                    *v = Value::Null;
                }
            }
        }
    }
}

/// Writes every output file of the run and prints the short report.
pub fn write_all(mut ctx: Collected) -> Result<RunResult, LaunchError> {
    let out = ctx.out;
    let plant: Value = std::fs::read_to_string(out.join("plant.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    if plant.is_null() {
        ctx.failures
            .push("the plant wrote no plant.json (it was killed or crashed)".into());
    }
    if let Some(e) = plant.get("error").and_then(Value::as_str) {
        ctx.failures.push(format!("plant: {e}"));
    }
    let stats = plant.get("stats").cloned().unwrap_or(Value::Null);
    let mut report = plant.get("report").cloned().unwrap_or(Value::Null);
    let timing_file = match TimingFile::read(&out.join("timing.csv")) {
        Ok(t) => t,
        Err(e) => {
            ctx.failures
                .push(format!("{e}: the run has no latency figures"));
            TimingFile::default()
        }
    };
    let timing_malformed: Vec<_> = timing_file.malformed().collect();
    if let Some(first) = timing_malformed.first() {
        ctx.failures.push(format!(
            "timing.csv has {} malformed line(s), left out of the latency figures (first: line \
             {}, {})",
            timing_malformed.len(),
            first.line,
            first.why
        ));
    }
    let timing_malformed = timing_malformed.len();
    let rows = timing_file.rows;
    let trace = check_trace(&out.join("trace.csv"));
    let realtime = ctx.args.mode == TimeMode::Realtime;
    let steps_planned = ctx.scenario.steps + 1;
    if trace.malformed > 0 {
        ctx.failures.push(format!(
            "the trace has {} malformed line(s) (not the torn last line of a killed plant)",
            trace.malformed
        ));
    }
    if trace.non_finite > 0 {
        ctx.failures.push(format!(
            "the trace holds {} non-finite values",
            trace.non_finite
        ));
    }
    if !realtime && trace.rows != steps_planned && ctx.failures.is_empty() {
        ctx.failures.push(format!(
            "lockstep trace has {} rows, {} steps were run: telemetry was lost",
            trace.rows, steps_planned
        ));
    }
    let sim_s = trace.rows.saturating_sub(1) as f64 * ctx.scenario.dt;
    let no_steady = no_steady_state(sim_s, ctx.scenario.settle_time, ctx.scenario.dt);
    if no_steady.is_some() {
        drop_steady_figures(&mut report);
    }
    ctx.failures
        .extend(pass_failures(&ctx, &report, &stats, no_steady.is_none()));
    let passed = ctx.failures.is_empty();
    let stat = |k: &str| stats.get(k).cloned().unwrap_or(Value::Null);
    let mode = if realtime { "realtime" } else { "lockstep" };
    let plant_wall = num(&plant, &["wall_s"]);
    let log = std::fs::read_to_string(out.join("controller.log")).unwrap_or_default();
    let monitor_trip = log
        .lines()
        .find(|l| l.contains("safety monitor tripped"))
        .map(|l| l.trim_start_matches("controller: ").to_string());
    let pil: Value = std::fs::read_to_string(out.join(crate::launcher::spawn::PIL_JSON))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or(Value::Null);
    let summary = json!({
        "mode": mode,
        "controller": ctx.args.controller.name(),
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
            "max_missed_commands": ctx.scenario.pass.max_missed_commands,
            "max_safe_mode_steps": ctx.scenario.pass.max_safe_mode_steps,
        },
        "policies": ctx.policies.to_json(),
        "policy_swaps": ctx.policy_swaps,
        "monitor_trip": monitor_trip,
        "steady_state": {
            "available": no_steady.is_none(),
            "reason": no_steady,
        },
        "report": report,
    });
    let lat = latencies(&rows, &ctx.floor_us, realtime);
    let mut timing = serde_json::Map::new();
    for (name, l) in &lat {
        timing.insert(
            name.to_string(),
            serde_json::to_value(l).unwrap_or(Value::Null),
        );
    }
    timing.insert("deadline_misses".into(), stat("deadline_misses"));
    timing.insert("missed_commands".into(), stat("missed_commands"));
    timing.insert("late_commands".into(), stat("late_commands"));
    timing.insert("mode".into(), json!(mode));
    timing.insert(
        "machine_floor_method".into(),
        json!(if realtime {
            "a thread at the pair's scheduling (SCHED_FIFO 80 with --rt) and CPU sleeping to \
             absolute 1 ms deadlines on CLOCK_MONOTONIC (clock_nanosleep TIMER_ABSTIME), its \
             wake-up lateness, as cyclictest measures; taken during this run"
        } else {
            "not measured in lockstep"
        }),
    );
    timing.insert(
        "conditions".into(),
        serde_json::to_value(&ctx.conditions).unwrap_or(Value::Null),
    );
    let timing = Value::Object(timing);
    // Written whole or not at all (a full disk leaves no empty summary.json behind): into a
    // temporary file, synced, then renamed over the name.
    let write = |name: &str, text: String| {
        let p = out.join(name);
        let tmp = out.join(format!(".{name}.tmp"));
        let r = (|| {
            use std::io::Write as _;
            let mut f = std::fs::File::create(&tmp)?;
            f.write_all(text.as_bytes())?;
            f.sync_all()?;
            std::fs::rename(&tmp, &p)
        })();
        if r.is_err() {
            let _ = std::fs::remove_file(&tmp);
        }
        r.map_err(|e| LaunchError::io("write", p.display(), e))
    };
    write(
        "summary.json",
        serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n",
    )?;
    write(
        "timing.json",
        serde_json::to_string_pretty(&timing).unwrap_or_default() + "\n",
    )?;
    let plots = crate::plots::write_all(out, &rows, &lat, ctx.scenario.dt);
    let mut md = report_md(&ctx, &summary, &lat, &plots);
    md.push_str(&policies_md(&ctx, monitor_trip.as_deref()));
    md.push_str(&envelope_md(&summary["envelope"]));
    md.push_str(&estimation_md(&summary["report"]["estimation"]));
    if ctx.args.controller == crate::launcher::ControllerKind::Pil {
        md.push_str(&pil_md(&summary["pil"], ctx.restarts));
    }
    write("report.md", md.clone())?;
    if !ctx.args.quiet {
        print!("{}", short(&summary, &lat, out, ctx.policies));
    }
    Ok(RunResult {
        out: out.to_path_buf(),
        passed,
        summary,
    })
}

/// report.md's navigation-filter section (when the run flew the filter): each group's error
/// against the truth, the estimate's beside the raw measurement's.
fn estimation_md(e: &Value) -> String {
    let mut s = String::new();
    if !e.is_object() {
        return s;
    }
    let _ = writeln!(
        s,
        "\n## Navigation filter\n\nThe controller flew on the filter's estimate ([estimator]); \
         errors against the true state over {} steps (the trace's `*_est` columns hold the \
         estimate).\n",
        e["steps"]
    );
    let _ = writeln!(
        s,
        "| group | estimate RMS | estimate max | raw measurement RMS | raw max | RMS ratio raw / estimate |\n|---|---|---|---|---|---|"
    );
    for (key, name, unit) in [
        ("position", "position", "m"),
        ("velocity", "velocity", "m/s"),
        ("length", "tether length", "m"),
        ("reel_speed", "reel speed", "m/s"),
    ] {
        let g = &e[key];
        let f = |k: &str| g[k].as_f64().unwrap_or(f64::NAN);
        let ratio = if f("rms") > 0.0 {
            format!("{:.1}", f("raw_rms") / f("rms"))
        } else {
            "-".to_string()
        };
        let _ = writeln!(
            s,
            "| {name} [{unit}] | {:.3e} | {:.3e} | {:.3e} | {:.3e} | {ratio} |",
            f("rms"),
            f("max"),
            f("raw_rms"),
            f("raw_max")
        );
    }
    s
}

/// report.md's PIL section: memory of the part and the cost of a control step on it.
fn pil_md(pil: &Value, restarts: u32) -> String {
    let mut md = String::from("\n## Processor in the loop\n\n");
    if pil.is_null() {
        md.push_str("The bridge wrote no pil.json (it failed before the firmware booted; see controller.log).\n");
        return md;
    }
    let n = |path: &[&str]| num(pil, path);
    let kb =
        |v: Option<f64>| v.map_or_else(|| "?".to_string(), |b| format!("{:.1} KiB", b / 1024.0));
    let int = |v: Option<f64>| v.map_or_else(|| "?".to_string(), |b| format!("{b:.0}"));
    let pct = |v: Option<f64>| v.map_or_else(|| "?".to_string(), |b| format!("{b:.2} %"));
    let _ = writeln!(
        md,
        "The control core as firmware on a Cortex-M4F (`{}`), one `Controller::step` per \
         state over UART0.\n",
        pil["machine"].as_str().unwrap_or("?")
    );
    md.push_str("| memory | bytes | of the part |\n|---|---|---|\n");
    let _ = writeln!(
        md,
        "| flash (text + rodata + data image) | {} ({}) | {} of {} |",
        int(n(&["flash_bytes"])),
        kb(n(&["flash_bytes"])),
        pct(n(&["flash_bytes"])
            .zip(n(&["flash_limit_bytes"]))
            .map(|(a, b)| a / b * 100.0)),
        kb(n(&["flash_limit_bytes"]))
    );
    let _ = writeln!(
        md,
        "| of which the embedded policies | {} ({}) | |",
        int(n(&["policy_bytes"])),
        kb(n(&["policy_bytes"]))
    );
    let _ = writeln!(
        md,
        "| static RAM (data + bss) | {} ({}) | {} of {} |",
        int(n(&["static_ram_bytes"])),
        kb(n(&["static_ram_bytes"])),
        pct(n(&["static_ram_bytes"])
            .zip(n(&["ram_limit_bytes"]))
            .map(|(a, b)| a / b * 100.0)),
        kb(n(&["ram_limit_bytes"]))
    );
    let _ = writeln!(
        md,
        "| stack high-water (painted at boot, read after the run; {} of it at boot) | {} ({}) | of {} left for the stack |",
        int(n(&["stack_high_water_at_boot_bytes"])),
        int(n(&["stack_high_water_bytes"])),
        kb(n(&["stack_high_water_bytes"])),
        kb(n(&["stack_bytes"]))
    );
    let _ = writeln!(
        md,
        "\n| instructions per control step (`-icount shift=0`, resolution {}) | p50 | p99 | max |\n|---|---|---|---|",
        int(n(&["instruction_resolution"]))
    );
    let _ = writeln!(
        md,
        "| instructions | {} | {} | {} |",
        int(n(&["instructions_per_step", "p50"])),
        int(n(&["instructions_per_step", "p99"])),
        int(n(&["instructions_per_step", "max"]))
    );
    let _ = writeln!(
        md,
        "| share of the {} ms period at {} MHz, one cycle per instruction | {} | {} | {} |",
        int(n(&["period_ms"])),
        int(n(&["clock_mhz"])),
        pct(n(&["period_share_percent", "p50"])),
        pct(n(&["period_share_percent", "p99"])),
        pct(n(&["period_share_percent", "max"]))
    );
    if pil["filter_instructions_per_step"].is_object() {
        let _ = writeln!(
            md,
            "| of which the navigation filter | {} | {} | {} |",
            int(n(&["filter_instructions_per_step", "p50"])),
            int(n(&["filter_instructions_per_step", "p99"])),
            int(n(&["filter_instructions_per_step", "max"]))
        );
        let _ = writeln!(
            md,
            "| its share of the period | {} | {} | {} |",
            pct(n(&["filter_period_share_percent", "p50"])),
            pct(n(&["filter_period_share_percent", "p99"])),
            pct(n(&["filter_period_share_percent", "max"]))
        );
    }
    let target = n(&["share_target_percent"]);
    let max = n(&["period_share_percent", "max"]);
    if let (Some(t), Some(m)) = (target, max) {
        let _ = writeln!(
            md,
            "\nTarget: one step <= {t} % of the period; measured max {m:.2} % ({}).",
            if m <= t { "met" } else { "not met" }
        );
    }
    let _ = writeln!(
        md,
        "\nLink: {} steps answered, {} timeouts, {} refused answers; bad frames on the target {}, \
         on the bridge {}; bridge restarts {restarts}.",
        int(n(&["steps_answered"])),
        int(n(&["timeouts"])),
        int(n(&["refused_answers"])),
        pil["bad_frames_target"],
        pil["bad_frames_bridge"]
    );
    md
}

fn lat_of<'a>(lat: &'a [(&str, Latency)], name: &str) -> Option<&'a Latency> {
    lat.iter().find(|(n, _)| *n == name).map(|(_, l)| l)
}

/// report.md's sections on the policies: what flew from the start, the swaps, the monitor.
fn policies_md(ctx: &Collected, monitor_trip: Option<&str>) -> String {
    let mut md = String::from("\n## Policies\n\n");
    let plan = ctx.policies;
    if plan.pd_only {
        md.push_str("PD baseline only (`--pd-only`): no policies, no swap service.\n");
    } else {
        md.push_str("| level | file | hash | source |\n|---|---|---|---|\n");
        for (name, p) in [("tether", &plan.tether), ("satellite", &plan.satellite)] {
            match p {
                Some(p) => {
                    let _ = writeln!(
                        md,
                        "| {name} | {} | {:08x} | {} |",
                        crate::launcher::shown(&p.file),
                        p.hash,
                        p.source
                    );
                }
                None => {
                    let _ = writeln!(md, "| {name} | none (PD alone) | | |");
                }
            }
        }
        let _ = writeln!(
            md,
            "\nThe trace's `policy` column starts at {:08x}.",
            plan.pair_hash()
        );
    }
    for n in &plan.notes {
        let _ = writeln!(md, "- {n}");
    }
    if !ctx.policy_swaps.is_empty() {
        md.push_str("\n## Policy swaps\n\n| at t [s] | at step | file | hash | source | outcome | reason |\n|---|---|---|---|---|---|---|\n");
        for s in ctx.policy_swaps {
            let text = |k: &str| s[k].as_str().unwrap_or("").to_string();
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {} |",
                s["at_s"],
                s["at_step"],
                text("file"),
                text("hash"),
                text("source"),
                text("outcome"),
                text("reason")
            );
        }
    }
    if let Some(t) = monitor_trip {
        let _ = writeln!(md, "\n## Safety monitor\n\n{t}");
    }
    md
}

/// The report's envelope section: when the learned terms left the states they were trained
/// on and PD flew alone (nothing when they never did).
fn envelope_md(e: &Value) -> String {
    let (t, s) = (
        e["tether_steps_outside"].as_u64().unwrap_or(0),
        e["satellite_steps_outside"].as_u64().unwrap_or(0),
    );
    if t == 0 && s == 0 {
        return String::new();
    }
    let mut md = format!(
        "\n## Operating envelope\n\nThe learned terms flew only inside the states their \
         policies were trained on; outside, PD flew that level alone. Steps outside: tether \
         {t}, satellite {s}.\n"
    );
    if let Some(first) = e["first_exit"].as_str() {
        let _ = writeln!(md, "\nFirst exit: {first}");
    }
    md
}

fn short(
    summary: &Value,
    lat: &[(&str, Latency)],
    out: &Path,
    policies: &crate::launcher::PolicyPlan,
) -> String {
    let mut s = String::new();
    let g = |k: &str| summary.get(k).cloned().unwrap_or(Value::Null);
    let _ = writeln!(
        s,
        "sil {}: scenario {}, {} of {} steps, wall {:.3} s (plant loop {:.3} s, {:.0}x real time)",
        g("mode").as_str().unwrap_or("?"),
        g("scenario").as_str().unwrap_or("?"),
        g("steps"),
        g("steps_planned"),
        g("wall_s").as_f64().unwrap_or(f64::NAN),
        g("plant_loop_wall_s").as_f64().unwrap_or(f64::NAN),
        g("speedup_vs_realtime").as_f64().unwrap_or(f64::NAN),
    );
    let _ = writeln!(
        s,
        "  controller restarts {}, missed commands {}, late {}, safe-mode steps {}, sequence gaps {}",
        g("controller_restarts"),
        g("missed_commands"),
        g("late_commands"),
        g("safe_mode_steps"),
        g("sequence_gaps")
    );
    let _ = writeln!(s, "  {}", policies.line());
    let swaps = g("policy_swaps");
    let swaps = swaps.as_array().map_or(&[][..], Vec::as_slice);
    if !swaps.is_empty() {
        let accepted = swaps.iter().filter(|s| s["outcome"] == "accepted").count();
        let _ = writeln!(
            s,
            "  policy swaps {} ({accepted} accepted, {} rejected)",
            swaps.len(),
            swaps.len() - accepted
        );
    }
    let steady_reason = summary["steady_state"]["reason"].as_str();
    if let (Some(r), Some(why)) = (
        summary.get("report").filter(|r| !r.is_null()),
        steady_reason,
    ) {
        let _ = writeln!(
            s,
            "  steady-state figures {why}; peak tension {:.3} N",
            num(r, &["peak_tension"]).unwrap_or(f64::NAN)
        );
    } else if let Some(r) = summary.get("report").filter(|r| !r.is_null()) {
        let _ = writeln!(
            s,
            "  position error (t >= settle) max {:.4} m, tether length error max {:.4} m, peak tension {:.3} N",
            num(r, &["position_error", "ss_max_abs"]).unwrap_or(f64::NAN),
            num(r, &["tether_length_error", "ss_max_abs"]).unwrap_or(f64::NAN),
            num(r, &["peak_tension"]).unwrap_or(f64::NAN)
        );
    }
    if let Some(e) = summary
        .get("report")
        .and_then(|r| r.get("estimation"))
        .filter(|e| e.is_object())
    {
        let g = |k: &str, f: &str| num(e, &[k, f]).unwrap_or(f64::NAN);
        let _ = writeln!(
            s,
            "  navigation filter: position RMS {:.2e} m (raw {:.2e}), velocity RMS {:.2e} m/s (raw {:.2e})",
            g("position", "rms"),
            g("position", "raw_rms"),
            g("velocity", "rms"),
            g("velocity", "raw_rms")
        );
    }
    for name in [
        "round_trip_us",
        "controller_wake_us",
        "compute_us",
        "machine_floor_us",
    ] {
        if let Some(l) = lat_of(lat, name).filter(|l| l.count > 0) {
            let _ = writeln!(s, "  {name:<19} {}", l.line());
        }
    }
    if let (Some(rt), Some(fl)) = (
        lat_of(lat, "round_trip_us").filter(|l| l.count > 0),
        lat_of(lat, "machine_floor_us").filter(|l| l.count > 0),
    ) {
        let _ = writeln!(
            s,
            "  controller round trip p99 {:.1} us; this machine's floor p99 {:.1} us ({:.2}x)",
            rt.p99,
            fl.p99,
            rt.p99 / fl.p99
        );
    }
    let passed = g("passed").as_bool().unwrap_or(false);
    if passed {
        let _ = writeln!(s, "  PASSED; files in {}", out.display());
    } else {
        let _ = writeln!(s, "  FAILED; files in {}", out.display());
        for f in g("failures").as_array().into_iter().flatten() {
            let _ = writeln!(s, "    - {}", f.as_str().unwrap_or("?"));
        }
    }
    s
}

fn report_md(
    ctx: &Collected,
    summary: &Value,
    lat: &[(&str, Latency)],
    plots: &[String],
) -> String {
    let mut s = String::new();
    let g = |k: &str| summary.get(k).cloned().unwrap_or(Value::Null);
    let _ = writeln!(
        s,
        "# SIL run: {} ({})\n",
        ctx.scenario.name,
        g("mode").as_str().unwrap_or("?")
    );
    let _ = writeln!(
        s,
        "Result: **{}**\n",
        if g("passed").as_bool() == Some(true) {
            "passed"
        } else {
            "FAILED"
        }
    );
    for f in g("failures").as_array().into_iter().flatten() {
        let _ = writeln!(s, "- {}", f.as_str().unwrap_or("?"));
    }
    let _ = writeln!(s, "\n| figure | value |\n|---|---|");
    for k in [
        "steps",
        "steps_planned",
        "wall_s",
        "plant_loop_wall_s",
        "speedup_vs_realtime",
        "controller_restarts",
        "missed_commands",
        "late_commands",
        "rejected_commands",
        "unexpected_commands",
        "safe_mode_steps",
        "sequence_gaps",
        "republished_states",
        "deadline_misses",
        "non_finite_trace_values",
    ] {
        let _ = writeln!(s, "| {k} | {} |", g(k));
    }
    if let Some(r) = summary.get("report").filter(|r| !r.is_null()) {
        let _ = writeln!(
            s,
            "\n## Control figures (t >= settle_time = {} s)\n",
            ctx.scenario.settle_time
        );
        if let Some(why) = summary["steady_state"]["reason"].as_str() {
            let _ = writeln!(s, "Steady-state figures {why}.\n");
        }
        let _ = writeln!(s, "| figure | value |\n|---|---|");
        for (name, path, unit) in [
            (
                "position error max",
                &["position_error", "ss_max_abs"][..],
                "m",
            ),
            (
                "velocity error max",
                &["velocity_error", "ss_max_abs"][..],
                "m/s",
            ),
            (
                "tether length error max",
                &["tether_length_error", "ss_max_abs"][..],
                "m",
            ),
            (
                "reel speed error max",
                &["reel_speed_error", "ss_max_abs"][..],
                "m/s",
            ),
            ("peak tension (all t)", &["peak_tension"][..], "N"),
            ("peak thrust (all t)", &["peak_thrust"][..], "m/s^2"),
            ("peak voltage (all t)", &["peak_voltage"][..], "V"),
            ("ISV (Eq. 63)", &["isv"][..], "m^2/s^3"),
        ] {
            let _ = match num(r, path) {
                Some(v) => writeln!(s, "| {name} | {v:.6} {unit} |"),
                None => writeln!(s, "| {name} | not available |"),
            };
        }
    }
    let _ = writeln!(s, "\n## Timing [us]\n\n| latency | count | min | p50 | p99 | p99.9 | max |\n|---|---|---|---|---|---|---|");
    let lockstep = ctx.args.mode == TimeMode::Lockstep;
    for (name, l) in lat {
        let _ = if l.count > 0 {
            writeln!(
                s,
                "| {name} | {} | {:.1} | {:.1} | {:.1} | {:.1} | {:.1} |",
                l.count, l.min, l.p50, l.p99, l.p999, l.max
            )
        } else if *name == "machine_floor_us" && lockstep {
            writeln!(s, "| {name} | not measured in lockstep | | | | | |")
        } else {
            writeln!(s, "| {name} | no samples | | | | | |")
        };
    }
    let c = &ctx.conditions;
    let _ = writeln!(s, "\n## Conditions\n");
    let _ = writeln!(
        s,
        "- kernel {}, {} CPUs online, load average {}",
        c.kernel, c.cpus_online, c.load_average
    );
    let _ = writeln!(
        s,
        "- plant {} {} on CPUs {:?}; controller {} {} on CPUs {:?}; wait: {}",
        c.plant_scheduling.0,
        c.plant_scheduling.1,
        c.plant_cpus,
        c.controller_scheduling.0,
        c.controller_scheduling.1,
        c.controller_cpus,
        c.wait
    );
    let _ = writeln!(
        s,
        "- --rt requested: {}; mlockall: {}",
        c.rt_requested, c.mlockall
    );
    for r in &c.refused {
        let _ = writeln!(s, "- refused by the OS: {r}");
    }
    if !plots.is_empty() {
        let _ = writeln!(s, "\n## Plots\n");
        for p in plots {
            let _ = writeln!(s, "![{p}]({p})");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_run_shorter_than_settle_time_has_no_steady_state_and_says_why() {
        assert_eq!(no_steady_state(10.0, 10.0, 0.01), None);
        assert_eq!(
            no_steady_state(5.0, 10.0, 0.01).unwrap(),
            "not available: the run ended at t = 5 s, before the scenario's settle_time = 10 s, \
             so it has no steady state (run at least 10 s, or set a smaller settle_time in the \
             scenario)"
        );
        let mut r = json!({"position_error": {"max": 1.0, "ss_max_abs": 0.0}, "isv": 2.0});
        drop_steady_figures(&mut r);
        assert_eq!(
            r,
            json!({"position_error": {"max": 1.0, "ss_max_abs": null}, "isv": 2.0})
        );
    }
}
