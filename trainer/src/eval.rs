//! PD alone against PD + SAC on one scenario, in-process as `plant-sim simulate` flies it (the
//! scenario's sensor noise and actuator limits included), with the report of `plant_sim`,
//! beside the honest baselines: PD + the tether policy alone, and PD + the tether policy plus
//! a fixed extra satellite gain found by a search that brackets its optimum
//! ([`best_fixed_gain`]): the most accurate one, and the cheapest one as accurate as PD + SAC.
use std::path::Path;

use campaign::gain_search::{self, par_map, SearchResult, SearchSpec};
use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::{Controller, Reference};
use msgs::folder::{run, train as files};
use plant_sim::closed_loop::report::Report;
use plant_sim::closed_loop::runlog::RunLog;
use plant_sim::closed_loop::runner::{run_in_process_observed, Recorder};
use plant_sim::closed_loop::scenario::Scenario;

mod error;
mod plots;

use error::written;
pub use error::EvalError;
pub use plots::{plots, Arm};

/// Time series of one run for the figures (one row per control step).
#[derive(Debug, Clone, Default)]
pub struct Series {
    pub t: Vec<f64>,
    /// l_j - l_d, j = 12, 23, 13 [m].
    pub length_error: [Vec<f64>; 3],
    /// Largest |r - r^d| component [m].
    pub position_error: Vec<f64>,
    /// Largest |v - v^d| component [m/s].
    pub velocity_error: Vec<f64>,
    /// Largest and smallest dist/l - 1.
    pub elongation: [Vec<f64>; 2],
    /// Largest |u| component [m/s^2].
    pub thrust: Vec<f64>,
}

/// Flight policy files (bytes): the tether agent's, and the satellite agent's when given
/// (without it the thrusters fly PD alone: the tether level's effect on its own).
pub struct Policies {
    pub tether: Vec<u8>,
    pub satellite: Option<Vec<u8>>,
}

/// The real controller with both policies loaded and activated, as the flight software does.
pub fn controller_with(scenario: &Scenario, p: &Policies) -> Result<Controller, EvalError> {
    let refused = |role| move |source| EvalError::Policy { role, source };
    let mut ctl = scenario.controller();
    let mut t = TetherMlp::boxed();
    t.load_bytes(&p.tether).map_err(refused("tether"))?;
    ctl.activate(AnyPolicy::Tether(t));
    if let Some(bytes) = &p.satellite {
        let mut s = SatelliteMlp::boxed();
        s.load_bytes(bytes).map_err(refused("satellite"))?;
        ctl.activate(AnyPolicy::Satellite(s));
    }
    Ok(ctl)
}

pub use plant_sim::closed_loop::control::FixedGain;

/// The first grid `trainer eval` searches for the best fixed gain: kp [s^-2] in half decades
/// from 1 to 1e4 (1e4 s^-2 is 1/dt^2 at the default dt, the sampled loop's dead-beat gain).
pub const FIXED_GAIN_KP: [f64; 9] = [1.0, 3.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, 10000.0];
/// See [`FIXED_GAIN_KP`]: kd [s^-1] from 1 to 100 (the sampled loop is unstable from PD's kd2
/// + kd = 2/dt, 198 s^-1 at the default dt).
pub const FIXED_GAIN_KD: [f64; 7] = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0, 100.0];
/// Refinements of the search around its best gain (each halves the grid's log step there).
pub const FIXED_GAIN_REFINE: u32 = 2;
/// Values the grid may grow by past each edge when the best gain sits on it.
pub const FIXED_GAIN_MAX_EXTEND: u32 = 4;

/// Which fixed gain a search looks for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GainCriterion {
    /// The smallest steady-state position error, then the lower ISV.
    MostAccurate,
    /// The lowest ISV among the gains whose steady-state position error is at most the given
    /// one [m] (PD + SAC's, in `trainer eval`): the cheapest gain as accurate as it.
    CheapestWithin(f64),
}

