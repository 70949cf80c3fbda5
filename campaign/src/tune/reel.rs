//! `plant-sim campaign tune` on a reel-law arm (`reel_law = { kp, kd, feed_forward }`): the
//! tuned reel law a control engineer would fly on the tether level, the counterpart of a
//! learned tether level. The same search as the fixed gain's (`gain_search`, its kp x kd pair
//! read as the reel law's kp [V/m] and kd [V s/m], on top of PD's kp1 and kd1), the arm's
//! feed-forward switch kept, the reel loop's sampled stability limit
//! ([`ReelLaw::sampled_loop_stable`]) and its own rule ([`REEL_RULE`]).
use serde_json::{json, Map, Value};

use super::{Flights, TuneOptions, Tuned};
use crate::arm::Arm;
use crate::gain_search::{self, SearchResult, SearchSpec};
use crate::spread::Spread;
use crate::summary::dominates;
use crate::{io_err, CampaignError, Spec};
use plant_sim::closed_loop::control::{FixedGain, ReelLaw};

/// The rule a reel law is picked by, as tune.json and tune.md state it.
pub const REEL_RULE: &str = "the fewest failed samples (a pass criterion or a termination \
    limit crossed), then the lowest median steady-state tether length error, then the lower \
    median steady-state position error (the second figure); a law whose sampled reel loop is \
    unstable never wins over a stable one";

/// True when `a` is better than `b` by [`REEL_RULE`] (non-finite medians are the worst). The
/// failures come first: on `campaigns/training.toml` the stiffest laws (kp 1110 V/m and up)
/// reach tether errors of tens of micrometres while failing 14 to 25 of 200 samples, which no
/// engineer flies.
fn better(a: &Spread, b: &Spread) -> bool {
    let fin = |v: f64| if v.is_finite() { v } else { f64::INFINITY };
    (a.failures, fin(a.tether[1]), fin(a.position[1]))
        < (b.failures, fin(b.tether[1]), fin(b.position[1]))
}

/// The reel law of the search's (kp, kd) pair `g`, with the arm's feed-forward switch.
fn law_of(g: FixedGain, base: ReelLaw) -> ReelLaw {
    ReelLaw {
        kp: g.kp,
        kd: g.kd,
        ..base
    }
}

/// The search of [`super::tune`] on `arm`'s reel law `base`, over the samples of `flights`
/// (the spec's arms already flown on them), writing `tune.json` and `tune.md`.
pub(super) fn tune(
    spec: &Spec,
    opts: &TuneOptions,
    arm: &Arm,
    base: ReelLaw,
    flights: &Flights,
) -> Result<Tuned, CampaignError> {
    let (samples, arms) = (&flights.samples, &flights.arms);
    let n = samples.len() as u64;
    let mut runs = 0u64;
    let first = samples[0].scenario_for(arm);
    let search = gain_search::search(
        &SearchSpec {
            kp: opts.kp.clone(),
            kd: opts.kd.clone(),
            refine: opts.refine,
            max_extend: opts.max_extend,
        },
        |g| law_of(g, base).sampled_loop_stable(&first.gains, &first.nominal, first.dt),
        |gains: &[FixedGain]| {
            let arms_of: Vec<_> = gains
                .iter()
                .map(|g| arm.with_reel_law(law_of(*g, base)))
                .collect();
            let all = flights.fly(&arms_of)?;
            runs += (gains.len() * n as usize) as u64;
            flights.log(format!(
                "{} reel laws x {n} samples flown ({runs} runs so far)",
                gains.len()
            ));
            Ok(all.iter().map(|r| Spread::of(r)).collect())
        },
        better,
    )?;
    let tuned = Tuned {
        reel_law: Some(law_of(search.points[search.best].gain, base)),
        search,
        target_m: f64::NAN,
        samples: n,
        runs,
        seconds: flights.seconds(),
        arm: arm.name.clone(),
        schedule: None,
    };
    std::fs::create_dir_all(&opts.out)
        .map_err(io_err(format!("cannot create {}", opts.out.display())))?;
    let write = |name: &str, bytes: &[u8]| {
        let p = opts.out.join(name);
        std::fs::write(&p, bytes).map_err(io_err(format!("cannot write {}", p.display())))
    };
    let json = tune_json(spec, opts, &tuned, base, arms);
    write(
        msgs::folder::campaign::TUNE,
        (serde_json::to_string_pretty(&json).unwrap_or_default() + "\n").as_bytes(),
    )?;
    write(
        msgs::folder::campaign::TUNE_REPORT,
        tune_md(spec, &tuned, base, arms).as_bytes(),
    )?;
    Ok(tuned)
}

/// The two medians the front is drawn on: tether length error, position error.
fn medians(s: &Spread) -> [f64; 2] {
    [s.tether[1], s.position[1]]
}

