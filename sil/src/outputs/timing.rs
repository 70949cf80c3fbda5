//! The latency figures of a run (from timing.csv and the floor thread) and timing.json.
use plant_sim::closed_loop::serve::ServeStats;
use plant_sim::closed_loop::timing::{Applied, TimingRow};
use serde_json::{json, Value};

use super::Collected;
use crate::stats::Latency;

/// Latency figures of one run, from timing.csv and the floor thread.
pub fn latencies(
    rows: &[TimingRow],
    floor_us: &[f64],
    realtime: bool,
) -> Vec<(&'static str, Latency)> {
    let answered: Vec<&TimingRow> = rows
        .iter()
        .filter(|r| r.applied == Applied::Answer)
        .collect();
    let us = |a: u64, b: u64| (a as f64 - b as f64) * 1e-3;
    let mut v = vec![
        (
            "round_trip_us",
            Latency::of(
                &answered
                    .iter()
                    .map(|r| us(r.plant_received_ns, r.state_published_ns))
                    .collect::<Vec<_>>(),
            ),
        ),
        (
            "compute_us",
            Latency::of(
                &answered
                    .iter()
                    .map(|r| r.compute_ns as f64 * 1e-3)
                    .collect::<Vec<_>>(),
            ),
        ),
        (
            "controller_wake_us",
            Latency::of(
                &answered
                    .iter()
                    .map(|r| us(r.ctrl_received_ns, r.state_published_ns))
                    .collect::<Vec<_>>(),
            ),
        ),
        ("machine_floor_us", Latency::of(floor_us)),
    ];
    if realtime {
        v.push((
            "plant_lateness_us",
            Latency::of(
                &rows
                    .iter()
                    .filter(|r| r.deadline_ns > 0)
                    .map(|r| us(r.state_published_ns, r.deadline_ns))
                    .collect::<Vec<_>>(),
            ),
        ));
    }
    v
}

/// timing.json: every latency's figures, the misses, the machine floor's method and the run's
/// conditions.
pub(super) fn timing(
    ctx: &Collected,
    lat: &[(&str, Latency)],
    stats: Option<&ServeStats>,
    mode: &str,
    realtime: bool,
) -> Value {
    let stat = |f: fn(&ServeStats) -> u64| json!(stats.map(f));
    let mut timing = serde_json::Map::new();
    for (name, l) in lat {
        timing.insert(
            name.to_string(),
            serde_json::to_value(l).unwrap_or(Value::Null),
        );
    }
    timing.insert("deadline_misses".into(), stat(|s| s.deadline_misses));
    timing.insert("missed_commands".into(), stat(|s| s.missed_commands));
    timing.insert("late_commands".into(), stat(|s| s.late_commands));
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
    Value::Object(timing)
}
