//! The rewards of both agents (Eqs. 15-19, the peak-thrust charge) and their weights.
use controller::core::law;
use controller::Reference;
use msgs::{State, TETHER_ENDS};
use serde::{Deserialize, Serialize};

use super::LevelKind;

/// Table 2's reward weights [a1, a2, a3, a4, b1, b2, b3], and the weight and free share of
/// the peak-thrust charge (not in the paper; off by default, see [`thrust_charge`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    pub a1: f64,
    pub a2: f64,
    pub a3: f64,
    pub a4: f64,
    pub b1: f64,
    pub b2: f64,
    pub b3: f64,
    /// Weight c of the charge on each total thrust component above `thrust_free` of the
    /// thrust limit (satellite and central levels). 0 (the default, not written to a saved
    /// config) leaves the paper's reward.
    #[serde(skip_serializing_if = "is_zero")]
    pub thrust_charge: f64,
    /// The share f of the thrust limit (1 m/s^2) a component may reach before it is charged.
    #[serde(skip_serializing_if = "is_default_free")]
    pub thrust_free: f64,
    /// Time from the episode's start [s] before the satellite tracking terms (a3, a4) count:
    /// a campaign ranks the position and velocity errors from the settle time on, and the
    /// ISV over the whole run, so with this at the scenario's `settle_time` the closing of
    /// the initial offset is charged its thrust (energy, peak) and not its error. 0 (the
    /// default, not written to a saved config): every period, the paper's reward.
    #[serde(skip_serializing_if = "is_zero")]
    pub tracking_after: f64,
    /// Weight c of the slack charge on the tether reward (tether and central levels, see
    /// [`slack_charge`]): what a campaign fails a run on and Eq. (15) misses, tethers that
    /// stay slack (`[pass] min_peak_tension`). 0 (the default, not written to a saved config)
    /// leaves the paper's reward.
    #[serde(skip_serializing_if = "is_zero")]
    pub slack_charge: f64,
    /// The tension floor [N] of the slack charge. Absent (the default, not written to a saved
    /// config): the scenario's `[pass] min_peak_tension`, the floor a campaign judges.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tension_floor: Option<f64>,
    /// Time of the deployment [s] (the reference's t, not the episode's) before which the
    /// slack charge counts: a campaign fails a run whose tethers stay slack all run and ranks
    /// the position error from the settle time on, when a taut tether's pull on the
    /// satellites is a position error. 0 (the default, not written to a saved config): every
    /// period.
    #[serde(skip_serializing_if = "is_zero")]
    pub slack_until: f64,
}

/// The default `thrust_free`: three quarters of the thrust limit.
pub const DEFAULT_THRUST_FREE: f64 = 0.75;

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_default_free(v: &f64) -> bool {
    *v == DEFAULT_THRUST_FREE
}

impl Default for RewardWeights {
    fn default() -> Self {
        RewardWeights {
            a1: 1.0,
            a2: 2.5,
            a3: 1.0,
            a4: 7.0,
            b1: 1.0,
            b2: 1.5,
            b3: 100.0,
            thrust_charge: 0.0,
            thrust_free: DEFAULT_THRUST_FREE,
            tracking_after: 0.0,
            slack_charge: 0.0,
            tension_floor: None,
            slack_until: 0.0,
        }
    }
}

fn norm3(v: impl Iterator<Item = f64>) -> f64 {
    v.map(|x| x * x).sum::<f64>().sqrt()
}

/// ||l - l_d|| over the three tethers [m].
pub fn length_error(s: &State, rf: &Reference) -> f64 {
    norm3((0..3).map(|j| s.tether_length(j) - rf.l))
}

/// ||r - r^d|| over the six position components [m].
pub fn position_error(s: &State, rf: &Reference) -> f64 {
    norm3((0..6).map(|k| s.positions()[k] - rf.r[k]))
}

/// Eq. (15): R_l = a1 (1 / (1 + ||H1 e_l||) - 1) + a2 tanh(-||H2 e_l||).
pub fn tether_reward(w: &RewardWeights, s: &State, rf: &Reference) -> f64 {
    let el = length_error(s, rf);
    let ev = norm3((0..3).map(|j| s.reel_speed(j) - rf.ldot));
    w.a1 * (1.0 / (1.0 + el) - 1.0) + w.a2 * (-ev).tanh()
}

