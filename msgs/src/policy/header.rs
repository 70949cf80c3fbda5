//! Everything in a policy file but the weights: the layers, the observation and action bounds,
//! the provenance and the output law.
use serde::{Deserialize, Serialize};

use super::{Activation, Law, Observation, Role, LIST_ROOM};

/// One linear layer: `outputs x inputs` weights, `outputs` biases, then the activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct LayerSpec {
    /// Inputs of the layer.
    pub inputs: u16,
    /// Outputs of the layer.
    pub outputs: u16,
    /// [`Activation::code`] of the activation after it.
    pub activation: u8,
}

impl LayerSpec {
    /// A layer `inputs -> outputs` followed by `activation`.
    pub const fn new(inputs: usize, outputs: usize, activation: Activation) -> LayerSpec {
        LayerSpec {
            inputs: inputs as u16,
            outputs: outputs as u16,
            activation: activation.code(),
        }
    }

    /// Weights plus biases of this layer.
    pub const fn params(&self) -> usize {
        (self.inputs as usize + 1) * self.outputs as usize
    }
}

/// Where a policy came from; the trainer fills it, the controller only shows it.
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct Provenance {
    /// Version string of the program that wrote the file (e.g. `trainer 0.1.0`).
    pub trainer_version: heapless::String<64>,
    /// Hash of the training configuration (any 64-bit digest; 0 when unknown).
    pub config_hash: u64,
    /// Seed of the training run (or of `controller policy init`).
    pub seed: u64,
    /// Environment steps the policy was trained for.
    pub steps: u64,
    /// Hash of the plant parameters trained against (0 when unknown).
    pub plant_params_hash: u64,
}

/// Everything in a policy file except the weights.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PolicyHeader {
    /// [`Role::code`].
    pub role: u8,
    /// The linear layers, input first.
    pub layers: heapless::Vec<LayerSpec, LIST_ROOM>,
    /// Observation lower bounds of Eq. (13), one per input.
    pub obs_min: heapless::Vec<f32, LIST_ROOM>,
    /// Observation upper bounds of Eq. (13).
    pub obs_max: heapless::Vec<f32, LIST_ROOM>,
    /// Action for a normalised output of 0, Eq. (14), one per output [V] or [m/s^2].
    pub act_min: heapless::Vec<f32, LIST_ROOM>,
    /// Action for a normalised output of 1.
    pub act_max: heapless::Vec<f32, LIST_ROOM>,
    /// Where the policy came from.
    pub provenance: Provenance,
    /// [`Law::code`]: how the outputs become the learned term (format version 2 on).
    pub law: u8,
    /// [`Observation::code`]: what the network observes. Not part of the header's encoding:
    /// format version 4 on stores it after the header ([`super::OBSERVATION_VERSION`]);
    /// earlier files are [`Observation::Standard`] (0).
    #[serde(skip)]
    pub observation: u8,
}

/// The header of a format version 1 file: [`PolicyHeader`] without the law.
#[derive(Deserialize)]
#[cfg_attr(test, derive(Serialize))]
pub(super) struct PolicyHeaderV1 {
    pub(super) role: u8,
    pub(super) layers: heapless::Vec<LayerSpec, LIST_ROOM>,
    pub(super) obs_min: heapless::Vec<f32, LIST_ROOM>,
    pub(super) obs_max: heapless::Vec<f32, LIST_ROOM>,
    pub(super) act_min: heapless::Vec<f32, LIST_ROOM>,
    pub(super) act_max: heapless::Vec<f32, LIST_ROOM>,
    pub(super) provenance: Provenance,
}

impl From<PolicyHeaderV1> for PolicyHeader {
    fn from(h: PolicyHeaderV1) -> PolicyHeader {
        PolicyHeader {
            role: h.role,
            layers: h.layers,
            obs_min: h.obs_min,
            obs_max: h.obs_max,
            act_min: h.act_min,
            act_max: h.act_max,
            provenance: h.provenance,
            law: Law::Direct.code(),
            observation: Observation::Standard.code(),
        }
    }
}

/// Why a [`PolicyHeader`] could not be built.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TooLong {
    /// The list that did not fit.
    pub what: &'static str,
}

impl core::fmt::Display for TooLong {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "{} has more entries than a policy header holds",
            self.what
        )
    }
}

impl core::error::Error for TooLong {}

fn fill<T: Copy, const N: usize>(
    what: &'static str,
    values: &[T],
) -> Result<heapless::Vec<T, N>, TooLong> {
    heapless::Vec::from_slice(values).map_err(|_| TooLong { what })
}

impl PolicyHeader {
    /// A header for an MLP `role.obs_dim() -> hidden[0] -> .. -> role.act_dim()` with
    /// `hidden_activation` after each hidden layer and `tanh` after the output layer.
    pub fn mlp(
        role: Role,
        hidden: &[usize],
        hidden_activation: Activation,
        obs_bounds: (&[f32], &[f32]),
        act_bounds: (&[f32], &[f32]),
        provenance: Provenance,
    ) -> Result<PolicyHeader, TooLong> {
        let mut layers = heapless::Vec::new();
        let mut inputs = role.obs_dim();
        for &h in hidden {
            layers
                .push(LayerSpec::new(inputs, h, hidden_activation))
                .map_err(|_| TooLong { what: "hidden" })?;
            inputs = h;
        }
        layers
            .push(LayerSpec::new(inputs, role.act_dim(), Activation::Tanh))
            .map_err(|_| TooLong { what: "hidden" })?;
        Ok(PolicyHeader {
            role: role.code(),
            layers,
            obs_min: fill("obs_min", obs_bounds.0)?,
            obs_max: fill("obs_max", obs_bounds.1)?,
            act_min: fill("act_min", act_bounds.0)?,
            act_max: fill("act_max", act_bounds.1)?,
            provenance,
            law: Law::Direct.code(),
            observation: Observation::Standard.code(),
        })
    }

    /// The same header with the outputs read under `law`.
    pub fn with_law(mut self, law: Law) -> PolicyHeader {
        self.law = law.code();
        self
    }

    /// The same header for a network taking `observation`: its first layer's inputs become
    /// that observation's length for the header's role (the observation bounds are the
    /// caller's, one per input).
    pub fn with_observation(mut self, observation: Observation) -> PolicyHeader {
        self.observation = observation.code();
        if let (Some(role), Some(first)) = (Role::from_code(self.role), self.layers.first_mut()) {
            first.inputs = observation.dim(role) as u16;
        }
        self
    }

    /// Weights plus biases of all layers.
    pub fn param_count(&self) -> usize {
        self.layers.iter().map(LayerSpec::params).sum()
    }
}
