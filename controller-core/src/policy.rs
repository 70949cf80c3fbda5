//! The frozen policies: a fixed-capacity MLP forward (ReLU/tanh, the deterministic mean action)
//! with no heap and no allocation after construction.
//!
//! Capacity is fixed at compile time by the type: [`TetherMlp`] holds up to
//! `18 -> 256 -> 256 -> 3` (71 427 parameters), [`SatelliteMlp`] up to `36 -> 256 -> 256 -> 6`
//! (76 806), and any smaller network of up to four linear layers of width <= 256 within the
//! same parameter count. A satellite network takes the 36 values of s_sat or, for a file of
//! [`Observation::WithDisturbance`], 42 (s_sat and the filter's unknown accelerations): its
//! observation array is [`SATELLITE_OBS_MAX`] long and it reads the first values its file's
//! observation has ([`Mlp::observation`]). A smaller part picks a smaller capacity `P` (at most the role's):
//! [`Mlp::load`] refuses a policy with more than `P` parameters ([`LoadError::Capacity`]). The parameter buffer (~300 KB) lives behind a [`Held`]: a `Box` made
//! once at start (feature `alloc`) or a `&'static mut` array on a bare-metal target; the
//! small rest of the network (shapes, bounds) sits inline.
//!
//! [`Mlp::load`] copies a decoded policy file into the buffer (off the control path), storing
//! wide layers transposed so that the forward is a sequence of vectorisable `y += w_i x_i`
//! updates that skip the zero inputs ReLU produces, and narrow layers (the output) row-major for
//! chunked dot products. It then runs a behavioural check on canned observations.
use core::ops::{Deref, DerefMut};

use msgs::policy::{
    self, Activation, Law, Observation, PolicyView, Role, MAX_LINEAR_LAYERS, MAX_WIDTH,
};

use super::normalise::{
    ActionBounds, ObsBounds, SATELLITE_ACT_DIM, SATELLITE_OBS_DIM, SATELLITE_OBS_MAX,
    TETHER_ACT_DIM, TETHER_OBS_DIM,
};

/// Parameter capacity of a tether policy.
pub const TETHER_PARAMS: usize = Role::Tether.param_capacity();
/// Parameter capacity of a satellite policy.
pub const SATELLITE_PARAMS: usize = Role::Satellite.param_capacity();

const _: () = assert!(Role::Tether.obs_dim() == TETHER_OBS_DIM);
const _: () = assert!(Role::Tether.act_dim() == TETHER_ACT_DIM);
const _: () = assert!(Role::Satellite.obs_dim() == SATELLITE_OBS_DIM);
const _: () = assert!(Role::Satellite.act_dim() == SATELLITE_ACT_DIM);
const _: () = assert!(Role::Satellite.max_obs_dim() == SATELLITE_OBS_MAX);

/// The tether agent's network: s_l (18) -> nu_l (3).
pub type TetherMlp = TetherMlpOf<TETHER_PARAMS>;
/// The satellite agent's network: s_sat (36, or 42 with the disturbance) -> u_l (6).
pub type SatelliteMlp = SatelliteMlpOf<SATELLITE_PARAMS>;
/// The tether agent's network with room for `P` parameters (`P <= TETHER_PARAMS`).
pub type TetherMlpOf<const P: usize> = Mlp<TETHER_OBS_DIM, TETHER_ACT_DIM, P>;
/// The satellite agent's network with room for `P` parameters (`P <= SATELLITE_PARAMS`).
pub type SatelliteMlpOf<const P: usize> = Mlp<SATELLITE_OBS_MAX, SATELLITE_ACT_DIM, P>;

/// Layers at least this wide are stored transposed (input-major) for the `axpy` kernel.
const TRANSPOSE_MIN_OUTPUTS: usize = 16;

/// A tanh output this close to +-1 counts as saturated (the action sits at its bound).
pub const SATURATION_LEVEL: f32 = 0.99;

/// Where a large buffer lives: on the heap (made once, at start) or in a static.
#[derive(Debug)]
pub enum Held<T: 'static> {
    /// A buffer in a `static` (bare metal: e.g. from `static_cell`).
    Static(&'static mut T),
    /// A buffer on the heap, allocated once.
    #[cfg(feature = "alloc")]
    Boxed(alloc::boxed::Box<T>),
}

impl<T> Deref for Held<T> {
    type Target = T;
    fn deref(&self) -> &T {
        match self {
            Held::Static(t) => t,
            #[cfg(feature = "alloc")]
            Held::Boxed(t) => t,
        }
    }
}

