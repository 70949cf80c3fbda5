//! Policy benchmarks, in one run:
//! - `control_step/pd_only` and `control_step/pd_tether_satellite`: the full control step
//!   (reference, PD, both observations, both 256x256 policies, monitor, composition);
//! - `control_step/*_filter` and `*_filter_start_up`: the same with the navigation filter on,
//!   in its constant-gain steady state and during its start-up (time-varying gain), on a
//!   stream of consecutive states (a filter takes each step once);
//! - `forward_36_256_256_6/ours` vs `/candle`, and `forward_18_256_256_3/ours` vs `/candle`:
//!   the same weights through our fixed-array forward and candle's (CPU) forward. Before timing,
//!   the two outputs are checked to agree within 1e-5 (the bench panics otherwise).
use std::hint::black_box;

use candle_core::{Device, Tensor};
use controller::core::estimator::EstimatorConfig;
use controller::core::policy::{
    canned_observation, canned_observation_of, SatelliteMlp, TetherMlp,
};
use controller::core::AnyPolicy;
use controller::policy_cli::{init_policy, InitOptions};
use controller::{Controller, ControllerConfig, Gains, Mode, Reference, ReferenceParams};
use criterion::{criterion_group, criterion_main, Criterion};
use msgs::estimator::EstimatorSettings;
use msgs::policy::{decode, Role};
use msgs::{Command, State};

/// The same network as candle tensors: per layer W [out, in] and b [1, out].
struct CandleMlp {
    layers: Vec<(Tensor, Tensor)>,
}

impl CandleMlp {
    fn from_file(bytes: &[u8]) -> CandleMlp {
        let v = decode(bytes).unwrap();
        let params: Vec<f32> = v.params().collect();
        let mut off = 0;
        let mut layers = Vec::new();
        for (i, o, _) in v.layers() {
            let w = Tensor::from_slice(&params[off..off + i * o], (o, i), &Device::Cpu).unwrap();
            let b = Tensor::from_slice(
                &params[off + i * o..off + (i + 1) * o],
                (1, o),
                &Device::Cpu,
            )
            .unwrap();
            // Transposed once here, as candle_nn::Linear does per call; contiguous for matmul.
            layers.push((w.t().unwrap().contiguous().unwrap(), b));
            off += (i + 1) * o;
        }
        CandleMlp { layers }
    }

    /// ReLU hidden layers, tanh output, (y + 1) / 2.
    fn forward(&self, x: &[f32]) -> Vec<f32> {
        let mut h = Tensor::from_slice(x, (1, x.len()), &Device::Cpu).unwrap();
        let n = self.layers.len();
        for (k, (wt, b)) in self.layers.iter().enumerate() {
            h = h.matmul(wt).unwrap().broadcast_add(b).unwrap();
            h = if k + 1 < n {
                h.relu().unwrap()
            } else {
                h.tanh().unwrap()
            };
        }
        let y = ((h + 1.0).unwrap() * 0.5).unwrap();
        y.flatten_all().unwrap().to_vec1::<f32>().unwrap()
    }
}

fn check_agree(ours: &[f32], theirs: &[f32], what: &str) {
    for (k, (a, b)) in ours.iter().zip(theirs).enumerate() {
        assert!(
            (a - b).abs() <= 1e-5,
            "{what}: output {k}: ours {a}, candle {b}"
        );
    }
}

