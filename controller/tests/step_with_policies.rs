//! Eq. (12) with policies: the command is PD plus the de-normalised mean actions; the safety
//! monitor drops a saturated policy to PD only and a new activation clears it.
#![allow(clippy::needless_range_loop)] // indices name reels and thrust axes

use controller::core::monitor::{MonitorConfig, TripReason};
use controller::core::policy::{SatelliteMlp, TetherMlp};
use controller::core::AnyPolicy;
use controller::{Controller, ControllerConfig, Gains, Mode, Reference, ReferenceParams};
use msgs::policy::{encode, pair_hash, Activation, PolicyHeader, Provenance, Role};
use msgs::{command_flags, Command, State};

/// A policy whose output is the constant tanh(bias) (all weights zero), with observation
/// bounds wide enough that the test states are inside its envelope.
fn constant_policy(role: Role, bias: &[f32]) -> Vec<u8> {
    constant_policy_within(role, bias, role.action_limit() / 2.0)
}

/// [`constant_policy`] with action bounds +-`half` (the learned term is tanh(bias) x `half`).
fn constant_policy_within(role: Role, bias: &[f32], half: f32) -> Vec<u8> {
    let (o, a) = (role.obs_dim(), role.act_dim());
    let lim = 2.0 * half;
    let h = PolicyHeader::mlp(
        role,
        &[4],
        Activation::Relu,
        (&vec![-200.0; o], &vec![200.0; o]),
        (&vec![-lim / 2.0; a], &vec![lim / 2.0; a]),
        Provenance::default(),
    )
    .unwrap();
    let mut w = vec![0.0f32; h.param_count()];
    let n = w.len();
    w[n - a..].copy_from_slice(bias);
    encode(&h, &w).unwrap()
}

fn controller() -> (Controller, State, Reference) {
    let p = ReferenceParams::default();
    let c = Controller::new(ControllerConfig {
        mode: Mode::Pd,
        gains: Gains::default(),
        reference: p,
        estimator: None,
    });
    let rf = Reference::at(12.0, &p);
    let mut y = rf.as_state();
    y[12] += 0.3;
    y[3] -= 0.2;
    (c, State::new(1200, 12.0, y), rf)
}

#[test]
fn the_command_is_pd_plus_the_denormalised_mean_actions() {
    let (mut c, s, _) = controller();
    let mut pd = Command::ZERO;
    c.step(&s, &mut pd).unwrap();
    assert_eq!(pd.flags, 0);
    assert_eq!(pd.policy_hash, 0);

    let bt = [0.5f32, -0.25, 0.0];
    let bs = [0.1f32, 0.2, -0.3, 0.0, 0.4, -0.5];
    let mut t = TetherMlp::boxed();
    let ht = t.load_bytes(&constant_policy(Role::Tether, &bt)).unwrap();
    let mut sat = SatelliteMlp::boxed();
    let hs = sat
        .load_bytes(&constant_policy(Role::Satellite, &bs))
        .unwrap();
    c.activate(AnyPolicy::Tether(t));
    c.activate(AnyPolicy::Satellite(sat));

    let mut out = Command::ZERO;
    c.step(&s, &mut out).unwrap();
    assert_eq!(out.flags, command_flags::POLICY_ACTIVE);
    assert_eq!(out.policy_hash, pair_hash(Some(ht), Some(hs)));
    assert_eq!(out.policy_hash, c.policy_hash());
    for j in 0..3 {
        // Range [-6, 6] V: -6 + (tanh b + 1) / 2 * 12 = 6 tanh b.
        let nu_l = 6.0 * (bt[j] as f64).tanh();
        assert!((out.nu[j] - (pd.nu[j] + nu_l)).abs() < 1e-5, "reel {j}");
    }
    for k in 0..6 {
        let u_l = 0.5 * (bs[k] as f64).tanh();
        assert!((out.u[k] - (pd.u[k] + u_l)).abs() < 1e-6, "thrust {k}");
    }
    // Deactivated: PD only again.
    c.deactivate();
    c.step(&s, &mut out).unwrap();
    assert_eq!(
        (out.nu, out.u, out.flags, out.policy_hash),
        (pd.nu, pd.u, 0, 0)
    );
}