impl<T> DerefMut for Held<T> {
    fn deref_mut(&mut self) -> &mut T {
        match self {
            Held::Static(t) => t,
            #[cfg(feature = "alloc")]
            Held::Boxed(t) => t,
        }
    }
}

/// A zeroed parameter buffer of `P` values on the heap, built without a stack temporary.
#[cfg(feature = "alloc")]
pub fn boxed_params<const P: usize>() -> Held<[f32; P]> {
    let b: alloc::boxed::Box<[f32]> = alloc::vec![0.0f32; P].into_boxed_slice();
    match b.try_into() {
        Ok(b) => Held::Boxed(b),
        Err(_) => unreachable!("a vec of P values converts to [f32; P]"),
    }
}

/// One linear layer inside the buffer.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Layer {
    inputs: usize,
    outputs: usize,
    activation: Activation,
    /// Offset of the weights; the biases follow them.
    offset: usize,
    /// Weights stored in panels of `TILE` (kernels.rs) outputs, each panel `[inputs][TILE]` (see
    /// [`panel_index`]); else `[outputs][inputs]` as in the file.
    transposed: bool,
}

const NO_LAYER: Layer = Layer {
    inputs: 0,
    outputs: 0,
    activation: Activation::Identity,
    offset: 0,
    transposed: false,
};

/// Why a policy could not be loaded into an [`Mlp`].
#[derive(Debug, Clone, PartialEq)]
pub enum LoadError {
    /// The file failed [`msgs::policy::decode`].
    Decode(policy::PolicyError),
    /// The network gave a non-finite or out-of-range output on a canned observation.
    Behaviour {
        /// Which canned observation (see [`canned_observation`]).
        case: usize,
        /// Which output.
        output: usize,
        /// The tanh output (must be finite and within [-1, 1]).
        value: f32,
    },
    /// The policy has more parameters than this network's buffer holds (a build with a
    /// smaller capacity, e.g. the bare-metal firmware).
    Capacity {
        /// The role of the policy.
        role: Role,
        /// Parameters (weights + biases) of the policy.
        params: usize,
        /// Parameters the buffer holds.
        capacity: usize,
    },
}

impl core::fmt::Display for LoadError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            LoadError::Decode(e) => e.fmt(f),
            LoadError::Behaviour {
                case,
                output,
                value,
            } => write!(
                f,
                "policy rejected: behavioural check failed, output {output} is {value} on canned \
                 observation {case} (must be finite and in [-1, 1]); the weights overflow, \
                 re-export a sane checkpoint"
            ),
            LoadError::Capacity {
                role,
                params,
                capacity,
            } => write!(
                f,
                "policy rejected: the {} policy has {params} parameters, this build's {} buffer \
                 holds {capacity}; train a smaller network or build with a larger capacity",
                role.name(),
                role.name()
            ),
        }
    }
}

impl core::error::Error for LoadError {}

impl From<policy::PolicyError> for LoadError {
    fn from(e: policy::PolicyError) -> Self {
        LoadError::Decode(e)
    }
}

/// Number of canned observations of the behavioural check.
pub const CANNED_CASES: usize = 5;

/// Canned normalised observation `case`: all 0.5 (on the reference), all 0, all 1, alternating
/// 0/1, and a ramp from -0.5 to 1.5 (outside the training box).
pub fn canned_observation<const N: usize>(case: usize) -> [f32; N] {
    canned_observation_of::<N>(case, N)
}

/// [`canned_observation`] of `len` values (at most `N`) at the front of an array of `N`, zero
/// after them: a network reading `len` inputs sees `canned_observation::<len>(case)`.
pub fn canned_observation_of<const N: usize>(case: usize, len: usize) -> [f32; N] {
    let mut x = [0.0f32; N];
    for (i, v) in x.iter_mut().enumerate().take(len) {
        *v = match case {
            0 => 0.5,
            1 => 0.0,
            2 => 1.0,
            3 => (i % 2) as f32,
            _ => -0.5 + 2.0 * i as f32 / (len.max(2) - 1) as f32,
        };
    }
    x
}

/// A frozen actor of up to `P` parameters mapping a normalised observation (the first
/// [`Mlp::obs_len`] of `IN` values) to an `OUT`-value normalised action in [0, 1].
#[derive(Debug)]
pub struct Mlp<const IN: usize, const OUT: usize, const P: usize> {
    layers: [Layer; MAX_LINEAR_LAYERS],
    n_layers: usize,
    /// What the loaded policy observes; its bounds fill the front of `obs`.
    observation: Observation,
    /// Eq. (13) bounds of the observation; past [`Mlp::obs_len`], 0..1 (read by nothing).
    obs: ObsBounds<IN>,
    act: ActionBounds<OUT>,
    law: Law,
    hash: u32,
    params: Held<[f32; P]>,
}

