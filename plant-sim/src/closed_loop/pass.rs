//! The `[pass]` criteria judged against a run's figures: one judge for `sil run` and for every
//! campaign sample, so a run fails for the same reason, in the same words, wherever it flew.
use crate::closed_loop::report::Report;
use crate::closed_loop::scenario::PassCriteria;

/// What the criteria are judged on.
#[derive(Debug, Clone, Copy)]
pub struct PassFigures<'a> {
    pub report: &'a Report,
    /// False for a run that ended before settle_time: its steady-state criteria
    /// (`max_*_error`) are not judged (the report says why).
    pub steady: bool,
    /// Periods without a timely command; `None` where there is no deadline (a run in one
    /// process), and `max_missed_commands` is not judged.
    pub missed_commands: Option<u64>,
    /// Steps flown on the plant's safe command.
    pub safe_mode_steps: u64,
}

/// The judge of a run's figures against its scenario's `[pass]` criteria (the scenario crate
/// holds the criteria, this one the report they are judged on).
pub trait PassJudge {
    /// The criteria `f` crosses, each in one sentence naming the figure, its value and the
    /// limit; empty when the run passes.
    fn failures(&self, f: &PassFigures<'_>) -> Vec<String>;
}

impl PassJudge for PassCriteria {
    fn failures(&self, f: &PassFigures<'_>) -> Vec<String> {
        let r = f.report;
        let mut v = Vec::new();
        let mut above = |name: &str, limit: Option<f64>, value: f64, unit: &str| {
            if let Some(l) = limit {
                // NaN (a figure that was not recorded) fails too.
                if value.is_nan() || value > l {
                    v.push(format!(
                        "{name} = {value:.4}{unit} exceeds [pass] {name} = {l}"
                    ));
                }
            }
        };
        if f.steady {
            above(
                "max_position_error",
                self.max_position_error,
                r.position_error.ss_max_abs,
                " m",
            );
            above(
                "max_tether_length_error",
                self.max_tether_length_error,
                r.tether_length_error.ss_max_abs,
                " m",
            );
        }
        above(
            "max_peak_tension",
            self.max_peak_tension,
            r.peak_tension,
            " N",
        );
        let mut count = |name: &str, limit: Option<u64>, value: u64| {
            if let Some(l) = limit.filter(|l| value > *l) {
                v.push(format!("{name} = {value} exceeds [pass] {name} = {l}"));
            }
        };
        if let Some(missed) = f.missed_commands {
            count("max_missed_commands", self.max_missed_commands, missed);
        }
        count(
            "max_safe_mode_steps",
            self.max_safe_mode_steps,
            f.safe_mode_steps,
        );
        if let Some(m) = self.min_peak_tension {
            if r.peak_tension.is_nan() || r.peak_tension < m {
                v.push(format!(
                    "peak_tension = {:.4} N is below [pass] min_peak_tension = {m} (the tethers \
                     stayed slack)",
                    r.peak_tension
                ));
            }
        }
        v
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::report::ReportBuilder;

    /// A report with a steady state: position error 0.3 m, tether error 1.5 m, peak tension 2 N.
    fn steady_report() -> Report {
        let mut r = ReportBuilder::new(10.0, 0.01).finish();
        r.position_error.ss_min = -0.3;
        r.position_error.ss_max = 0.3;
        r.position_error.ss_max_abs = 0.3;
        r.tether_length_error.ss_max_abs = 1.5;
        r.peak_tension = 2.0;
        r.safe_mode_steps = 4;
        r
    }

    fn figures(r: &Report) -> PassFigures<'_> {
        PassFigures {
            report: r,
            steady: r.has_steady_state(),
            missed_commands: Some(3),
            safe_mode_steps: r.safe_mode_steps,
        }
    }

    #[test]
    fn each_crossed_criterion_is_named_with_its_value_and_limit() {
        let r = steady_report();
        let all = PassCriteria {
            max_position_error: Some(0.2),
            max_tether_length_error: Some(1.0),
            max_peak_tension: Some(1.0),
            min_peak_tension: Some(5.0),
            max_missed_commands: Some(0),
            max_safe_mode_steps: Some(1),
        };
        assert_eq!(
            all.failures(&figures(&r)),
            [
                "max_position_error = 0.3000 m exceeds [pass] max_position_error = 0.2",
                "max_tether_length_error = 1.5000 m exceeds [pass] max_tether_length_error = 1",
                "max_peak_tension = 2.0000 N exceeds [pass] max_peak_tension = 1",
                "max_missed_commands = 3 exceeds [pass] max_missed_commands = 0",
                "max_safe_mode_steps = 4 exceeds [pass] max_safe_mode_steps = 1",
                "peak_tension = 2.0000 N is below [pass] min_peak_tension = 5 (the tethers \
                 stayed slack)",
            ]
        );
        let loose = PassCriteria {
            max_position_error: Some(0.3),
            max_tether_length_error: Some(1.5),
            max_peak_tension: Some(2.0),
            min_peak_tension: Some(2.0),
            max_missed_commands: Some(3),
            max_safe_mode_steps: Some(4),
        };
        assert!(loose.failures(&figures(&r)).is_empty());
        assert!(PassCriteria::default().failures(&figures(&r)).is_empty());
    }

    #[test]
    fn a_run_without_steady_state_or_deadline_is_not_judged_on_those() {
        let r = ReportBuilder::new(10.0, 0.01).finish();
        assert!(!r.has_steady_state());
        let p = PassCriteria {
            max_position_error: Some(1e-9),
            max_tether_length_error: Some(1e-9),
            max_missed_commands: Some(0),
            ..PassCriteria::default()
        };
        let f = PassFigures {
            missed_commands: None,
            ..figures(&r)
        };
        assert!(p.failures(&f).is_empty());
        // A figure that was not recorded (NaN) fails the criterion rather than passing it.
        let mut r = steady_report();
        r.peak_tension = f64::NAN;
        let p = PassCriteria {
            max_peak_tension: Some(1.0),
            ..PassCriteria::default()
        };
        assert_eq!(p.failures(&figures(&r)).len(), 1);
    }
}
