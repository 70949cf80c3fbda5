//! PD alone against PD + SAC on one scenario, in-process, with the report of `plant_sim`,
//! beside the two honest baselines: PD + the tether policy alone, and PD + the tether policy
//! + the best fixed extra satellite gain of a grid search ([`best_fixed_gain`]).
use std::path::Path;

use std::cmp::Ordering;

use controller::core::law;
use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::{Controller, Reference};
use msgs::policy::Law;
use msgs::{Command, State};
use plant_sim::closed_loop::report::Report;
use plant_sim::closed_loop::runner::Recorder;
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::plant::simulation::Simulation;
use plotters::style::{RGBColor, BLUE, RED};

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
pub fn controller_with(scenario: &Scenario, p: &Policies) -> Result<Controller, String> {
    let mut ctl = Controller::new(scenario.controller_config());
    let mut t = TetherMlp::boxed();
    t.load_bytes(&p.tether)
        .map_err(|e| format!("tether policy: {e}"))?;
    ctl.activate(AnyPolicy::Tether(t));
    if let Some(bytes) = &p.satellite {
        let mut s = SatelliteMlp::boxed();
        s.load_bytes(bytes)
            .map_err(|e| format!("satellite policy: {e}"))?;
        ctl.activate(AnyPolicy::Satellite(s));
    }
    Ok(ctl)
}

/// A fixed extra satellite gain on top of PD and the tether policy: the simple controller a
/// control engineer tunes by hand, `u_l = clip(kp (r^d - r) + kd (v^d - v), -1, 1)` per axis
/// (`controller::core::law` under the gains law, with the same clamp and the same total
/// thrust limit as a learned term).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct FixedGain {
    /// [s^-2]
    pub kp: f64,
    /// [s^-1]
    pub kd: f64,
}

/// The grid `trainer eval` searches for the best fixed gain: kp [s^-2] x kd [s^-1], within the
/// satellite gain law's ranges (`controller::core::law::SATELLITE_GAIN_BOUNDS`).
pub const FIXED_GAIN_KP: [f64; 9] = [1.0, 2.0, 5.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0];
/// See [`FIXED_GAIN_KP`].
pub const FIXED_GAIN_KD: [f64; 7] = [1.0, 2.0, 4.0, 8.0, 12.0, 16.0, 20.0];

/// Runs `scenario` with `controller::Controller`: PD alone, or PD + the policies (Eq. 12),
/// plus a fixed extra satellite gain when given, recording the report and the series.
pub fn run(
    scenario: &Scenario,
    policies: Option<&Policies>,
    fixed: Option<FixedGain>,
) -> Result<(Report, Series), String> {
    let mut sim = Simulation::new(scenario.clone());
    let mut ctl = match policies {
        Some(p) => controller_with(scenario, p)?,
        None => Controller::new(scenario.controller_config()),
    };
    let mut rec = Recorder::<std::io::Sink>::new(scenario, None, 1).map_err(|e| e.to_string())?;
    let rp = scenario.reference_params();
    let mut cmd = Command::ZERO;
    let mut series = Series::default();
    loop {
        let state = sim.state();
        ctl.step(&state, &mut cmd)
            .map_err(|e| format!("step {}: {e}", state.step))?;
        let rf = Reference::at(state.t, &rp);
        if let Some(g) = fixed {
            // On the state the controller flew: the navigation filter's estimate when it is on.
            let seen = cmd
                .estimated()
                .map_or(state, |y| State::new(state.step, state.t, *y));
            let gains = [g.kp, g.kd, g.kp, g.kd, g.kp, g.kd];
            let mut u_l = law::satellite_term(Law::Gains, &gains, &seen, &rf);
            law::within_thrust_limit(&cmd.u, &mut u_l);
            for (u, l) in cmd.u.iter_mut().zip(u_l) {
                *u += l;
            }
            ctl.command_sent(&cmd);
        }
        rec.record(&sim, &state, &cmd).map_err(|e| e.to_string())?;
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
        if sim.is_done() {
            break;
        }
        if !state.is_finite() {
            return Err(format!("the plant diverged at step {}", state.step));
        }
        sim.advance(&cmd);
    }
    let (report, _) = rec.finish().map_err(|e| e.to_string())?;
    Ok((report, series))
}

