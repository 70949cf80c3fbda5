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
    SATELLITE_ACT_DIM, SATELLITE_OBS_DIM, TETHER_ACT_DIM, TETHER_OBS_DIM,
};
use crate::core::policy::LaneScratch;
use crate::core::{Controller, Prepared, StepError};

/// Buffers of [`step_lanes`], kept between steps so that a step allocates nothing once the
/// lane count is reached.
#[derive(Debug, Default)]
pub struct LaneBuffers {
    prepared: Vec<Option<Prepared>>,
    tether_lanes: Vec<usize>,
    tether_obs: Vec<[f32; TETHER_OBS_DIM]>,
    tether_out: Vec<[f32; TETHER_ACT_DIM]>,
    satellite_lanes: Vec<usize>,
    satellite_obs: Vec<[f32; SATELLITE_OBS_DIM]>,
    satellite_out: Vec<[f32; SATELLITE_ACT_DIM]>,
    tether_y: Vec<Option<[f32; TETHER_ACT_DIM]>>,
    satellite_y: Vec<Option<[f32; SATELLITE_ACT_DIM]>>,
    done: Vec<bool>,
    scratch: LaneScratch,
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
    buf.tether_y.clear();
    buf.tether_y.resize(n, None);
    buf.satellite_y.clear();
    buf.satellite_y.resize(n, None);
    // The tether forwards, one batch per network (almost always one).
    buf.done.clear();
    buf.done.resize(n, false);
    loop {
        buf.tether_lanes.clear();
        let mut lead: Option<(usize, u32)> = None;
        for (l, c) in ctls.iter().enumerate() {
            let (Some(p), false) = (&buf.prepared[l], buf.done[l]) else {
                continue;
            };
            let (Some(_), Some(m)) = (&p.tether_obs, c.tether_policy()) else {
                continue;
            };
            let h = *lead.get_or_insert((l, m.hash()));
            if m.hash() == h.1 {
                buf.tether_lanes.push(l);
                buf.done[l] = true;
            }
        }
        let Some((lead, _)) = lead else { break };
        buf.tether_obs.clear();
        for &l in &buf.tether_lanes {
            if let Some(Some(o)) = buf.prepared[l].as_ref().map(|p| p.tether_obs) {
                buf.tether_obs.push(o);
            }
        }
        buf.tether_out.clear();
        buf.tether_out
            .resize(buf.tether_obs.len(), [0.0; TETHER_ACT_DIM]);
        if let Some(m) = ctls[lead].tether_policy() {
            m.forward_tanh_lanes(&buf.tether_obs, &mut buf.tether_out, &mut buf.scratch);
        }
        for (k, &l) in buf.tether_lanes.iter().enumerate() {
            buf.tether_y[l] = Some(buf.tether_out[k]);
        }
    }
    buf.done.iter_mut().for_each(|d| *d = false);
    loop {
        buf.satellite_lanes.clear();
        let mut lead: Option<(usize, u32)> = None;
        for (l, c) in ctls.iter().enumerate() {
            let (Some(p), false) = (&buf.prepared[l], buf.done[l]) else {
                continue;
            };
            let (Some(_), Some(m)) = (&p.satellite_obs, c.satellite_policy()) else {
                continue;
            };
            let h = *lead.get_or_insert((l, m.hash()));
            if m.hash() == h.1 {
                buf.satellite_lanes.push(l);
                buf.done[l] = true;
            }
        }
        let Some((lead, _)) = lead else { break };
        buf.satellite_obs.clear();
        for &l in &buf.satellite_lanes {
            if let Some(Some(o)) = buf.prepared[l].as_ref().map(|p| p.satellite_obs) {
                buf.satellite_obs.push(o);
            }
        }
        buf.satellite_out.clear();
        buf.satellite_out
            .resize(buf.satellite_obs.len(), [0.0; SATELLITE_ACT_DIM]);
        if let Some(m) = ctls[lead].satellite_policy() {
            m.forward_tanh_lanes(&buf.satellite_obs, &mut buf.satellite_out, &mut buf.scratch);
        }
        for (k, &l) in buf.satellite_lanes.iter().enumerate() {
            buf.satellite_y[l] = Some(buf.satellite_out[k]);
        }
    }
    for l in 0..n {
        if let Some(p) = buf.prepared[l].as_ref() {
            ctls[l].complete(p, buf.tether_y[l], buf.satellite_y[l], &mut out[l]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::policy::tests::header;
    use crate::core::policy::{SatelliteMlp, TetherMlp};
    use crate::core::{AnyPolicy, ControllerConfig, Mode};
    use crate::{Gains, Reference, ReferenceParams};
    use msgs::policy::{encode, Activation, Role};

    fn weights(n: usize, seed: u64) -> Vec<f32> {
        let mut x = seed;
        (0..n)
            .map(|_| {
                x = x
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                ((x >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 0.1
            })
            .collect()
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
        let th = header(Role::Tether, &[64, 64], Activation::Relu);
        let tether = encode(&th, &weights(th.param_count(), 1)).unwrap();
        let sh = header(Role::Satellite, &[64, 64], Activation::Relu);
        let satellite = encode(&sh, &weights(sh.param_count(), 2)).unwrap();
        let other = encode(&sh, &weights(sh.param_count(), 3)).unwrap();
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
