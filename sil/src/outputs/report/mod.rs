//! report.md of a SIL run: the run's figures, control and timing tables, conditions and plots
//! (here), the policies and their swaps, the operating envelope, the faults and the navigation
//! filter (`flight`), and the processor-in-the-loop section (`pil`).
use std::fmt::Write as _;

use plant_sim::closed_loop::serve::TimeMode;
use serde_json::Value;

use super::num;
use super::Collected;
use crate::os;
use crate::stats::Latency;
use flight::{envelope_md, estimation_md, faults_md, flown_md, policies_md};
use pil::pil_md;

mod flight;
mod pil;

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

/// report.md's top: the result, the failures, the run's counts, the control figures, the
/// link, the timing, the conditions and the plots.
fn report_md(
    ctx: &Collected,
    summary: &Value,
    lat: &[(&str, Latency)],
    plots: &[String],
) -> String {
    let mut s = figures_md(ctx, summary);
    if let Some(r) = summary.get("report").filter(|r| !r.is_null()) {
        s.push_str(&control_md(ctx, summary, r));
    }
    if let Some(l) = summary.get("link").filter(|l| !l.is_null()) {
        s.push_str(&link_md(l));
    }
    s.push_str(&timing_md(ctx, lat));
    s.push_str(&conditions_md(&ctx.conditions));
    s.push_str(&plots_md(plots));
    s
}

/// The title, the result with its failures, and the run's counts.
fn figures_md(ctx: &Collected, summary: &Value) -> String {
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
    s
}

/// The control figures (steady-state errors from settle_time on, peaks over the run).
fn control_md(ctx: &Collected, summary: &Value, r: &Value) -> String {
    let mut s = String::new();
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
    s
}

/// The link of a run across two hosts: its protection, counts and gaps.
fn link_md(l: &Value) -> String {
    let mut s = String::new();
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
        "states_republished",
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
    s
}

/// The latency table.
fn timing_md(ctx: &Collected, lat: &[(&str, Latency)]) -> String {
    let mut s = String::new();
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
    s
}

/// The conditions the run flew under: kernel, scheduling, CPUs, what the OS refused.
fn conditions_md(c: &os::Conditions) -> String {
    let mut s = String::new();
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
    s
}

/// The plots, as images.
fn plots_md(plots: &[String]) -> String {
    let mut s = String::new();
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

    /// The link table holds each of the gateway's counters, the republished states among them
    /// (a lockstep plant's republications of a step its controller did not answer).
    #[test]
    fn the_link_table_lists_the_republished_states_beside_the_sent_ones() {
        let l = serde_json::json!({
            "endpoint": "tcp/10.0.0.2:7447",
            "protection": "mutual TLS",
            "tls": true,
            "states_sent": 1001,
            "states_republished": 3,
            "commands_received": 1001,
        });
        let md = link_md(&l);
        let sent = md.find("| states_sent | 1001 |").expect("states_sent");
        let again = md
            .find("| states_republished | 3 |")
            .expect("states_republished");
        assert!(sent < again, "{md}");
    }
}
