"""Stable-Baselines3 over the native vector env: ``ttfs.sb3.VecEnv(id, num_envs)`` is an SB3
``VecEnv`` whose lanes are the Rust lanes of ``ttfs.vector.FormationVectorEnv``.

Importing this module imports ``stable_baselines3`` (and so PyTorch); ``import ttfs`` does not
import this module, so the package itself needs neither::

    from stable_baselines3 import SAC
    from ttfs.sb3 import VecEnv

    env = VecEnv("ttfs/Tether-v0", num_envs=4, episode_steps=1000)
    SAC("MlpPolicy", env).learn(10_000)

The lanes reset themselves on the step that ends an episode (Gymnasium's
``AutoresetMode.SAME_STEP``, SB3's convention): that step returns the new episode's first
observation, the ending one is in ``infos[i]["terminal_observation"]``, and
``infos[i]["TimeLimit.truncated"]`` is true for an episode cut by its length or the scenario's
end (not failed), so SB3 bootstraps from it. The ending lane's info also carries the episode's
figures (``length_error``, ``position_error`` [m], ``isv``, ``peak_thrust``) and why it ended
(``termination`` or ``truncation``, as the single env names them).

Each step copies the observations, rewards and done flags once out of the arrays the Rust lanes
write in place, as SB3's ``DummyVecEnv`` does (SB3 keeps the last observation across the next
step); nothing else is copied, and the infos are empty dicts but for the lanes that ended.
"""
from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode
from stable_baselines3.common.vec_env.base_vec_env import VecEnv as Sb3VecEnv

from .vector import FIGURES, TERMINATIONS, TRUNCATIONS, FormationVectorEnv

#: What ``get_attr`` answers for every lane: the single env's attributes that the lanes share.
SHARED = ("render_mode", "level", "law", "dt", "spec", "metadata")


class VecEnv(Sb3VecEnv):
    """``num_envs`` lanes of the ttfs environment ``env_id`` (``"ttfs/Tether-v0"``,
    ``"ttfs/Satellite-v0"``, ``"ttfs/Central-v0"``) as an SB3 ``VecEnv``; ``kwargs`` are the
    environment's keyword arguments (``ttfs.KEYWORDS``)."""

    def __init__(self, env_id: str, num_envs: int = 1, **kwargs):
        spec = gym.spec(env_id)
        if not spec.id.startswith("ttfs/"):
            raise ValueError(f"{env_id!r} is not a ttfs environment; use one of ttfs.envs.IDS")
        self._venv: FormationVectorEnv = gym.make_vec(
            env_id,
            num_envs=num_envs,
            vectorization_mode="vector_entry_point",
            autoreset_mode=AutoresetMode.SAME_STEP,
            **kwargs,
        )
        self._spec = spec
        self._kwargs = kwargs
        self._single = None
        self._actions: np.ndarray | None = None
        super().__init__(
            self._venv.num_envs,
            self._venv.single_observation_space,
            self._venv.single_action_space,
        )

    @property
    def native(self) -> FormationVectorEnv:
        """The native vector env underneath (its ``bounds()``, its arrays)."""
        return self._venv

    def bounds(self):
        """(obs_min, obs_max, act_min, act_max) of the level (see ``FormationEnv.bounds``)."""
        return self._venv.bounds()

    def reset(self):
        seeds = self._seeds
        if all(s is None for s in seeds):
            obs, _ = self._venv.reset()
        elif any(s is None for s in seeds):
            raise ValueError(
                f"seeds {seeds}: the ttfs lanes reset together; seed all of them (seed(s) gives "
                "lane i the seed s + i) or none"
            )
        else:
            obs, _ = self._venv.reset(seed=[int(s) for s in seeds])
        if any(self._options):
            raise ValueError(f"options {self._options}: the ttfs environments take no options")
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return obs.copy()

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self):
        if self._actions is None:
            raise RuntimeError("step_wait() without step_async(actions) before it")
        actions, self._actions = self._actions, None
        obs, rewards, terminated, truncated, info = self._venv.step(actions)
        dones = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            d = infos[i]
            d["terminal_observation"] = info["final_obs"][i].copy()
            d["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
            for name in FIGURES[:4]:
                d[name] = float(info[name][i])
            d["termination"] = TERMINATIONS[info["termination"][i]] if terminated[i] else None
            d["truncation"] = TRUNCATIONS[info["truncation"][i]] if truncated[i] else None
        return obs.copy(), rewards.astype(np.float32), dones, infos

    def close(self) -> None:
        self._venv.close()

    def _indices(self, indices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices=None) -> list[Any]:
        n = len(self._indices(indices))
        if attr_name == "render_mode":
            return [None] * n
        if attr_name == "spec":
            return [self._spec] * n
        if attr_name in SHARED:
            return [getattr(self._venv, attr_name, None) or getattr(self._one(), attr_name)] * n
        raise AttributeError(
            f"the ttfs lanes share only {', '.join(SHARED)}; {attr_name!r} is none of them"
        )

    def set_attr(self, attr_name: str, value: Any, indices=None) -> None:
        raise AttributeError(
            f"set_attr({attr_name!r}): the ttfs lanes are Rust environments with no settable "
            "attributes; make a new VecEnv with other keyword arguments"
        )

    def env_method(self, method_name: str, *method_args, indices=None, **method_kwargs) -> list[Any]:
        raise AttributeError(
            f"env_method({method_name!r}): the ttfs lanes are Rust environments stepped together; "
            "they have no per-lane methods"
        )

    def env_is_wrapped(self, wrapper_class, indices=None) -> list[bool]:
        return [False] * len(self._indices(indices))

    def _one(self):
        """A single env of the same settings, for the attributes the vector env lacks."""
        if self._single is None:
            self._single = self._spec.make(**self._kwargs).unwrapped
        return self._single
