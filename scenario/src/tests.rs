use super::*;
use controller::Reference;

#[test]
fn the_policies_table_says_what_flies_and_defaults_to_the_shipped_policies() {
    let s = Scenario::from_toml_str("", "t.toml").unwrap();
    assert_eq!(s.policies, ScenarioPolicies::default());
    let s = Scenario::from_toml_str(
        "[policies]\ntether = \"none\"\nsatellite = \"sat.policy\"\n",
        "t.toml",
    )
    .unwrap();
    assert_eq!(s.policies.tether, PolicySource::None);
    assert_eq!(
        s.policies.satellite,
        PolicySource::File(PathBuf::from("sat.policy"))
    );
    assert!(refuse("[policies]\ntether = \"\"\n").contains("policies.tether"));
    // From a file, a relative policy path is the scenario folder's.
    let dir = std::env::temp_dir().join(format!("ttfs-scen-pol-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let f = dir.join("s.toml");
    std::fs::write(
        &f,
        "[policies]\ntether = \"p/t.policy\"\ntrust = \"keys/policy-signing.pub\"\n",
    )
    .unwrap();
    let s = Scenario::load(&f).unwrap();
    assert_eq!(
        s.policies.tether,
        PolicySource::File(dir.join("p/t.policy"))
    );
    assert_eq!(
        s.policies.trust,
        Some(dir.join("keys/policy-signing.pub")),
        "the trusted key is the scenario folder's too"
    );
    assert!(refuse("[policies]\ntrust = \"\"\n").contains("policies.trust"));
    assert_eq!(s.policies.satellite, PolicySource::Default);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_fixed_gain_takes_the_satellite_slot_and_is_checked() {
    let s = Scenario::from_toml_str("[policies]\nfixed_gain = { kp = 10, kd = 4.5 }\n", "t.toml")
        .unwrap();
    assert_eq!(s.policies.fixed_gain, Some(FixedGain { kp: 10.0, kd: 4.5 }));
    assert_eq!(s.policies.satellite, PolicySource::None);
    assert_eq!(s.policies.tether, PolicySource::Default);
    let s = Scenario::from_toml_str(
        "[policies]\nsatellite = \"none\"\nfixed_gain = { kp = 1.0, kd = 0.0 }\n",
        "t.toml",
    )
    .unwrap();
    assert_eq!(s.policies.fixed_gain, Some(FixedGain { kp: 1.0, kd: 0.0 }));
    assert_eq!(
        refuse("[policies]\nsatellite = \"default\"\nfixed_gain = { kp = 1.0, kd = 2.0 }\n"),
        "scenario key `policies.satellite` = \"default\" is not allowed: policies.fixed_gain \
             flies on the thrusters in place of a satellite policy: drop policies.satellite or \
             set it to \"none\""
    );
    assert_eq!(
        refuse("[policies]\nfixed_gain = { kp = -1.0, kd = 2.0 }\n"),
        "scenario key `policies.fixed_gain.kp` = -1 is not allowed: must be finite and >= 0 \
             [s^-2]"
    );
    assert_eq!(
        refuse("[policies]\nfixed_gain = { kp = 3.0 }\n"),
        "scenario key `policies.fixed_gain` = { kp = 3 } is not allowed: needs both kp \
             [s^-2] and kd [s^-1], e.g. { kp = 10.0, kd = 4.0 }"
    );
    assert!(
        refuse("[policies]\nfixed_gain = { kp = 3.0, kd = 1.0, ki = 2.0 }\n")
            .contains("unknown field `ki`")
    );
}

fn refuse(text: &str) -> String {
    Scenario::from_toml_str(text, "test.toml")
        .unwrap_err()
        .to_string()
}

#[test]
fn defaults_are_the_100_s_deployment() {
    let s = Scenario::default();
    assert_eq!(s.steps, 10_000);
    assert_eq!(s.dt, 0.01);
    assert_eq!(s.controller, Mode::Pd);
    assert_eq!(s.gains, Gains::default());
    assert_eq!(s.settle_time, 10.0);
    assert_eq!(s.initial[12..15], [1.0; 3]);
    assert_eq!(s.initial[15..18], [1.0; 3]);
}

#[test]
fn refusals_name_the_key_the_value_and_what_is_allowed() {
    assert_eq!(
        refuse("dt = -0.01"),
        "scenario key `dt` = -0.01 is not allowed: must be finite and > 0 [s]"
    );
    assert_eq!(
        refuse("duration = 20.005"),
        "scenario key `duration` = 20.005 is not allowed: must be a whole number of control \
             periods dt = 0.01 s (e.g. 20)"
    );
    assert_eq!(
        refuse("duration = nan"),
        "scenario key `duration` = NaN is not allowed: must be finite and > 0 [s]"
    );
    assert_eq!(
        refuse("controller = \"sac\""),
        "scenario key `controller` = \"sac\" is not allowed: must be \"pd\" (PD baseline) or \
             \"none\" (every command zero)"
    );
    assert_eq!(
        refuse("settle_time = 200.0"),
        "scenario key `settle_time` = 200 is not allowed: must be finite and within [0, \
             duration = 100] [s]"
    );
    assert_eq!(
        refuse("[plant]\nm = 0.0"),
        "scenario key `plant.m` = 0 is not allowed: must be > 0 (a physical quantity)"
    );
    assert_eq!(
        refuse("[plant]\nmu = inf"),
        "scenario key `plant.mu` = inf is not allowed: must be finite"
    );
    assert_eq!(
        refuse("[gains]\nkp1 = -7.0"),
        "scenario key `gains.kp1` = -7 is not allowed: must be finite and >= 0 [V/m]"
    );
    assert_eq!(
        refuse("[initial]\nposition_offset = [0.0, 0.0, 0.0, 0.0, 0.0]"),
        "scenario key `initial.position_offset` = [0.0, 0.0, 0.0, 0.0, 0.0] is not allowed: \
             needs exactly 6 values (x1, y1, x2, y2, x3, y3), got 5"
    );
    assert_eq!(
        refuse("[initial]\ntether_length = [1.0, 0.0, 1.0]"),
        "scenario key `initial.tether_length` = [1.0, 0.0, 1.0] is not allowed: every natural \
             length must be > 0 [m]"
    );
    assert_eq!(
        refuse("[initial]\nstart = \"explicit\""),
        "scenario key `initial.position` = (missing) is not allowed: is required with start = \
             \"explicit\" (or use start = \"reference\")"
    );
    assert_eq!(
        refuse("[initial]\nstart = \"random\""),
        "scenario key `initial.start` = \"random\" is not allowed: must be \"reference\" (on \
             the reference at t = 0) or \"explicit\""
    );
    assert_eq!(
        refuse("[model]\nsubsteps = 0"),
        "scenario key `model.substeps` = 0 is not allowed: must be a whole number from 1 to \
             1000 (RK4 steps per control period)"
    );
}

#[test]
fn pass_and_sil_tables_are_read_and_refused_by_name() {
    let s = Scenario::default();
    assert_eq!(s.pass.max_position_error, Some(0.5));
    assert_eq!(s.pass.max_safe_mode_steps, Some(0));
    // The deployment judges its tethers too: a policy that keeps them all slack (peak
    // tension 0 N) or off their length fails, in the built-in default and the shipped file.
    assert_eq!(s.pass.max_tether_length_error, Some(2.0));
    assert_eq!(s.pass.min_peak_tension, Some(0.01));
    let shipped =
        Scenario::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenarios/deployment.toml"))
            .unwrap();
    assert_eq!(shipped.pass, s.pass);
    assert_eq!(s.sil, SilSettings::default());
    assert!(Scenario::from_toml_str("", "t").unwrap().pass.is_empty());
    let s = Scenario::from_toml_str(
        "[pass]\nmax_position_error = 0.5\nmax_missed_commands = 0\n\
             [sil]\nsilent_periods = 3\nsafe_command = \"hold\"\nmax_restarts = 1",
        "t",
    )
    .unwrap();
    assert_eq!(s.pass.max_position_error, Some(0.5));
    assert_eq!(s.pass.max_missed_commands, Some(0));
    assert_eq!(s.pass.max_peak_tension, None);
    assert_eq!(s.sil.silent_periods, 3);
    assert_eq!(s.sil.safe_command, SafeCommand::Hold);
    assert_eq!(s.sil.max_restarts, 1);
    assert_eq!(
        refuse("[pass]\nmax_position_error = -0.5"),
        "scenario key `pass.max_position_error` = -0.5 is not allowed: must be finite and > 0 [m]"
    );
    assert_eq!(
        refuse("[pass]\nmax_missed_commands = -1"),
        "scenario key `pass.max_missed_commands` = -1 is not allowed: must be a whole number \
             from 0 to 9223372036854775807 (control periods)"
    );
    assert_eq!(
        refuse("[sil]\nsafe_command = \"brake\""),
        "scenario key `sil.safe_command` = \"brake\" is not allowed: must be \"zero\" (every \
             voltage and thrust zero) or \"hold\" (the last command)"
    );
    assert_eq!(
        refuse("[sil]\nsilent_periods = 0"),
        "scenario key `sil.silent_periods` = 0 is not allowed: must be a whole number from 1 \
             to 1000000 (control periods without a command before the safe command)"
    );
    assert_eq!(
        refuse("[sil]\nmax_restarts = 1000"),
        "scenario key `sil.max_restarts` = 1000 is not allowed: must be a whole number from 0 \
             to 100 (controller restarts)"
    );
    assert_eq!(
        refuse("[sil]\nlockstep_timeout = 0.0"),
        "scenario key `sil.lockstep_timeout` = 0 is not allowed: must be from 0.1 to 3600 [s]"
    );
    let msg = refuse("[sil]\nrestarts = 2");
    assert!(msg.contains("unknown field `restarts`"), "{msg}");
}

#[test]
fn unknown_keys_and_wrong_types_are_refused_by_name() {
    let msg = refuse("[gains]\nkp11 = 3.0");
    assert!(msg.starts_with("scenario test.toml is not valid:"), "{msg}");
    assert!(msg.contains("unknown field `kp11`"), "{msg}");
    assert!(
        msg.contains("expected one of `kp1`, `kd1`, `kp2`, `kd2`"),
        "{msg}"
    );
    let msg = refuse("durration = 10.0");
    assert!(msg.contains("unknown field `durration`"), "{msg}");
    let msg = refuse("[plant]\nmass = 10.0");
    assert!(msg.contains("unknown field `mass`"), "{msg}");
    let msg = refuse("dt = \"fast\"");
    assert!(msg.contains("invalid type: string \"fast\""), "{msg}");
    assert!(msg.contains("dt"), "{msg}");
}

#[test]
fn offsets_and_replacements_shape_the_initial_state() {
    let s = Scenario::from_toml_str(
            "[initial]\nposition_offset = [0.1, 0.0, 0.0, 0.0, 0.0, -0.2]\ntether_length = [2.0, 2.0, 2.0]",
            "t",
        )
        .unwrap();
    let r = Reference::at(0.0, &ReferenceParams::default()).as_state();
    assert_eq!(s.initial[0], r[0] + 0.1);
    assert_eq!(s.initial[5], r[5] - 0.2);
    assert_eq!(s.initial[12..15], [2.0; 3]);
    assert_eq!(s.initial[15..18], [1.0; 3]);
}

#[test]
fn the_estimator_is_off_by_default_takes_its_noise_from_sensors_and_is_refused_by_name() {
    assert!(Scenario::default().estimator.is_none());
    // Checked even when off.
    assert!(refuse("[estimator]\nposition_noise = \"sensor\"\n").contains("estimator"));
    let on = |text: &str| {
        Scenario::from_toml_str(&format!("[estimator]\nenabled = true\n{text}"), "t")
            .unwrap()
            .estimator
            .unwrap()
    };
    let e = on("");
    let s = e.settings();
    assert_eq!(s.dt, 0.01);
    assert_eq!(s.mass, 50.0);
    assert!((s.ea - 299.9464).abs() < 1e-9);
    assert!((s.orbital_rate - 9.9623616932e-4).abs() < 1e-13);
    assert!((s.motor_time_constant - 0.0819834711).abs() < 1e-10);
    assert_eq!(s.max_thrust, f64::INFINITY);
    assert_eq!([s.position_noise, s.velocity_noise], [0.0, 0.0]);
    assert_eq!(
        s.satellite_disturbance_walk,
        estimator::SATELLITE_DISTURBANCE_WALK
    );
    // "sensors" (or nothing) follows [sensors]; a number is taken as it is; the model
    // follows [plant] unless [estimator.model] says otherwise; the limits [actuators].
    let e = Scenario::from_toml_str(
        "[sensors]\nposition_noise = 0.01\nvelocity_noise = 0.001\n\
             [actuators]\nmax_thrust = 1.0\n[plant]\nm = 45.0\n\
             [estimator]\nenabled = true\nposition_noise = \"sensors\"\nvelocity_noise = 0.002\n\
             length_noise = 0\n[estimator.model]\nE = 1.6e9\n",
        "t",
    )
    .unwrap()
    .estimator
    .unwrap();
    let s = e.settings();
    assert_eq!(
        [s.position_noise, s.velocity_noise, s.length_noise],
        [0.01, 0.002, 0.0]
    );
    assert_eq!((s.mass, s.max_thrust), (45.0, 1.0));
    assert!((s.ea - 1.6e9 * 1.963e-7).abs() < 1e-9);
    assert_eq!(
        refuse("[estimator]\nposition_noise = \"sensor\""),
        "scenario key `estimator.position_noise` = \"sensor\" is not allowed: must be \
             \"sensors\" (the [sensors] value, 0 m) or a standard deviation from 0 to 1000 [m]"
    );
    assert_eq!(
        refuse("[estimator]\nvelocity_noise = -0.1"),
        "scenario key `estimator.velocity_noise` = -0.1 is not allowed: must be \
             \"sensors\" (the [sensors] value, 0 m/s) or a standard deviation from 0 to 1000 \
             [m/s]"
    );
    assert_eq!(
        refuse("[estimator]\nsatellite_disturbance_walk = 0.0"),
        "scenario key `estimator.satellite_disturbance_walk` = 0 is not allowed: must be \
             finite, > 0 and at most 1000 [m/s^3 per sqrt(Hz)]"
    );
    assert_eq!(
        refuse("[estimator]\ntether_accel_noise = nan"),
        "scenario key `estimator.tether_accel_noise` = NaN is not allowed: must be finite, \
             >= 0 and at most 1000 [m/s^2 per sqrt(Hz)]"
    );
    assert_eq!(
        refuse("[estimator.model]\nE = -1.0"),
        "scenario key `estimator.model.E` = -1 is not allowed: must be finite and > 0 [Pa]"
    );
    let msg = refuse("[estimator]\nenable = true");
    assert!(msg.contains("unknown field `enable`"), "{msg}");
    let msg = refuse("[estimator.model]\nomega0 = 0.003");
    assert!(msg.contains("unknown field `omega0`"), "{msg}");
    let msg = refuse("[estimator]\nenabled = \"yes\"");
    assert!(msg.contains("invalid type: string \"yes\""), "{msg}");
}

#[test]
fn each_fault_kind_is_read_and_a_wrong_fault_is_refused_by_name() {
    use plant::faults::FaultKind;
    let s = Scenario::default();
    assert_eq!(s.faults, None);
    assert!(s.fault_detection.is_some(), "the detector is on by default");
    let fault = |text: &str| {
        Scenario::from_toml_str(
            &format!("[actuators]\nmax_thrust = 1.0\n[faults]\n{text}"),
            "t",
        )
        .unwrap()
        .faults
        .unwrap()
    };
    let f = fault("kind = \"thruster_stuck\"\naxis = 5\ntime = 40.0\nvalue = -0.5\n");
    assert_eq!(
        f.kind,
        FaultKind::ThrusterStuck {
            axis: 5,
            value: -0.5
        }
    );
    assert_eq!(f.time, 40.0);
    let f = fault("kind = \"thruster_lost\"\naxis = 0\ntime = 0.0\n");
    assert_eq!(f.kind, FaultKind::ThrusterLost { axis: 0 });
    let f = fault("kind = \"reel_torque\"\naxis = 2\ntime = 10.0\nfraction = 0.4\n");
    assert_eq!(
        f.kind,
        FaultKind::ReelTorque {
            reel: 2,
            fraction: 0.4
        }
    );
    let f = fault("kind = \"length_sensor_freeze\"\naxis = 1\ntime = 99.99\n");
    assert_eq!(f.kind, FaultKind::LengthSensorFrozen { tether: 1 });
    let f = fault("kind = \"reel_jam\"\naxis = 2\ntime = 30.0\n");
    assert_eq!(f.kind, FaultKind::ReelJam { reel: 2 });
    assert_eq!(
        Scenario::from_toml_str("[faults]\nkind = \"none\"\n", "t")
            .unwrap()
            .faults,
        None
    );
    assert!(
        Scenario::from_toml_str("[fault_detection]\nenabled = false\n", "t")
            .unwrap()
            .fault_detection
            .is_none()
    );
    assert_eq!(
        refuse("[faults]\nkind = \"thruster_jammed\"\naxis = 0\ntime = 1.0\n"),
        "scenario key `faults.kind` = \"thruster_jammed\" is not allowed: must be \"none\" \
             or one of \"thruster_stuck\", \"thruster_lost\", \"reel_torque\", \
             \"length_sensor_freeze\", \"reel_jam\""
    );
    assert_eq!(
        refuse("[faults]\nkind = \"thruster_lost\"\naxis = 6\ntime = 1.0\n"),
        "scenario key `faults.axis` = 6 is not allowed: is out of range for kind \
             \"thruster_lost\": a thrust axis 0..5: ux1, uy1, ux2, uy2, ux3, uy3"
    );
    assert_eq!(
        refuse("[faults]\nkind = \"reel_torque\"\naxis = 3\ntime = 1.0\nfraction = 0.5\n"),
        "scenario key `faults.axis` = 3 is not allowed: is out of range for kind \
             \"reel_torque\": a reel or tether 0..2: l12, l23, l13"
    );
    assert_eq!(
        refuse("[faults]\nkind = \"reel_torque\"\naxis = 0\ntime = 1.0\nfraction = 1.0\n"),
        "scenario key `faults.fraction` = 1 is not allowed: must be within [0, 1): the share \
             of the torque constant lost"
    );
    assert!(
        refuse("[faults]\nkind = \"reel_torque\"\naxis = 0\ntime = 1.0\nfraction = -0.1\n")
            .contains("must be within [0, 1)")
    );
    assert_eq!(
        refuse(
            "duration = 20.0\n[faults]\nkind = \"length_sensor_freeze\"\naxis = 0\ntime = 20.0\n"
        ),
        "scenario key `faults.time` = 20 is not allowed: must be within [0, duration = 20) \
             [s]: a fault past the run never happens"
    );
    assert!(refuse("[faults]\nkind = \"thruster_lost\"\naxis = 0\n")
        .contains("`faults.time` = (missing)"));
    assert_eq!(
        refuse("[faults]\nkind = \"thruster_lost\"\naxis = 0\ntime = 1.0\nvalue = 0.3\n"),
        "scenario key `faults.value` = (set) is not allowed: applies to kind \
             \"thruster_stuck\" only, not \"thruster_lost\""
    );
    assert!(refuse("[actuators]\nmax_thrust = 1.0\n[faults]\nkind = \"thruster_stuck\"\naxis = 0\ntime = 1.0\nvalue = 1.5\n")
            .contains("within the thrust limit +-1"));
    assert!(refuse("[faults]\naxis = 0\n").contains("needs faults.kind"));
    assert!(refuse("[faults]\nkind = \"thruster_lost\"\nthruster = 0\n")
        .contains("unknown field `thruster`"));
}

#[test]
fn the_lost_thrust_reallocation_is_on_by_default_set_by_name_and_refused_out_of_range() {
    use controller::core::reallocation::Reallocation;
    let on = |text: &str| {
        Scenario::from_toml_str(text, "t")
            .unwrap()
            .fault_detection
            .unwrap()
            .reallocation
    };
    assert_eq!(on(""), Reallocation::DEFAULT);
    assert_eq!(
        on("[fault_detection]\nreallocation_gain = 0.5\nreallocation_max_shift = 0.8\n"),
        Reallocation {
            gain: 0.5,
            max_shift: 0.8
        }
    );
    assert!(!on("[fault_detection]\nreallocation_gain = 0.0\n").is_on());
    assert_eq!(
        refuse("[fault_detection]\nreallocation_gain = 1.5\n"),
        "scenario key `fault_detection.reallocation_gain` = 1.5 is not allowed: must be within \
         [0, 1] (0: a lost thruster's command is not asked of the tethers)"
    );
    assert_eq!(
        refuse("[fault_detection]\nreallocation_max_shift = -0.1\n"),
        "scenario key `fault_detection.reallocation_max_shift` = -0.1 is not allowed: must be \
         within [0, 2] m"
    );
    assert_eq!(
        refuse("[fault_detection]\nenabled = false\nreallocation_gain = 0.2\n"),
        "scenario key `fault_detection.reallocation_gain` = (set) is not allowed: acts on a \
         detection: it needs the detector (drop it, or enabled = true)"
    );
}

#[test]
fn sensors_and_actuators_are_off_by_default_and_their_refusals_name_the_key() {
    let s = Scenario::default();
    assert!(s.sensors.is_off());
    assert!(s.actuators.is_none());
    let s = Scenario::from_toml_str(
        "[sensors]\nposition_noise = 0.01\nlength_rate_noise = 0.001\nseed = 9\n\
             [actuators]\nmax_thrust = 1.0\n",
        "t",
    )
    .unwrap();
    assert_eq!(s.sensors.position_noise, 0.01);
    assert_eq!(s.sensors.velocity_noise, 0.0);
    assert_eq!(s.sensors.length_rate_noise, 0.001);
    assert_eq!(s.sensors.seed, 9);
    assert_eq!(s.actuators.max_thrust, Some(1.0));
    assert_eq!(s.actuators.max_voltage, None);
    assert_eq!(
        refuse("[sensors]\nvelocity_noise = -0.1"),
        "scenario key `sensors.velocity_noise` = -0.1 is not allowed: must be finite and >= 0 \
             [m/s, a standard deviation]"
    );
    assert_eq!(
        refuse("[sensors]\nseed = -3"),
        "scenario key `sensors.seed` = -3 is not allowed: must be a whole number >= 0 (the \
             seed of the noise streams)"
    );
    assert_eq!(
        refuse("[actuators]\nmax_thrust = 0.0"),
        "scenario key `actuators.max_thrust` = 0 is not allowed: must be finite and > 0 \
             [m/s^2 per axis]"
    );
    assert!(refuse("[actuators]\nmax_force = 1.0").contains("unknown field `max_force`"));
}

#[test]
fn a_duration_past_the_step_limit_is_refused_with_the_limit_in_periods_and_seconds() {
    // sil's --duration and the scenario's key give the same limit, at the scenario's dt.
    let s = Scenario::from_toml_str("dt = 0.01\n", "t.toml").unwrap();
    let e = s.with_duration(200_000.0).unwrap_err().to_string();
    assert!(
        e.contains("--duration 200000 is not allowed")
            && e.contains("must be at most 10000000 control periods, 100000 s at dt = 0.01 s"),
        "{e}"
    );
    assert!(s.with_duration(100_000.0).is_ok());
    let e = refuse("dt = 0.02\nduration = 250000.0\n");
    assert!(
        e.contains("must be at most 10000000 control periods, 200000 s at dt = 0.02 s"),
        "{e}"
    );
}
