//! Observation normalisation, Eq. (13), and action de-normalisation, Eq. (14).
//!
//! These are the functions that fly *and* the functions the trainer trains on: one
//! normalisation, one ordering, one set of bounds.
//!
//! # Observations (docs/model.md, "The learned compensator")
//! The paper keeps `e = reference - state` in the observations (not in the PD law):
//!
//! - tether agent, 18 values: `s_l = {eta_r, eta, e_l}` with
//!   `eta_r = [l_d, l_d, l_d, a, a, a]`, `eta = [l12, l23, l13, l12dot, l23dot, l13dot]`,
//!   `e_l = eta_r - eta`;
//! - satellite agent, 36 values: `s_sat = {eps_r, eps, e_sat}` with
//!   `eps_r = [r^d (6), v^d (6)]`, `eps = [x1, y1, .., y3, vx1, .., vy3]`,
//!   `e_sat = eps_r - eps`. The satellite agent does not observe the tether lengths.
//!
//! Each value is min-max normalised, `s = (s_orig - s_min) / (s_max - s_min)` (Eq. 13), with
//! per-component bounds. The result is *not* clamped: a state outside the bounds gives a value
//! outside `[0, 1]`, exactly as Eq. (13) says (the safety monitor watches the outputs).
//!
//! # Bounds
//! "Taken from the reference ranges over `[0, t_f]` plus the termination margins": for the
//! reference block and the state block of each quantity the bounds are the reference's range over
//! `[0, t_f]` widened by the margin of that quantity ([`ObsMargins`]); for the error block they
//! are `[-margin, +margin]`. Widening the reference block too keeps constant references (the reel
//! speed `a`) from giving a zero range; they normalise to 0.5. The bounds a policy was trained
//! with are stored in its file (`msgs::policy`), and the controller uses the file's bounds.
//!
//! # Actions
//! A policy's output is in `[0, 1]` (`(tanh z + 1) / 2`) and is de-normalised with
//! `x = x_min + x_norm (x_max - x_min)` (Eq. 14, with the missing `+` of the `nu_l` line
//! restored). Default ranges: `nu_l` in `[-8, 8]` V, `u_l` in `[-1, 1]` m/s^2 per axis.
use msgs::policy::{Observation, Role, DISTURBANCE_DIM};
use msgs::State;

use super::math::{Fast, Real};
use super::reference::{satellite_reference, Deviation, Reference, ReferenceParams};

/// Length of the tether agent's observation s_l.
pub const TETHER_OBS_DIM: usize = 18;
/// Length of the satellite agent's observation s_sat.
pub const SATELLITE_OBS_DIM: usize = 36;
/// Length of the longest satellite observation: s_sat and the filter's unknown accelerations
/// of [`Observation::WithDisturbance`] (42). A satellite network takes the first
/// `observation.dim(Role::Satellite)` values of an array this long.
pub const SATELLITE_OBS_MAX: usize = Role::Satellite.max_obs_dim();
/// The bounds [m/s^2] of each unknown acceleration b in [`Observation::WithDisturbance`]: the
/// thrust range, the most a thrust can take back.
pub const DISTURBANCE_RANGE: (f32, f32) = SATELLITE_ACTION_RANGE;
/// Length of the tether agent's action nu_l (one voltage per reel).
pub const TETHER_ACT_DIM: usize = 3;
/// Length of the satellite agent's action u_l (x and y thrust per satellite).
pub const SATELLITE_ACT_DIM: usize = 6;

/// Default de-normalised range of the tether action nu_l [V] (covers the 5.5 V ramp feed-forward).
pub const TETHER_ACTION_RANGE: (f32, f32) = (-8.0, 8.0);
/// Default de-normalised range of the satellite action u_l per axis [m/s^2].
pub const SATELLITE_ACTION_RANGE: (f32, f32) = (-1.0, 1.0);

/// Number of evenly spaced instants (both ends included) at which the reference is sampled over
/// `[0, t_f]` to find its range. The bounds are then widened by margins of centimetres or more,
/// so the sampling error (< `(omega0 t_f / N)^2` of a side) does not matter.
pub const REFERENCE_SAMPLES: usize = 2001;

