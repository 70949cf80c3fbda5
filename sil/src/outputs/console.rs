//! The lines `sil run` prints when it ends (unless `--quiet`).
use std::fmt::Write as _;
use std::path::Path;

use serde_json::Value;

use super::num;
use crate::stats::Latency;

fn lat_of<'a>(lat: &'a [(&str, Latency)], name: &str) -> Option<&'a Latency> {
    lat.iter().find(|(n, _)| *n == name).map(|(_, l)| l)
}

/// The short report: the run, its policies, its figures, the verdict and where its files are.
pub(super) fn short(
    summary: &Value,
    lat: &[(&str, Latency)],
    out: &Path,
    policies: &plant_sim::closed_loop::policies::PolicyPlan,
) -> String {
    let mut s = run_lines(summary);
    s.push_str(&policy_lines(summary, policies));
    s.push_str(&figure_lines(summary));
    s.push_str(&latency_lines(lat));
    s.push_str(&file_lines(summary, out));
    s.push_str(&verdict(summary, policies, out));
    s
}

/// The run's steps and wall time, its counts, and the link of a run across two hosts.
fn run_lines(summary: &Value) -> String {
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
    if let Some(l) = summary.get("link").filter(|l| !l.is_null()) {
        let _ = writeln!(
            s,
            "  link {} ({}): messages lost {} (states {}, commands {}), disconnects {}, \
             reconnects {}, refused peers {}",
            l["endpoint"].as_str().unwrap_or("?"),
            super::link::protection(l),
            l["messages_lost"],
            l["states_lost"],
            l["commands_lost"],
            l["disconnects"],
            l["reconnects"],
            l["refused_peers"]
        );
    }
    s
}

/// The policies that started and the swaps.
fn policy_lines(
    summary: &Value,
    policies: &plant_sim::closed_loop::policies::PolicyPlan,
) -> String {
    let mut s = String::new();
    let g = |k: &str| summary.get(k).cloned().unwrap_or(Value::Null);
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
    s
}

/// The control figures (or why there are no steady-state ones) and the navigation filter's.
fn figure_lines(summary: &Value) -> String {
    let mut s = String::new();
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
    s
}

/// Each latency's figures, and the round trip against this machine's floor.
fn latency_lines(lat: &[(&str, Latency)]) -> String {
    let mut s = String::new();
    for name in [
        "round_trip_us",
        "link_round_trip_us",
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
    s
}

/// Where the MCAP log is, and what the live view served.
fn file_lines(summary: &Value, out: &Path) -> String {
    let mut s = String::new();
    let g = |k: &str| summary.get(k).cloned().unwrap_or(Value::Null);
    if let Some(m) = g("mcap").as_str() {
        let _ = writeln!(
            s,
            "  MCAP log {} (Foxglove: open it with the layout assets/foxglove/ttfs-layout.json)",
            out.join(m).display()
        );
    }
    if let Some(l) = g("live").as_object() {
        let _ = writeln!(
            s,
            "  live view {}: {} viewer(s), {} message(s) from viewers ignored, {} step(s) dropped",
            l.get("address").and_then(|v| v.as_str()).unwrap_or("?"),
            l.get("clients").unwrap_or(&Value::Null),
            l.get("ignored_client_messages").unwrap_or(&Value::Null),
            l.get("dropped_steps").unwrap_or(&Value::Null),
        );
    }
    s
}

/// PASSED or FAILED with the failures, and where the files are.
fn verdict(
    summary: &Value,
    policies: &plant_sim::closed_loop::policies::PolicyPlan,
    out: &Path,
) -> String {
    let mut s = String::new();
    let g = |k: &str| summary.get(k).cloned().unwrap_or(Value::Null);
    let passed = g("passed").as_bool().unwrap_or(false);
    // A run whose default policy was not found is no pass (or failure) of the shipped
    // controller: the verdict says what flew instead.
    let instead = policies
        .pd_alone()
        .map_or_else(String::new, |w| format!(" ({w})"));
    if passed {
        let _ = writeln!(s, "  PASSED{instead}; files in {}", out.display());
    } else {
        let _ = writeln!(s, "  FAILED{instead}; files in {}", out.display());
        for f in g("failures").as_array().into_iter().flatten() {
            let _ = writeln!(s, "    - {}", f.as_str().unwrap_or("?"));
        }
    }
    s
}
