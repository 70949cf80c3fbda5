//! The latency figures of a run (from timing.csv, the floor thread and the link) and
//! timing.json ([`Timing`]).
use plant_sim::closed_loop::serve::ServeStats;
use plant_sim::closed_loop::timing::{Applied, TimingRow};
use serde::Serialize;

use super::Collected;
use crate::os::Conditions;
use crate::stats::Latency;

/// timing.json's `version`: raised when a field changes its meaning or goes away (a new
/// field keeps it).
pub const TIMING_VERSION: u32 = 1;

/// timing.json: every latency's figures, the misses, the machine floor's method and the run's
/// conditions. The fields are declared in the order of their names (and so are those of
/// [`Latency`] and [`Conditions`]): the file keeps the sorted keys it had when it was built as
/// a `serde_json::Value` map.
#[derive(Debug, Clone, Serialize)]
pub struct Timing<'a> {
    /// The controller's compute time per answered step.
    pub compute_us: Latency,
    pub conditions: &'a Conditions,
    /// From a state's publication to the controller's receipt of it, per answered step.
    pub controller_wake_us: Latency,
    /// plant.json's stats (null: the plant did not report them).
    pub deadline_misses: Option<u64>,
    pub late_commands: Option<u64>,
    /// The link's wire round trip (link.csv) of a run across two hosts; absent otherwise.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub link_round_trip_us: Option<Latency>,
    pub machine_floor_method: &'static str,
    /// The floor thread's wake-up lateness (no samples in lockstep).
    pub machine_floor_us: Latency,
    pub missed_commands: Option<u64>,
    /// `lockstep` or `realtime`.
    pub mode: &'static str,
    /// From a state's deadline to its publication, in a realtime run; absent in lockstep.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub plant_lateness_us: Option<Latency>,
    /// From a state's publication to the plant's receipt of its answer, per answered step.
    pub round_trip_us: Latency,
    pub version: u32,
}

impl Timing<'_> {
    /// Each latency with its timing.json name, in the order report.md's table, the console
    /// lines and timing.png show them.
    pub fn latencies(&self) -> Vec<(&'static str, Latency)> {
        let mut v = vec![
            ("round_trip_us", self.round_trip_us.clone()),
            ("compute_us", self.compute_us.clone()),
            ("controller_wake_us", self.controller_wake_us.clone()),
            ("machine_floor_us", self.machine_floor_us.clone()),
        ];
        if let Some(l) = &self.plant_lateness_us {
            v.push(("plant_lateness_us", l.clone()));
        }
        if let Some(l) = &self.link_round_trip_us {
            v.push(("link_round_trip_us", l.clone()));
        }
        v
    }
}

/// timing.json of one run: the latencies of timing.csv's `rows` and of the floor thread
/// (the link's are added by the caller of a run across two hosts), the plant's misses
/// (`stats`) and the conditions.
pub(super) fn timing<'a>(
    ctx: &'a Collected,
    rows: &[TimingRow],
    stats: Option<&ServeStats>,
    mode: &'static str,
    realtime: bool,
) -> Timing<'a> {
    let answered: Vec<&TimingRow> = rows
        .iter()
        .filter(|r| r.applied == Applied::Answer)
        .collect();
    let us = |a: u64, b: u64| (a as f64 - b as f64) * 1e-3;
    let of_answered = |f: &dyn Fn(&TimingRow) -> f64| {
        Latency::of(&answered.iter().map(|r| f(r)).collect::<Vec<_>>())
    };
    Timing {
        compute_us: of_answered(&|r| r.compute_ns as f64 * 1e-3),
        conditions: &ctx.conditions,
        controller_wake_us: of_answered(&|r| us(r.ctrl_received_ns, r.state_published_ns)),
        deadline_misses: stats.map(|s| s.deadline_misses),
        late_commands: stats.map(|s| s.late_commands),
        link_round_trip_us: None,
        machine_floor_method: if realtime {
            "a thread at the pair's scheduling (SCHED_FIFO 80 with --rt) and CPU sleeping to \
             absolute 1 ms deadlines on CLOCK_MONOTONIC (clock_nanosleep TIMER_ABSTIME), its \
             wake-up lateness, as cyclictest measures; taken during this run"
        } else {
            "not measured in lockstep"
        },
        machine_floor_us: Latency::of(&ctx.floor_us),
        missed_commands: stats.map(|s| s.missed_commands),
        mode,
        plant_lateness_us: realtime.then(|| {
            Latency::of(
                &rows
                    .iter()
                    .filter(|r| r.deadline_ns > 0)
                    .map(|r| us(r.state_published_ns, r.deadline_ns))
                    .collect::<Vec<_>>(),
            )
        }),
        round_trip_us: of_answered(&|r| us(r.plant_received_ns, r.state_published_ns)),
        version: TIMING_VERSION,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn conditions() -> Conditions {
        Conditions {
            controller_cpus: vec![1],
            controller_scheduling: ("SCHED_OTHER".into(), 0),
            cpus_online: 2,
            floor_scheduling: Some(("SCHED_FIFO".into(), 80)),
            kernel: "6.1.0".into(),
            load_average: "0.10 0.20 0.30".into(),
            mlockall: "not requested".into(),
            plant_cpus: vec![0],
            plant_scheduling: ("SCHED_OTHER".into(), 0),
            refused: vec!["SCHED_FIFO 80 (not permitted)".into()],
            rt_requested: true,
            wait: "spin".into(),
        }
    }

    /// timing.json's bytes are those of the same record as a sorted JSON map (what the file
    /// held when it was built as a `serde_json::Value`), and each latency the report, the
    /// console and the plots show stands in it under the name they give it.
    #[test]
    fn timing_json_keeps_its_sorted_keys_and_names_each_latency_as_the_report_does() {
        let c = conditions();
        let t = Timing {
            compute_us: Latency::of(&[1.0, 2.0]),
            conditions: &c,
            controller_wake_us: Latency::of(&[3.0]),
            deadline_misses: Some(0),
            late_commands: None,
            link_round_trip_us: Some(Latency::of(&[40.0, 4000.0])),
            machine_floor_method: "not measured in lockstep",
            machine_floor_us: Latency::of(&[]),
            missed_commands: Some(2),
            mode: "realtime",
            plant_lateness_us: Some(Latency::of(&[5.0])),
            round_trip_us: Latency::of(&[6.0, 7.0, 700.0]),
            version: TIMING_VERSION,
        };
        let text = crate::record::to_file_text(&t);
        let value = serde_json::to_value(&t).unwrap();
        assert_eq!(text, crate::record::to_file_text(&value));
        let names: Vec<&str> = t.latencies().iter().map(|(n, _)| *n).collect();
        assert_eq!(
            names,
            [
                "round_trip_us",
                "compute_us",
                "controller_wake_us",
                "machine_floor_us",
                "plant_lateness_us",
                "link_round_trip_us"
            ]
        );
        for (name, l) in t.latencies() {
            assert_eq!(value[name], serde_json::to_value(&l).unwrap(), "{name}");
        }
        // A lockstep run's file has neither the plant's lateness nor the link's round trip.
        let lockstep = Timing {
            plant_lateness_us: None,
            link_round_trip_us: None,
            ..t
        };
        let value = serde_json::to_value(&lockstep).unwrap();
        assert!(
            value.get("plant_lateness_us").is_none() && value.get("link_round_trip_us").is_none()
        );
        assert_eq!(lockstep.latencies().len(), 4);
    }
}