impl GainCriterion {
    /// As eval.json and the table state it.
    pub fn text(&self) -> String {
        let on = "each gain flown on PD + the tether policy on the scenario as given (its \
                  [sensors] and [actuators] included)";
        match self {
            GainCriterion::MostAccurate => format!(
                "the smallest steady-state position error (position_error.ss_max_abs, t >= \
                 settle_time), then the lower ISV; {on}"
            ),
            GainCriterion::CheapestWithin(m) => format!(
                "the lowest ISV among the gains whose steady-state position error is at most \
                 {m:.4e} m (PD + SAC's), ties by the lower error; while none is, the smallest \
                 error; {on}"
            ),
        }
    }

    fn better(&self, a: &Report, b: &Report) -> bool {
        let key = |r: &Report| [r.position_error.ss_max_abs, r.isv];
        match *self {
            // "Cheapest within 0 m" while nothing reaches 0: the smallest error, then the ISV.
            GainCriterion::MostAccurate => gain_search::cheapest_meeting(key(a), key(b), -1.0),
            GainCriterion::CheapestWithin(m) => gain_search::cheapest_meeting(key(a), key(b), m),
        }
    }
}

/// Runs `scenario` in-process as `plant-sim simulate` does (`plant_sim::closed_loop::runner::run_in_process`: the
/// controller sees the state through the scenario's `[sensors]`, the plant applies the
/// command through its `[actuators]` limits), with `controller::Controller`: PD alone, or PD +
/// the policies (Eq. 12), or PD + the tether policy + a fixed extra satellite gain (the
/// core's extra law, `controller::core::law::ExtraLaw`). The report and the series are of the
/// true state and the applied command.
pub fn run(
    scenario: &Scenario,
    policies: Option<&Policies>,
    fixed: Option<FixedGain>,
) -> Result<(Report, Series), EvalError> {
    run_logged(scenario, policies, fixed, None)
}

/// [`run`], writing every step into the MCAP file `mcap` too when given (`run.mcap`, as
/// `plant-sim simulate` writes it).
pub fn run_logged(
    scenario: &Scenario,
    policies: Option<&Policies>,
    fixed: Option<FixedGain>,
    mcap: Option<&Path>,
) -> Result<(Report, Series), EvalError> {
    let mut ctl = match policies {
        Some(p) => controller_with(scenario, p)?,
        None => scenario.controller(),
    };
    if fixed.is_some() && ctl.satellite_policy().is_some() {
        return Err(EvalError::FixedWithPolicy);
    }
    ctl.set_extra_law(fixed.map(|g| g.law()));
    let mut rec = Recorder::<std::io::Sink>::new(scenario, None, 1).map_err(EvalError::Record)?;
    if let Some(p) = mcap {
        let log = RunLog::new(scenario, false)
            .with_mcap_file(p)
            .map_err(EvalError::Record)?;
        rec = rec.with_log(log);
    }
    let rp = scenario.reference_params();
    let mut series = Series::default();
    run_in_process_observed(scenario, &mut ctl, &mut rec, |v| {
        let (state, cmd) = (v.truth, v.applied);
        let rf = Reference::at(state.t, &rp);
        series.t.push(state.t);
        for j in 0..3 {
            series.length_error[j].push(state.tether_length(j) - rf.l);
        }
        let (pos, vel) = (state.positions(), state.velocities());
        series
            .position_error
            .push((0..6).map(|k| (pos[k] - rf.r[k]).abs()).fold(0.0, f64::max));
        series
            .velocity_error
            .push((0..6).map(|k| (vel[k] - rf.v[k]).abs()).fold(0.0, f64::max));
        let mut el = [f64::NEG_INFINITY, f64::INFINITY];
        for (j, &(a, b)) in msgs::TETHER_ENDS.iter().enumerate() {
            let (ra, rb) = (state.position(a), state.position(b));
            let d = ((ra[0] - rb[0]).powi(2) + (ra[1] - rb[1]).powi(2)).sqrt();
            let e = d / state.tether_length(j) - 1.0;
            el[0] = el[0].max(e);
            el[1] = el[1].min(e);
        }
        series.elongation[0].push(el[0]);
        series.elongation[1].push(el[1]);
        series
            .thrust
            .push(cmd.u.iter().map(|u| u.abs()).fold(0.0, f64::max));
    })
    .map_err(EvalError::Flight)?;
    let (report, _) = rec.finish().map_err(EvalError::Record)?;
    Ok((report, series))
}

