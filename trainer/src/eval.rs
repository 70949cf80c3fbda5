//! PD alone against PD + SAC on one scenario, in-process, with the report of `plant_sim`.
use std::path::Path;

use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::{Controller, Reference};
use msgs::Command;
use plant_sim::{Recorder, Report, Scenario, Simulation};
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

/// Runs `scenario` with `controller::Controller`: PD alone, or PD + both policies (Eq. 12),
/// recording the report and the series.
pub fn run(scenario: &Scenario, policies: Option<&Policies>) -> Result<(Report, Series), String> {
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

fn reduction(pd: f64, sac: f64) -> String {
    if pd.abs() < 1e-300 {
        return "n/a".into();
    }
    format!("{:+.1}%", 100.0 * (sac - pd) / pd.abs())
}

/// The paper's comparison table: each figure for PD and PD + SAC and the change.
pub fn table(pd: &Report, sac: &Report) -> String {
    let rows: [(&str, &str, f64, f64); 10] = [
        (
            "tether length error max|.|",
            "m",
            pd.tether_length_error.max_abs,
            sac.tether_length_error.max_abs,
        ),
        (
            "  t >= settle",
            "m",
            pd.tether_length_error.ss_max_abs,
            sac.tether_length_error.ss_max_abs,
        ),
        (
            "reel speed error max|.|",
            "m/s",
            pd.reel_speed_error.max_abs,
            sac.reel_speed_error.max_abs,
        ),
        (
            "  t >= settle",
            "m/s",
            pd.reel_speed_error.ss_max_abs,
            sac.reel_speed_error.ss_max_abs,
        ),
        (
            "position error max|.|",
            "m",
            pd.position_error.max_abs,
            sac.position_error.max_abs,
        ),
        (
            "  t >= settle",
            "m",
            pd.position_error.ss_max_abs,
            sac.position_error.ss_max_abs,
        ),
        (
            "velocity error max|.|",
            "m/s",
            pd.velocity_error.max_abs,
            sac.velocity_error.max_abs,
        ),
        (
            "  t >= settle",
            "m/s",
            pd.velocity_error.ss_max_abs,
            sac.velocity_error.ss_max_abs,
        ),
        (
            "peak thrust (component)",
            "m/s^2",
            pd.peak_thrust,
            sac.peak_thrust,
        ),
        ("ISV (Eq. 63)", "m^2/s^3", pd.isv, sac.isv),
    ];
    let mut s = format!(
        "{:<28} {:>8} {:>12} {:>12} {:>9}\n",
        "figure", "unit", "PD", "PD+SAC", "change"
    );
    for (name, unit, a, b) in rows {
        s.push_str(&format!(
            "{name:<28} {unit:>8} {a:>12.5} {b:>12.5} {:>9}\n",
            reduction(a, b)
        ));
    }
    s.push_str(&format!(
        "{:<28} {:>8} {:>12} {:>12}\n",
        "elongation dist/l-1 range",
        "",
        format!("{:+.1e}..{:+.1e}", pd.elongation.min, pd.elongation.max),
        format!("{:+.1e}..{:+.1e}", sac.elongation.min, sac.elongation.max)
    ));
    s.push_str(&format!(
        "{:<28} {:>8} {:>12.4} {:>12.4}\n",
        "peak tension", "N", pd.peak_tension, sac.peak_tension
    ));
    s
}

fn pts(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y.iter().copied()).collect()
}

/// The paper's Figs. 4-8 for both runs on shared axes, as PNGs in `dir`.
pub fn plots(dir: &Path, pd: &Series, sac: &Series) -> Result<(), Box<dyn std::error::Error>> {
    let dark_red = RGBColor(150, 0, 0);
    let dark_blue = RGBColor(0, 0, 150);
    let light = [RGBColor(255, 140, 0), RGBColor(0, 160, 0)];
    let mut s = vec![];
    for j in 0..3 {
        let name = ["l12", "l23", "l13"][j];
        s.push((
            format!("PD {name}"),
            pts(&pd.t, &pd.length_error[j]),
            if j == 0 { RED } else { light[j - 1] },
        ));
    }
    for j in 0..3 {
        let name = ["l12", "l23", "l13"][j];
        s.push((
            format!("PD+SAC {name}"),
            pts(&sac.t, &sac.length_error[j]),
            if j == 0 {
                BLUE
            } else {
                [dark_blue, dark_red][j - 1]
            },
        ));
    }
    crate::plot::lines(
        &dir.join("fig4_tether_length_error.png"),
        "Tether length error l - l_d (Fig. 4)",
        "t [s]",
        "m",
        &s,
    )?;
    let pair = |a: &[f64], b: &[f64]| {
        vec![
            ("PD".to_string(), pts(&pd.t, a), RED),
            ("PD+SAC".to_string(), pts(&sac.t, b), BLUE),
        ]
    };
    crate::plot::lines(
        &dir.join("fig5_position_error.png"),
        "Largest satellite position error |r - r^d| (Fig. 5)",
        "t [s]",
        "m",
        &pair(&pd.position_error, &sac.position_error),
    )?;
    crate::plot::lines(
        &dir.join("fig6_velocity_error.png"),
        "Largest satellite velocity error |v - v^d| (Fig. 6)",
        "t [s]",
        "m/s",
        &pair(&pd.velocity_error, &sac.velocity_error),
    )?;
    let el = vec![
        ("PD max".to_string(), pts(&pd.t, &pd.elongation[0]), RED),
        (
            "PD min".to_string(),
            pts(&pd.t, &pd.elongation[1]),
            light[0],
        ),
        (
            "PD+SAC max".to_string(),
            pts(&sac.t, &sac.elongation[0]),
            BLUE,
        ),
        (
            "PD+SAC min".to_string(),
            pts(&sac.t, &sac.elongation[1]),
            dark_blue,
        ),
    ];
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
        &pair(&pd.thrust, &sac.thrust),
    )?;
    Ok(())
}

/// `trainer eval`: both runs, `dir/eval.json`, the table (returned) and the figures.
pub fn eval(scenario: &Scenario, policies: &Policies, dir: &Path) -> Result<String, String> {
    std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let (pd, pd_series) = run(scenario, None)?;
    let (sac, sac_series) = run(scenario, Some(policies))?;
    let json = serde_json::json!({ "pd": pd, "pd_sac": sac });
    let p = dir.join("eval.json");
    std::fs::write(&p, serde_json::to_string_pretty(&json).expect("json"))
        .map_err(|e| format!("{}: {e}", p.display()))?;
    if let Err(e) = plots(dir, &pd_series, &sac_series) {
        eprintln!("warning: eval plots not drawn: {e}");
    }
    Ok(table(&pd, &sac))
}