/// Per-component min-max bounds of an observation of `N` values (Eq. 13).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsBounds<const N: usize> {
    /// Lower bound of each observation component (same units as the component).
    pub min: [f32; N],
    /// Upper bound of each observation component; `max[i] > min[i]`.
    pub max: [f32; N],
}

/// Per-component de-normalisation bounds of an action of `N` values (Eq. 14).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActionBounds<const N: usize> {
    /// Action value for a normalised output of 0.
    pub min: [f32; N],
    /// Action value for a normalised output of 1.
    pub max: [f32; N],
}

/// Bounds of the tether observation s_l.
pub type TetherObsBounds = ObsBounds<TETHER_OBS_DIM>;
/// Bounds of the satellite observation s_sat.
pub type SatelliteObsBounds = ObsBounds<SATELLITE_OBS_DIM>;

/// How far the state may stray from the reference before an episode terminates; these widen the
/// reference ranges into observation bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ObsMargins {
    /// Tether length margin [m]: the termination threshold `||l - l_d|| > 2 m`.
    pub length: Real,
    /// Reel speed margin [m/s] (no termination on it in the paper; chosen to cover the
    /// baseline's transients).
    pub reel_speed: Real,
    /// Satellite position margin [m]: the termination threshold `||r - r^d|| > 1 m`.
    pub position: Real,
    /// Satellite velocity margin [m/s] (no termination on it in the paper).
    pub velocity: Real,
}

impl Default for ObsMargins {
    fn default() -> Self {
        ObsMargins {
            length: 2.0,
            reel_speed: 1.0,
            position: 1.0,
            velocity: 0.5,
        }
    }
}

impl<const N: usize> ObsBounds<N> {
    /// Eq. (13) on an already assembled observation: `(x - min) / (max - min)` per component,
    /// in [`Fast`] and rounded once to the f32 the policy takes: on the host in f64; on the
    /// target (`f32-fpu`) in f32 from the raw value rounded to f32, which moves a component by
    /// a few f32 ulps at most (the raw values are at most ~10^3 in their units, the bounds are
    /// f32 already, and the error block is formed in f64 before this, so no difference of
    /// large numbers happens in f32). docs/model.md, "Precision on the target", states the
    /// rule.
    pub fn normalise(&self, raw: &[Fast; N]) -> [f32; N] {
        let mut out = [0.0f32; N];
        for i in 0..N {
            let lo = self.min[i] as Fast;
            let hi = self.max[i] as Fast;
            out[i] = ((raw[i] - lo) / (hi - lo)) as f32;
        }
        out
    }

    /// The index and values of the first component whose bounds are not finite with
    /// `min < max`, if any.
    pub fn first_invalid(&self) -> Option<(usize, f32, f32)> {
        (0..N)
            .find(|&i| {
                let (lo, hi) = (self.min[i], self.max[i]);
                !(lo.is_finite() && hi.is_finite() && lo < hi)
            })
            .map(|i| (i, self.min[i], self.max[i]))
    }
}

impl<const N: usize> ActionBounds<N> {
    /// The same range `(lo, hi)` on every component.
    pub const fn uniform(range: (f32, f32)) -> ActionBounds<N> {
        ActionBounds {
            min: [range.0; N],
            max: [range.1; N],
        }
    }

    /// Eq. (14): `x = x_min + x_norm (x_max - x_min)` per component, in [`Fast`] (f32 on the
    /// target: a few f32 ulps of the action), as [`ObsBounds::normalise`] says.
    pub fn denormalise(&self, norm: &[f32; N]) -> [Real; N] {
        core::array::from_fn(|i| {
            let lo = self.min[i] as Fast;
            let hi = self.max[i] as Fast;
            (lo + norm[i] as Fast * (hi - lo)) as Real
        })
    }
}

/// The default tether action bounds, nu_l in [-8, 8] V on each reel.
pub const fn default_tether_action_bounds() -> ActionBounds<TETHER_ACT_DIM> {
    ActionBounds::uniform(TETHER_ACTION_RANGE)
}

/// The default satellite action bounds, u_l in [-1, 1] m/s^2 on each axis.
pub const fn default_satellite_action_bounds() -> ActionBounds<SATELLITE_ACT_DIM> {
    ActionBounds::uniform(SATELLITE_ACTION_RANGE)
}