/// Reports of the gains flown so far (a second search re-flies none of them).
pub type GainCache = std::collections::HashMap<(u64, u64), Report>;

/// A fixed extra satellite gain on `scenario` by `criterion`, flown on PD + the tether policy
/// of `policies` within the learned term's thrust limits: the grid [`FIXED_GAIN_KP`] x
/// [`FIXED_GAIN_KD`], widened and refined until the best gain is bracketed
/// (`campaign::gain_search`), the gains flown on every core (those in `cache` are not flown
/// again). Returns the search and the best gain's series.
pub fn best_fixed_gain(
    scenario: &Scenario,
    policies: &Policies,
    criterion: GainCriterion,
    cache: &mut GainCache,
) -> Result<(SearchResult<Report>, Series), EvalError> {
    let tether_only = Policies {
        tether: policies.tether.clone(),
        satellite: None,
    };
    let jobs = std::thread::available_parallelism().map_or(1, |n| n.get());
    let spec = SearchSpec {
        kp: FIXED_GAIN_KP.to_vec(),
        kd: FIXED_GAIN_KD.to_vec(),
        refine: FIXED_GAIN_REFINE,
        max_extend: FIXED_GAIN_MAX_EXTEND,
    };
    let key = |g: &FixedGain| (g.kp.to_bits(), g.kd.to_bits());
    let result = gain_search::search(
        &spec,
        |g| g.sampled_loop_stable(&scenario.gains, scenario.dt),
        |gains| {
            let todo: Vec<FixedGain> = gains
                .iter()
                .filter(|g| !cache.contains_key(&key(g)))
                .copied()
                .collect();
            let flown = par_map(&todo, jobs, |g| {
                run(scenario, Some(&tether_only), Some(*g)).map(|(r, _)| r)
            });
            for (g, r) in todo.iter().zip(flown) {
                cache.insert(key(g), r?);
            }
            Ok::<_, EvalError>(gains.iter().map(|g| cache[&key(g)].clone()).collect())
        },
        |a, b| criterion.better(a, b),
    )?;
    let (_, series) = run(scenario, Some(&tether_only), Some(result.best().gain))?;
    Ok((result, series))
}

/// True when the best gain's thrust reached the learned term's limit (1 m/s^2 per axis) or
/// the plant clipped a command: it sits on an actuator limit too.
fn at_thrust_limit(r: &Report) -> bool {
    r.peak_thrust >= controller::core::law::THRUST_LIMIT - 1e-9 || r.clipped_commands > 0
}

/// A search of eval.json: the gain found, the criterion, the grid, what brackets it, and every
/// gain flown with its main figures.
pub fn search_json(
    search: &SearchResult<Report>,
    criterion: GainCriterion,
    pd_sac: &Report,
) -> serde_json::Value {
    let b = search.best();
    let point = |p: &gain_search::Point<Report>| {
        serde_json::json!({
            "kp": p.gain.kp, "kd": p.gain.kd, "stable": p.stable,
            "position_error_ss_max_abs": p.figures.position_error.ss_max_abs,
            "isv": p.figures.isv, "peak_thrust": p.figures.peak_thrust,
            "clipped_commands": p.figures.clipped_commands,
        })
    };
    let dominating: Vec<serde_json::Value> = search
        .points
        .iter()
        .filter(|p| dominates(&p.figures, pd_sac))
        .map(point)
        .collect();
    serde_json::json!({
        "kp": b.gain.kp,
        "kd": b.gain.kd,
        "criterion": criterion.text(),
        "kp_grid": FIXED_GAIN_KP,
        "kd_grid": FIXED_GAIN_KD,
        "refine": FIXED_GAIN_REFINE,
        "max_extend": FIXED_GAIN_MAX_EXTEND,
        "stability": "a gain is stable when one satellite axis, a double integrator under PD's \
                      kp2, kd2 plus the gain, sampled every dt with the command held, has its \
                      poles inside the unit circle: Kp > 0, Kd dt < 2, Kp dt < 2 Kd",
        "bracket": search.bracket.to_json(),
        "at_thrust_limit": at_thrust_limit(&b.figures),
        "kp_axis": search.kp_axis,
        "kd_axis": search.kd_axis,
        "flown": search.points.len(),
        "points": search.points.iter().map(point).collect::<Vec<_>>(),
        "pd_sac_dominated_by": dominating,
    })
}

