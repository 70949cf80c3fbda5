use super::*;
use controller::core::law;
use controller::core::normalise;
use controller::core::reference::Deviation;
use msgs::policy::Law;

fn tether_env(cfg: EnvConfig) -> FormationEnv {
    FormationEnv::new(Scenario::default(), Level::Tether, cfg).unwrap()
}

/// Runs `steps` steps from the reference at t = 10 s holding the normalised action `a`;
/// returns the largest |l - l_d| seen over the last half.
fn hold(env: &mut FormationEnv, a: &[f32], steps: usize) -> f64 {
    let mut rng = Rng::seeded(0);
    env.config.reset = ResetMode::Fixed;
    env.config.tether_noise = [0.0; 2];
    env.config.satellite_noise = [0.0; 2];
    env.config.episode_steps = steps as u64;
    env.reset(&mut rng);
    let mut worst: f64 = 0.0;
    for k in 0..steps {
        let st = env.step(a);
        assert!(!st.terminated);
        if k >= steps / 2 {
            let s = env.state();
            let rf = Reference::at(s.t, &env.scenario.reference_params());
            for j in 0..3 {
                worst = worst.max((s.tether_length(j) - rf.l).abs());
            }
        }
    }
    worst
}

/// The composition nu = nu_b + nu_l acts on the real reels: PD alone lags the ramp by
/// about a ke / (Dr kp1) = 0.786 m, and the feed-forward a ke / Dr = 5.5 V that the tether
/// agent has to learn removes the lag (what remains is the reel disturbance).
#[test]
fn the_tether_action_is_added_to_the_pd_voltage_and_the_feed_forward_removes_the_lag() {
    let mut env = tether_env(EnvConfig::default());
    let pd_only = hold(&mut env, &[0.5; 3], 1000);
    assert!((pd_only - 0.786).abs() < 0.15, "PD lag {pd_only}");
    let ff = (0.5 + 5.5 / 16.0) as f32;
    let with_ff = hold(&mut env, &[ff; 3], 1000);
    assert!(
        with_ff < 0.1,
        "with the feed-forward the error is {with_ff} m"
    );
}

/// Under the gains law the held action is a set of gains whose feedback runs every
/// period: the same feed-forward with kp = 100 V/m, kd = 5 V s/m on top holds the tether
/// lengths several times closer than the feed-forward alone, even with a 20-period hold.
#[test]
fn the_gains_law_closes_a_feedback_loop_every_period_under_a_held_action() {
    let cfg = EnvConfig {
        law: Law::Gains,
        action_repeat: 20,
        ..EnvConfig::default()
    };
    let mut env = tether_env(cfg);
    let ff = (0.5 + 5.5 / 16.0) as f32;
    let ff_only = hold(&mut env, &[ff, 0.0, 0.0], 50);
    let stiff = hold(&mut env, &[ff, 1.0, 0.5], 50);
    assert!(
        stiff < ff_only / 4.0 && stiff < 0.01,
        "feed-forward alone {ff_only} m, with the gains {stiff} m"
    );
}

#[test]
fn rewards_are_zero_on_the_reference_and_bounded_by_the_worst_value() {
    let w = RewardWeights::default();
    let rp = ReferenceParams::default();
    let rf = Reference::at(30.0, &rp);
    let mut s = State::new(3000, 30.0, rf.as_state());
    assert!(tether_reward(&w, &s, &rf).abs() < 1e-12);
    // On the reference every tether is exactly at l = dist: the tether term is 0 as well.
    assert!(satellite_reward(&w, &s, &rf, &[0.0; 6]).abs() < 1e-9);
    s.y[12] += 1e3;
    s.y[15] += 1e3;
    s.y[0] += 1e3;
    s.y[6] += 1e3;
    let rt = tether_reward(&w, &s, &rf);
    let rs = satellite_reward(&w, &s, &rf, &[1e3; 6]);
    assert!(
        rt < -3.4 && rt >= worst_reward(&w, LevelKind::Tether),
        "{rt}"
    );
    assert!(
        rs < -8.5 && rs >= worst_reward(&w, LevelKind::Satellite),
        "{rs}"
    );
    // Eq. (18) uses the total thrust: more thrust, lower reward.
    let rf2 = Reference::at(30.0, &rp);
    let s2 = State::new(3000, 30.0, rf2.as_state());
    assert!(
        satellite_reward(&w, &s2, &rf2, &[0.1; 6]) < satellite_reward(&w, &s2, &rf2, &[0.0; 6])
    );
}

