//! The LQR's design (plant_sim::design::lqr): the analytic Jacobians against a central finite
//! difference of `Plant::derivative`, the Riccati solution and the closed loop at every grid
//! point, and the flight table (controller::core::lqr) against the host design. docs/model.md,
//! "The LQR arm: linearisation and gains", states the tolerances and why.
use controller::core::lqr::{LqrSchedule, DEPLOYMENT_TABLE_POINTS};
use controller::core::reference::Deviation;
use controller::Gains;
use msgs::{layout, STATE_DIM};
use nalgebra::DMatrix;
use plant_sim::design::lqr::{
    deployment_grid, design_at, flight_gains, flight_schedule, jacobians, nominal_plant,
    reference_at_length, riccati_residual, schedule, Design, Reels, TensionModel, Weights, THRUSTS,
};
use plant_sim::plant::dynamics::{Input, Plant, Switches};
use plant_sim::plant::params::Params;

/// Finite-difference step [m, m/s, V]: small against every length scale of the model (the
/// tautness of 1 mm below, the 1 m tethers), large against f64's rounding of the derivative.
const H: f64 = 1e-5;
/// Each Jacobian entry within REL of itself plus ABS [s^-2, s^-1]: the central difference's
/// truncation error is f''' H^2 / 6, at most ~1e-10 (the stiffest tether, EA/(l m) = 6 s^-2
/// at l = 1 m, over lengths of a metre); its rounding is ~eps |terms| / H, with the orbital
/// terms' n^2 (R + y) ~ 7.3 m/s^2 before they cancel: ~1e-10. REL then checks the tether and
/// reel entries to 1e-6, ABS the gravity gradient (3 n^2 = 3e-6 s^-2) to 0.03 %.
const REL: f64 = 1e-6;
const ABS: f64 = 1e-9;

fn input_vector(v: &[f64; 9]) -> Input {
    Input {
        u: [v[0], v[1], v[2], v[3], v[4], v[5]],
        nu: [v[6], v[7], v[8]],
    }
}

/// Central differences of `Plant::derivative` at `y` (input zero, time `t`).
fn finite_difference(plant: &Plant, t: f64, y: &[f64; STATE_DIM]) -> (DMatrix<f64>, DMatrix<f64>) {
    let f = |y: &[f64; STATE_DIM], u: &[f64; 9]| plant.derivative(t, y, &input_vector(u));
    let mut a = DMatrix::zeros(STATE_DIM, STATE_DIM);
    let mut b = DMatrix::zeros(STATE_DIM, 9);
    let zero = [0.0; 9];
    for c in 0..STATE_DIM {
        let (mut yp, mut ym) = (*y, *y);
        yp[c] += H;
        ym[c] -= H;
        let (fp, fm) = (f(&yp, &zero), f(&ym, &zero));
        for r in 0..STATE_DIM {
            a[(r, c)] = (fp[r] - fm[r]) / (2.0 * H);
        }
    }
    for c in 0..9 {
        let (mut up, mut um) = (zero, zero);
        up[c] = H;
        um[c] = -H;
        let (fp, fm) = (f(y, &up), f(y, &um));
        for r in 0..STATE_DIM {
            b[(r, c)] = (fp[r] - fm[r]) / (2.0 * H);
        }
    }
    (a, b)
}

fn assert_close(what: &str, analytic: &DMatrix<f64>, fd: &DMatrix<f64>) {
    for r in 0..analytic.nrows() {
        for c in 0..analytic.ncols() {
            let (x, y) = (analytic[(r, c)], fd[(r, c)]);
            assert!(
                (x - y).abs() <= REL * x.abs() + ABS,
                "{what}: entry ({r}, {c}) analytic {x:e}, finite difference {y:e}"
            );
        }
    }
}

const LENGTHS: [f64; 5] = [1.0, 3.7, 20.0, 55.5, 101.0];