impl<const IN: usize, const OUT: usize, const P: usize> Mlp<IN, OUT, P> {
    /// The role whose shapes this type has.
    pub const ROLE: Role = if IN == TETHER_OBS_DIM {
        Role::Tether
    } else {
        Role::Satellite
    };
    const SHAPES_MATCH_ROLE: () = assert!(
        IN == Self::ROLE.max_obs_dim()
            && OUT == Self::ROLE.act_dim()
            && P <= Self::ROLE.param_capacity()
            && IN <= MAX_WIDTH
    );

    /// An empty network (no layers; hash 0) around the buffer `params`.
    pub fn new(params: Held<[f32; P]>) -> Self {
        #[allow(clippy::let_unit_value)]
        let _ = Self::SHAPES_MATCH_ROLE;
        Mlp {
            layers: [NO_LAYER; MAX_LINEAR_LAYERS],
            n_layers: 0,
            observation: Observation::Standard,
            obs: ObsBounds {
                min: [0.0; IN],
                max: [1.0; IN],
            },
            act: ActionBounds {
                min: [0.0; OUT],
                max: [0.0; OUT],
            },
            law: Law::Direct,
            hash: 0,
            params,
        }
    }

    /// An empty network on a fresh heap buffer.
    #[cfg(feature = "alloc")]
    pub fn boxed() -> Self {
        Self::new(boxed_params::<P>())
    }

    /// True once a policy is loaded.
    pub fn is_loaded(&self) -> bool {
        self.n_layers > 0
    }

    /// The loaded policy's hash (its file's CRC-32); 0 when empty.
    pub fn hash(&self) -> u32 {
        self.hash
    }

    /// Observation bounds of the loaded policy (Eq. 13), its [`Mlp::obs_len`] values at the
    /// front.
    pub fn obs_bounds(&self) -> &ObsBounds<IN> {
        &self.obs
    }

    /// What the loaded policy observes ([`Observation::Standard`] when empty).
    pub fn observation(&self) -> Observation {
        self.observation
    }

    /// Length of the loaded policy's observation: the inputs its network reads.
    pub fn obs_len(&self) -> usize {
        self.observation.dim(Self::ROLE)
    }

    /// Action bounds of the loaded policy (Eq. 14).
    pub fn action_bounds(&self) -> &ActionBounds<OUT> {
        &self.act
    }

    /// How the loaded policy's outputs become its learned term ([`crate::law`]).
    pub fn law(&self) -> Law {
        self.law
    }

