//! Physics tests of the plant: each one fails if an equation of docs/model.md is implemented wrong.
use controller::{Reference, ReferenceParams};
use msgs::{STATE_DIM, TETHER_ENDS};
use plant_sim::closed_loop::runner::report_of;
use plant_sim::closed_loop::scenario::Scenario;
use plant_sim::plant::dynamics::{Input, Plant, Switches};
use plant_sim::plant::integrate::rk4_step;
use plant_sim::plant::params::Params;

/// Orbit terms, both disturbances and control off: only the tethers act.
fn isolated_plant() -> Plant {
    Plant::new(
        Params::default(),
        Switches {
            satellite_disturbance: false,
            reel_disturbance: false,
            delta_sign: 1.0,
            orbit_terms: false,
        },
    )
}

/// A spinning triangle of natural side `l`, its satellites placed `stretch` further apart
/// than the tethers allow (taut), reels at rest.
fn spinning_taut_triangle(l: f64, stretch: f64, spin: f64) -> [f64; STATE_DIM] {
    let p = ReferenceParams {
        l0: l * (1.0 + stretch),
        a: 0.0,
        omega0: spin,
    };
    let mut y = Reference::at(0.0, &p).as_state();
    y[12..15].copy_from_slice(&[l; 3]);
    y[15..18].copy_from_slice(&[0.0; 3]);
    y
}

fn run(
    plant: &Plant,
    y0: [f64; STATE_DIM],
    dt: f64,
    substeps: u32,
    steps: u64,
) -> [f64; STATE_DIM] {
    let mut y = y0;
    for k in 0..steps {
        y = rk4_step(plant, k as f64 * dt, dt, substeps, &y, &Input::default());
    }
    y
}

fn dist(y: &[f64; STATE_DIM], a: usize, b: usize) -> f64 {
    ((y[2 * a] - y[2 * b]).powi(2) + (y[2 * a + 1] - y[2 * b + 1]).powi(2)).sqrt()
}

fn mechanical_energy(plant: &Plant, y: &[f64; STATE_DIM]) -> f64 {
    let m = plant.params.m;
    let kinetic: f64 = (0..3)
        .map(|i| 0.5 * m * (y[6 + 2 * i].powi(2) + y[7 + 2 * i].powi(2)))
        .sum();
    let elastic: f64 = TETHER_ENDS
        .iter()
        .enumerate()
        .map(|(j, &(a, b))| {
            let (d, l) = (dist(y, a, b), y[12 + j]);
            if d > l {
                0.5 * plant.ea / l * (d - l).powi(2)
            } else {
                0.0
            }
        })
        .sum();
    kinetic + elastic
}

#[test]
fn tension_is_zero_on_the_reference_and_on_a_slack_tether() {
    let plant = Plant::new(Params::default(), Switches::default());
    for &t in &[0.0, 10.0, 55.5, 100.0] {
        let y = Reference::at(t, &ReferenceParams::default()).as_state();
        let tension = plant.tensions(&y);
        // Every side equals l_d to rounding: at most a few ulps of stretch.
        assert!(tension.iter().all(|&x| x < 1e-9), "t={t}: {tension:?}");
    }
    // Satellites 1 and 2 closer than the tether's natural length: slack, no force at all.
    assert_eq!(plant.tension_on([0.0, 0.0], [0.5, 0.0], 1.0), [0.0, 0.0]);
    assert_eq!(plant.tension_on([0.0, 0.0], [0.0, 0.0], 1.0), [0.0, 0.0]);
    // Stretched by 1 cm at l = 1 m: EA * 0.01 / 1 = 2.999464 N, pulling i towards j.
    let f = plant.tension_on([0.0, 0.0], [1.01, 0.0], 1.0);
    assert!(
        (f[0] - 299.9464 * 0.01).abs() < 1e-9 && f[1] == 0.0,
        "{f:?}"
    );
}

#[test]
fn tension_forces_are_equal_and_opposite_so_momentum_is_conserved() {
    let plant = isolated_plant();
    // Taut, spinning, and drifting as a whole: tethers vibrate, momentum must stay put.
    let mut y0 = spinning_taut_triangle(10.0, 0.01, 0.3);
    for i in 0..3 {
        y0[6 + 2 * i] += 0.2;
        y0[7 + 2 * i] -= 0.1;
    }
    y0[6] += 0.05; // an asymmetric kick so the three tensions differ
    let momentum = |y: &[f64; STATE_DIM]| {
        let px: f64 = (0..3).map(|i| y[6 + 2 * i]).sum();
        let py: f64 = (0..3).map(|i| y[7 + 2 * i]).sum();
        [px, py]
    };
    let p0 = momentum(&y0);
    let y = run(&plant, y0, 0.01, 1, 2000);
    assert!(
        plant.tensions(&y).iter().any(|&t| t > 0.1),
        "the case must stay taut"
    );
    let p = momentum(&y);
    assert!(
        (p[0] - p0[0]).abs() < 1e-12 && (p[1] - p0[1]).abs() < 1e-12,
        "{p0:?} -> {p:?}"
    );
}