#[test]
fn the_jacobians_equal_a_central_difference_of_the_plant_about_the_reference() {
    let params = Params::default();
    // The full plant (both disturbances, the orbit) and the design's nominal model.
    for plant in [
        Plant::new(params, Switches::default()),
        nominal_plant(&params),
    ] {
        for &l in &LENGTHS {
            let (reference, _) = reference_at_length(&params, l);
            let t = (l - params.l0) / params.a;
            // Taut by 1 mm (natural lengths shorter than the sides): the taut branch is smooth
            // there, with its geometric term (dist - l)/dist in play.
            let mut taut = reference.as_state();
            for j in 0..3 {
                taut[layout::LENGTH + j] -= 1e-3;
                taut[layout::REEL_SPEED + j] += 0.1 * j as f64;
            }
            let (a, b) = jacobians(&plant, &taut, TensionModel::Taut);
            let (fa, fb) = finite_difference(&plant, t, &taut);
            assert_close(&format!("A, taut, l = {l}"), &a, &fa);
            assert_close(&format!("B, taut, l = {l}"), &b, &fb);
            // Slack by 1 mm: no tether force.
            let mut slack = reference.as_state();
            for j in 0..3 {
                slack[layout::LENGTH + j] += 1e-3;
            }
            let (a, b) = jacobians(&plant, &slack, TensionModel::Slack);
            let (fa, fb) = finite_difference(&plant, t, &slack);
            assert_close(&format!("A, slack, l = {l}"), &a, &fa);
            assert_close(&format!("B, slack, l = {l}"), &b, &fb);
        }
    }
}

/// On the reference itself every tether sits on Eq. (2)'s switch: the central difference
/// averages the two sides and gives half the taut slope; the one-sided difference towards
/// taut gives the taut model, towards slack the tether-free one.
#[test]
fn on_the_reference_the_tension_is_at_its_kink() {
    let params = Params::default();
    let plant = nominal_plant(&params);
    let l = 20.0;
    let (reference, _) = reference_at_length(&params, l);
    let y = reference.as_state();
    let (taut, _) = jacobians(&plant, &y, TensionModel::Taut);
    let input = Input::default();
    let col = layout::LENGTH; // l12, tether of satellites 1 and 2
    let row = layout::VELOCITY; // x acceleration of satellite 1
    let f = |dl: f64| {
        let mut z = y;
        z[col] += dl;
        plant.derivative(0.0, &z, &input)[row]
    };
    let central = (f(H) - f(-H)) / (2.0 * H);
    let towards_taut = (f(0.0) - f(-H)) / H;
    let towards_slack = (f(H) - f(0.0)) / H;
    let slope = taut[(row, col)];
    assert!(slope.abs() > 1e-3, "the taut slope {slope:e} is not small");
    assert!(
        (central - 0.5 * slope).abs() <= 1e-4 * slope.abs(),
        "central {central:e} vs half of {slope:e}"
    );
    assert!(
        (towards_taut - slope).abs() <= 1e-4 * slope.abs(),
        "taut side {towards_taut:e} vs {slope:e}"
    );
    assert!(towards_slack.abs() <= 1e-9, "slack side {towards_slack:e}");
}

fn design(reels: Reels) -> Design {
    Design {
        weights: Weights::LIMITS,
        tension: TensionModel::Taut,
        reels,
    }
}

/// Residual of the Riccati equation relative to |P| (f64 at 18 states: the solver reaches
/// ~3e-16; 1e-12 leaves four orders of margin and still catches a wrong gain or P).
const RICCATI_TOLERANCE: f64 = 1e-12;

#[test]
fn the_riccati_solution_holds_and_the_closed_loop_is_stable_at_every_grid_point() {
    let params = Params::default();
    let grid = deployment_grid();
    assert_eq!(grid.len(), DEPLOYMENT_TABLE_POINTS);
    assert_eq!((grid[0], grid[grid.len() - 1]), (1.0, 101.0));
    for reels in [Reels::Lqr, Reels::Pd(Gains::default())] {
        for p in schedule(&params, &design(reels), &grid, 0.01).unwrap() {
            let r = &p.riccati;
            assert!(
                r.residual <= RICCATI_TOLERANCE,
                "{reels:?} l = {}: residual {:e}",
                p.length,
                r.residual
            );
            assert!(
                p.closed_loop_radius < 1.0,
                "{reels:?} l = {}: closed-loop radius {}",
                p.length,
                p.closed_loop_radius
            );
            // The equation checked again from the stored model, for the reels' own Riccati
            // equation: the full model with all nine inputs.
            if reels == Reels::Lqr {
                let w = Weights::LIMITS;
                let res = riccati_residual(&p.ad, &p.bd, &w.q(), &w.r(), &r.p);
                assert!(res <= RICCATI_TOLERANCE);
            }
        }
    }
}

