//! report.md of a SIL run: the run's figures, control and timing tables, conditions and plots,
//! the policies and their swaps, the operating envelope, the navigation filter, and the
//! processor-in-the-loop section.
use std::fmt::Write as _;

use plant_sim::closed_loop::serve::TimeMode;
use serde_json::Value;

use super::num;
use super::Collected;
use crate::stats::Latency;

/// The whole of report.md.
pub(super) fn markdown(
    ctx: &Collected,
    summary: &Value,
    lat: &[(&str, Latency)],
    plots: &[String],
    monitor_trip: Option<&str>,
) -> String {
    let mut md = report_md(ctx, summary, lat, plots);
    md.push_str(&policies_md(ctx, monitor_trip));
    md.push_str(&flown_md(summary));
    md.push_str(&envelope_md(&summary["envelope"]));
    md.push_str(&faults_md(&summary["faults"]));
    md.push_str(&estimation_md(&summary["report"]["estimation"]));
    if ctx.controller == crate::run::ControllerKind::Pil {
        md.push_str(&pil_md(&summary["pil"], ctx.restarts));
        if let Some(f) = ctx.firmware {
            let _ = writeln!(
                md,
                "\nFirmware: `{}`, SHA-256 `{}` ({}).",
                f.file.display(),
                f.sha256,
                f.source
            );
        }
    }
    md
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
         state over the board's Ethernet.\n",
        pil["machine"].as_str().unwrap_or("?")
    );
    md.push_str("| memory | bytes | of the part |\n|---|---|---|\n");
    // A row of memory used against the part's limit: bytes, KiB, and the share of the limit.
    let used_of = |md: &mut String, what: &str, used: &str, limit: &str| {
        let (used, limit) = (n(&[used]), n(&[limit]));
        let _ = writeln!(
            md,
            "| {what} | {} ({}) | {} of {} |",
            int(used),
            kb(used),
            pct(used.zip(limit).map(|(a, b)| a / b * 100.0)),
            kb(limit)
        );
    };
    used_of(
        &mut md,
        "flash (text + rodata + data image)",
        "flash_bytes",
        "flash_limit_bytes",
    );
    let _ = writeln!(
        md,
        "| of which the embedded policies | {} ({}) | |",
        int(n(&["policy_bytes"])),
        kb(n(&["policy_bytes"]))
    );
    used_of(
        &mut md,
        "static RAM (data + bss)",
        "static_ram_bytes",
        "ram_limit_bytes",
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
                        p.file.display(),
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
        let _ = match ctx.trust {
            None => writeln!(
                md,
                "\nSignatures: unsigned. No `[policies] trust` key: the controller flies any \
                 valid policy file, signed or not, from whoever can push to the run."
            ),
            Some(t) => writeln!(
                md,
                "\nSignatures: signed. The controller flies only policies signed by key {} \
                 (`{}`) for their own slot, each push with a counter above the last accepted.",
                t.key_id,
                t.file.display()
            ),
        };
    }
    for n in &plan.notes {
        let _ = writeln!(md, "- {n}");
    }
    if !ctx.policy_swaps.is_empty() {
        md.push_str("\n## Policy swaps\n\n| at t [s] | at step | file | hash | source | outcome | signature | reason |\n|---|---|---|---|---|---|---|---|\n");
        for s in ctx.policy_swaps {
            let signature = match (s.signature.as_deref(), s.counter.flatten()) {
                (None | Some(""), _) => String::new(),
                (Some(status), Some(c)) => {
                    let signer = s.signer.clone().flatten().unwrap_or_default();
                    format!("{status} ({signer}, counter {c})")
                }
                (Some(status), None) => status.to_string(),
            };
            // The step and time as summary.json writes them (`null`: never acknowledged).
            let _ = writeln!(
                md,
                "| {} | {} | {} | {} | {} | {} | {signature} | {} |",
                Value::from(s.at_s),
                Value::from(s.at_step),
                s.file.as_deref().unwrap_or(""),
                s.hash.as_deref().unwrap_or(""),
                s.source,
                s.outcome,
                s.reason
            );
        }
    }
    if let Some(t) = monitor_trip {
        let _ = writeln!(md, "\n## Safety monitor\n\n{t}");
    }
    md
}

