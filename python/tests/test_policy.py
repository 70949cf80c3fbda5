"""Flight policies both ways: read, inspect, verify, sign, run and write them."""
import gymnasium as gym
import numpy as np
import pytest

import ttfs
from ttfs import Policy
from ttfs.policy import init_keys


def test_a_shipped_policy_reads_inspects_and_verifies(root):
    p = Policy.read(root / "policies" / "tether.policy")
    assert p.role == "tether" and p.sizes[0] == 18 and p.sizes[-1] == 3
    assert p.law in ("direct", "gains")
    assert len(p.obs_min) == 18 and len(p.act_max) == 3
    assert p.verify(role="tether") is False
    assert "role            tether" in str(p)
    with pytest.raises(ValueError, match="satellite"):
        p.verify(role="satellite")
    # The package carries the same file as the satellite level's default frozen policy.
    assert Policy.from_bytes(ttfs._ttfs.SHIPPED_TETHER_POLICY).hash == p.hash


def test_a_missing_policy_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nowhere.policy"):
        Policy.read(tmp_path / "nowhere.policy")


def mlp(sizes, seed):
    rng = np.random.default_rng(seed)
    return [
        (rng.normal(0, 1 / np.sqrt(i), (o, i)).astype(np.float32), rng.normal(0, 0.1, o).astype(np.float32))
        for i, o in zip(sizes[:-1], sizes[1:])
    ]


def numpy_forward(layers, obs):
    h = obs.astype(np.float32)
    for j, (w, b) in enumerate(layers):
        h = h @ w.T + b
        h = np.maximum(h, 0) if j + 1 < len(layers) else np.tanh(h)
    return (h + 1) / 2


@pytest.mark.parametrize("level,sizes", [("tether", [18, 64, 64, 3]), ("satellite", [36, 32, 6])])
def test_numpy_weights_round_trip_through_a_flight_file(tmp_path, level, sizes):
    env = gym.make({"tether": "ttfs/Tether-v0", "satellite": "ttfs/Satellite-v0"}[level]).unwrapped
    layers = mlp(sizes, 4)
    p = Policy.from_layers(level, layers, env.bounds(), law=env.law, seed=9, steps=1234)
    path = tmp_path / f"{level}.policy"
    p.write(path)
    q = Policy.read(path)
    assert q.sizes == sizes and q.law == env.law and q.provenance["steps"] == 1234
    for (w, b), (qw, qb, act) in zip(layers, q.layers):
        assert np.array_equal(w, qw) and np.array_equal(b, qb)
    for got, want in zip((q.obs_min, q.obs_max, q.act_min, q.act_max), env.bounds()):
        assert np.array_equal(got, want)
    assert q.verify(role=level) is False
    # The controller's own forward is the stated network within float rounding.
    obs = np.random.default_rng(1).random((500, sizes[0]), dtype=np.float32)
    assert np.max(np.abs(q.forward(obs) - numpy_forward(layers, obs))) < 1e-5


def test_a_network_of_the_wrong_sizes_is_refused_naming_both():
    env = gym.make("ttfs/Tether-v0").unwrapped
    with pytest.raises(ValueError, match=r"layer 0 takes 36 inputs; a tether policy observes 18"):
        Policy.from_layers("tether", mlp([36, 16, 3], 0), env.bounds())
    with pytest.raises(ValueError, match=r"gives 6 outputs; a tether policy acts with 3"):
        Policy.from_layers("tether", mlp([18, 16, 6], 0), env.bounds())
    with pytest.raises(ValueError, match=r"obs_min has 18 values; a satellite policy has 36"):
        Policy.from_layers("satellite", mlp([36, 16, 6], 0), env.bounds())


def test_a_signed_policy_shows_and_verifies_its_signature(tmp_path, root):
    secret, public = init_keys(tmp_path / "keys")
    p = Policy.read(root / "policies" / "tether.policy")
    s = p.sign(secret, counter=3)
    assert s.signature["counter"] == 3 and s.signature["role"] == "tether"
    assert "counter 3" in str(s)
    assert s.verify(trusted_key=public) is True
    other_secret, other_public = init_keys(tmp_path / "other")
    with pytest.raises(ValueError):
        s.verify(trusted_key=other_public)
    with pytest.raises(ValueError, match="not signed"):
        p.verify(trusted_key=public)
    # Edited after signing: the signature no longer matches.
    edited = bytearray(s.data)
    edited[200] ^= 1
    with pytest.raises(ValueError):
        Policy.from_bytes(bytes(edited)).verify(trusted_key=public)


def test_the_onnx_export_of_a_shipped_policy_is_the_flight_forward(root):
    ort = pytest.importorskip("onnxruntime", reason="pip install onnxruntime")
    for name in ("tether", "satellite"):
        p = Policy.read(root / "policies" / f"{name}.policy")
        session = ort.InferenceSession(p.to_onnx(), providers=["CPUExecutionProvider"])
        obs = np.random.default_rng(2).random((10_000, p.sizes[0]), dtype=np.float32)
        got = session.run(["action"], {"obs": obs})[0]
        assert got.shape == (10_000, p.sizes[-1])
        assert np.max(np.abs(got - p.forward(obs))) <= 1e-6, name


