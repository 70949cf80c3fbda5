"""Flight ``.policy`` files from Python: read, inspect, verify, sign, run and write them.

The format, its checks and the forward are the flight code's own (``msgs::policy``,
``controller::policy_cli``, ``controller::core::policy``): what this module writes is what a
controller loads, in SIL and in PIL.

A policy is an MLP on the normalised observation ``x = (s - obs_min) / (obs_max - obs_min)``
(Eq. 13): ``hidden_activation`` after each hidden layer, ``tanh`` after the last; its output
``y`` becomes the action ``a = (y + 1) / 2`` in [0, 1], which the law maps to its outputs by
Eq. (14), ``act_min + a * (act_max - act_min)``. That is an SAC actor's deterministic action
(the mean head squashed by tanh) on the env's action space [0, 1], so an SB3 or CleanRL actor
trained on a ttfs env is written by giving its shared layers and its mean head (not the
log-std head) as ``layers``, and the env's ``bounds()``.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from . import _ttfs

#: Observation and action sizes of each role.
SIZES = {"tether": (18, 3), "satellite": (36, 6)}
#: The columns of ``Policy.observe``'s ``states``: a run log's ``/measurement`` (and
#: ``/estimate``) fields, ``x1`` .. ``l13dot``.
STATE_FIELDS = tuple(_ttfs.STATE_FIELDS)
#: The columns of ``Policy.observe``'s ``references``: a run log's ``/reference`` fields,
#: ``ld``, ``ldot_d``, ``x1`` .. ``y3``, ``vx1`` .. ``vy3``.
REFERENCE_FIELDS = tuple(_ttfs.REFERENCE_FIELDS)


@dataclass
class Policy:
    """A flight policy: its bytes and what they hold (decoded and checked by the format)."""

    data: bytes
    role: str
    version: int
    hash: int
    law: str
    #: ``(W [out, in] float32, b [out] float32, activation)`` per layer, input first.
    layers: list
    obs_min: np.ndarray
    obs_max: np.ndarray
    act_min: np.ndarray
    act_max: np.ndarray
    provenance: dict
    #: ``None`` for an unsigned file, else ``role``, ``counter``, ``key_id`` and ``signer`` (hex)
    #: of its signature block (not verified: see ``verify``).
    signature: dict | None
    description: str = field(repr=False)

    @classmethod
    def from_bytes(cls, data: bytes) -> "Policy":
        d = _ttfs.decode_policy(bytes(data))
        return cls(data=bytes(data), **d)

    @classmethod
    def read(cls, path) -> "Policy":
        """The policy file at ``path`` (``FileNotFoundError`` when there is none)."""
        return cls.from_bytes(_ttfs.read_policy_bytes(os.fspath(path)))

    @classmethod
    def from_layers(
        cls,
        role: str,
        layers,
        bounds,
        *,
        law: str = "direct",
        hidden_activation: str = "relu",
        seed: int = 0,
        steps: int = 0,
        config_hash: int = 0,
        plant_params_hash: int = 0,
        trainer_version: str = "ttfs (Python)",
    ) -> "Policy":
        """A policy from NumPy weights: ``layers`` as ``(W [out, in], b [out])`` pairs, input
        layer first (an SAC actor's shared layers, then its mean head), ``bounds`` the
        ``(obs_min, obs_max, act_min, act_max)`` of the env it was trained on
        (``env.unwrapped.bounds()``), ``law`` that env's law. A network whose sizes do not
        match ``role`` is refused, naming both."""
        f32 = lambda a: np.ascontiguousarray(a, dtype=np.float32)  # noqa: E731
        pairs = [(f32(w), f32(b)) for w, b in layers]
        for i, (w, b) in enumerate(pairs):
            if w.ndim != 2 or b.ndim != 1:
                raise ValueError(
                    f"layer {i}: W has shape {w.shape} and b {b.shape}; give W as [out, in] and "
                    "b as [out]"
                )
        obs_min, obs_max, act_min, act_max = (f32(np.ravel(v)) for v in bounds)
        data = _ttfs.encode_policy(
            role,
            pairs,
            obs_min,
            obs_max,
            act_min,
            act_max,
            law=law,
            hidden_activation=hidden_activation,
            seed=seed,
            steps=steps,
            config_hash=config_hash,
            plant_params_hash=plant_params_hash,
            trainer_version=trainer_version,
        )
        return cls.from_bytes(data)

    @property
    def sizes(self) -> list[int]:
        """The layer sizes, input first (e.g. ``[18, 256, 256, 3]``)."""
        return [self.layers[0][0].shape[1]] + [w.shape[0] for w, _, _ in self.layers]

    def write(self, path) -> None:
        """Writes the file's bytes to ``path``."""
        with open(os.fspath(path), "wb") as f:
            f.write(self.data)

    def verify(self, role: str | None = None, trusted_key=None) -> bool:
        """Checks the file as ``controller policy verify`` does (and its role, if given);
        with ``trusted_key`` (a public key file of ``controller keys init``) also its
        signature, as ``controller run --trust`` does. Raises ``ValueError`` saying what is
        wrong; returns whether a signature was verified."""
        key = None if trusted_key is None else os.fspath(trusted_key)
        _, _, verified = _ttfs.verify_policy(self.data, role, key)
        return verified

    def sign(self, key, counter: int | None = None) -> "Policy":
        """This policy signed with the secret key file ``key`` for its role (as ``controller
        policy sign``), with ``counter`` or one above the file's own (else 1)."""
        return Policy.from_bytes(_ttfs.sign_policy(self.data, os.fspath(key), counter))

    def forward(self, obs) -> np.ndarray:
        """The controller's own forward on normalised observations (``[n, obs_dim]`` or
        ``[obs_dim]``): the mean actions in [0, 1]."""
        o = np.ascontiguousarray(obs, dtype=np.float32)
        one = o.ndim == 1
        out = _ttfs.policy_forward(self.data, o.reshape(1, -1) if one else o)
        return out[0] if one else out

    def observe(self, states, references) -> np.ndarray:
        """The observations this policy flies on, formed by the controller's own Eq. (13)
        (``controller::core::normalise``, with this file's bounds) from ``states`` (``[n, 18]``
        or ``[18]``, the columns ``STATE_FIELDS``: a run log's ``/measurement``, or its
        ``/estimate`` with the navigation filter on) against ``references`` (``[n, 14]`` or
        ``[14]``, the columns ``REFERENCE_FIELDS``: its ``/reference``), row by row: float32
        ``[n, obs_dim]`` (or ``[obs_dim]``), what ``forward`` takes. A thruster's reallocation
        through the tethers (a fault the detector found) moves the tether policy's reference
        lengths in flight; these are the observations without it."""
        s = np.ascontiguousarray(states, dtype=np.float64)
        r = np.ascontiguousarray(references, dtype=np.float64)
        one = s.ndim == 1 and r.ndim == 1
        out = _ttfs.policy_observations(self.data, np.atleast_2d(s), np.atleast_2d(r))
        return out[0] if one else out

    def to_onnx(self) -> bytes:
        """This policy as an ONNX model: input ``obs`` (the normalised observation, float32
        ``[batch, obs_dim]``), output ``action`` (the mean action in [0, 1]); see
        ``ttfs.onnx``."""
        from .onnx import to_onnx

        return to_onnx(self)

    @classmethod
    def from_onnx(cls, role: str, data: bytes, bounds, *, law: str = "direct", **provenance) -> "Policy":
        """A policy from an ONNX MLP (``Gemm``/``MatMul`` layers, ReLU or tanh between, tanh
        last; see ``ttfs.onnx``) with the env's ``bounds`` and ``law``, as ``from_layers``."""
        from .onnx import from_onnx

        layers, activation = from_onnx(bytes(data))
        return cls.from_layers(role, layers, bounds, law=law, hidden_activation=activation, **provenance)

    def __str__(self) -> str:
        return self.description


def init_keys(directory) -> tuple[str, str]:
    """A new signing key pair in ``directory`` (``controller keys init --out DIR``): the
    secret and the public key file."""
    s, p = _ttfs.init_keys(os.fspath(directory))
    return os.fspath(s), os.fspath(p)
