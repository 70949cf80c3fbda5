use super::*;
use msgs::policy::Law;
use std::fs;

/// A `--config` file without `level` changes only the keys it names, on top of the
/// level's own defaults; a saved config of another level and an unknown key are refused
/// by name.
#[test]
fn a_config_file_overrides_the_levels_defaults_key_by_key() {
    let dir = std::env::temp_dir().join(format!("ttfs-parse-for-{}", std::process::id()));
    fs::create_dir_all(&dir).unwrap();
    let write = |name: &str, text: &str| {
        let p = dir.join(name);
        fs::write(&p, text).unwrap();
        p
    };
    let p = write("a3.toml", "seed = 3\n[env.rewards]\na3 = 5.0\n");
    let c = RunConfig::parse_for(&p, LevelKind::Satellite).unwrap();
    let mut want = RunConfig::default_for(LevelKind::Satellite);
    want.seed = 3;
    want.env.rewards.a3 = 5.0;
    assert_eq!(c, want);
    // A saved tether config is read as written, and only for the tether level.
    let saved = toml::to_string(&RunConfig::default()).unwrap();
    let p = write("saved.toml", &saved);
    assert_eq!(
        RunConfig::parse_for(&p, LevelKind::Tether).unwrap(),
        RunConfig::default()
    );
    let e = RunConfig::parse_for(&p, LevelKind::Satellite)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("tether run") && e.contains("satellite level"),
        "{e}"
    );
    let p = write("typo.toml", "[env]\nacton_repeat = 5\n");
    let e = RunConfig::parse_for(&p, LevelKind::Tether)
        .unwrap_err()
        .to_string();
    assert!(e.contains("acton_repeat"), "{e}");
    fs::remove_dir_all(&dir).unwrap();
}

/// The tether agent's initial action is the reel's ramp feed-forward a ke / Dr of the
/// default plant, de-normalised by the flight action bounds (Eq. 14).
#[test]
fn the_tether_start_is_the_ramps_feed_forward_voltage() {
    let s = Scenario::default();
    let p = plant_sim::plant::params::Params::default();
    let ff = s.reference_params().a * p.ke / p.drum;
    assert!((ff - 5.5).abs() < 1e-12, "{ff}");
    for law in [Law::Direct, Law::Gains] {
        let bounds = controller::core::law::tether_action_bounds(law);
        let start = RunConfig::default_for(LevelKind::Tether).sac.init_action[0];
        let nu = bounds.denormalise(&[start as f32; 3]);
        assert!((nu[0] - ff).abs() < 1e-6, "{} V against {ff} V", nu[0]);
    }
}

#[test]
fn both_levels_default_to_residual_starts_and_the_ablation_levels_do_not() {
    assert_eq!(
        RunConfig::default_for(LevelKind::Central),
        RunConfig {
            level: LevelKind::Central,
            ..RunConfig::default()
        }
    );
    let t = RunConfig::default_for(LevelKind::Tether);
    assert!(t.sac.near_zero_init && t.warmup == WarmupMode::Policy);
    assert_eq!(t.sac.init_action, vec![0.84375, 0.1, 0.1]);
    assert_eq!(t.env.law, Law::Gains);
    assert_eq!(
        (t.env.action_repeat, t.selection),
        (1, Selection::SurvivalReward)
    );
    t.validate().unwrap();
    let s = RunConfig::default_for(LevelKind::Satellite);
    assert!(s.sac.near_zero_init && s.warmup == WarmupMode::Policy);
    assert_eq!(s.env.action_repeat, 20);
    assert_eq!(s.selection, Selection::SurvivalReward);
    assert_eq!((s.env.law, s.env.rewards.a3), (Law::Gains, 50.0));
    RunConfig {
        tether_policy: "tether.policy".into(),
        ..s
    }
    .validate()
    .unwrap();
    let bad = RunConfig {
        env: EnvConfig {
            early_fraction: 1.5,
            ..EnvConfig::default()
        },
        ..RunConfig::default()
    };
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains("env.early_fraction"), "{e}");
}

