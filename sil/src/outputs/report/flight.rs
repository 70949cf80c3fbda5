//! report.md's sections on what flew: the policies and their swaps, every policy flown and
//! the policy store, the operating envelope, the faults and the navigation filter.
use std::fmt::Write as _;

use serde_json::Value;

use super::super::Collected;

/// report.md's sections on the policies: what flew from the start, the swaps, the monitor.
pub(super) fn policies_md(ctx: &Collected, monitor_trip: Option<&str>) -> String {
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
pub(super) fn flown_md(summary: &Value) -> String {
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
pub(super) fn envelope_md(e: &Value) -> String {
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
pub(super) fn faults_md(f: &Value) -> String {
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

/// report.md's navigation-filter section (when the run flew the filter): each group's error
/// against the truth, the estimate's beside the raw measurement's.
pub(super) fn estimation_md(e: &Value) -> String {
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
