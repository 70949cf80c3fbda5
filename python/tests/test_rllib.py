"""ttfs.rllib without Ray: the creators it registers make the environments, they survive the
pickling that ships them to Ray's workers, and a missing Ray is named with its install line."""
import pickle
import sys

import numpy as np
import pytest

import ttfs
import ttfs.rllib


def test_the_creators_make_the_environments_after_a_pickle_round_trip():
    for env_id in ttfs.rllib.ENV_IDS:
        creator = pickle.loads(pickle.dumps(ttfs.rllib._Creator(env_id)))
        env = creator({"episode_steps": 5})
        assert env.spec.id == env_id
        obs, _ = env.reset(seed=3)
        assert obs.shape == env.observation_space.shape
        # The same env as gymnasium.make gives: the same first observation from the same seed.
        ref, _ = ttfs.rllib.make(env_id, {"episode_steps": 5}).reset(seed=3)
        np.testing.assert_array_equal(obs, ref)


def test_an_env_config_key_the_env_does_not_take_is_named():
    with pytest.raises(ValueError, match="'episode_length'"):
        ttfs.rllib.make("ttfs/Tether-v0", {"episode_length": 5})


def test_register_without_ray_says_how_to_install_it(monkeypatch):
    for m in ("ray", "ray.tune", "ray.tune.registry"):
        monkeypatch.setitem(sys.modules, m, None)
    with pytest.raises(ImportError, match=r'pip install "ray\[rllib\]"'):
        ttfs.rllib.register()