/// The satellite gain bounds and initial gains: absent, a saved config is the one of
/// before (no new keys); set, the initial gains become the actor's initial action within
/// the bounds; gains outside the bounds, under the direct law or on the tether level, and
/// a bad thrust charge, are refused by key.
#[test]
fn satellite_gain_bounds_and_initial_gains_are_set_and_checked_by_key() {
    use crate::env::SatelliteGains;
    let base = RunConfig {
        tether_policy: "tether.policy".into(),
        ..RunConfig::default_for(LevelKind::Satellite)
    };
    let text = toml::to_string(&base).unwrap();
    for key in [
        "satellite_gain_max",
        "satellite_initial_gains",
        "thrust_charge",
        "thrust_free",
        "tracking_after",
        "slack_charge",
        "tension_floor",
        "slack_until",
    ] {
        assert!(!text.contains(key), "{key} in the default config:\n{text}");
    }
    assert_eq!(base.sac_config(), base.sac);
    let mut c = base.clone();
    c.env.satellite_gain_max = Some(SatelliteGains { kp: 30.0, kd: 40.0 });
    c.env.satellite_initial_gains = Some(SatelliteGains { kp: 10.0, kd: 30.0 });
    c.validate().unwrap();
    let a = c.sac_config().init_action;
    let want = [1.0 / 3.0, 0.75, 1.0 / 3.0, 0.75, 1.0 / 3.0, 0.75];
    assert!(
        a.iter().zip(want).all(|(x, w)| (x - w).abs() < 1e-12),
        "{a:?}"
    );
    let back: RunConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
    let refused = |c: &RunConfig, key: &str| {
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains(key), "{key}: {e}");
    };
    // kd 30 is outside the default bounds (kd <= 20 s^-1).
    let mut d = c.clone();
    d.env.satellite_gain_max = None;
    refused(&d, "env.satellite_initial_gains");
    let mut d = c.clone();
    d.env.law = Law::Direct;
    refused(&d, "env.satellite_gain_max");
    let mut d = c.clone();
    d.env.satellite_gain_max = Some(SatelliteGains { kp: 0.0, kd: 40.0 });
    refused(&d, "env.satellite_gain_max");
    // Past the flight format's kd 40 s^-1: no loader would take the policy.
    d.env.satellite_gain_max = Some(SatelliteGains { kp: 30.0, kd: 50.0 });
    refused(&d, "docs/policy-format.md");
    let mut d = c.clone();
    d.env.rewards.thrust_charge = -1.0;
    refused(&d, "env.rewards.thrust_charge");
    let mut d = c.clone();
    d.env.rewards.thrust_free = 1.0;
    refused(&d, "env.rewards.thrust_free");
    let mut d = c.clone();
    d.env.rewards.tracking_after = -1.0;
    refused(&d, "env.rewards.tracking_after");
    // The slack charge charges the tether reward: refused at the satellite level, and
    // negative or with a floor that is no tension.
    let mut d = c.clone();
    d.env.rewards.slack_charge = 0.005;
    refused(&d, "env.rewards.slack_charge");
    let mut t = RunConfig::default_for(LevelKind::Tether);
    assert!(!toml::to_string(&t).unwrap().contains("slack_charge"));
    t.env.rewards.slack_charge = 0.005;
    t.validate().unwrap();
    t.env.rewards.tension_floor = Some(0.0);
    refused(&t, "env.rewards.tension_floor");
    t.env.rewards.tension_floor = Some(0.02);
    t.validate().unwrap();
    let back: RunConfig = toml::from_str(&toml::to_string(&t).unwrap()).unwrap();
    assert_eq!(back, t);
    t.env.rewards.slack_until = -1.0;
    refused(&t, "env.rewards.slack_until");
    t.env.rewards.slack_until = 10.0;
    t.validate().unwrap();
    t.env.rewards.slack_charge = -1.0;
    refused(&t, "env.rewards.slack_charge");
    let mut t = RunConfig::default_for(LevelKind::Tether);
    t.env.satellite_gain_max = Some(SatelliteGains { kp: 30.0, kd: 50.0 });
    refused(&t, "env.satellite_gain_max");
}

