//! The plant of many runs at once: K lanes in structure-of-arrays form, integrated together.
//!
//! [`Lanes`] holds one [`Simulation`] per lane (its scenario, limits, step index and state, so
//! each lane reads like the scalar plant) and, beside them, the lanes' states and constants cut
//! into chunks of [`WIDTH`] lanes: every state component, every plant constant and every input
//! is an [`F4`] (`[f64; WIDTH]`), so one RK4 stage of a chunk is a sequence of element-wise
//! operations the compiler turns into AVX2 f64x4 instructions (`vaddpd`, `vmulpd`, `vdivpd`,
//! `vsqrtpd` on ymm registers; `cargo bench -p plant-sim --bench plant` times it against the
//! scalar step).
//!
//! The equations and RK4 are the scalar plant's own ([`crate::dynamics::derivative`] and
//! [`crate::integrate::rk4`], written once over [`Real`]), and each lane's constants are
//! its plant's [`crate::dynamics::Plant::coeffs`]. So every lane computes exactly what
//! [`Simulation::advance`] computes: the same operations in the same order, branches replaced
//! by selects of the same values, in f64, with no fused multiply-add (Rust never contracts
//! `a * b + c`), and a lane equals the scalar plant bit for bit (pinned by plant-sim's
//! `--test physics`, `lanes::every_lane_equals_the_scalar_simulation_bit_for_bit`). A
//! switch or a comparison of four lanes is a mask of all-ones or zero bits per lane, so a
//! select is a bitwise and, and no branch splits the f64x4 stream. The sine of the tether
//! lengths is the plant's own ([`trig::sin4`], four lanes in one go, equal to the scalar
//! plant's [`trig::sin`]); the sine and cosine of the time are [`trig::sin_cos4`], the four
//! lanes' times in one go.
//!
//! Each lane carries its own constants (mass, stiffness, reel constants, switches, period,
//! substeps) and its own command, so lanes of different draws of a dispersion fly side by side,
//! and a per-lane change of a parameter or of the applied command at a time is a change to that
//! lane's entry.
// Loops over lane indices of fixed-width arrays are how a chunk's arithmetic is written for
// the vectoriser (several arrays indexed alike in one loop).
#![allow(clippy::needless_range_loop)]

use msgs::{layout, Command, STATE_DIM};

use crate::dynamics::Coeffs;
use crate::integrate::rk4;
use crate::real::{lane_mask, Real, F4};
use crate::simulation::Simulation;
use crate::trig;

pub use crate::real::WIDTH;

/// Lane `l` of `c` set to one plant's constants.
fn set_lane(c: &mut Coeffs<F4>, l: usize, p: &Coeffs<f64>) {
    c.ea[l] = p.ea;
    c.inv_m[l] = p.inv_m;
    c.tm[l] = p.tm;
    c.voltage_gain[l] = p.voltage_gain;
    c.disturbance_gain[l] = p.disturbance_gain;
    c.two_n[l] = p.two_n;
    c.n2[l] = p.n2;
    c.mu[l] = p.mu;
    c.big_r[l] = p.big_r;
    c.satellite_disturbance[l] = lane_mask(p.satellite_disturbance);
    c.reel_disturbance[l] = lane_mask(p.reel_disturbance);
    c.orbit_terms[l] = lane_mask(p.orbit_terms);
    for j in 0..3 {
        c.torque_scale[j][l] = p.torque_scale[j];
    }
}

/// One chunk: [`WIDTH`] lanes' constants, periods, states (`y[i][lane]`) and inputs.
#[derive(Debug, Clone, Copy)]
struct Chunk {
    c: Coeffs<F4>,
    dt: F4,
    substeps: [u32; WIDTH],
    y: [F4; STATE_DIM],
    nu: [F4; 3],
    u: [F4; 6],
}

impl Chunk {
    /// Advances every lane with `live[l]` from its time `t` over its period (its substeps),
    /// holding the chunk's inputs: [`crate::integrate::rk4_step`] lane by lane. The other
    /// lanes keep their state.
    fn advance(&mut self, t: &F4, live: &[bool; WIDTH]) {
        let mut steps = 0;
        let mut h = F4::default();
        for l in 0..WIDTH {
            h[l] = self.dt[l] / self.substeps[l] as f64;
            if live[l] {
                steps = steps.max(self.substeps[l]);
            }
        }
        for s in 0..steps {
            let mut ts = F4::default();
            for l in 0..WIDTH {
                ts[l] = t[l] + h[l] * s as f64;
            }
            let next = rk4(&self.c, ts, h, &self.y, &self.nu, &self.u, |t| {
                self.disturbance(&t)
            });
            // A lane not flying, or with fewer substeps once they are done, keeps its state.
            let on: [bool; WIDTH] = core::array::from_fn(|l| live[l] && s < self.substeps[l]);
            if on.iter().all(|&b| b) {
                self.y = next;
                continue;
            }
            for l in 0..WIDTH {
                if on[l] {
                    for i in 0..STATE_DIM {
                        self.y[i][l] = next[i][l];
                    }
                }
            }
        }
    }

    /// `0.1 [sin t, cos t]` per lane where the satellite disturbance is on, else zero
    /// ([`crate::dynamics::Plant::satellite_disturbance`], the four lanes' sines and cosines
    /// in one go).
    #[inline(always)]
    fn disturbance(&self, t: &F4) -> [F4; 2] {
        let (s, c) = trig::sin_cos4(&t.0);
        let (on, tenth) = (self.c.satellite_disturbance, F4::splat(0.1));
        [F4::select(on, tenth * F4(s)), F4::select(on, tenth * F4(c))]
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
        let (zero, one) = (F4::splat(0.0), F4::splat(1.0));
        let blank = Chunk {
            c: Coeffs {
                ea: zero,
                inv_m: zero,
                tm: one,
                voltage_gain: zero,
                disturbance_gain: zero,
                two_n: zero,
                n2: zero,
                mu: zero,
                big_r: one,
                satellite_disturbance: [0; WIDTH],
                reel_disturbance: [0; WIDTH],
                orbit_terms: [0; WIDTH],
                torque_scale: [one; 3],
            },
            dt: zero,
            substeps: [1; WIDTH],
            y: [zero; STATE_DIM],
            nu: [zero; 3],
            u: [zero; 6],
        };
        let mut chunks = vec![blank; n_chunks];
        for (i, s) in sims.iter().enumerate() {
            let ch = &mut chunks[i / WIDTH];
            let l = i % WIDTH;
            set_lane(&mut ch.c, l, &s.plant().coeffs());
            ch.dt[l] = s.setup().dt;
            ch.substeps[l] = s.setup().substeps;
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
            let mut t = F4::default();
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
            let mut flying = [false; WIDTH];
            flying[..n].copy_from_slice(&live[first..first + n]);
            ch.advance(&t, &flying);
            for l in 0..n {
                if flying[l] {
                    let s = &mut self.sims[first + l];
                    let mut y = [0.0; STATE_DIM];
                    for (k, v) in y.iter_mut().enumerate() {
                        *v = ch.y[k][l];
                    }
                    s.restart_at(s.step_index() + 1, y);
                }
            }
        }
    }
}