/// True when `a` is better than `b` on both steady-state position error and ISV.
fn dominates(a: &Report, b: &Report) -> bool {
    a.position_error.ss_max_abs < b.position_error.ss_max_abs && a.isv < b.isv
}

/// The best gain and its four neighbours on the final grid, for the printed table.
fn search_lines(name: &str, search: &SearchResult<Report>, criterion: GainCriterion) -> String {
    let b = search.best().gain;
    let mut s = format!(
        "{name}: {} gains flown from a {}x{} grid (kp {:?} s^-2, kd {:?} s^-1), widened and \
         refined {} times; criterion: {}\n  best {}: {}{}\n",
        search.points.len(),
        FIXED_GAIN_KP.len(),
        FIXED_GAIN_KD.len(),
        FIXED_GAIN_KP,
        FIXED_GAIN_KD,
        FIXED_GAIN_REFINE,
        criterion.text(),
        b.label(),
        search.bracket.sentence(),
        if at_thrust_limit(&search.best().figures) {
            "; its thrust also reaches the 1 m/s^2 limit (an actuator limit)"
        } else {
            ""
        }
    );
    let find = |kp: f64, kd: f64| {
        search
            .points
            .iter()
            .find(|p| p.gain.kp == kp && p.gain.kd == kd)
    };
    let idx = |axis: &[f64], v: f64| axis.iter().position(|x| *x == v).expect("on the axis");
    let (i, j) = (idx(&search.kp_axis, b.kp), idx(&search.kd_axis, b.kd));
    let rows = [
        ("best", Some(b.kp), Some(b.kd)),
        (
            "kp below",
            i.checked_sub(1).map(|i| search.kp_axis[i]),
            Some(b.kd),
        ),
        ("kp above", search.kp_axis.get(i + 1).copied(), Some(b.kd)),
        (
            "kd below",
            Some(b.kp),
            j.checked_sub(1).map(|j| search.kd_axis[j]),
        ),
        ("kd above", Some(b.kp), search.kd_axis.get(j + 1).copied()),
    ];
    s.push_str(&format!(
        "  {:<9} {:>10} {:>9} {:>7} {:>14} {:>10} {:>11}\n",
        "", "kp [s^-2]", "kd [s^-1]", "stable", "pos err ss [m]", "ISV", "peak thrust"
    ));
    for (name, kp, kd) in rows {
        match (kp, kd) {
            (Some(kp), Some(kd)) => match find(kp, kd) {
                Some(p) => s.push_str(&format!(
                    "  {:<9} {:>10} {:>9} {:>7} {:>14.3e} {:>10.4} {:>11.4}\n",
                    name,
                    p.gain.kp,
                    p.gain.kd,
                    if p.stable { "yes" } else { "no" },
                    p.figures.position_error.ss_max_abs,
                    p.figures.isv,
                    p.figures.peak_thrust
                )),
                None => s.push_str(&format!("  {name:<9} (not flown)\n")),
            },
            _ => s.push_str(&format!("  {name:<9} (the grid's edge)\n")),
        }
    }
    s
}

fn reduction(pd: f64, sac: f64) -> String {
    if pd.abs() < 1e-300 {
        return "n/a".into();
    }
    format!("{:+.1}%", 100.0 * (sac - pd) / pd.abs())
}