/// The raw (not normalised) tether observation `{eta_r, eta, e_l}`, `e_l = eta_r - eta`, the
/// error block from the state's deviation `d` from the reference ([`Deviation::of`]).
pub fn tether_observation_raw(
    state: &State,
    reference: &Reference,
    d: &Deviation,
) -> [Fast; TETHER_OBS_DIM] {
    let mut s = [0.0; TETHER_OBS_DIM];
    for j in 0..3 {
        let eta_r = [reference.l, reference.ldot];
        let eta = [state.tether_length(j), state.reel_speed(j)];
        let e = [-d.length[j], -d.reel_speed[j]];
        for q in 0..2 {
            let k = 3 * q + j;
            s[k] = eta_r[q] as Fast;
            s[6 + k] = eta[q] as Fast;
            s[12 + k] = e[q];
        }
    }
    s
}

/// The raw (not normalised) satellite observation `{eps_r, eps, e_sat}`, `e_sat = eps_r - eps`,
/// the error block from the state's deviation `d` from the reference.
pub fn satellite_observation_raw(
    state: &State,
    reference: &Reference,
    d: &Deviation,
) -> [Fast; SATELLITE_OBS_DIM] {
    let mut s = [0.0; SATELLITE_OBS_DIM];
    let (pos, vel) = (state.positions(), state.velocities());
    for k in 0..6 {
        s[k] = reference.r[k] as Fast;
        s[6 + k] = reference.v[k] as Fast;
        s[12 + k] = pos[k] as Fast;
        s[18 + k] = vel[k] as Fast;
        s[24 + k] = -d.position[k];
        s[30 + k] = -d.velocity[k];
    }
    s
}

/// Eq. (13): the normalised tether observation s_l (18 values) of `state` against `reference`
/// (`d` = [`Deviation::of`] them).
pub fn tether_observation(
    state: &State,
    reference: &Reference,
    d: &Deviation,
    bounds: &TetherObsBounds,
) -> [f32; TETHER_OBS_DIM] {
    bounds.normalise(&tether_observation_raw(state, reference, d))
}

/// [`tether_observation`] against the reference lengths `l_d - shortening[j]` (a lost
/// thruster's command carried by the tethers, [`super::reallocation`]), `d` formed against
/// them. With no shortening it is [`tether_observation`], bit for bit.
pub fn tether_observation_shifted(
    state: &State,
    reference: &Reference,
    d: &Deviation,
    shortening: &[Fast; 3],
    bounds: &TetherObsBounds,
) -> [f32; TETHER_OBS_DIM] {
    let mut raw = tether_observation_raw(state, reference, d);
    for (j, &s) in shortening.iter().enumerate() {
        if s != 0.0 {
            raw[j] = (reference.l - s as Real) as Fast;
        }
    }
    bounds.normalise(&raw)
}

/// The raw satellite observation of a policy taking `observation`, at the front of an array of
/// [`SATELLITE_OBS_MAX`]: s_sat ([`satellite_observation_raw`]), then for
/// [`Observation::WithDisturbance`] the navigation filter's unknown accelerations `b` of x1,
/// y1, .., y3 [m/s^2]; zero past the observation's length.
pub fn satellite_policy_observation_raw(
    state: &State,
    reference: &Reference,
    d: &Deviation,
    observation: Observation,
    b: &[Real; DISTURBANCE_DIM],
) -> [Fast; SATELLITE_OBS_MAX] {
    let mut s = [0.0; SATELLITE_OBS_MAX];
    s[..SATELLITE_OBS_DIM].copy_from_slice(&satellite_observation_raw(state, reference, d));
    if observation == Observation::WithDisturbance {
        for (v, &bk) in s[SATELLITE_OBS_DIM..].iter_mut().zip(b) {
            *v = bk as Fast;
        }
    }
    s
}