/// The peak-thrust charge: nothing at or below `thrust_free` of the limit, linear above
/// it, `thrust_charge` per component at the limit and no more beyond it, within the worst
/// reward; off (0) it leaves the paper's reward bit for bit.
#[test]
fn the_thrust_charge_charges_only_thrust_above_the_free_share() {
    let rp = ReferenceParams::default();
    let rf = Reference::at(30.0, &rp);
    let s = State::new(3000, 30.0, rf.as_state());
    let off = RewardWeights::default();
    let on = RewardWeights {
        thrust_charge: 2.0,
        thrust_free: 0.5,
        ..off
    };
    for u in [[0.0; 6], [0.3; 6], [0.9, -0.2, 1.0, 0.0, -1.5, 0.6]] {
        assert_eq!(thrust_charge(&off, &u), 0.0);
    }
    assert_eq!(thrust_charge(&on, &[0.5, -0.5, 0.2, 0.0, -0.1, 0.4]), 0.0);
    // 0.75 is half-way from 0.5 to the limit; -1.0 at the limit; 1.5 beyond it counts as 1.
    let c = thrust_charge(&on, &[0.75, 0.0, -1.0, 0.0, 1.5, 0.0]);
    assert!((c - -2.0 * (0.5 + 1.0 + 1.0)).abs() < 1e-12, "{c}");
    let u = [0.9, -0.8, 0.2, 0.0, 0.7, 1.0];
    let plain = satellite_reward(&off, &s, &rf, &u);
    let charged = satellite_reward(&on, &s, &rf, &u);
    assert!((charged - plain - thrust_charge(&on, &u)).abs() < 1e-12);
    assert!(charged < plain);
    let worst = satellite_reward(&on, &s, &rf, &[1e3; 6]);
    assert!(worst >= worst_reward(&on, LevelKind::Satellite), "{worst}");
    assert!(worst_reward(&on, LevelKind::Satellite) < worst_reward(&off, LevelKind::Satellite));
}

/// The slack charge: nothing while the largest tension reaches the floor, linear below it,
/// `slack_charge` with every tether slack, within the worst reward; off (0) it is nothing.
#[test]
fn the_slack_charge_charges_only_tensions_below_the_floor() {
    let off = RewardWeights::default();
    let on = RewardWeights {
        slack_charge: 0.5,
        ..off
    };
    for t in [[0.0; 3], [0.004, 0.0, 0.001], [3.0, 0.0, 0.0]] {
        assert_eq!(slack_charge(&off, 0.01, &t), 0.0);
    }
    assert_eq!(slack_charge(&on, 0.01, &[0.0; 3]), -0.5);
    // The largest of the three counts: 0.005 N is half the floor.
    let c = slack_charge(&on, 0.01, &[0.002, 0.005, 0.0]);
    assert!((c - -0.25).abs() < 1e-12, "{c}");
    assert_eq!(slack_charge(&on, 0.01, &[0.0, 0.0, 0.01]), 0.0);
    assert_eq!(slack_charge(&on, 0.01, &[0.0, 40.0, 0.0]), 0.0);
    assert_eq!(
        worst_reward(&on, LevelKind::Tether),
        worst_reward(&off, LevelKind::Tether) - 0.5
    );
    assert_eq!(
        worst_reward(&on, LevelKind::Satellite),
        worst_reward(&off, LevelKind::Satellite)
    );
}

