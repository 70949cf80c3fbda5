//! Pass judging: the scenario's `[pass]` criteria against the plant's figures, and the
//! steady state a run shorter than `settle_time` does not have.
use serde_json::Value;

use super::num;
use crate::launcher::Collected;

/// Checks the scenario's `[pass]` table; returns the failed criteria in words.
pub(super) fn pass_failures(
    ctx: &Collected,
    report: &Value,
    stats: &Value,
    steady: bool,
) -> Vec<String> {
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
    if let Some(m) = p.min_peak_tension {
        match num(report, &["peak_tension"]) {
            Some(v) if v >= m => {}
            Some(v) => f.push(format!(
                "peak_tension = {v:.4} N is below [pass] min_peak_tension = {m} (the tethers \
                 stayed slack)"
            )),
            None => f.push(
                "min_peak_tension: peak_tension is unknown (the plant did not report it)".into(),
            ),
        }
    }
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
pub(super) fn drop_steady_figures(report: &mut Value) {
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

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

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