/// The satellite base: absent, not in a saved config; set, it reads back from a saved config
/// as written in the run's `--config` (`[env] satellite_base = { scheduled_gain = .. }`); a
/// schedule that cannot fly, an unknown key and a base on the tether level are refused by key.
#[test]
fn the_satellite_base_is_read_saved_and_checked_by_key() {
    let base = RunConfig {
        tether_policy: "tether.policy".into(),
        ..RunConfig::default_for(LevelKind::Satellite)
    };
    assert!(!toml::to_string(&base).unwrap().contains("satellite_base"));
    let env: crate::env::EnvConfig = toml::from_str(
        "satellite_base = { scheduled_gain = { soft = { kp = 5.0, kd = 20.0 }, stiff = { kp = \
         160.0, kd = 15.0 }, from = 0.0, to = 4.0 } }",
    )
    .unwrap();
    let c = RunConfig { env, ..base };
    c.validate().unwrap();
    let g = *c.env.satellite_base.unwrap().schedule();
    assert_eq!((g.stiff.kp, g.stiff.kd, g.to), (160.0, 15.0, 4.0));
    assert_eq!(c.env.satellite_base.unwrap().feed_forward(), Ok(None));
    let back: RunConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
    let refused = |c: &RunConfig, says: &str| {
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains(says), "{says}: {e}");
    };
    let mut d = c.clone();
    d.env.satellite_base.as_mut().unwrap().schedule_mut().to = -1.0;
    refused(
        &d,
        "`env.satellite_base.scheduled_gain.to` = -1 is not allowed",
    );
    let mut d = c.clone();
    d.env
        .satellite_base
        .as_mut()
        .unwrap()
        .schedule_mut()
        .stiff
        .kd = f64::NAN;
    refused(
        &d,
        "`env.satellite_base.scheduled_gain.stiff.kd` = NaN is not allowed",
    );
    let mut t = RunConfig::default_for(LevelKind::Tether);
    t.env.satellite_base = c.env.satellite_base;
    refused(
        &t,
        "`env.satellite_base` is set for a tether or central run",
    );
    let unknown = toml::from_str::<crate::env::EnvConfig>(
        "satellite_base = { fixed_gain = { kp = 5.0, kd = 20.0 } }",
    )
    .unwrap_err()
    .to_string();
    assert!(unknown.contains("fixed_gain"), "{unknown}");
}

