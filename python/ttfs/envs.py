"""The Gymnasium environments: one ``FormationEnv`` per level over the Rust env
(``trainer::env::FormationEnv``)."""
from __future__ import annotations

import os

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from . import _ttfs

#: The keyword arguments every ttfs environment takes (all optional):
#:
#: - ``config``: a trainer config TOML, its keys over the level's shipped settings
#:   (``trainer tether --config``);
#: - ``scenario``: the scenario TOML flown (``--scenario``; default: the 100 s deployment);
#: - ``dispersion``: a campaign spec each episode's plant, sensors, actuators and initial
#:   deviation are drawn from (``--dispersion``);
#: - ``estimator``: the navigation filter on (``True``) or off (``False``) in every episode
#:   (default: as the scenario, or each dispersion sample, says);
#: - ``episode_steps``: the longest episode, in control periods (``--episode-steps``; a
#:   decision holds ``action_repeat`` of them, 20 at the satellite level);
#: - ``law``: ``"direct"`` or ``"gains"``, how the agent's outputs become its learned term;
#: - ``tether_policy``: the satellite level's frozen tether policy (``--tether-policy``;
#:   default: the shipped ``policies/tether.policy``, carried by the package).
KEYWORDS = (
    "config",
    "scenario",
    "dispersion",
    "estimator",
    "episode_steps",
    "law",
    "tether_policy",
)

_PATHS = ("config", "scenario", "dispersion", "tether_policy")

#: Gymnasium ids by level.
IDS = {"tether": "ttfs/Tether-v0", "satellite": "ttfs/Satellite-v0", "central": "ttfs/Central-v0"}


def options(level: str, kwargs: dict) -> dict:
    """The keyword arguments for the Rust core, unknown ones refused by name."""
    unknown = sorted(set(kwargs) - set(KEYWORDS))
    if unknown:
        raise ValueError(
            f"{IDS.get(level, level)} has no keyword argument {', '.join(map(repr, unknown))}; "
            f"it takes {', '.join(KEYWORDS)}"
        )
    out = {k: v for k, v in kwargs.items() if v is not None}
    for k in _PATHS:
        if k in out:
            out[k] = os.fspath(out[k])
    if "estimator" in out and not isinstance(out["estimator"], (bool, np.bool_)):
        raise ValueError(f"estimator={out['estimator']!r}: give True (filter on) or False (off)")
    return out


def as_actions(action, level: str) -> np.ndarray:
    """``action`` as a C-contiguous float32 array; a non-float dtype is refused by name."""
    a = np.asarray(action)
    if a.dtype.kind != "f":
        raise ValueError(
            f"action has dtype {a.dtype}; the {level} level takes floating-point actions in "
            "[0, 1] (float32; float64 is cast)"
        )
    return np.ascontiguousarray(a, dtype=np.float32)


def spaces_of(core) -> tuple[spaces.Box, spaces.Box]:
    """(observation space, action space) of one environment: the normalised observation
    (Eq. 13, unbounded: a state outside the bounds gives values outside [0, 1]) and the
    normalised action in [0, 1] (Eq. 14 maps it to the law's outputs)."""
    obs = spaces.Box(-np.inf, np.inf, (core.obs_dim,), np.float32)
    act = spaces.Box(0.0, 1.0, (core.act_dim,), np.float32)
    return obs, act


class FormationEnv(gym.Env):
    """One ttfs environment of ``level`` (``"tether"``, ``"satellite"``, ``"central"``).

    ``reset(seed=s)`` starts the Rust env's random stream afresh from ``s``, so the same seed
    and the same actions give the Rust env's observations and rewards bit for bit;
    ``reset()`` goes on with the stream (the first one draws its seed from ``np_random``).
    ``info`` carries ``t``, ``length_error`` and ``position_error`` (of the true state, m),
    ``isv`` and ``peak_thrust`` of the episode so far, and ``termination``
    (``"tether_limit"``, ``"satellite_limit"``, ``"diverged"`` or ``None``) and
    ``truncation`` (``"episode_steps"``, ``"final_time"`` or ``None``).
    """

    metadata = {"render_modes": []}

    def __init__(self, level: str, render_mode: str | None = None, **kwargs):
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r}: the ttfs environments do not render")
        self._core = _ttfs.Env(level, **options(level, kwargs))
        self.observation_space, self.action_space = spaces_of(self._core)
        self._seeded = False

    @property
    def level(self) -> str:
        return self._core.level

    @property
    def law(self) -> str:
        return self._core.law

    @property
    def dt(self) -> float:
        """The control period [s]."""
        return self._core.dt

    @property
    def worst_reward(self) -> float:
        """The worst reward one control period can give at this level with its reward weights
        (every term is bounded below; ``trainer::env::worst_reward``). The trainer's
        ``failure_value = true`` adds ``gamma * worst_reward / (1 - gamma)`` to the reward per
        control period of a failed step: the worst reward forever, so that failing never pays."""
        return self._core.worst_reward

    def bounds(self):
        """(obs_min, obs_max, act_min, act_max): this level's Eq. (13) observation bounds and
        Eq. (14) action ranges, as a policy for it declares them."""
        return self._core.bounds()

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if options:
            raise ValueError(f"reset(options={options!r}): the ttfs environments take no options")
        if seed is None and not self._seeded:
            seed = int(self.np_random.integers(2**63))
        self._seeded = True
        return self._core.reset(seed)

    def step(self, action):
        return self._core.step(as_actions(action, self._core.level))


class TetherEnv(FormationEnv):
    """``ttfs/Tether-v0``: action nu_l (3), observation s_l (18), reward Eq. (15)."""

    def __init__(self, **kwargs):
        super().__init__("tether", **kwargs)


class SatelliteEnv(FormationEnv):
    """``ttfs/Satellite-v0``: action u_l (6), observation s_sat (36), rewards Eqs. (16)-(19);
    the reels run PD plus the frozen tether policy (``tether_policy=``)."""

    def __init__(self, **kwargs):
        super().__init__("satellite", **kwargs)


class CentralEnv(FormationEnv):
    """``ttfs/Central-v0``: the centralised ablation, one agent for both levels (54 -> 9)."""

    def __init__(self, **kwargs):
        super().__init__("central", **kwargs)


def register() -> None:
    """Registers the three environments with Gymnasium (importing ``ttfs`` does)."""
    for level, cls in (("tether", "TetherEnv"), ("satellite", "SatelliteEnv"), ("central", "CentralEnv")):
        env_id = IDS[level]
        if env_id in gym.registry:
            continue
        gym.register(
            id=env_id,
            entry_point=f"ttfs.envs:{cls}",
            vector_entry_point=f"ttfs.vector:{cls.replace('Env', 'VectorEnv')}",
        )
