"""RLlib: ``ttfs.rllib.register()`` makes the three environments known to a Ray cluster's
workers under their Gymnasium ids, so that an RLlib config names them as any other env::

    import ray, ttfs.rllib
    from ray.rllib.algorithms.sac import SACConfig

    ray.init()
    ttfs.rllib.register()
    config = SACConfig().environment("ttfs/Tether-v0", env_config={"episode_steps": 1000})
    config = config.env_runners(num_env_runners=2)
    algo = config.build_algo()
    algo.train()

An RLlib env runner is a Ray worker process, which has not imported ``ttfs`` and so has none of
its Gymnasium registrations. ``register()`` puts a creator for each id in Ray Tune's env
registry, which Ray ships to every worker; the creator imports ``ttfs`` in the worker and makes
the env with ``gymnasium.make(id, **env_config)``. ``env_config`` holds the environment's
keyword arguments (``ttfs.KEYWORDS``); its file paths are opened by the worker, so give them
absolute (a worker's working folder need not be the driver's). The ``ttfs`` package must be
installed where the workers run.

Ray is not a dependency of the package: this module imports it only inside ``register()``, and
``import ttfs`` does not import this module. ``scripts/rllib/`` trains RLlib's SAC on it, and
runs that under Slurm (docs/python.md).
"""
from __future__ import annotations

from .envs import IDS

#: What ``register()`` registers: the Gymnasium ids of the three environments.
ENV_IDS = tuple(IDS.values())


def make(env_id: str, env_config=None):
    """The environment ``env_id`` with the keyword arguments in ``env_config`` (an RLlib
    ``EnvContext``: a dict of them; the env refuses an unknown one by name)."""
    import gymnasium as gym

    import ttfs  # noqa: F401  (registers the ids in this process: a Ray worker's first use)

    return gym.make(env_id, **dict(env_config or {}))


def register() -> tuple[str, ...]:
    """Registers the three environments in Ray Tune's env registry under their Gymnasium ids
    (``ttfs/Tether-v0``, ``ttfs/Satellite-v0``, ``ttfs/Central-v0``), for every worker of the
    Ray cluster the driver is (or will be) connected to. Returns the ids."""
    try:
        from ray.tune.registry import register_env
    except ImportError as e:
        raise ImportError(
            "ttfs.rllib.register() needs Ray's RLlib, which the ttfs package does not install: "
            'pip install "ray[rllib]" torch (scripts/rllib/README.md pins the version it was '
            "run with)"
        ) from e
    for env_id in ENV_IDS:
        register_env(env_id, _Creator(env_id))
    return ENV_IDS


class _Creator:
    """``make(env_id, env_config)`` as a picklable callable (Ray pickles it to the workers by
    reference to this module, so the workers import ``ttfs.rllib`` and not a copy of it)."""

    def __init__(self, env_id: str):
        self.env_id = env_id

    def __call__(self, env_config=None):
        return make(self.env_id, env_config)

    def __repr__(self) -> str:
        return f"ttfs.rllib creator of {self.env_id}"