/// The paper's comparison table: each figure for every arm (the first is PD) and the change
/// of the last arm (PD + SAC) against PD.
pub fn table(arms: &[(&str, &Report)]) -> String {
    type Figure = fn(&Report) -> f64;
    let rows: [(&str, &str, Figure); 10] = [
        ("tether length error max|.|", "m", |r| {
            r.tether_length_error.max_abs
        }),
        ("  t >= settle", "m", |r| r.tether_length_error.ss_max_abs),
        ("reel speed error max|.|", "m/s", |r| {
            r.reel_speed_error.max_abs
        }),
        ("  t >= settle", "m/s", |r| r.reel_speed_error.ss_max_abs),
        ("position error max|.|", "m", |r| r.position_error.max_abs),
        ("  t >= settle", "m", |r| r.position_error.ss_max_abs),
        ("velocity error max|.|", "m/s", |r| r.velocity_error.max_abs),
        ("  t >= settle", "m/s", |r| r.velocity_error.ss_max_abs),
        ("peak thrust (component)", "m/s^2", |r| r.peak_thrust),
        ("ISV (Eq. 63)", "m^2/s^3", |r| r.isv),
    ];
    let (pd, last) = (arms[0].1, arms[arms.len() - 1]);
    let mut s = format!("{:<28} {:>8}", "figure", "unit");
    for (name, _) in arms {
        s.push_str(&format!(" {name:>14}"));
    }
    s.push_str(&format!(" {:>12}\n", format!("{} vs PD", last.0)));
    for (name, unit, f) in rows {
        s.push_str(&format!("{name:<28} {unit:>8}"));
        for (_, r) in arms {
            s.push_str(&format!(" {:>14.5}", f(r)));
        }
        s.push_str(&format!(" {:>12}\n", reduction(f(pd), f(last.1))));
    }
    s.push_str(&format!("{:<28} {:>8}", "elongation dist/l-1 range", ""));
    for (_, r) in arms {
        let e = format!("{:+.1e}..{:+.1e}", r.elongation.min, r.elongation.max);
        s.push_str(&format!(" {e:>14}"));
    }
    s.push_str(&format!("\n{:<28} {:>8}", "peak tension", "N"));
    for (_, r) in arms {
        s.push_str(&format!(" {:>14.4}", r.peak_tension));
    }
    s.push('\n');
    s
}

/// `trainer eval`: PD, PD + the tether policy, PD + the tether policy + a fixed satellite
/// gain (the most accurate one, and the cheapest one as accurate as PD + SAC), and PD + both
/// policies (PD + the tether policy when no satellite policy is
/// given), each flown as `plant-sim simulate` flies the scenario (sensor noise on what the
/// controller sees, actuator limits on what the plant applies; the figures are of the true
/// state); `dir/eval.json` (`pd`, `pd_tether`, `fixed_gain`, `fixed_gain_matched`,
/// `pd_sac`: full reports with the same keys, `scenario`: its sensors and actuators, and
/// `fixed_gain_search`, `fixed_gain_matched_search`: the gain found, the criterion, what
/// brackets it and every gain flown), the table (returned) and the figures. A `dir` that holds
/// an earlier evaluation's files ([`EVAL_FILES`]) is refused ([`eval_logged`] replaces them
/// with `force`).
pub fn eval(scenario: &Scenario, policies: &Policies, dir: &Path) -> Result<String, EvalError> {
    eval_logged(scenario, policies, dir, false, false)
}

/// The files [`eval`] writes into its folder.
pub const EVAL_FILES: &[&str] = &[
    files::EVAL,
    run::MCAP,
    files::FIG4_PLOT,
    files::FIG5_PLOT,
    files::FIG6_PLOT,
    files::FIG7_PLOT,
    files::FIG8_PLOT,
];