#[test]
fn a_saturated_policy_trips_the_monitor_to_pd_only_until_a_new_policy_comes() {
    let (mut c, s, _) = controller();
    c.set_monitor(MonitorConfig {
        max_saturated_steps: 3,
        ..MonitorConfig::default()
    });
    let mut pd = Command::ZERO;
    c.step(&s, &mut pd).unwrap();
    let mut sat = SatelliteMlp::boxed();
    // tanh(4) = 0.9993: thrust at its bound.
    sat.load_bytes(&constant_policy(
        Role::Satellite,
        &[4.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    ))
    .unwrap();
    c.activate(AnyPolicy::Satellite(sat));
    let mut out = Command::ZERO;
    for k in 0..3 {
        let s = State {
            step: 2000 + k,
            ..s
        };
        c.step(&s, &mut out).unwrap();
        assert_eq!(out.flags, command_flags::POLICY_ACTIVE, "step {k}");
        assert!(out.u[0] > pd.u[0] + 0.49);
    }
    let s4 = State { step: 2003, ..s };
    c.step(&s4, &mut out).unwrap();
    assert_eq!(out.flags, command_flags::MONITOR_TRIPPED);
    assert_eq!((out.nu, out.u), (pd.nu, pd.u), "PD only once tripped");
    let trip = *c.monitor().trip().unwrap();
    assert_eq!(trip.step, 2003);
    assert_eq!(
        trip.reason,
        TripReason::Saturated {
            agent: Role::Satellite,
            output: 0,
            steps: 4
        }
    );
    assert_ne!(out.policy_hash, 0, "the hash still names the loaded policy");
    // A new, sane policy clears the trip.
    let mut sat = SatelliteMlp::boxed();
    sat.load_bytes(&constant_policy(Role::Satellite, &[0.1; 6]))
        .unwrap();
    let old = c.activate(AnyPolicy::Satellite(sat)).unwrap();
    assert_eq!(old.role(), Role::Satellite);
    c.step(&State { step: 2004, ..s }, &mut out).unwrap();
    assert_eq!(out.flags, command_flags::POLICY_ACTIVE);
    assert!(c.monitor().trip().is_none());
}

#[test]
fn an_empty_network_is_not_activated() {
    let (mut c, _, _) = controller();
    let back = c.activate(AnyPolicy::Tether(TetherMlp::boxed()));
    assert!(matches!(back, Some(AnyPolicy::Tether(_))));
    assert!(c.tether_policy().is_none());
    assert_eq!(c.policy_hash(), 0);
}

/// Outside its operating envelope (an observation beyond the trained bounds) a policy's term
/// disengages, the command is PD's exactly and says so, and the term is back at the next
/// step inside; the envelope keeps the record.
#[test]
fn outside_its_envelope_a_policy_disengages_and_comes_back() {
    let (mut c, s, _) = controller();
    let mut t = TetherMlp::boxed();
    t.load_bytes(&constant_policy(Role::Tether, &[0.5, 0.5, 0.5]))
        .unwrap();
    c.activate(AnyPolicy::Tether(t));
    let mut inside = Command::ZERO;
    c.step(&s, &mut inside).unwrap();
    assert_eq!(inside.flags, command_flags::POLICY_ACTIVE);

    // l12 at 300 m normalises to (300 + 200) / 400 = 1.25: beyond the 10 % margin.
    let mut far = s;
    far.step += 1;
    far.y[12] = 300.0;
    let mut out = Command::ZERO;
    c.step(&far, &mut out).unwrap();
    assert_eq!(out.flags, command_flags::TETHER_OUTSIDE_ENVELOPE);
    let mut pd_only = Controller::new(*c.config());
    let mut pd = Command::ZERO;
    pd_only.step(&far, &mut pd).unwrap();
    assert_eq!(out.nu, pd.nu);
    assert_eq!(out.u, pd.u);

    let mut back = s;
    back.step += 2;
    c.step(&back, &mut out).unwrap();
    assert_eq!(out.flags, command_flags::POLICY_ACTIVE);
    assert_eq!(out.nu, inside.nu);
    let e = c.envelope();
    assert_eq!(
        (e.exits(Role::Tether), e.steps_outside(Role::Tether)),
        (1, 1)
    );
    assert_eq!(e.first_exit().unwrap().step, 1201);
}

#[test]
fn a_tether_term_held_just_under_saturation_trips_the_monitor_on_its_effort() {
    let (mut c, s, _) = controller();
    let mut pd = Command::ZERO;
    c.step(&s, &mut pd).unwrap();
    // 0.985 of the +-8 V range on every reel (7.88 V, under the 0.99 saturation mark, never
    // flipping sign): 13.6 V RMS, past the default bound of 1.25 x PD's peak (12.24 V).
    let mut t = TetherMlp::boxed();
    t.load_bytes(&constant_policy_within(
        Role::Tether,
        &[0.985f32.atanh(); 3],
        Role::Tether.action_limit(),
    ))
    .unwrap();
    c.activate(AnyPolicy::Tether(t));
    let mut out = Command::ZERO;
    let mut k = 0;
    loop {
        c.step(
            &State {
                step: 1201 + k,
                ..s
            },
            &mut out,
        )
        .unwrap();
        if out.flags & command_flags::MONITOR_TRIPPED != 0 {
            break;
        }
        assert_eq!(out.flags, command_flags::POLICY_ACTIVE, "step {k}");
        // The term flies (the voltage limit caps the sum).
        assert!(out.nu[0] > pd.nu[0] + 1.0, "{:?}", out.nu);
        k += 1;
        assert!(k < 1000, "the monitor never tripped");
    }
    // The running effort (1 s time constant) passes the bound after about 1.9 s.
    assert!((150..250).contains(&k), "{k}");
    assert_eq!((out.nu, out.u), (pd.nu, pd.u), "PD only once tripped");
    let trip = *c.monitor().trip().unwrap();
    assert_eq!(trip.step, 1201 + k);
    match trip.reason {
        TripReason::Effort {
            agent,
            effort,
            bound,
        } => {
            assert_eq!(agent, Role::Tether);
            assert_eq!(bound, MonitorConfig::default().max_tether_effort);
            assert!(effort > bound && effort < 13.7, "{effort}");
        }
        other => panic!("tripped for another reason: {other:?}"),
    }
}

/// The deployment's nominal model, noise-free, for the fault detector.
fn nominal_model() -> msgs::estimator::EstimatorSettings {
    let tm = 0.062 * 0.1 / (0.275 * 0.275);
    msgs::estimator::EstimatorSettings {
        dt: 0.01,
        mass: 50.0,
        ea: 1.528e9 * 1.963e-7,
        orbital_rate: (3.98603e14_f64 / (7378e3_f64 * 7378e3 * 7378e3)).sqrt(),
        motor_time_constant: tm,
        voltage_gain: 0.05 / (tm * 0.275),
        max_thrust: f64::INFINITY,
        max_voltage: f64::INFINITY,
        position_noise: 0.0,
        velocity_noise: 0.0,
        length_noise: 0.0,
        length_rate_noise: 0.0,
        satellite_accel_noise: 0.001,
        satellite_disturbance_walk: 0.03,
        tether_accel_noise: 0.001,
        tether_disturbance_walk: 0.3,
    }
}

#[test]
fn a_detected_thruster_fault_takes_the_satellite_term_off_and_the_tether_term_flies_on() {
    use controller::core::faults::FaultDetectorConfig;
    let (mut c, s, _) = controller();
    // Without the lost thrust's reallocation to the tethers, which moves their references
    // (campaign/tests/faults.rs flies it): here the tether command is the tether policy's.
    let mut config = FaultDetectorConfig::from_model(&nominal_model());
    config.reallocation = controller::core::reallocation::Reallocation::OFF;
    c.set_fault_detector(Some(config));
    let tether = constant_policy(Role::Tether, &[0.5; 3]);
    let mut t = TetherMlp::boxed();
    t.load_bytes(&tether).unwrap();
    c.activate(AnyPolicy::Tether(t));
    let mut sat = SatelliteMlp::boxed();
    sat.load_bytes(&constant_policy(Role::Satellite, &[0.2; 6]))
        .unwrap();
    c.activate(AnyPolicy::Satellite(sat));
    // The same tether policy without a satellite policy or a detector, and PD alone.
    let mut tether_only = Controller::new(*c.config());
    let mut t = TetherMlp::boxed();
    t.load_bytes(&tether).unwrap();
    tether_only.activate(AnyPolicy::Tether(t));
    let mut pd_only = Controller::new(*c.config());
    // The reels are healthy: the three alike, at rest, and the lengths with them. The
    // satellites are not: they stay where they are whatever is commanded, and satellite 2
    // (0.2 m off in y) is commanded a thrust the other two are not. The time is held, so the
    // reference and the policies' view stay where they are.
    let mut y = s.y;
    y[12..15].copy_from_slice(&[s.y[12]; 3]);
    y[15..18].copy_from_slice(&[0.0; 3]);
    let (mut out, mut t_out, mut pd) = (Command::ZERO, Command::ZERO, Command::ZERO);
    let mut detected = None;
    for k in 0..600u64 {
        let now = State::new(s.step + k, s.t, y);
        c.step(&now, &mut out).unwrap();
        tether_only.step(&now, &mut t_out).unwrap();
        pd_only.step(&now, &mut pd).unwrap();
        assert_eq!(
            out.flags & command_flags::TETHER_FAULT_DETECTED,
            0,
            "step {k}: the reels are healthy"
        );
        // The tether policy's term flies throughout.
        assert_eq!(
            out.flags & !command_flags::SATELLITE_FAULT_DETECTED,
            command_flags::POLICY_ACTIVE,
            "step {k}"
        );
        assert_eq!(out.nu, t_out.nu, "step {k}");
        assert!(out.nu.iter().zip(&pd.nu).all(|(a, b)| a != b), "step {k}");
        if out.flags & command_flags::SATELLITE_FAULT_DETECTED != 0 {
            detected.get_or_insert(k);
            // PD alone on the thrusters.
            assert_eq!(out.u, pd.u, "step {k}");
        } else {
            assert!(detected.is_none(), "step {k}: the detection is latched");
            // The satellite policy's term flies (where PD leaves it room within the limit).
            assert!(
                out.u.iter().zip(&pd.u).any(|(a, b)| a != b),
                "step {k}: {:#b} {:?} {:?}",
                out.flags,
                out.u,
                pd.u
            );
        }
    }
    let at = detected.expect("the thruster fault is detected");
    assert!(
        at >= 200,
        "detected at step {at}, before the detector armed"
    );
    assert_eq!(c.fault_detector().unwrap().tether(), None);
}

/// A stiff extra law (a fixed satellite gain of 10^4 s^-2, 10^2 s^-1, as a scheduled gain at
/// the top of its schedule would ask) flies through the core: its thrust is clamped and the
/// total command stays within the thrust limit on every axis, PD's own command where PD alone
/// is past it; a satellite policy, if loaded, is not flown beside it; open loop flies none.
#[test]
fn a_stiff_extra_law_is_held_within_the_thrust_limit() {
    use controller::core::law::{ExtraLaw, THRUST_LIMIT};
    let (mut c, mut s, rf) = controller();
    // Satellite 2 0.2 m below its reference in y (from `controller()`) and 0.4 m past it in
    // x, satellite 3 drifting at 2 m/s in y: PD alone asks past the limit there.
    s.y[2] += 0.4;
    s.y[11] += 2.0;
    let mut pd = Command::ZERO;
    c.step(&s, &mut pd).unwrap();
    assert!(
        pd.u[5] < -THRUST_LIMIT,
        "PD alone past the limit: {:?}",
        pd.u
    );
    let mut sat = SatelliteMlp::boxed();
    sat.load_bytes(&constant_policy(Role::Satellite, &[0.5; 6]))
        .unwrap();
    c.activate(AnyPolicy::Satellite(sat));
    let law = ExtraLaw::FixedGain { kp: 1e4, kd: 1e2 };
    c.set_extra_law(Some(law));
    assert_eq!(c.extra_law(), Some(&law));
    let mut out = Command::ZERO;
    c.step(&State { step: 1201, ..s }, &mut out).unwrap();
    assert_eq!(out.nu, pd.nu, "the extra law flies on the thrusters only");
    for k in 0..6 {
        if pd.u[k].abs() > THRUST_LIMIT {
            assert_eq!(out.u[k], pd.u[k], "axis {k}: PD keeps its authority");
        } else {
            assert!(
                out.u[k].abs() <= THRUST_LIMIT + 1e-15,
                "axis {k}: {:?}",
                out.u
            );
        }
    }
    // Towards the reference at the full limit where the gain asks more than it allows: -x
    // and +y on satellite 2.
    assert!((out.u[2] + THRUST_LIMIT).abs() < 1e-12, "{:?}", out.u);
    assert!((out.u[3] - THRUST_LIMIT).abs() < 1e-12, "{:?}", out.u);
    // Not a policy: the command does not say a policy flew, and the loaded satellite policy
    // (which would push +0.46 m/s^2 on every axis) did not.
    assert_eq!(out.flags & command_flags::POLICY_ACTIVE, 0);
    let d = controller::core::reference::Deviation::of(&s, &rf);
    let mut want = law.satellite_term(&s, &rf, &d, &pd.u);
    controller::core::law::within_thrust_limit(&pd.u, &mut want);
    for k in 0..6 {
        assert_eq!(out.u[k], pd.u[k] + want[k], "axis {k}");
    }
    // Open loop flies nothing, the extra law included.
    let mut open = Controller::new(ControllerConfig {
        mode: Mode::None,
        ..*c.config()
    });
    open.set_extra_law(Some(law));
    open.step(&s, &mut out).unwrap();
    assert_eq!((out.nu, out.u), ([0.0; 3], [0.0; 6]));
}

/// The safety monitor judges an extra law's effort as a learned satellite term's: past the
/// bound it trips, and the controller flies PD alone from then on.
#[test]
fn an_extra_law_past_the_effort_bound_trips_the_monitor_to_pd_only() {
    use controller::core::law::ExtraLaw;
    let (mut c, s, _) = controller();
    let mut pd = Command::ZERO;
    c.step(&s, &mut pd).unwrap();
    c.set_monitor(MonitorConfig {
        max_satellite_effort: 0.1,
        ..MonitorConfig::default()
    });
    c.set_extra_law(Some(ExtraLaw::FixedGain { kp: 10.0, kd: 4.0 }));
    let mut out = Command::ZERO;
    let mut k = 0;
    loop {
        c.step(
            &State {
                step: 1201 + k,
                ..s
            },
            &mut out,
        )
        .unwrap();
        if out.flags & command_flags::MONITOR_TRIPPED != 0 {
            break;
        }
        assert_ne!(out.u, pd.u, "the extra law flies until the trip (step {k})");
        k += 1;
        assert!(k < 1000, "the monitor never tripped");
    }
    assert_eq!((out.nu, out.u), (pd.nu, pd.u), "PD only once tripped");
    match c.monitor().trip().unwrap().reason {
        TripReason::Effort { agent, bound, .. } => {
            assert_eq!((agent, bound), (Role::Satellite, 0.1));
        }
        other => panic!("tripped for another reason: {other:?}"),
    }
    c.step(
        &State {
            step: 1300 + k,
            ..s
        },
        &mut out,
    )
    .unwrap();
    assert_eq!((out.nu, out.u), (pd.nu, pd.u), "and PD only after");
}

/// A learned term given for one step (the trainer's agent, de-normalised) flies in its
/// level's place exactly as a policy with the same output would, and its envelope disengages
/// it where the policy's would.
#[test]
fn a_learned_override_flies_as_the_policy_with_that_output_would() {
    use controller::core::{LearnedSatellite, Overrides};
    use msgs::policy::Law;
    let (mut c, s, _) = controller();
    let bs = [0.1f32, 0.2, -0.3, 0.0, 0.4, -0.5];
    let mut sat = SatelliteMlp::boxed();
    sat.load_bytes(&constant_policy(Role::Satellite, &bs))
        .unwrap();
    let bounds = *sat.obs_bounds();
    // The weights are zero: the output is tanh(bias) whatever the observation.
    let y = sat.forward_tanh(&[0.5; 42]);
    let outputs = sat.action_bounds().denormalise(&y.map(|v| (v + 1.0) * 0.5));
    c.activate(AnyPolicy::Satellite(sat));
    let mut by_policy = Command::ZERO;
    c.step(&s, &mut by_policy).unwrap();

    let (mut d, _, _) = controller();
    let overrides = Overrides {
        tether: None,
        satellite: Some(LearnedSatellite {
            law: Law::Direct,
            outputs,
            obs_bounds: Some(&bounds),
            observation: msgs::policy::Observation::Standard,
        }),
    };
    let mut out = Command::ZERO;
    d.step_with(&s, &overrides, &mut out).unwrap();
    assert_eq!((out.nu, out.u), (by_policy.nu, by_policy.u));
    assert_eq!(out.flags, command_flags::POLICY_ACTIVE);

    // Satellite 1 300 m off normalises past the policy's bounds: PD alone on that level.
    let mut far = s;
    far.step += 1;
    far.y[0] = 300.0;
    d.step_with(&far, &overrides, &mut out).unwrap();
    assert_eq!(out.flags, command_flags::SATELLITE_OUTSIDE_ENVELOPE);
    let mut pd = Command::ZERO;
    Controller::new(*d.config()).step(&far, &mut pd).unwrap();
    assert_eq!((out.nu, out.u), (pd.nu, pd.u));
    assert_eq!(d.envelope().exits(Role::Satellite), 1);
}

/// A satellite base (the law a satellite policy was trained on top of) flies under the policy:
/// the command is PD + the base's thrust + the policy's term, the policy's term limited around
/// PD + the base; an override in the policy's place flies on the base as the policy does;
/// outside the policy's envelope the base flies alone; an extra law set in its place (not as
/// a base) flies without the policy.
#[test]
fn a_satellite_base_flies_under_the_policy_and_alone_outside_its_envelope() {
    use controller::core::law::{within_thrust_limit, ExtraLaw};
    use controller::core::reference::Deviation;
    use controller::core::{LearnedSatellite, Overrides};
    use msgs::policy::Law;
    let (mut c, s, rf) = controller();
    let mut pd = Command::ZERO;
    c.step(&s, &mut pd).unwrap();
    let base = ExtraLaw::ScheduledGain {
        kp0: 5.0,
        kd0: 20.0,
        kp1: 160.0,
        kd1: 15.0,
        from: 0.0,
        to: 4.0,
    };
    let d = Deviation::of(&s, &rf);
    let mut u_x = base.satellite_term(&s, &rf, &d, &pd.u);
    within_thrust_limit(&pd.u, &mut u_x);
    assert!(u_x.iter().any(|x| x.abs() > 0.1), "the base acts: {u_x:?}");

    // The base alone, no policy loaded: as the same law in place of a policy.
    c.set_satellite_base(Some(base));
    assert_eq!(c.satellite_base(), Some(&base));
    let mut alone = Command::ZERO;
    c.step(&State { step: 1201, ..s }, &mut alone).unwrap();
    for k in 0..6 {
        assert_eq!(alone.u[k], pd.u[k] + u_x[k], "axis {k}");
    }
    assert_eq!(alone.flags & command_flags::POLICY_ACTIVE, 0);

    // With the policy: PD + base + the policy's term around PD + base.
    let bs = [0.1f32, 0.2, -0.3, 0.0, 0.4, -0.5];
    let mut sat = SatelliteMlp::boxed();
    sat.load_bytes(&constant_policy(Role::Satellite, &bs))
        .unwrap();
    let bounds = *sat.obs_bounds();
    let y = sat.forward_tanh(&[0.5; 42]);
    let outputs = sat.action_bounds().denormalise(&y.map(|v| (v + 1.0) * 0.5));
    c.activate(AnyPolicy::Satellite(sat));
    let mut out = Command::ZERO;
    c.step(&State { step: 1202, ..s }, &mut out).unwrap();
    assert_eq!(out.flags, command_flags::POLICY_ACTIVE);
    let u_bx: [f64; 6] = core::array::from_fn(|k| pd.u[k] + u_x[k]);
    let mut u_l = controller::core::law::satellite_term(Law::Direct, &outputs, &d);
    within_thrust_limit(&u_bx, &mut u_l);
    for k in 0..6 {
        assert_eq!(out.u[k], pd.u[k] + u_l[k] + u_x[k], "axis {k}");
        assert!(out.u[k].abs() <= 1.0 + 1e-12, "axis {k}: {:?}", out.u);
    }
    assert_ne!(out.u, alone.u, "the policy's term flies on the base");

    // The trainer's override in the policy's place flies the same command.
    let (mut t, _, _) = controller();
    t.set_satellite_base(Some(base));
    let overrides = Overrides {
        tether: None,
        satellite: Some(LearnedSatellite {
            law: Law::Direct,
            outputs,
            obs_bounds: Some(&bounds),
            observation: msgs::policy::Observation::Standard,
        }),
    };
    let mut by_override = Command::ZERO;
    t.step_with(&State { step: 1202, ..s }, &overrides, &mut by_override)
        .unwrap();
    assert_eq!(by_override.u, out.u);

    // Outside the policy's envelope (satellite 1 300 m off) the base flies alone.
    let mut far = s;
    far.step = 1203;
    far.y[0] = 300.0;
    c.step(&far, &mut out).unwrap();
    assert_eq!(out.flags, command_flags::SATELLITE_OUTSIDE_ENVELOPE);
    let mut base_only = Controller::new(*c.config());
    base_only.set_extra_law(Some(base));
    let mut want = Command::ZERO;
    base_only.step(&far, &mut want).unwrap();
    assert_eq!(out.u, want.u);

    // The same law set in the policy's place flies without the policy.
    c.set_extra_law(Some(base));
    assert_eq!(c.satellite_base(), None);
    c.step(&State { step: 1204, ..s }, &mut out).unwrap();
    assert_eq!(out.flags & command_flags::POLICY_ACTIVE, 0);
    assert_eq!(out.u, alone.u);
}