/// report.md's list of every policy that flew and where it came from, and what each
/// controller start did with the policy store (nothing when the run flew no policy).
fn flown_md(summary: &Value) -> String {
    let mut md = String::new();
    let text = |v: &Value| v.as_str().map_or_else(|| v.to_string(), str::to_string);
    if let Some(flown) = summary["policies_flown"]
        .as_array()
        .filter(|a| !a.is_empty())
    {
        md.push_str(
            "\n## Policies flown\n\n| level | hash | from step | source |\n|---|---|---|---|\n",
        );
        for p in flown {
            let step = p["from_step"]
                .as_u64()
                .map_or_else(|| "a restart".to_string(), |k| k.to_string());
            let _ = writeln!(
                md,
                "| {} | {} | {step} | {} |",
                text(&p["role"]),
                text(&p["hash"]),
                text(&p["source"])
            );
        }
    }
    if let Some(events) = summary["policy_store"].as_array().filter(|a| !a.is_empty()) {
        md.push_str(
            "\n## Policy store\n\nWhat each restarted controller found in `policy-store/`:\n\n",
        );
        for e in events {
            let _ = writeln!(md, "- {}", text(&e["detail"]));
        }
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

/// The report's faults section: the injected fault and what the detector found (nothing when
/// there was neither).
fn faults_md(f: &Value) -> String {
    let (injected, detected) = (&f["injected"], &f["detected"]);
    if injected.is_null() && detected.is_null() {
        return String::new();
    }
    let mut md = String::from("\n## Faults\n\n");
    match injected["description"].as_str() {
        Some(d) => {
            let _ = writeln!(md, "Injected ([faults]): {d}.");
        }
        None => md.push_str("Injected: none.\n"),
    }
    if !f["detector"].as_bool().unwrap_or(false) {
        md.push_str("\nThe fault detector was off.\n");
        return md;
    }
    let at = |k: &str| detected[k].as_f64();
    match (at("tether_at"), at("satellite_at")) {
        (None, None) => md.push_str("\nThe fault detector found no level failing.\n"),
        (t, s) => {
            for (level, at, what) in [
                ("tether", t, "the tether policy's term"),
                ("satellite", s, "the satellite policy's term"),
            ] {
                if let Some(at) = at {
                    let _ = writeln!(
                        md,
                        "\nThe fault detector found the {level} level failing at t = {at} s and \
                         took {what} off: PD alone flew it from then on."
                    );
                }
            }
            let v = &f["isolated"];
            if let (Some(at), Some(axis)) = (v["at"].as_f64(), v["axis"].as_u64()) {
                let _ = writeln!(
                    md,
                    "\nThe controller closed the latch valve of thrust axis {axis} at t = {at} s, \
                     isolating its thruster: the axis delivered nothing from then on."
                );
            }
            let v = &f["rides"];
            if let (Some(at), Some(axis), Some(offset)) = (
                v["at"].as_f64(),
                v["axis"].as_u64(),
                v["peak_offset"].as_f64(),
            ) {
                let name = if axis == 0 { "x" } else { "y" };
                let _ = writeln!(
                    md,
                    "\nFrom t = {at} s the formation rode the common disturbance along {name}: \
                     the run is judged against the reference flown, at most {offset:.3} m from \
                     the planned one along {name}."
                );
            }
            let r = &f["reallocation"];
            if let (Some(_), Some(gain), Some(shift)) =
                (s, r["gain"].as_f64(), r["max_shift_m"].as_f64())
            {
                // While the formation rides, the tethers carry none of it (ride.rs).
                if gain > 0.0 && shift > 0.0 && f["rides"].is_null() {
                    let _ = writeln!(
                        md,
                        "\nFrom then on the failing satellite's two tethers carried PD's command \
                         for the lost axis, as a tension difference (share {gain}, reference \
                         shifts of at most {shift} m)."
                    );
                }
            }
        }
    }
    md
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
    if let Some(l) = summary.get("link").filter(|l| !l.is_null()) {
        let _ = writeln!(s, "\n## Link\n");
        let _ = writeln!(
            s,
            "The controller ran on another host, over {} ({}). `link_round_trip_us` below is \
             the wire's round trip; `round_trip_us` adds both hosts' iceoryx2 hops and the \
             control step.\n",
            l["endpoint"].as_str().unwrap_or("?"),
            super::link::protection(l)
        );
        if l["tls"] != true && l["authenticated"] == false {
            let _ = writeln!(
                s,
                "**The link was plain and unauthenticated (`--insecure`)**: any peer that \
                 reached the endpoint could read the states and send commands.\n"
            );
        }
        let _ = writeln!(s, "| figure | value |\n|---|---|");
        for k in [
            "states_sent",
            "commands_received",
            "messages_lost",
            "states_lost",
            "commands_lost",
            "out_of_order",
            "foreign_messages",
            "unauthenticated",
            "refused_peers",
            "disconnects",
            "reconnects",
            "longest_silence_s",
            "starts",
            "gateway_restarts",
        ] {
            let _ = writeln!(s, "| {k} | {} |", l[k]);
        }
        if let Some(gaps) = l["gaps"].as_array().filter(|g| !g.is_empty()) {
            let _ = writeln!(s, "\nGaps (the other host's gateway lost, then back):\n");
            for gap in gaps {
                let _ = writeln!(
                    s,
                    "- lost at {:.2} s (after step {}), back at {}",
                    gap["lost_at_s"].as_f64().unwrap_or(f64::NAN),
                    gap["last_step_before"],
                    gap["back_at_s"]
                        .as_f64()
                        .map_or("never".to_string(), |b| format!("{b:.2} s"))
                );
            }
        }
    }
    let _ = writeln!(s, "\n## Timing [us]\n\n| latency | count | min | p50 | p99 | p99.9 | max |\n|---|---|---|---|---|---|---|");
    let lockstep = ctx.mode == TimeMode::Lockstep;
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
    fn the_pil_memory_table_gives_bytes_kib_and_the_share_of_the_part() {
        let pil = serde_json::json!({
            "machine": "netduinoplus2",
            "flash_bytes": 65536.0,
            "flash_limit_bytes": 1048576.0,
            "policy_bytes": 10240.0,
            "static_ram_bytes": 4096.0,
            "ram_limit_bytes": 131072.0,
        });
        let md = pil_md(&pil, 0);
        for row in [
            "| flash (text + rodata + data image) | 65536 (64.0 KiB) | 6.25 % of 1024.0 KiB |",
            "| of which the embedded policies | 10240 (10.0 KiB) | |",
            "| static RAM (data + bss) | 4096 (4.0 KiB) | 3.12 % of 128.0 KiB |",
        ] {
            assert!(md.contains(&format!("{row}\n")), "no row {row:?} in:\n{md}");
        }
        // A figure the bridge did not write reads "?", not 0.
        let md = pil_md(&serde_json::json!({ "flash_bytes": 65536.0 }), 0);
        assert!(
            md.contains("| flash (text + rodata + data image) | 65536 (64.0 KiB) | ? of ? |\n"),
            "{md}"
        );
    }
}