/// Eq. (13) on [`satellite_policy_observation_raw`]: the normalised observation of a satellite
/// policy taking `observation` with the (full-length) `bounds` of its file
/// ([`crate::policy::Mlp::obs_bounds`]). Its first 36 values are [`satellite_observation`]'s,
/// bit for bit. The one place a satellite policy's observation is built: the controller's step
/// and the trainer's environment both call it.
pub fn satellite_policy_observation(
    state: &State,
    reference: &Reference,
    d: &Deviation,
    observation: Observation,
    b: &[Real; DISTURBANCE_DIM],
    bounds: &ObsBounds<SATELLITE_OBS_MAX>,
) -> [f32; SATELLITE_OBS_MAX] {
    bounds.normalise(&satellite_policy_observation_raw(
        state,
        reference,
        d,
        observation,
        b,
    ))
}

/// The full-length bounds of a satellite policy's observation: s_sat's `bounds`, then
/// [`DISTURBANCE_RANGE`] for each unknown acceleration (read by a network taking
/// [`Observation::WithDisturbance`] only).
pub fn satellite_policy_bounds(bounds: &SatelliteObsBounds) -> ObsBounds<SATELLITE_OBS_MAX> {
    let mut b = ObsBounds {
        min: [DISTURBANCE_RANGE.0; SATELLITE_OBS_MAX],
        max: [DISTURBANCE_RANGE.1; SATELLITE_OBS_MAX],
    };
    b.min[..SATELLITE_OBS_DIM].copy_from_slice(&bounds.min);
    b.max[..SATELLITE_OBS_DIM].copy_from_slice(&bounds.max);
    b
}

/// Eq. (13): the normalised satellite observation s_sat (36 values).
pub fn satellite_observation(
    state: &State,
    reference: &Reference,
    d: &Deviation,
    bounds: &SatelliteObsBounds,
) -> [f32; SATELLITE_OBS_DIM] {
    bounds.normalise(&satellite_observation_raw(state, reference, d))
}

/// Eq. (14): the tether action nu_l [V] from a normalised policy output in [0, 1].
pub fn denormalise_tether_action(
    norm: &[f32; TETHER_ACT_DIM],
    bounds: &ActionBounds<TETHER_ACT_DIM>,
) -> [Real; TETHER_ACT_DIM] {
    bounds.denormalise(norm)
}

/// Eq. (14): the satellite action u_l [m/s^2] from a normalised policy output in [0, 1].
pub fn denormalise_satellite_action(
    norm: &[f32; SATELLITE_ACT_DIM],
    bounds: &ActionBounds<SATELLITE_ACT_DIM>,
) -> [Real; SATELLITE_ACT_DIM] {
    bounds.denormalise(norm)
}

/// Running min and max of a set of values.
#[derive(Clone, Copy)]
struct Range {
    lo: Real,
    hi: Real,
}

impl Range {
    const EMPTY: Range = Range {
        lo: Real::INFINITY,
        hi: Real::NEG_INFINITY,
    };
    fn add(&mut self, x: Real) {
        self.lo = self.lo.min(x);
        self.hi = self.hi.max(x);
    }
}

/// The reference's range over `[0, t_f]` sampled at [`REFERENCE_SAMPLES`] instants:
/// (length, reel speed, position per component, velocity per component).
fn reference_ranges(p: &ReferenceParams, t_f: Real) -> (Range, Range, [Range; 6], [Range; 6]) {
    let mut l = Range::EMPTY;
    let mut ldot = Range::EMPTY;
    let mut r = [Range::EMPTY; 6];
    let mut v = [Range::EMPTY; 6];
    for n in 0..REFERENCE_SAMPLES {
        // t as a product, never accumulated; both ends exact.
        let t = t_f * (n as Real) / ((REFERENCE_SAMPLES - 1) as Real);
        let rf = Reference::at(t, p);
        l.add(rf.l);
        ldot.add(rf.ldot);
        for i in 0..3 {
            let (ri, vi) = satellite_reference(i, t, rf.l, p);
            for c in 0..2 {
                r[2 * i + c].add(ri[c]);
                v[2 * i + c].add(vi[c]);
            }
        }
    }
    (l, ldot, r, v)
}

/// Why observation bounds could not be computed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum BoundsError {
    /// `t_f` is not finite and > 0.
    BadHorizon { t_f: Real },
    /// A margin is not finite and > 0.
    BadMargin { name: &'static str, value: Real },
}

