//! The words of the policy format: the agent a policy drives ([`Role`]), how its outputs become
//! the learned term ([`Law`]) and the activations of its layers ([`Activation`]).
use serde::{Deserialize, Serialize};

use super::CAPACITY_HIDDEN;

/// The agent a policy drives.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Role {
    /// Reel voltages nu_l from the 18-value tether observation s_l.
    Tether,
    /// Thrusts u_l from the 36-value satellite observation s_sat.
    Satellite,
}

impl Role {
    /// Both roles.
    pub const ALL: [Role; 2] = [Role::Tether, Role::Satellite];

    /// Observation length (network inputs) of the role's own observation
    /// ([`Observation::Standard`]; [`Observation::dim`] gives every observation's).
    pub const fn obs_dim(self) -> usize {
        match self {
            Role::Tether => 18,
            Role::Satellite => 36,
        }
    }

    /// The longest observation a policy of this role may take (18 tether; 42 satellite, the
    /// 36 values and the filter's unknown accelerations of [`Observation::WithDisturbance`]).
    pub const fn max_obs_dim(self) -> usize {
        match self {
            Role::Tether => self.obs_dim(),
            Role::Satellite => self.obs_dim() + DISTURBANCE_DIM,
        }
    }

    /// Action length (network outputs).
    pub const fn act_dim(self) -> usize {
        match self {
            Role::Tether => 3,
            Role::Satellite => 6,
        }
    }

    /// Most parameters (weights + biases) a policy of this role may hold: those of
    /// obs -> 256 -> 256 -> act. The controller reserves exactly this much per buffer.
    pub const fn param_capacity(self) -> usize {
        let (i, h, o) = (self.obs_dim(), CAPACITY_HIDDEN, self.act_dim());
        (i * h + h) + (h * h + h) + (h * o + o)
    }

    /// Largest magnitude an action bound may have: 12 V for reel voltages, 1 m/s^2 for thrust.
    pub const fn action_limit(self) -> f32 {
        match self {
            Role::Tether => 12.0,
            Role::Satellite => 1.0,
        }
    }

    /// The code stored in the file.
    pub const fn code(self) -> u8 {
        match self {
            Role::Tether => 1,
            Role::Satellite => 2,
        }
    }

    /// The role stored as `code`, if any.
    pub const fn from_code(code: u8) -> Option<Role> {
        match code {
            1 => Some(Role::Tether),
            2 => Some(Role::Satellite),
            _ => None,
        }
    }

    /// `"tether"` or `"satellite"`.
    pub const fn name(self) -> &'static str {
        match self {
            Role::Tether => "tether",
            Role::Satellite => "satellite",
        }
    }

    /// The role called `name` (`"tether"` or `"satellite"`).
    pub fn from_name(name: &str) -> Option<Role> {
        Role::ALL.into_iter().find(|r| r.name() == name)
    }
}

impl core::fmt::Display for Role {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// How the de-normalised outputs of a policy (Eq. 14) become the learned term of Eq. (12).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Law {
    /// The paper's: the outputs are the learned term itself (nu_l [V], u_l [m/s^2]).
    Direct,
    /// A gain-scheduled residual applied every control period: the outputs are gains on the
    /// tracking error `e = reference - state`. Tether (3 outputs, common to the three reels):
    /// `[ff, kp, kd]`, `nu_l_j = ff + kp (l_d - l_j) + kd (a - ldot_j)` with ff [V],
    /// kp [V/m], kd [V s/m]. Satellite (6 outputs, two per satellite i):
    /// `[kp_i, kd_i]`, `u_l_i = kp_i (r_i^d - r_i) + kd_i (v_i^d - v_i)` with kp [s^-2],
    /// kd [s^-1]. Every gain is non-negative (a negative one is positive feedback).
    Gains,
}

impl Law {
    /// Both laws.
    pub const ALL: [Law; 2] = [Law::Direct, Law::Gains];

    /// The code stored in the file.
    pub const fn code(self) -> u8 {
        match self {
            Law::Direct => 0,
            Law::Gains => 1,
        }
    }

    /// The law stored as `code`, if any.
    pub const fn from_code(code: u8) -> Option<Law> {
        match code {
            0 => Some(Law::Direct),
            1 => Some(Law::Gains),
            _ => None,
        }
    }

