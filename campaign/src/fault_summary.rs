//! The `faults` section of `summary.json`: the fault detector over the campaign and how each
//! fault kind's samples ended, per arm.
use std::collections::BTreeMap;

use serde::Serialize;

use super::fly::{SATELLITE_LIMIT, TETHER_LIMIT};
use super::records::{LineRead, SampleLine};
use super::stats::{num, percentile};

/// The fault detector over the campaign (see [`faults`]).
#[derive(Debug, Clone, Serialize)]
pub struct FaultSummary {
    /// Per arm, the detections where no fault was active, over every sample.
    pub false_alarms: BTreeMap<String, usize>,
    /// Per fault kind (`none` for the samples without one), when the spec draws faults.
    pub kinds: BTreeMap<String, KindSummary>,
}

/// One fault kind's samples.
#[derive(Debug, Clone, Serialize)]
pub struct KindSummary {
    pub arms: BTreeMap<String, KindArm>,
    pub samples: usize,
}

/// How one arm did on one fault kind's samples.
#[derive(Debug, Clone, Serialize)]
pub struct KindArm {
    /// The samples beyond their fault's bound and how they ended.
    pub beyond: Ending,
    pub completed: usize,
    /// The largest delay from the fault to its detection [s].
    pub delay_max: Option<f64>,
    /// The median delay from the fault to its detection [s].
    pub delay_p50: Option<f64>,
    /// The samples where the fault was detected on its level.
    pub detected: usize,
    /// `detected` over the samples (none for the samples without a fault).
    pub detection_rate: Option<f64>,
    pub false_alarms: usize,
    pub held: usize,
    /// The samples inside their fault's bound and how they ended.
    pub inside: Ending,
    /// The samples that crossed a termination limit (the same count as `terminated`).
    pub lost: usize,
    pub terminated: usize,
    /// The samples that crossed a termination limit where the first arm did not.
    pub terminated_where_first_did_not: usize,
}

/// How samples ended: `lost` (a termination limit crossed), `held` (not lost, the deployment
/// held short) or `completed` (neither).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Ending {
    pub completed: usize,
    pub held: usize,
    pub lost: usize,
    pub samples: usize,
}

/// Eq. (20)-(21)'s termination limits, crossed by `arm` on line `l`.
fn terminated(l: &SampleLine, arm: &str) -> bool {
    let e = l.arm(arm);
    let over = |k: &str, limit: f64| {
        e.and_then(|e| e.get(k))
            .and_then(|v| v.as_f64())
            .is_none_or(|v| v > limit)
    };
    over("peak_tether_error_norm", TETHER_LIMIT)
        || over("peak_position_error_norm", SATELLITE_LIMIT)
}

/// Whether `arm` held the deployment on line `l` (a jammed reel: the report's
/// `deployment_held`), judged against the held reference from then on.
fn held(l: &SampleLine, arm: &str) -> bool {
    l.arm(arm)
        .is_some_and(|e| e.get("deployment_held").is_some())
}

/// Whether the detector of `arm` fired where no fault was active on line `l`.
fn false_alarm(l: &SampleLine, arm: &str) -> bool {
    l.arm(arm)
        .and_then(|e| e.get("false_alarm"))
        .and_then(|v| v.as_bool())
        == Some(true)
}

/// The fault kind of line `l` (`none` without one).
fn kind_of(l: &SampleLine) -> &str {
    l.param("faults.kind")
        .and_then(|v| v.as_str())
        .unwrap_or("none")
}

/// How the samples `of` ended for `arm`.
fn ending(of: &[&SampleLine], arm: &str) -> Ending {
    let lost = of.iter().filter(|l| terminated(l, arm)).count();
    let held = of
        .iter()
        .filter(|l| !terminated(l, arm) && held(l, arm))
        .count();
    Ending {
        completed: of.len() - lost - held,
        held,
        lost,
        samples: of.len(),
    }
}

/// `arm` on the samples `of` of fault kind `kind`; `first` is the reference arm.
fn kind_arm(of: &[&SampleLine], kind: &str, arm: &str, first: &str) -> KindArm {
    let mut delays: Vec<f64> = of
        .iter()
        .filter_map(|l| {
            let at = l.arm(arm)?.get("fault_detected_at")?.as_f64()?;
            Some(at - l.param("faults.time")?.as_f64()?)
        })
        .collect();
    delays.sort_by(f64::total_cmp);
    // How the samples inside and beyond their fault's bound ended (`fault_bound.inside` of
    // the line, crate::fault_bound).
    let split = |inside: bool| {
        let of: Vec<&SampleLine> = of
            .iter()
            .copied()
            .filter(|l| l.fault_bound.as_ref().map(|b| b.inside) == Some(inside))
            .collect();
        ending(&of, arm)
    };
    let all = ending(of, arm);
    KindArm {
        beyond: split(false),
        completed: all.completed,
        delay_max: num(percentile(&delays, 1.0)),
        delay_p50: num(percentile(&delays, 0.5)),
        detected: delays.len(),
        detection_rate: if of.is_empty() || kind == "none" {
            None
        } else {
            num(delays.len() as f64 / of.len() as f64)
        },
        false_alarms: of.iter().filter(|l| false_alarm(l, arm)).count(),
        held: all.held,
        inside: split(true),
        lost: all.lost,
        terminated: all.lost,
        terminated_where_first_did_not: of
            .iter()
            .filter(|l| terminated(l, arm) && !terminated(l, first))
            .count(),
    }
}

/// The fault detector over the campaign: per arm the false alarms (a detection where no fault
/// was active) over every sample; and per fault kind the samples and, per arm, in how many the
/// fault was detected on its level, the median and largest delay from the fault to the
/// detection, how many crossed a termination limit, and how many crossed one where the first
/// arm did not; and how each sample ended: `lost` (a termination limit crossed, the same count
/// as `terminated`), `held` (not lost, the deployment held short) or `completed` (neither),
/// in all and split into the samples `inside` and `beyond` their fault's bound.
pub fn faults(lines: &[SampleLine], arms: &[String]) -> FaultSummary {
    let false_alarms = arms
        .iter()
        .map(|arm| {
            let n = lines.iter().filter(|l| false_alarm(l, arm)).count();
            (arm.clone(), n)
        })
        .collect();
    let mut kinds: Vec<&str> = Vec::new();
    for l in lines {
        let k = kind_of(l);
        if !kinds.contains(&k) {
            kinds.push(k);
        }
    }
    let mut per_kind = BTreeMap::new();
    if lines.iter().any(|l| l.param("faults.kind").is_some()) {
        for kind in kinds {
            let of: Vec<&SampleLine> = lines.iter().filter(|l| kind_of(l) == kind).collect();
            let by_arm = arms
                .iter()
                .map(|arm| (arm.clone(), kind_arm(&of, kind, arm, &arms[0])))
                .collect();
            per_kind.insert(
                kind.to_string(),
                KindSummary {
                    arms: by_arm,
                    samples: of.len(),
                },
            );
        }
    }
    FaultSummary {
        false_alarms,
        kinds: per_kind,
    }
}
