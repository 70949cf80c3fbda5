//! `plant-sim campaign tune`: the fixed gain a control engineer would pick on a (training)
//! dispersion. Every gain of a kp x kd grid flies one arm of the spec (its tether level, with
//! the gain in place of a satellite policy) over the spec's samples; the rule picks, among the
//! gains whose median steady-state position error meets a target, the one with the lowest
//! median ISV. The grid is widened and refined around the pick until it is bracketed
//! (`gain_search`), and the spec's own arms fly the same samples as the points to compare with.
use std::path::PathBuf;
use std::time::Instant;

use serde_json::{json, Map, Value};

use super::arm::Arm;
use super::fly::fly_lanes;
use super::pareto::{tune_plot, TunePlot};
use super::summary::dominates;
use super::{io_err, parallel, CampaignError, Sample, Spec};
use crate::closed_loop::control::{FixedGain, ReelLaw, ScheduledGain};
use crate::closed_loop::gain_search::{self, SearchResult, SearchSpec};
use crate::closed_loop::sensors::NormalMemo;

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

/// One run's figures for the search: (steady-state position error, ISV, failed, steady-state
/// tether length error).
pub(super) type Figures = (f64, f64, bool, f64);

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

/// The rule, as tune.json and tune.md state it.
pub const TUNE_RULE: &str = "among the gains whose median steady-state position error is at \
    most the target, the lowest median ISV (ties: the lower median position error); while no \
    gain meets the target, the lowest median position error";