    /// `"direct"` or `"gains"`.
    pub const fn name(self) -> &'static str {
        match self {
            Law::Direct => "direct",
            Law::Gains => "gains",
        }
    }

    /// The law called `name` (`"direct"` or `"gains"`).
    pub fn from_name(name: &str) -> Option<Law> {
        Law::ALL.into_iter().find(|l| l.name() == name)
    }

    /// What output `index` of a `role` policy under this law is, with its unit.
    pub const fn output_name(self, role: Role, index: usize) -> &'static str {
        match (self, role) {
            (Law::Direct, Role::Tether) => "nu_l [V]",
            (Law::Direct, Role::Satellite) => "u_l [m/s^2]",
            (Law::Gains, Role::Tether) => match index {
                0 => "ff [V]",
                1 => "kp [V/m]",
                _ => "kd [V s/m]",
            },
            (Law::Gains, Role::Satellite) => {
                if index.is_multiple_of(2) {
                    "kp [s^-2]"
                } else {
                    "kd [s^-1]"
                }
            }
        }
    }

    /// The interval the action bounds of output `index` must lie in: +-[`Role::action_limit`]
    /// for a direct output; for a gain, `[0, largest]` with the largest gain that keeps the
    /// 10 ms loop far from its sampling limit (tether kp 200 V/m, kd 20 V s/m; satellite
    /// kp 100 s^-2, kd 40 s^-1), and +-12 V for the tether feed-forward.
    pub const fn bound_interval(self, role: Role, index: usize) -> (f32, f32) {
        let lim = role.action_limit();
        match (self, role) {
            (Law::Direct, _) => (-lim, lim),
            (Law::Gains, Role::Tether) => match index {
                0 => (-lim, lim),
                1 => (0.0, 200.0),
                _ => (0.0, 20.0),
            },
            (Law::Gains, Role::Satellite) => {
                if index.is_multiple_of(2) {
                    (0.0, 100.0)
                } else {
                    (0.0, 40.0)
                }
            }
        }
    }
}

impl core::fmt::Display for Law {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// The navigation filter's estimated unknown accelerations b of the six satellite axes (x1..y3)
/// that [`Observation::WithDisturbance`] adds to the satellite observation.
pub const DISTURBANCE_DIM: usize = 6;

/// What a policy observes: its network's inputs, normalised by the file's bounds (Eq. 13).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Observation {
    /// The paper's: s_l (18 values) for a tether policy, s_sat (36) for a satellite policy.
    #[default]
    Standard,
    /// Satellite policies only: s_sat (36 values), then the navigation filter's estimated
    /// unknown acceleration b of each satellite axis x1, y1, .., y3 [m/s^2] (6): what the
    /// filter knows of the disturbance, which the disturbance feed-forward flies back.
    WithDisturbance,
}

impl Observation {
    /// Both observations.
    pub const ALL: [Observation; 2] = [Observation::Standard, Observation::WithDisturbance];

    /// The code stored in the file (format version 4 on; earlier files are
    /// [`Observation::Standard`]).
    pub const fn code(self) -> u8 {
        match self {
            Observation::Standard => 0,
            Observation::WithDisturbance => 1,
        }
    }

    /// The observation stored as `code`, if any.
    pub const fn from_code(code: u8) -> Option<Observation> {
        match code {
            0 => Some(Observation::Standard),
            1 => Some(Observation::WithDisturbance),
            _ => None,
        }
    }

    /// `"standard"` or `"with_disturbance"`.
    pub const fn name(self) -> &'static str {
        match self {
            Observation::Standard => "standard",
            Observation::WithDisturbance => "with_disturbance",
        }
    }

    /// The observation called `name`.
    pub fn from_name(name: &str) -> Option<Observation> {
        Observation::ALL.into_iter().find(|o| o.name() == name)
    }

    /// Whether a `role` policy may take this observation (the disturbance is the satellite
    /// level's).
    pub const fn fits(self, role: Role) -> bool {
        matches!(
            (self, role),
            (Observation::Standard, _) | (Observation::WithDisturbance, Role::Satellite)
        )
    }

    /// Observation length of a `role` policy taking this observation.
    pub const fn dim(self, role: Role) -> usize {
        match self {
            Observation::Standard => role.obs_dim(),
            Observation::WithDisturbance => role.obs_dim() + DISTURBANCE_DIM,
        }
    }

    /// The observation of a `role` policy with `inputs` network inputs, if one has that length.
    pub fn of_inputs(role: Role, inputs: usize) -> Option<Observation> {
        Observation::ALL
            .into_iter()
            .find(|o| o.fits(role) && o.dim(role) == inputs)
    }
}

impl core::fmt::Display for Observation {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// The activation after a linear layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    /// y = x
    Identity,
    /// y = max(x, 0)
    Relu,
    /// y = tanh(x)
    Tanh,
}

impl Activation {
    /// The code stored in the file.
    pub const fn code(self) -> u8 {
        match self {
            Activation::Identity => 0,
            Activation::Relu => 1,
            Activation::Tanh => 2,
        }
    }

    /// The activation stored as `code`, if any.
    pub const fn from_code(code: u8) -> Option<Activation> {
        match code {
            0 => Some(Activation::Identity),
            1 => Some(Activation::Relu),
            2 => Some(Activation::Tanh),
            _ => None,
        }
    }

    /// `"identity"`, `"relu"` or `"tanh"`.
    pub const fn name(self) -> &'static str {
        match self {
            Activation::Identity => "identity",
            Activation::Relu => "relu",
            Activation::Tanh => "tanh",
        }
    }
}
