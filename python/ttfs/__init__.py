"""ttfs from Python: the triangular tethered satellite formation's plant and control law as
Gymnasium environments, and flight policies in and out.

Importing the package registers ``ttfs/Tether-v0``, ``ttfs/Satellite-v0`` and ``ttfs/Central-v0``
(each with a native vector env: ``gymnasium.make_vec(..., vectorization_mode="vector_entry_point")``).
The environments, the plant, the control law, the rewards and the resets are the Rust code that
trains (``trainer``) and flies (SIL, PIL); this package only binds them.
"""
from . import _ttfs
from .envs import KEYWORDS, CentralEnv, FormationEnv, SatelliteEnv, TetherEnv, register
from .policy import Policy
from .vector import FormationVectorEnv

__version__ = _ttfs.__version__

__all__ = [
    "KEYWORDS",
    "CentralEnv",
    "FormationEnv",
    "FormationVectorEnv",
    "Policy",
    "SatelliteEnv",
    "TetherEnv",
    "register",
]

register()