def test_an_onnx_mlp_imports_as_a_flight_policy(root):
    p = Policy.read(root / "policies" / "tether.policy")
    env = gym.make("ttfs/Tether-v0").unwrapped
    q = Policy.from_onnx("tether", p.to_onnx(), env.bounds(), law=p.law)
    assert q.sizes == p.sizes
    for (w, b, _), (qw, qb, _) in zip(p.layers, q.layers):
        assert np.array_equal(w, qw) and np.array_equal(b, qb)
    obs = np.random.default_rng(3).random((100, 18), dtype=np.float32)
    assert np.array_equal(q.forward(obs), p.forward(obs))
    with pytest.raises(ValueError, match="graph"):
        Policy.from_onnx("tether", b"\x08\x08", env.bounds())


def eq13(p, raw):
    """Eq. (13) with the file's bounds, in float64, rounded once to float32 (the host's)."""
    lo, hi = p.obs_min.astype(np.float64), p.obs_max.astype(np.float64)
    return ((raw - lo) / (hi - lo)).astype(np.float32)


def test_observe_forms_the_tether_observation_from_logged_states(root):
    p = Policy.read(root / "policies" / "tether.policy")
    assert ttfs.policy.STATE_FIELDS[12:] == ("l12", "l23", "l13", "l12dot", "l23dot", "l13dot")
    assert ttfs.policy.REFERENCE_FIELDS[:2] == ("ld", "ldot_d")
    # Two control periods: the reference at l_d = 12 m reeling out at 1 m/s, the tethers
    # 0.5, 0.4 and 0.3 m short and 0.2 m/s slow in the first, on the reference in the second.
    refs = np.zeros((2, 14))
    refs[:, 0], refs[:, 1] = 12.0, 1.0
    states = np.zeros((2, 18))
    states[0, 12:15], states[0, 15:18] = [11.5, 11.6, 11.7], 0.8
    states[1, 12:15], states[1, 15:18] = 12.0, 1.0
    obs = p.observe(states, refs)
    assert obs.shape == (2, 18) and obs.dtype == np.float32
    # s_l = {eta_r, eta, e_l}: (l_d, ldot_d) per tether, the tethers' (l, ldot), e_l = eta_r - eta.
    eta_r = np.repeat(refs[:, :2], 3, axis=1)
    eta = states[:, 12:18]
    raw = np.concatenate([eta_r, eta, eta_r - eta], axis=1)
    assert raw[0].tolist()[:12] == [12] * 3 + [1] * 3 + [11.5, 11.6, 11.7] + [0.8] * 3
    np.testing.assert_array_equal(obs, eq13(p, raw))
    # One period as a row; what the controller's forward flies on them.
    np.testing.assert_array_equal(p.observe(states[0], refs[0]), obs[0])
    assert p.forward(obs).shape == (2, 3)


def test_observe_forms_the_satellite_observation_from_logged_states(root):
    p = Policy.read(root / "policies" / "satellite.policy")
    rng = np.random.default_rng(5)
    refs = rng.normal(0, 5, (50, 14))
    states = rng.normal(0, 5, (50, 18))
    obs = p.observe(states, refs)
    assert obs.shape == (50, 36)
    # s_sat = {eps_r, eps, e_sat}: the reference's positions and velocities, the state's,
    # e_sat = eps_r - eps; the tether lengths are not observed.
    eps_r, eps = refs[:, 2:14], states[:, :12]
    np.testing.assert_array_equal(obs, eq13(p, np.concatenate([eps_r, eps, eps_r - eps], axis=1)))
    moved = states.copy()
    moved[:, 12:] += 1.0
    np.testing.assert_array_equal(p.observe(moved, refs), obs)


def test_observe_refuses_bad_logs_naming_what_is_wrong(root):
    p = Policy.read(root / "policies" / "tether.policy")
    states, refs = np.zeros((2, 18)), np.zeros((2, 14))
    with pytest.raises(ValueError, match=r"references as \[n, 14\]"):
        p.observe(states, refs[:, :13])
    with pytest.raises(ValueError, match=r"states have shape \[1, 18\] and references \[2, 14\]"):
        p.observe(states[:1], refs)
    states[1, 13] = np.nan
    with pytest.raises(ValueError, match=r"states\[1, 13\] \(l23\) is NaN"):
        p.observe(states, refs)


def test_importing_the_package_imports_neither_torch_nor_sb3_nor_ray():
    import subprocess
    import sys

    code = "import sys, ttfs; print(sorted(m for m in ('torch', 'stable_baselines3', 'ray') if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