    /// Layer sizes `(inputs, outputs, activation)` of the loaded policy.
    pub fn layers(&self) -> impl Iterator<Item = (usize, usize, Activation)> + '_ {
        self.layers[..self.n_layers]
            .iter()
            .map(|l| (l.inputs, l.outputs, l.activation))
    }

    /// Decodes `bytes` (a policy file of this role) and loads it: see [`Mlp::load`].
    pub fn load_bytes(&mut self, bytes: &[u8]) -> Result<u32, LoadError> {
        let view = policy::decode_for(bytes, Self::ROLE)?;
        self.load(&view)
    }

    /// Loads a decoded policy of this role, then checks that it gives finite outputs in
    /// [-1, 1] on the canned observations. On error the network is left empty. Returns the
    /// policy's hash. Does not allocate.
    pub fn load(&mut self, view: &PolicyView<'_>) -> Result<u32, LoadError> {
        if view.role() != Self::ROLE {
            return Err(LoadError::Decode(policy::PolicyError::WrongRole {
                expected: Self::ROLE,
                found: view.role(),
            }));
        }
        self.n_layers = 0;
        self.hash = 0;
        if view.param_count() > P {
            return Err(LoadError::Capacity {
                role: Self::ROLE,
                params: view.param_count(),
                capacity: P,
            });
        }
        let h = view.header();
        let observation = view.observation();
        let n = observation.dim(Self::ROLE);
        if n > IN {
            return Err(LoadError::Decode(policy::PolicyError::ObservationForRole {
                role: Self::ROLE,
                observation,
            }));
        }
        self.observation = observation;
        self.obs = ObsBounds {
            min: [0.0; IN],
            max: [1.0; IN],
        };
        self.obs.min[..n].copy_from_slice(&h.obs_min);
        self.obs.max[..n].copy_from_slice(&h.obs_max);
        self.act.min.copy_from_slice(&h.act_min);
        self.act.max.copy_from_slice(&h.act_max);
        self.law = view.law();
        let mut src = view.params();
        let buf: &mut [f32; P] = &mut self.params;
        let mut offset = 0;
        let mut layers = [NO_LAYER; MAX_LINEAR_LAYERS];
        let mut n = 0;
        for (k, (inputs, outputs, activation)) in view.layers().enumerate() {
            let transposed = outputs >= TRANSPOSE_MIN_OUTPUTS;
            let w = &mut buf[offset..offset + inputs * outputs];
            for o in 0..outputs {
                for i in 0..inputs {
                    let v = src.next().unwrap_or(0.0);
                    if transposed {
                        w[panel_index(inputs, outputs, i, o)] = v;
                    } else {
                        w[o * inputs + i] = v;
                    }
                }
            }
            let b = &mut buf[offset + inputs * outputs..offset + (inputs + 1) * outputs];
            for v in b.iter_mut() {
                *v = src.next().unwrap_or(0.0);
            }
            layers[k] = Layer {
                inputs,
                outputs,
                activation,
                offset,
                transposed,
            };
            offset += (inputs + 1) * outputs;
            n = k + 1;
        }
        self.layers = layers;
        self.n_layers = n;
        for case in 0..CANNED_CASES {
            let y = self.forward_tanh(&canned_observation_of::<IN>(case, n));
            if let Some((output, &value)) = y
                .iter()
                .enumerate()
                .find(|(_, v)| !(v.is_finite() && v.abs() <= 1.0))
            {
                self.n_layers = 0;
                return Err(LoadError::Behaviour {
                    case,
                    output,
                    value,
                });
            }
        }
        self.hash = view.hash();
        Ok(self.hash)
    }

    /// Empties the network.
    pub fn clear(&mut self) {
        self.n_layers = 0;
        self.hash = 0;
        self.observation = Observation::Standard;
    }

    /// The network's last-layer output, in [-1, 1] (tanh), for a normalised observation.
    /// All zeros when empty.
    pub fn forward_tanh(&self, obs: &[f32; IN]) -> [f32; OUT] {
        self.forward_tanh_in(obs, &mut Activations::new())
    }

    /// [`Mlp::forward_tanh`] with its layer buffers given: a caller that keeps them (the
    /// controller) saves clearing 2 KB per forward (~800 instructions on the Cortex-M4F). What
    /// they hold before does not matter: every value read is written first in this call.
    pub fn forward_tanh_in(&self, obs: &[f32; IN], buffers: &mut Activations) -> [f32; OUT] {
        let mut out = [0.0f32; OUT];
        if self.n_layers == 0 {
            return out;
        }
        let Activations(a, b) = buffers;
        a[..IN].copy_from_slice(obs);
        // Swapping the references, not the 1 KB buffers, between layers.
        let (mut a, mut b) = (a, b);
        let params: &[f32; P] = &self.params;
        for l in &self.layers[..self.n_layers] {
            let w = &params[l.offset..l.offset + l.inputs * l.outputs];
            let bias =
                &params[l.offset + l.inputs * l.outputs..l.offset + (l.inputs + 1) * l.outputs];
            let x = &a[..l.inputs];
            let y = &mut b[..l.outputs];
            if l.transposed {
                affine_input_major(w, bias, x, y);
            } else {
                affine_output_major(w, bias, x, y);
            }
            activate(l.activation, y);
            core::mem::swap(&mut a, &mut b);
        }
        out.copy_from_slice(&a[..OUT]);
        out
    }

    /// The deterministic mean action in [0, 1]: `(tanh z + 1) / 2`.
    pub fn forward(&self, obs: &[f32; IN]) -> [f32; OUT] {
        let mut y = self.forward_tanh(obs);
        for v in y.iter_mut() {
            *v = (*v + 1.0) * 0.5;
        }
        y
    }
}

/// The two layer buffers of a forward ([`Mlp::forward_tanh_in`]), as wide as the widest layer
/// a file may declare.
#[derive(Clone)]
pub struct Activations([f32; MAX_WIDTH], [f32; MAX_WIDTH]);

impl Activations {
    pub const fn new() -> Activations {
        Activations([0.0; MAX_WIDTH], [0.0; MAX_WIDTH])
    }
}

impl Default for Activations {
    fn default() -> Activations {
        Activations::new()
    }
}

impl core::fmt::Debug for Activations {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str("Activations")
    }
}

mod kernels;
#[cfg(feature = "alloc")]
mod lanes;

use self::kernels::{activate, affine_input_major, affine_output_major, panel_index};
#[cfg(feature = "alloc")]
pub use lanes::LaneScratch;

#[cfg(test)]
mod tests;
