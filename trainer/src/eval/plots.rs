//! The paper's Figs. 4-8 of a `trainer eval` comparison, one line per arm.
use std::path::Path;

use ::plots::lines::{lines, lines_log};
use ::plots::RGBColor;
use msgs::folder::train as files;

use super::Series;

fn pts(t: &[f64], y: &[f64]) -> Vec<(f64, f64)> {
    t.iter().copied().zip(y.iter().copied()).collect()
}

/// One arm of the comparison: its name, its series and its colour in the figures.
pub type Arm<'a> = (&'a str, &'a Series, RGBColor);

/// The paper's Figs. 4-8 for every arm on shared axes, as PNGs in `dir`. Fig. 4 shows each
/// arm's largest |l_j - l_d| over the three tethers, Fig. 7 each arm's largest and smallest
/// elongation; Figs. 4-6 have a logarithmic error axis (PD's metres beside millimetres).
pub fn plots(dir: &Path, arms: &[Arm<'_>]) -> Result<(), Box<dyn std::error::Error>> {
    let each = |f: &dyn Fn(&Series) -> Vec<f64>| -> Vec<::plots::lines::Series> {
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
    lines_log(
        &dir.join(files::FIG4_PLOT),
        "Largest tether length error |l - l_d| (Fig. 4)",
        "t [s]",
        "m",
        &each(&worst_length),
        1e-5,
    )?;
    lines_log(
        &dir.join(files::FIG5_PLOT),
        "Largest satellite position error |r - r^d| (Fig. 5)",
        "t [s]",
        "m",
        &each(&|s| s.position_error.clone()),
        1e-5,
    )?;
    lines_log(
        &dir.join(files::FIG6_PLOT),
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
    lines(
        &dir.join(files::FIG7_PLOT),
        "Tether elongation dist/l - 1 (Fig. 7)",
        "t [s]",
        "-",
        &el,
    )?;
    lines(
        &dir.join(files::FIG8_PLOT),
        "Largest thrust component |u| (Fig. 8)",
        "t [s]",
        "m/s^2",
        &each(&|s| s.thrust.clone()),
    )?;
    Ok(())
}
