//! The navigation filter (`[estimator]`) as `plant-sim simulate` and campaigns fly it: off, it
//! changes nothing; on with a zero noise model, its estimate is the measurement; on a noisy
//! run it is closer to the truth than the measurement by the factors pinned here; the trace
//! and the report carry it; a campaign's samples keep the nominal plant in the filter.
use campaign::spec::Spec;
use controller::Controller;
use msgs::State;
use plant_sim::closed_loop::runner::{report_of, run_in_process, Recorder};
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::closed_loop::sensors::Sensors;
use plant_sim::closed_loop::trace::{TraceFile, ESTIMATE_COLUMNS, EXTRA_COLUMNS, REQUIRED_COLUMNS};

fn scenario(text: &str) -> Scenario {
    Scenario::from_toml_str(text, "t.toml").unwrap()
}

fn trace_of(s: &Scenario) -> Vec<u8> {
    let mut c = Controller::new(s.controller_config());
    let mut rec = Recorder::new(s, Some(Vec::new()), 1).unwrap();
    run_in_process(s, &mut c, &mut rec).unwrap();
    rec.finish().unwrap().1.unwrap()
}

fn read(bytes: &[u8], name: &str) -> TraceFile {
    let dir = std::env::temp_dir().join(format!("ttfs-estimator-{name}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join("trace.csv");
    std::fs::write(&p, bytes).unwrap();
    let t = TraceFile::read(&p).unwrap();
    std::fs::remove_dir_all(&dir).unwrap();
    t
}

const STATE: [&str; 18] = [
    "x1", "y1", "x2", "y2", "x3", "y3", "vx1", "vy1", "vx2", "vy2", "vx3", "vy3", "l12", "l23",
    "l13", "l12dot", "l23dot", "l13dot",
];

const NOISY: &str = "[sensors]\nposition_noise = 0.01\nvelocity_noise = 0.001\n\
                     length_noise = 0.005\nlength_rate_noise = 0.001\nseed = 3\n";

#[test]
fn with_the_filter_off_every_estimator_key_set_flies_todays_run_bit_for_bit() {
    // [estimator.model] is also the fault detector's nominal model (a model 20 % off its
    // plant is what the detector is there to notice), so the detector is off here.
    let keys =
        "[estimator]\nenabled = false\nposition_noise = 0.02\nvelocity_noise = \"sensors\"\n\
                satellite_accel_noise = 0.5\ntether_disturbance_walk = 2.0\n\
                [estimator.model]\nm = 60.0\nE = 1e9\n\
                [fault_detection]\nenabled = false\n";
    for base in ["duration = 20.0\n", &format!("duration = 20.0\n{NOISY}")] {
        let plain = scenario(base);
        let off = scenario(&format!("{base}{keys}"));
        assert!(off.estimator.is_none());
        let (a, b) = (trace_of(&plain), trace_of(&off));
        assert!(a == b, "the trace changed with the filter off");
        assert_eq!(report_of(&plain).unwrap(), report_of(&off).unwrap());
        let header = read(&a, "off").header;
        assert_eq!(header.len(), REQUIRED_COLUMNS.len() + EXTRA_COLUMNS.len());
        let json = serde_json::to_value(report_of(&off).unwrap()).unwrap();
        assert!(json.get("estimation").is_none(), "report.json unchanged");
    }
}

#[test]
fn with_a_zero_noise_model_the_estimate_is_the_measurement_and_the_run_flies_as_today() {
    // No sensor noise: the measurement is the truth, and the run flies as without the filter
    // up to rounding.
    let base = "duration = 100.0\n";
    let on = scenario(&format!("{base}[estimator]\nenabled = true\n"));
    assert_eq!(on.estimator.unwrap().settings().position_noise, 0.0);
    let t = read(&trace_of(&on), "zero");
    let expected: Vec<String> = REQUIRED_COLUMNS
        .iter()
        .chain(EXTRA_COLUMNS.iter())
        .chain(ESTIMATE_COLUMNS.iter())
        .map(|c| c.to_string())
        .collect();
    assert_eq!(t.header, expected, "the estimate columns follow the others");
    let mut worst: f64 = 0.0;
    for (col, est) in STATE.iter().zip(ESTIMATE_COLUMNS) {
        for (a, b) in t.numbers(col).iter().zip(t.numbers(est)) {
            worst = worst.max((a - b).abs());
        }
    }
    assert!(worst <= 1e-12, "estimate - measurement up to {worst:e}");
    let (with, without) = (report_of(&on).unwrap(), report_of(&scenario(base)).unwrap());
    assert!((with.position_error.ss_max_abs - without.position_error.ss_max_abs).abs() < 1e-9);
    assert!(
        (with.tether_length_error.ss_max_abs - without.tether_length_error.ss_max_abs).abs() < 1e-9
    );
    assert!((with.isv - without.isv).abs() < 1e-9 * without.isv);
    let e = with.estimation.unwrap();
    assert_eq!(e.steps, 10_001);
    assert!(
        e.position.max <= 1e-12 && e.reel_speed.max <= 1e-12,
        "{e:?}"
    );

    // With sensor noise and a zero noise model, the estimate is the noisy measurement.
    let s = scenario(&format!(
        "duration = 20.0\n{NOISY}[estimator]\nenabled = true\nposition_noise = 0\n\
         velocity_noise = 0\nlength_noise = 0.0\nlength_rate_noise = 0.0\n"
    ));
    let t = read(&trace_of(&s), "zero-noisy");
    let mut sensors = Sensors::new(s.sensors);
    let cols: Vec<Vec<f64>> = STATE.iter().map(|c| t.numbers(c)).collect();
    let ests: Vec<Vec<f64>> = ESTIMATE_COLUMNS.iter().map(|c| t.numbers(c)).collect();
    let steps = t.numbers("step");
    let mut worst: f64 = 0.0;
    for (r, k) in steps.iter().enumerate() {
        let mut y = [0.0; 18];
        for (i, v) in y.iter_mut().enumerate() {
            *v = cols[i][r];
        }
        let measured = sensors.observe(&State::new(*k as u64, s.time_of(*k as u64), y));
        for (m, est) in measured.y.iter().zip(&ests) {
            worst = worst.max((m - est[r]).abs());
        }
    }
    assert!(
        worst <= 1e-12,
        "estimate - noisy measurement up to {worst:e}"
    );
}

#[test]
fn on_a_noisy_run_the_estimate_beats_the_measurement_by_the_stated_factors() {
    // 1 cm / 1 mm/s on the satellites, 5 mm / 1 mm/s on the tethers, the filter told so.
    let s = scenario(&format!(
        "duration = 100.0\n{NOISY}[actuators]\nmax_thrust = 1.0\n[estimator]\nenabled = true\n"
    ));
    let r = report_of(&s).unwrap();
    let e = r.estimation.unwrap();
    // Measured (PD, this seed): position 22x, velocity 2.1x, length 20x, reel speed 1.6x
    // below the raw RMS; pinned with margin.
    for (name, g, factor) in [
        ("position", e.position, 10.0),
        ("velocity", e.velocity, 1.6),
        ("length", e.length, 10.0),
        ("reel speed", e.reel_speed, 1.3),
    ] {
        assert!(
            g.rms * factor <= g.raw_rms,
            "{name}: estimate RMS {:e} against raw {:e}: not {factor}x better",
            g.rms,
            g.raw_rms
        );
        assert!(g.max < g.raw_max, "{name}: {g:?}");
    }
    assert!((e.position.raw_rms - 0.01).abs() < 5e-4, "{e:?}");
}

#[test]
fn a_campaign_sample_keeps_the_nominal_plant_in_the_filter_while_the_plant_is_dispersed() {
    let dir = std::env::temp_dir().join(format!("ttfs-estimator-spec-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(
        dir.join("base.toml"),
        "name = \"base\"\nduration = 1.0\nsettle_time = 0.5\n[plant]\nm = 52.0\n\
         [estimator]\nenabled = true\n",
    )
    .unwrap();
    std::fs::write(
        dir.join("spec.toml"),
        "scenario = \"base.toml\"\nsamples = 3\nseed = 1\n[dispersion]\n\
         \"plant.m\" = { uniform = [45.0, 55.0] }\n\"plant.ke\" = { uniform = [0.26, 0.29] }\n\
         \"sensors.position_noise\" = { uniform = [0.001, 0.01] }\n\
         \"estimator.satellite_disturbance_walk\" = { uniform = [0.01, 0.1] }\n\
         [arms]\npd = { pd_only = true }\n",
    )
    .unwrap();
    let spec = Spec::load(&dir.join("spec.toml")).unwrap();
    for k in 0..3 {
        let sample = spec.sample(k).unwrap();
        let s = &sample.scenario;
        let e = s.estimator.unwrap();
        let set = e.settings();
        assert_ne!(s.params.m, 52.0);
        assert_eq!(set.mass, 52.0, "the filter keeps the base's mass");
        let tm = 0.062 * 0.1 / (0.275 * 0.275);
        assert!(
            (set.motor_time_constant - tm).abs() < 1e-15,
            "and the base's ke"
        );
        // The noise model follows the sample's sensors ("sensors" by default), and a
        // dispersed estimator key reaches the filter.
        assert_eq!(set.position_noise, s.sensors.position_noise);
        assert!((0.01..=0.1).contains(&set.satellite_disturbance_walk));
        assert!(sample.toml.contains("[estimator.model]"), "{}", sample.toml);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
