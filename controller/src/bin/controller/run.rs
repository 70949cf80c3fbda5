//! `controller run`: the control core serving one SIL run's plant.
use std::time::Duration;

use controller::shell::link;
use controller::shell::run::{run, NoSwap, Outcome, RunConfig, WaitMode};
use controller::{Controller, ControllerConfig, Gains, Mode, ReferenceParams};

#[derive(clap::Args)]
pub struct Args {
    /// The run's service prefix (`<prefix>/state`, `<prefix>/command`), as `sil` chose it.
    #[arg(long)]
    prefix: String,
    /// Control law: `pd` (PD baseline) or `none` (every command zero).
    #[arg(long, default_value = "pd", value_parser = ["pd", "none"])]
    mode: String,
    /// PD gains kp1,kd1,kp2,kd2 [V/m, V s/m, 1/s^2, 1/s].
    #[arg(long, value_name = "KP1,KD1,KP2,KD2", value_delimiter = ',')]
    gains: Option<Vec<f64>>,
    /// Reference parameters l0,a,omega0 [m, m/s, rad/s].
    #[arg(long, value_name = "L0,A,OMEGA0", value_delimiter = ',')]
    reference: Option<Vec<f64>>,
    /// Spin on the state subscriber instead of sleeping on the state event (give it a core).
    #[arg(long)]
    busy_poll: bool,
    /// Exit when the plant is alive but sends no state for this long [s].
    #[arg(long, default_value_t = 2.0, value_name = "SECONDS")]
    stale_after: f64,
    /// Lock memory (mlockall) before serving; a refusal is reported and the run goes on.
    #[arg(long)]
    rt: bool,
}

fn finite(name: &str, v: &[f64], n: usize) -> Result<(), String> {
    if v.len() != n {
        return Err(format!(
            "--{name} needs {n} comma-separated values, got {}",
            v.len()
        ));
    }
    match v.iter().position(|x| !x.is_finite()) {
        Some(i) => Err(format!(
            "--{name} value {} is {}: every value must be finite",
            i + 1,
            v[i]
        )),
        None => Ok(()),
    }
}

pub fn main(args: Args) -> Result<(), Box<dyn std::error::Error>> {
    link::quiet_logs();
    let gains = match &args.gains {
        Some(g) => {
            finite("gains", g, 4)?;
            Gains {
                kp1: g[0],
                kd1: g[1],
                kp2: g[2],
                kd2: g[3],
            }
        }
        None => Gains::default(),
    };
    let reference = match &args.reference {
        Some(r) => {
            finite("reference", r, 3)?;
            ReferenceParams {
                l0: r[0],
                a: r[1],
                omega0: r[2],
            }
        }
        None => ReferenceParams::default(),
    };
    if !(args.stale_after.is_finite() && args.stale_after > 0.0) {
        return Err(format!(
            "--stale-after {} is not allowed: it must be a positive number of seconds",
            args.stale_after
        )
        .into());
    }
    let mode = if args.mode == "none" {
        Mode::None
    } else {
        Mode::Pd
    };
    if args.rt {
        if let Err(e) = controller::shell::clock::lock_memory() {
            eprintln!("controller: mlockall refused ({e}); running without locked memory");
        }
    }
    let mut controller = Controller::new(ControllerConfig {
        mode,
        gains,
        reference,
    });
    let mut config = RunConfig::new(&args.prefix);
    config.stale_after = Duration::from_secs_f64(args.stale_after);
    if args.busy_poll {
        config.wait = WaitMode::BusyPoll;
    }
    let stats = run(&mut controller, &config, &mut NoSwap)?;
    let how = match stats.outcome {
        Outcome::Finished => "finished",
        Outcome::Stopped => "stopped by a signal",
    };
    eprintln!(
        "controller: {how}: {} commands, {} states overtaken, last step {}",
        stats.commands,
        stats.skipped_states,
        stats
            .last_step
            .map_or_else(|| "none".to_string(), |k| k.to_string())
    );
    Ok(())
}
