//! The control step allocates nothing: 100 000 steps (release; 5 000 in debug builds) with both
//! full-size policies active and a swap of both in the middle, and 100 000 with the navigation
//! filter on as well (start-ups included), under a counting global allocator.
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;

use controller::core::estimator::EstimatorConfig;
use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::policy_cli::{init_policy, InitOptions};
use controller::{Controller, ControllerConfig, Gains, Mode, Reference, ReferenceParams};
use msgs::estimator::EstimatorSettings;
use msgs::policy::Role;
use msgs::{command_flags, Command, State};

struct Counting;

thread_local! {
    static ARMED: Cell<bool> = const { Cell::new(false) };
    /// Allocations of this thread while armed (each test counts its own thread's).
    static ALLOCATIONS: Cell<usize> = const { Cell::new(0) };
}

fn note() {
    if ARMED.with(Cell::get) {
        ALLOCATIONS.with(|n| n.set(n.get() + 1));
    }
}

fn allocations() -> usize {
    ALLOCATIONS.with(Cell::get)
}

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: forwarded unchanged to the system allocator, whose contract the caller meets.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note();
        // SAFETY: as above.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note();
        // SAFETY: as above; `ptr` came from this allocator, i.e. from `System`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        note();
        // SAFETY: as above.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

const STEPS: u64 = if cfg!(debug_assertions) {
    5_000
} else {
    100_000
};

#[test]
fn a_hundred_thousand_steps_with_policies_and_a_swap_allocate_nothing() {
    let p = ReferenceParams::default();
    let mut c = Controller::new(ControllerConfig {
        mode: Mode::Pd,
        gains: Gains::default(),
        reference: p,
        estimator: None,
    });
    // Everything that may allocate happens before the count starts: the four buffers and the
    // file bytes.
    let files: Vec<Vec<u8>> = [
        (Role::Tether, 1),
        (Role::Satellite, 2),
        (Role::Tether, 3),
        (Role::Satellite, 4),
    ]
    .iter()
    .map(|&(role, seed)| init_policy(&InitOptions::new(role, seed)).unwrap())
    .collect();
    let mut t = TetherMlp::boxed();
    let mut s = SatelliteMlp::boxed();
    t.load_bytes(&files[0]).unwrap();
    s.load_bytes(&files[1]).unwrap();
    assert!(c.activate(AnyPolicy::Tether(t)).is_none());
    assert!(c.activate(AnyPolicy::Satellite(s)).is_none());
    let mut spare_t = Some(TetherMlp::boxed());
    let mut spare_s = Some(SatelliteMlp::boxed());
    let first_hash = c.policy_hash();
    let mut out = Command::ZERO;
    let mut with_policy = 0u64;
    let mut hashes = [0u32; 2];

    ARMED.with(|a| a.set(true));
    for k in 0..STEPS {
        let t = k as f64 * 0.01;
        let mut y = Reference::at(t % 100.0, &p).as_state();
        // Off the reference a little, so the terms are not trivially zero.
        y[0] += 0.01 * ((k % 7) as f64 - 3.0);
        y[13] -= 0.02;
        let state = State::new(k, t % 100.0, y);
        c.step(&state, &mut out).unwrap();
        if out.flags & command_flags::POLICY_ACTIVE != 0 {
            with_policy += 1;
        }
        if k == STEPS / 2 {
            hashes[0] = out.policy_hash;
            // The swap, as the loader does it: decode + load into the inactive buffers (no
            // heap: the decoder borrows the bytes), then activate at this step boundary; the
            // displaced buffers become the next spares.
            let mut nt = spare_t.take().unwrap();
            nt.load_bytes(&files[2]).unwrap();
            let mut ns = spare_s.take().unwrap();
            ns.load_bytes(&files[3]).unwrap();
            match c.activate(AnyPolicy::Tether(nt)) {
                Some(AnyPolicy::Tether(old)) => spare_t = Some(old),
                other => panic!("expected the old tether policy back, got {other:?}"),
            }
            match c.activate(AnyPolicy::Satellite(ns)) {
                Some(AnyPolicy::Satellite(old)) => spare_s = Some(old),
                other => panic!("expected the old satellite policy back, got {other:?}"),
            }
        }
    }
    hashes[1] = out.policy_hash;
    ARMED.with(|a| a.set(false));

    assert_eq!(allocations(), 0, "the control path allocated");
    assert_eq!(with_policy, STEPS, "every step ran the policies");
    assert_eq!(hashes[0], first_hash);
    assert_ne!(hashes[1], first_hash, "the swap took effect");
    assert!(c.monitor().trip().is_none());
    // The counter does count: one allocation while armed is seen.
    ARMED.with(|a| a.set(true));
    let v = std::hint::black_box(vec![1u8; 10]);
    ARMED.with(|a| a.set(false));
    drop(v);
    assert!(allocations() >= 1);
}

/// The deployment's nominal filter settings with 1 cm / 1 mm/s measurement noise.
fn noisy_filter() -> EstimatorConfig {
    let tm = 0.062 * 0.1 / (0.275 * 0.275);
    EstimatorConfig::new(EstimatorSettings {
        dt: 0.01,
        mass: 50.0,
        ea: 1.528e9 * 1.963e-7,
        orbital_rate: 9.9623616932e-4,
        motor_time_constant: tm,
        voltage_gain: 0.05 / (tm * 0.275),
        max_thrust: 1.0,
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

#[test]
fn a_hundred_thousand_steps_with_the_navigation_filter_and_policies_allocate_nothing() {
    let p = ReferenceParams::default();
    let mut c = Controller::new(ControllerConfig {
        mode: Mode::Pd,
        gains: Gains::default(),
        reference: p,
        estimator: Some(noisy_filter()),
    });
    let files: Vec<Vec<u8>> = [(Role::Tether, 5), (Role::Satellite, 6)]
        .iter()
        .map(|&(role, seed)| init_policy(&InitOptions::new(role, seed)).unwrap())
        .collect();
    let mut t = TetherMlp::boxed();
    let mut s = SatelliteMlp::boxed();
    t.load_bytes(&files[0]).unwrap();
    s.load_bytes(&files[1]).unwrap();
    c.activate(AnyPolicy::Tether(t));
    c.activate(AnyPolicy::Satellite(s));
    let mut out = Command::ZERO;
    let mut estimated = 0u64;

    ARMED.with(|a| a.set(true));
    for k in 0..STEPS {
        // 100 s runs one after the other: each restart (a step back) starts the filter again,
        // start-up included.
        let t = (k % 10_000) as f64 * 0.01;
        let mut y = Reference::at(t, &p).as_state();
        // A deterministic stand-in for sensor noise.
        for (i, v) in y.iter_mut().enumerate() {
            *v += 0.003 * (((k * 31 + i as u64 * 17) % 13) as f64 - 6.0) / 6.0;
        }
        let state = State::new(k % 10_000, t, y);
        c.step(&state, &mut out).unwrap();
        if out.flags & command_flags::ESTIMATED != 0 {
            estimated += 1;
        }
    }
    ARMED.with(|a| a.set(false));

    assert_eq!(allocations(), 0, "the control path allocated");
    assert_eq!(estimated, STEPS, "every step flew the estimate");
    let f = c.estimator().unwrap();
    assert_eq!(f.starts(), STEPS.div_ceil(10_000));
}