/// The best fixed extra satellite gain over the grid [`FIXED_GAIN_KP`] x [`FIXED_GAIN_KD`] on
/// `scenario`, flown on PD + the tether policy of `policies` within the learned term's thrust
/// limits: the smallest steady-state position error (largest component, t >= settle_time),
/// ties broken by the lower ISV. Returns the gain and its run.
pub fn best_fixed_gain(
    scenario: &Scenario,
    policies: &Policies,
) -> Result<(FixedGain, Report, Series), String> {
    let tether_only = Policies {
        tether: policies.tether.clone(),
        satellite: None,
    };
    let mut best: Option<(FixedGain, Report, Series)> = None;
    for kp in FIXED_GAIN_KP {
        for kd in FIXED_GAIN_KD {
            let g = FixedGain { kp, kd };
            let (r, series) = run(scenario, Some(&tether_only), Some(g))?;
            let score = |r: &Report| {
                let e = r.position_error.ss_max_abs;
                (if e.is_finite() { e } else { f64::INFINITY }, r.isv)
            };
            let better = match &best {
                None => true,
                Some((_, b, _)) => score(&r).partial_cmp(&score(b)) == Some(Ordering::Less),
            };
            if better {
                best = Some((g, r, series));
            }
        }
    }
    Ok(best.expect("the grid is not empty"))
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
        s.push_str(&format!(" {name:>12}"));
    }
    s.push_str(&format!(" {:>12}\n", format!("{} vs PD", last.0)));
    for (name, unit, f) in rows {
        s.push_str(&format!("{name:<28} {unit:>8}"));
        for (_, r) in arms {
            s.push_str(&format!(" {:>12.5}", f(r)));
        }
        s.push_str(&format!(" {:>12}\n", reduction(f(pd), f(last.1))));
    }
    s.push_str(&format!("{:<28} {:>8}", "elongation dist/l-1 range", ""));
    for (_, r) in arms {
        let e = format!("{:+.1e}..{:+.1e}", r.elongation.min, r.elongation.max);
        s.push_str(&format!(" {e:>12}"));
    }
    s.push_str(&format!("\n{:<28} {:>8}", "peak tension", "N"));
    for (_, r) in arms {
        s.push_str(&format!(" {:>12.4}", r.peak_tension));
    }
    s.push('\n');
    s
}

fn pts(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y.iter().copied()).collect()
}

/// One arm of the comparison: its name, its series and its colour in the figures.
pub type Arm<'a> = (&'a str, &'a Series, RGBColor);

/// The colours of the arms, in the order `eval` runs them.
pub const ARM_COLOURS: [RGBColor; 4] = [RED, RGBColor(255, 140, 0), RGBColor(0, 160, 0), BLUE];

