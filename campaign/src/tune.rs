//! `plant-sim campaign tune`: the fixed gain a control engineer would pick on a (training)
//! dispersion. Every gain of a kp x kd grid flies one arm of the spec (its tether level, with
//! the gain in place of a satellite policy) over the spec's samples; the rule picks, among the
//! gains whose median steady-state position error meets a target, the one with the lowest
//! median ISV. The grid is widened and refined around the pick until it is bracketed
//! (`gain_search`), and the spec's own arms fly the same samples as the points to compare with.
//!
//! This module holds what both searches share: the options, the arm tuned, the samples and the
//! spec's arms flown on them ([`Flights`]) and the result ([`Tuned`]); the gain's search is
//! [`gain`], the reel law's [`reel`].
use std::path::PathBuf;
use std::time::Instant;

use super::arm::Arm;
use super::fly::fly_lanes;
use super::spread::{Figures, Spread};
use super::{io_err, parallel, CampaignError, Sample, Spec};
use crate::gain_search::SearchResult;
use plant_sim::closed_loop::control::{ReelLaw, ScheduledGain};
use plant_sim::closed_loop::sensors::NormalMemo;

mod gain;
mod reel;

/// The default first grid, 9 x 9: kp [s^-2] (`--kp`).
pub const DEFAULT_KP: &str = "1,2,3,5,10,20,30,50,100";
/// The default first grid: kd [s^-1] (`--kd`). The sampled loop is unstable from PD's kd2 + kd
/// = 2 / dt (198 s^-1 at the default dt), which the widening reaches when the pick is there.
pub const DEFAULT_KD: &str = "0.5,1,2,3,5,10,20,30,50";
/// Refinements around the pick (`--refine`).
pub const DEFAULT_REFINE: u32 = 2;
/// Values the grid may grow by past each edge (`--max-extend`).
pub const DEFAULT_MAX_EXTEND: u32 = 4;
/// The median position target (`--position-target`): 1 cm.
pub const DEFAULT_TARGET: &str = "0.01";

/// The median position error a tuned gain must meet.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PositionTarget {
    /// In metres.
    Metres(f64),
    /// A share of the spec's first arm's median (e.g. 2 %: `Share(0.02)`).
    Share(f64),
}

impl PositionTarget {
    /// `0.005` (metres) or `2%` (of the spec's first arm's median position error).
    pub fn parse(s: &str) -> Result<PositionTarget, CampaignError> {
        let bad = || {
            CampaignError::Usage(format!(
                "--position-target {s} is not allowed: give metres (e.g. 0.005) or a share of the \
                 spec's first arm's median position error (e.g. 2%), > 0"
            ))
        };
        let t = s.trim();
        let (v, share) = match t.strip_suffix('%') {
            Some(p) => (p.trim().parse::<f64>().map_err(|_| bad())? / 100.0, true),
            None => (t.parse::<f64>().map_err(|_| bad())?, false),
        };
        if !(v.is_finite() && v > 0.0) {
            return Err(bad());
        }
        Ok(if share {
            PositionTarget::Share(v)
        } else {
            PositionTarget::Metres(v)
        })
    }
}

/// How `campaign tune` runs.
#[derive(Debug, Clone)]
pub struct TuneOptions {
    pub out: PathBuf,
    /// The arm whose tether level the gains fly on; default the spec's first arm with a
    /// `fixed_gain`.
    pub arm: Option<String>,
    pub kp: Vec<f64>,
    pub kd: Vec<f64>,
    pub refine: u32,
    pub max_extend: u32,
    pub target: PositionTarget,
    /// Fly the first N samples only (default all).
    pub samples: Option<u64>,
    pub jobs: usize,
    /// Samples each worker flies at once, in lanes (>= 1); the figures are the same for any
    /// count.
    pub lanes: usize,
    /// Log lines on stderr.
    pub progress: bool,
}

