//! What the campaign's charts share (`report.md`'s PNGs and `campaign tune`'s plot): the
//! error they return, one colour per arm, the units of the figures and of the dispersed
//! parameters on their axes, a log axis's ticks and range.
use plotters::prelude::RGBColor;

pub(super) type DynErr = Box<dyn std::error::Error>;

/// One colour per arm up to twelve (the Pareto plots also vary the marker by index mod 4, so a
/// colour and a marker together stay distinct for twelve arms).
pub(super) const COLORS: [RGBColor; 12] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
    RGBColor(0, 0, 0),
    RGBColor(174, 99, 0),
];

pub(super) fn unit_of(figure: &str) -> &'static str {
    match figure {
        f if f.starts_with("position_error") || f.starts_with("tether_length") => "m",
        f if f.starts_with("velocity_error") || f.starts_with("reel_speed") => "m/s",
        "isv" => "m^2/s^3",
        "peak_thrust" | "peak_thrust_norm" => "m/s^2",
        "peak_tension" => "N",
        "peak_voltage" => "V",
        _ => "",
    }
}

/// A log axis's tick: plain digits from 0.001 to 10 000 ("0.1", "1", "250"), else
/// scientific ("2e-5").
pub(super) fn log_tick(v: f64) -> String {
    if v != 0.0 && !(1e-3..1e4).contains(&v.abs()) {
        return format!("{v:.0e}");
    }
    let s = format!("{v:.3}");
    let s = s.trim_end_matches('0').trim_end_matches('.');
    if s.is_empty() || s == "-" {
        "0".into()
    } else {
        s.into()
    }
}

/// The unit of a dispersed scenario key (an array element `key[k]` has its key's), as
/// scenarios/deployment.toml documents it; "-" for a dimensionless one.
pub(super) fn param_unit(param: &str) -> &'static str {
    let key = param.split('[').next().unwrap_or(param);
    match key {
        "plant.m" => "kg",
        "plant.R" | "plant.Dr" | "plant.l0" => "m",
        "plant.mu" => "m^3/s^2",
        "plant.omega0" => "rad/s",
        "plant.E" => "Pa",
        "plant.A" => "m^2",
        "plant.Ra" => "Ohm",
        "plant.ke" => "V s/rad",
        "plant.km" => "N m/A",
        "plant.J" => "kg m^2",
        "plant.a" => "m/s",
        "actuators.max_thrust" => "m/s^2",
        "actuators.max_voltage" => "V",
        "initial.position_offset" | "initial.position" | "initial.tether_length" => "m",
        "initial.velocity_offset" | "initial.velocity" | "initial.reel_speed" => "m/s",
        "sensors.position_noise" | "sensors.length_noise" => "m",
        "sensors.velocity_noise" | "sensors.length_rate_noise" => "m/s",
        _ => "-",
    }
}

/// The range of positive finite values, for a log axis; None when there are none.
pub(super) fn positive_range(cols: &[Vec<f64>]) -> Option<(f64, f64)> {
    let mut lo = f64::INFINITY;
    let mut hi = f64::NEG_INFINITY;
    for v in cols.iter().flatten().filter(|v| v.is_finite() && **v > 0.0) {
        lo = lo.min(*v);
        hi = hi.max(*v);
    }
    (lo <= hi).then(|| {
        if lo == hi {
            (lo * 0.5, hi * 2.0)
        } else {
            (lo / 1.2, hi * 1.2)
        }
    })
}
