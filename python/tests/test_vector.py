"""The native vector env: Rust lanes, NumPy arrays written in place, autoreset."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import ttfs


def make(k, **kw):
    return gym.make_vec("ttfs/Tether-v0", num_envs=k, vectorization_mode="vector_entry_point", **kw)


def test_make_vec_gives_the_native_vector_env_with_its_autoreset_mode():
    env = make(4)
    assert isinstance(env.unwrapped, ttfs.FormationVectorEnv)
    assert isinstance(env, gym.vector.VectorEnv)
    assert env.metadata["autoreset_mode"] is AutoresetMode.NEXT_STEP
    assert env.observation_space.shape == (4, 18) and env.action_space.shape == (4, 3)
    same = make(2, autoreset_mode=AutoresetMode.SAME_STEP)
    assert same.metadata["autoreset_mode"] is AutoresetMode.SAME_STEP


def test_the_arrays_are_written_in_place():
    env = make(3)
    o0, _ = env.reset(seed=0)
    o1, r1, te1, tr1, i1 = env.step(env.action_space.sample())
    o2, r2, te2, tr2, i2 = env.step(env.action_space.sample())
    assert o1 is o2 and r1 is r2 and te1 is te2 and tr1 is tr2 and o0 is o1
    assert i1["isv"] is i2["isv"]
    assert o1.dtype == np.float32 and r1.dtype == np.float64 and te1.dtype == bool


def test_each_lane_is_the_single_env_of_its_seed_through_next_step_autoreset():
    k, steps, length = 3, 25, 6
    vec = make(k, episode_steps=length)
    singles = [gym.make("ttfs/Tether-v0", episode_steps=length) for _ in range(k)]
    obs, _ = vec.reset(seed=100)
    for i, e in enumerate(singles):
        o, _ = e.reset(seed=100 + i)
        assert np.array_equal(obs[i], o)
    rng = np.random.default_rng(0)
    ended = [False] * k
    resets = 0
    for _ in range(steps):
        a = rng.random((k, 3), dtype=np.float32)
        obs, rew, term, trunc, info = vec.step(a)
        for i, e in enumerate(singles):
            if ended[i]:
                # Next-step autoreset: this lane reset, its action unused, reward 0.
                o, _ = e.reset()
                assert np.array_equal(obs[i], o)
                assert rew[i] == 0.0 and not term[i] and not trunc[i]
                assert info["isv"][i] == 0.0
                ended[i] = False
                resets += 1
                continue
            o, r, te, tr, inf = e.step(a[i])
            assert np.array_equal(obs[i], o) and rew[i] == r
            assert (term[i], trunc[i]) == (te, tr)
            assert info["isv"][i] == inf["isv"]
            ended[i] = te or tr
    assert resets >= k, "every lane ended and reset at least once"


def test_same_step_autoreset_gives_the_final_observation_and_the_reset_one():
    length = 4
    vec = make(2, episode_steps=length, autoreset_mode=AutoresetMode.SAME_STEP)
    single = gym.make("ttfs/Tether-v0", episode_steps=length)
    vec.reset(seed=7)
    single.reset(seed=7)
    a = np.full((2, 3), 0.5, dtype=np.float32)
    for t in range(length):
        obs, _, term, trunc, info = vec.step(a)
        o, _, te, tr, _ = single.step(a[0])
    assert trunc[0] and tr and not term[0]
    assert info["_final_obs"][0]
    assert np.array_equal(info["final_obs"][0], o)
    o, _ = single.reset()
    assert np.array_equal(obs[0], o)


def test_bad_vector_input_is_refused_by_name():
    env = make(2)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \[3, 3\].*\[2, 3\]"):
        env.step(np.zeros((3, 3), dtype=np.float32))
    bad = np.zeros((2, 3), dtype=np.float32)
    bad[1, 2] = np.nan
    with pytest.raises(ValueError, match=r"action\[1, 2\] is NaN"):
        env.step(bad)
    with pytest.raises(ValueError, match="autoreset_mode"):
        make(2, autoreset_mode=AutoresetMode.DISABLED)
    with pytest.raises(ValueError, match="num_envs=0"):
        make(0)
