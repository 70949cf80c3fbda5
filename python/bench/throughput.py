"""Steps per second of the ttfs vector envs, tether level, uniform random actions.

    python python/bench/throughput.py [--seconds S] [--repeats R]

At K = 8: the native vector env (``gymnasium.make_vec(..., vectorization_mode=
"vector_entry_point")``) against Gymnasium's ``SyncVectorEnv`` and
``AsyncVectorEnv(shared_memory=True)`` over the single ttfs env. At K = 64: the native vector env
against the pure-Rust vector env (``trainer::vec_env::VecEnv`` stepped from Rust, random actions
drawn in Rust: ``ttfs._ttfs.step_rust_lanes``). Each contender runs ``--repeats`` times,
interleaved with the others (A B C A B C ...), for about ``--seconds`` each; the median of its
runs is printed, with the ratios. The figures in docs/measurements.md come from this script.
"""
from __future__ import annotations

import argparse
import platform
import statistics
import time

import gymnasium as gym
import numpy as np

import ttfs
from ttfs import _ttfs

ID = "ttfs/Tether-v0"
#: Long enough that resets are rare, as in training.
EPISODE = 1000


def gym_loop(envs, seconds: float) -> float:
    k = envs.num_envs
    rng = np.random.default_rng(0)
    envs.reset(seed=0)
    steps, t0 = 0, time.perf_counter()
    while True:
        for _ in range(50):
            envs.step(rng.random((k, 3), dtype=np.float32))
        steps += 50 * k
        dt = time.perf_counter() - t0
        if dt >= seconds:
            return steps / dt


def native(k):
    return lambda s: gym_loop(
        gym.make_vec(ID, num_envs=k, vectorization_mode="vector_entry_point", episode_steps=EPISODE), s
    )


def sync(k):
    def run(s):
        envs = gym.vector.SyncVectorEnv([lambda: gym.make(ID, episode_steps=EPISODE) for _ in range(k)])
        try:
            return gym_loop(envs, s)
        finally:
            envs.close()

    return run


def asynchronous(k):
    def run(s):
        envs = gym.vector.AsyncVectorEnv(
            [lambda: gym.make(ID, episode_steps=EPISODE) for _ in range(k)], shared_memory=True
        )
        try:
            return gym_loop(envs, s)
        finally:
            envs.close()

    return run


def rust(k):
    def run(s):
        rounds = 20
        while True:
            t0 = time.perf_counter()
            steps = _ttfs.step_rust_lanes("tether", k, rounds, 0, episode_steps=EPISODE)
            dt = time.perf_counter() - t0
            if dt >= s:
                return steps / dt
            rounds = int(rounds * max(2.0, 1.2 * s / max(dt, 1e-3)))

    return run


def compare(title, contenders, seconds, repeats):
    runs = {name: [] for name, _ in contenders}
    for _ in range(repeats):
        for name, f in contenders:
            runs[name].append(f(seconds))
    med = {name: statistics.median(v) for name, v in runs.items()}
    print(f"\n{title}")
    first = contenders[0][0]
    for name, _ in contenders:
        spread = ", ".join(f"{v:,.0f}" for v in runs[name])
        print(f"  {name:<34} {med[name]:>10,.0f} steps/s (runs: {spread})")
    for name, _ in contenders[1:]:
        print(f"  {first} / {name}: {med[first] / med[name]:.2f}x")
    return med


def main():
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--seconds", type=float, default=3.0)
    p.add_argument("--repeats", type=int, default=3)
    a = p.parse_args()
    print(
        f"ttfs {ttfs.__version__}, gymnasium {gym.__version__}, numpy {np.__version__}, "
        f"Python {platform.python_version()}, {platform.machine()}, episode_steps {EPISODE}"
    )
    compare(
        "K = 8",
        [
            ("native vector env", native(8)),
            ("SyncVectorEnv", sync(8)),
            ("AsyncVectorEnv(shared_memory=True)", asynchronous(8)),
        ],
        a.seconds,
        a.repeats,
    )
    compare(
        "K = 64",
        [("native vector env", native(64)), ("pure-Rust VecEnv", rust(64))],
        a.seconds,
        a.repeats,
    )


if __name__ == "__main__":
    main()