/// The feed-forward base (`satellite_base = { disturbance_feed_forward = { scheduled_gain = ..,
/// gain = .. } }`, a campaign arm's key) reads and saves as written, flies its gain beside the
/// schedule, and a gain the core refuses is refused by key; the direct law's thrust bound
/// (`satellite_thrust_max`) sets the satellite action range, and is refused under the gains
/// law, outside (0, 1] m/s^2 and on the tether level.
#[test]
fn the_feed_forward_base_and_the_thrust_bound_are_read_saved_and_checked_by_key() {
    let base = RunConfig {
        tether_policy: "tether.policy".into(),
        ..RunConfig::default_for(LevelKind::Satellite)
    };
    assert!(!toml::to_string(&base)
        .unwrap()
        .contains("satellite_thrust_max"));
    let env: crate::env::EnvConfig = toml::from_str(
        "satellite_thrust_max = 0.05\nsatellite_base = { disturbance_feed_forward = { \
         scheduled_gain = { soft = { kp = 5.0, kd = 20.0 }, stiff = { kp = 160.0, kd = 15.0 }, \
         from = 0.0, to = 4.0 }, gain = 1.0 } }",
    )
    .unwrap();
    let c = RunConfig { env, ..base };
    c.validate().unwrap();
    let b = c.env.satellite_base.unwrap();
    assert_eq!(b.schedule().stiff.kp, 160.0);
    assert_eq!(b.feed_forward().unwrap().unwrap().gain, 1.0);
    let back: RunConfig = toml::from_str(&toml::to_string(&c).unwrap()).unwrap();
    assert_eq!(back, c);
    let act = crate::env::Normalisation::for_config(&Default::default(), &c.env).satellite_act;
    assert_eq!((act.min, act.max), ([-0.05; 6], [0.05; 6]));
    let refused = |c: &RunConfig, says: &str| {
        let e = c.validate().unwrap_err().to_string();
        assert!(e.contains(says), "{says}: {e}");
    };
    let mut d = c.clone();
    if let Some(crate::env::SatelliteBase::DisturbanceFeedForward(f)) = &mut d.env.satellite_base {
        f.gain = 2.5;
    }
    refused(
        &d,
        "`env.satellite_base.disturbance_feed_forward.gain` = 2.5 is not allowed",
    );
    let mut d = c.clone();
    d.env.satellite_base.as_mut().unwrap().schedule_mut().from = f64::NAN;
    refused(
        &d,
        "`env.satellite_base.disturbance_feed_forward.scheduled_gain.from` = NaN",
    );
    for u in [0.0, 1.5, f64::NAN] {
        let mut d = c.clone();
        d.env.satellite_thrust_max = Some(u);
        refused(&d, "must be in (0, 1] m/s^2");
    }
    let mut d = c.clone();
    d.env.law = Law::Gains;
    refused(&d, "`env.satellite_thrust_max` = 0.05 needs the direct law");
}

/// A replay capacity or batch whose memory the machine cannot give is refused before the run
/// starts, naming the key, the bytes it needs and the limit; the shipped settings fit.
#[test]
fn a_replay_capacity_or_batch_past_the_memory_limit_is_refused_by_key() {
    let base = RunConfig::default_for(LevelKind::Tether);
    // The shipped run: 1e6 transitions of the tether level.
    let t = crate::replay::Replay::transition_bytes(
        LevelKind::Tether.obs_dim(),
        LevelKind::Tether.act_dim(),
    );
    assert_eq!(base.replay_bytes(), 1_000_000 * t);
    base.check_memory((1 << 30, "a test's 1 GiB")).unwrap();
    // 1e12 transitions: refused by validate on any machine, and against a stated limit.
    let huge = RunConfig {
        replay_capacity: 1_000_000_000_000,
        ..base.clone()
    };
    let e = huge.validate().unwrap_err().to_string();
    assert!(
        e.contains("`replay_capacity` = 1000000000000 is not allowed")
            && e.contains(&format!("needs {} bytes", 1_000_000_000_000 * t))
            && e.contains("the limit is"),
        "{e}"
    );
    let e = huge
        .check_memory((1 << 30, "a test's 1 GiB"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("the limit is 1073741824 bytes (1.00 GiB, a test's 1 GiB)"),
        "{e}"
    );
    // The largest capacity the message offers fits; one more does not.
    let fits: usize = e
        .split("give at most ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .unwrap()
        .parse()
        .unwrap();
    let at = |n: usize| RunConfig {
        replay_capacity: n,
        ..base.clone()
    };
    at(fits).check_memory((1 << 30, "")).unwrap();
    at(fits + 1).check_memory((1 << 30, "")).unwrap_err();
    // A batch that alone is past the limit is named as the batch.
    let big_batch = RunConfig {
        sac: crate::sac::SacConfig {
            batch: 10_000_000,
            ..base.sac.clone()
        },
        replay_capacity: 10_000_000,
        warmup_steps: 10_000_000,
        ..base.clone()
    };
    let e = big_batch
        .check_memory((1 << 30, "a test's 1 GiB"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("`sac.batch` = 10000000 is not allowed")
            && e.contains(&format!("needs about {} bytes", big_batch.batch_bytes())),
        "{e}"
    );
}