#[test]
fn mechanical_energy_of_a_spinning_taut_triangle_is_conserved() {
    let plant = isolated_plant();
    let y0 = spinning_taut_triangle(10.0, 0.005, 0.5);
    let e0 = mechanical_energy(&plant, &y0);
    let mut y = y0;
    let mut worst: f64 = 0.0;
    for k in 0..2000 {
        y = rk4_step(&plant, k as f64 * 0.01, 0.01, 1, &y, &Input::default());
        worst = worst.max((mechanical_energy(&plant, &y) - e0).abs() / e0);
    }
    assert!(
        plant.tensions(&y).iter().all(|&t| t > 0.0),
        "the case must stay taut"
    );
    assert!(worst < 1e-7, "relative energy drift {worst:e}");
    // Reels at rest with zero voltage and no disturbance stay at rest.
    assert_eq!(y[12..18], y0[12..18]);
}

#[test]
fn halving_dt_shrinks_the_rk4_error_about_16_times() {
    let plant = isolated_plant();
    let y0 = spinning_taut_triangle(2.0, 0.01, 0.5);
    let (dt, steps) = (0.02, 100); // 2 s
    let truth = run(&plant, y0, dt, 64, steps);
    let err = |substeps: u32| {
        let y = run(&plant, y0, dt, substeps, steps);
        (0..12).map(|k| (y[k] - truth[k]).abs()).fold(0.0, f64::max)
    };
    let (e1, e2, e4) = (err(1), err(2), err(4));
    for (ratio, what) in [(e1 / e2, "dt -> dt/2"), (e2 / e4, "dt/2 -> dt/4")] {
        assert!(
            (12.0..20.0).contains(&ratio),
            "{what}: error ratio {ratio} ({e1:e}, {e2:e}, {e4:e})"
        );
    }
}

/// Closed-form Hill-Clohessy-Wiltshire motion in docs/model.md's frame (x against the velocity,
/// y radially out): xdd = 2n ydot, ydd = -2n xdot + 3n^2 y.
fn hcw(n: f64, t: f64, r0: [f64; 2], v0: [f64; 2]) -> [f64; 2] {
    let c = v0[0] - 2.0 * n * r0[1];
    let a = r0[1] + 2.0 * c / n;
    let b = v0[1] / n;
    let (s, co) = (n * t).sin_cos();
    let y = a * co + b * s - 2.0 * c / n;
    let x = r0[0] + 2.0 * a * s - 2.0 * b * (co - 1.0) - 3.0 * c * t;
    [x, y]
}

#[test]
fn small_open_loop_offsets_follow_hill_clohessy_wiltshire() {
    let plant = Plant::new(
        Params::default(),
        Switches {
            satellite_disturbance: false,
            reel_disturbance: false,
            delta_sign: 1.0,
            orbit_terms: true,
        },
    );
    let n = plant.n;
    // Three satellites a few metres about the centroid on long (slack) tethers.
    let r0 = [[1.0, 0.5], [-2.0, 1.0], [0.5, -1.5]];
    let v0 = [[0.001, -0.002], [0.0, 0.003], [-0.002, 0.0]];
    let mut y = [0.0; STATE_DIM];
    for i in 0..3 {
        y[2 * i..2 * i + 2].copy_from_slice(&r0[i]);
        y[6 + 2 * i..8 + 2 * i].copy_from_slice(&v0[i]);
    }
    y[12..15].copy_from_slice(&[100.0; 3]);
    let (dt, steps) = (0.5, 4000); // 2000 s, a third of an orbit
    let y = run(&plant, y, dt, 1, steps);
    assert_eq!(plant.tensions(&y), [0.0; 3], "tethers must stay slack");
    let t = dt * steps as f64;
    for i in 0..3 {
        let expect = hcw(n, t, r0[i], v0[i]);
        let got = [y[2 * i], y[2 * i + 1]];
        // Nonlinear terms are O(r/R) ~ 1e-6 of the motion here; the drift is metres.
        for k in 0..2 {
            assert!(
                (got[k] - expect[k]).abs() < 1e-3,
                "satellite {i} axis {k}: {got:?} vs HCW {expect:?}"
            );
        }
    }
}

#[test]
fn the_default_pd_run_reproduces_model_md_baseline_figures() {
    let report = report_of(&Scenario::default()).unwrap();
    let e = report.tether_length_error;
    // docs/model.md, "Reported figures": tether length error about -0.82..0 m; ISV about
    // 14 m^2/s^3; position ~0.4 m.
    assert!((-0.83..=-0.80).contains(&e.min), "{e:?}");
    assert!((-1e-9..=1e-3).contains(&e.max), "{e:?}");
    assert!((13.5..=14.5).contains(&report.isv), "ISV {}", report.isv);
    let p = report.position_error;
    assert!((0.35..=0.45).contains(&p.max_abs), "{p:?}");
    // The ramp lag a ke / (Dr kp1) = 0.786 m holds in steady state.
    assert!((-0.83..=-0.74).contains(&e.ss_max), "{e:?}");
    assert_eq!(report.samples, 10_001);
}

