//! The replay buffer D: a ring of transitions in flat f32 arrays.
use crate::rng::Rng;

/// One transition (s, a, R, s', done) as stored.
pub struct Transition<'a> {
    pub obs: &'a [f32],
    pub act: &'a [f32],
    pub rew: f32,
    pub next_obs: &'a [f32],
    /// 1 when s' is terminal (no bootstrap), 0 otherwise (also for time-limit truncation).
    pub done: f32,
}

/// A sampled minibatch, row-major.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub len: usize,
    /// [len, obs_dim]
    pub obs: Vec<f32>,
    /// [len, act_dim]
    pub act: Vec<f32>,
    /// [len]
    pub rew: Vec<f32>,
    /// [len, obs_dim]
    pub next_obs: Vec<f32>,
    /// [len]
    pub done: Vec<f32>,
}

/// A fixed-capacity ring buffer; the oldest transition is overwritten when full.
#[derive(Debug, Clone)]
pub struct Replay {
    pub obs_dim: usize,
    pub act_dim: usize,
    pub capacity: usize,
    /// Next slot to write.
    pub head: usize,
    /// Transitions held.
    pub len: usize,
    pub obs: Vec<f32>,
    pub act: Vec<f32>,
    pub rew: Vec<f32>,
    pub next_obs: Vec<f32>,
    pub done: Vec<f32>,
}

impl Replay {
    pub fn new(obs_dim: usize, act_dim: usize, capacity: usize) -> Replay {
        Replay {
            obs_dim,
            act_dim,
            capacity,
            head: 0,
            len: 0,
            obs: Vec::new(),
            act: Vec::new(),
            rew: Vec::new(),
            next_obs: Vec::new(),
            done: Vec::new(),
        }
    }

    /// Bytes one transition takes: s, a, R, s' and done as f32.
    pub fn transition_bytes(obs_dim: usize, act_dim: usize) -> u64 {
        4 * (2 * obs_dim as u64 + act_dim as u64 + 2)
    }

    pub fn push(&mut self, t: &Transition<'_>) {
        assert_eq!(t.obs.len(), self.obs_dim);
        assert_eq!(t.act.len(), self.act_dim);
        let (od, ad, i) = (self.obs_dim, self.act_dim, self.head);
        if self.len < self.capacity && i == self.len {
            // Grow lazily: memory follows what was collected, not the capacity, and never
            // past it (the doubling stops at the capacity, which the config's memory check
            // counts).
            if self.rew.len() == self.rew.capacity() {
                let more = self.len.max(1024).min(self.capacity - self.len);
                self.obs.reserve_exact(more * od);
                self.act.reserve_exact(more * ad);
                self.rew.reserve_exact(more);
                self.next_obs.reserve_exact(more * od);
                self.done.reserve_exact(more);
            }
            self.obs.extend_from_slice(t.obs);
            self.act.extend_from_slice(t.act);
            self.rew.push(t.rew);
            self.next_obs.extend_from_slice(t.next_obs);
            self.done.push(t.done);
        } else {
            self.obs[i * od..(i + 1) * od].copy_from_slice(t.obs);
            self.act[i * ad..(i + 1) * ad].copy_from_slice(t.act);
            self.rew[i] = t.rew;
            self.next_obs[i * od..(i + 1) * od].copy_from_slice(t.next_obs);
            self.done[i] = t.done;
        }
        self.head = (self.head + 1) % self.capacity;
        self.len = (self.len + 1).min(self.capacity);
    }

    /// `n` transitions drawn uniformly with replacement.
    pub fn sample(&self, n: usize, rng: &mut Rng) -> Batch {
        assert!(self.len > 0, "sampling an empty replay buffer");
        let (od, ad) = (self.obs_dim, self.act_dim);
        let mut b = Batch {
            len: n,
            obs: Vec::with_capacity(n * od),
            act: Vec::with_capacity(n * ad),
            rew: Vec::with_capacity(n),
            next_obs: Vec::with_capacity(n * od),
            done: Vec::with_capacity(n),
        };
        for _ in 0..n {
            let i = rng.below(self.len);
            b.obs.extend_from_slice(&self.obs[i * od..(i + 1) * od]);
            b.act.extend_from_slice(&self.act[i * ad..(i + 1) * ad]);
            b.rew.push(self.rew[i]);
            b.next_obs
                .extend_from_slice(&self.next_obs[i * od..(i + 1) * od]);
            b.done.push(self.done[i]);
        }
        b
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_full_buffer_overwrites_the_oldest_and_samples_what_it_holds() {
        let mut r = Replay::new(1, 1, 3);
        for k in 0..5 {
            let x = [k as f32];
            r.push(&Transition {
                obs: &x,
                act: &x,
                rew: k as f32,
                next_obs: &x,
                done: 0.0,
            });
        }
        assert_eq!(r.len, 3);
        let mut held = r.rew.clone();
        held.sort_by(f32::total_cmp);
        assert_eq!(held, vec![2.0, 3.0, 4.0]);
        let b = r.sample(50, &mut Rng::seeded(3));
        assert!(b.rew.iter().all(|v| (2.0..=4.0).contains(v)));
        assert_eq!(b.obs, b.rew);
    }
}