/// The laws no other flown law dominates on the two medians, by rising tether error.
fn front(search: &SearchResult<Spread>) -> Vec<usize> {
    let m: Vec<[f64; 2]> = search.points.iter().map(|p| medians(&p.figures)).collect();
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

/// The spec line of the reel law `l`: `reel_law = { kp = .., kd = .., feed_forward = .. }`.
pub(super) fn spec_line(l: &ReelLaw) -> String {
    format!(
        "reel_law = {{ kp = {}, kd = {}, feed_forward = {} }}",
        l.kp, l.kd, l.feed_forward
    )
}

fn tune_json(
    spec: &Spec,
    opts: &TuneOptions,
    t: &Tuned,
    base: ReelLaw,
    arms: &[(String, Spread)],
) -> Value {
    let best = t.search.best();
    let pick = law_of(best.gain, base);
    let point = |p: &gain_search::Point<Spread>| {
        let mut v = p.figures.to_json();
        v["kp"] = json!(p.gain.kp);
        v["kd"] = json!(p.gain.kd);
        v["stable"] = json!(p.stable);
        v
    };
    let arms_json: Map<String, Value> =
        arms.iter().map(|(n, s)| (n.clone(), s.to_json())).collect();
    json!({
        "spec": spec.path.display().to_string(),
        "spec_hash": format!("{:016x}", spec.hash),
        "seed": spec.seed,
        "samples": t.samples,
        "arm": t.arm,
        "law": "reel_law: nu_x = ff + kp (l_d - l) + kd (ldot_d - ldot) per reel [V], on top of \
                PD's kp1, kd1, clamped to +-8 V; ff = (ke / Dr) ldot_d of the nominal model",
        "rule": REEL_RULE,
        "pick": {"kp": pick.kp, "kd": pick.kd, "feed_forward": pick.feed_forward,
                 "figures": best.figures.to_json(), "spec_line": spec_line(&pick)},
        "bracket": t.search.bracket.to_json(),
        "grid": {"kp": opts.kp, "kd": opts.kd, "refine": opts.refine, "max_extend": opts.max_extend,
                 "kp_axis": t.search.kp_axis, "kd_axis": t.search.kd_axis},
        "stability": "a law is stable when one reel's error loop, Eq. (6) on the nominal model \
                      under PD's kp1, kd1 plus the law's kp, kd, sampled every dt with the \
                      voltage held (exact zero-order hold), has its poles inside the unit circle",
        "front": front(&t.search).iter().map(|&i| point(&t.search.points[i])).collect::<Vec<_>>(),
        "points": t.search.points.iter().map(point).collect::<Vec<_>>(),
        "arms": arms_json,
        "runs": t.runs,
        "seconds": t.seconds,
        "jobs": opts.jobs,
        "lanes": opts.lanes,
    })
}

fn tune_md(spec: &Spec, t: &Tuned, base: ReelLaw, arms: &[(String, Spread)]) -> String {
    let best = t.search.best();
    let pick = law_of(best.gain, base);
    let f = &best.figures;
    let mut md = format!(
        "# Reel-law tuning on {}\n\n{} samples (seed {}), the laws flown on arm `{}` in place \
         of a tether policy ({} the ramp's feed-forward); {} laws, {} runs in {:.1} s.\n\n\
         Rule: {REEL_RULE}.\n\n**Pick: kp {} V/m, kd {} V s/m** (`{}`): median tether length \
         error {:.4e} m (p5-p95 {:.3e} .. {:.3e}), median position error {:.4e} m, median ISV \
         {:.4} m^2/s^3, {} failures. The search is {}.\n\n",
        spec.path.display(),
        t.samples,
        spec.seed,
        t.arm,
        if base.feed_forward { "with" } else { "without" },
        t.search.points.len(),
        t.runs,
        t.seconds,
        pick.kp,
        pick.kd,
        spec_line(&pick),
        f.tether[1],
        f.tether[0],
        f.tether[2],
        f.position[1],
        f.isv[1],
        f.failures,
        t.search.bracket.sentence(),
    );
    md.push_str(
        "## The spec's arms on the same samples\n\n| arm | tether length error p50 [m] | \
         position error p50 [m] | ISV p50 [m^2/s^3] |\n|---|---|---|---|\n",
    );
    for (n, s) in arms {
        md.push_str(&format!(
            "| {n} | {:.4e} | {:.4e} | {:.4} |\n",
            s.tether[1], s.position[1], s.isv[1]
        ));
    }
    md.push_str(
        "\n## The front of the laws flown (no other law better on both medians)\n\n| kp [V/m] \
         | kd [V s/m] | tether length error p50 [m] | position error p50 [m] | ISV p50 \
         [m^2/s^3] | stable |\n|---|---|---|---|---|---|\n",
    );
    for i in front(&t.search) {
        let p = &t.search.points[i];
        md.push_str(&format!(
            "| {} | {} | {:.4e} | {:.4e} | {:.4} | {} |\n",
            p.gain.kp,
            p.gain.kd,
            p.figures.tether[1],
            p.figures.position[1],
            p.figures.isv[1],
            if p.stable { "yes" } else { "no" }
        ));
    }
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reel_rule_is_the_failures_then_the_tether_median_then_the_position_median() {
        let f = |tether: f64, position: f64, failures: u64| Spread {
            position: [0.0, position, 1.0],
            isv: [0.0; 3],
            failures,
            tether: [0.0, tether, 1.0],
        };
        let s = |tether: f64, position: f64| f(tether, position, 0);
        // A law that fails a sample more loses, however accurate.
        assert!(better(&s(0.01, 0.05), &f(1e-5, 0.05, 1)));
        assert!(better(&s(0.01, 0.05), &s(0.02, 0.001)));
        assert!(!better(&s(0.02, 0.001), &s(0.01, 0.05)));
        assert!(better(&s(0.01, 0.004), &s(0.01, 0.005)));
        assert!(better(&s(0.5, 0.5), &s(f64::NAN, 0.001)));
    }
}
