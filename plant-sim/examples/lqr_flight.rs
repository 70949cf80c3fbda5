//! Flies the LQR of `plant_sim::design::lqr` on the default deployment, beside PD, offline:
//! evidence for the design, not an arm of the campaign.
//!
//! `cargo run --release -p plant-sim --example lqr_flight [-- --position P --velocity V]`
//! (the Bryson values of the position and velocity deviation, [m] and [m/s]; the rest are
//! `Weights::LIMITS`). Prints the design per grid point, the table's interpolation error
//! between grid points, and the figures of each flight: PD alone; LQR thrusts with PD's reels;
//! the LQR on all nine inputs; and, with the shipped tether policy on the reels, PD's thrusts
//! against the LQR's.
use controller::core::lqr::{scheduling_length, LqrSchedule, DEPLOYMENT_TABLE_POINTS};
use controller::core::policy::TetherMlp;
use controller::core::reference::Deviation;
use controller::core::AnyPolicy;
use controller::{Controller, Gains, StepError};
use msgs::{Command, State};
use plant_sim::closed_loop::control::ControlStep;
use plant_sim::closed_loop::report::Report;
use plant_sim::closed_loop::runner::{run_in_process_observed, Recorder};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::design::lqr::{
    deployment_grid, design_at, flight_schedule, schedule, Design, Reels, TensionModel, Weights,
};

const N: usize = DEPLOYMENT_TABLE_POINTS;

/// The core (its reel law and policies) with the LQR's thrusts, or also its voltages, in
/// place of the core's.
struct WithLqr {
    core: Controller,
    table: LqrSchedule<N>,
    voltages: bool,
}

impl ControlStep for WithLqr {
    fn control(&mut self, seen: &State, out: &mut Command) -> Result<(), StepError> {
        self.core.step(seen, out)?;
        let flown = out
            .estimated()
            .map_or(*seen, |y| State::new(seen.step, seen.t, *y));
        let reference = *self.core.last_reference();
        let d = Deviation::of(&flown, &reference);
        let cmd = self
            .table
            .command(&d, &reference, scheduling_length(&flown));
        out.u = cmd.u;
        if self.voltages {
            out.nu = cmd.nu;
        }
        self.core.command_sent(out);
        Ok(())
    }
}

struct Flown {
    report: Report,
    slack_steps: u64,
    any_slack_steps: u64,
    steps: u64,
}

fn fly(scenario: &Scenario, c: &mut dyn ControlStep) -> Flown {
    let mut rec = Recorder::<std::io::Sink>::new(scenario, None, 1).unwrap();
    let plant = *scenario.simulation().plant();
    let (mut slack, mut any, mut steps) = (0u64, 0u64, 0u64);
    run_in_process_observed(scenario, c, &mut rec, |v| {
        let t = plant.tensions(&v.truth.y);
        let n = t.iter().filter(|&&x| x == 0.0).count() as u64;
        slack += n;
        any += u64::from(n > 0);
        steps += 1;
    })
    .unwrap();
    Flown {
        report: rec.finish().unwrap().0,
        slack_steps: slack,
        any_slack_steps: any,
        steps,
    }
}

fn line(name: &str, f: &Flown, pd: Option<&Report>) {
    let r = &f.report;
    let pos = r.position_error.ss_max_abs;
    let rel = pd.map_or(String::new(), |p| {
        format!(
            "  ({:.1} % of PD's position error, ISV {:.3} x PD's)",
            100.0 * pos / p.position_error.ss_max_abs,
            r.isv / p.isv
        )
    });
    println!(
        "{name:44} pos err ss max {pos:.4} m, tether err ss max {:.4} m, ISV {:.3}, peak thrust {:.3}, peak V {:.2}, slack {:.1} % of tether-steps ({:.1} % of steps with one slack){rel}",
        r.tether_length_error.ss_max_abs,
        r.isv,
        r.peak_thrust,
        r.peak_voltage,
        100.0 * f.slack_steps as f64 / (3 * f.steps) as f64,
        100.0 * f.any_slack_steps as f64 / f.steps as f64,
    );
}

