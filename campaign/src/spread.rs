//! One gain's, law's or arm's figures over a campaign's samples, as `campaign tune` compares
//! them and its plot draws them: the p5, p50 and p95 of each figure and the failed samples.
use serde_json::{json, Value};

/// One run's figures for the search: (steady-state position error, ISV, failed, steady-state
/// tether length error).
pub(super) type Figures = (f64, f64, bool, f64);

/// One gain's (or arm's) figures over the samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Spread {
    /// p5, p50, p95 of the steady-state position error [m].
    pub position: [f64; 3],
    /// p5, p50, p95 of the ISV [m^2/s^3].
    pub isv: [f64; 3],
    /// Samples where a pass criterion or a termination limit was crossed.
    pub failures: u64,
    /// p5, p50, p95 of the steady-state tether length error [m].
    pub tether: [f64; 3],
}

impl Spread {
    pub(super) fn of(runs: &[Figures]) -> Spread {
        let pct = |mut v: Vec<f64>| {
            v.sort_by(f64::total_cmp);
            let at = |p: f64| {
                let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
                v[rank - 1]
            };
            [at(0.05), at(0.5), at(0.95)]
        };
        Spread {
            position: pct(runs.iter().map(|r| r.0).collect()),
            isv: pct(runs.iter().map(|r| r.1).collect()),
            failures: runs.iter().filter(|r| r.2).count() as u64,
            tether: pct(runs.iter().map(|r| r.3).collect()),
        }
    }

    pub(super) fn medians(&self) -> [f64; 2] {
        [self.position[1], self.isv[1]]
    }

    pub(super) fn to_json(self) -> Value {
        let b = |s: [f64; 3]| json!({"p5": s[0], "p50": s[1], "p95": s[2]});
        json!({"position_error.ss_max_abs": b(self.position), "isv": b(self.isv),
               "tether_length_error.ss_max_abs": b(self.tether), "failures": self.failures})
    }
}
