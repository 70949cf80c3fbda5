//! The navigation filter against its model, its settings and the plant's noise.
use msgs::estimator::EstimatorSettings;

use super::gains::*;
use super::*;

/// The deployment's nominal settings with the given measurement noise.
fn settings(noise: [Real; 4]) -> EstimatorSettings {
    let tm = 0.062 * 0.1 / (0.275 * 0.275);
    EstimatorSettings {
        dt: 0.01,
        mass: 50.0,
        ea: 1.528e9 * 1.963e-7,
        orbital_rate: (3.98603e14_f64 / (7378e3_f64 * 7378e3 * 7378e3)).sqrt(),
        motor_time_constant: tm,
        voltage_gain: 0.05 / (tm * 0.275),
        max_thrust: Real::INFINITY,
        max_voltage: Real::INFINITY,
        position_noise: noise[0],
        velocity_noise: noise[1],
        length_noise: noise[2],
        length_rate_noise: noise[3],
        satellite_accel_noise: 0.001,
        satellite_disturbance_walk: 0.03,
        tether_accel_noise: 0.001,
        tether_disturbance_walk: 0.3,
    }
}

#[test]
fn the_transition_integrates_a_held_acceleration_exactly() {
    // With alpha = 0: q moves by qdot dt + w dt^2 / 2.
    let f = transition(0.0, 0.01);
    assert_eq!(f[0], [1.0, 0.01, 0.5 * 0.01 * 0.01]);
    // With alpha > 0, against a fine Euler integration of qddot = -alpha qdot + w.
    let (alpha, dt, w) = (12.2, 0.01, 3.0);
    let [p1, p2, e] = phi(alpha, dt);
    let (mut q, mut v) = (0.0, 1.0);
    let n = 100_000;
    let h = dt / n as Real;
    for _ in 0..n {
        let a = -alpha * v + w;
        q += v * h + 0.5 * a * h * h;
        v += a * h;
    }
    assert!((q - (p1 * 1.0 + p2 * w)).abs() < 1e-8, "q {q}");
    assert!((v - (e * 1.0 + p1 * w)).abs() < 1e-6, "v {v}");
}

#[test]
fn the_process_noise_of_a_double_integrator_matches_its_closed_form() {
    let (dt, qa, qb) = (0.01, 2.0, 3.0);
    let q = process_noise(0.0, dt, qa, qb);
    let exact: M3 = [
        [
            qa * dt.powi(3) / 3.0 + qb * dt.powi(5) / 20.0,
            qa * dt.powi(2) / 2.0 + qb * dt.powi(4) / 8.0,
            qb * dt.powi(3) / 6.0,
        ],
        [
            qa * dt.powi(2) / 2.0 + qb * dt.powi(4) / 8.0,
            qa * dt + qb * dt.powi(3) / 3.0,
            qb * dt.powi(2) / 2.0,
        ],
        [qb * dt.powi(3) / 6.0, qb * dt.powi(2) / 2.0, qb * dt],
    ];
    for i in 0..3 {
        for j in 0..3 {
            assert!(
                (q[i][j] - exact[i][j]).abs() <= 1e-12 * exact[i][j].abs(),
                "Q[{i}][{j}] {} vs {}",
                q[i][j],
                exact[i][j]
            );
        }
    }
}

#[test]
fn with_exact_measurements_the_gain_takes_the_measurement() {
    let c = EstimatorConfig::new(settings([0.0; 4])).unwrap();
    for g in [c.satellite(), c.tether()] {
        assert!((g.gain[0][0] - 1.0).abs() < 1e-12, "{:?}", g.gain);
        assert!(g.gain[0][1].abs() < 1e-12, "{:?}", g.gain);
        assert!(g.gain[1][0].abs() < 1e-12, "{:?}", g.gain);
        assert!((g.gain[1][1] - 1.0).abs() < 1e-12, "{:?}", g.gain);
    }
}

#[test]
fn noisier_measurements_get_smaller_gains_and_the_steady_state_is_a_fixed_point() {
    let quiet = EstimatorConfig::new(settings([0.001, 1e-4, 0.001, 1e-4])).unwrap();
    let noisy = EstimatorConfig::new(settings([0.01, 1e-3, 0.01, 1e-3])).unwrap();
    assert!(noisy.satellite().gain[0][0] < quiet.satellite().gain[0][0]);
    assert!(noisy.tether().gain[1][1] < quiet.tether().gain[1][1]);
    // The estimate is better than one measurement.
    let g = noisy.satellite();
    assert!(g.sd[0] < 0.01 && g.sd[1] < 1e-3, "{:?}", g.sd);
}

#[test]
fn bad_settings_are_refused_by_name() {
    let mut s = settings([0.0; 4]);
    s.mass = -50.0;
    assert_eq!(
        EstimatorConfig::new(s).unwrap_err().to_string(),
        "estimator setting `mass` = -50 is not allowed: must be finite and > 0 [kg]"
    );
    let mut s = settings([0.0; 4]);
    s.velocity_noise = Real::NAN;
    assert_eq!(
        EstimatorConfig::new(s).unwrap_err().to_string(),
        "estimator setting `velocity_noise` = NaN is not allowed: must be finite and >= 0 \
         [m/s, a standard deviation]"
    );
    let mut s = settings([0.0; 4]);
    s.max_thrust = 0.0;
    assert_eq!(
        EstimatorConfig::new(s).unwrap_err().to_string(),
        "estimator setting `max_thrust` = 0 is not allowed: must be > 0 (inf: no limit)"
    );
    let mut s = settings([0.0; 4]);
    s.tether_disturbance_walk = 0.0;
    assert!(EstimatorConfig::new(s)
        .unwrap_err()
        .to_string()
        .starts_with("estimator setting `tether_disturbance_walk` = 0"));
}

#[test]
fn the_same_step_twice_is_corrected_once_and_a_long_gap_starts_again() {
    let c = EstimatorConfig::new(settings([0.01, 1e-3, 0.01, 1e-3])).unwrap();
    let mut f = Estimator::new(c);
    let mut y = [0.0; msgs::STATE_DIM];
    y[12..15].copy_from_slice(&[1.0; 3]);
    let z0 = State::new(0, 0.0, y);
    assert_eq!(f.update(&z0).y, y);
    let mut y1 = y;
    y1[0] += 0.01;
    let z1 = State::new(1, 0.01, y1);
    let e1 = *f.update(&z1);
    assert_eq!(*f.update(&z1), e1);
    assert_eq!(f.starts(), 1);
    let far = State::new(1 + MAX_GAP + 1, 1.0, y1);
    assert_eq!(f.update(&far).y, y1);
    assert_eq!(f.starts(), 2);
    let back = State::new(5, 0.05, y);
    assert_eq!(f.update(&back).y, y);
    assert_eq!(f.starts(), 3);
}