/// In an episode the slack charge takes the plant's tensions against the scenario's `[pass]
/// min_peak_tension` (0.01 N): with it on, each period's reward is the same flight's reward
/// without it plus the charge of the period's tensions; the reels' ramp lag under PD pulls
/// the tethers taut (no charge), the feed-forward that removes the lag holds them near the
/// tension-free reference (charged).
#[test]
fn the_slack_charge_in_an_episode_is_the_charge_of_the_plants_tensions() {
    let run_until = |charge: f64, until: f64, a: f32| {
        let mut cfg = EnvConfig {
            reset: ResetMode::Fixed,
            episode_steps: 300,
            tether_noise: [0.0; 2],
            ..EnvConfig::default()
        };
        cfg.rewards.slack_charge = charge;
        cfg.rewards.slack_until = until;
        let mut env = tether_env(cfg);
        env.reset(&mut Rng::seeded(5));
        (0..300)
            .map(|_| {
                let r = env.step(&[a; 3]).reward;
                (r, env.closed.sim().tensions(), env.state().t)
            })
            .collect::<Vec<_>>()
    };
    let run = |charge: f64, a: f32| {
        run_until(charge, 0.0, a)
            .into_iter()
            .map(|(r, t, _)| (r, t))
            .collect::<Vec<_>>()
    };
    let on = RewardWeights {
        slack_charge: 0.1,
        ..RewardWeights::default()
    };
    // The direct law: 0.5 is nu_l = 0 (PD alone), 0.84375 the feed-forward 5.5 V.
    let mut charged = [0usize; 2];
    for (i, a) in [0.5f32, 0.84375].into_iter().enumerate() {
        let (plain, with) = (run(0.0, a), run(0.1, a));
        for (k, ((p, t), (w, t2))) in plain.iter().zip(&with).enumerate() {
            assert_eq!(t, t2, "period {k}: the charge changes the reward only");
            let c = slack_charge(&on, 0.01, t);
            assert!((w - p - c).abs() < 1e-12, "period {k}: {w} {p} {c}");
            charged[i] += usize::from(c < 0.0);
        }
    }
    // PD's lag: taut after the first periods; the feed-forward: slack in most periods.
    assert!(charged[0] < 30, "{charged:?}");
    assert!(charged[1] > 150, "{charged:?}");
    // With `slack_until` = 1 s only the periods that end before 1 s of the deployment are
    // charged; the flight is the same.
    let (plain, early) = (run_until(0.0, 0.0, 0.84375), run_until(0.1, 1.0, 0.84375));
    let mut before = 0;
    for (k, ((p, t, time), (w, _, _))) in plain.iter().zip(&early).enumerate() {
        let c = if *time < 1.0 - 1e-9 {
            slack_charge(&on, 0.01, t)
        } else {
            0.0
        };
        assert!(
            (w - p - c).abs() < 1e-12,
            "period {k} at {time} s: {w} {p} {c}"
        );
        before += usize::from(c < 0.0);
    }
    assert!(before > 50 && before < 100, "{before}");
    // Without a floor (no [pass] min_peak_tension, none configured) the charge is refused.
    let mut scenario = Scenario::default();
    scenario.pass.min_peak_tension = None;
    let mut cfg = EnvConfig::default();
    cfg.rewards.slack_charge = 0.1;
    let e = FormationEnv::new(scenario.clone(), Level::Tether, cfg.clone()).unwrap_err();
    assert!(e.to_string().contains("env.rewards.tension_floor"), "{e}");
    cfg.rewards.tension_floor = Some(0.01);
    FormationEnv::new(scenario, Level::Tether, cfg).unwrap();
}

/// `tracking_after`: the satellite tracking terms count from that long after the
/// episode's start on; before it the reward is the rest of Eqs. (16)-(19) alone (the same
/// flight, so from then on the rewards are equal step for step).
#[test]
fn tracking_after_charges_the_tracking_terms_only_from_then_on() {
    let run = |after: f64| {
        let mut cfg = EnvConfig {
            reset: ResetMode::Fixed,
            episode_steps: 300,
            ..EnvConfig::default()
        };
        cfg.rewards.tracking_after = after;
        let mut env = FormationEnv::new(Scenario::default(), Level::Central, cfg).unwrap();
        env.reset(&mut Rng::seeded(3));
        (0..300)
            .map(|_| env.step(&[0.5; 9]).reward)
            .collect::<Vec<_>>()
    };
    let (always, late) = (run(0.0), run(1.0));
    // Periods 1..=99 end before 1 s: charged less (the reset noise is a tracking error).
    for k in 0..99 {
        assert!(
            late[k] > always[k] + 1e-6,
            "period {k}: {} {}",
            late[k],
            always[k]
        );
    }
    for k in 99..300 {
        assert_eq!(late[k], always[k], "period {k}");
    }
}