/// (steady-state position error, ISV, failed) of every arm of `arms` on every sample, per arm
/// in the samples' order: groups of `lanes` samples, each flown by every arm in turn in lanes
/// ([`fly_lanes`], the single runs' figures bit for bit; the arms of a group read the sensor
/// noise the first drew), `jobs` groups at once.
pub(super) fn flown_in_lanes(
    arms: &[Arm],
    samples: &[Sample],
    lanes: usize,
    jobs: usize,
) -> Result<Vec<Vec<Figures>>, CampaignError> {
    let groups: Vec<&[Sample]> = samples.chunks(lanes).collect();
    let per_group = parallel(0..groups.len() as u64, jobs, |g| {
        let group = groups[g as usize];
        let mut memos = vec![NormalMemo::default(); group.len()];
        let first = group.first().map_or(0, |s| s.index);
        arms.iter()
            .map(|a| {
                let scenarios: Vec<_> = group.iter().map(|s| s.scenario_for(a)).collect();
                let outcomes = fly_lanes(a, &scenarios, &mut memos)
                    .map_err(io_err(format!("samples from {first}")))?;
                Ok(outcomes
                    .iter()
                    .map(|o| {
                        (
                            o.report.position_error.ss_max_abs,
                            o.report.isv,
                            !o.reasons.is_empty(),
                            o.report.tether_length_error.ss_max_abs,
                        )
                    })
                    .collect::<Vec<_>>())
            })
            .collect::<Result<Vec<_>, CampaignError>>()
    })?;
    let mut out = vec![Vec::with_capacity(samples.len()); arms.len()];
    for group in per_group {
        for (a, runs) in out.iter_mut().zip(group) {
            a.extend(runs);
        }
    }
    Ok(out)
}

/// What a search flies on: the samples (the spec's first `samples.len()`), the spec's arms
/// already flown on them (the points to compare with), and how the gains fly: `lanes`
/// samples at once per worker, `jobs` workers, log lines on stderr when `progress`.
pub(super) struct Flights {
    pub(super) samples: Vec<Sample>,
    pub(super) arms: Vec<(String, Spread)>,
    lanes: usize,
    jobs: usize,
    progress: bool,
    started: Instant,
}

impl Flights {
    /// The figures of every arm of `arms` on every sample ([`flown_in_lanes`]).
    pub(super) fn fly(&self, arms: &[Arm]) -> Result<Vec<Vec<Figures>>, CampaignError> {
        flown_in_lanes(arms, &self.samples, self.lanes, self.jobs)
    }

    /// A log line `campaign tune: {what} (12.3 s)` on stderr, when asked for.
    pub(super) fn log(&self, what: String) {
        if self.progress {
            eprintln!(
                "campaign tune: {what} ({:.1} s)",
                self.started.elapsed().as_secs_f64()
            );
        }
    }

    /// Seconds since the samples were drawn.
    pub(super) fn seconds(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }
}

/// Runs `campaign tune` and writes `tune.json`, `tune.md` and `tune-pareto.png` into
/// `opts.out`. Everything is checked before the first sample flies; nothing is written on a
/// refusal.
pub fn tune(spec: &Spec, opts: &TuneOptions) -> Result<Tuned, CampaignError> {
    let arm = arm_to_tune(spec, opts)?;
    let n = sample_count(spec, opts)?;
    let started = Instant::now();
    let samples = parallel(0..n, opts.jobs, |i| spec.sample(i))?;
    let mut flights = Flights {
        samples,
        arms: Vec::new(),
        lanes: opts.lanes.max(1),
        jobs: opts.jobs,
        progress: opts.progress,
        started,
    };
    // The spec's arms on the same samples: the points to compare with, and the reference of a
    // share target.
    flights.arms = spec
        .arms
        .iter()
        .zip(flights.fly(&spec.arms)?)
        .map(|(a, runs)| (a.name.clone(), Spread::of(&runs)))
        .collect();
    flights.log(format!(
        "the spec's {} arms flown on {n} samples",
        flights.arms.len()
    ));
    match arm.plan.reel_law {
        Some(law) => reel::tune(spec, opts, arm, law, &flights),
        None => gain::tune(spec, opts, arm, &flights),
    }
}

