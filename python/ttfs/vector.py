"""The native vector env: K ttfs environments stepped in Rust lanes
(``trainer::vec_env::VecEnv``) with the GIL released, made by
``gymnasium.make_vec(id, num_envs=K, vectorization_mode="vector_entry_point")``."""
from __future__ import annotations

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from . import _ttfs
from .envs import as_actions, options, spaces_of

#: The figures ``info`` carries per lane (float64 arrays, except the two cause codes).
FIGURES = ("length_error", "position_error", "isv", "peak_thrust", "termination", "truncation")

#: The names of ``info["termination"]``'s and ``info["truncation"]``'s codes (0: none).
TERMINATIONS = tuple(_ttfs.TERMINATIONS)
TRUNCATIONS = tuple(_ttfs.TRUNCATIONS)

_MODES = {AutoresetMode.NEXT_STEP: "next_step", AutoresetMode.SAME_STEP: "same_step"}


class FormationVectorEnv(VectorEnv):
    """``num_envs`` ttfs environments of ``level`` stepped together in Rust.

    The observations, rewards, flags and ``info``'s figures are NumPy arrays the env makes
    once and writes in place at every step: ``step`` returns the same arrays each time
    (copy what you keep past the next step, or pass ``copy=True``).

    ``metadata["autoreset_mode"]`` is ``AutoresetMode.NEXT_STEP`` (the default, as
    Gymnasium's own vector envs: the step after an episode's end resets that lane, its action
    unused, reward 0, no flag set) or ``AutoresetMode.SAME_STEP`` (the ending step resets the
    lane at once; its last observation is in ``info["final_obs"]``, rows masked by
    ``info["_final_obs"]``).

    ``reset(seed=s)`` seeds lane ``i`` with ``s + i``: lane ``i`` then flies, bit for bit, what
    the single env does after ``reset(seed=s + i)`` with the same actions.
    ``info["termination"]`` and ``info["truncation"]`` are codes into ``TERMINATIONS`` and
    ``TRUNCATIONS``.
    """

    def __init__(
        self,
        level: str,
        num_envs: int = 1,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        copy: bool = False,
        render_mode: str | None = None,
        **kwargs,
    ):
        if render_mode is not None:
            raise ValueError(f"render_mode={render_mode!r}: the ttfs environments do not render")
        try:
            mode = AutoresetMode(autoreset_mode)
        except ValueError:
            mode = None
        if mode not in _MODES:
            raise ValueError(
                f"autoreset_mode={autoreset_mode!r}: the ttfs vector env honours "
                "AutoresetMode.NEXT_STEP and AutoresetMode.SAME_STEP"
            )
        self._core = _ttfs.VectorEnv(
            level, int(num_envs), autoreset_mode=_MODES[mode], **options(level, kwargs)
        )
        self.num_envs = self._core.num_envs
        self.single_observation_space, self.single_action_space = spaces_of(self._core)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.metadata = {"autoreset_mode": mode, "render_modes": []}
        self.render_mode = None
        self._copy = copy
        c = self._core
        self._obs, self._rewards = c.obs, c.rewards
        self._terminated, self._truncated = c.terminated, c.truncated
        self._figures = {name: getattr(c, name) for name in FIGURES}
        self._all = np.ones(self.num_envs, dtype=bool)
        self._seeded = False

    @property
    def level(self) -> str:
        return self._core.level

    def bounds(self):
        """(obs_min, obs_max, act_min, act_max) of the level (see ``FormationEnv.bounds``)."""
        return self._core.bounds()

    def _info(self, ended: bool) -> dict:
        info = {}
        for name, arr in self._figures.items():
            info[name] = arr.copy() if self._copy else arr
            info["_" + name] = self._all
        if ended and self.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP:
            mask = self._terminated | self._truncated
            info["final_obs"] = self._core.final_obs.copy() if self._copy else self._core.final_obs
            info["_final_obs"] = mask
        return info

    def _out(self, a):
        return a.copy() if self._copy else a

    def reset(self, *, seed: int | list[int] | None = None, options: dict | None = None):
        super().reset(seed=seed if isinstance(seed, int) else None)
        if options:
            raise ValueError(f"reset(options={options!r}): the ttfs vector env takes no options")
        n = self.num_envs
        if seed is None:
            seeds = None if self._seeded else [int(s) for s in self.np_random.integers(2**63, size=n)]
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(n)]
        else:
            seeds = [int(s) for s in seed]
        self._seeded = True
        self._core.reset(seeds)
        return self._out(self._obs), self._info(False)

    def step(self, actions):
        self._core.step(as_actions(actions, self._core.level))
        return (
            self._out(self._obs),
            self._out(self._rewards),
            self._out(self._terminated),
            self._out(self._truncated),
            self._info(True),
        )


class TetherVectorEnv(FormationVectorEnv):
    """The vector env of ``ttfs/Tether-v0``."""

    def __init__(self, num_envs: int = 1, **kwargs):
        super().__init__("tether", num_envs, **kwargs)


class SatelliteVectorEnv(FormationVectorEnv):
    """The vector env of ``ttfs/Satellite-v0``."""

    def __init__(self, num_envs: int = 1, **kwargs):
        super().__init__("satellite", num_envs, **kwargs)


class CentralVectorEnv(FormationVectorEnv):
    """The vector env of ``ttfs/Central-v0``."""

    def __init__(self, num_envs: int = 1, **kwargs):
        super().__init__("central", num_envs, **kwargs)
