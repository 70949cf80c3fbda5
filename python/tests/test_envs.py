"""The Gymnasium environments against the Rust env they bind, bit for bit."""
import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import ttfs
from ttfs import _ttfs

IDS = {"tether": "ttfs/Tether-v0", "satellite": "ttfs/Satellite-v0", "central": "ttfs/Central-v0"}
SIZES = {"tether": (18, 3), "satellite": (36, 6), "central": (54, 9)}


@pytest.mark.parametrize("level", IDS)
def test_gymnasium_env_checker_passes(level):
    env = gym.make(IDS[level], episode_steps=50)
    check_env(env.unwrapped, skip_render_check=True)
    n, m = SIZES[level]
    assert env.observation_space.shape == (n,)
    assert env.action_space.shape == (m,)


def actions(level, steps, seed):
    m = SIZES[level][1]
    return np.random.default_rng(seed).random((steps, m), dtype=np.float32)


@pytest.mark.parametrize("level", IDS)
def test_the_same_seed_and_actions_give_the_rust_envs_observations_and_rewards_bit_for_bit(level):
    a = actions(level, 60, 3)
    # episode_steps counts control periods; the satellite level holds each decision for 20.
    kw = {"episode_steps": 800 if level == "satellite" else 40}
    obs, rewards, term, trunc = _ttfs.rollout(level, 11, a, **kw)
    env = gym.make(IDS[level], **kw)
    o, info = env.reset(seed=11)
    assert o.dtype == np.float32
    assert np.array_equal(o.view(np.uint32), obs[0].view(np.uint32))
    for t in range(len(rewards)):
        o, r, te, tr, info = env.step(a[t])
        assert np.array_equal(o.view(np.uint32), obs[t + 1].view(np.uint32)), t
        assert np.float64(r).view(np.uint64) == rewards[t].view(np.uint64), t
        assert (te, tr) == (term[t], trunc[t])
    # The episode ended as the Rust env's did: at its length, or by a termination.
    assert term[-1] or trunc[-1]
    if trunc[-1]:
        # Cut at its length, or earlier at the scenario's final time (a random start near t_f).
        assert info["truncation"] in ("episode_steps", "final_time")
    else:
        assert info["termination"] in ("tether_limit", "satellite_limit", "diverged")


@pytest.mark.parametrize("level", IDS)
def test_no_control_period_rewards_less_than_the_worst_reward(level):
    # The failure value of SB3 and CleanRL in scripts/match is built on it: a bound that some
    # period's reward fell below would make failing pay again.
    env = gym.make(IDS[level], episode_steps=1000)
    worst = env.unwrapped.worst_reward
    assert np.isfinite(worst) and worst < 0
    dt = env.unwrapped.dt
    lowest = 0.0
    for seed in (1, 2):
        _, info = env.reset(seed=seed)
        done = False
        for a in actions(level, 1000, seed):
            t = info["t"]
            _, r, te, tr, info = env.step(a)
            periods = round((info["t"] - t) / dt)
            assert periods >= 1
            assert r >= worst * periods, (r, worst, periods)
            lowest = min(lowest, r / periods)
            if te or tr:
                done = True
                break
        assert done
    # Random actions come within a factor of 20 of the bound (2026-12-24, seeds 1 and 2: 0.59
    # of it at the tether level, 1/13 at the satellite level, 1/3.6 at the central one), so
    # the bound is not a vacuous one.
    assert lowest < worst / 20, (lowest, worst)


def test_the_worst_reward_follows_the_reward_weights(tmp_path):
    # Eq. (16)'s position term a3 (1/(1 + |e|) - 1) is bounded below by -a3.
    shipped = gym.make("ttfs/Satellite-v0").unwrapped.worst_reward
    cfg = tmp_path / "a3.toml"
    cfg.write_text("[env.rewards]\na3 = 150.0\n")
    assert gym.make("ttfs/Satellite-v0", config=cfg).unwrapped.worst_reward == pytest.approx(shipped - 100)


def test_reset_is_deterministic_and_the_seed_matters():
    env = gym.make("ttfs/Tether-v0")
    a, _ = env.reset(seed=5)
    b, _ = env.reset(seed=5)
    c, _ = env.reset(seed=6)
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_info_carries_the_tracking_errors_isv_peak_thrust_and_causes():
    env = gym.make("ttfs/Satellite-v0", episode_steps=3)
    _, info = env.reset(seed=1)
    assert info["isv"] == 0.0 and info["peak_thrust"] == 0.0
    assert info["termination"] is None and info["truncation"] is None
    isv = 0.0
    for _ in range(3):
        _, _, te, tr, info = env.step(np.full(6, 0.5, dtype=np.float32))
        assert info["isv"] >= isv
        isv = info["isv"]
        for k in ("length_error", "position_error", "peak_thrust", "t"):
            assert np.isfinite(info[k]), k
    assert info["peak_thrust"] > 0.0 and info["isv"] > 0.0
    assert tr and not te and info["truncation"] == "episode_steps"


def test_keywords_select_the_scenario_the_law_and_the_episode_length(root):
    env = gym.make(
        "ttfs/Tether-v0",
        scenario=root / "scenarios" / "short.toml",
        law="direct",
        episode_steps=7,
        estimator=True,
    )
    assert env.unwrapped.law == "direct"
    assert "law = \"direct\"" in env.unwrapped._core.env_config
    env.reset(seed=0)
    steps = 0
    while True:
        _, _, te, tr, _ = env.step(env.action_space.sample())
        steps += 1
        if te or tr:
            break
    assert steps <= 7
    # The shipped tether level flies the gains law; the keyword changed it.
    assert gym.make("ttfs/Tether-v0").unwrapped.law == "gains"


def test_the_filter_switch_changes_what_the_agent_sees(root):
    # Noisy sensors: the filter's estimate is not the measurement.
    scenario = str(root / "tests" / "scenarios" / "estimated.toml")
    a = actions("tether", 5, 0)
    on, _, _, _ = _ttfs.rollout("tether", 2, a, scenario=scenario, estimator=True, episode_steps=5)
    off, _, _, _ = _ttfs.rollout("tether", 2, a, scenario=scenario, estimator=False, episode_steps=5)
    assert on.shape == off.shape
    assert not np.array_equal(on, off)


def test_episodes_drawn_from_a_dispersion(root):
    spec = root / "campaigns" / "training.toml"
    env = gym.make("ttfs/Tether-v0", dispersion=spec, episode_steps=5)
    o1, _ = env.reset(seed=1)
    o2, _ = env.reset(seed=2)
    assert not np.array_equal(o1, o2)
    obs, rewards, _, _ = _ttfs.rollout("tether", 1, actions("tether", 5, 1), dispersion=str(spec), episode_steps=5)
    env.reset(seed=1)
    for t, a in enumerate(actions("tether", 5, 1)):
        o, r, te, tr, _ = env.step(a)
        assert np.array_equal(o, obs[t + 1]) and r == rewards[t]
        if te or tr:
            break
