//! `[sensors]` and `[actuators]`: the controller sees a noisy state, the plant clips commands,
//! the trace and the report keep the truth and the applied command.
use controller::Controller;
use plant_sim::closed_loop::runner::{report_of, run_in_process, Recorder};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::trace::TraceFile;

fn scenario(extra: &str) -> Scenario {
    Scenario::from_toml_str(&format!("duration = 20.0\n{extra}"), "t.toml").unwrap()
}

fn trace_of(s: &Scenario) -> Vec<u8> {
    let mut c = Controller::new(s.controller_config());
    let mut rec = Recorder::new(s, Some(Vec::new()), 1).unwrap();
    run_in_process(s, &mut c, &mut rec).unwrap();
    rec.finish().unwrap().1.unwrap()
}

#[test]
fn explicit_zero_noise_and_no_limits_fly_todays_run_bit_for_bit() {
    let plain = scenario("");
    let zero = scenario(
        "[sensors]\nposition_noise = 0.0\nvelocity_noise = 0.0\nlength_noise = 0.0\n\
         length_rate_noise = 0.0\nseed = 5\n",
    );
    assert_eq!(trace_of(&plain), trace_of(&zero));
    assert_eq!(report_of(&plain).unwrap().clipped_commands, 0);
}

#[test]
fn noise_is_seeded_and_deterministic_and_the_trace_keeps_the_true_state() {
    let noisy = "[sensors]\nposition_noise = 0.01\nvelocity_noise = 0.001\nseed = 3\n";
    let a = scenario(noisy);
    let t1 = trace_of(&a);
    assert_eq!(t1, trace_of(&a), "the same seed flies the same run");
    let other = scenario(&noisy.replace("seed = 3", "seed = 4"));
    assert_ne!(t1, trace_of(&other), "another seed, other noise");
    let plain = trace_of(&scenario(""));
    assert_ne!(t1, plain, "the controller reacts to the noise");
    // Step 0 is the true initial state (on the reference), not a noisy reading.
    let dir = std::env::temp_dir().join(format!("ttfs-settings-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let (p, q) = (dir.join("noisy.csv"), dir.join("plain.csv"));
    std::fs::write(&p, &t1).unwrap();
    std::fs::write(&q, &plain).unwrap();
    let (n, c) = (TraceFile::read(&p).unwrap(), TraceFile::read(&q).unwrap());
    for col in ["x1", "y1", "vx1", "l12", "l12dot"] {
        assert_eq!(n.text(col)[0], c.text(col)[0], "{col} at t = 0");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn the_plant_clips_thrust_and_voltage_and_counts_the_clipped_commands() {
    let free = report_of(&scenario("")).unwrap();
    assert!(
        free.peak_thrust > 0.3 && free.peak_voltage > 5.0,
        "{free:?}"
    );
    let limited = report_of(&scenario(
        "[actuators]\nmax_thrust = 0.3\nmax_voltage = 5.0\n",
    ))
    .unwrap();
    assert!(limited.peak_thrust <= 0.3, "{}", limited.peak_thrust);
    assert!(limited.peak_voltage <= 5.0, "{}", limited.peak_voltage);
    assert!(limited.clipped_commands > 0);
    assert!(limited.clipped_commands < limited.samples);
}