/// True when `a` is better than `b` by [`TUNE_RULE`] at `target` [m].
fn better(a: &Spread, b: &Spread, target: f64) -> bool {
    gain_search::cheapest_meeting(a.medians(), b.medians(), target)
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
            return super::tune_reel::spec_line(l);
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

/// Runs `campaign tune` and writes `tune.json`, `tune.md` and `tune-pareto.png` into
/// `opts.out`. Everything is checked before the first sample flies; nothing is written on a
/// refusal.
pub fn tune(spec: &Spec, opts: &TuneOptions) -> Result<Tuned, CampaignError> {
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
    // On an arm with a scheduled gain the search flies its stiff gain, the soft gain and the
    // ramp as the arm sets them.
    let schedule = arm.scheduled_gain();
    if arm.plan.satellite_law.is_some() && schedule.is_none() && arm.plan.reel_law.is_none() {
        return Err(CampaignError::Usage(format!(
            "--arm {} flies the LQR: campaign tune searches a fixed gain, or a scheduled gain's \
             stiff gain, or a reel law; pick an arm with fixed_gain, scheduled_gain, reel_law or \
             satellite_policy = \"none\"",
            arm.name
        )));
    }
    let arm_with = |g: FixedGain| match schedule {
        Some(s) => arm.with_scheduled_gain(s.with_stiff(g)),
        None => arm.with_fixed_gain(g),
    };
    let n = match opts.samples {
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
    };
    let started = Instant::now();
    let samples = parallel(0..n, opts.jobs, |i| spec.sample(i))?;
    let log = |what: String| {
        if opts.progress {
            eprintln!(
                "campaign tune: {what} ({:.1} s)",
                started.elapsed().as_secs_f64()
            );
        }
    };
    // The spec's arms on the same samples: the points to compare with, and the reference of a
    // share target.
    let lanes = opts.lanes.max(1);
    let flown = |arms: &[Arm]| flown_in_lanes(arms, &samples, lanes, opts.jobs);
    let arms: Vec<(String, Spread)> = spec
        .arms
        .iter()
        .zip(flown(&spec.arms)?)
        .map(|(a, runs)| (a.name.clone(), Spread::of(&runs)))
        .collect();
    log(format!(
        "the spec's {} arms flown on {n} samples",
        arms.len()
    ));
    if let Some(law) = arm.plan.reel_law {
        return super::tune_reel::tune(spec, opts, arm, law, &samples, &arms, flown, started);
    }
    let target_m = match opts.target {
        PositionTarget::Metres(m) => m,
        PositionTarget::Share(s) => s * arms[0].1.position[1],
    };
    let mut runs = 0u64;
    let search = gain_search::search(
        &SearchSpec {
            kp: opts.kp.clone(),
            kd: opts.kd.clone(),
            refine: opts.refine,
            max_extend: opts.max_extend,
        },
        |g| {
            let s = samples[0].scenario_for(arm);
            g.sampled_loop_stable(&s.gains, s.dt)
        },
        |gains: &[FixedGain]| {
            let arms_of: Vec<_> = gains.iter().map(|g| arm_with(*g)).collect();
            let all = flown(&arms_of)?;
            runs += (gains.len() * n as usize) as u64;
            log(format!(
                "{} gains x {n} samples flown ({runs} runs so far)",
                gains.len()
            ));
            Ok(all.iter().map(|r| Spread::of(r)).collect())
        },
        |a, b| better(a, b, target_m),
    )?;
    let tuned = Tuned {
        search,
        target_m,
        samples: n,
        runs,
        seconds: started.elapsed().as_secs_f64(),
        arm: arm.name.clone(),
        reel_law: None,
        schedule,
    };
    std::fs::create_dir_all(&opts.out)
        .map_err(io_err(format!("cannot create {}", opts.out.display())))?;
    let json = tune_json(spec, opts, &tuned, &arms);
    let write = |name: &str, bytes: &[u8]| {
        let p = opts.out.join(name);
        std::fs::write(&p, bytes).map_err(io_err(format!("cannot write {}", p.display())))
    };
    write(
        msgs::folder::campaign::TUNE,
        (serde_json::to_string_pretty(&json).unwrap_or_default() + "\n").as_bytes(),
    )?;
    let drawn = tune_plot(
        &opts.out.join(msgs::folder::campaign::TUNE_PLOT),
        &TunePlot {
            gains: tuned
                .search
                .points
                .iter()
                .map(|p| (p.gain, p.figures.medians(), p.stable))
                .collect(),
            front: front(&tuned.search),
            pick: (tuned.search.best().gain, tuned.search.best().figures),
            arms: arms.clone(),
            target_m,
        },
    )
    .map_err(|e| CampaignError::Io {
        what: format!(
            "cannot draw {}",
            opts.out.join(msgs::folder::campaign::TUNE_PLOT).display()
        ),
        error: e.to_string(),
    })?;
    write(
        msgs::folder::campaign::TUNE_REPORT,
        tune_md(spec, &tuned, &arms, drawn).as_bytes(),
    )?;
    Ok(tuned)
}

/// The gains no other flown gain dominates on the two medians, by rising position error.
fn front(search: &SearchResult<Spread>) -> Vec<usize> {
    let m: Vec<[f64; 2]> = search.points.iter().map(|p| p.figures.medians()).collect();
    let mut f: Vec<usize> = (0..m.len())
        .filter(|&i| !(0..m.len()).any(|j| j != i && dominates(m[j], m[i])))
        .collect();
    f.sort_by(|&a, &b| {
        m[a][0]
            .total_cmp(&m[b][0])
            .then(m[a][1].total_cmp(&m[b][1]))
    });
    f
}

fn tune_json(spec: &Spec, opts: &TuneOptions, t: &Tuned, arms: &[(String, Spread)]) -> Value {
    let best = t.search.best();
    let point = |p: &gain_search::Point<Spread>| {
        let mut v = p.figures.to_json();
        v["kp"] = json!(p.gain.kp);
        v["kd"] = json!(p.gain.kd);
        v["stable"] = json!(p.stable);
        v["meets_target"] = json!(p.figures.position[1] <= t.target_m);
        v
    };
    let arms_json: Map<String, Value> =
        arms.iter().map(|(n, s)| (n.clone(), s.to_json())).collect();
    let pick_vs: Map<String, Value> = arms
        .iter()
        .map(|(n, s)| {
            let (a, b) = (best.figures.medians(), s.medians());
            let rel = if dominates(a, b) {
                "dominates"
            } else if dominates(b, a) {
                "dominated by"
            } else {
                "neither"
            };
            (n.clone(), json!(rel))
        })
        .collect();
    json!({
        "spec": spec.path.display().to_string(),
        "spec_hash": format!("{:016x}", spec.hash),
        "seed": spec.seed,
        "samples": t.samples,
        "arm": t.arm,
        "rule": TUNE_RULE,
        "target": {
            "given": match opts.target {
                PositionTarget::Metres(m) => format!("{m} m"),
                PositionTarget::Share(s) => format!("{}% of {}'s median", s * 100.0, arms[0].0),
            },
            "position_error_m": t.target_m,
        },
        "pick": {"kp": best.gain.kp, "kd": best.gain.kd, "figures": best.figures.to_json(),
                 "meets_target": best.figures.position[1] <= t.target_m,
                 "against_the_arms": pick_vs,
                 "spec_line": t.spec_line()},
        "bracket": t.search.bracket.to_json(),
        "grid": {"kp": opts.kp, "kd": opts.kd, "refine": opts.refine, "max_extend": opts.max_extend,
                 "kp_axis": t.search.kp_axis, "kd_axis": t.search.kd_axis},
        "stability": "a gain is stable when one satellite axis, a double integrator under PD's \
                      kp2, kd2 plus the gain, sampled every dt with the command held, has its \
                      poles inside the unit circle: Kp > 0, Kd dt < 2, Kp dt < 2 Kd",
        "front": front(&t.search).iter().map(|&i| point(&t.search.points[i])).collect::<Vec<_>>(),
        "points": t.search.points.iter().map(point).collect::<Vec<_>>(),
        "arms": arms_json,
        "runs": t.runs,
        "seconds": t.seconds,
        "jobs": opts.jobs,
        "lanes": opts.lanes,
    })
}

fn tune_md(spec: &Spec, t: &Tuned, arms: &[(String, Spread)], drawn: bool) -> String {
    let best = t.search.best();
    let mut md = format!(
        "# {} tuning on {}\n\n{} samples (seed {}), the gains flown on arm `{}` in \
         place of a satellite policy{}; {} gains, {} runs in {:.1} s.\n\nRule: {TUNE_RULE}. \
         Target: median position error <= {:.4e} m.\n\n**Pick: kp {} s^-2, kd {} s^-1** \
         (`{}`): median position error {:.4e} m (p5-p95 \
         {:.3e} .. {:.3e}), median ISV {:.4} m^2/s^3 (p5-p95 {:.4} .. {:.4}), {} failures. The \
         search is {}.\n\n",
        if t.schedule.is_some() {
            "Scheduled-gain"
        } else {
            "Fixed-gain"
        },
        spec.path.display(),
        t.samples,
        spec.seed,
        t.arm,
        match t.schedule {
            Some(s) => format!(
                " (as the stiff gain of its schedule: {} until {} s, the stiff gain from {} s)",
                s.soft.label(),
                s.from,
                s.to
            ),
            None => String::new(),
        },
        t.search.points.len(),
        t.runs,
        t.seconds,
        t.target_m,
        best.gain.kp,
        best.gain.kd,
        t.spec_line(),
        best.figures.position[1],
        best.figures.position[0],
        best.figures.position[2],
        best.figures.isv[1],
        best.figures.isv[0],
        best.figures.isv[2],
        best.figures.failures,
        t.search.bracket.sentence(),
    );
    md.push_str("## The spec's arms on the same samples\n\n| arm | position error p50 [m] | ISV p50 [m^2/s^3] | the pick against it |\n|---|---|---|---|\n");
    for (n, s) in arms {
        let (a, b) = (best.figures.medians(), s.medians());
        let rel = if dominates(a, b) {
            "dominates it"
        } else if dominates(b, a) {
            "is dominated by it"
        } else {
            "neither dominates"
        };
        md.push_str(&format!(
            "| {n} | {:.4e} | {:.4} | {rel} |\n",
            s.position[1], s.isv[1]
        ));
    }
    md.push_str("\n## The front of the gains flown (no other gain better on both medians)\n\n| kp [s^-2] | kd [s^-1] | position error p50 [m] | ISV p50 [m^2/s^3] | meets the target |\n|---|---|---|---|---|\n");
    for i in front(&t.search) {
        let p = &t.search.points[i];
        md.push_str(&format!(
            "| {} | {} | {:.4e} | {:.4} | {} |\n",
            p.gain.kp,
            p.gain.kd,
            p.figures.position[1],
            p.figures.isv[1],
            if p.figures.position[1] <= t.target_m {
                "yes"
            } else {
                "no"
            }
        ));
    }
    if drawn {
        md.push_str(&format!(
            "\n![gains and arms]({})\n",
            msgs::folder::campaign::TUNE_PLOT
        ));
    }
    md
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

    /// A synthetic spread whose answer is known: the median position error falls with kp
    /// (1 cm is met from kp 4 on), the median ISV is a bowl around kp 8, kd 4. Of the 3 x 3
    /// grid the rule's pick is its centre, interior, whatever the search flies around it.
    #[test]
    fn the_search_with_the_tune_rule_picks_the_interior_point_of_a_known_spread() {
        let spread = |g: &FixedGain| {
            let p = 0.04 / g.kp;
            let i = 1.0 + (g.kp / 8.0).ln().powi(2) + (g.kd / 4.0).ln().powi(2);
            Spread {
                position: [p * 0.5, p, p * 2.0],
                isv: [i * 0.9, i, i * 1.1],
                failures: 0,
                tether: [0.0; 3],
            }
        };
        let mut flown = 0;
        let r = gain_search::search(
            &SearchSpec {
                kp: vec![2.0, 8.0, 32.0],
                kd: vec![1.0, 4.0, 16.0],
                refine: 1,
                max_extend: 2,
            },
            |_| true,
            |gains: &[FixedGain]| -> Result<Vec<Spread>, ()> {
                flown += gains.len();
                Ok(gains.iter().map(spread).collect())
            },
            |a, b| better(a, b, 0.01),
        )
        .unwrap();
        assert_eq!(r.best().gain, FixedGain { kp: 8.0, kd: 4.0 });
        assert_eq!(r.bracket.verdict(), "interior", "{:?}", r.bracket);
        assert!(flown > 9, "the refinement flew the pick's new neighbours");
        // Every point that meets the target is no cheaper than the pick.
        for p in &r.points {
            if p.figures.position[1] <= 0.01 {
                assert!(p.figures.isv[1] >= r.best().figures.isv[1], "{:?}", p.gain);
            }
        }
    }

    #[test]
    fn a_scheduled_pick_keeps_its_soft_gain_and_its_ramp() {
        let soft = FixedGain { kp: 5.0, kd: 20.0 };
        let s = ScheduledGain::checked(soft, soft, 2.0, 8.0).unwrap();
        let search = gain_search::search(
            &SearchSpec {
                kp: vec![40.0],
                kd: vec![60.0],
                refine: 0,
                max_extend: 0,
            },
            |_| true,
            |g: &[FixedGain]| -> Result<Vec<Spread>, ()> {
                Ok(g.iter()
                    .map(|g| Spread::of(&[(g.kp, 1.0, false, 0.0)]))
                    .collect())
            },
            |a, b| better(a, b, 0.01),
        )
        .unwrap();
        let g = search.best().gain;
        let t = Tuned {
            search,
            target_m: 0.01,
            samples: 1,
            runs: 1,
            seconds: 0.0,
            arm: "scheduled".into(),
            reel_law: None,
            schedule: Some(s),
        };
        assert_eq!(
            t.spec_line(),
            format!(
                "scheduled_gain = {{ soft = {{ kp = 5, kd = 20 }}, stiff = {{ kp = {}, kd = {} }}, \
                 from = 2, to = 8 }}",
                g.kp, g.kd
            )
        );
        assert_eq!(
            Tuned {
                schedule: None,
                ..t
            }
            .spec_line(),
            format!("fixed_gain = {{ kp = {}, kd = {} }}", g.kp, g.kd)
        );
    }

    #[test]
    fn the_rule_is_on_the_medians() {
        let s = |p: f64, i: f64| Spread {
            position: [0.0, p, 1.0],
            isv: [100.0, i, 0.0],
            failures: 0,
            tether: [0.0; 3],
        };
        assert!(better(&s(0.009, 5.0), &s(0.005, 9.0), 0.01));
        assert!(!better(&s(0.011, 5.0), &s(0.005, 9.0), 0.01));
    }
}
