//! `plant-sim`: the ttfs plant as a process.
use std::fs::File;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Parser, Subcommand};
use controller::Controller;
use plant_sim::{run_in_process, Recorder, Scenario};

#[derive(Parser)]
#[command(
    name = "plant-sim",
    version,
    about = "The ttfs plant: simulate a scenario in-process"
)]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Runs plant + control core in one process, step by step, and writes the trace and report.
    Simulate {
        /// Scenario file (TOML); the built-in 100 s deployment when omitted.
        #[arg(long)]
        scenario: Option<PathBuf>,
        /// Trace CSV to write; report.json goes beside it.
        #[arg(long, default_value = "out/trace.csv")]
        out: PathBuf,
        /// Write a trace row every SECONDS (a whole number of control periods); default every step.
        #[arg(long, value_name = "SECONDS")]
        every: Option<f64>,
    },
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match cli.command {
        Cmd::Simulate {
            scenario,
            out,
            every,
        } => match simulate(scenario.as_deref(), &out, every) {
            Ok(()) => ExitCode::SUCCESS,
            Err(e) => {
                eprintln!("plant-sim: {e}");
                ExitCode::FAILURE
            }
        },
    }
}

fn simulate(
    scenario: Option<&Path>,
    out: &Path,
    every: Option<f64>,
) -> Result<(), Box<dyn std::error::Error>> {
    let scenario = match scenario {
        Some(p) => Scenario::load(p)?,
        None => Scenario {
            name: "deployment (built-in)".into(),
            ..Scenario::default()
        },
    };
    let every_steps = match every {
        None => 1,
        Some(e) => {
            let n = (e / scenario.dt).round();
            if !(e.is_finite() && n >= 1.0 && (n * scenario.dt - e).abs() <= 1e-9 * e.max(1.0)) {
                return Err(format!(
                    "--every {e} is not allowed: it must be a positive whole number of control \
                     periods (dt = {} s)",
                    scenario.dt
                )
                .into());
            }
            n as u64
        }
    };
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir)
            .map_err(|e| format!("cannot create the folder {}: {e}", dir.display()))?;
    }
    let file = File::create(out).map_err(|e| format!("cannot create {}: {e}", out.display()))?;
    let mut controller = Controller::new(scenario.controller_config());
    let mut recorder = Recorder::new(&scenario, Some(file), every_steps)?;
    let started = std::time::Instant::now();
    run_in_process(&scenario, &mut controller, &mut recorder)?;
    let (report, _) = recorder.finish()?;
    let elapsed = started.elapsed();
    let report_path = out.with_file_name("report.json");
    std::fs::write(&report_path, serde_json::to_string_pretty(&report)? + "\n")
        .map_err(|e| format!("cannot write {}: {e}", report_path.display()))?;
    println!(
        "scenario {}: {} steps of {} s ({} s), controller {:?}",
        scenario.name, scenario.steps, scenario.dt, scenario.duration, scenario.controller
    );
    print!("{}", report.table());
    println!(
        "wrote {} and {} in {:.1} ms",
        out.display(),
        report_path.display(),
        elapsed.as_secs_f64() * 1e3
    );
    Ok(())
}
