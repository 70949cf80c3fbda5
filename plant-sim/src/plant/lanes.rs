//! The plant of many runs at once: K lanes in structure-of-arrays form, integrated together.
//!
//! [`Lanes`] holds one [`Simulation`] per lane (its scenario, limits, step index and state, so
//! each lane reads like the scalar plant) and, beside them, the lanes' states and constants cut
//! into chunks of [`WIDTH`] lanes: every state component, every plant constant and every input
//! is a `[f64; WIDTH]`, so one RK4 stage of a chunk is a sequence of element-wise operations the
//! compiler turns into AVX2 f64x4 instructions (`vaddpd`, `vmulpd`, `vdivpd`, `vsqrtpd` on ymm
//! registers; `cargo bench -p plant-sim --bench plant` times it against the scalar step).
//!
//! Every lane computes exactly what [`Simulation::advance`] computes: the same operations in the
//! same order, branches replaced by selects of the same values, in f64, with no fused
//! multiply-add (Rust never contracts `a * b + c`). So a lane equals the scalar plant bit for
//! bit (pinned by a test below). The sine of the tether lengths is the plant's own
//! ([`trig::sin4`], four lanes in one go, equal to the scalar plant's [`trig::sin`]); the
//! sine and cosine of the time are [`trig::sin_cos`], one call for the lanes at the same time.
//!
//! Each lane carries its own constants (mass, stiffness, reel constants, switches, period,
//! substeps) and its own command, so lanes of different draws of a dispersion fly side by side,
//! and a per-lane change of a parameter or of the applied command at a time is a change to that
//! lane's entry.
// Loops over lane indices of fixed-width arrays are how a chunk's arithmetic is written for
// the vectoriser (several arrays indexed alike in one loop).
#![allow(clippy::needless_range_loop)]

use msgs::{layout, Command, STATE_DIM, TETHER_ENDS};

use crate::plant::dynamics::Plant;
use crate::plant::simulation::Simulation;
use crate::plant::trig;

/// Lanes per chunk: four f64 fill one 256-bit AVX2 register.
pub const WIDTH: usize = 4;

type V = [f64; WIDTH];

#[inline(always)]
fn splat(x: f64) -> V {
    [x; WIDTH]
}

#[inline(always)]
fn map2(a: &V, b: &V, f: impl Fn(f64, f64) -> f64) -> V {
    let mut o = [0.0; WIDTH];
    for l in 0..WIDTH {
        o[l] = f(a[l], b[l]);
    }
    o
}

#[inline(always)]
fn add(a: &V, b: &V) -> V {
    map2(a, b, |x, y| x + y)
}

#[inline(always)]
fn sub(a: &V, b: &V) -> V {
    map2(a, b, |x, y| x - y)
}

#[inline(always)]
fn mul(a: &V, b: &V) -> V {
    map2(a, b, |x, y| x * y)
}

#[inline(always)]
fn div(a: &V, b: &V) -> V {
    map2(a, b, |x, y| x / y)
}

/// `on[l] ? v[l] : 0.0`, as a branch-free select.
#[inline(always)]
fn select(on: &[bool; WIDTH], v: &V) -> V {
    let mut o = [0.0; WIDTH];
    for l in 0..WIDTH {
        o[l] = if on[l] { v[l] } else { 0.0 };
    }
    o
}

/// The constants of one chunk's lanes, derived once as [`Plant`] and its callers derive them.
#[derive(Debug, Clone, Copy)]
struct Consts {
    ea: V,
    /// 1 / m.
    inv_m: V,
    tm: V,
    /// Dr / (Tm ke).
    voltage_gain: V,
    /// s Dr / Tm.
    disturbance_gain: V,
    /// 2 n, n n.
    two_n: V,
    n2: V,
    mu: V,
    big_r: V,
    satellite_disturbance: [bool; WIDTH],
    reel_disturbance: [bool; WIDTH],
    orbit_terms: [bool; WIDTH],
    dt: V,
    substeps: [u32; WIDTH],
    /// Each reel's torque constant as a fraction of the nominal ([`Plant::torque_scale`]; a
    /// reel fault lowers it from a time on).
    torque_scale: [V; 3],
}

