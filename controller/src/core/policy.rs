//! The frozen policies: a fixed-capacity MLP forward (ReLU/tanh, the deterministic mean action)
//! with no heap and no allocation after construction.
//!
//! Capacity is fixed at compile time by the type: [`TetherMlp`] holds up to
//! `18 -> 256 -> 256 -> 3` (71 427 parameters), [`SatelliteMlp`] up to `36 -> 256 -> 256 -> 6`
//! (76 806), and any smaller network of up to four linear layers of width <= 256 within the
//! same parameter count. A smaller part picks a smaller capacity `P` (at most the role's):
//! [`Mlp::load`] refuses a policy with more than `P` parameters ([`LoadError::Capacity`]). The parameter buffer (~300 KB) lives behind a [`Held`]: a `Box` made
//! once at start (feature `alloc`) or a `&'static mut` array on a bare-metal target; the
//! small rest of the network (shapes, bounds) sits inline.
//!
//! [`Mlp::load`] copies a decoded policy file into the buffer (off the control path), storing
//! wide layers transposed so that the forward is a sequence of vectorisable `y += w_i x_i`
//! updates that skip the zero inputs ReLU produces, and narrow layers (the output) row-major for
//! chunked dot products. It then runs a behavioural check on canned observations.
use core::ops::{Deref, DerefMut};

use msgs::policy::{self, Activation, Law, PolicyView, Role, MAX_LINEAR_LAYERS, MAX_WIDTH};

use super::normalise::{
    ActionBounds, ObsBounds, SATELLITE_ACT_DIM, SATELLITE_OBS_DIM, TETHER_ACT_DIM, TETHER_OBS_DIM,
};

/// Parameter capacity of a tether policy.
pub const TETHER_PARAMS: usize = Role::Tether.param_capacity();
/// Parameter capacity of a satellite policy.
pub const SATELLITE_PARAMS: usize = Role::Satellite.param_capacity();

const _: () = assert!(Role::Tether.obs_dim() == TETHER_OBS_DIM);
const _: () = assert!(Role::Tether.act_dim() == TETHER_ACT_DIM);
const _: () = assert!(Role::Satellite.obs_dim() == SATELLITE_OBS_DIM);
const _: () = assert!(Role::Satellite.act_dim() == SATELLITE_ACT_DIM);

/// The tether agent's network: s_l (18) -> nu_l (3).
pub type TetherMlp = TetherMlpOf<TETHER_PARAMS>;
/// The satellite agent's network: s_sat (36) -> u_l (6).
pub type SatelliteMlp = SatelliteMlpOf<SATELLITE_PARAMS>;
/// The tether agent's network with room for `P` parameters (`P <= TETHER_PARAMS`).
pub type TetherMlpOf<const P: usize> = Mlp<TETHER_OBS_DIM, TETHER_ACT_DIM, P>;
/// The satellite agent's network with room for `P` parameters (`P <= SATELLITE_PARAMS`).
pub type SatelliteMlpOf<const P: usize> = Mlp<SATELLITE_OBS_DIM, SATELLITE_ACT_DIM, P>;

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
    /// Weights stored in panels of [`TILE`] outputs, each panel `[inputs][TILE]` (see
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
    let mut x = [0.0f32; N];
    for (i, v) in x.iter_mut().enumerate() {
        *v = match case {
            0 => 0.5,
            1 => 0.0,
            2 => 1.0,
            3 => (i % 2) as f32,
            _ => -0.5 + 2.0 * i as f32 / (N.max(2) - 1) as f32,
        };
    }
    x
}

/// A frozen actor of up to `P` parameters mapping an `IN`-value normalised observation to an
/// `OUT`-value normalised action in [0, 1].
#[derive(Debug)]
pub struct Mlp<const IN: usize, const OUT: usize, const P: usize> {
    layers: [Layer; MAX_LINEAR_LAYERS],
    n_layers: usize,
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
        IN == Self::ROLE.obs_dim()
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

    /// Observation bounds of the loaded policy (Eq. 13).
    pub fn obs_bounds(&self) -> &ObsBounds<IN> {
        &self.obs
    }

    /// Action bounds of the loaded policy (Eq. 14).
    pub fn action_bounds(&self) -> &ActionBounds<OUT> {
        &self.act
    }