/// The paper's Figs. 4-8 for every arm on shared axes, as PNGs in `dir`. Fig. 4 shows each
/// arm's largest |l_j - l_d| over the three tethers, Fig. 7 each arm's largest and smallest
/// elongation; Figs. 4-6 have a logarithmic error axis (PD's metres beside millimetres).
pub fn plots(dir: &Path, arms: &[Arm<'_>]) -> Result<(), Box<dyn std::error::Error>> {
    let each = |f: &dyn Fn(&Series) -> Vec<f64>| -> Vec<crate::plot::Series> {
        arms.iter()
            .map(|(name, s, c)| (name.to_string(), pts(&s.t, &f(s)), *c))
            .collect()
    };
    let worst_length = |s: &Series| -> Vec<f64> {
        (0..s.t.len())
            .map(|k| {
                (0..3)
                    .map(|j| s.length_error[j][k].abs())
                    .fold(0.0, f64::max)
            })
            .collect()
    };
    crate::plot::lines_log(
        &dir.join("fig4_tether_length_error.png"),
        "Largest tether length error |l - l_d| (Fig. 4)",
        "t [s]",
        "m",
        &each(&worst_length),
        1e-5,
    )?;
    crate::plot::lines_log(
        &dir.join("fig5_position_error.png"),
        "Largest satellite position error |r - r^d| (Fig. 5)",
        "t [s]",
        "m",
        &each(&|s| s.position_error.clone()),
        1e-5,
    )?;
    crate::plot::lines_log(
        &dir.join("fig6_velocity_error.png"),
        "Largest satellite velocity error |v - v^d| (Fig. 6)",
        "t [s]",
        "m/s",
        &each(&|s| s.velocity_error.clone()),
        1e-6,
    )?;
    let mut el = Vec::new();
    for (name, s, c) in arms {
        el.push((format!("{name} max"), pts(&s.t, &s.elongation[0]), *c));
        el.push((format!("{name} min"), pts(&s.t, &s.elongation[1]), *c));
    }
    crate::plot::lines(
        &dir.join("fig7_elongation.png"),
        "Tether elongation dist/l - 1 (Fig. 7)",
        "t [s]",
        "-",
        &el,
    )?;
    crate::plot::lines(
        &dir.join("fig8_thrust.png"),
        "Largest thrust component |u| (Fig. 8)",
        "t [s]",
        "m/s^2",
        &each(&|s| s.thrust.clone()),
    )?;
    Ok(())
}

/// `trainer eval`: PD, PD + the tether policy, PD + the tether policy + the best fixed
/// satellite gain, and PD + both policies (PD + the tether policy when no satellite policy is
/// given); `dir/eval.json` (`pd`, `pd_tether`, `fixed_gain`, `pd_sac`: full reports with the
/// same keys, and `fixed_gain_search`: the gain found and the grid), the table (returned) and
/// the figures.
pub fn eval(scenario: &Scenario, policies: &Policies, dir: &Path) -> Result<String, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let tether_only = Policies {
        tether: policies.tether.clone(),
        satellite: None,
    };
    let (pd, pd_series) = run(scenario, None, None)?;
    let (pdt, pdt_series) = run(scenario, Some(&tether_only), None)?;
    let (gain, fixed, fixed_series) = best_fixed_gain(scenario, policies)?;
    let (sac, sac_series) = run(scenario, Some(policies), None)?;
    let json = serde_json::json!({
        "pd": pd,
        "pd_tether": pdt,
        "fixed_gain": fixed,
        "pd_sac": sac,
        "fixed_gain_search": {
            "kp": gain.kp,
            "kd": gain.kd,
            "kp_grid": FIXED_GAIN_KP,
            "kd_grid": FIXED_GAIN_KD,
            "criterion": "smallest position_error.ss_max_abs, then lowest isv; flown on PD + the \
                          tether policy within the learned term's thrust limits",
        },
    });
    let p = dir.join("eval.json");
    std::fs::write(&p, serde_json::to_string_pretty(&json).expect("json"))
        .map_err(|e| format!("{}: {e}", p.display()))?;
    let fixed_name = format!("fixed {}/{}", gain.kp, gain.kd);
    let names = ["PD", "PD+tether", fixed_name.as_str(), "PD+SAC"];
    let series = [&pd_series, &pdt_series, &fixed_series, &sac_series];
    let arms: Vec<Arm<'_>> = (0..4)
        .map(|k| (names[k], series[k], ARM_COLOURS[k]))
        .collect();
    if let Err(e) = plots(dir, &arms) {
        eprintln!("warning: eval plots not drawn: {e}");
    }
    let mut text = table(&[
        (names[0], &pd),
        (names[1], &pdt),
        (names[2], &fixed),
        (names[3], &sac),
    ]);
    text.push_str(&format!(
        "fixed gain: the best of a {}x{} grid (kp {:?} s^-2, kd {:?} s^-1) by steady-state \
         position error: kp {} s^-2, kd {} s^-1\n",
        FIXED_GAIN_KP.len(),
        FIXED_GAIN_KD.len(),
        FIXED_GAIN_KP,
        FIXED_GAIN_KD,
        gain.kp,
        gain.kd
    ));
    Ok(text)
}
