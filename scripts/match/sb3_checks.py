"""The checks that need Stable-Baselines3 (kept out of the package's pytest suite, which CI runs
without it): SB3's own `check_env` on the three single environments, and `ttfs.sb3.VecEnv`
lane for lane against the single env it stands for.

    python scripts/match/sb3_checks.py

Exits 1 naming the first check that fails.
"""
from __future__ import annotations

import sys
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np

import ttfs
from ttfs.envs import IDS


def check_envs() -> None:
    from stable_baselines3.common.env_checker import check_env

    for env_id in IDS.values():
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            check_env(gym.make(env_id, episode_steps=200).unwrapped, warn=True)
        said = sorted({str(w.message).split("\n")[0][:110] for w in caught})
        print(f"check_env {env_id}: passed; its warnings: {said if said else 'none'}")


def check_vec_env(num_envs: int = 3, steps: int = 700, episode_steps: int = 150) -> None:
    """Each lane of the adapter is the single env of seed s + i with the same actions, bit for
    bit: its observations (the new episode's first on the ending step), rewards, dones, the
    ending observation in `terminal_observation`, `TimeLimit.truncated` for a cut episode. The
    observations it returned stay as they were after the next step (SB3 keeps them)."""
    from ttfs.sb3 import VecEnv

    # The direct law of the match (tether.toml): lane 0 reels in at -8 V and fails on the
    # tether limit within the episode, the others fly random actions to the episode's end.
    env_id, seed = "ttfs/Tether-v0", 40
    kw = {"config": str(Path(__file__).resolve().parent / "tether.toml"), "episode_steps": episode_steps}
    vec = VecEnv(env_id, num_envs=num_envs, **kw)
    singles = [gym.make(env_id, **kw) for _ in range(num_envs)]
    vec.seed(seed)
    obs = vec.reset()
    first = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    assert np.array_equal(obs, np.stack(first)), "reset: the lanes differ from the single envs"
    rng = np.random.default_rng(7)
    ends = cuts = 0
    kept = obs
    kept_copy = obs.copy()
    for k in range(steps):
        a = rng.uniform(0.0, 1.0, (num_envs, 3)).astype(np.float32)
        a[0] = 0.0
        obs, rewards, dones, infos = vec.step(a)
        assert np.array_equal(kept, kept_copy), f"step {k}: the previous observations changed"
        for i, e in enumerate(singles):
            o, r, term, trunc, _ = e.step(a[i])
            assert rewards[i] == np.float32(r), f"step {k} lane {i}: reward {rewards[i]} != {r}"
            assert dones[i] == (term or trunc), f"step {k} lane {i}: done {dones[i]}"
            if term or trunc:
                ends += 1
                cuts += trunc and not term
                assert np.array_equal(infos[i]["terminal_observation"], o), f"step {k} lane {i}: terminal_observation"
                assert infos[i]["TimeLimit.truncated"] == (trunc and not term), f"step {k} lane {i}: TimeLimit.truncated"
                o, _ = e.reset()
            assert np.array_equal(obs[i], o), f"step {k} lane {i}: observation differs"
        kept, kept_copy = obs, obs.copy()
    assert 0 < cuts < ends, f"{ends} ends, {cuts} cut: the check saw no failure or no cut episode"
    print(f"ttfs.sb3.VecEnv: {num_envs} lanes x {steps} steps equal the single envs bit for bit "
          f"({ends} episode ends, {cuts} of them cut by the episode length)")


def main() -> int:
    try:
        check_envs()
        check_vec_env()
    except AssertionError as e:
        print(f"FAILED: {e}")
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
