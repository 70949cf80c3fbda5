//! The trace check: what a run's trace.csv holds (rows, non-finite values, safe-mode rows,
//! malformed lines, steps flown outside the policies' envelope).
use std::path::Path;

use plant_sim::closed_loop::trace::TraceFile;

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
