//! Sensor noise: zero-mean Gaussian noise on the state the controller sees (the `[sensors]`
//! table). The plant's own state, and the trace, stay the truth.
//!
//! The noise is counter-based: the draw for step k of one quantity depends only on the seed,
//! the quantity and k (a ChaCha8 stream per quantity, positioned at k), so a state published
//! twice carries the same noise, `simulate` and `plant-sim serve` see the same, and switching one
//! quantity's noise on leaves the others' draws unchanged.
use msgs::{layout, State};
use rand::RngCore;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::plant::faults::Fault;
pub use scenario::SensorNoise;

/// 32-bit words of a stream reserved for one step (6 normals take 6 u64 = 12 words).
const WORDS_PER_STEP: u128 = 16;

/// What the controller's sensors report: the true state plus [`SensorNoise`].
#[derive(Debug, Clone)]
pub struct Sensors {
    noise: SensorNoise,
    streams: [ChaCha8Rng; 4],
    /// A frozen length sensor, when the scenario has one.
    frozen: Option<Frozen>,
    /// The normals drawn so far, kept for the next run of the same seed ([`Sensors::with_memo`]).
    memo: Option<NormalMemo>,
}

/// The standard normals of one noise seed, kept step after step as a run draws them, so that
/// the next run of the same seed (the next arm of a campaign sample) reads them instead of
/// drawing them again. They are the stream's own values, so a run that reads them sees what it
/// would have drawn, bit for bit.
#[derive(Debug, Clone, Default)]
pub struct NormalMemo {
    seed: Option<u64>,
    /// Per quantity: the pairs of step 0, then of step 1, ... (`count.div_ceil(2)` per step).
    pairs: [Vec<(f64, f64)>; 4],
}

#[derive(Debug, Clone, Copy)]
struct Frozen {
    tether: usize,
    from_step: u64,
    /// The length it reads from `from_step` on, once read.
    held: Option<f64>,
}

impl Sensors {
    pub fn new(noise: SensorNoise) -> Sensors {
        let stream = |id: u64| {
            let mut r = ChaCha8Rng::seed_from_u64(noise.seed);
            r.set_stream(id);
            r
        };
        Sensors {
            noise,
            streams: [stream(0), stream(1), stream(2), stream(3)],
            frozen: None,
            memo: None,
        }
    }

    /// The same sensors reading and extending `memo`: the normals it holds for this seed are
    /// read from it, and the ones drawn past its end are added to it. A memo of another seed is
    /// emptied first. [`Sensors::into_memo`] gives it back for the next run.
    pub fn with_memo(mut self, mut memo: NormalMemo) -> Sensors {
        if memo.seed != Some(self.noise.seed) {
            memo = NormalMemo {
                seed: Some(self.noise.seed),
                ..NormalMemo::default()
            };
        }
        self.memo = Some(memo);
        self
    }

    /// The memo given to [`Sensors::with_memo`], with what this run drew added; an empty one
    /// when none was given.
    pub fn into_memo(self) -> NormalMemo {
        self.memo.unwrap_or_default()
    }

    /// The same sensors with the scenario's `[faults]` sensor fault, if it is one: from the
    /// fault's first step (control period `dt`) on, that tether's length reads what it read
    /// at that step (noise included) for ever.
    pub fn with_fault(mut self, fault: Option<&Fault>, dt: f64) -> Sensors {
        self.frozen = fault.and_then(|f| {
            f.frozen_tether().map(|tether| Frozen {
                tether,
                from_step: f.first_step(dt),
                held: None,
            })
        });
        self
    }

    /// The state the controller sees at `truth.step`; `truth` itself when the noise is off.
    pub fn observe(&mut self, truth: &State) -> State {
        let mut seen = self.noisy(truth);
        if let Some(f) = self.frozen.as_mut() {
            let i = layout::LENGTH + f.tether;
            if truth.step >= f.from_step {
                // The first reading at or after the fault's step is the one it keeps (a
                // state observed again before it, e.g. republished, reads the same).
                match f.held {
                    Some(v) => seen.y[i] = v,
                    None => f.held = Some(seen.y[i]),
                }
            }
        }
        seen
    }

    fn noisy(&mut self, truth: &State) -> State {
        let mut seen = *truth;
        if self.noise.is_off() {
            return seen;
        }
        for (g, &(first, count, sd)) in self.noise.groups().iter().enumerate() {
            if sd == 0.0 {
                continue;
            }
            let pairs = count.div_ceil(2);
            let at = truth.step as usize * pairs;
            if let Some(kept) = self
                .memo
                .as_ref()
                .and_then(|m| m.pairs[g].get(at..at + pairs))
            {
                add_pairs(&mut seen.y[first..first + count], sd, kept);
                continue;
            }
            let rng = &mut self.streams[g];
            // The stream already stands at this step's words after the previous step's (the
            // common case): reading on from its buffer gives the same words as seeking, which
            // would throw the buffer away.
            let word = truth.step as u128 * WORDS_PER_STEP;
            if rng.get_word_pos() != word {
                rng.set_word_pos(word);
            }
            let mut drawn = [(0.0, 0.0); 3];
            for d in drawn.iter_mut().take(pairs) {
                *d = standard_normal_pair(rng);
            }
            add_pairs(&mut seen.y[first..first + count], sd, &drawn[..pairs]);
            // On to the next step's first word (two per u64 drawn).
            let used = pairs as u128 * 4;
            for _ in 0..(WORDS_PER_STEP - used) / 2 {
                rng.next_u64();
            }
            if let Some(m) = self.memo.as_mut() {
                if m.pairs[g].len() == at {
                    m.pairs[g].extend_from_slice(&drawn[..pairs]);
                }
            }
        }
        seen
    }
}

