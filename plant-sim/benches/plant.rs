//! Plant benchmarks: one RK4 step, and the 100 s deployment in-process (without and with the
//! trace written to memory, and with the trace and the MCAP log, `run.mcap`, written to
//! memory), side by side in one run.
use std::hint::black_box;

use controller::Controller;
use criterion::{criterion_group, criterion_main, Criterion};
use plant_sim::closed_loop::runlog::RunLog;
use plant_sim::closed_loop::runner::{run_in_process, Recorder};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::plant::dynamics::Input;
use plant_sim::plant::integrate::rk4_step;
use plant_sim::plant::lanes::Lanes;
use plant_sim::plant::simulation::Simulation;

fn benches(c: &mut Criterion) {
    let s = Scenario::default();
    let plant = s.plant();
    let input = Input {
        nu: [5.5, 5.4, 5.6],
        u: [0.1, -0.1, 0.05, 0.0, -0.02, 0.03],
    };
    let mut y = s.initial;
    y[0] += 0.01; // slightly taut
    c.bench_function("rk4_step", |b| {
        b.iter(|| rk4_step(&plant, black_box(1.23), 0.01, 1, black_box(&y), &input))
    });
    // Eight plants one period on: eight scalar steps against one step of eight lanes (two
    // AVX2 chunks of four), from the same states, side by side.
    let mut g = c.benchmark_group("eight_plants");
    let sims: Vec<Simulation> = (0..8).map(|_| s.simulation()).collect();
    let command = msgs::Command {
        nu: input.nu,
        u: input.u,
        ..msgs::Command::ZERO
    };
    g.bench_function("scalar", |b| {
        let mut sims = sims.clone();
        b.iter(|| {
            for sim in sims.iter_mut() {
                sim.restart_at(123, y);
                sim.advance(black_box(&command));
            }
            black_box(sims[7].y()[0])
        })
    });
    g.bench_function("lanes", |b| {
        let mut lanes = Lanes::new(sims.clone());
        let commands = vec![command; 8];
        let live = vec![true; 8];
        b.iter(|| {
            for l in 0..8 {
                lanes.restart_at(l, 123, y);
            }
            lanes.advance(black_box(&commands), &live);
            black_box(lanes.lane(7).y()[0])
        })
    });
    g.finish();
    let mut g = c.benchmark_group("deployment_100s");
    g.sample_size(20);
    g.bench_function("no_trace", |b| {
        b.iter(|| {
            let mut ctl = Controller::new(s.controller_config());
            let mut rec = Recorder::<std::io::Sink>::new(&s, None, 1).unwrap();
            run_in_process(&s, &mut ctl, &mut rec).unwrap();
            black_box(rec.finish().unwrap().0.isv)
        })
    });
    g.bench_function("trace_every_step", |b| {
        b.iter(|| {
            let mut ctl = Controller::new(s.controller_config());
            let mut rec = Recorder::new(&s, Some(Vec::with_capacity(8 << 20)), 1).unwrap();
            run_in_process(&s, &mut ctl, &mut rec).unwrap();
            black_box(rec.finish().unwrap().1.unwrap().len())
        })
    });
    g.bench_function("trace_and_mcap_every_step", |b| {
        b.iter(|| {
            let mut ctl = Controller::new(s.controller_config());
            let mcap = std::io::Cursor::new(Vec::with_capacity(16 << 20));
            let log = RunLog::new(&s, false).with_mcap(Box::new(mcap)).unwrap();
            let mut rec = Recorder::new(&s, Some(Vec::with_capacity(8 << 20)), 1)
                .unwrap()
                .with_log(log);
            run_in_process(&s, &mut ctl, &mut rec).unwrap();
            black_box(rec.finish().unwrap().1.unwrap().len())
        })
    });
    g.finish();
}

criterion_group!(plant, benches);
criterion_main!(plant);