impl Consts {
    fn set(&mut self, l: usize, p: &Plant, dt: f64, substeps: u32) {
        let q = &p.params;
        self.ea[l] = p.ea;
        self.inv_m[l] = 1.0 / q.m;
        self.tm[l] = p.tm;
        self.voltage_gain[l] = q.drum / (p.tm * q.ke);
        self.disturbance_gain[l] = p.switches.delta_sign * (q.drum / p.tm);
        self.two_n[l] = 2.0 * p.n;
        self.n2[l] = p.n * p.n;
        self.mu[l] = q.mu;
        self.big_r[l] = q.orbit_radius;
        self.satellite_disturbance[l] = p.switches.satellite_disturbance;
        self.reel_disturbance[l] = p.switches.reel_disturbance;
        self.orbit_terms[l] = p.switches.orbit_terms;
        self.dt[l] = dt;
        self.substeps[l] = substeps;
        for j in 0..3 {
            self.torque_scale[j][l] = p.torque_scale[j];
        }
    }
}

/// One chunk: [`WIDTH`] lanes' states (`y[i][lane]`), inputs and constants.
#[derive(Debug, Clone, Copy)]
struct Chunk {
    c: Consts,
    y: [V; STATE_DIM],
    nu: [V; 3],
    u: [V; 6],
}

impl Chunk {
    /// [`Plant::derivative`] of every lane at its time `t`, with the disturbance `d` (its
    /// `0.1 [sin t, cos t]` already evaluated, or zero where switched off).
    #[inline(always)]
    fn derivative(&self, y: &[V; STATE_DIM], d: &[V; 2]) -> [V; STATE_DIM] {
        let c = &self.c;
        let mut dy = [[0.0; WIDTH]; STATE_DIM];
        dy[layout::POSITION..layout::POSITION + 6]
            .copy_from_slice(&y[layout::VELOCITY..layout::VELOCITY + 6]);
        let mut force = [[[0.0f64; WIDTH]; 2]; 3];
        for (j, &(a, b)) in TETHER_ENDS.iter().enumerate() {
            let l = &y[layout::LENGTH + j];
            let dx = sub(&y[2 * b], &y[2 * a]);
            let dy_ = sub(&y[2 * b + 1], &y[2 * a + 1]);
            let dist = map2(&add(&mul(&dx, &dx), &mul(&dy_, &dy_)), &dx, |s, _| s.sqrt());
            let mag = mul(&div(&c.ea, l), &sub(&dist, l));
            let fx = div(&mul(&mag, &dx), &dist);
            let fy = div(&mul(&mag, &dy_), &dist);
            let mut taut = [false; WIDTH];
            for k in 0..WIDTH {
                taut[k] = dist[k] > l[k] && dist[k] > 0.0;
            }
            let f = [select(&taut, &fx), select(&taut, &fy)];
            for k in 0..2 {
                force[a][k] = add(&force[a][k], &f[k]);
                force[b][k] = sub(&force[b][k], &f[k]);
            }
        }
        for (i, f) in force.iter().enumerate() {
            let x = &y[2 * i];
            let yy = &y[2 * i + 1];
            let vx = &y[layout::VELOCITY + 2 * i];
            let vy = &y[layout::VELOCITY + 2 * i + 1];
            let ry = add(&c.big_r, yy);
            let rho2 = add(&mul(x, x), &mul(&ry, &ry));
            let rho3 = mul(&rho2, &map2(&rho2, &rho2, |s, _| s.sqrt()));
            let gx = sub(
                &add(&mul(&c.two_n, vy), &mul(&c.n2, x)),
                &div(&mul(&c.mu, x), &rho3),
            );
            let minus_two_n = map2(&c.two_n, &c.two_n, |a, _| -a);
            let gy = sub(
                &add(&mul(&minus_two_n, vx), &mul(&c.n2, &ry)),
                &div(&mul(&c.mu, &ry), &rho3),
            );
            let g = [select(&c.orbit_terms, &gx), select(&c.orbit_terms, &gy)];
            for k in 0..2 {
                let a = add(&add(&g[k], &mul(&f[k], &c.inv_m)), &self.u[2 * i + k]);
                dy[layout::VELOCITY + 2 * i + k] = add(&a, &d[k]);
            }
        }
        for j in 0..3 {
            let l = &y[layout::LENGTH + j];
            let ldot = &y[layout::REEL_SPEED + j];
            dy[layout::LENGTH + j] = *ldot;
            // delta = ldot sin(l), the plant's sine of four lanes at once, where switched on.
            let sin_l = trig::sin4(l);
            let mut delta = [0.0; WIDTH];
            for k in 0..WIDTH {
                if c.reel_disturbance[k] {
                    delta[k] = ldot[k] * sin_l[k];
                }
            }
            let neg = map2(ldot, ldot, |v, _| -v);
            let accel = add(
                &add(&div(&neg, &c.tm), &mul(&c.voltage_gain, &self.nu[j])),
                &mul(&c.disturbance_gain, &delta),
            );
            dy[layout::REEL_SPEED + j] = mul(&c.torque_scale[j], &accel);
        }
        dy
    }