/// The slack charge (not in the paper; `slack_charge` = 0 turns it off): `-c (1 - min(1,
/// T / floor))` per period, with T the largest of the three tensions [N] (the tensions a
/// run's peak tension takes its maximum over), c `slack_charge` and `floor` the tension floor
/// [N]. Nothing while one tether pulls with at least the floor, c when all three are slack.
pub fn slack_charge(w: &RewardWeights, floor: f64, tensions: &[f64; 3]) -> f64 {
    if w.slack_charge == 0.0 {
        return 0.0;
    }
    let peak = tensions.iter().fold(0.0f64, |m, &t| m.max(t));
    -w.slack_charge * (1.0 - (peak / floor).min(1.0))
}

/// Eqs. (16)-(19): tracking + energy (total thrust u) + tether term (l / dist - 1).
pub fn satellite_reward(w: &RewardWeights, s: &State, rf: &Reference, u: &[f64; 6]) -> f64 {
    satellite_reward_tracking(w, s, rf, u, true)
}

/// [`satellite_reward`], with the tracking terms (a3, a4) only when `tracking` (see
/// `RewardWeights::tracking_after`).
pub fn satellite_reward_tracking(
    w: &RewardWeights,
    s: &State,
    rf: &Reference,
    u: &[f64; 6],
    tracking: bool,
) -> f64 {
    let ep = position_error(s, rf);
    let ev = norm3((0..6).map(|k| s.velocities()[k] - rf.v[k]));
    let tracking = if tracking {
        w.a3 * (1.0 / (1.0 + ep) - 1.0) + w.a4 * (-ev).tanh()
    } else {
        0.0
    };
    let un = norm3(u.iter().copied());
    let energy = w.b1 * (1.0 / (1.0 + w.b2 * un) - 1.0);
    let mut dis = -3.0;
    for (j, &(a, b)) in TETHER_ENDS.iter().enumerate() {
        let (ra, rb) = (s.position(a), s.position(b));
        let dist = ((ra[0] - rb[0]).powi(2) + (ra[1] - rb[1]).powi(2)).sqrt();
        let x = s.tether_length(j) / dist.max(1e-9) - 1.0;
        dis += 1.0 / (1.0 + w.b3 * x * x);
    }
    tracking + energy + dis + thrust_charge(w, u)
}

/// The peak-thrust charge (not in the paper; `thrust_charge` = 0 turns it off):
/// `-c sum_k min(1, max(0, |u_k| - f u_max) / ((1 - f) u_max))` over the six total thrust
/// components, with u_max the thrust limit ([`law::THRUST_LIMIT`], 1 m/s^2), c
/// `thrust_charge` and f `thrust_free`. Nothing below f u_max, c per component at the limit
/// (bounded by 6 c per period). What it charges is what a campaign ranks and Eqs. (16)-(19)
/// miss: a stiff gain spending the whole thrust authority on the initial offset.
pub fn thrust_charge(w: &RewardWeights, u: &[f64; 6]) -> f64 {
    if w.thrust_charge == 0.0 {
        return 0.0;
    }
    let free = w.thrust_free * law::THRUST_LIMIT;
    let span = (1.0 - w.thrust_free) * law::THRUST_LIMIT;
    let over: f64 = u
        .iter()
        .map(|v| ((v.abs() - free).max(0.0) / span).min(1.0))
        .sum();
    -w.thrust_charge * over
}

/// The worst reward one step can give at `level` (each term is bounded below).
pub fn worst_reward(w: &RewardWeights, level: LevelKind) -> f64 {
    let tether = -(w.a1 + w.a2 + w.slack_charge);
    let sat = -(w.a3 + w.a4 + w.b1 + 3.0 + 6.0 * w.thrust_charge);
    match level {
        LevelKind::Tether => tether,
        LevelKind::Satellite => sat,
        LevelKind::Central => tether + sat,
    }
}
