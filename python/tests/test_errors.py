"""Bad input raises a Python exception that names what was wrong."""
import gymnasium as gym
import numpy as np
import pytest


def env():
    e = gym.make("ttfs/Tether-v0")
    e.reset(seed=0)
    return e.unwrapped


def test_a_wrong_action_shape_is_named():
    with pytest.raises(ValueError, match=r"shape \[4\].*\[3\]"):
        env().step(np.zeros(4, dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \[1, 3\]"):
        env().step(np.zeros((1, 3), dtype=np.float32))


def test_every_entry_point_checks_an_action_against_its_own_level():
    from ttfs import _ttfs

    one = _ttfs.Env("satellite")
    one.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \[3\]; the satellite level takes shape \[6\]"):
        one.step(np.zeros(3, dtype=np.float32))
    lanes = _ttfs.VectorEnv("central", 2)
    lanes.reset()
    with pytest.raises(ValueError, match=r"shape \[2, 3\]; the central level takes shape \[2, 9\]"):
        lanes.step(np.zeros((2, 3), dtype=np.float32))
    with pytest.raises(ValueError, match=r"shape \[4, 3\]; the satellite level takes shape \[4, 6\]"):
        _ttfs.rollout("satellite", 0, np.zeros((4, 3), dtype=np.float32))
    bad = np.full((2, 6), 0.5, dtype=np.float32)
    bad[1, 4] = np.inf
    with pytest.raises(ValueError, match=r"action\[1, 4\] is inf"):
        _ttfs.rollout("satellite", 0, bad)


def test_a_wrong_action_dtype_is_named():
    with pytest.raises(ValueError, match="dtype int64"):
        env().step(np.zeros(3, dtype=np.int64))


def test_a_nan_action_is_named():
    with pytest.raises(ValueError, match=r"action\[1\] is NaN"):
        env().step(np.array([0.5, np.nan, 0.5], dtype=np.float32))


def test_a_float64_action_is_cast():
    env().step(np.full(3, 0.5))


def test_an_unknown_keyword_is_named():
    with pytest.raises(ValueError, match="'episode_length'.*episode_steps"):
        gym.make("ttfs/Tether-v0", episode_length=10)


def test_a_bad_scenario_path_is_named(tmp_path):
    missing = tmp_path / "nowhere.toml"
    with pytest.raises(FileNotFoundError, match="scenario=.*nowhere.toml"):
        gym.make("ttfs/Tether-v0", scenario=missing)
    with pytest.raises(FileNotFoundError, match="dispersion=.*nowhere.toml"):
        gym.make("ttfs/Tether-v0", dispersion=missing)
    with pytest.raises(FileNotFoundError, match="tether_policy=.*nowhere.toml"):
        gym.make("ttfs/Satellite-v0", tether_policy=missing)


def test_a_scenario_that_is_not_one_is_refused(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("duration = -5.0\n")
    with pytest.raises(ValueError, match="duration"):
        gym.make("ttfs/Tether-v0", scenario=bad)


def test_bad_values_are_named():
    with pytest.raises(ValueError, match='law="pid" is not an output law'):
        gym.make("ttfs/Tether-v0", law="pid")
    with pytest.raises(ValueError, match="episode_steps=0"):
        gym.make("ttfs/Tether-v0", episode_steps=0)
    with pytest.raises(ValueError, match="tether_policy="):
        gym.make("ttfs/Tether-v0", tether_policy=__file__)


def test_a_satellite_policy_is_not_a_frozen_tether_policy(root):
    with pytest.raises(ValueError, match="tether"):
        gym.make("ttfs/Satellite-v0", tether_policy=root / "policies" / "satellite.policy")
