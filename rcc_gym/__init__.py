"""rcc_gym: Gymnasium arm-reaching environments with a constraint-compliant safety filter.

``import rcc_gym`` registers the env ids (``RCC-3R-Reach-v0``, ...); the
control law, :mod:`rcc_gym.control`, needs NumPy (and numba) only.
"""

import os as _os
import sys as _sys

# MuJoCo picks its OpenGL backend at import: on a headless Linux machine, default to EGL
# (offscreen rendering) unless the user chose one. Must run before mujoco is imported.
if _sys.platform.startswith("linux") and "MUJOCO_GL" not in _os.environ and not _os.environ.get("DISPLAY"):
    _os.environ["MUJOCO_GL"] = "egl"

from rcc_gym.errors import (
    InvalidActionError,
    InvalidConfigError,
    InvalidLimitsError,
    InvalidStateError,
    RccGymError,
)

__version__ = "0.1.0"

__all__ = [
    "InvalidActionError",
    "InvalidConfigError",
    "InvalidLimitsError",
    "InvalidStateError",
    "RccGymError",
    "__version__",
]

from rcc_gym.env_ids import register_when_gymnasium_loads as _register

# The env ids reach Gymnasium's registry without importing it here: `import rcc_gym.control`
# stays free of Gymnasium and MuJoCo (see rcc_gym/env_ids.py).
_register()