    /// `y + a k`, lane by lane.
    #[inline(always)]
    fn axpy(y: &[V; STATE_DIM], a: &V, k: &[V; STATE_DIM]) -> [V; STATE_DIM] {
        let mut out = [[0.0; WIDTH]; STATE_DIM];
        for i in 0..STATE_DIM {
            out[i] = add(&y[i], &mul(a, &k[i]));
        }
        out
    }

    /// Advances every lane from its time `t` over its period (its substeps), holding the
    /// chunk's inputs: [`crate::plant::integrate::rk4_step`] lane by lane.
    fn advance(&mut self, t: &V) {
        let c = self.c;
        let steps = *c.substeps.iter().max().unwrap_or(&1);
        let mut h = [0.0; WIDTH];
        for l in 0..WIDTH {
            h[l] = c.dt[l] / c.substeps[l] as f64;
        }
        let half_h = mul(&splat(0.5), &h);
        let h6 = div(&h, &splat(6.0));
        for s in 0..steps {
            let mut ts = [0.0; WIDTH];
            for l in 0..WIDTH {
                ts[l] = t[l] + h[l] * s as f64;
            }
            let y = self.y;
            let d1 = self.disturbance(&ts);
            let d2 = self.disturbance(&add(&ts, &half_h));
            let d4 = self.disturbance(&add(&ts, &h));
            let k1 = self.derivative(&y, &d1);
            let k2 = self.derivative(&Self::axpy(&y, &half_h, &k1), &d2);
            let k3 = self.derivative(&Self::axpy(&y, &half_h, &k2), &d2);
            let k4 = self.derivative(&Self::axpy(&y, &h, &k3), &d4);
            let two = splat(2.0);
            let mut live = [false; WIDTH];
            for l in 0..WIDTH {
                live[l] = s < c.substeps[l];
            }
            for i in 0..STATE_DIM {
                let sum = add(
                    &add(&add(&k1[i], &mul(&two, &k2[i])), &mul(&two, &k3[i])),
                    &k4[i],
                );
                let next = add(&y[i], &mul(&h6, &sum));
                for l in 0..WIDTH {
                    // A lane with fewer substeps keeps its state once they are done.
                    self.y[i][l] = if live[l] { next[l] } else { y[i][l] };
                }
            }
        }
    }

    /// `0.1 [sin t, cos t]` per lane where the satellite disturbance is on, else zero; one
    /// `sin`/`cos` for a run of lanes at the same time.
    #[inline(always)]
    fn disturbance(&self, t: &V) -> [V; 2] {
        let mut d = [[0.0; WIDTH]; 2];
        let mut last: Option<(u64, f64, f64)> = None;
        for l in 0..WIDTH {
            if !self.c.satellite_disturbance[l] {
                continue;
            }
            let bits = t[l].to_bits();
            let (s, c) = match last {
                Some((b, s, c)) if b == bits => (s, c),
                _ => {
                    let (s, c) = trig::sin_cos(t[l]);
                    let sc = (0.1 * s, 0.1 * c);
                    last = Some((bits, sc.0, sc.1));
                    sc
                }
            };
            d[0][l] = s;
            d[1][l] = c;
        }
        d
    }
}

/// K plants stepped together, one control period at a time, each lane as a [`Simulation`].
#[derive(Debug, Clone)]
pub struct Lanes {
    sims: Vec<Simulation>,
    chunks: Vec<Chunk>,
}