/// The open loop is not stable (the formation's free translation, the tethers' undamped modes
/// and the reels' lengths put eigenvalues of Ad on the unit circle or beyond); the LQR's closed
/// loop is.
#[test]
fn the_open_loop_is_not_stable_and_the_lqr_makes_it_so() {
    let params = Params::default();
    let p = design_at(&params, &design(Reels::Lqr), 10.0, 0.01).unwrap();
    let open = plant_sim::design::lqr::spectral_radius(&p.ad);
    assert!(open >= 1.0 - 1e-12, "open-loop radius {open}");
    assert!(
        p.closed_loop_radius < 0.999,
        "closed-loop radius {}",
        p.closed_loop_radius
    );
}

#[test]
fn the_flight_table_flies_the_host_design() {
    let params = Params::default();
    let grid = deployment_grid();
    let points = schedule(&params, &design(Reels::Pd(Gains::default())), &grid, 0.01).unwrap();
    let table: LqrSchedule<DEPLOYMENT_TABLE_POINTS> = flight_schedule(&points).unwrap();
    // At each grid point: the host's gains, bit for bit.
    for p in &points {
        let k = table.gains_at(p.length);
        assert_eq!(k, flight_gains(p), "l = {}", p.length);
    }
    // Between grid points: the linear interpolation of the two neighbours' gains.
    for w in [0.25, 0.5, 0.9] {
        let i = 11;
        let l = grid[i] + w * (grid[i + 1] - grid[i]);
        let k = table.gains_at(l);
        let (lo, hi) = (&points[i].gains, &points[i + 1].gains);
        for r in 0..9 {
            for c in 0..STATE_DIM {
                let want = lo[(r, c)] + w * (hi[(r, c)] - lo[(r, c)]);
                assert!(
                    (k[r][c] - want).abs() <= 1e-12 * (1.0 + want.abs()),
                    "({r}, {c}) at w = {w}"
                );
            }
        }
    }
    // The law: at the first grid point's reference, the command is -K x in the triangle's
    // axes (theta = 0 there), with PD's reel law in the voltage rows.
    let (reference, _) = reference_at_length(&params, 1.0);
    let mut d = Deviation {
        length: [0.1, -0.2, 0.05],
        reel_speed: [0.0, 0.01, 0.0],
        position: [0.01, -0.02, 0.0, 0.03, 0.0, 0.0],
        velocity: [0.0, 0.0, 0.002, 0.0, 0.0, -0.001],
    };
    let cmd = table.command(&d, &reference, 1.0);
    let x: Vec<f64> = d
        .position
        .iter()
        .chain(&d.velocity)
        .chain(&d.length)
        .chain(&d.reel_speed)
        .copied()
        .collect();
    let k = &points[0].gains;
    for r in 0..9 {
        let want: f64 = -(0..STATE_DIM).map(|c| k[(r, c)] * x[c]).sum::<f64>();
        let got = if r < THRUSTS {
            cmd.u[r]
        } else {
            cmd.nu[r - THRUSTS]
        };
        assert!(
            (got - want).abs() <= 1e-12 * (1.0 + want.abs()),
            "input {r}: {got} vs {want}"
        );
    }
    let g = Gains::default();
    assert!((cmd.nu[1] - (-g.kp1 * -0.2 - g.kd1 * 0.01)).abs() < 1e-15);
    // A zero deviation asks for nothing.
    d = Deviation {
        length: [0.0; 3],
        reel_speed: [0.0; 3],
        position: [0.0; 6],
        velocity: [0.0; 6],
    };
    let cmd = table.command(&d, &reference, 37.0);
    assert_eq!((cmd.u, cmd.nu), ([0.0; 6], [0.0; 3]));
}
