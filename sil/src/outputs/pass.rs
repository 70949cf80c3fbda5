//! The steady state a run shorter than `settle_time` does not have. The `[pass]` criteria
//! themselves are judged by `plant_sim::closed_loop::pass`, the judge campaigns use too.
use serde_json::Value;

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