/// The arm `campaign tune` flies its gains on: `--arm`, else the spec's first arm with a fixed
/// gain; refused when it flies a satellite policy or the LQR (not with a reel law, which the
/// reel law's search tunes).
fn arm_to_tune<'a>(spec: &'a Spec, opts: &TuneOptions) -> Result<&'a Arm, CampaignError> {
    let arm = match &opts.arm {
        Some(name) => spec.arms.iter().find(|a| &a.name == name).ok_or_else(|| {
            CampaignError::Usage(format!(
                "--arm {name} is not an arm of {} (its arms: {})",
                spec.path.display(),
                spec.arms
                    .iter()
                    .map(|a| a.name.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            ))
        })?,
        None => spec
            .arms
            .iter()
            .find(|a| a.plan.fixed_gain.is_some())
            .ok_or_else(|| {
                CampaignError::Usage(format!(
                    "{} has no arm with a fixed_gain: add one (e.g. fixed = {{ tether_policy = \
                     \"default\", fixed_gain = {{ kp = 10.0, kd = 4.0 }} }}, the tether level the \
                     gains fly on) or pass --arm NAME",
                    spec.path.display()
                ))
            })?,
    };
    if arm.plan.satellite.is_some() && arm.plan.reel_law.is_none() {
        return Err(CampaignError::Usage(format!(
            "--arm {} flies a satellite policy: a fixed gain flies in its place; pick an arm \
             with fixed_gain or with satellite_policy = \"none\"",
            arm.name
        )));
    }
    if arm.plan.satellite_law.is_some()
        && arm.scheduled_gain().is_none()
        && arm.plan.reel_law.is_none()
    {
        return Err(CampaignError::Usage(format!(
            "--arm {} flies the LQR: campaign tune searches a fixed gain, or a scheduled gain's \
             stiff gain, or a reel law; pick an arm with fixed_gain, scheduled_gain, reel_law or \
             satellite_policy = \"none\"",
            arm.name
        )));
    }
    Ok(arm)
}

/// The samples flown (`--samples`, default all of the spec's): at least 1, at most the spec's.
fn sample_count(spec: &Spec, opts: &TuneOptions) -> Result<u64, CampaignError> {
    Ok(match opts.samples {
        Some(0) => {
            return Err(CampaignError::Usage(
                "--samples 0 is not allowed: give at least 1".into(),
            ))
        }
        Some(n) if n > spec.samples => {
            return Err(CampaignError::Usage(format!(
                "--samples {n} is more than the spec's {} samples",
                spec.samples
            )))
        }
        Some(n) => n,
        None => spec.samples,
    })
}

/// What `campaign tune` found.
#[derive(Debug, Clone)]
pub struct Tuned {
    pub search: SearchResult<Spread>,
    pub target_m: f64,
    pub samples: u64,
    pub runs: u64,
    pub seconds: f64,
    pub arm: String,
    /// The pick as a reel law, when the arm tuned is a reel-law arm (`reel_law`): the search's
    /// kp and kd are then the reel law's [V/m], [V s/m].
    pub reel_law: Option<ReelLaw>,
    /// The arm's scheduled gain, whose stiff gain the search flew (`None`: a fixed gain).
    pub schedule: Option<ScheduledGain>,
}

impl Tuned {
    /// The spec line of the pick: `fixed_gain = { .. }`, `scheduled_gain = { .. }` or
    /// `reel_law = { .. }`.
    pub fn spec_line(&self) -> String {
        if let Some(l) = &self.reel_law {
            return reel::spec_line(l);
        }
        let g = self.search.best().gain;
        match self.schedule {
            None => format!("fixed_gain = {{ kp = {}, kd = {} }}", g.kp, g.kd),
            Some(s) => format!(
                "scheduled_gain = {{ soft = {{ kp = {}, kd = {} }}, stiff = {{ kp = {}, kd = {} }}, \
                 from = {}, to = {} }}",
                s.soft.kp, s.soft.kd, g.kp, g.kd, s.from, s.to
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_target_is_metres_or_a_share_and_is_checked() {
        assert_eq!(
            PositionTarget::parse("0.005").unwrap(),
            PositionTarget::Metres(0.005)
        );
        assert_eq!(
            PositionTarget::parse("2%").unwrap(),
            PositionTarget::Share(0.02)
        );
        for bad in ["-1", "0", "x%", "nan", ""] {
            let e = PositionTarget::parse(bad).unwrap_err().to_string();
            assert!(
                e.starts_with(&format!("--position-target {bad} is not allowed")),
                "{e}"
            );
        }
    }
}