#[test]
fn the_same_scenario_gives_bit_identical_results() {
    let s = Scenario::default();
    let a = report_of(&s).unwrap();
    let b = report_of(&s).unwrap();
    assert_eq!(
        serde_json::to_string(&a).unwrap(),
        serde_json::to_string(&b).unwrap()
    );
}

/// A plant placed at step k in the state a full run held there (`Simulation::restart_at`,
/// what a training episode from a random instant uses) flies on bit for bit like the full
/// run: the disturbances see absolute time t_k, not the time since the restart.
#[test]
fn a_simulation_restarted_at_step_k_continues_the_full_run_exactly() {
    use controller::Controller;
    let s = Scenario::default();
    let mut full = s.simulation();
    let mut c = Controller::new(s.controller_config());
    let mut cmd = msgs::Command::ZERO;
    let k = 1234;
    for _ in 0..k {
        c.step(&full.state(), &mut cmd).unwrap();
        full.advance(&cmd);
    }
    let mut restarted = s.simulation();
    restarted.restart_at(k, *full.y());
    assert_eq!(restarted.state(), full.state());
    let mut c2 = Controller::new(s.controller_config());
    let mut cmd2 = msgs::Command::ZERO;
    for _ in 0..500 {
        c.step(&full.state(), &mut cmd).unwrap();
        c2.step(&restarted.state(), &mut cmd2).unwrap();
        full.advance(&cmd);
        restarted.advance(&cmd2);
    }
    assert_eq!(restarted.step_index(), k + 500);
    assert_eq!(restarted.y().map(f64::to_bits), full.y().map(f64::to_bits));
    // The same state placed at another step meets other disturbances and goes elsewhere.
    let mut shifted = s.simulation();
    shifted.restart_at(k + 157, *full.y());
    let before = *shifted.y();
    for _ in 0..100 {
        shifted.advance(&msgs::Command::ZERO);
    }
    let mut same = Scenario::default().simulation();
    same.restart_at(k, before);
    for _ in 0..100 {
        same.advance(&msgs::Command::ZERO);
    }
    assert_ne!(shifted.y(), same.y());
}

/// The lanes against the scalar plant, each lane built from its own scenario.
mod lanes {
    use controller::Controller;
    use msgs::Command;
    use plant_sim::closed_loop::scenario::Scenario;
    use plant_sim::plant::lanes::Lanes;
    use plant_sim::plant::simulation::Simulation;

    fn scenario(extra: &str) -> Scenario {
        Scenario::from_toml_str(&format!("duration = 20.0\n{extra}"), "lanes.toml").unwrap()
    }

    #[test]
    fn every_lane_equals_the_scalar_simulation_bit_for_bit() {
        // Lanes of different plants, switches, periods and substeps (7 lanes: one chunk and a
        // partial one), each flown under its own PD command.
        let scenarios = [
            scenario(""),
            scenario("[plant]\nm = 47.5\nE = 1.3e9\nke = 0.27\n[initial]\nposition_offset = [0.03, -0.02, 0.01, 0.0, -0.04, 0.02]"),
            scenario("[disturbances]\ndelta_sign = -1.0\n"),
            scenario("[disturbances]\nsatellites = false\nreels = false\n"),
            scenario("[model]\norbit_terms = false\nsubsteps = 3\n"),
            scenario("dt = 0.02\n[plant]\nRa = 0.06\n"),
            scenario("[initial]\nvelocity_offset = [0.01, 0.0, -0.01, 0.005, 0.0, 0.0]"),
        ];
        let mut scalar: Vec<Simulation> = scenarios.iter().map(Scenario::simulation).collect();
        let mut lanes = Lanes::new(scalar.clone());
        let mut ctl: Vec<Controller> = scenarios
            .iter()
            .map(|s| Controller::new(s.controller_config()))
            .collect();
        let mut commands = vec![Command::ZERO; scenarios.len()];
        let mut steps = 0;
        loop {
            let live: Vec<bool> = scalar.iter().map(|s| !s.is_done()).collect();
            if !live.iter().any(|&b| b) {
                break;
            }
            for (l, s) in scalar.iter_mut().enumerate() {
                let lane = lanes.lane(l);
                assert_eq!(lane.step_index(), s.step_index(), "lane {l}");
                for (k, (a, b)) in lane.y().iter().zip(s.y()).enumerate() {
                    assert_eq!(
                        a.to_bits(),
                        b.to_bits(),
                        "lane {l} step {} y[{k}]",
                        s.step_index()
                    );
                }
                if live[l] {
                    ctl[l].step(&s.state(), &mut commands[l]).unwrap();
                    s.advance(&commands[l]);
                }
            }
            lanes.advance(&commands, &live);
            steps += 1;
        }
        assert_eq!(steps, 2000, "the longest lane flew its 2000 steps");
        assert_eq!(
            lanes.lane(5).step_index(),
            1000,
            "the 0.02 s lane stopped at its end"
        );
    }
}