fn benches(c: &mut Criterion) {
    let tfile = init_policy(&InitOptions::new(Role::Tether, 11)).unwrap();
    let sfile = init_policy(&InitOptions::new(Role::Satellite, 12)).unwrap();
    let mut t = TetherMlp::boxed();
    t.load_bytes(&tfile).unwrap();
    let mut s = SatelliteMlp::boxed();
    s.load_bytes(&sfile).unwrap();
    let ct = CandleMlp::from_file(&tfile);
    let cs = CandleMlp::from_file(&sfile);
    for case in 0..5 {
        // The standard observation's 36 values at the front of the network's 42.
        let x: [f32; 42] = canned_observation_of(case, 36);
        check_agree(&s.forward(&x), &cs.forward(&x[..36]), "satellite");
        let x: [f32; 18] = canned_observation(case);
        check_agree(&t.forward(&x), &ct.forward(&x), "tether");
    }

    let xs: [f32; 42] = canned_observation_of(4, 36);
    let mut g = c.benchmark_group("forward_36_256_256_6");
    g.bench_function("ours", |b| b.iter(|| s.forward(black_box(&xs))));
    g.bench_function("candle", |b| b.iter(|| cs.forward(black_box(&xs[..36]))));
    g.finish();
    let xt: [f32; 18] = canned_observation(4);
    let mut g = c.benchmark_group("forward_18_256_256_3");
    g.bench_function("ours", |b| b.iter(|| t.forward(black_box(&xt))));
    g.bench_function("candle", |b| b.iter(|| ct.forward(black_box(&xt))));
    g.finish();

    let p = ReferenceParams::default();
    let config = ControllerConfig {
        mode: Mode::Pd,
        gains: Gains::default(),
        reference: p,
        estimator: None,
    };
    let mut y = Reference::at(37.0, &p).as_state();
    y[0] += 0.05;
    y[13] -= 0.3;
    y[16] += 0.05;
    let state = State::new(3700, 37.0, y);
    let mut out = Command::ZERO;
    let mut g = c.benchmark_group("control_step");
    let mut pd = Controller::new(config);
    g.bench_function("pd_only", |b| {
        b.iter(|| pd.step(black_box(&state), &mut out).unwrap())
    });
    let mut full = Controller::new(config);
    full.activate(AnyPolicy::Tether(t));
    full.activate(AnyPolicy::Satellite(s));
    full.step(&state, &mut out).unwrap();
    flies_both_policies(out.flags, "pd_tether_satellite");
    g.bench_function("pd_tether_satellite", |b| {
        b.iter(|| full.step(black_box(&state), &mut out).unwrap())
    });
    // With the filter: consecutive steps of the same state, so each step predicts and
    // corrects (a repeated step index would reuse the estimate). Past its start-up, or held
    // inside it by starting again every 1000 steps (its start-up lasts longer). A state that
    // stays put is one the filter can believe only on a reference that stays put (the
    // deployment's, frozen at 37 s: no reeling, no spin); the step computes the same either way.
    let filter = nominal_filter();
    let still = ReferenceParams {
        l0: Reference::at(37.0, &p).as_state()[12],
        a: 0.0,
        omega0: 0.0,
    };
    let mut y = Reference::at(37.0, &still).as_state();
    y[0] += 0.05;
    y[13] -= 0.3;
    let mut pd_f = Controller::new(ControllerConfig {
        reference: still,
        estimator: Some(filter),
        ..config
    });
    let mut full_f = Controller::new(ControllerConfig {
        reference: still,
        estimator: Some(filter),
        ..config
    });
    let mut t2 = TetherMlp::boxed();
    t2.load_bytes(&tfile).unwrap();
    let mut s2 = SatelliteMlp::boxed();
    s2.load_bytes(&sfile).unwrap();
    full_f.activate(AnyPolicy::Tether(t2));
    full_f.activate(AnyPolicy::Satellite(s2));
    let start = filter
        .satellite()
        .start_steps
        .max(filter.tether().start_steps) as u64;
    let mut k = 0u64;
    // The start-up ends on the step after its last time-varying gain.
    for c in [&mut pd_f, &mut full_f] {
        for j in 0..=start + 1 {
            let s = State::new(j, 37.0, y);
            c.step(&s, &mut out).unwrap();
        }
        assert!(!c.estimator().unwrap().starting_up());
    }
    flies_both_policies(out.flags, "pd_tether_satellite_filter");
    k += start + 1;
    let next = |k: &mut u64| {
        *k += 1;
        State::new(*k, 37.0, y)
    };
    g.bench_function("pd_only_filter", |b| {
        b.iter(|| pd_f.step(black_box(&next(&mut k)), &mut out).unwrap())
    });
    g.bench_function("pd_tether_satellite_filter", |b| {
        b.iter(|| full_f.step(black_box(&next(&mut k)), &mut out).unwrap())
    });
    flies_both_policies(out.flags, "pd_tether_satellite_filter, after the bench");
    let mut j = 0u64;
    let restarting = |j: &mut u64| {
        *j = (*j + 1) % 1000;
        State::new(*j, 37.0, y)
    };
    g.bench_function("pd_only_filter_start_up", |b| {
        b.iter(|| pd_f.step(black_box(&restarting(&mut j)), &mut out).unwrap())
    });
    g.finish();
}

/// Panics unless the command came from PD and both policies (no monitor trip, no envelope
/// exit), so that a bench of the full step times the full step.
fn flies_both_policies(flags: u32, bench: &str) {
    use msgs::command_flags::{
        MONITOR_TRIPPED, POLICY_ACTIVE, SATELLITE_OUTSIDE_ENVELOPE, TETHER_OUTSIDE_ENVELOPE,
    };
    let off = MONITOR_TRIPPED | TETHER_OUTSIDE_ENVELOPE | SATELLITE_OUTSIDE_ENVELOPE;
    assert!(
        flags & POLICY_ACTIVE != 0 && flags & off == 0,
        "{bench}: the step did not fly both policies (flags {flags:#x})"
    );
}

/// The deployment's nominal filter with 1 cm / 1 mm/s measurement noise.
fn nominal_filter() -> EstimatorConfig {
    let tm = 0.062 * 0.1 / (0.275 * 0.275);
    EstimatorConfig::new(EstimatorSettings {
        dt: 0.01,
        mass: 50.0,
        ea: 1.528e9 * 1.963e-7,
        orbital_rate: 9.9623616932e-4,
        motor_time_constant: tm,
        voltage_gain: 0.05 / (tm * 0.275),
        max_thrust: f64::INFINITY,
        max_voltage: f64::INFINITY,
        position_noise: 0.01,
        velocity_noise: 0.001,
        length_noise: 0.005,
        length_rate_noise: 0.001,
        satellite_accel_noise: 0.001,
        satellite_disturbance_walk: 0.03,
        tether_accel_noise: 0.001,
        tether_disturbance_walk: 0.3,
    })
    .unwrap()
}

criterion_group!(policy, benches);
criterion_main!(policy);