    /// How the loaded policy's outputs become its learned term ([`crate::core::law`]).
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
        self.obs.min.copy_from_slice(&h.obs_min);
        self.obs.max.copy_from_slice(&h.obs_max);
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
            let y = self.forward_tanh(&canned_observation::<IN>(case));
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

/// Lanes of one register tile of the batched forward ([`Mlp::forward_tanh_lanes`]).
#[cfg(feature = "alloc")]
const LANE_TILE: usize = 4;
/// Outputs of one register tile of the batched forward: two 256-bit registers per lane.
#[cfg(feature = "alloc")]
const OUT_TILE: usize = 16;

/// The activations of a batched forward, kept between calls so that a step allocates nothing
/// once the lane count is reached.
#[cfg(feature = "alloc")]
#[derive(Debug, Default, Clone)]
pub struct LaneScratch {
    a: alloc::vec::Vec<f32>,
    b: alloc::vec::Vec<f32>,
}

#[cfg(feature = "alloc")]
impl<const IN: usize, const OUT: usize, const P: usize> Mlp<IN, OUT, P> {
    /// [`Mlp::forward_tanh`] of many observations at once (host only): `out[l]` is the tanh
    /// output for `obs[l]`.
    ///
    /// The wide layers run as a small matrix product: a tile of [`OUT_TILE`] outputs times
    /// [`LANE_TILE`] lanes stays in registers while each weight row is loaded once for all the
    /// tile's lanes. Every output sums the same terms in the same order, with the same
    /// multiply-add, as the single forward; the single forward skips zero inputs (ReLU's),
    /// this one adds every input (a test per input and lane costs more than the multiply-adds
    /// it saves in a register tile), and `a + w * 0` is `a` except that an exact zero may
    /// change sign.
    /// So every output equals the single forward's in value, bit for bit unless it is an exact
    /// zero (whose sign [`Mlp::forward`]'s `(y + 1) / 2` and every use of it remove). The narrow
    /// layers (the output) run lane by lane through the same kernel as the single forward.
    pub fn forward_tanh_lanes(
        &self,
        obs: &[[f32; IN]],
        out: &mut [[f32; OUT]],
        scratch: &mut LaneScratch,
    ) {
        assert_eq!(obs.len(), out.len(), "one output per observation");
        let lanes = obs.len();
        if self.n_layers == 0 {
            out.iter_mut().for_each(|o| *o = [0.0; OUT]);
            return;
        }
        let need = lanes * MAX_WIDTH;
        scratch.a.resize(need.max(scratch.a.len()), 0.0);
        scratch.b.resize(need.max(scratch.b.len()), 0.0);
        let (mut a, mut b) = (&mut scratch.a[..need], &mut scratch.b[..need]);
        for (l, o) in obs.iter().enumerate() {
            a[l * MAX_WIDTH..l * MAX_WIDTH + IN].copy_from_slice(o);
        }
        let params: &[f32; P] = &self.params;
        for l in &self.layers[..self.n_layers] {
            let w = &params[l.offset..l.offset + l.inputs * l.outputs];
            let bias =
                &params[l.offset + l.inputs * l.outputs..l.offset + (l.inputs + 1) * l.outputs];
            if l.transposed {
                affine_input_major_lanes(w, bias, l.inputs, l.outputs, a, b, lanes);
            } else {
                for k in 0..lanes {
                    let x = &a[k * MAX_WIDTH..k * MAX_WIDTH + l.inputs];
                    let y = &mut b[k * MAX_WIDTH..k * MAX_WIDTH + l.outputs];
                    affine_output_major(w, bias, x, y);
                }
            }
            for k in 0..lanes {
                activate(
                    l.activation,
                    &mut b[k * MAX_WIDTH..k * MAX_WIDTH + l.outputs],
                );
            }
            core::mem::swap(&mut a, &mut b);
        }
        for (k, o) in out.iter_mut().enumerate() {
            o.copy_from_slice(&a[k * MAX_WIDTH..k * MAX_WIDTH + OUT]);
        }
    }
}

/// `y_l = W x_l + b` for every lane `l` (activations `[lane][MAX_WIDTH]`), `W` stored in panels
/// ([`panel_index`]): within a panel, the weights of one input for consecutive outputs are
/// contiguous, so a tile reads one row slice per input and uses it for all its lanes.
#[cfg(feature = "alloc")]
fn affine_input_major_lanes(
    w: &[f32],
    bias: &[f32],
    inputs: usize,
    outputs: usize,
    x: &[f32],
    y: &mut [f32],
    lanes: usize,
) {
    let mut p = 0;
    while p < outputs {
        let width = TILE.min(outputs - p);
        let panel = &w[p * inputs..(p + width) * inputs];
        let mut o0 = 0;
        while o0 < width {
            let ow = OUT_TILE.min(width - o0);
            let mut l0 = 0;
            while l0 < lanes {
                let lw = LANE_TILE.min(lanes - l0);
                if ow == OUT_TILE && lw == LANE_TILE {
                    let mut acc = [[0.0f32; OUT_TILE]; LANE_TILE];
                    for row in acc.iter_mut() {
                        row.copy_from_slice(&bias[p + o0..p + o0 + OUT_TILE]);
                    }
                    let rows: [&[f32]; LANE_TILE] = core::array::from_fn(|k| {
                        let at = (l0 + k) * MAX_WIDTH;
                        &x[at..at + inputs]
                    });
                    for (i, w_in) in panel.chunks_exact(width).take(inputs).enumerate() {
                        let Some(wr) = w_in[o0..].first_chunk::<OUT_TILE>() else {
                            continue;
                        };
                        for (row, xr) in acc.iter_mut().zip(&rows) {
                            let xv = xr[i];
                            for (a, &wv) in row.iter_mut().zip(wr) {
                                *a = madd(*a, wv, xv);
                            }
                        }
                    }
                    for (k, row) in acc.iter().enumerate() {
                        let at = (l0 + k) * MAX_WIDTH + p + o0;
                        y[at..at + OUT_TILE].copy_from_slice(row);
                    }
                } else {
                    for k in l0..l0 + lw {
                        let at = k * MAX_WIDTH + p + o0;
                        let yo = &mut y[at..at + ow];
                        yo.copy_from_slice(&bias[p + o0..p + o0 + ow]);
                        for i in 0..inputs {
                            let xv = x[k * MAX_WIDTH + i];
                            let wr = &panel[i * width + o0..i * width + o0 + ow];
                            for (a, &wv) in yo.iter_mut().zip(wr) {
                                *a = madd(*a, wv, xv);
                            }
                        }
                    }
                }
                l0 += lw;
            }
            o0 += ow;
        }
        p += width;
    }
}

/// Outputs accumulated in registers at once by [`affine_input_major`]: eight vector registers
/// (eight ymm with AVX, eight xmm with plain SSE2), so that no partial sum goes through memory.
/// A Cortex-M4F has 32 scalar single-precision registers: 16 partial sums leave room for the
/// weights and the input (32 spilled to the stack and cost ~2x the instructions). The tile
/// sets only the storage order: each output sums the same terms in the same order whatever it
/// is, so results do not depend on it.
const TILE: usize = if cfg!(target_feature = "avx") {
    64
} else if cfg!(target_arch = "arm") {
    16
} else {
    32
};

/// `a + w x`, fused into one instruction where the target has FMA (x86-64-v3, the shipped
/// build; `core` has no `mul_add`, so this needs `std`). Elsewhere a multiply and an add.
#[inline(always)]
fn madd(a: f32, w: f32, x: f32) -> f32 {
    #[cfg(all(feature = "std", target_feature = "fma"))]
    {
        w.mul_add(x, a)
    }
    #[cfg(not(all(feature = "std", target_feature = "fma")))]
    {
        a + w * x
    }
}

/// Where weight `W[o][i]` of a panel-stored layer lives. The outputs are cut into panels of
/// [`TILE`] (the last one narrower); the panel of outputs `[p, p + width)` starts at
/// `p * inputs` and holds `[inputs][width]`. So one panel's weights for consecutive inputs are
/// `width` values apart in one block: the kernel streams through it front to back.
#[inline]
fn panel_index(inputs: usize, outputs: usize, i: usize, o: usize) -> usize {
    let p = o - o % TILE;
    let width = TILE.min(outputs - p);
    p * inputs + i * width + (o - p)
}

/// `y = W x + b` with `W` stored in panels ([`panel_index`]).
///
/// The non-zero inputs are gathered first without a branch (half of a ReLU layer's outputs are
/// zero, so this halves the work of the hidden layers). Then, for each panel of [`TILE`]
/// outputs, the partial sums stay in registers while every non-zero input adds `w_i x_i` to
/// them: one load and one multiply-add per weight, no loads or stores of `y` inside the loop,
/// and the weights read in ascending order within the panel's block.
#[cfg(not(target_arch = "arm"))]
#[inline]
fn affine_input_major(w: &[f32], bias: &[f32], x: &[f32], y: &mut [f32]) {
    let n = y.len();
    let inputs = x.len();
    let mut idx = [0usize; MAX_WIDTH];
    let mut vals = [0.0f32; MAX_WIDTH];
    let mut nz = 0;
    for (i, &xi) in x.iter().enumerate() {
        idx[nz] = i;
        vals[nz] = xi;
        nz += usize::from(xi != 0.0);
    }
    let (idx, vals) = (&idx[..nz], &vals[..nz]);
    let mut o = 0;
    while o + TILE <= n {
        let panel = &w[o * inputs..(o + TILE) * inputs];
        let mut acc = [0.0f32; TILE];
        acc.copy_from_slice(&bias[o..o + TILE]);
        for (&i, &xi) in idx.iter().zip(vals) {
            if let Some(wr) = panel[i * TILE..].first_chunk::<TILE>() {
                for (a, &wv) in acc.iter_mut().zip(wr) {
                    *a = madd(*a, wv, xi);
                }
            }
        }
        y[o..o + TILE].copy_from_slice(&acc);
        o += TILE;
    }
    if o < n {
        let width = n - o;
        let panel = &w[o * inputs..n * inputs];
        let tail = &mut y[o..];
        tail.copy_from_slice(&bias[o..]);
        for (&i, &xi) in idx.iter().zip(vals) {
            for (a, &wv) in tail.iter_mut().zip(&panel[i * width..(i + 1) * width]) {
                *a = madd(*a, wv, xi);
            }
        }
    }
}

/// [`affine_input_major`] on the Cortex-M4F: each input is tested for zero where it is used
/// instead of gathered first. On that in-order core without SIMD a predicted branch costs a
/// cycle or two, while the gather costs a dozen instructions per input and two 1 KB index
/// buffers cleared per layer; the panels are walked as fixed-size rows, so no bounds check is
/// left in the loop (`firmware`'s instructions per step fell by ~8k of ~78k). The same terms
/// are summed in the same order (zero inputs skipped either way), so the outputs are the
/// host's bit for bit.
#[cfg(target_arch = "arm")]
#[inline]
fn affine_input_major(w: &[f32], bias: &[f32], x: &[f32], y: &mut [f32]) {
    let n = y.len();
    let inputs = x.len();
    let mut o = 0;
    while o + TILE <= n {
        let (rows, _) = w[o * inputs..(o + TILE) * inputs].as_chunks::<TILE>();
        let mut acc = [0.0f32; TILE];
        acc.copy_from_slice(&bias[o..o + TILE]);
        for (wr, &xi) in rows.iter().zip(x) {
            if xi != 0.0 {
                for (a, &wv) in acc.iter_mut().zip(wr) {
                    *a = madd(*a, wv, xi);
                }
            }
        }
        y[o..o + TILE].copy_from_slice(&acc);
        o += TILE;
    }
    if o < n {
        let width = n - o;
        let panel = &w[o * inputs..n * inputs];
        let tail = &mut y[o..];
        tail.copy_from_slice(&bias[o..]);
        for (wr, &xi) in panel.chunks_exact(width).zip(x) {
            if xi != 0.0 {
                for (a, &wv) in tail.iter_mut().zip(wr) {
                    *a = madd(*a, wv, xi);
                }
            }
        }
    }
}

/// `y = W x + b` with `W` stored `[outputs][inputs]`: dot products with eight partial sums.
#[inline]
fn affine_output_major(w: &[f32], bias: &[f32], x: &[f32], y: &mut [f32]) {
    let n = x.len();
    for (o, yo) in y.iter_mut().enumerate() {
        let row = &w[o * n..(o + 1) * n];
        let mut acc = [0.0f32; 8];
        let mut rc = row.chunks_exact(8);
        let mut xc = x.chunks_exact(8);
        for (r, xs) in (&mut rc).zip(&mut xc) {
            for l in 0..8 {
                acc[l] = madd(acc[l], r[l], xs[l]);
            }
        }
        let mut s = 0.0f32;
        for (r, xs) in rc.remainder().iter().zip(xc.remainder()) {
            s += r * xs;
        }
        let lanes =
            ((acc[0] + acc[4]) + (acc[1] + acc[5])) + ((acc[2] + acc[6]) + (acc[3] + acc[7]));
        *yo = bias[o] + lanes + s;
    }
}

#[inline]
fn activate(a: Activation, y: &mut [f32]) {
    match a {
        Activation::Identity => {}
        Activation::Relu => {
            for v in y.iter_mut() {
                *v = v.max(0.0);
            }
        }
        Activation::Tanh => {
            for v in y.iter_mut() {
                *v = libm::tanhf(*v);
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests;