/// `satellite_gain_max` sets the gains law's satellite bounds (what the policy declares);
/// without it they are the law's defaults, and the direct law ignores it.
#[test]
fn the_satellite_gain_bounds_come_from_the_config() {
    let sc = Scenario::default();
    let mut c = EnvConfig {
        law: Law::Gains,
        ..EnvConfig::default()
    };
    assert_eq!(
        Normalisation::for_config(&sc, &c).satellite_act,
        law::SATELLITE_GAIN_BOUNDS
    );
    c.satellite_gain_max = Some(SatelliteGains { kp: 30.0, kd: 40.0 });
    let b = Normalisation::for_config(&sc, &c).satellite_act;
    assert_eq!(b.min, [0.0; 6]);
    assert_eq!(b.max, [30.0, 40.0, 30.0, 40.0, 30.0, 40.0]);
    // The middle of the range is half of each bound.
    assert_eq!(
        b.denormalise(&[0.5; 6]),
        [15.0, 20.0, 15.0, 20.0, 15.0, 20.0]
    );
}

#[test]
fn an_error_beyond_the_limit_terminates_and_t_f_truncates() {
    let mut env = tether_env(EnvConfig {
        tether_limit: 0.05,
        ..EnvConfig::default()
    });
    let mut rng = Rng::seeded(1);
    env.reset(&mut rng);
    // Full reel-in voltage: the tethers fall behind the ramp fast.
    let mut ended = None;
    for k in 0..500 {
        let st = env.step(&[0.0; 3]);
        if st.terminated || st.truncated {
            ended = Some((k, st.terminated));
            break;
        }
    }
    assert!(matches!(ended, Some((_, true))), "{ended:?}");
    let mut env = tether_env(EnvConfig::default());
    env.reset(&mut rng);
    let (k, end) = env.steps();
    assert!(end - k <= 1000 && end <= env.scenario.steps);
    let mut last = None;
    for _ in 0..(end - k) {
        last = Some(env.step(&[0.5 + 5.5 / 16.0; 3]));
    }
    let last = last.unwrap();
    assert!(last.truncated && !last.terminated);
}

#[test]
fn resets_are_random_points_of_the_reference_with_bounded_noise_or_t_0_for_the_ablation() {
    let mut env = tether_env(EnvConfig::default());
    let mut rng = Rng::seeded(2);
    let mut starts = Vec::new();
    for _ in 0..20 {
        let obs = env.reset(&mut rng);
        assert_eq!(obs.len(), 18);
        let s = env.state();
        let rf = Reference::at(s.t, &env.scenario.reference_params());
        for j in 0..3 {
            assert!((s.tether_length(j) - rf.l).abs() <= 0.05);
            assert!((s.reel_speed(j) - rf.ldot).abs() <= 0.05);
        }
        // The satellites start on the reference in the tether environment.
        assert_eq!(&s.y[0..12], &rf.as_state()[0..12]);
        starts.push(s.t);
    }
    starts.sort_by(f64::total_cmp);
    assert!(starts[19] - starts[0] > 20.0, "{starts:?}");
    env.config.reset = ResetMode::Fixed;
    env.reset(&mut rng);
    assert_eq!(env.state().t, 0.0);
}

/// `early_fraction` sends that share of the random starts into the early window.
#[test]
fn the_early_share_of_resets_starts_in_the_early_window() {
    let mut env = tether_env(EnvConfig {
        early_fraction: 1.0,
        early_window: 10.0,
        ..EnvConfig::default()
    });
    let mut rng = Rng::seeded(5);
    for _ in 0..50 {
        env.reset(&mut rng);
        assert!(env.state().t < 10.0, "{}", env.state().t);
    }
    env.config.early_fraction = 0.5;
    let early = (0..400)
        .filter(|_| {
            env.reset(&mut rng);
            env.state().t < 10.0
        })
        .count();
    // 50 % drawn early plus 10 % of the uniform half: about 55 %.
    assert!((180..260).contains(&early), "{early} of 400 early");
}