fn arg(args: &[String], name: &str, default: f64) -> f64 {
    args.iter()
        .position(|a| a == name)
        .map_or(default, |i| args[i + 1].parse().expect("a number"))
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let weights = Weights {
        position: arg(&args, "--position", Weights::LIMITS.position),
        velocity: arg(&args, "--velocity", Weights::LIMITS.velocity),
        ..Weights::LIMITS
    };
    let scenario = Scenario::default();
    let params = scenario.simulation().plant().params;
    let dt = scenario.dt;
    let grid = deployment_grid();
    let pd_gains = Gains::default();
    let designs = [
        ("LQR thrusts, PD reels", Reels::Pd(pd_gains)),
        ("LQR on all nine inputs", Reels::Lqr),
    ];
    println!("weights {weights:?}");
    let mut tables = Vec::new();
    for (name, reels) in designs {
        let design = Design {
            weights,
            tension: TensionModel::Taut,
            reels,
        };
        let points = schedule(&params, &design, &grid, dt).unwrap();
        println!("design: {name}");
        let mut worst_interp = 0.0f64;
        for (i, p) in points.iter().enumerate() {
            let k = &p.gains;
            println!(
                "  l {:7.3} m: doubling {:2}, residual {:.1e}, closed-loop radius {:.6}, |K| {:.3}, K(x1<-x1) {:.3}, K(x1<-vx1) {:.3}",
                p.length,
                p.riccati.iterations,
                p.riccati.residual,
                p.closed_loop_radius,
                k.norm(),
                k[(0, 0)],
                k[(0, 6)]
            );
            if i + 1 < points.len() {
                let mid = (p.length * points[i + 1].length).sqrt();
                let exact = design_at(&params, &design, mid, dt).unwrap().gains;
                let w = (mid - p.length) / (points[i + 1].length - p.length);
                let interp = &p.gains + (&points[i + 1].gains - &p.gains) * w;
                worst_interp = worst_interp.max((interp - &exact).norm() / exact.norm());
            }
        }
        println!(
            "  worst interpolation error at the geometric midpoints: {worst_interp:.2e} of |K|"
        );
        tables.push(flight_schedule::<N>(&points).unwrap());
    }
    let pd_only = {
        let mut c = scenario.controller();
        fly(&scenario, &mut c)
    };
    line("PD alone", &pd_only, None);
    let pd = pd_only.report.clone();
    let mut c = WithLqr {
        core: scenario.controller(),
        table: tables[0].clone(),
        voltages: false,
    };
    line("LQR thrusts, PD reels", &fly(&scenario, &mut c), Some(&pd));
    let mut c = WithLqr {
        core: scenario.controller(),
        table: tables[1].clone(),
        voltages: true,
    };
    line("LQR on all nine inputs", &fly(&scenario, &mut c), Some(&pd));
    // The shipped tether policy on the reels.
    let bytes =
        controller::policy_cli::read_policy_file(std::path::Path::new("policies/tether.policy"))
            .expect("run from the checkout's root: policies/tether.policy");
    let with_tether = |c: &mut Controller| {
        let mut m = TetherMlp::boxed();
        m.load_bytes(&bytes).unwrap();
        c.activate(AnyPolicy::Tether(m));
    };
    let mut c = scenario.controller();
    with_tether(&mut c);
    line(
        "PD + tether policy, PD thrusts",
        &fly(&scenario, &mut c),
        Some(&pd),
    );
    let mut core = scenario.controller();
    with_tether(&mut core);
    let mut c = WithLqr {
        core,
        table: tables[0].clone(),
        voltages: false,
    };
    line(
        "PD + tether policy, LQR thrusts",
        &fly(&scenario, &mut c),
        Some(&pd),
    );
}
