//! What the campaign's charts name on their axes (`report.md`'s PNGs and `campaign tune`'s
//! plot): the units of the figures and of the dispersed parameters. The `plots` crate draws
//! them.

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
