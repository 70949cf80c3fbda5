//! `campaign tune`'s search of a fixed gain, or of a scheduled gain's stiff gain (its soft
//! gain and ramp as the arm sets them), in place of a satellite policy: the sampled loop's
//! stability limit ([`FixedGain::sampled_loop_stable`]), [`TUNE_RULE`] at the position
//! target, and `tune.json`, `tune.md` and `tune-pareto.png`.
use serde_json::{json, Map, Value};

use super::{Flights, PositionTarget, TuneOptions, Tuned};
use crate::arm::Arm;
use crate::gain_search::{self, SearchResult, SearchSpec};
use crate::spread::Spread;
use crate::summary::dominates;
use crate::{io_err, CampaignError, Spec};
use plant_sim::closed_loop::control::FixedGain;
use plots::pareto::{tune_plot, ParetoPoint, TunePlot};

/// The rule, as tune.json and tune.md state it.
pub const TUNE_RULE: &str = "among the gains whose median steady-state position error is at \
    most the target, the lowest median ISV (ties: the lower median position error); while no \
    gain meets the target, the lowest median position error";

/// True when `a` is better than `b` by [`TUNE_RULE`] at `target` [m].
fn better(a: &Spread, b: &Spread, target: f64) -> bool {
    gain_search::cheapest_meeting(a.medians(), b.medians(), target)
}

/// The search of [`super::tune`] on `arm`'s gain, over the samples of `flights` (the spec's
/// arms already flown on them), writing `tune.json`, `tune.md` and `tune-pareto.png`.
pub(super) fn tune(
    spec: &Spec,
    opts: &TuneOptions,
    arm: &Arm,
    flights: &Flights,
) -> Result<Tuned, CampaignError> {
    // On an arm with a scheduled gain the search flies its stiff gain, the soft gain and the
    // ramp as the arm sets them.
    let schedule = arm.scheduled_gain();
    let arm_with = |g: FixedGain| match schedule {
        Some(s) => arm.with_scheduled_gain(s.with_stiff(g)),
        None => arm.with_fixed_gain(g),
    };
    let (samples, arms) = (&flights.samples, &flights.arms);
    let n = samples.len() as u64;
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
            let all = flights.fly(&arms_of)?;
            runs += (gains.len() * n as usize) as u64;
            flights.log(format!(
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
        seconds: flights.seconds(),
        arm: arm.name.clone(),
        reel_law: None,
        schedule,
    };
    std::fs::create_dir_all(&opts.out)
        .map_err(io_err(format!("cannot create {}", opts.out.display())))?;
    let json = tune_json(spec, opts, &tuned, arms);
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
                .map(|p| (p.figures.medians(), p.stable))
                .collect(),
            front: front(&tuned.search),
            named: named_points(tuned.search.best().gain, &tuned.search.best().figures, arms),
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
        tune_md(spec, &tuned, arms, drawn).as_bytes(),
    )?;
    Ok(tuned)
}

/// The pick (named by its gain) and the spec's arms as the tune plot names them, each with its
/// position error's and ISV's spread.
fn named_points(pick: FixedGain, spread: &Spread, arms: &[(String, Spread)]) -> Vec<ParetoPoint> {
    let point = |name: String, s: &Spread| ParetoPoint {
        name,
        x: s.position,
        y: s.isv,
        dominated: false,
    };
    std::iter::once(point(format!("pick kp {} kd {}", pick.kp, pick.kd), spread))
        .chain(arms.iter().map(|(n, s)| point(n.clone(), s)))
        .collect()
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
    use plant_sim::closed_loop::control::ScheduledGain;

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
