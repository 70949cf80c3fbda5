//! Many controllers stepped at once (host only): the lanes of a campaign or of a vectorised
//! training environment, each its own [`Controller`] (estimator, PD, envelope, monitor, learned
//! law), with the policies' forwards batched across the lanes that fly the same network.
//!
//! [`step_lanes`] is [`Controller::step`] lane by lane, split where the forwards run
//! ([`Controller::prepare`], [`Controller::complete`]): first every lane's estimate, PD terms
//! and observations, then one batched forward per network ([`Mlp::forward_tanh_lanes`], which
//! gives the single forward's outputs), then every lane's learned terms and command. So each
//! lane's command is the one [`Controller::step`] gives, bit for bit (a test pins it). The
//! scalar step stays the flight path.
//!
//! [`Mlp::forward_tanh_lanes`]: crate::core::policy::Mlp::forward_tanh_lanes
use msgs::{Command, State};

use crate::core::normalise::{
    SATELLITE_ACT_DIM, SATELLITE_OBS_MAX, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use crate::core::policy::{LaneScratch, Mlp};
use crate::core::{Controller, Prepared, StepError};

/// Buffers of [`step_lanes`], kept between steps so that a step allocates nothing once the
/// lane count is reached.
#[derive(Debug, Default)]
pub struct LaneBuffers {
    prepared: Vec<Option<Prepared>>,
    tether: LevelBatch<TETHER_OBS_DIM, TETHER_ACT_DIM>,
    satellite: LevelBatch<SATELLITE_OBS_MAX, SATELLITE_ACT_DIM>,
    done: Vec<bool>,
    scratch: LaneScratch,
}

/// One level's batch: the lanes of the network being run, their observations and outputs, and
/// each lane's output of the step (`y[l]`; none: the level flies no learned term there).
#[derive(Debug)]
struct LevelBatch<const IN: usize, const OUT: usize> {
    lanes: Vec<usize>,
    obs: Vec<[f32; IN]>,
    out: Vec<[f32; OUT]>,
    y: Vec<Option<[f32; OUT]>>,
}

impl<const IN: usize, const OUT: usize> Default for LevelBatch<IN, OUT> {
    fn default() -> Self {
        LevelBatch {
            lanes: Vec::new(),
            obs: Vec::new(),
            out: Vec::new(),
            y: Vec::new(),
        }
    }
}

impl<const IN: usize, const OUT: usize> LevelBatch<IN, OUT> {
    /// Runs this level's forwards for every prepared lane with an observation and a policy:
    /// the lanes whose network has the hash of the first such lane in one batch, then the next
    /// network's, until every lane has its output in `y`.
    fn forward<C, const P: usize>(
        &mut self,
        ctls: &[C],
        prepared: &[Option<Prepared>],
        done: &mut Vec<bool>,
        scratch: &mut LaneScratch,
        obs_of: impl Fn(&Prepared) -> Option<[f32; IN]>,
        policy_of: impl Fn(&C) -> Option<&Mlp<IN, OUT, P>>,
    ) {
        let n = ctls.len();
        self.y.clear();
        self.y.resize(n, None);
        done.clear();
        done.resize(n, false);
        loop {
            self.lanes.clear();
            let mut lead: Option<(usize, u32)> = None;
            for (l, c) in ctls.iter().enumerate() {
                let (Some(p), false) = (&prepared[l], done[l]) else {
                    continue;
                };
                let (Some(_), Some(m)) = (obs_of(p), policy_of(c)) else {
                    continue;
                };
                let h = *lead.get_or_insert((l, m.hash()));
                if m.hash() == h.1 {
                    self.lanes.push(l);
                    done[l] = true;
                }
            }
            let Some((lead, _)) = lead else { break };
            self.obs.clear();
            for &l in &self.lanes {
                if let Some(o) = prepared[l].as_ref().and_then(&obs_of) {
                    self.obs.push(o);
                }
            }
            self.out.clear();
            self.out.resize(self.obs.len(), [0.0; OUT]);
            if let Some(m) = policy_of(&ctls[lead]) {
                m.forward_tanh_lanes(&self.obs, &mut self.out, scratch);
            }
            for (k, &l) in self.lanes.iter().enumerate() {
                self.y[l] = Some(self.out[k]);
            }
        }
    }
}

/// Steps every lane `l` with `measured[l]` = `Some(state)` as [`Controller::step`] does, into
/// `out[l]`, and returns each lane's result (`None` for a lane given no state: a finished
/// run). Lanes whose policies have the same hash share one batched forward; a lane flying
/// another network runs its own.
pub fn step_lanes<const TP: usize, const SP: usize>(
    ctls: &mut [Controller<TP, SP>],
    measured: &[Option<State>],
    out: &mut [Command],
    buf: &mut LaneBuffers,
    results: &mut Vec<Option<Result<(), StepError>>>,
) {
    let n = ctls.len();
    assert!(
        measured.len() == n && out.len() == n,
        "one state and one command per lane"
    );
    results.clear();
    buf.prepared.clear();
    for l in 0..n {
        let r = measured[l]
            .as_ref()
            .map(|s| ctls[l].prepare(s, &mut out[l]));
        match r {
            Some(Ok(p)) => {
                buf.prepared.push(Some(p));
                results.push(Some(Ok(())));
            }
            Some(Err(e)) => {
                buf.prepared.push(None);
                results.push(Some(Err(e)));
            }
            None => {
                buf.prepared.push(None);
                results.push(None);
            }
        }
    }
    // The forwards, one batch per network and level (almost always one each).
    buf.tether.forward(
        ctls,
        &buf.prepared,
        &mut buf.done,
        &mut buf.scratch,
        |p| p.tether_obs,
        |c| c.tether_policy(),
    );
    buf.satellite.forward(
        ctls,
        &buf.prepared,
        &mut buf.done,
        &mut buf.scratch,
        |p| p.satellite_obs,
        |c| c.satellite_policy(),
    );
    for l in 0..n {
        if let Some(p) = buf.prepared[l].as_ref() {
            ctls[l].complete(
                p,
                buf.tether.y[l],
                buf.satellite.y[l],
                &crate::core::Overrides::NONE,
                &mut out[l],
            );
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::policy::{SatelliteMlp, TetherMlp};
    use crate::core::{AnyPolicy, ControllerConfig, Mode};
    use crate::policy_cli::{init_policy, InitOptions};
    use crate::{Gains, Reference, ReferenceParams};
    use msgs::policy::Role;

    /// A seeded random policy file of two hidden layers of 64, as `controller policy init`
    /// writes it.
    fn policy(role: Role, seed: u64) -> Vec<u8> {
        let mut o = InitOptions::new(role, seed);
        o.hidden = vec![64, 64];
        init_policy(&o).unwrap()
    }

    #[test]
    fn every_lane_steps_as_the_single_controller_bit_for_bit() {
        let rp = ReferenceParams::default();
        let config = ControllerConfig {
            mode: Mode::Pd,
            gains: Gains::default(),
            reference: rp,
            estimator: None,
        };
        let tether = policy(Role::Tether, 1);
        let satellite = policy(Role::Satellite, 2);
        let other = policy(Role::Satellite, 3);
        // Six lanes: both policies, the tether one alone, PD alone, another satellite network.
        let make = |t: bool, s: Option<&[u8]>| {
            let mut c = Controller::new(config);
            if t {
                let mut m = TetherMlp::boxed();
                m.load_bytes(&tether).unwrap();
                c.activate(AnyPolicy::Tether(m));
            }
            if let Some(b) = s {
                let mut m = SatelliteMlp::boxed();
                m.load_bytes(b).unwrap();
                c.activate(AnyPolicy::Satellite(m));
            }
            c
        };
        let plan = [
            (true, Some(&satellite[..])),
            (true, None),
            (false, None),
            (true, Some(&other[..])),
            (true, Some(&satellite[..])),
            (false, Some(&satellite[..])),
        ];
        let mut lanes: Vec<Controller> = plan.iter().map(|&(t, s)| make(t, s)).collect();
        let mut single: Vec<Controller> = plan.iter().map(|&(t, s)| make(t, s)).collect();
        let mut buf = LaneBuffers::default();
        let mut results = Vec::new();
        let mut out = vec![Command::ZERO; plan.len()];
        let mut active = vec![0u32; plan.len()];
        for k in 0..300u64 {
            let t = k as f64 * 0.01;
            let states: Vec<Option<State>> = (0..plan.len())
                .map(|l| {
                    // Near the reference, off it by a lane- and step-dependent amount; lane 2
                    // finishes early.
                    let mut y = Reference::at(t, &rp).as_state();
                    for (i, v) in y.iter_mut().enumerate() {
                        *v += 0.02 * (((k as usize + 3 * l + i) % 7) as f64 - 3.0);
                    }
                    (l != 2 || k < 100).then(|| State::new(k, t, y))
                })
                .collect();
            step_lanes(&mut lanes, &states, &mut out, &mut buf, &mut results);
            for l in 0..plan.len() {
                let Some(s) = &states[l] else {
                    assert!(results[l].is_none());
                    continue;
                };
                let mut want = Command::ZERO;
                single[l].step(s, &mut want).unwrap();
                assert_eq!(results[l], Some(Ok(())));
                let bits = |c: &Command| {
                    let mut v: Vec<u64> = c.nu.iter().chain(&c.u).map(|x| x.to_bits()).collect();
                    v.push(c.flags as u64);
                    v.push(c.answers_step);
                    v
                };
                assert_eq!(bits(&out[l]), bits(&want), "lane {l} step {k}");
                if out[l].flags & msgs::command_flags::POLICY_ACTIVE != 0 {
                    active[l] += 1;
                }
            }
        }
        // The learned terms flew in every lane with a policy, in many steps.
        for (l, &(t, s)) in plan.iter().enumerate() {
            let flies = t || s.is_some();
            assert_eq!(
                active[l] > 100,
                flies,
                "lane {l}: {} steps active",
                active[l]
            );
        }
    }
}