impl core::fmt::Display for BoundsError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            BoundsError::BadHorizon { t_f } => write!(
                f,
                "observation bounds need a horizon t_f > 0 s, got {t_f}; pass the scenario's duration"
            ),
            BoundsError::BadMargin { name, value } => write!(
                f,
                "observation margin `{name}` = {value} must be finite and > 0 (a zero margin gives \
                 a zero-width range for constant references)"
            ),
        }
    }
}

impl core::error::Error for BoundsError {}

fn check(p: &ObsMargins, t_f: Real) -> Result<(), BoundsError> {
    if !(t_f.is_finite() && t_f > 0.0) {
        return Err(BoundsError::BadHorizon { t_f });
    }
    for (name, value) in [
        ("length", p.length),
        ("reel_speed", p.reel_speed),
        ("position", p.position),
        ("velocity", p.velocity),
    ] {
        if !(value.is_finite() && value > 0.0) {
            return Err(BoundsError::BadMargin { name, value });
        }
    }
    Ok(())
}

/// Writes the bounds of one quantity's three blocks (reference, state, error) at `k`, `k + gap`,
/// `k + 2 gap`: the reference range widened by `m`, twice, then `[-m, m]`.
fn put<const N: usize>(b: &mut ObsBounds<N>, k: usize, gap: usize, range: Range, m: Real) {
    let lo = (range.lo - m) as f32;
    let hi = (range.hi + m) as f32;
    b.min[k] = lo;
    b.max[k] = hi;
    b.min[k + gap] = lo;
    b.max[k + gap] = hi;
    b.min[k + 2 * gap] = -m as f32;
    b.max[k + 2 * gap] = m as f32;
}

/// Bounds of the tether observation s_l for a run of horizon `t_f` [s] on reference `p`.
pub fn tether_bounds(
    p: &ReferenceParams,
    t_f: Real,
    margins: &ObsMargins,
) -> Result<TetherObsBounds, BoundsError> {
    check(margins, t_f)?;
    let (l, ldot, _, _) = reference_ranges(p, t_f);
    let mut b = ObsBounds {
        min: [0.0; TETHER_OBS_DIM],
        max: [0.0; TETHER_OBS_DIM],
    };
    for j in 0..3 {
        put(&mut b, j, 6, l, margins.length);
        put(&mut b, 3 + j, 6, ldot, margins.reel_speed);
    }
    Ok(b)
}