/// `y[k] += sd * n_k` for the normals of `pairs` in order (a pair's second one unused past
/// the end of `y`).
fn add_pairs(y: &mut [f64], sd: f64, pairs: &[(f64, f64)]) {
    for (k, &(a, b)) in pairs.iter().enumerate() {
        y[2 * k] += sd * a;
        if 2 * k + 1 < y.len() {
            y[2 * k + 1] += sd * b;
        }
    }
}

/// Two independent N(0, 1) draws (Box-Muller).
fn standard_normal_pair(rng: &mut ChaCha8Rng) -> (f64, f64) {
    // u1 in (0, 1], u2 in [0, 1): 53-bit uniforms.
    let u1 = 1.0 - (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    let u2 = (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64);
    let r = (-2.0 * u1.ln()).sqrt();
    let (s, c) = (std::f64::consts::TAU * u2).sin_cos();
    (r * c, r * s)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn noise(p: f64, v: f64, seed: u64) -> SensorNoise {
        SensorNoise {
            position_noise: p,
            velocity_noise: v,
            seed,
            ..SensorNoise::default()
        }
    }

    #[test]
    fn a_run_reading_the_memo_sees_what_it_would_draw_bit_for_bit() {
        // Every group on, lengths with an odd count (the pair's second normal unused).
        let n = SensorNoise {
            length_noise: 0.001,
            length_rate_noise: 0.0001,
            ..noise(0.01, 0.001, 7)
        };
        let truth = |k| State::new(k, k as f64 * 0.01, [1.0; msgs::STATE_DIM]);
        let bits = |s: State| s.y.map(f64::to_bits);
        let mut plain = Sensors::new(n);
        let drawn: Vec<_> = (0..300).map(|k| bits(plain.observe(&truth(k)))).collect();
        // A first run of 200 steps fills the memo; the second reads it and draws on past it,
        // the third reads all 300 steps, the last out of order. Each sees the plain draws.
        let mut memo = NormalMemo::default();
        for (steps, order) in [(200, false), (300, false), (300, true)] {
            let mut s = Sensors::new(n).with_memo(memo);
            let ks: Vec<u64> = if order {
                (0..steps).rev().collect()
            } else {
                (0..steps).collect()
            };
            for k in ks {
                assert_eq!(bits(s.observe(&truth(k))), drawn[k as usize], "step {k}");
            }
            memo = s.into_memo();
        }
        assert_eq!(memo.pairs[0].len(), 300 * 3);
        assert_eq!(memo.pairs[2].len(), 300 * 2);
        // A memo of another seed is not read: seed 8 draws its own noise.
        let mut other = Sensors::new(noise(0.01, 0.001, 8)).with_memo(memo);
        let mut fresh = Sensors::new(noise(0.01, 0.001, 8));
        assert_eq!(
            bits(other.observe(&truth(5))),
            bits(fresh.observe(&truth(5)))
        );
        assert_ne!(bits(fresh.observe(&truth(5))), drawn[5]);
    }

    #[test]
    fn no_noise_is_the_truth_bit_for_bit() {
        let mut s = Sensors::new(SensorNoise::default());
        let truth = State::new(3, 0.03, [-0.0; msgs::STATE_DIM]);
        let seen = s.observe(&truth);
        assert!(seen.y.iter().all(|v| v.to_bits() == (-0.0f64).to_bits()));
    }

    #[test]
    fn noise_depends_on_seed_quantity_and_step_only_and_has_the_asked_spread() {
        let truth = |k| State::new(k, k as f64 * 0.01, [1.0; msgs::STATE_DIM]);
        let mut a = Sensors::new(noise(0.01, 0.0, 7));
        let mut b = Sensors::new(noise(0.01, 0.001, 7));
        // Out of order and repeated: the same draw for the same step.
        let a5 = a.observe(&truth(5));
        let _ = a.observe(&truth(9));
        assert_eq!(a.observe(&truth(5)).y, a5.y);
        // Velocity noise on leaves the position draws alone; lengths are untouched.
        let b5 = b.observe(&truth(5));
        assert_eq!(b5.y[0..6], a5.y[0..6]);
        assert_ne!(b5.y[6..12], a5.y[6..12]);
        assert_eq!(b5.y[12..18], [1.0; 6]);
        // Another seed, other draws.
        let mut c = Sensors::new(noise(0.01, 0.0, 8));
        assert_ne!(c.observe(&truth(5)).y[0..6], a5.y[0..6]);
        // Zero mean, standard deviation 0.01, over 20 000 steps x 6 components.
        let (mut sum, mut sq, mut n) = (0.0, 0.0, 0.0);
        for k in 0..20_000 {
            for v in &a.observe(&truth(k)).y[0..6] {
                let e = v - 1.0;
                sum += e;
                sq += e * e;
                n += 1.0;
            }
        }
        let mean = sum / n;
        let sd = (sq / n - mean * mean).sqrt();
        assert!(mean.abs() < 1e-4, "mean {mean}");
        assert!((sd - 0.01).abs() < 2e-4, "sd {sd}");
    }
}