/// With an action repeat of n, one step holds the learned term for n control periods
/// (the PD law still runs every period) and returns the sum of their rewards.
#[test]
fn an_action_repeat_holds_the_learned_term_and_sums_the_rewards() {
    let cfg = EnvConfig {
        reset: ResetMode::Fixed,
        tether_noise: [0.0; 2],
        ..EnvConfig::default()
    };
    let mut one = tether_env(cfg.clone());
    let mut ten = tether_env(EnvConfig {
        action_repeat: 10,
        ..cfg
    });
    let mut rng = Rng::seeded(6);
    one.reset(&mut rng);
    ten.reset(&mut rng);
    let a = [0.7f32, 0.6, 0.8];
    let mut sum = 0.0;
    for _ in 0..10 {
        sum += one.step(&a).reward;
    }
    let st = ten.step(&a);
    assert_eq!(st.periods, 10);
    assert_eq!(ten.steps().0, 10);
    assert!((st.reward - sum).abs() < 1e-9, "{} vs {sum}", st.reward);
    assert_eq!(ten.state().y, one.state().y);
    // The episode end cuts the last hold short.
    ten.config.episode_steps = 15;
    ten.reset(&mut rng);
    assert_eq!(ten.step(&a).periods, 10);
    let last = ten.step(&a);
    assert!(last.truncated && last.periods == 5, "{last:?}");
}

#[test]
fn observations_are_the_control_cores_normalised_ones_or_raw_for_the_ablation() {
    let mut env = tether_env(EnvConfig::default());
    let mut rng = Rng::seeded(3);
    let obs = env.reset(&mut rng);
    let s = env.state();
    let rf = Reference::at(s.t, &env.scenario.reference_params());
    assert_eq!(
        obs,
        normalise::tether_observation(&s, &rf, &Deviation::of(&s, &rf), &env.norm.tether_obs)
            .to_vec()
    );
    env.config.observation = ObsMode::Raw;
    let obs = env.reset(&mut rng);
    let s = env.state();
    let rf = Reference::at(s.t, &env.scenario.reference_params());
    assert_eq!(obs[0] as f64, rf.l as f32 as f64);
}

/// With `[env] fault_detection = true` the trained agent's term passes the control core's
/// fault detector as a policy's term does: before a thruster is lost the satellite agent's
/// action moves the thrust, and once the detector has found the thruster lost its term is off
/// (PD alone flies the thrusters, as in flight), whatever the action. By default the detector
/// does not fly, and the action still moves the thrust after the fault.
#[test]
fn a_detected_thruster_fault_takes_the_trained_satellite_term_off_as_in_flight() {
    let scenario = Scenario::from_toml_str(
        "duration = 10.0\n[faults]\nkind = \"thruster_lost\"\naxis = 1\ntime = 1.0\n",
        "thruster-lost",
    )
    .unwrap();
    let thrust_after = |steps: usize, satellite: f32, fault_detection: bool| {
        let mut env = FormationEnv::new(
            scenario.clone(),
            Level::Central,
            EnvConfig {
                reset: ResetMode::Fixed,
                tether_noise: [0.0; 2],
                satellite_noise: [0.0; 2],
                fault_detection,
                ..EnvConfig::default()
            },
        )
        .unwrap();
        env.reset(&mut Rng::seeded(0));
        let ff = (0.5 + 5.5 / 16.0) as f32;
        let mut a = [ff, ff, ff, 0.5, 0.5, 0.5, 0.5, 0.5, 0.5];
        for _ in 0..steps {
            env.step(&a);
        }
        a[3..].fill(satellite);
        env.step(&a).thrust
    };
    assert_ne!(
        thrust_after(50, 0.75, true),
        thrust_after(50, 0.5, true),
        "before the fault"
    );
    assert_eq!(
        thrust_after(900, 0.75, true),
        thrust_after(900, 0.5, true),
        "once detected"
    );
    assert_ne!(
        thrust_after(900, 0.75, false),
        thrust_after(900, 0.5, false),
        "with the detector off (the default)"
    );
}