/// Bounds of the satellite observation s_sat for a run of horizon `t_f` [s] on reference `p`.
pub fn satellite_bounds(
    p: &ReferenceParams,
    t_f: Real,
    margins: &ObsMargins,
) -> Result<SatelliteObsBounds, BoundsError> {
    check(margins, t_f)?;
    let (_, _, r, v) = reference_ranges(p, t_f);
    let mut b = ObsBounds {
        min: [0.0; SATELLITE_OBS_DIM],
        max: [0.0; SATELLITE_OBS_DIM],
    };
    for k in 0..6 {
        put(&mut b, k, 12, r[k], margins.position);
        put(&mut b, 6 + k, 12, v[k], margins.velocity);
    }
    Ok(b)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn setup() -> (ReferenceParams, TetherObsBounds, SatelliteObsBounds) {
        let p = ReferenceParams::default();
        let m = ObsMargins::default();
        (
            p,
            tether_bounds(&p, 100.0, &m).unwrap(),
            satellite_bounds(&p, 100.0, &m).unwrap(),
        )
    }

    #[test]
    fn tether_bounds_are_the_reference_range_plus_the_margins() {
        let (_, b, _) = setup();
        // l_d goes 1 -> 101 m; margin 2 m.
        for j in 0..3 {
            assert_eq!((b.min[j], b.max[j]), (-1.0, 103.0));
            assert_eq!((b.min[6 + j], b.max[6 + j]), (-1.0, 103.0));
            assert_eq!((b.min[12 + j], b.max[12 + j]), (-2.0, 2.0));
            // ldot_d = a = 1 m/s constant, margin 1 m/s.
            assert_eq!((b.min[3 + j], b.max[3 + j]), (0.0, 2.0));
            assert_eq!((b.min[15 + j], b.max[15 + j]), (-1.0, 1.0));
        }
        assert_eq!(b.first_invalid(), None);
    }

    #[test]
    fn satellite_bounds_cover_the_reference_with_margin() {
        let (p, _, b) = setup();
        assert_eq!(b.first_invalid(), None);
        for n in 0..=100 {
            let rf = Reference::at(n as f64, &p);
            for k in 0..6 {
                assert!(rf.r[k] >= b.min[k] as f64 + 0.999 && rf.r[k] <= b.max[k] as f64 - 0.999);
                assert!(
                    rf.v[k] >= b.min[6 + k] as f64 + 0.499
                        && rf.v[k] <= b.max[6 + k] as f64 - 0.499
                );
            }
        }
        // Satellite 1 starts at (l0/sqrt3, 0); its x grows to 101/sqrt3 cos(0.3) at t_f.
        let x_max = 101.0 / 3f64.sqrt() * 0.3f64.cos() + 1.0;
        assert!(
            (b.max[0] as f64 - x_max).abs() < 1e-4,
            "{} vs {x_max}",
            b.max[0]
        );
        assert!((b.min[24], b.max[24]) == (-1.0, 1.0));
        assert!((b.min[35], b.max[35]) == (-0.5, 0.5));
    }

    #[test]
    fn on_the_reference_errors_normalise_to_one_half_and_the_ordering_is_the_papers() {
        let (p, bt, bs) = setup();
        let rf = Reference::at(50.0, &p);
        let mut s = State::new(5000, 50.0, rf.as_state());
        let ot = tether_observation(&s, &rf, &Deviation::of(&s, &rf), &bt);
        let os = satellite_observation(&s, &rf, &Deviation::of(&s, &rf), &bs);
        for &x in &ot[12..18] {
            assert!((x - 0.5).abs() < 1e-6);
        }
        for &x in &os[24..36] {
            assert!((x - 0.5).abs() < 1e-6);
        }
        // l = 51 in [-1, 103] -> 0.5; eta_r == eta on the reference.
        assert!((ot[0] - 0.5).abs() < 1e-6 && ot[0] == ot[6]);
        // Tether 2 (l23) 1 m too long: eta[1] up, e_l[1] = l_d - l = -1 -> 0.25.
        s.y[13] += 1.0;
        let ot = tether_observation(&s, &rf, &Deviation::of(&s, &rf), &bt);
        assert!((ot[7] - 53.0 / 104.0).abs() < 1e-6);
        assert!((ot[13] - 0.25).abs() < 1e-6);
        assert!((ot[12] - 0.5).abs() < 1e-6 && (ot[14] - 0.5).abs() < 1e-6);
        // Satellite 3 vy 0.25 m/s too slow: e_sat index 30 + 5 = 35 -> (0.25 + 0.5) / 1.
        s.y[11] -= 0.25;
        let os = satellite_observation(&s, &rf, &Deviation::of(&s, &rf), &bs);
        assert!((os[35] - 0.75).abs() < 1e-6);
    }

    #[test]
    fn actions_denormalise_onto_the_documented_ranges() {
        let bt = default_tether_action_bounds();
        let bs = default_satellite_action_bounds();
        assert_eq!(
            denormalise_tether_action(&[0.0, 0.5, 1.0], &bt),
            [-8.0, 0.0, 8.0]
        );
        let u = denormalise_satellite_action(&[0.0, 1.0, 0.5, 0.25, 0.75, 0.5], &bs);
        assert_eq!(u, [-1.0, 1.0, 0.0, -0.5, 0.5, 0.0]);
    }

    #[test]
    fn bad_horizon_or_margin_is_refused_with_a_reason() {
        let p = ReferenceParams::default();
        let e = tether_bounds(&p, 0.0, &ObsMargins::default()).unwrap_err();
        assert_eq!(
            e.to_string(),
            "observation bounds need a horizon t_f > 0 s, got 0; pass the scenario's duration"
        );
        let m = ObsMargins {
            velocity: 0.0,
            ..ObsMargins::default()
        };
        let e = satellite_bounds(&p, 100.0, &m).unwrap_err();
        assert!(e
            .to_string()
            .starts_with("observation margin `velocity` = 0 must be finite"));
    }
}