impl Lanes {
    /// The lanes of `sims`, each from its scenario's plant at its current step and state.
    pub fn new(sims: Vec<Simulation>) -> Lanes {
        let n_chunks = sims.len().div_ceil(WIDTH);
        let blank = Chunk {
            c: Consts {
                ea: splat(0.0),
                inv_m: splat(0.0),
                tm: splat(1.0),
                voltage_gain: splat(0.0),
                disturbance_gain: splat(0.0),
                two_n: splat(0.0),
                n2: splat(0.0),
                mu: splat(0.0),
                big_r: splat(1.0),
                satellite_disturbance: [false; WIDTH],
                reel_disturbance: [false; WIDTH],
                orbit_terms: [false; WIDTH],
                dt: splat(0.0),
                substeps: [1; WIDTH],
                torque_scale: [splat(1.0); 3],
            },
            y: [[0.0; WIDTH]; STATE_DIM],
            nu: [[0.0; WIDTH]; 3],
            u: [[0.0; WIDTH]; 6],
        };
        let mut chunks = vec![blank; n_chunks];
        for (i, s) in sims.iter().enumerate() {
            let ch = &mut chunks[i / WIDTH];
            let l = i % WIDTH;
            ch.c.set(l, s.plant(), s.setup().dt, s.setup().substeps);
            for (k, v) in s.y().iter().enumerate() {
                ch.y[k][l] = *v;
            }
        }
        Lanes { sims, chunks }
    }

    /// Number of lanes.
    pub fn len(&self) -> usize {
        self.sims.len()
    }

    /// True with no lanes.
    pub fn is_empty(&self) -> bool {
        self.sims.is_empty()
    }

    /// Lane `l` as a scalar plant: its scenario, step index, state and limits.
    pub fn lane(&self, l: usize) -> &Simulation {
        &self.sims[l]
    }

    /// Lane `l` as a scalar plant, to apply its command ([`Simulation::actuate`]).
    pub fn lane_mut(&mut self, l: usize) -> &mut Simulation {
        &mut self.sims[l]
    }

    /// Every lane, in order.
    pub fn lanes(&self) -> &[Simulation] {
        &self.sims
    }

    /// Places lane `l` at step `k` in state `y` ([`Simulation::restart_at`]).
    pub fn restart_at(&mut self, l: usize, k: u64, y: [f64; STATE_DIM]) {
        self.sims[l].restart_at(k, y);
        let ch = &mut self.chunks[l / WIDTH];
        for (i, v) in y.iter().enumerate() {
            ch.y[i][l % WIDTH] = *v;
        }
    }

    /// Integrates every lane with `live[l]` over its period holding `commands[l]` (already
    /// saturated, [`Simulation::saturate`]), as [`Simulation::advance`] does, then its k += 1.
    /// The other lanes (finished runs) keep their step and state.
    pub fn advance(&mut self, commands: &[Command], live: &[bool]) {
        assert_eq!(commands.len(), self.sims.len(), "one command per lane");
        assert_eq!(live.len(), self.sims.len(), "one live flag per lane");
        for (ci, ch) in self.chunks.iter_mut().enumerate() {
            let first = ci * WIDTH;
            let n = WIDTH.min(self.sims.len() - first);
            if !live[first..first + n].iter().any(|&b| b) {
                continue;
            }
            let mut t = [0.0; WIDTH];
            for l in 0..n {
                let (s, cmd) = (&self.sims[first + l], &commands[first + l]);
                t[l] = s.setup().time_of(s.step_index());
                // A reel fault changes the torque constant from a time on (Simulation::actuate).
                for j in 0..3 {
                    ch.c.torque_scale[j][l] = s.plant().torque_scale[j];
                }
                // A jammed reel's speed is set to 0 there too.
                if let Some(j) = s.fault().and_then(|f| f.jammed_reel(t[l])) {
                    ch.y[layout::REEL_SPEED + j][l] = s.y()[layout::REEL_SPEED + j];
                }
                for j in 0..3 {
                    ch.nu[j][l] = cmd.nu[j];
                }
                for k in 0..6 {
                    ch.u[k][l] = cmd.u[k];
                }
            }
            let before = ch.y;
            ch.advance(&t);
            for l in 0..n {
                let s = &mut self.sims[first + l];
                if live[first + l] {
                    let mut y = [0.0; STATE_DIM];
                    for (k, v) in y.iter_mut().enumerate() {
                        *v = ch.y[k][l];
                    }
                    s.restart_at(s.step_index() + 1, y);
                } else {
                    for k in 0..STATE_DIM {
                        ch.y[k][l] = before[k][l];
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::closed_loop::scenario::Scenario;
    use controller::Controller;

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