/// [`eval`], and with `mcap` the PD + SAC arm's steps in `dir/run.mcap` (the channels of
/// `plant-sim simulate`'s log); with `force` an earlier evaluation's files in `dir` are
/// replaced instead of refused. The folder is taken as every command takes its `--out`
/// ([`msgs::file::take_out_folder`]), before anything is flown.
pub fn eval_logged(
    scenario: &Scenario,
    policies: &Policies,
    dir: &Path,
    mcap: bool,
    force: bool,
) -> Result<String, EvalError> {
    let _lock = msgs::file::take_out_folder(dir, EVAL_FILES, force).map_err(EvalError::Out)?;
    let tether_only = Policies {
        tether: policies.tether.clone(),
        satellite: None,
    };
    let (pd, pd_series) = run(scenario, None, None)?;
    let (pdt, pdt_series) = run(scenario, Some(&tether_only), None)?;
    let log = dir.join(run::MCAP);
    let (sac, sac_series) = run_logged(
        scenario,
        Some(policies),
        None,
        mcap.then_some(log.as_path()),
    )?;
    let mut cache = GainCache::new();
    let accurate = GainCriterion::MostAccurate;
    let (search, fixed_series) = best_fixed_gain(scenario, policies, accurate, &mut cache)?;
    let within = GainCriterion::CheapestWithin(sac.position_error.ss_max_abs);
    let (matched, matched_series) = best_fixed_gain(scenario, policies, within, &mut cache)?;
    let (gain, fixed) = (search.best().gain, search.best().figures.clone());
    let (mgain, mfixed) = (matched.best().gain, matched.best().figures.clone());
    let json = serde_json::json!({
        "scenario": conditions_json(scenario),
        "pd": pd,
        "pd_tether": pdt,
        "fixed_gain": fixed,
        "fixed_gain_matched": mfixed,
        "pd_sac": sac,
        "fixed_gain_search": search_json(&search, accurate, &sac),
        "fixed_gain_matched_search": search_json(&matched, within, &sac),
    });
    let p = dir.join(files::EVAL);
    let text = serde_json::to_string_pretty(&json).expect("json");
    written(&p, std::fs::write(&p, text))?;
    let fixed_name = format!("fixed {gain}");
    let matched_name = format!("cheap {mgain}");
    let names = [
        "PD",
        "PD+tether",
        fixed_name.as_str(),
        matched_name.as_str(),
        "PD+SAC",
    ];
    let series = [
        &pd_series,
        &pdt_series,
        &fixed_series,
        &matched_series,
        &sac_series,
    ];
    let arms: Vec<Arm<'_>> = (0..names.len())
        .map(|k| (names[k], series[k], ::plots::color(k)))
        .collect();
    if let Err(e) = plots(dir, &arms) {
        eprintln!("warning: eval plots not drawn: {e}");
    }
    let mut text = conditions_line(scenario);
    text.push_str(&table(&[
        (names[0], &pd),
        (names[1], &pdt),
        (names[2], &fixed),
        (names[3], &mfixed),
        (names[4], &sac),
    ]));
    text.push_str(&search_lines(
        &format!("{} (the most accurate fixed gain)", names[2]),
        &search,
        accurate,
    ));
    text.push_str(&search_lines(
        &format!(
            "{} (the cheapest fixed gain as accurate as PD+SAC)",
            names[3]
        ),
        &matched,
        within,
    ));
    let mut flown: Vec<&gain_search::Point<Report>> = search.points.iter().collect();
    flown.extend(
        matched
            .points
            .iter()
            .filter(|p| !search.points.iter().any(|q| q.gain == p.gain)),
    );
    let dominating = flown.iter().filter(|p| dominates(&p.figures, &sac)).count();
    text.push_str(&format!(
        "{}: {dominating} of the {} fixed gains flown beat it on both steady-state position \
         error and ISV\n",
        names[4],
        flown.len()
    ));
    Ok(text)
}

/// The scenario's sensor noise and actuator limits, for eval.json.
fn conditions_json(s: &Scenario) -> serde_json::Value {
    let n = &s.sensors;
    serde_json::json!({
        "name": s.name,
        "duration": s.duration,
        "sensors": {"position_noise": n.position_noise, "velocity_noise": n.velocity_noise,
                    "length_noise": n.length_noise, "length_rate_noise": n.length_rate_noise,
                    "seed": n.seed},
        "actuators": {"max_thrust": s.actuators.max_thrust, "max_voltage": s.actuators.max_voltage},
    })
}

/// One line on what the controller sees and what the plant applies.
fn conditions_line(s: &Scenario) -> String {
    let n = &s.sensors;
    let sensors = if n.is_off() {
        "no sensor noise".to_string()
    } else {
        format!(
            "sensor noise sd: position {} m, velocity {} m/s, length {} m, reel speed {} m/s \
             (seed {}; the controllers see it, the figures are of the true state)",
            n.position_noise, n.velocity_noise, n.length_noise, n.length_rate_noise, n.seed
        )
    };
    let lim = |v: Option<f64>, unit: &str| v.map_or("none".to_string(), |m| format!("{m} {unit}"));
    format!(
        "{sensors}; actuator limits: thrust {}, voltage {}\n",
        lim(s.actuators.max_thrust, "m/s^2 per axis"),
        lim(s.actuators.max_voltage, "V")
    )
}