/// A satellite agent on the feed-forward base (`satellite_base = { disturbance_feed_forward =
/// .. }`) flies the schedule, the filter's estimated disturbance fed forward and its own thrust
/// within `satellite_thrust_max`: at its middle action (zero thrust) the commands are the
/// schedule's plus the feed-forward, not the schedule's alone; at its top action every thrust
/// component is 0.05 m/s^2 above the middle one's.
#[test]
fn a_residual_on_the_feed_forward_base_flies_the_estimate_and_its_bounded_thrust() {
    use plant_sim::closed_loop::control::{FixedGain, ScheduledGain};
    let scenario =
        Scenario::from_toml_str("duration = 10.0\n[estimator]\nenabled = true\n", "filtered")
            .unwrap();
    let tether = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../policies/tether.policy"),
    )
    .unwrap();
    let schedule = ScheduledGain {
        soft: FixedGain { kp: 5.0, kd: 20.0 },
        stiff: FixedGain {
            kp: 160.0,
            kd: 15.0,
        },
        from: 0.0,
        to: 4.0,
    };
    let run = |base: SatelliteBase, steps: usize, last: f32| {
        let mut env = FormationEnv::new(
            scenario.clone(),
            Level::Satellite(tether.clone()),
            EnvConfig {
                reset: ResetMode::Fixed,
                tether_noise: [0.0; 2],
                satellite_noise: [0.0; 2],
                law: Law::Direct,
                satellite_thrust_max: Some(0.05),
                satellite_base: Some(base),
                ..EnvConfig::default()
            },
        )
        .unwrap();
        env.reset(&mut Rng::seeded(0));
        for _ in 0..steps {
            env.step(&[0.5; 6]);
        }
        env.step(&[last; 6]).thrust
    };
    let ff = SatelliteBase::DisturbanceFeedForward(FeedForwardBase {
        scheduled_gain: schedule,
        gain: 1.0,
    });
    let alone = SatelliteBase::ScheduledGain(schedule);
    assert_ne!(run(ff, 300, 0.5), run(alone, 300, 0.5));
    let (mid, top) = (run(ff, 300, 0.5), run(ff, 300, 1.0));
    for k in 0..6 {
        assert!(
            (top[k] - mid[k] - 0.05).abs() < 1e-9,
            "axis {k}: {top:?} {mid:?}"
        );
    }
}

/// With `satellite_observation = "with_disturbance"` the satellite agent observes the 36
/// values and the filter's estimated unknown accelerations: 42 values, the control core's
/// (`normalise::satellite_policy_observation` with `Controller::satellite_disturbance`), whose
/// first 36 are the standard observation's, and the six after them the filter's b within the
/// thrust range, which the filter moves off zero as it estimates the disturbance.
#[test]
fn the_disturbance_observation_is_the_cores_with_the_filters_estimate() {
    use msgs::policy::Observation;
    let scenario =
        Scenario::from_toml_str("duration = 10.0\n[estimator]\nenabled = true\n", "filtered")
            .unwrap();
    let tether = std::fs::read(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../policies/tether.policy"),
    )
    .unwrap();
    let env_of = |observation| {
        FormationEnv::new(
            scenario.clone(),
            Level::Satellite(tether.clone()),
            EnvConfig {
                reset: ResetMode::Fixed,
                satellite_observation: observation,
                ..EnvConfig::default()
            },
        )
        .unwrap()
    };
    let (mut env, mut standard) = (env_of(Some(Observation::WithDisturbance)), env_of(None));
    assert_eq!((env.obs_dim(), standard.obs_dim()), (42, 36));
    assert_eq!(env.bounds().0.len(), 42);
    let (mut o, mut o36) = (
        env.reset(&mut Rng::seeded(4)),
        standard.reset(&mut Rng::seeded(4)),
    );
    for _ in 0..200 {
        o = env.step(&[0.5; 6]).obs;
        o36 = standard.step(&[0.5; 6]).obs;
    }
    assert_eq!(o.len(), 42);
    assert_eq!(
        o[..36],
        o36[..],
        "the first 36 are the standard observation"
    );
    let b = env.controller.satellite_disturbance();
    assert!(
        b.iter().any(|v| v.abs() > 1e-4),
        "the filter estimates b: {b:?}"
    );
    let m = env.measured();
    let s = env.controller.estimate_state(&m).unwrap();
    let rf = Reference::at(s.t, &env.scenario.reference_params());
    let want = normalise::satellite_policy_observation(
        &s,
        &rf,
        &Deviation::of(&s, &rf),
        Observation::WithDisturbance,
        &b,
        &env.norm.satellite_obs,
    );
    assert_eq!(o[36..], want[36..42]);
    for (k, v) in o[36..].iter().enumerate() {
        let (lo, hi) = normalise::DISTURBANCE_RANGE;
        assert_eq!(
            *v,
            ((b[k] - lo as f64) / (hi - lo) as f64) as f32,
            "axis {k}"
        );
    }
}
